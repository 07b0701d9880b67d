"""Runs detectors over a data set: every flight through the one streaming path of each
profile (:func:`cbefore.stream.run_stream`, as ``replay`` and ``calibrate``; the daemon feeds
the same ``StreamMonitor`` live), then :func:`~cbefore.evaluation.metrics.classify`.

Methods (rows of the table), per profile ``P`` given:

* ``C-BeFore [P]``: the full cascade forecaster, with its oscillation advisory counted apart
  (:mod:`cbefore.evaluation.oscillation`);
* with baselines: ``single window D=<D_d> [P]``, ``AC1 prior D=<D_d> [P]`` (see
  :mod:`cbefore.evaluation.baselines`), and once ``attitude > 60 deg for 0.1 s``.

Flights run in parallel worker processes (``jobs``); the result is the same for any ``jobs``.
"""

from __future__ import annotations

import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from cbefore._core import Profile
from cbefore.errors import CbeforeError, LogReadError
from cbefore.evaluation.baselines import (
    ATTITUDE_LIMIT_DEG,
    ATTITUDE_TRIGGER_S,
    ac1_prior_warnings,
    attitude_warnings,
    cascade_warnings,
    single_window_warnings,
)
from cbefore.evaluation.dataset import FlightSpec, LoadedFlight, find_flights, load_flight_file
from cbefore.evaluation.metrics import (
    FlightOutcome,
    MethodSummary,
    Warnings,
    classify,
    summarise,
)
from cbefore.evaluation.oscillation import Advisories, advisories
from cbefore.evaluation.scheduler import map_tasks
from cbefore.labels import EQ1, LabelRule
from cbefore.stream import run_stream

__all__ = [
    "EvalConfig",
    "Evaluation",
    "FlightInfo",
    "evaluate",
    "evaluate_file",
    "method_names",
    "provenance_overlap",
]


@dataclass(frozen=True)
class EvalConfig:
    """What to evaluate."""

    profiles: tuple[tuple[str, Profile], ...]
    baselines: bool = False
    attitude_limit_deg: float = ATTITUDE_LIMIT_DEG
    attitude_trigger_s: float = ATTITUDE_TRIGGER_S
    default_lead_s: float | None = None
    resample: str = "linear"
    label_rule: LabelRule = EQ1


@dataclass(frozen=True)
class FlightInfo:
    """A flight that was evaluated (or skipped) and what it is."""

    name: str
    path: str
    category: str
    scenario: str | None
    seed: int | None
    duration_s: float
    rate_hz: float
    label_source: str


@dataclass
class FileResult:
    """Everything one flight file gave."""

    outcomes: list[FlightOutcome] = field(default_factory=list)
    flights: list[FlightInfo] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)


def method_names(cfg: EvalConfig) -> list[str]:
    """The table's rows in order."""
    names: list[str] = []
    for label, _prof in cfg.profiles:
        names.append(f"C-BeFore [{label}]")
    if cfg.baselines:
        for label, prof in cfg.profiles:
            d = prof.detector_windows[-1]
            names.append(f"single window D={d} [{label}]")
            names.append(f"AC1 prior D={d} [{label}]")
        names.append(_attitude_name(cfg))
    return names


def _attitude_name(cfg: EvalConfig) -> str:
    return f"attitude > {cfg.attitude_limit_deg:g} deg for {cfg.attitude_trigger_s:g} s"


def _skip(fl: LoadedFlight, method: str, why: str) -> FlightOutcome:
    lab = fl.labels
    return FlightOutcome(
        flight=fl.name,
        method=method,
        category=fl.category,
        outcome="skipped",
        scenario=lab.scenario,
        loc_time_s=lab.loc_time_s,
        manoeuvre_start_s=lab.manoeuvre_start_s,
        flyaway_time_s=lab.flyaway_time_s,
        label_source=lab.source,
        note=why,
    )


def _outcome(
    fl: LoadedFlight,
    method: str,
    w: Warnings,
    cfg: EvalConfig,
    seed: int | None,
    oscillation: Advisories | None = None,
) -> FlightOutcome:
    lab = fl.labels
    return classify(
        flight=fl.name,
        method=method,
        category=fl.category,
        warnings=w,
        loc_time_s=lab.loc_time_s,
        manoeuvre_start_s=lab.manoeuvre_start_s,
        flyaway_time_s=lab.flyaway_time_s,
        attitude=fl.log.attitude,
        default_lead_s=cfg.default_lead_s,
        scenario=lab.scenario,
        seed=seed,
        label_source=lab.source,
        oscillation=oscillation,
    )


def evaluate_file(spec: FlightSpec, cfg: EvalConfig) -> FileResult:
    """Evaluates every log of one flight file (never raises for a bad log: it is skipped)."""
    out = FileResult()
    names = method_names(cfg)
    try:
        flights = load_flight_file(spec, cfg.label_rule)
    except (LogReadError, CbeforeError, OSError) as e:
        out.notes.append(f"skipped {spec.name}: {e}")
        out.flights.append(
            FlightInfo(spec.name, spec.path, "unreadable", spec.scenario, spec.seed, 0.0, 0.0, "")
        )
        return out
    for fl in flights:
        seed = spec.seed
        if seed is None:
            m = re.search(r"_(?:loc|nominal|flyaway)_(\d+)\.[^.]+$", spec.name)
            seed = int(m.group(1)) if m else None
        out.flights.append(
            FlightInfo(
                name=fl.name,
                path=spec.path,
                category=fl.category,
                scenario=fl.labels.scenario,
                seed=seed,
                duration_s=fl.log.duration_s,
                rate_hz=fl.log.measured_rate_hz,
                label_source=fl.labels.source,
            )
        )
        for k, (label, prof) in enumerate(cfg.profiles):
            rows = [names[k]]
            if cfg.baselines:
                d = prof.detector_windows[-1]
                rows += [f"single window D={d} [{label}]", f"AC1 prior D={d} [{label}]"]
            try:
                res = run_stream(fl.log, prof, method=cfg.resample)
            except CbeforeError as e:
                out.notes.append(f"skipped {fl.name} for [{label}]: {e}")
                out.outcomes.extend(_skip(fl, r, str(e)) for r in rows)
                continue
            out.outcomes.append(
                _outcome(fl, rows[0], cascade_warnings(res), cfg, seed, advisories(res))
            )
            if cfg.baselines:
                out.outcomes.append(
                    _outcome(fl, rows[1], single_window_warnings(res, prof), cfg, seed)
                )
                out.outcomes.append(_outcome(fl, rows[2], ac1_prior_warnings(res, prof), cfg, seed))
        if cfg.baselines:
            w = attitude_warnings(
                fl.log.attitude,
                limit_deg=cfg.attitude_limit_deg,
                trigger_s=cfg.attitude_trigger_s,
            )
            name = _attitude_name(cfg)
            if w is None:
                out.outcomes.append(_skip(fl, name, "log has no attitude"))
            else:
                out.outcomes.append(_outcome(fl, name, w, cfg, seed))
    return out


@dataclass
class Evaluation:
    """Result of :func:`evaluate`."""

    config: EvalConfig
    outcomes: list[FlightOutcome]
    flights: list[FlightInfo]
    notes: list[str]
    warnings: list[str]

    @property
    def methods(self) -> list[str]:
        """Row order."""
        return method_names(self.config)

    def summaries(self) -> list[MethodSummary]:
        """One Table 4 row per method."""
        return [summarise(self.outcomes, m) for m in self.methods]


def _stems(text: str) -> set[str]:
    return set(re.findall(r"[A-Za-z0-9][A-Za-z0-9_.\-]*", text))


def provenance_overlap(profile: Profile, flights: Sequence[FlightInfo]) -> list[str]:
    """Evaluation flights whose file name (with or without extension) appears in the
    profile's provenance or name: flights the profile was calibrated on."""
    words = _stems(profile.provenance + " " + profile.name)
    hits = []
    for f in flights:
        base = f.name.split("#")[0]
        if base in words or Path(base).stem in words:
            hits.append(f.name)
    return hits


def _evaluate_file_job(job: tuple[FlightSpec, EvalConfig]) -> FileResult:
    return evaluate_file(*job)


def evaluate(
    dataset: str | Path | Sequence[FlightSpec],
    cfg: EvalConfig,
    *,
    jobs: int = 1,
    progress: Callable[[int], None] | None = None,
) -> Evaluation:
    """Evaluates every flight of ``dataset`` (folder, manifest or specs)."""
    specs = find_flights(dataset) if isinstance(dataset, str | Path) else list(dataset)
    results = map_tasks(_evaluate_file_job, [(s, cfg) for s in specs], jobs=jobs, progress=progress)
    outcomes = [o for r in results for o in r.outcomes]
    flights = [f for r in results for f in r.flights]
    notes = [n for r in results for n in r.notes]
    warns: list[str] = []
    for label, prof in cfg.profiles:
        hits = provenance_overlap(prof, flights)
        if hits:
            warns.append(
                f"profile [{label}] names {len(hits)} evaluation flight(s) in its provenance "
                f"(calibrated on them?): {', '.join(hits[:8])}{' ...' if len(hits) > 8 else ''}"
            )
    return Evaluation(config=cfg, outcomes=outcomes, flights=flights, notes=notes, warnings=warns)
