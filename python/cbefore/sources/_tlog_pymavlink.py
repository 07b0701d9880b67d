"""The pymavlink decoding path of the tlog reader (``read_tlog(..., decoder="pymavlink")``).

The fallback and test reference of the Rust decoder (``cbefore._core.decode_tlog``): the same
tlog walk written in Python (:func:`walk_tlog`, rules in
``crates/cbefore-mavlink/src/tlog.rs``), each frame of a needed id decoded by the module
pymavlink's generator makes from cbefore's dialect (``MAVLink.decode``, CRC checked), and the
result offered with the interface of ``_core.TlogDecoded`` (:class:`PymavlinkDecoded`), so the
reader builds its log the same way from either.
"""

from __future__ import annotations

import struct
import warnings
from collections.abc import Iterator
from typing import Any

import numpy as np
import numpy.typing as npt

from cbefore import _core
from cbefore import mavlink_ids as mav
from cbefore.sources._dialect import load_dialect
from cbefore.sources._esc import EscAssembler

__all__ = ["PymavlinkDecoded", "iter_tlog_frames", "walk_tlog"]

_TS = struct.Struct(">Q")
_MAX_STEP_US = 86_400_000_000
_DTYPES = {
    "uint8_t": np.uint8,
    "char": np.uint8,
    "int8_t": np.int8,
    "uint16_t": np.uint16,
    "int16_t": np.int16,
    "uint32_t": np.uint32,
    "int32_t": np.int32,
    "uint64_t": np.uint64,
    "int64_t": np.int64,
    "float": np.float32,
    "double": np.float64,
}
_COUNTER_KEYS = ("frames", "frame_bytes", "skipped_bytes", "truncated_frames")


def walk_tlog(data: bytes, stats: dict[str, int]) -> Iterator[tuple[int, int, bytes]]:
    """Yields ``(receive_time_us, msg_id, frame_bytes)`` of a tlog's records.

    A tlog is a sequence of 8-byte big-endian microsecond receive timestamps each followed by
    one MAVLink 1 (0xFE) or 2 (0xFD) frame. Garbage is skipped by resynchronising on the next
    plausible frame; every byte is counted in ``stats`` (``frame_bytes``, ``skipped_bytes``,
    ``truncated_bytes`` of a truncated last frame, ``trailing_bytes``).
    """
    for k in (*_COUNTER_KEYS, "truncated_bytes", "trailing_bytes"):
        stats.setdefault(k, 0)
    n = len(data)
    pos = 0
    last_ts: int | None = None
    while pos + 9 <= n:
        magic = data[pos + 8]
        ts = _TS.unpack_from(data, pos)[0]
        ok_ts = last_ts is None or abs(ts - last_ts) < _MAX_STEP_US
        if magic == 0xFD and pos + 18 <= n and ok_ts:
            flen = 12 + data[pos + 9] + (13 if data[pos + 10] & 1 else 0)
            mid = data[pos + 15] | (data[pos + 16] << 8) | (data[pos + 17] << 16)
        elif magic == 0xFE and pos + 14 <= n and ok_ts:
            flen = 8 + data[pos + 9]
            mid = data[pos + 13]
        else:
            # resynchronise: next 0xFD/0xFE at least 9 bytes on that follows a timestamp near
            # the last one
            c = pos + 9
            while c < n:
                if data[c] in (0xFD, 0xFE):
                    t2 = _TS.unpack_from(data, c - 8)[0]
                    if last_ts is None or abs(t2 - last_ts) < _MAX_STEP_US:
                        break
                c += 1
            if c >= n:
                stats["skipped_bytes"] += n - pos
                return
            stats["skipped_bytes"] += c - 8 - pos
            pos = c - 8
            continue
        end = pos + 8 + flen
        if end > n:
            stats["truncated_frames"] += 1
            stats["truncated_bytes"] += n - pos
            return
        last_ts = ts
        stats["frames"] += 1
        stats["frame_bytes"] += end - pos
        yield ts, mid, data[pos + 8 : end]
        pos = end
    stats["trailing_bytes"] += n - pos


def iter_tlog_frames(
    data: bytes, wanted: frozenset[int] | None = None, stats: dict[str, int] | None = None
) -> Iterator[tuple[float, int, bytes]]:
    """Yields ``(receive_time_s, msg_id, frame_bytes)``; ids not in ``wanted`` are skipped.

    ``stats`` gets the counters of :func:`walk_tlog` and ``truncated`` (= ``truncated_frames``).
    """
    st = stats if stats is not None else {}
    try:
        for ts, mid, frame in walk_tlog(data, st):
            if wanted is None or mid in wanted:
                yield ts * 1e-6, mid, frame
    finally:
        st["truncated"] = st.get("truncated_frames", 0)


class PymavlinkDecoded:
    """A tlog decoded with pymavlink, with the interface of ``cbefore._core.TlogDecoded``."""

    def __init__(self, data: bytes, messages: list[str] | None = None) -> None:
        info = {m["name"]: m for m in _core.tlog_messages()}
        names = list(info) if messages is None else messages
        self._info = {n: info[n] for n in names}
        ids = {int(info[n]["id"]): n for n in names}
        mav = load_dialect().MAVLink(None)
        mav.robust_parsing = True
        stats: dict[str, int] = {}
        self._decoded: list[tuple[int, int, bool, Any]] = []  # (time_us, frame, signed, msg)
        bad_crc = undecoded = 0
        first: int | None = None
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", DeprecationWarning)
            for index, (ts, mid, frame) in enumerate(walk_tlog(data, stats)):
                if first is None:
                    first = ts
                if mid not in ids:
                    undecoded += 1
                    continue
                try:
                    msg = mav.decode(bytearray(frame))
                except Exception:  # pymavlink raises MAVError on a bad CRC
                    bad_crc += 1
                    continue
                signed = frame[0] == 0xFD and bool(frame[2] & 1)
                self._decoded.append((ts, index, signed, msg))
        self._by_id: dict[int, list[tuple[int, int, bool, Any]]] = {i: [] for i in ids}
        for r in self._decoded:
            self._by_id[r[3].get_msgId()].append(r)
        self._columns: dict[str, dict[str, npt.NDArray[Any]]] = {}
        self._counters: dict[str, int | None] = {
            **stats,
            "decoded": len(self._decoded),
            "bad_crc": bad_crc,
            "undecoded": undecoded,
            "first_time_us": first,
        }

    def counters(self) -> dict[str, int | None]:
        """Frame and byte counters (same keys as the Rust decoder's)."""
        return dict(self._counters)

    def _rows(self, name: str) -> list[tuple[int, int, bool, Any]]:
        if name not in self._info:
            raise ValueError(f"message `{name}` is not decoded")
        return self._by_id[int(self._info[name]["id"])]

    def count(self, name: str) -> int:
        """Rows decoded of message ``name``."""
        return len(self._rows(name))

    def columns(self, name: str) -> dict[str, npt.NDArray[Any]]:
        """Header and field columns of message ``name`` (as ``TlogDecoded.columns``)."""
        if name in self._columns:
            return {k: v.copy() for k, v in self._columns[name].items()}
        rows = self._rows(name)
        msgs = [r[3] for r in rows]
        out: dict[str, npt.NDArray[Any]] = {
            "time_us": np.array([r[0] for r in rows], dtype=np.uint64),
            "frame": np.array([r[1] for r in rows], dtype=np.uint64),
            "sysid": np.array([m.get_srcSystem() for m in msgs], dtype=np.uint8),
            "compid": np.array([m.get_srcComponent() for m in msgs], dtype=np.uint8),
            "seq": np.array([m.get_seq() for m in msgs], dtype=np.uint8),
            "protocol": np.array([1 if m.get_msgbuf()[0] == 0xFE else 2 for m in msgs], np.uint8),
            "signed": np.array([r[2] for r in rows], dtype=bool),
        }
        for fname, mav_type, length, _offset, _ext in self._info[name]["fields"]:
            dtype = _DTYPES[mav_type]
            vals = [getattr(m, fname) for m in msgs]
            if length > 1:
                arr = np.array(vals, dtype=dtype).reshape(len(msgs), length)
            else:
                arr = np.array(vals, dtype=dtype)
            out[fname] = arr
        self._columns[name] = out
        return {k: v.copy() for k, v in out.items()}

    def rotor_speeds(
        self, sysid: int, n_motors: int | None = None, *, max_clock_age_s: float = 0.05
    ) -> dict[str, Any]:
        """The reader's pass over system ``sysid`` (as ``TlogDecoded.rotor_speeds``)."""
        asm = EscAssembler(n_motors, max_clock_age_s=max_clock_age_s)
        ts: list[float] = []
        recv_s: list[float] = []
        rows: list[npt.NDArray[np.float64]] = []
        att_t: list[float] = []
        roll: list[float] = []
        pitch: list[float] = []
        for t_us, _frame, _signed, m in self._decoded:
            if m.get_srcSystem() != sysid:
                continue
            recv = t_us * 1e-6
            mid = m.get_msgId()
            if mid == mav.MAVLINK_MSG_ID_ATTITUDE:
                att_t.append(asm.sender_time_boot(m, recv) if m.time_boot_ms else recv)
                roll.append(m.roll)
                pitch.append(m.pitch)
                continue
            if mid != mav.MAVLINK_MSG_ID_ESC_STATUS and mid not in mav.ESC_TELEMETRY_FIRST_INDEX:
                continue
            out = asm.feed(m, recv)
            if out is not None:
                ts.append(out[0])
                recv_s.append(recv)
                rows.append(out[1])
        width = rows[0].size if rows else 0
        return {
            "t_s": np.asarray(ts, dtype=np.float64),
            "recv_s": np.asarray(recv_s, dtype=np.float64),
            "rpm": np.vstack(rows) if rows else np.zeros((0, width)),
            "attitude_t_s": np.asarray(att_t, dtype=np.float64),
            "roll_rad": np.asarray(roll, dtype=np.float64),
            "pitch_rad": np.asarray(pitch, dtype=np.float64),
            "source": asm.source,
            "groups": asm.groups or [],
            "incomplete": asm.incomplete,
            "receive_time_rows": asm.receive_time_rows,
            "extrapolated_rows": asm.extrapolated_rows,
            "clock_resets": asm.clock_resets,
        }
