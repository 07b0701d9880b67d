"""The tlog vertical track as it was before it used the Rust decoder (main at 1af4652).

The reference of tests/test_flyaway_kind.py: ``cbefore.flyaway_kind.tlog_vertical_track`` read
the tlog a second time with pymavlink's ``mavutil`` reader (its own frame walk and decoding);
the track it now builds from the reader's decoded columns must equal this one. Only the module
docstring, the exports and the function's name differ from the original.
"""

from __future__ import annotations

import os

import numpy as np

from cbefore.flyaway_kind import VERTICAL_MESSAGES, VerticalTrack, recent_tilt
from cbefore.sources.base import RotorSpeedLog

__all__ = ["pymavlink_vertical_track"]


def pymavlink_vertical_track(
    path: str | os.PathLike[str], log: RotorSpeedLog, commanded_alt_m: float | None = None
) -> VerticalTrack:
    """The autopilot's (system 1, component 1) vertical state in tlog ``path``, mapped from
    receive times onto ``log``'s ``t_s`` clock (``log`` is this tlog read by cbefore's reader).
    The height above the commanded altitude is ``-NAV_CONTROLLER_OUTPUT.alt_error`` when the
    tlog has it, else ``GLOBAL_POSITION_INT.relative_alt - commanded_alt_m`` when that is given
    (a recorded mission's altitude), else unknown; the climb is ``-GLOBAL_POSITION_INT.vz``."""
    from pymavlink import mavutil

    from cbefore.sources.mavlink import load_dialect

    load_dialect()
    if log.t_log_s is None:
        raise ValueError(f"{path}: the reader kept no receive times to map positions with")
    conn = mavutil.mavlink_connection(os.fspath(path), dialect="cbefore", robust_parsing=True)
    t: list[float] = []
    rel: list[float] = []
    climb: list[float] = []
    nav_t: list[float] = []
    nav_above: list[float] = []
    first: float | None = None  # the reader's record clock counts from the first message
    try:
        while (m := conn.recv_match()) is not None:
            stamp = float(m._timestamp)
            first = stamp if first is None else first
            mtype = m.get_type()
            if mtype not in VERTICAL_MESSAGES or (m.get_srcSystem(), m.get_srcComponent()) != (
                1,
                1,
            ):
                continue
            if mtype == "GLOBAL_POSITION_INT":
                t.append(stamp - first)
                rel.append(float(m.relative_alt) / 1000.0)
                climb.append(-float(m.vz) / 100.0)
            elif mtype == "NAV_CONTROLLER_OUTPUT":
                nav_t.append(stamp - first)
                nav_above.append(-float(m.alt_error))
    finally:
        conn.close()
    recv = np.asarray(t, dtype=np.float64)
    t_s = np.interp(recv, log.t_log_s, log.t_s)
    if nav_t:
        above = np.interp(recv, np.asarray(nav_t), np.asarray(nav_above))
    elif commanded_alt_m is not None:
        above = np.asarray(rel) - float(commanded_alt_m)
    else:
        above = np.full(len(t_s), np.nan)
    tilt = None
    if log.attitude is not None:
        t_att, roll, pitch = log.attitude
        tilt = recent_tilt(t_att, np.maximum(np.abs(roll), np.abs(pitch)), t_s)
    return VerticalTrack(
        t_s, np.asarray(above, dtype=np.float64), np.asarray(climb, dtype=np.float64), tilt
    )
