"""The autopilot's rate-controller parameters as the daemon sees them on the link.

A controller-induced LOC usually follows a tuning change, and the autopilot reports every
parameter change as PARAM_VALUE on all its links (ArduPilot and PX4 both do), so the daemon can
know which allowlisted parameter changed, when, and what it was before.

:class:`ParamTracker` keeps, for the allowlisted names only:

* the current value (and MAV_PARAM_TYPE) of each parameter, read at connect with
  PARAM_REQUEST_READ (:meth:`ParamTracker.requests`) and updated from every PARAM_VALUE;
* the time of the last change that someone else made (the daemon's own reverts are not
  changes that open a protection window);
* the *known-good* values: the values in place while the monitor has been ``nominal`` (or
  said ``flat_signal``: quantised rpm of a calm vehicle, SITL's hover) for
  ``good_after_s`` without a change in between, and at least ``hold_s`` (the protection
  window) after the last change. A change restarts the nominal clock, so a value becomes known
  good only after it was flown nominally for ``good_after_s``; and while a change is recent
  enough to be acted on, the values before it stay the ones to go back to.

Times are seconds of the monitor's clock (the autopilot's, :class:`cbefore.daemon.clock.
SenderTimer`), passed in, so that a SITL run at ``--speedup`` keeps their meaning; a change
heard before the telemetry clock runs has time ``-inf`` (never recent).
"""

from __future__ import annotations

import fnmatch
import math
import struct
from dataclasses import dataclass

__all__ = [
    "ARDUPILOT_RATE_PARAMS",
    "PX4_RATE_PARAMS",
    "ParamChange",
    "ParamTracker",
    "default_params",
    "same_value",
]

#: ArduCopter rate controllers (roll, pitch, yaw): gains, feed-forward, filters; and the gyro
#: filter. The recipes that crash SITL change these (../shared/sitl/README.md).
ARDUPILOT_RATE_PARAMS: tuple[str, ...] = (
    *(
        f"ATC_RAT_{axis}_{term}"
        for axis in ("RLL", "PIT", "YAW")
        for term in ("P", "I", "D", "FF", "FLTE", "FLTD", "FLTT")
    ),
    "INS_GYRO_FILTER",
)
#: PX4 multicopter rate controllers (roll, pitch, yaw): gains, feed-forward and the overall gain;
#: and the gyro low-pass (as INS_GYRO_FILTER above: a lowered cutoff with a raised rate P
#: crashes the PX4 SIH, tests/test_sitl_px4_protect.py, and reverting only the gains leaves
#: the lag in place).
PX4_RATE_PARAMS: tuple[str, ...] = (
    *(
        f"MC_{axis}RATE_{term}"
        for axis in ("ROLL", "PITCH", "YAW")
        for term in ("P", "I", "D", "FF", "K")
    ),
    "IMU_GYRO_CUTOFF",
)


def default_params(kind: str) -> tuple[str, ...]:
    """The default allowlist of an autopilot ``kind`` (``px4``; anything else: ArduPilot)."""
    return PX4_RATE_PARAMS if kind == "px4" else ARDUPILOT_RATE_PARAMS


def _f32(x: float) -> float:
    return float(struct.unpack("<f", struct.pack("<f", x))[0])


def same_value(a: float, b: float) -> bool:
    """True when ``a`` and ``b`` are the same parameter value as MAVLink carries it (float32)."""
    fa, fb = _f32(a), _f32(b)
    return fa == fb or abs(fa - fb) <= 1e-6 * max(1.0, abs(fb))


@dataclass(frozen=True)
class ParamChange:
    """A PARAM_VALUE that changed an allowlisted parameter (``old`` None: its first reading)."""

    name: str
    old: float | None
    new: float
    mono: float
    own: bool  # the daemon's own PARAM_SET (a revert), not someone else's change


class ParamTracker:
    """Current, last-changed and known-good values of the allowlisted parameters (module doc).

    ``allow`` holds exact names and ``fnmatch`` patterns (``ATC_RAT_*``); exact names are the
    ones requested at connect, patterns only match what the autopilot reports.
    """

    def __init__(self, allow: tuple[str, ...], good_after_s: float, hold_s: float = 0.0) -> None:
        self.allow = allow
        self.hold_s = hold_s
        self.exact = tuple(a for a in allow if not any(c in a for c in "*?["))
        self.good_after_s = good_after_s
        self.values: dict[str, float] = {}
        self.types: dict[str, int] = {}
        self.good: dict[str, float] = {}
        self.good_since: float | None = None  # when the current known-good set was taken
        self.last_change: float | None = None  # someone else's last change, local time
        self._nominal_since: float | None = None

    def allowed(self, name: str) -> bool:
        """True when ``name`` is on the allowlist."""
        return name in self.exact or any(fnmatch.fnmatchcase(name, a) for a in self.allow)

    def missing(self) -> list[str]:
        """Exact allowlisted names with no value read yet (to request)."""
        return [n for n in self.exact if n not in self.values]

    def on_value(
        self, name: str, value: float, ptype: int, now: float, own: bool = False
    ) -> ParamChange | None:
        """A PARAM_VALUE of ``name``: the change it makes, or None (not allowlisted, not a
        number, or the same value again)."""
        if not self.allowed(name) or not math.isfinite(value):
            return None
        old = self.values.get(name)
        self.types[name] = ptype
        if old is not None and same_value(old, value):
            return None
        self.values[name] = value
        if old is None:  # first reading: the value in place at connect
            return ParamChange(name, None, value, now, own)
        if not own:
            self.last_change = now
            if self._nominal_since is not None:
                self._nominal_since = now  # the new value must be flown nominally first
        return ParamChange(name, old, value, now, own)

    def on_state(self, state: str, reason: str | None, now: float) -> bool:
        """The daemon's state at ``now``; True when the known-good values were taken (the
        monitor has been nominal for ``good_after_s`` since the last change)."""
        if state != "nominal" and reason != "flat_signal":
            self._nominal_since = None
            return False
        if self._nominal_since is None:
            self._nominal_since = now
        if now - self._nominal_since < self.good_after_s or not self.values:
            return False
        if self.last_change is not None and now - self.last_change < self.hold_s:
            return False
        if self.good != self.values:
            self.good = dict(self.values)
            self.good_since = now
            return True
        return False

    def nominal_for(self, now: float) -> float:
        """How long the monitor has been nominal without a change, s (0 when it is not)."""
        return 0.0 if self._nominal_since is None else now - self._nominal_since

    def changed_since_good(self) -> dict[str, tuple[float, float]]:
        """name -> (known-good value, current value) of every parameter that differs."""
        return {
            n: (g, self.values[n])
            for n, g in self.good.items()
            if n in self.values and not same_value(g, self.values[n])
        }
