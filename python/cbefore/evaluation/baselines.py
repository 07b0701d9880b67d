"""Detectors compared with the full C-BeFore cascade, and the warnings of each on one flight.

* :func:`cascade_warnings`: the monitor's own output; a warning starts where ``dt_loc_s``
  becomes finite (a forecast or LOC-now is issued), with the dt_LOC issued then.
* :func:`single_window_warnings`: one Bayesian detector without the cascade: the largest
  (LOC-sensitive) window's stacked posterior ``window_probability[:, -1] >= lambda``.
* :func:`ac1_prior_warnings`: the paper's prior alone, no Bayesian update:
  ``P(L) = median of the non-negative E_k`` over the last ``D`` rows (``D`` = the largest
  window), 0 when none is non-negative, stacked (mean) over the K signals, ``>= lambda``.
  A signal with fewer than half of its window finite has no prior (as the core's detectors).
* :func:`attitude_warnings`: a PX4 FailureDetector-style attitude check: ``|roll|`` or
  ``|pitch|`` above ``limit_deg`` (PX4 ``FD_FAIL_R``/``FD_FAIL_P``, default 60 deg) held for
  ``trigger_s`` (``FD_FAIL_R_TTRI``/``FD_FAIL_P_TTRI``, default 0.1 s). It fires at large
  attitude by construction: a reference for how much earlier the EWS warn.

Baselines issue no forecast: their dt_LOC is 0 (so their "forecast error" is minus the lead).
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
from numpy.lib.stride_tricks import sliding_window_view

from cbefore._core import Profile, RunResult
from cbefore.evaluation.metrics import Warnings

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

_READY = 2  # state codes >= 2: nominal, forecast, loc (windows filled, gate open)
_DEGRADED = 5


def onsets(cond: BoolArray) -> npt.NDArray[np.intp]:
    """Indices where ``cond`` becomes True (index 0 when it starts True)."""
    c = np.asarray(cond, dtype=bool)
    if c.size == 0:
        return np.empty(0, dtype=np.intp)
    prev = np.concatenate(([False], c[:-1]))
    return np.flatnonzero(c & ~prev)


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


def cascade_warnings(res: RunResult) -> Warnings:
    """Warnings of the monitor itself."""
    dt = np.asarray(res.dt_loc_s)
    t = np.asarray(res.t)
    idx = onsets(np.isfinite(dt))
    return Warnings(t_onset=t[idx], dt_onset=dt[idx])


def _ready(res: RunResult) -> BoolArray:
    st = np.asarray(res.state)
    return np.asarray((st >= _READY) & (st != _DEGRADED))


def single_window_warnings(res: RunResult, profile: Profile) -> Warnings:
    """Largest window's stacked posterior at or above lambda."""
    wp = np.asarray(res.window_probability)
    t = np.asarray(res.t)
    if wp.ndim != 2 or wp.shape[0] == 0:
        return Warnings.of([])
    p = wp[:, -1]
    cond = np.isfinite(p) & (p >= profile.threshold) & _ready(res)
    return Warnings.of(t[onsets(cond)].tolist())


def ac1_prior(ews: FloatArray, window: int) -> FloatArray:
    """Stacked prior ``P(L)`` per row (NaN until each signal has >= window/2 finite values
    in its last ``window`` rows)."""
    e = np.asarray(ews, dtype=np.float64)
    if e.ndim == 1:
        e = e[:, None]
    n, k = e.shape
    out = np.full(n, np.nan)
    if n < window or window < 1:
        return out
    priors = np.empty((n - window + 1, k))
    for j in range(k):
        v = sliding_window_view(e[:, j], window)
        finite = np.isfinite(v)
        # median of the non-negative values per row: sort with the others (NaN) last
        srt = np.sort(np.where(finite & (v >= 0), v, np.nan), axis=1)
        m = np.sum(np.isfinite(srt), axis=1)
        rows = np.arange(srt.shape[0])
        lo = srt[rows, np.maximum(m - 1, 0) // 2]
        hi = srt[rows, np.minimum(m // 2, window - 1)]
        med = np.where(m > 0, 0.5 * (lo + hi), 0.0)
        med[finite.sum(axis=1) < window / 2] = np.nan
        priors[:, j] = med
    out[window - 1 :] = priors.mean(axis=1)
    return out


def ac1_prior_warnings(res: RunResult, profile: Profile, window: int | None = None) -> Warnings:
    """The AC1 prior alone at or above lambda (window: the largest detector window)."""
    d = window or profile.detector_windows[-1]
    prior = ac1_prior(np.asarray(res.ews), d)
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
