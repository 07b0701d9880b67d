"""Per-flight outcomes and the paper's Table 4 (docs/evaluation.md restates the definitions).

A detector's output on one flight is its :class:`Warnings`: the times at which a warning
starts (rising edges of "a forecast or LOC-now is issued") and the dt_LOC issued then (0 for a
LOC-now detection and for detectors that do not forecast).

* LOC flight: **early FP** if a warning starts before the manoeuvre starts; else **TP** if the
  first warning starts before the LOC label (strictly); else **FN**. Without a manoeuvre
  start label every pre-LOC warning counts (no early FP is possible), unless a default lead
  is given (manoeuvre start = LOC - lead).
* **Instant forecast**: a TP whose first warning has dt_LOC = 0 (the largest window detected).
* Nominal flight: **TN** without any warning in the whole flight, else **SysID FP**.
* Flyaway flight (own category, not in Table 4): **detected** if the first warning starts
  before ``flyaway_time_s`` (and not before the manoeuvre), **early** if before the
  manoeuvre, else **missed**; lead (detected): ``flyaway_time_s - t_detect``
  (:mod:`cbefore.evaluation.flyaway`).
* Forecast error (TP): ``t_detect + dt_LOC - t_LOC``; lead time (TP): ``t_LOC - t_detect``;
  attitude at the first warning (TP): ``max(|roll|, |pitch|)`` at the last attitude sample at
  or before ``t_detect``.
* Oscillation advisory (the monitor's ``oscillation`` state, :mod:`cbefore.evaluation.oscillation`):
  not a warning in any of the above. Counted per flight (``n_oscillation``,
  ``first_oscillation_s``) with the LOC warnings that turned directly into it
  (``reclassified_warnings``); a nominal flight whose every LOC warning was re-classified is a
  SysID FP in ``sysid_fp`` and not in ``sysid_fp_excl_reclassified``.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt

from cbefore.evaluation.flyaway import flyaway_leads, flyaway_outcome
from cbefore.evaluation.oscillation import Advisories

__all__ = [
    "OUTCOMES",
    "FlightOutcome",
    "MethodSummary",
    "Warnings",
    "attitude_at",
    "classify",
    "summarise",
]

FloatArray = npt.NDArray[np.float64]

#: Every outcome code.
OUTCOMES: tuple[str, ...] = (
    "TP",
    "FN",
    "early_FP",
    "TN",
    "SysID_FP",
    "flyaway_detected",
    "flyaway_early",
    "flyaway_missed",
    "skipped",
)


@dataclass(frozen=True)
class Warnings:
    """Warning onsets of one detector on one flight (times on the log's ``t_s`` clock)."""

    t_onset: FloatArray
    dt_onset: FloatArray

    @staticmethod
    def of(t: Sequence[float], dt: Sequence[float] | None = None) -> Warnings:
        """From lists (dt defaults to 0: no forecast)."""
        ta = np.asarray(t, dtype=np.float64)
        da = np.zeros_like(ta) if dt is None else np.asarray(dt, dtype=np.float64)
        if ta.shape != da.shape:
            raise ValueError("t and dt must have the same length")
        return Warnings(t_onset=ta, dt_onset=da)

    @property
    def count(self) -> int:
        """Number of warnings."""
        return int(self.t_onset.size)


@dataclass
class FlightOutcome:
    """One (flight, method) row of the per-flight CSV."""

    flight: str
    method: str
    category: str  # loc | nominal | flyaway
    outcome: str
    scenario: str | None = None
    seed: int | None = None
    loc_time_s: float | None = None
    manoeuvre_start_s: float | None = None
    manoeuvre_start_source: str = "none"  # label | default-lead | none
    flyaway_time_s: float | None = None
    n_warnings: int = 0
    first_warning_s: float | None = None
    first_dt_loc_s: float | None = None
    predicted_loc_s: float | None = None
    instant: bool = False
    lead_time_s: float | None = None
    forecast_error_s: float | None = None
    attitude_at_warning_deg: float | None = None
    #: The method has the oscillation advisory (the monitor itself; not the baselines).
    has_advisory: bool = False
    n_oscillation: int = 0
    first_oscillation_s: float | None = None
    reclassified_warnings: int = 0
    label_source: str = ""
    note: str = ""

    def row(self) -> dict[str, Any]:
        """CSV row (None -> empty)."""
        return asdict(self)


def attitude_at(attitude: tuple[FloatArray, FloatArray, FloatArray] | None, t: float) -> float:
    """``max(|roll|, |pitch|)`` at the last attitude sample at or before ``t``; NaN without
    attitude or before its first sample."""
    if attitude is None:
        return math.nan
    at, roll, pitch = attitude
    i = int(np.searchsorted(at, t, side="right")) - 1
    if i < 0:
        return math.nan
    return float(max(abs(roll[i]), abs(pitch[i])))


def classify(
    *,
    flight: str,
    method: str,
    category: str,
    warnings: Warnings,
    loc_time_s: float | None = None,
    manoeuvre_start_s: float | None = None,
    flyaway_time_s: float | None = None,
    attitude: tuple[FloatArray, FloatArray, FloatArray] | None = None,
    default_lead_s: float | None = None,
    scenario: str | None = None,
    seed: int | None = None,
    label_source: str = "",
    oscillation: Advisories | None = None,
) -> FlightOutcome:
    """The outcome of one detector on one flight (definitions in the module doc);
    ``oscillation``: the monitor's advisories (None for detectors without one)."""
    if category not in ("loc", "nominal", "flyaway"):
        raise ValueError(f"unknown category {category!r}")
    if category == "loc" and loc_time_s is None:
        raise ValueError("a LOC flight needs loc_time_s")
    if category == "flyaway" and flyaway_time_s is None:
        raise ValueError("a flyaway flight needs flyaway_time_s")
    start = manoeuvre_start_s
    start_src = "label" if start is not None else "none"
    end = loc_time_s if category == "loc" else flyaway_time_s
    if start is None and default_lead_s is not None and end is not None:
        start = end - default_lead_s
        start_src = "default-lead"
    out = FlightOutcome(
        flight=flight,
        method=method,
        category=category,
        outcome="",
        scenario=scenario,
        seed=seed,
        loc_time_s=loc_time_s,
        manoeuvre_start_s=start,
        manoeuvre_start_source=start_src,
        flyaway_time_s=flyaway_time_s,
        n_warnings=warnings.count,
        label_source=label_source,
    )
    out.has_advisory = oscillation is not None
    if oscillation is not None and oscillation.count:
        out.n_oscillation = oscillation.count
        out.first_oscillation_s = float(np.min(oscillation.t_onset))
        out.reclassified_warnings = oscillation.reclassified
    order = np.argsort(warnings.t_onset, kind="stable")
    t_on = warnings.t_onset[order]
    dt_on = warnings.dt_onset[order]
    if t_on.size:
        out.first_warning_s = float(t_on[0])
        out.first_dt_loc_s = float(dt_on[0])
        out.predicted_loc_s = float(t_on[0] + dt_on[0])
        out.attitude_at_warning_deg = _nan_none(attitude_at(attitude, float(t_on[0])))
    if category == "nominal":
        out.outcome = "TN" if t_on.size == 0 else "SysID_FP"
        return out
    assert end is not None
    early = start is not None and t_on.size > 0 and bool(t_on[0] < start)
    in_time = t_on.size > 0 and bool(t_on[0] < end)
    if category == "flyaway":
        out.outcome, out.lead_time_s = flyaway_outcome(out.first_warning_s, start, end)
        return out
    if early:
        out.outcome = "early_FP"
    elif in_time:
        out.outcome = "TP"
        assert out.first_warning_s is not None and out.predicted_loc_s is not None
        out.instant = out.first_dt_loc_s == 0.0
        out.lead_time_s = end - out.first_warning_s
        out.forecast_error_s = out.predicted_loc_s - end
    else:
        out.outcome = "FN"
    return out


def _nan_none(x: float) -> float | None:
    return None if math.isnan(x) else x


@dataclass
class MethodSummary:
    """One row of the Table 4 (plus flyaway and lead-time columns)."""

    method: str
    n_loc: int = 0
    tp: int = 0
    fn: int = 0
    early_fp: int = 0
    n_nominal: int = 0
    tn: int = 0
    sysid_fp: int = 0
    #: SysID FP not counting nominal flights whose every LOC warning was re-classified as an
    #: oscillation advisory (module doc).
    sysid_fp_excl_reclassified: int = 0
    #: The method has the oscillation advisory; flights with one, nominal and LOC (any time).
    has_advisory: bool = False
    oscillation_nominal: int = 0
    oscillation_loc: int = 0
    instant: int = 0
    error_mean_s: float | None = None
    error_std_s: float | None = None
    lead_median_s: float | None = None
    lead_min_s: float | None = None
    attitude_median_deg: float | None = None
    attitude_p75_deg: float | None = None
    attitude_n: int = 0
    n_flyaway: int = 0
    flyaway_detected: int = 0
    flyaway_early: int = 0
    flyaway_lead_median_s: float | None = None
    flyaway_lead_min_s: float | None = None
    skipped: int = 0
    notes: list[str] = field(default_factory=list)

    def as_dict(self) -> dict[str, Any]:
        """JSON-friendly."""
        return asdict(self)


def summarise(outcomes: Iterable[FlightOutcome], method: str) -> MethodSummary:
    """Aggregates the outcomes of ``method``. Std is the sample std (ddof = 1; 0 for one TP)."""
    s = MethodSummary(method=method)
    errs: list[float] = []
    leads: list[float] = []
    atts: list[float] = []
    flyaways: list[FlightOutcome] = []
    for o in outcomes:
        if o.method != method:
            continue
        if o.outcome == "skipped":
            s.skipped += 1
            continue
        s.has_advisory |= o.has_advisory
        if o.n_oscillation:
            s.oscillation_nominal += int(o.category == "nominal")
            s.oscillation_loc += int(o.category == "loc")
        if o.category == "loc":
            s.n_loc += 1
            if o.outcome == "TP":
                s.tp += 1
                s.instant += int(o.instant)
                assert o.forecast_error_s is not None and o.lead_time_s is not None
                errs.append(o.forecast_error_s)
                leads.append(o.lead_time_s)
                if o.attitude_at_warning_deg is not None:
                    atts.append(o.attitude_at_warning_deg)
            elif o.outcome == "FN":
                s.fn += 1
            else:
                s.early_fp += 1
        elif o.category == "nominal":
            s.n_nominal += 1
            if o.outcome == "TN":
                s.tn += 1
            else:
                s.sysid_fp += 1
                s.sysid_fp_excl_reclassified += int(o.reclassified_warnings < o.n_warnings)
        else:
            s.n_flyaway += 1
            s.flyaway_detected += int(o.outcome == "flyaway_detected")
            s.flyaway_early += int(o.outcome == "flyaway_early")
            flyaways.append(o)
    s.flyaway_lead_median_s, s.flyaway_lead_min_s = flyaway_leads(flyaways)
    if errs:
        e = np.asarray(errs)
        s.error_mean_s = float(e.mean())
        s.error_std_s = float(e.std(ddof=1)) if e.size > 1 else 0.0
        s.lead_median_s = float(np.median(leads))
        s.lead_min_s = float(np.min(leads))
    if atts:
        s.attitude_median_deg = float(np.median(atts))
        s.attitude_p75_deg = float(np.percentile(atts, 75))
        s.attitude_n = len(atts)
    return s
