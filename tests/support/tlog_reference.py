"""The tlog reader as it was before the Rust decoder (main at 5dd4b4d), kept verbatim.

The reference of tests/test_tlog_decoder.py: the pure-Python frame walk, pymavlink decoding and
ESC assembler that ``cbefore.sources.mavlink.read_tlog`` replaced; both of its decoders must
give the same logs, counters and errors as this. Only the module docstring, the exports and
``TlogWriter`` (unchanged in the package) differ from the original file.
"""

from __future__ import annotations

import math
import os
import struct
import warnings
from collections import deque
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from cbefore import mavlink_ids as mav
from cbefore.errors import LogReadError
from cbefore.sources._dialect import load_dialect
from cbefore.sources.base import FloatArray, RotorSpeedLog, check_rows

__all__ = ["EscAssembler", "SenderClock", "iter_tlog_frames", "read_tlog"]


class SenderClock:
    """Maps one sender clock onto a continuous clock anchored to receive time.

    The first sender time is anchored to its receive time; afterwards ``out = sender + offset``.
    A jump back by more than ``reset_s`` or forward by more than ``reset_s`` beyond the receive
    clock's advance re-anchors (counted in ``resets``).
    """

    def __init__(self, reset_s: float = 1.0) -> None:
        self.reset_s = reset_s
        self.offset: float | None = None
        self.last_sender: float | None = None
        self.last_recv: float | None = None
        self.last_out: float | None = None
        self.resets = 0

    def map(self, sender_s: float, recv_s: float) -> float:
        """The continuous time of a message stamped ``sender_s`` and received at ``recv_s``."""
        if self.offset is None or self.last_sender is None or self.last_recv is None:
            self.offset = recv_s - sender_s
        else:
            d_sender = sender_s - self.last_sender
            d_recv = recv_s - self.last_recv
            if d_sender < -self.reset_s or d_sender > max(d_recv, 0.0) + self.reset_s * 10:
                self.resets += 1
                base = self.last_out if self.last_out is not None else recv_s
                self.offset = base + max(d_recv, 0.0) - sender_s
        self.last_sender = sender_s
        self.last_recv = recv_s
        out = sender_s + self.offset
        self.last_out = out
        return out


@dataclass
class _Pending:
    key: object = None
    groups: dict[int, list[float]] = field(default_factory=dict)
    t: float = 0.0


class EscAssembler:
    """Assembles full rotor-speed vectors from decoded pymavlink messages.

    Feed every message (with its receive time, seconds) to :meth:`feed`; it returns
    ``(t_s, rpm)`` when a message completes a vector (all ESC groups of one time), else None.
    ``t_s`` is on the sender's clock anchored to receive time (module docstring). ATTITUDE messages
    are used as the sender clock of ESC_TELEMETRY (which has none).

    ``n_motors``: when known (e.g. from the HEARTBEAT's MAV_TYPE) vectors have that length;
    when None the ESC groups are learned from the first cycle (the first vector is skipped)
    and vectors have 4 entries per group (unused slots of the last group read 0).
    """

    def __init__(self, n_motors: int | None = None, *, max_clock_age_s: float = 0.05) -> None:
        if n_motors is not None and not 1 <= n_motors <= 64:
            raise ValueError(f"n_motors must be 1..64, got {n_motors}")
        self.n_motors = n_motors
        self.max_clock_age_s = max_clock_age_s
        self._groups: list[int] | None = (
            list(range(0, n_motors, 4)) if n_motors is not None else None
        )
        self._seen: set[int] = set()
        self._pending = _Pending()
        self.usec_clock = SenderClock()
        self.boot_clock = SenderClock()
        self._boot_last: tuple[float, float] | None = None  # (mapped time, recv time)
        self._boot_queue: deque[tuple[float, float]] = deque(maxlen=8)
        self.source: str | None = None  # "ESC_STATUS" or "ESC_TELEMETRY"
        self.emitted = 0
        self.incomplete = 0
        self.receive_time_rows = 0
        self.extrapolated_rows = 0

    @property
    def groups(self) -> list[int] | None:
        """First-ESC index of each group (known after the first cycle)."""
        return self._groups

    def sender_time_boot(self, msg: Any, recv_s: float) -> float:
        """Maps a ``time_boot_ms`` message (ATTITUDE...) onto the continuous clock."""
        t = self.boot_clock.map(float(msg.time_boot_ms) * 1e-3, recv_s)
        self._boot_queue.append((t, recv_s))
        return t

    def _esc_telemetry_time(self, recv_s: float) -> float:
        """Sender time of an ESC_TELEMETRY message (which carries none).

        ArduPilot sends it right after the ATTITUDE of the same scheduler pass; in bursts two
        ATTITUDEs may precede their two ESC messages. So each ESC message takes the oldest
        unused ATTITUDE of the latest burst (FIFO; entries more than ``_BURST_S`` older than the
        newest are stale) and its time plus at most ``_PAIR_S`` (a later receipt is transport
        delay, not sender time), else the last used one extrapolated by receive time, else the
        receive time itself (counted in ``receive_time_rows``).
        """
        q = self._boot_queue
        if q:
            newest = q[-1][1]
            while q and q[0][1] < newest - _BURST_S:
                q.popleft()
        if q and 0 <= recv_s - q[0][1] <= self.max_clock_age_s:
            # its ATTITUDE: sent in the same pass, so later receipt is transport delay
            self._boot_last = q.popleft()
            return self._boot_last[0] + min(recv_s - self._boot_last[1], _PAIR_S)
        q.clear()
        if self._boot_last is not None and 0 <= recv_s - self._boot_last[1] <= (
            self.max_clock_age_s
        ):
            self.extrapolated_rows += 1
            return self._boot_last[0] + (recv_s - self._boot_last[1])
        self.receive_time_rows += 1
        return recv_s

    def feed(self, msg: Any, recv_s: float) -> tuple[float, FloatArray] | None:
        """Feeds one decoded message; returns a completed ``(t_s, rpm)`` or None."""
        mid = msg.get_msgId()
        if mid == mav.MAVLINK_MSG_ID_ESC_STATUS:
            tu = int(msg.time_usec)
            if tu > 0:
                t = self.usec_clock.map(tu * 1e-6, recv_s)
            else:
                t = recv_s
                self.receive_time_rows += 1
            return self._add("ESC_STATUS", int(msg.index), list(msg.rpm), t, key=tu or recv_s)
        first = mav.ESC_TELEMETRY_FIRST_INDEX.get(mid)
        if first is not None:
            t = self._esc_telemetry_time(recv_s)
            return self._add("ESC_TELEMETRY", first, list(msg.rpm), t, key=None)
        if mid == mav.MAVLINK_MSG_ID_ATTITUDE and getattr(msg, "time_boot_ms", 0):
            self.sender_time_boot(msg, recv_s)
        return None

    def _add(
        self, source: str, index: int, rpm: list[float], t: float, key: object
    ) -> tuple[float, FloatArray] | None:
        if self.source is None:
            self.source = source
        elif source != self.source:
            return None  # a second ESC stream of another kind is ignored
        if index % 4 or index < 0 or index > 60:
            return None
        p = self._pending
        new_vector = bool(p.groups) and (index in p.groups or (key is not None and key != p.key))
        if new_vector:
            if self._groups is None:
                # learning: the first cycle defines the groups
                self._groups = sorted(p.groups)
            else:
                self.incomplete += 1
            self._pending = p = _Pending()
        p.key = key
        p.groups[index] = [float(v) for v in rpm]
        p.t = t
        if self._groups is not None and all(g in p.groups for g in self._groups):
            vec: list[float] = []
            for g in self._groups:
                vec.extend(p.groups[g])
            n = self.n_motors if self.n_motors is not None else len(vec)
            self._pending = _Pending()
            self.emitted += 1
            return p.t, np.asarray(vec[:n], dtype=np.float64)
        return None


_BURST_S = 0.002
_PAIR_S = 0.0005
_TS = struct.Struct(">Q")


def iter_tlog_frames(
    data: bytes, wanted: frozenset[int] | None = None, stats: dict[str, int] | None = None
) -> Iterator[tuple[float, int, bytes]]:
    """Yields ``(receive_time_s, msg_id, frame_bytes)`` of a tlog's frames.

    A tlog is a sequence of 8-byte big-endian microsecond receive timestamps each followed by
    one MAVLink 1 (0xFE) or 2 (0xFD) frame. Frames of ids not in ``wanted`` are skipped without
    decoding. Garbage is skipped by resynchronising on the next plausible frame (counted in
    ``stats["skipped_bytes"]``); a truncated last frame is counted in ``stats["truncated"]``.
    """
    st = stats if stats is not None else {}
    st.setdefault("skipped_bytes", 0)
    st.setdefault("truncated", 0)
    st.setdefault("frames", 0)
    n = len(data)
    pos = 0
    last_ts: int | None = None
    while pos + 9 <= n:
        magic = data[pos + 8]
        ts = _TS.unpack_from(data, pos)[0]
        ok_ts = last_ts is None or abs(ts - last_ts) < 86_400_000_000
        if magic == 0xFD and pos + 18 <= n and ok_ts:
            ln = data[pos + 9]
            signed = data[pos + 10] & 1
            flen = 12 + ln + (13 if signed else 0)
            mid = data[pos + 15] | (data[pos + 16] << 8) | (data[pos + 17] << 16)
        elif magic == 0xFE and pos + 14 <= n and ok_ts:
            ln = data[pos + 9]
            flen = 8 + ln
            mid = data[pos + 13]
        else:
            # resynchronise: next 0xFD/0xFE that follows a timestamp near the last one
            nxt = pos + 1
            while True:
                a = data.find(b"\xfd", nxt)
                b = data.find(b"\xfe", nxt)
                cands = [c for c in (a, b) if c >= 0]
                if not cands:
                    st["skipped_bytes"] += n - pos
                    return
                c = min(cands)
                if c - 8 >= pos + 1:
                    t2 = _TS.unpack_from(data, c - 8)[0]
                    if last_ts is None or abs(t2 - last_ts) < 86_400_000_000:
                        break
                nxt = c + 1
            st["skipped_bytes"] += c - 8 - pos
            pos = c - 8
            continue
        end = pos + 8 + flen
        if end > n:
            st["truncated"] += 1
            return
        last_ts = ts
        st["frames"] += 1
        if wanted is None or mid in wanted:
            yield ts * 1e-6, mid, data[pos + 8 : end]
        pos = end


def _vehicle_from_heartbeats(path: Path, hbs: list[tuple[float, Any]]) -> tuple[int | None, str]:
    """(MAV_TYPE, autopilot name) of the vehicle's heartbeats; raises for non-multirotors."""
    types = [int(m.type) for _, m in hbs]
    if not types:
        return None, "unknown"
    mtype = max(set(types), key=types.count)
    autopilots = {
        mav.MAV_AUTOPILOT_ARDUPILOTMEGA: "ardupilotmega",
        mav.MAV_AUTOPILOT_PX4: "px4",
        mav.MAV_AUTOPILOT_GENERIC: "generic",
    }
    ap = autopilots.get(int(hbs[0][1].autopilot), f"autopilot#{int(hbs[0][1].autopilot)}")
    if mtype != mav.MAV_TYPE_GENERIC and mtype not in mav.MULTIROTOR_MOTORS:
        name = mav.enum_name("MAV_TYPE", mtype) or f"#{mtype}"
        raise LogReadError(
            path,
            f"vehicle is MAV_TYPE_{name} ({mtype}), not a multirotor; cbefore monitors "
            "multirotors only (quad/hexa/octo/tri/deca/dodeca)",
        )
    return mtype, ap


def read_tlog(path: str | os.PathLike[str]) -> list[RotorSpeedLog]:
    """Reads a MAVLink telemetry log into one :class:`RotorSpeedLog`."""
    p = Path(path)
    try:
        data = p.read_bytes()
    except OSError as e:
        raise LogReadError(p, f"cannot read: {e.strerror}") from e
    if not data:
        raise LogReadError(p, "empty file")
    mod = load_dialect()
    parser = mod.MAVLink(None)
    parser.robust_parsing = True
    wanted = {
        mav.MAVLINK_MSG_ID_HEARTBEAT,
        mav.MAVLINK_MSG_ID_ATTITUDE,
        mav.MAVLINK_MSG_ID_ESC_STATUS,
        *mav.ESC_TELEMETRY_FIRST_INDEX,
    }
    stats: dict[str, int] = {}
    decoded: list[tuple[float, Any]] = []
    bad_crc = 0
    first_recv: float | None = None
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        for recv, _mid, frame in iter_tlog_frames(data, None, stats):
            if first_recv is None:
                first_recv = recv
            if _mid not in wanted:
                continue
            try:
                msg = parser.decode(bytearray(frame))
            except Exception:  # pymavlink raises MAVError / struct.error on corrupt frames
                bad_crc += 1
                continue
            decoded.append((recv, msg))
    if stats["frames"] == 0:
        raise LogReadError(p, "not a MAVLink tlog (no valid frames)")
    esc_sys = next(
        (
            m.get_srcSystem()
            for _, m in decoded
            if m.get_msgId() == mav.MAVLINK_MSG_ID_ESC_STATUS
            or m.get_msgId() in mav.ESC_TELEMETRY_FIRST_INDEX
        ),
        None,
    )
    if esc_sys is None:
        raise LogReadError(
            p,
            f"no rotor speeds: no ESC_STATUS or ESC_TELEMETRY_* messages in {stats['frames']} "
            "frames (ArduPilot: set SIM_VIB_MOT_MAX/ESC telemetry and stream ESC_TELEMETRY; "
            "PX4: stream ESC_STATUS)",
        )
    hbs = [
        (t, m)
        for t, m in decoded
        if m.get_msgId() == mav.MAVLINK_MSG_ID_HEARTBEAT
        and m.get_srcSystem() == esc_sys
        and int(m.autopilot) != mav.MAV_AUTOPILOT_INVALID
        and int(m.type) not in mav.NON_VEHICLE_TYPES
    ]
    mtype, autopilot = _vehicle_from_heartbeats(p, hbs)
    n_motors = mav.MULTIROTOR_MOTORS.get(mtype) if mtype is not None else None
    asm = EscAssembler(n_motors)
    ts: list[float] = []
    tlog: list[float] = []
    rows: list[FloatArray] = []
    att_t: list[float] = []
    att_r: list[float] = []
    att_p: list[float] = []
    for recv, m in decoded:
        if m.get_srcSystem() != esc_sys:
            continue
        mid = m.get_msgId()
        if mid == mav.MAVLINK_MSG_ID_ATTITUDE:
            att_t.append(asm.sender_time_boot(m, recv) if m.time_boot_ms else recv)
            att_r.append(math.degrees(m.roll))
            att_p.append(math.degrees(m.pitch))
            continue
        out = asm.feed(m, recv)
        if out is not None:
            ts.append(out[0])
            tlog.append(recv)
            rows.append(out[1])
    if not rows:
        raise LogReadError(p, "ESC messages present but no complete rotor-speed vector")
    assert first_recv is not None
    t_s = np.asarray(ts, dtype=np.float64)
    rpm = np.vstack(rows)
    trimmed = 0
    if n_motors is None:
        # unknown vehicle type: drop trailing never-used slots of the last ESC group
        while rpm.shape[1] > 1 and not np.any(rpm[:, -1]) and np.any(rpm[:, :-1]):
            rpm = rpm[:, :-1]
            trimmed += 1
    # origin: seconds from the log's first message, monitor clock anchored at the first row
    t_log = np.asarray(tlog, dtype=np.float64) - first_recv
    shift = t_s[0] - t_log[0]
    t_s = t_s - shift
    check_rows(p, t_s, rpm, "tlog")
    attitude = None
    if att_t:
        attitude = (
            np.asarray(att_t, dtype=np.float64) - shift,
            np.asarray(att_r, dtype=np.float64),
            np.asarray(att_p, dtype=np.float64),
        )
    armed = None
    if hbs:
        hb_log = np.asarray([t for t, _ in hbs], dtype=np.float64) - first_recv
        hb_t = np.interp(hb_log, t_log, t_s) if t_s.size > 1 else hb_log
        armed = (
            hb_t,
            np.asarray(
                [bool(int(m.base_mode) & mav.MAV_MODE_FLAG_SAFETY_ARMED) for _, m in hbs],
                dtype=bool,
            ),
        )
    motor_order = {"ardupilotmega": "ardupilot", "px4": "px4"}.get(autopilot, "unknown")
    if motor_order == "unknown" and asm.source is not None:
        motor_order = "ardupilot" if asm.source == "ESC_TELEMETRY" else "px4"
    meta: dict[str, Any] = {
        "firmware": autopilot,
        "vehicle_type": (mav.enum_name("MAV_TYPE", mtype) or str(mtype))
        if mtype is not None
        else None,
        "system_id": esc_sys,
        "rpm_message": asm.source,
        "time_source": (
            "sender: ESC_STATUS.time_usec"
            if asm.source == "ESC_STATUS"
            else "sender: time_boot_ms of the ATTITUDE sent in the same pass"
        ),
        "receive_time_rows": asm.receive_time_rows,
        "extrapolated_time_rows": asm.extrapolated_rows,
        "clock_resets": asm.usec_clock.resets + asm.boot_clock.resets,
        "incomplete_vectors": asm.incomplete,
        "trimmed_unused_slots": trimmed,
        "frames": stats["frames"],
        "bad_frames": bad_crc,
        "skipped_bytes": stats["skipped_bytes"],
        "truncated_frames": stats["truncated"],
    }
    return [
        RotorSpeedLog(
            path=str(p),
            format="tlog",
            index=0,
            t_s=t_s,
            rpm=rpm,
            motor_order=motor_order,
            attitude=attitude,
            armed=armed,
            meta=meta,
            t_log_s=t_log,
        )
    ]
