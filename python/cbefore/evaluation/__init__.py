"""Evaluation harness: the paper's Table 4 over a labelled data set, baselines side by side,
per-flight CSV, and parameter sweeps (see docs/evaluation.md).

    from cbefore.evaluation import EvalConfig, evaluate
    ev = evaluate("flights/", EvalConfig(profiles=(("data-driven", profile),), baselines=True))
    for s in ev.summaries(): print(s.method, s.tp, s.n_loc)
"""

from __future__ import annotations

from cbefore.evaluation.baselines import (
    ac1_prior,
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
    attitude_at,
    classify,
    summarise,
)
from cbefore.evaluation.report import (
    flights_overview,
    table_markdown,
    table_text,
    to_json,
    write_per_flight_csv,
)
from cbefore.evaluation.runner import (
    EvalConfig,
    Evaluation,
    FlightInfo,
    evaluate,
    evaluate_file,
    provenance_overlap,
)

__all__ = [
    "EvalConfig",
    "Evaluation",
    "FlightInfo",
    "FlightOutcome",
    "FlightSpec",
    "LoadedFlight",
    "MethodSummary",
    "Warnings",
    "ac1_prior",
    "ac1_prior_warnings",
    "attitude_at",
    "attitude_warnings",
    "cascade_warnings",
    "classify",
    "evaluate",
    "evaluate_file",
    "find_flights",
    "flights_overview",
    "load_flight_file",
    "provenance_overlap",
    "single_window_warnings",
    "summarise",
    "table_markdown",
    "table_text",
    "to_json",
    "write_per_flight_csv",
]
