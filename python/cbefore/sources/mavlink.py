"""MAVLink telemetry logs (``.tlog``): :func:`read_tlog`, and :class:`TlogWriter`.

Rotor speeds come from PX4's ``ESC_STATUS`` (#291, four ESCs per message, ``index`` 0/4/8...,
sender clock ``time_usec``) or ArduPilot's ``ESC_TELEMETRY_1_TO_4`` / ``5_TO_8`` / ``9_TO_12``
(#11030-11032, no timestamp); roll and pitch from ``ATTITUDE``; arming and vehicle type from
the autopilot's ``HEARTBEAT``; ``GLOBAL_POSITION_INT`` and ``NAV_CONTROLLER_OUTPUT`` are kept
as columns for the warning kind (:data:`KEPT_MESSAGES`).

Decoding (``decoder=``): ``"rust"`` (default) walks and decodes the whole file in the Rust
crate ``cbefore-mavlink`` (``cbefore._core.decode_tlog``; layouts and CRC_EXTRA generated from
the MAVLink XML, including ``cbefore/dialects/cbefore.xml``) and runs the rotor-speed assembly
there too; ``"pymavlink"`` walks the file in Python and decodes each needed frame with the
module pymavlink's generator makes from the dialect (:func:`load_dialect`), the reference the
Rust path is tested against message for message. Both give the same log.

Time source: the monitor is driven by the *sender's* clock (``ESC_STATUS.time_usec``; for
ESC_TELEMETRY, which has no timestamp, the ``time_boot_ms`` of the ATTITUDE sent in the same
burst plus the receive-time difference), anchored to receive time (:class:`EscAssembler`, the
assembler of both paths and of the live daemon). See docs/readers.md.
"""

from __future__ import annotations

import os
import struct
from pathlib import Path
from typing import Any, Literal, Protocol

import numpy as np
import numpy.typing as npt

from cbefore import _core
from cbefore import mavlink_ids as mav
from cbefore.errors import LogReadError
from cbefore.sources._dialect import DIALECT_NAME, cache_dir, load_dialect
from cbefore.sources._esc import EscAssembler
from cbefore.sources._tlog_pymavlink import PymavlinkDecoded, iter_tlog_frames
from cbefore.sources.base import RotorSpeedLog, check_rows

__all__ = [
    "DECODERS",
    "DIALECT_NAME",
    "KEPT_MESSAGES",
    "TLOG_MESSAGES",
    "EscAssembler",
    "TlogWriter",
    "cache_dir",
    "iter_tlog_frames",
    "load_dialect",
    "read_tlog",
]

_ESC_MESSAGES = [
    "ESC_STATUS",
    "ESC_TELEMETRY_1_TO_4",
    "ESC_TELEMETRY_5_TO_8",
    "ESC_TELEMETRY_9_TO_12",
]
#: Messages whose columns the log keeps (``RotorSpeedLog.messages``): the autopilot's vertical
#: state for the warning kind (:func:`cbefore.flyaway_kind.tlog_vertical_track`), decoded in
#: the same pass as the rotor speeds.
KEPT_MESSAGES = ["GLOBAL_POSITION_INT", "NAV_CONTROLLER_OUTPUT"]
#: The messages the reader decodes (all others are counted, not decoded).
TLOG_MESSAGES = ["HEARTBEAT", "ATTITUDE", *_ESC_MESSAGES, *KEPT_MESSAGES]
#: ``decoder=`` choices of :func:`read_tlog`.
DECODERS = ("rust", "pymavlink")

_AUTOPILOT_NAMES = {"ARDUPILOTMEGA": "ardupilotmega", "PX4": "px4", "GENERIC": "generic"}


class _Decoded(Protocol):
    """What both decoders offer (``_core.TlogDecoded``, :class:`PymavlinkDecoded`)."""

    def counters(self) -> dict[str, int | None]: ...
    def columns(self, name: str) -> dict[str, npt.NDArray[Any]]: ...
    def rotor_speeds(
        self, sysid: int, n_motors: int | None = None, *, max_clock_age_s: float = 0.05
    ) -> dict[str, Any]: ...


def _vehicle(path: Path, types: list[int], autopilot: int | None) -> tuple[int | None, str]:
    """(MAV_TYPE, autopilot name) of the vehicle's heartbeats; raises for non-multirotors."""
    if not types or autopilot is None:
        return None, "unknown"
    mtype = max(set(types), key=types.count)
    names = {getattr(mav, f"MAV_AUTOPILOT_{k}"): v for k, v in _AUTOPILOT_NAMES.items()}
    ap = names.get(autopilot, f"autopilot#{autopilot}")
    if mtype != mav.MAV_TYPE_GENERIC and mtype not in mav.MULTIROTOR_MOTORS:
        name = mav.enum_name("MAV_TYPE", mtype) or f"#{mtype}"
        raise LogReadError(
            path,
            f"vehicle is MAV_TYPE_{name} ({mtype}), not a multirotor; cbefore monitors "
            "multirotors only (quad/hexa/octo/tri/deca/dodeca)",
        )
    return mtype, ap


def _esc_system(dec: _Decoded) -> int | None:
    """System id of the file's first ESC message."""
    first: tuple[int, int] | None = None
    for name in _ESC_MESSAGES:
        c = dec.columns(name)
        if c["frame"].size and (first is None or int(c["frame"][0]) < first[0]):
            first = (int(c["frame"][0]), int(c["sysid"][0]))
    return None if first is None else first[1]


def read_tlog(
    path: str | os.PathLike[str], *, decoder: Literal["rust", "pymavlink"] = "rust"
) -> list[RotorSpeedLog]:
    """Reads a MAVLink telemetry log into one :class:`RotorSpeedLog`.

    ``decoder``: ``"rust"`` (fast, default) or ``"pymavlink"`` (the reference; see the module
    doc). Both give the same log, counters and metadata (``meta["decoder"]`` names it).
    """
    p = Path(path)
    if decoder not in DECODERS:
        raise ValueError(f"decoder must be one of {DECODERS}, got {decoder!r}")
    try:
        data = p.read_bytes()
    except OSError as e:
        raise LogReadError(p, f"cannot read: {e.strerror}") from e
    if not data:
        raise LogReadError(p, "empty file")
    dec: _Decoded
    if decoder == "rust":
        dec = _core.decode_tlog(data, TLOG_MESSAGES)
    else:
        dec = PymavlinkDecoded(data, TLOG_MESSAGES)
    del data
    return [_build_log(p, dec, decoder)]


def _build_log(p: Path, dec: _Decoded, decoder: str) -> RotorSpeedLog:
    counters = dec.counters()
    frames = int(counters["frames"] or 0)
    if frames == 0:
        raise LogReadError(p, "not a MAVLink tlog (no valid frames)")
    esc_sys = _esc_system(dec)
    if esc_sys is None:
        raise LogReadError(
            p,
            f"no rotor speeds: no ESC_STATUS or ESC_TELEMETRY_* messages in {frames} "
            "frames (ArduPilot: set SIM_VIB_MOT_MAX/ESC telemetry and stream ESC_TELEMETRY; "
            "PX4: stream ESC_STATUS)",
        )
    hb = dec.columns("HEARTBEAT")
    vehicle = (
        (hb["sysid"] == esc_sys)
        & (hb["autopilot"] != mav.MAV_AUTOPILOT_INVALID)
        & ~np.isin(hb["type"], sorted(mav.NON_VEHICLE_TYPES))
    )
    types = [int(t) for t in hb["type"][vehicle]]
    autopilots = hb["autopilot"][vehicle]
    mtype, autopilot = _vehicle(p, types, int(autopilots[0]) if autopilots.size else None)
    n_motors = mav.MULTIROTOR_MOTORS.get(mtype) if mtype is not None else None
    rs = dec.rotor_speeds(esc_sys, n_motors)
    t_s: npt.NDArray[np.float64] = rs["t_s"]
    if t_s.size == 0:
        raise LogReadError(p, "ESC messages present but no complete rotor-speed vector")
    rpm: npt.NDArray[np.float64] = rs["rpm"]
    trimmed = 0
    if n_motors is None:
        # unknown vehicle type: drop trailing never-used slots of the last ESC group
        while rpm.shape[1] > 1 and not np.any(rpm[:, -1]) and np.any(rpm[:, :-1]):
            rpm = rpm[:, :-1]
            trimmed += 1
    # origin: seconds from the log's first message, monitor clock anchored at the first row
    first_recv = int(counters["first_time_us"] or 0) * 1e-6
    t_log = rs["recv_s"] - first_recv
    shift = t_s[0] - t_log[0]
    t_s = t_s - shift
    check_rows(p, t_s, rpm, "tlog")
    attitude = None
    if rs["attitude_t_s"].size:
        attitude = (
            rs["attitude_t_s"] - shift,
            np.degrees(rs["roll_rad"]),
            np.degrees(rs["pitch_rad"]),
        )
    armed = None
    if types:
        hb_log = hb["time_us"][vehicle].astype(np.float64) * 1e-6 - first_recv
        hb_t = np.interp(hb_log, t_log, t_s) if t_s.size > 1 else hb_log
        armed = (hb_t, (hb["base_mode"][vehicle] & mav.MAV_MODE_FLAG_SAFETY_ARMED) != 0)
    source = rs["source"]
    motor_order = {"ardupilotmega": "ardupilot", "px4": "px4"}.get(autopilot, "unknown")
    if motor_order == "unknown" and source is not None:
        motor_order = "ardupilot" if source == "ESC_TELEMETRY" else "px4"
    meta: dict[str, Any] = {
        "firmware": autopilot,
        "vehicle_type": (mav.enum_name("MAV_TYPE", mtype) or str(mtype))
        if mtype is not None
        else None,
        "system_id": esc_sys,
        "rpm_message": source,
        "time_source": (
            "sender: ESC_STATUS.time_usec"
            if source == "ESC_STATUS"
            else "sender: time_boot_ms of the ATTITUDE sent in the same pass"
        ),
        "receive_time_rows": rs["receive_time_rows"],
        "extrapolated_time_rows": rs["extrapolated_rows"],
        "clock_resets": rs["clock_resets"],
        "incomplete_vectors": rs["incomplete"],
        "trimmed_unused_slots": trimmed,
        "frames": frames,
        "bad_frames": counters["bad_crc"],
        "skipped_bytes": counters["skipped_bytes"],
        "truncated_frames": counters["truncated_frames"],
        "decoder": decoder,
    }
    kept = {}
    for name in KEPT_MESSAGES:
        cols = dec.columns(name)
        cols["t_log_s"] = cols["time_us"].astype(np.float64) * 1e-6 - first_recv
        kept[name] = cols
    return RotorSpeedLog(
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
        messages=kept,
    )


_TS = struct.Struct(">Q")


class TlogWriter:
    """Writes a tlog (8-byte big-endian receive time in us + MAVLink 2 frame) with the dialect.

    ``writer.send(msg, t_s)`` with ``msg`` from ``writer.mav.<name>_encode(...)``; used by the
    tests, the benchmark and simulators.
    """

    def __init__(self, fh: Any, src_system: int = 1, src_component: int = 1) -> None:
        self.fh = fh
        self.mav = load_dialect().MAVLink(None, srcSystem=src_system, srcComponent=src_component)

    def send(self, msg: Any, t_s: float) -> None:
        """Appends ``msg`` stamped with receive time ``t_s`` (seconds)."""
        self.fh.write(_TS.pack(round(t_s * 1e6)) + msg.pack(self.mav))
