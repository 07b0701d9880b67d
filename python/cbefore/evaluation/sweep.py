"""Parameter sweeps: calibrate on a calibration split, score on an evaluation split, rank.

A grid point is (signals, indicator, detrend window, AC1 window, detector windows, lambda);
the indicator is ``ac1`` (the presets') or ``ar2[:WINDOW_S[:LAG_S]]`` (AR(2) root modulus, the
AC1 windows do not apply to it). For each (signals, indicator, detrend, AC1, windows) task the
E_k references are built from the calibration
flights by the same rule as :func:`cbefore.calibration.calibrate` (nominal: every finite E_k
while the gate is open; LOC, data-driven: the E_k over the largest window's span ending at
the LOC label; or the assumed ``ASSUMED_LOC_RANGE``), then every lambda of the grid is scored on the
evaluation flights with the full cascade (Table 4 metrics). A grid point whose references
overlap beyond the core's rule (``Profile.check_separation``, which ``cbefore calibrate``
refuses) is scored anyway and says so in its note.

Ranking objective (:class:`Objective`): grid points whose SysID FP rate and early FP rate
are within the limits come first; then higher TP rate, then longer median lead time, then
smaller |mean forecast error|. Infeasible points follow, ordered by their excess over the
limits, then the same keys.

Tasks run where :mod:`cbefore.evaluation.scheduler` puts them: local worker processes, or Dask
distributed (``scheduler="local-dask"`` or ``tcp://host:port``).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from cbefore._core import DEFAULT_MAX_ATOMS, MAX_NOMINAL_IN_LOC, Profile, Reference
from cbefore.calibration import calibrate
from cbefore.errors import CbeforeError, ConfigError
from cbefore.evaluation.baselines import cascade_warnings
from cbefore.evaluation.dataset import FlightSpec, LoadedFlight, load_flight_file
from cbefore.evaluation.metrics import FlightOutcome, classify, summarise
from cbefore.evaluation.scheduler import map_tasks
from cbefore.stream import run_stream

__all__ = [
    "Grid",
    "Objective",
    "SweepRow",
    "SweepTask",
    "build_profile",
    "indicator_kwargs",
    "rank",
    "run_task",
    "split_specs",
    "sweep",
]

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True)
class Grid:
    """Values to sweep; None means the preset's value."""

    signals: tuple[tuple[str, ...], ...] = (("u_p", "u_q", "u_r"),)
    indicators: tuple[str | None, ...] = (None,)
    detrend: tuple[int | None, ...] = (None,)
    ac1: tuple[int | None, ...] = (None,)
    windows: tuple[tuple[int, ...] | None, ...] = (None,)
    thresholds: tuple[float | None, ...] = (None,)

    @property
    def size(self) -> int:
        """Number of grid points."""
        n_ac1 = sum(len(self.ac1) if _is_ac1(i) else 1 for i in self.indicators)
        return (
            len(self.signals) * n_ac1 * len(self.detrend) * len(self.windows) * len(self.thresholds)
        )


def _is_ac1(indicator: str | None) -> bool:
    return indicator is None or indicator == "ac1"


def indicator_kwargs(indicator: str | None) -> dict[str, Any]:
    """``Profile.from_preset`` / ``calibrate`` keywords of a grid indicator: ``None`` (the
    preset's), ``ac1``, ``ar2[:WINDOW_S[:LAG_S]]`` (the AR(2) root modulus) or
    ``ar2d[:WINDOW_S[:LAG_S]]`` (the same fit's damping, 1 - zeta)."""
    if indicator is None or indicator == "ac1":
        return {"indicator": indicator}
    kind, *params = indicator.split(":")
    if kind not in ("ar2", "ar2d") or len(params) > 2:
        raise ConfigError(
            f"indicator {indicator!r}; allowed: ac1, ar2[:WINDOW_S[:LAG_S]], "
            "ar2d[:WINDOW_S[:LAG_S]]"
        )
    try:
        vals = [float(v) for v in params]
    except ValueError:
        raise ConfigError(f"indicator {indicator!r}: WINDOW_S and LAG_S are seconds") from None
    return {
        "indicator": kind,
        "ar2_window_s": vals[0] if vals else None,
        "ar2_lag_s": vals[1] if len(vals) > 1 else None,
    }


@dataclass(frozen=True)
class SweepTask:
    """One E_k configuration with every lambda to score (picklable, sent to workers)."""

    preset: str
    layout: str
    rate_hz: float | None
    signals: tuple[str, ...]
    detrend: int | None
    ac1: int | None
    windows: tuple[int, ...] | None
    thresholds: tuple[float | None, ...]
    calibration: tuple[FlightSpec, ...]
    evaluation: tuple[FlightSpec, ...]
    loc_reference: str = "data"  # data | assumed
    max_atoms: int = DEFAULT_MAX_ATOMS
    indicator: str | None = None

    def profile_kwargs(self, threshold: float | None) -> dict[str, Any]:
        """The configuration keywords that ``Profile.from_preset`` and ``calibrate`` share."""
        return {
            "preset": self.preset,
            "layout": self.layout,
            "rate_hz": self.rate_hz,
            "signals": list(self.signals),
            "detrend_window": self.detrend,
            "ac1_window": self.ac1,
            "detector_windows": list(self.windows) if self.windows else None,
            "threshold": threshold,
            **indicator_kwargs(self.indicator),
        }


@dataclass
class SweepRow:
    """Score of one grid point."""

    signals: str
    detrend: int
    ac1: int
    windows: str
    threshold: float
    indicator: str = "ac1"  # the grid's indicator (ac1, ar2[:WINDOW_S[:LAG_S]])
    n_loc: int = 0
    tp: int = 0
    fn: int = 0
    early_fp: int = 0
    n_nominal: int = 0
    tn: int = 0
    sysid_fp: int = 0
    instant: int = 0
    tp_rate: float = 0.0
    sysid_fp_rate: float = 0.0
    early_fp_rate: float = 0.0
    lead_median_s: float | None = None
    error_mean_s: float | None = None
    error_std_s: float | None = None
    feasible: bool = False
    rank: int = 0
    note: str = ""

    def as_dict(self) -> dict[str, Any]:
        """JSON / CSV row."""
        return asdict(self)


@dataclass(frozen=True)
class Objective:
    """Limits of the ranking objective (rates over the evaluation split)."""

    max_sysid_fp_rate: float = 0.25
    max_early_fp_rate: float = 0.05

    def describe(self) -> str:
        """One line."""
        return (
            f"maximise TP rate subject to SysID FP rate <= {self.max_sysid_fp_rate:g} and "
            f"early FP rate <= {self.max_early_fp_rate:g}; ties: longer median lead time, "
            "then smaller |mean forecast error|"
        )


def split_specs(
    specs: Sequence[FlightSpec], fraction: float
) -> tuple[list[FlightSpec], list[FlightSpec]]:
    """Deterministic split per scenario: the first ``ceil(fraction * n)`` flights of each
    scenario (ordered by seed, then file name) calibrate, the rest evaluate."""
    if not 0.0 < fraction < 1.0:
        raise ConfigError(f"calibration fraction {fraction}; allowed: (0, 1)")
    groups: dict[str, list[FlightSpec]] = {}
    for s in specs:
        key = s.scenario or _scenario_from_name(s.name)
        groups.setdefault(key, []).append(s)
    cal: list[FlightSpec] = []
    ev: list[FlightSpec] = []
    for key in sorted(groups):
        g = sorted(groups[key], key=lambda s: (s.seed if s.seed is not None else -1, s.name))
        n_cal = min(len(g) - 1, max(1, math.ceil(fraction * len(g)))) if len(g) > 1 else 1
        cal.extend(g[:n_cal])
        ev.extend(g[n_cal:])
    return cal, ev


def _scenario_from_name(name: str) -> str:
    for key in ("flyaway", "nominal", "loc"):
        if f"_{key}_" in name or name.startswith(f"{key}_"):
            return key
    return "?"


def _check_config(task: SweepTask, threshold: float | None) -> None:
    """Raises ConfigError for a grid point the core rejects, before any flight is run."""
    Profile.from_preset(nominal=Reference.uniform(-1.0, 1.0), **task.profile_kwargs(threshold))


def _load(specs: Sequence[FlightSpec]) -> list[LoadedFlight]:
    out: list[LoadedFlight] = []
    for s in specs:
        out.extend(load_flight_file(s))
    return out


def build_profile(
    task: SweepTask,
    threshold: float | None = None,
    calibration: Sequence[LoadedFlight] | None = None,
) -> Profile:
    """The profile of one grid point, references from the task's calibration flights
    (:func:`cbefore.calibration.calibrate`, the same rule as ``cbefore calibrate``)."""
    flights = list(calibration) if calibration is not None else _load(task.calibration)
    nominal = [fl for fl in flights if fl.category == "nominal"]
    loc = [fl for fl in flights if fl.category == "loc"] if task.loc_reference == "data" else []
    cal = calibrate(
        [fl.log for fl in nominal],
        [fl.log for fl in loc],
        **task.profile_kwargs(threshold),
        max_atoms=task.max_atoms,
        name=f"sweep {task.preset} {'/'.join(task.signals)}",
        loc_times_s=[fl.labels.loc_time_s for fl in loc],
        refuse_overlap=False,
    )
    return cal.profile


def _row(task: SweepTask, prof: Profile, outcomes: list[FlightOutcome]) -> SweepRow:
    s = summarise(outcomes, "sweep")
    _, dw, aw = prof.ews_specs[0]
    notes = [f"{s.skipped} flight(s) skipped"] if s.skipped else []
    notes += [
        f"references overlap: {label} {100 * frac:.0f}% nominal in LOC (calibrate refuses)"
        for label, _, frac, _ in prof.separation()
        if frac > MAX_NOMINAL_IN_LOC
    ]
    return SweepRow(
        signals=",".join(task.signals),
        detrend=dw,
        ac1=aw,
        windows=":".join(str(w) for w in prof.detector_windows),
        threshold=prof.threshold,
        indicator=task.indicator or "ac1",
        n_loc=s.n_loc,
        tp=s.tp,
        fn=s.fn,
        early_fp=s.early_fp,
        n_nominal=s.n_nominal,
        tn=s.tn,
        sysid_fp=s.sysid_fp,
        instant=s.instant,
        tp_rate=s.tp / s.n_loc if s.n_loc else 0.0,
        sysid_fp_rate=s.sysid_fp / s.n_nominal if s.n_nominal else 0.0,
        early_fp_rate=s.early_fp / s.n_loc if s.n_loc else 0.0,
        lead_median_s=s.lead_median_s,
        error_mean_s=s.error_mean_s,
        error_std_s=s.error_std_s,
        note="; ".join(notes),
    )


def run_task(task: SweepTask) -> list[SweepRow]:
    """Calibrates and scores one task (every lambda); runs in a worker."""
    cal = _load(task.calibration)
    ev = [f for f in _load(task.evaluation)]
    rows: list[SweepRow] = []
    for thr in task.thresholds:
        prof = build_profile(task, thr, cal)
        outcomes: list[FlightOutcome] = []
        for fl in ev:
            try:
                res = run_stream(fl.log, prof)
            except CbeforeError as e:
                outcomes.append(
                    FlightOutcome(fl.name, "sweep", fl.category, "skipped", note=str(e))
                )
                continue
            outcomes.append(
                classify(
                    flight=fl.name,
                    method="sweep",
                    category=fl.category,
                    warnings=cascade_warnings(res),
                    loc_time_s=fl.labels.loc_time_s,
                    manoeuvre_start_s=fl.labels.manoeuvre_start_s,
                    flyaway_time_s=fl.labels.flyaway_time_s,
                )
            )
        rows.append(_row(task, prof, outcomes))
    return rows


def make_tasks(
    grid: Grid,
    *,
    preset: str,
    layout: str,
    calibration: Sequence[FlightSpec],
    evaluation: Sequence[FlightSpec],
    rate_hz: float | None = None,
    loc_reference: str = "data",
    max_atoms: int = DEFAULT_MAX_ATOMS,
) -> list[SweepTask]:
    """One task per (signals, indicator, detrend, AC1, windows); validates every grid point up
    front. AC1 windows apply to the ``ac1`` indicator only."""
    if loc_reference not in ("data", "assumed"):
        raise ConfigError(f"loc_reference {loc_reference!r}; allowed: data, assumed")
    points = [
        (sig, ind, dw, aw, win)
        for sig, ind, dw, win in itertools.product(
            grid.signals, grid.indicators, grid.detrend, grid.windows
        )
        for aw in (grid.ac1 if _is_ac1(ind) else (None,))
    ]
    tasks = []
    for sig, ind, dw, aw, win in points:
        t = SweepTask(
            preset=preset,
            layout=layout,
            rate_hz=rate_hz,
            signals=tuple(sig),
            detrend=dw,
            ac1=aw,
            windows=tuple(win) if win else None,
            thresholds=tuple(grid.thresholds),
            calibration=tuple(calibration),
            evaluation=tuple(evaluation),
            loc_reference=loc_reference,
            max_atoms=max_atoms,
            indicator=ind,
        )
        for thr in grid.thresholds:
            _check_config(t, thr)
        tasks.append(t)
    return tasks


def _key(r: SweepRow, obj: Objective) -> tuple[float, ...]:
    excess = max(0.0, r.sysid_fp_rate - obj.max_sysid_fp_rate) + max(
        0.0, r.early_fp_rate - obj.max_early_fp_rate
    )
    lead = r.lead_median_s if r.lead_median_s is not None else -math.inf
    err = abs(r.error_mean_s) if r.error_mean_s is not None else math.inf
    return (0.0 if r.feasible else 1.0, excess, -r.tp_rate, -lead, err)


def rank(rows: Sequence[SweepRow], objective: Objective) -> list[SweepRow]:
    """Rows ordered by the objective, with ``feasible`` and ``rank`` (1 = best) set."""
    for r in rows:
        r.feasible = (
            r.sysid_fp_rate <= objective.max_sysid_fp_rate + 1e-12
            and r.early_fp_rate <= objective.max_early_fp_rate + 1e-12
        )
    out = sorted(rows, key=lambda r: _key(r, objective))
    for i, r in enumerate(out):
        r.rank = i + 1
    return out


def sweep(
    tasks: Sequence[SweepTask],
    *,
    objective: Objective | None = None,
    scheduler: str = "processes",
    jobs: int = 1,
    progress: Callable[[int], None] | None = None,
) -> list[SweepRow]:
    """Runs every task (on ``scheduler``, :mod:`cbefore.evaluation.scheduler`) and returns the
    ranked rows."""
    per_task = map_tasks(run_task, tasks, scheduler=scheduler, jobs=jobs, progress=progress)
    rows = [r for rs in per_task for r in rs]
    return rank(rows, objective or Objective())
