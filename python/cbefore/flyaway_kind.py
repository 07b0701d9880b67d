"""The kind of a warning: a flyaway or a loss of control, from the vehicle's vertical state.

The monitor warns of a loss of control (``forecast``/``loc``) from rotor speeds alone; it does
not know *which* failure is coming. A flyaway (issue 17; the data sets' label: 3 m above the
commanded altitude) is the vehicle climbing away from the altitude it was told to hold, which
the autopilot itself reports over MAVLink and the rotor speeds do not say reliably (measured
in ``benches/flyaway_kind_study.py``, docs/results/flyaway_kind.md: the flyaway profile's
signal pairs do not separate the kinds on SITL, the climb does). So the rule lives here, once,
on the vehicle state the core never sees, and replay, evaluate and the daemon use it alike:

* :class:`VerticalState`: the altitude above the commanded one (ArduPilot
  ``NAV_CONTROLLER_OUTPUT.alt_error`` is commanded minus current, so ``-alt_error``) and the
  climb rate (``-GLOBAL_POSITION_INT.vz``, or ``VFR_HUD.climb``), either unknown (None/NaN);
* :func:`warning_kind`: ``flyaway`` when the vehicle is at least
  :data:`FLYAWAY_ABOVE_TARGET_M` above its commanded altitude while climbing at least
  :data:`FLYAWAY_CLIMB_MPS`, or, without a commanded altitude, climbing at least
  :data:`FLYAWAY_CLIMB_ONLY_MPS`; else ``loc`` (a warning of unknown kind stays a LOC warning:
  the rule only ever adds the flyaway word, never hides a warning);
* :class:`VerticalTracker`: the daemon's latest vertical state from those messages, dropped
  when older than :data:`VERTICAL_MAX_AGE_S`;
* :func:`tlog_vertical_track`: the same messages of a recorded tlog on the reader's ``t_s``
  clock, for replay and the offline measurements.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from cbefore.sources.base import RotorSpeedLog

__all__ = [
    "FLYAWAY_ABOVE_TARGET_M",
    "FLYAWAY_CLIMB_MPS",
    "FLYAWAY_CLIMB_ONLY_MPS",
    "KINDS",
    "VERTICAL_MAX_AGE_S",
    "VERTICAL_MESSAGES",
    "VerticalState",
    "VerticalTrack",
    "VerticalTracker",
    "tlog_vertical_track",
    "warning_kind",
]

FloatArray = npt.NDArray[np.float64]

#: The kinds a warning can have.
KINDS = ("loc", "flyaway")
#: Height above the commanded altitude from which a climbing vehicle is flying away, m.
FLYAWAY_ABOVE_TARGET_M = 1.0
#: Climb rate that, with the vehicle above the commanded altitude, makes a flyaway, m/s.
FLYAWAY_CLIMB_MPS = 0.5
#: Climb rate that alone (commanded altitude unknown) makes a flyaway, m/s.
FLYAWAY_CLIMB_ONLY_MPS = 2.0
#: A vertical state older than this is unknown, s (position messages come at 2-10 Hz).
VERTICAL_MAX_AGE_S = 1.0
#: The MAVLink messages the vertical state comes from.
VERTICAL_MESSAGES = ("GLOBAL_POSITION_INT", "NAV_CONTROLLER_OUTPUT", "VFR_HUD")


def _known(x: float | None) -> bool:
    return x is not None and math.isfinite(x)


@dataclass(frozen=True)
class VerticalState:
    """The vehicle's vertical state at one moment (module doc); None or NaN: unknown."""

    above_target_m: float | None
    climb_mps: float | None


def warning_kind(v: VerticalState | None) -> str:
    """``flyaway`` or ``loc``: the kind of a warning issued while the vehicle is in ``v``
    (module doc; None: nothing known, a LOC warning)."""
    if v is None or not _known(v.climb_mps):
        return "loc"
    climb = float(v.climb_mps)  # type: ignore[arg-type]
    if _known(v.above_target_m):
        above = float(v.above_target_m)  # type: ignore[arg-type]
        return "flyaway" if above >= FLYAWAY_ABOVE_TARGET_M and climb >= FLYAWAY_CLIMB_MPS else "loc"
    return "flyaway" if climb >= FLYAWAY_CLIMB_ONLY_MPS else "loc"


class VerticalTracker:
    """The latest vertical state from the autopilot's messages (:data:`VERTICAL_MESSAGES`),
    each part kept with its local receive time and forgotten after ``max_age_s``."""

    def __init__(self, max_age_s: float = VERTICAL_MAX_AGE_S) -> None:
        self.max_age_s = max_age_s
        self._above: tuple[float, float] | None = None  # (value, local time)
        self._climb: tuple[float, float] | None = None
        self.messages = 0

    def on_message(self, msg: Any, mtype: str, now: float) -> None:
        """Takes one decoded message of :data:`VERTICAL_MESSAGES` received at local ``now``."""
        self.messages += 1
        if mtype == "NAV_CONTROLLER_OUTPUT":
            self._above = (-float(msg.alt_error), now)
        elif mtype == "GLOBAL_POSITION_INT":
            self._climb = (-float(msg.vz) / 100.0, now)
        elif mtype == "VFR_HUD":
            self._climb = (float(msg.climb), now)

    def _fresh(self, part: tuple[float, float] | None, now: float) -> float | None:
        if part is None or now - part[1] > self.max_age_s or not math.isfinite(part[0]):
            return None
        return part[0]

    def state(self, now: float) -> VerticalState | None:
        """The vertical state at local ``now``, None when nothing fresh is known."""
        above, climb = self._fresh(self._above, now), self._fresh(self._climb, now)
        if above is None and climb is None:
            return None
        return VerticalState(above, climb)

    def kind(self, now: float) -> str:
        """:func:`warning_kind` of the state at ``now``."""
        return warning_kind(self.state(now))


@dataclass(frozen=True)
class VerticalTrack:
    """A recorded vertical state per position message, on the reader's ``t_s`` clock."""

    t_s: FloatArray
    above_target_m: FloatArray  # NaN where unknown
    climb_mps: FloatArray

    def at(self, t: float) -> VerticalState | None:
        """The state of the last message at or before ``t`` not older than
        :data:`VERTICAL_MAX_AGE_S` (as :class:`VerticalTracker` would hold it)."""
        i = int(np.searchsorted(self.t_s, t, side="right")) - 1
        if i < 0 or t - float(self.t_s[i]) > VERTICAL_MAX_AGE_S:
            return None
        return VerticalState(float(self.above_target_m[i]), float(self.climb_mps[i]))

    def kinds(self, t: FloatArray) -> list[str]:
        """:func:`warning_kind` at each time of ``t``."""
        return [warning_kind(self.at(float(x))) for x in t]


def tlog_vertical_track(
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
            if mtype not in VERTICAL_MESSAGES or (m.get_srcSystem(), m.get_srcComponent()) != (1, 1):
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
    return VerticalTrack(t_s, np.asarray(above, dtype=np.float64), np.asarray(climb, dtype=np.float64))
