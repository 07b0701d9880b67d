"""Detectors compared with the full C-BeFore cascade, and the warnings of each on one flight.

* :func:`cascade_warnings`: the monitor's own output; a warning starts where ``dt_loc_s``
  becomes finite (a forecast or LOC-now is issued), with the dt_LOC issued then.
* :func:`single_window_warnings`: one Bayesian detector without the cascade: the largest
  (LOC-sensitive) window's stacked posterior ``window_probability[:, -1] >= lambda``.
* :func:`ac1_prior_warnings`: the paper's prior alone, no Bayesian update: the core's prior
  ``P(L)`` of the largest window's detectors (median of the window's non-negative ``E_k``, 0
  when none is non-negative; undefined where the detector has no output), stacked (mean) over
  the K signals, ``>= lambda``.
* :func:`attitude_warnings`: a PX4 FailureDetector-style attitude check: ``|roll|`` or
  ``|pitch|`` above ``limit_deg`` (PX4 ``FD_FAIL_R``/``FD_FAIL_P``, default 60 deg) held for
  ``trigger_s`` (``FD_FAIL_R_TTRI``/``FD_FAIL_P_TTRI``, default 0.1 s). It fires at large
  attitude by construction: a reference for how much earlier the EWS warn.

Baselines issue no forecast: their dt_LOC is 0 (so their "forecast error" is minus the lead).
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from cbefore._core import STATE_CODES, Profile
from cbefore.errors import ConfigError
from cbefore.evaluation.metrics import Warnings
from cbefore.stream import MonitorColumns, onsets

__all__ = [
    "ATTITUDE_LIMIT_DEG",
    "ATTITUDE_TRIGGER_S",
    "ac1_prior",
    "ac1_prior_warnings",
    "attitude_warnings",
    "cascade_warnings",
    "onsets",
    "persistent_onsets",
    "single_window_warnings",
]

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]

#: PX4 FailureDetector defaults (FD_FAIL_R / FD_FAIL_P, deg; FD_FAIL_*_TTRI, s).
ATTITUDE_LIMIT_DEG = 60.0
ATTITUDE_TRIGGER_S = 0.1

#: States whose windows are filled and gate open (no degraded sample; the oscillation
#: advisory runs over a working cascade).
_READY = tuple(STATE_CODES[s] for s in ("nominal", "forecast", "loc", "oscillation"))


def persistent_onsets(t: FloatArray, cond: BoolArray, hold_s: float) -> FloatArray:
    """Times at which ``cond`` has held continuously for ``hold_s`` (once per episode): the
    first sample of an episode whose time is ``>= t_start + hold_s``."""
    c = np.asarray(cond, dtype=bool)
    out: list[float] = []
    starts = onsets(c)
    ends = onsets(~c)
    for s in starts:
        later_ends = ends[ends > s]
        e = int(later_ends[0]) if later_ends.size else c.size  # first False after s
        seg = t[s:e]
        ok = np.flatnonzero(seg >= t[s] + hold_s - 1e-12)
        if ok.size:
            out.append(float(seg[ok[0]]))
    return np.asarray(out, dtype=np.float64)


def cascade_warnings(res: MonitorColumns) -> Warnings:
    """Warnings of the monitor itself."""
    dt = np.asarray(res.dt_loc_s)
    t = np.asarray(res.t)
    idx = onsets(np.isfinite(dt))
    return Warnings(t_onset=t[idx], dt_onset=dt[idx])


def _ready(res: MonitorColumns) -> BoolArray:
    return np.isin(np.asarray(res.state), _READY)


def single_window_warnings(res: MonitorColumns, profile: Profile) -> Warnings:
    """Largest window's stacked posterior at or above lambda."""
    wp = np.asarray(res.window_probability)
    t = np.asarray(res.t)
    if wp.ndim != 2 or wp.shape[0] == 0:
        return Warnings.of([])
    p = wp[:, -1]
    cond = np.isfinite(p) & (p >= profile.threshold) & _ready(res)
    return Warnings.of(t[onsets(cond)].tolist())


def ac1_prior(res: MonitorColumns, window_index: int = -1) -> FloatArray:
    """Stacked prior ``P(L)`` per row of the detectors of one window (default the largest):
    the mean over the K signals of the core's prior, NaN where any signal has none."""
    prior = np.asarray(res.prior)
    if prior.ndim != 3 or prior.shape[0] == 0:
        return np.full(prior.shape[0] if prior.ndim else 0, np.nan)
    return np.asarray(prior[:, :, window_index].mean(axis=1))


def ac1_prior_warnings(
    res: MonitorColumns, profile: Profile, window: int | None = None
) -> Warnings:
    """The AC1 prior alone at or above lambda (window: one of the profile's detector windows,
    default the largest)."""
    windows = list(profile.detector_windows)
    d = window if window is not None else windows[-1]
    if d not in windows:
        raise ConfigError(f"window {d} is not a detector window of the profile ({windows})")
    prior = ac1_prior(res, windows.index(d))
    t = np.asarray(res.t)
    cond = np.isfinite(prior) & (prior >= profile.threshold) & _ready(res)
    return Warnings.of(t[onsets(cond)].tolist())


def attitude_warnings(
    attitude: tuple[FloatArray, FloatArray, FloatArray] | None,
    *,
    limit_deg: float = ATTITUDE_LIMIT_DEG,
    trigger_s: float = ATTITUDE_TRIGGER_S,
) -> Warnings | None:
    """PX4-style attitude failure detector; None without attitude."""
    if attitude is None:
        return None
    at, roll, pitch = attitude
    cond = (np.abs(roll) > limit_deg) | (np.abs(pitch) > limit_deg)
    return Warnings.of(persistent_onsets(np.asarray(at), cond, trigger_s).tolist())
