"""``cbefore evaluate``: the paper's Table 4 over a labelled data set, with baselines.

    cbefore evaluate DATASET --profile FILE [--profile LABEL=FILE ...] [--baselines]
                     [--json] [--per-flight OUT.csv] [--markdown OUT.md] [--jobs N]

DATASET is a folder of flight logs (tlog/ulg/bbl/csv, with ``.labels.json`` sidecars or
attitude) or a ``manifest.json``. Each ``--profile`` is a row (e.g. data-driven vs assumed LOC
distribution); ``--baselines`` adds, per profile, the largest Bayesian window alone and the
AC1 prior alone, and once an attitude-threshold monitor (PX4 FailureDetector style).
Definitions: docs/evaluation.md.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from tqdm import tqdm

from cbefore.errors import ConfigError
from cbefore.evaluation import EvalConfig, evaluate, find_flights
from cbefore.evaluation.baselines import ATTITUDE_LIMIT_DEG, ATTITUDE_TRIGGER_S
from cbefore.evaluation.flyaway import kind_confusion
from cbefore.evaluation.report import (
    flights_overview,
    table_markdown,
    table_text,
    to_json,
    write_per_flight_csv,
)
from cbefore.labels import LABEL_RULE_HELP, parse_label_rule
from cbefore.profiles import load_profile

__all__ = ["parse_profile_args", "register", "run"]


def register(subparsers: Any) -> None:
    """Adds the ``evaluate`` command."""
    p: argparse.ArgumentParser = subparsers.add_parser(
        "evaluate",
        help="Table 4 (TP/FN/TN/SysID FP/early FP, forecast error, lead time) over a data set",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("dataset", metavar="DATASET", help="folder of flight logs or manifest.json")
    p.add_argument(
        "--data-root",
        metavar="DIR",
        help="folder a manifest's files are relative to and must lie in (default: its own)",
    )
    p.add_argument(
        "--profile",
        action="append",
        required=True,
        metavar="[LABEL=]FILE",
        help="profile JSON; repeat for several rows (label defaults to the profile's name)",
    )
    p.add_argument("--baselines", action="store_true", help="add the baseline detectors")
    p.add_argument("--json", action="store_true", help="print JSON instead of the table")
    p.add_argument("--per-flight", metavar="OUT.csv", help="write every (flight, method) row")
    p.add_argument("--markdown", metavar="OUT.md", help="also write the table as markdown")
    p.add_argument("--jobs", type=int, default=1, metavar="N", help="worker processes (1)")
    p.add_argument(
        "--default-lead-s",
        type=float,
        metavar="S",
        help=(
            "flights without a manoeuvre-start label: take it S seconds before LOC/flyaway "
            "(default: none, every pre-LOC warning is a TP and no early FP is possible)"
        ),
    )
    p.add_argument(
        "--attitude-limit-deg",
        type=float,
        default=ATTITUDE_LIMIT_DEG,
        help=f"attitude baseline limit (PX4 FD_FAIL_R/P; default {ATTITUDE_LIMIT_DEG:g})",
    )
    p.add_argument(
        "--attitude-trigger-s",
        type=float,
        default=ATTITUDE_TRIGGER_S,
        help=f"attitude baseline trigger time (PX4 FD_FAIL_*_TTRI; default {ATTITUDE_TRIGGER_S:g})",
    )
    p.add_argument("--method", choices=("linear", "zoh"), default="linear", help="resampling")
    p.add_argument("--label-rule", default="eq1", metavar="RULE", help=LABEL_RULE_HELP)
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def parse_profile_args(items: list[str]) -> list[tuple[str, Any]]:
    """``[LABEL=]FILE`` items -> (label, Profile)."""
    out: list[tuple[str, Any]] = []
    for item in items:
        label, sep, path = item.partition("=")
        if not sep or not label or Path(item).exists():
            label, path = "", item
        prof = load_profile(path)
        out.append((label or prof.name, prof))
    labels = [label for label, _ in out]
    if len(set(labels)) != len(labels):
        raise ConfigError(f"profile labels must differ, got {labels}; use LABEL=FILE")
    return out


def run(args: argparse.Namespace) -> int:
    """Runs the command; returns the exit code."""
    if args.jobs < 1:
        raise ConfigError(f"--jobs {args.jobs}; allowed: >= 1")
    if args.default_lead_s is not None and not args.default_lead_s > 0:
        raise ConfigError(f"--default-lead-s {args.default_lead_s}; allowed: > 0")
    if not args.attitude_limit_deg > 0 or args.attitude_trigger_s < 0:
        raise ConfigError("--attitude-limit-deg must be > 0 and --attitude-trigger-s >= 0")
    profiles = parse_profile_args(args.profile)
    cfg = EvalConfig(
        profiles=tuple(profiles),
        baselines=args.baselines,
        attitude_limit_deg=args.attitude_limit_deg,
        attitude_trigger_s=args.attitude_trigger_s,
        default_lead_s=args.default_lead_s,
        resample=args.method,
        label_rule=parse_label_rule(args.label_rule),
    )
    specs = find_flights(args.dataset, args.data_root)
    bar = tqdm(
        total=len(specs),
        unit="file",
        desc="evaluating",
        file=sys.stderr,
        disable=args.no_progress or not sys.stderr.isatty(),
    )
    try:
        ev = evaluate(specs, cfg, jobs=args.jobs, progress=bar.update)
    finally:
        bar.close()
    summaries = ev.summaries()
    if args.per_flight:
        write_per_flight_csv(ev.outcomes, args.per_flight)
    if args.markdown:
        Path(args.markdown).write_text(table_markdown(summaries) + "\n", encoding="utf-8")
    for w in ev.warnings:
        print(f"cbefore evaluate: warning: {w}", file=sys.stderr)
    if args.json:
        print(json.dumps(to_json(ev), indent=2))
        return 0
    print(
        f"data set: {args.dataset} ({len(ev.flights)} flight(s) evaluated; "
        f"label rule {cfg.label_rule.text})"
    )
    for line in flights_overview(ev.flights):
        print(line)
    print("profiles (calibration data named by their provenance):")
    for label, prof in profiles:
        print(f"  [{label}] {prof.name}: {prof.provenance}")
        print(
            f"      {prof.sample_rate_hz:g} Hz, layout {prof.layout.name}, signals "
            f"{', '.join(prof.signals)}, windows {prof.detector_windows}, lambda {prof.threshold}"
        )
    if not ev.warnings:
        print("  no evaluation flight is named in a profile's provenance")
    print()
    print(table_text(summaries))
    kinds = kind_confusion(ev.outcomes)
    if kinds:
        print()
        for line in kinds:
            print(line)
    if ev.notes:
        print()
        for n in ev.notes[:20]:
            print(f"note: {n}")
        if len(ev.notes) > 20:
            print(f"note: ... {len(ev.notes) - 20} more (see --json)")
    if args.per_flight:
        print(f"per-flight rows: {args.per_flight}")
    return 0
