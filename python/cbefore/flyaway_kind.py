"""The kind of a warning: a flyaway or a loss of control (issue 17).

The monitor warns (``forecast``/``loc``) from rotor speeds; which failure is coming is a
second question, answered here once for replay, evaluate and the daemon alike (measured in
``benches/flyaway_kind_study.py``, docs/results/flyaway_kind.md). Two sources, either says
``flyaway``:

* **which signals carry the warning** (:class:`KindRule`, from the monitor's own per-signal
  posteriors): a profile's *oscillation* signals are its AR(2) signals at a lag of
  :data:`OSCILLATION_LAG_SAMPLES` sample, the indicator that resolves the fast resonance of a
  flyaway (docs/algorithm.md section 12) and stays near 0 on yaw-LOC and nominal flight. When
  their mean posterior makes at least :data:`OSCILLATION_SHARE` of the posterior at the
  window that fired, the warning is a flyaway's. A profile without such signals (the paper's
  AC1 stack) cannot say it this way;
* **the vehicle's vertical state** (:class:`VerticalState`, from the autopilot's MAVLink
  messages, which the core never sees): at least :data:`FLYAWAY_ABOVE_TARGET_M` above the
  commanded altitude (ArduPilot ``NAV_CONTROLLER_OUTPUT.alt_error`` is commanded minus
  current) while climbing at least :data:`FLYAWAY_CLIMB_MPS` (``-GLOBAL_POSITION_INT.vz`` or
  ``VFR_HUD.climb``), or climbing at least :data:`FLYAWAY_CLIMB_ONLY_MPS` whatever the
  altitude error says: on the live ArduCopter SITL flyaway ``alt_error`` stayed within 0.8 m
  while the EKF altitude rose 3.6 m above the commanded one (the position controller's target
  follows the vehicle), so it cannot veto a climb. These are the autopilot's *estimates*:
  under vibration its EKF can even believe it is below the commanded altitude while it climbs
  (measured on the recorded SITL flights). Neither counts while the vehicle was tilted
  beyond :data:`FLYAWAY_MAX_TILT_DEG` within the last :data:`UPRIGHT_S` (ATTITUDE): a crash's
  bounces climb too.

Anything else, or nothing known, is ``loc``: the rule only adds the word flyaway to a
warning, it never raises or hides one. :class:`VerticalTracker` holds the daemon's latest
vertical state; :func:`tlog_vertical_track` reads it from a recorded tlog on the reader's
``t_s`` clock.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from cbefore.sources.base import RotorSpeedLog

if TYPE_CHECKING:
    from cbefore import Profile

__all__ = [
    "FLYAWAY_ABOVE_TARGET_M",
    "FLYAWAY_CLIMB_MPS",
    "FLYAWAY_CLIMB_ONLY_MPS",
    "FLYAWAY_MAX_TILT_DEG",
    "KINDS",
    "OSCILLATION_LAG_SAMPLES",
    "OSCILLATION_SHARE",
    "UPRIGHT_S",
    "VERTICAL_MAX_AGE_S",
    "VERTICAL_MESSAGES",
    "KindRule",
    "VerticalState",
    "VerticalTrack",
    "VerticalTracker",
    "first_warning_kind",
    "log_vertical_track",
    "oscillation_mask",
    "recent_tilt",
    "tlog_vertical_track",
    "vertical_says_flyaway",
    "warning_kind",
    "warning_kinds",
]

FloatArray = npt.NDArray[np.float64]

#: The kinds a warning can have.
KINDS = ("loc", "flyaway")
#: The lag, in samples, of the AR(2) signals that see a flyaway's fast oscillation.
OSCILLATION_LAG_SAMPLES = 1
#: Share of the fired window's posterior carried by the oscillation signals that makes a
#: warning a flyaway's (a majority; measured shares: flyaways >= 0.55, yaw-LOC 0).
OSCILLATION_SHARE = 0.5
#: Height above the commanded altitude from which a climbing vehicle is flying away, m.
FLYAWAY_ABOVE_TARGET_M = 1.0
#: Climb rate that, with the vehicle above the commanded altitude, makes a flyaway, m/s.
FLYAWAY_CLIMB_MPS = 0.5
#: Climb rate that alone makes a flyaway, m/s.
FLYAWAY_CLIMB_ONLY_MPS = 2.0
#: A vehicle tilted this far within the last :data:`UPRIGHT_S` is not flying away, deg: a
#: tumbling crash's bounces climb too (the SITL ff8 crash: +4 m/s, inverted, after impact).
FLYAWAY_MAX_TILT_DEG = 60.0
#: How long the vehicle must have stayed below :data:`FLYAWAY_MAX_TILT_DEG`, s.
UPRIGHT_S = 1.0
#: A vertical state older than this is unknown, s (position messages come at 2-10 Hz).
VERTICAL_MAX_AGE_S = 1.0
#: The MAVLink messages the vertical state comes from (ATTITUDE: the tilt).
VERTICAL_MESSAGES = ("GLOBAL_POSITION_INT", "NAV_CONTROLLER_OUTPUT", "VFR_HUD", "ATTITUDE")


@dataclass(frozen=True)
class VerticalState:
    """The vehicle's vertical state at one moment (module doc); None or NaN: unknown."""

    above_target_m: float | None
    climb_mps: float | None
    #: Largest max(|roll|, |pitch|) over the last :data:`UPRIGHT_S`, deg (None: unknown).
    recent_tilt_deg: float | None = None


def vertical_says_flyaway(v: VerticalState | None) -> bool:
    """True when the vertical state ``v`` is a flyaway's (module doc; None: unknown)."""
    if v is None or v.climb_mps is None or not math.isfinite(v.climb_mps):
        return False
    if v.recent_tilt_deg is not None and v.recent_tilt_deg >= FLYAWAY_MAX_TILT_DEG:
        return False  # tumbling or bouncing after a crash: its climbs are no flyaway
    climb = float(v.climb_mps)
    if climb >= FLYAWAY_CLIMB_ONLY_MPS:
        return True
    above = v.above_target_m
    return (
        above is not None
        and math.isfinite(above)
        and above >= FLYAWAY_ABOVE_TARGET_M
        and climb >= FLYAWAY_CLIMB_MPS
    )


def warning_kind(oscillation_share: float | None, vertical: VerticalState | None) -> str:
    """``flyaway`` or ``loc`` (module doc): the oscillation signals' share of the fired
    window's posterior (None: the profile has none, or no window has a posterior) and the
    vehicle's vertical state (None: unknown)."""
    if oscillation_share is not None and oscillation_share >= OSCILLATION_SHARE:
        return "flyaway"
    return "flyaway" if vertical_says_flyaway(vertical) else "loc"


def oscillation_mask(profile: Profile) -> list[bool]:
    """Per stacked signal of ``profile``: True for its oscillation signals (module doc)."""
    doc = json.loads(profile.to_json())
    out = []
    for sig in doc["config"]["signals"]:
        ind = sig.get("indicator") or {}
        out.append(ind.get("kind") == "ar2_modulus" and ind.get("lag") == OSCILLATION_LAG_SAMPLES)
    return out


class KindRule:
    """The kind rule for one profile: which signals are its oscillation signals, found once."""

    def __init__(self, profile: Profile) -> None:
        self.mask = oscillation_mask(profile)
        self.has_oscillation_signals = any(self.mask)

    def share(
        self, posterior: Sequence[Sequence[float]], window_probability: Sequence[float]
    ) -> float | None:
        """The oscillation signals' share of the posterior at the window of largest stacked
        probability (``posterior``: per signal, per window), None when it cannot be said."""
        if not any(self.mask):
            return None
        best, w = -1.0, -1
        for j, p in enumerate(window_probability):
            if math.isfinite(p) and p > best:
                best, w = p, j
        if w < 0:
            return None
        osc = [float(row[w]) for row, m in zip(posterior, self.mask, strict=True) if m]
        other = [float(row[w]) for row, m in zip(posterior, self.mask, strict=True) if not m]
        a = _finite_mean(osc)
        b = _finite_mean(other) if other else 0.0
        if a is None or b is None or a + b <= 0.0:
            return None
        return a / (a + b)

    def kind(
        self,
        posterior: Sequence[Sequence[float]],
        window_probability: Sequence[float],
        vertical: VerticalState | None,
    ) -> str:
        """:func:`warning_kind` of one monitor output and the vertical state at its time."""
        return warning_kind(self.share(posterior, window_probability), vertical)

    def kinds(self, res: Any, vertical: VerticalTrack | None = None) -> list[str]:
        """The kind at every row of a run's columns ``res`` (``posterior`` (N, K, d),
        ``window_probability`` (N, d), ``t`` (N,)), with the vertical state of ``vertical``."""
        post = np.asarray(res.posterior)
        wp = np.asarray(res.window_probability)
        t = np.asarray(res.t)
        return [
            self.kind(
                post[i].tolist(),
                wp[i].tolist(),
                None if vertical is None else vertical.at(float(t[i])),
            )
            for i in range(len(t))
        ]


def first_warning_kind(
    res: Any, profile: Profile, t_warning: float, vertical: VerticalTrack | None = None
) -> str:
    """The kind of the warning that starts at ``t_warning`` in a run's columns ``res`` of
    ``profile`` (its first row at or after that time)."""
    t = np.asarray(res.t)
    i = min(int(np.searchsorted(t, t_warning)), len(t) - 1)
    v = None if vertical is None else vertical.at(float(t[i]))
    post = np.asarray(res.posterior)[i].tolist()
    wp = np.asarray(res.window_probability)[i].tolist()
    return KindRule(profile).kind(post, wp, v)


def warning_kinds(
    res: Any, profile: Profile, vertical: VerticalTrack | None = None
) -> list[str | None]:
    """Per row of a run's columns ``res``: the kind of the warning it is in (rows with a
    time to LOC, ``dt_loc_s`` finite), None outside warnings."""
    rule = KindRule(profile)
    dt = np.asarray(res.dt_loc_s)
    t = np.asarray(res.t)
    post = np.asarray(res.posterior)
    wp = np.asarray(res.window_probability)
    out: list[str | None] = [None] * len(t)
    for i in np.flatnonzero(np.isfinite(dt)):
        v = None if vertical is None else vertical.at(float(t[i]))
        out[i] = rule.kind(post[i].tolist(), wp[i].tolist(), v)
    return out


def log_vertical_track(log: RotorSpeedLog) -> VerticalTrack | None:
    """The vertical state recorded with ``log`` (:func:`tlog_vertical_track` of a tlog), None
    for other formats (the simulator's CSV, Blackbox, ULog: read here from tlogs only) or a
    tlog without position messages."""
    if log.format != "tlog" or log.t_log_s is None:
        return None
    track = tlog_vertical_track(log)
    return track if len(track.t_s) else None


def _finite_mean(xs: list[float]) -> float | None:
    vals = [x for x in xs if math.isfinite(x)]
    return sum(vals) / len(vals) if vals else None


class VerticalTracker:
    """The latest vertical state from the autopilot's messages (:data:`VERTICAL_MESSAGES`),
    each part kept with its local receive time and forgotten after ``max_age_s``."""

    def __init__(self, max_age_s: float = VERTICAL_MAX_AGE_S) -> None:
        self.max_age_s = max_age_s
        self._above: tuple[float, float] | None = None  # (value, local time)
        self._climb: tuple[float, float] | None = None
        self._tilted_at = -math.inf  # last local time tilted beyond FLYAWAY_MAX_TILT_DEG
        self._attitude_at: float | None = None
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
        elif mtype == "ATTITUDE":
            self._attitude_at = now
            tilt = math.degrees(max(abs(float(msg.roll)), abs(float(msg.pitch))))
            if not tilt < FLYAWAY_MAX_TILT_DEG:  # NaN counts as tilted
                self._tilted_at = now

    def _fresh(self, part: tuple[float, float] | None, now: float) -> float | None:
        if part is None or now - part[1] > self.max_age_s or not math.isfinite(part[0]):
            return None
        return part[0]

    def state(self, now: float) -> VerticalState | None:
        """The vertical state at local ``now``, None when nothing fresh is known."""
        above, climb = self._fresh(self._above, now), self._fresh(self._climb, now)
        if above is None and climb is None:
            return None
        tilt = None
        if self._attitude_at is not None and now - self._attitude_at <= self.max_age_s:
            tilt = FLYAWAY_MAX_TILT_DEG if now - self._tilted_at <= UPRIGHT_S else 0.0
        return VerticalState(above, climb, tilt)


@dataclass(frozen=True)
class VerticalTrack:
    """A recorded vertical state per position message, on the reader's ``t_s`` clock."""

    t_s: FloatArray
    above_target_m: FloatArray  # NaN where unknown
    climb_mps: FloatArray
    recent_tilt_deg: FloatArray | None = None  # NaN where unknown; None: no attitude

    def at(self, t: float) -> VerticalState | None:
        """The state of the last message at or before ``t`` not older than
        :data:`VERTICAL_MAX_AGE_S` (as :class:`VerticalTracker` would hold it)."""
        i = int(np.searchsorted(self.t_s, t, side="right")) - 1
        if i < 0 or t - float(self.t_s[i]) > VERTICAL_MAX_AGE_S:
            return None
        tilt = None if self.recent_tilt_deg is None else float(self.recent_tilt_deg[i])
        if tilt is not None and not math.isfinite(tilt):
            tilt = None
        return VerticalState(float(self.above_target_m[i]), float(self.climb_mps[i]), tilt)


def recent_tilt(t_att: FloatArray, tilt_deg: FloatArray, at: FloatArray) -> FloatArray:
    """Largest ``tilt_deg`` (samples at ``t_att``) in ``(t - UPRIGHT_S, t]`` for each ``t`` of
    ``at``; NaN where no attitude sample falls in it."""
    hi = np.searchsorted(t_att, at, side="right")
    lo = np.searchsorted(t_att, at - UPRIGHT_S, side="right")
    out = np.full(len(at), np.nan)
    for k, (a, b) in enumerate(zip(lo, hi, strict=True)):
        if b > a:
            out[k] = float(np.max(tilt_deg[a:b]))
    return out


def tlog_vertical_track(log: RotorSpeedLog, commanded_alt_m: float | None = None) -> VerticalTrack:
    """The autopilot's (system 1, component 1) vertical state recorded in the tlog read into
    ``log``, from the reader's decoded columns (``log.messages``: one read and one decoding
    of the file serve both), mapped from receive times onto ``log``'s ``t_s`` clock. The
    height above the commanded altitude is ``-NAV_CONTROLLER_OUTPUT.alt_error`` when the tlog
    has it, else ``GLOBAL_POSITION_INT.relative_alt - commanded_alt_m`` when that is given (a
    recorded mission's altitude), else unknown; the climb is ``-GLOBAL_POSITION_INT.vz``.
    Raises ValueError for a log without receive times or those columns (not a tlog's)."""
    pos = log.messages.get("GLOBAL_POSITION_INT")
    nav = log.messages.get("NAV_CONTROLLER_OUTPUT")
    if log.t_log_s is None or pos is None or nav is None:
        raise ValueError(
            f"{log.path}: the reader kept no receive times or position messages to map "
            "(a tlog read by cbefore.sources.mavlink.read_tlog has them)"
        )
    sel = _autopilot_rows(pos)
    recv = pos["t_log_s"][sel]
    t_s = np.interp(recv, log.t_log_s, log.t_s)
    climb = -pos["vz"][sel].astype(np.float64) / 100.0
    nav_sel = _autopilot_rows(nav)
    if nav_sel.any():
        nav_above = -nav["alt_error"][nav_sel].astype(np.float64)
        above = np.interp(recv, nav["t_log_s"][nav_sel], nav_above)
    elif commanded_alt_m is not None:
        above = pos["relative_alt"][sel].astype(np.float64) / 1000.0 - float(commanded_alt_m)
    else:
        above = np.full(len(t_s), np.nan)
    tilt = None
    if log.attitude is not None:
        t_att, roll, pitch = log.attitude
        tilt = recent_tilt(t_att, np.maximum(np.abs(roll), np.abs(pitch)), t_s)
    return VerticalTrack(t_s, above, climb, tilt)


def _autopilot_rows(cols: dict[str, npt.NDArray[Any]]) -> npt.NDArray[np.bool_]:
    """Rows of decoded message columns sent by the autopilot (system 1, component 1)."""
    return np.asarray((cols["sysid"] == 1) & (cols["compid"] == 1))
