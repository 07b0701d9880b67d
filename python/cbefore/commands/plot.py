"""``cbefore plot``: paper-style figures (PNG).

    cbefore plot ews LOG --profile FILE [--signal u_q] -o ews.png
    cbefore plot detectors LOG --profile FILE -o detectors.png
    cbefore plot performance PER_FLIGHT.csv [--method NAME ...] -o performance.png
    cbefore plot references --profile [LABEL=]FILE [--profile ...] -o references.png

``ews``: raw rotor-speed difference, detrended, AC1 with the LOC label shaded. ``detectors``:
probability of each detector window and the forecast against the actual time to LOC.
``performance``: from ``cbefore evaluate --per-flight``: dt_LOC vs actual time to LOC and the
forecast errors of the true positives. ``references``: nominal and LOC reference distributions
(assumed vs data-driven).
"""

from __future__ import annotations

import argparse
import csv
import math
from pathlib import Path
from typing import Any

import numpy as np

from cbefore._core import SIGNAL_NAMES, rotor_speed_differences
from cbefore.errors import ConfigError, LogReadError
from cbefore.evaluation.dataset import FlightSpec, LoadedFlight, load_flight_file
from cbefore.plots import (
    close,
    plot_detector_forecast,
    plot_ews_construction,
    plot_performance,
    plot_reference_distributions,
)
from cbefore.profiles import load_profile
from cbefore.stream import run_stream

__all__ = ["read_performance_points", "register"]

_SIGNALS = ("u_p", "u_q", "u_r")  # columns of rotor_speed_differences


def register(subparsers: Any) -> None:
    """Adds the ``plot`` command and its subcommands."""
    p: argparse.ArgumentParser = subparsers.add_parser(
        "plot",
        help="figures: EWS construction, detector windows, performance, references",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    sub = p.add_subparsers(dest="plot_kind", metavar="KIND", required=True)

    def common(q: argparse.ArgumentParser) -> None:
        q.add_argument("-o", "--output", required=True, metavar="PNG", help="file to write")
        q.add_argument("--title", default="", help="figure title")

    e = sub.add_parser("ews", help="raw signal, detrended, AC1 of one flight")
    e.add_argument("log", metavar="LOG", help="flight log")
    e.add_argument("--profile", required=True, metavar="FILE", help="profile JSON")
    e.add_argument("--signal", default="u_q", choices=SIGNAL_NAMES, help="signal (default u_q)")
    e.add_argument("--log-index", type=int, default=0, help="log within the file (default 0)")
    common(e)
    e.set_defaults(func=_run_ews)

    d = sub.add_parser("detectors", help="detector windows and forecast validation")
    d.add_argument("log", metavar="LOG", help="flight log")
    d.add_argument("--profile", required=True, metavar="FILE", help="profile JSON")
    d.add_argument("--log-index", type=int, default=0, help="log within the file (default 0)")
    common(d)
    d.set_defaults(func=_run_detectors)

    f = sub.add_parser("performance", help="dt_LOC vs actual time to LOC over an evaluation")
    f.add_argument("csv", metavar="PER_FLIGHT.csv", help="from `cbefore evaluate --per-flight`")
    f.add_argument(
        "--method",
        action="append",
        help="method rows to plot (default: every C-BeFore row); repeatable",
    )
    common(f)
    f.set_defaults(func=_run_performance)

    r = sub.add_parser("references", help="nominal and LOC reference distributions")
    r.add_argument(
        "--profile", action="append", required=True, metavar="[LABEL=]FILE", help="repeatable"
    )
    common(r)
    r.set_defaults(func=_run_references)
    p.set_defaults(func=lambda _a: 2)


def _flight(path: str, index: int) -> LoadedFlight:
    flights = load_flight_file(FlightSpec(path=path))
    if not 0 <= index < len(flights):
        raise LogReadError(path, f"--log-index {index}: the file holds {len(flights)} log(s)")
    return flights[index]


def _done(fig: Any, out: str) -> int:
    close(fig)
    print(f"wrote {out}")
    return 0


def _run_ews(args: argparse.Namespace) -> int:
    prof = load_profile(args.profile)
    names = [s.split("/")[0] for s in prof.signals]
    if args.signal not in names:
        raise ConfigError(f"--signal {args.signal}: the profile stacks {', '.join(names)}")
    k = names.index(args.signal)
    fl = _flight(args.log, args.log_index)
    res = run_stream(fl.log, prof)
    if args.signal == "u_t":  # the collective: mean rotor speed
        raw = np.asarray(fl.log.rpm, dtype=np.float64).mean(axis=1)
    else:
        raw = rotor_speed_differences(fl.log.rpm, prof.layout)[:, _SIGNALS.index(args.signal)]
    _, dw, aw = prof.ews_specs[k]
    kind = prof.indicators[k]["kind"]
    fig = plot_ews_construction(
        raw_t=fl.log.t_s,
        raw=raw,
        t=np.asarray(res.t),
        detrended=np.asarray(res.detrended)[:, k],
        ac1=np.asarray(res.ews)[:, k],
        signal=args.signal,
        detrend_window=dw,
        ac1_window=aw,
        indicator="AC1" if kind == "ac1" else "AR(2) modulus",
        loc_time_s=fl.labels.loc_time_s,
        manoeuvre_start_s=fl.labels.manoeuvre_start_s,
        title=args.title or f"{fl.name}: early-warning signal {args.signal}",
        path=args.output,
    )
    return _done(fig, args.output)


def _run_detectors(args: argparse.Namespace) -> int:
    prof = load_profile(args.profile)
    fl = _flight(args.log, args.log_index)
    res = run_stream(fl.log, prof)
    fig = plot_detector_forecast(
        res,
        prof,
        loc_time_s=fl.labels.loc_time_s,
        manoeuvre_start_s=fl.labels.manoeuvre_start_s,
        title=args.title or f"{fl.name}: detector windows of {prof.name}",
        path=args.output,
    )
    return _done(fig, args.output)


def _num(s: str | None) -> float:
    try:
        return float(s) if s not in (None, "") else math.nan
    except ValueError:
        return math.nan


def read_performance_points(
    path: str | Path, methods: list[str] | None = None
) -> dict[str, tuple[np.ndarray[Any, np.dtype[np.float64]], np.ndarray[Any, np.dtype[np.float64]]]]:
    """(lead time, dt_LOC) of the true positives per method from a per-flight CSV."""
    p = Path(path)
    try:
        with p.open(encoding="utf-8", newline="") as fh:
            rows = list(csv.DictReader(fh))
    except (OSError, UnicodeDecodeError, csv.Error) as e:
        raise ConfigError(f"{p}: cannot read per-flight CSV: {e}") from e
    if rows and not {"method", "outcome", "lead_time_s", "first_dt_loc_s"} <= set(rows[0]):
        raise ConfigError(f"{p}: not a `cbefore evaluate --per-flight` CSV")
    present = list(dict.fromkeys(r["method"] for r in rows))
    chosen = methods or [m for m in present if m.startswith("C-BeFore")]
    unknown = [m for m in chosen if m not in present]
    if unknown:
        raise ConfigError(f"methods not in {p}: {unknown}; present: {present}")
    out = {}
    for m in chosen:
        tp = [r for r in rows if r["method"] == m and r["outcome"] == "TP"]
        out[m] = (
            np.asarray([_num(r["lead_time_s"]) for r in tp], dtype=np.float64),
            np.asarray([_num(r["first_dt_loc_s"]) for r in tp], dtype=np.float64),
        )
    return out


def _run_performance(args: argparse.Namespace) -> int:
    pts = read_performance_points(args.csv, args.method)
    fig = plot_performance(pts, title=args.title, path=args.output)
    return _done(fig, args.output)


def _run_references(args: argparse.Namespace) -> int:
    from cbefore.commands.evaluate import parse_profile_args

    profiles = parse_profile_args(args.profile)
    fig = plot_reference_distributions(profiles, title=args.title, path=args.output)
    return _done(fig, args.output)
