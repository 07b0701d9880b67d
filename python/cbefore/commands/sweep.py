"""``cbefore sweep``: sweep indicator, detrend window, AC1 window, detector windows, lambda
and signals.

    cbefore sweep DATASET --preset cinego --layout betaflight-quadx \\
        --detrend 10,25 --ac1 25,50 --windows 150:500:750 --windows 200:500:750 \\
        --lambda 0.85,0.88,0.9 --signals u_p,u_q --signals u_p,u_q,u_r [--jobs 2]

Each grid point is calibrated on a calibration split (``--calibration DIR``, or the first
``--calibration-fraction`` of each scenario of DATASET by seed) and scored on the rest (the
evaluation split), with the full cascade. Ranked by: TP rate subject to SysID FP rate <=
``--max-sysid-fp-rate`` and early FP rate <= ``--max-early-fp-rate``, then median lead time,
then |mean forecast error|. Runs on local processes (``--jobs``), or on Dask distributed:
``--scheduler local-dask`` (a loopback-only LocalCluster of ``--jobs`` workers) or
``--scheduler tcp://host:8786`` (workers must see the flight files at the same paths).
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
from pathlib import Path
from typing import Any

from tqdm import tqdm

import cbefore
from cbefore.errors import ConfigError
from cbefore.evaluation.dataset import find_flights
from cbefore.evaluation.sweep import (
    Grid,
    Objective,
    SweepRow,
    build_profile,
    indicator_kwargs,
    make_tasks,
    split_specs,
    sweep,
)
from cbefore.profiles import save_profile

__all__ = ["register", "run"]


def register(subparsers: Any) -> None:
    """Adds the ``sweep`` command."""
    p: argparse.ArgumentParser = subparsers.add_parser(
        "sweep",
        help="sweep EWS / detector parameters: calibrate on one split, score on another",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("dataset", metavar="DATASET", help="folder of flight logs or manifest.json")
    p.add_argument(
        "--data-root",
        metavar="DIR",
        help="folder a manifest's files are relative to and must lie in (default: its own)",
    )
    p.add_argument("--preset", required=True, choices=cbefore.PRESETS, help="paper preset")
    p.add_argument("--layout", required=True, choices=cbefore.BUILTIN_LAYOUTS, help="motor layout")
    p.add_argument("--rate", type=float, help="profile rate, Hz (rescales the preset's windows)")
    p.add_argument("--calibration", metavar="DATASET", help="separate calibration data set")
    p.add_argument(
        "--calibration-fraction",
        type=float,
        default=0.5,
        help="without --calibration: fraction of each scenario that calibrates (0.5)",
    )
    p.add_argument(
        "--signals",
        action="append",
        metavar="S,S,...",
        help="signal set to stack, e.g. u_p,u_q (repeat for several; default u_p,u_q,u_r)",
    )
    p.add_argument(
        "--indicator",
        action="append",
        metavar="KIND",
        help=(
            "indicator to sweep (repeatable): ac1 (the presets'), ar2[:WINDOW_S[:LAG_S]] "
            "(AR(2) root modulus, window and lag in seconds; --ac1 does not apply to it) or "
            "ar2d[:WINDOW_S[:LAG_S]] (the same fit's damping, 1 - zeta); default: the preset's"
        ),
    )
    p.add_argument("--detrend", metavar="W,W,...", help="moving-average windows, samples")
    p.add_argument("--ac1", metavar="W,W,...", help="AC1 windows, samples")
    p.add_argument(
        "--windows", action="append", metavar="D1:D2:D3", help="detector windows (repeatable)"
    )
    p.add_argument("--lambda", dest="thresholds", metavar="L,L,...", help="thresholds")
    p.add_argument("--loc-reference", choices=("data", "assumed"), default="data")
    p.add_argument("--max-sysid-fp-rate", type=float, default=Objective.max_sysid_fp_rate)
    p.add_argument("--max-early-fp-rate", type=float, default=Objective.max_early_fp_rate)
    p.add_argument("--scheduler", default="processes", help="processes | local-dask | tcp://H:P")
    p.add_argument("--jobs", type=int, default=1, metavar="N", help="workers (1)")
    p.add_argument("--top", type=int, default=10, help="rows to print (10)")
    p.add_argument("--csv", metavar="OUT.csv", help="write every grid point")
    p.add_argument("--json", action="store_true", help="print JSON instead of the table")
    p.add_argument("--write-best", metavar="PROFILE.json", help="save the best point's profile")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def _ints(text: str | None, what: str) -> tuple[int | None, ...]:
    if not text:
        return (None,)
    try:
        vals = tuple(int(x) for x in text.split(","))
    except ValueError as e:
        raise ConfigError(f"{what} {text!r}: comma-separated integers expected") from e
    if any(v < 2 for v in vals):
        raise ConfigError(f"{what} {text!r}: windows must be >= 2 samples")
    return vals


def parse_grid(args: argparse.Namespace) -> Grid:
    """The grid from the command line."""
    signals = tuple(
        tuple(s.strip() for s in item.split(",")) for item in (args.signals or ["u_p,u_q,u_r"])
    )
    for sig in signals:
        if not all(sig) or len(set(sig)) != len(sig):
            raise ConfigError(f"--signals {','.join(sig)!r}: empty or repeated name")
    windows: list[tuple[int, ...] | None] = []
    for item in args.windows or []:
        try:
            w = tuple(int(x) for x in item.split(":"))
        except ValueError as e:
            raise ConfigError(f"--windows {item!r}: D1:D2:... integers expected") from e
        if len(w) < 2 or list(w) != sorted(set(w)):
            raise ConfigError(f"--windows {item!r}: at least two increasing windows")
        windows.append(w)
    thresholds: tuple[float | None, ...] = (None,)
    if args.thresholds:
        try:
            thresholds = tuple(float(x) for x in args.thresholds.split(","))
        except ValueError as e:
            raise ConfigError(f"--lambda {args.thresholds!r}: numbers expected") from e
        if not all(0.0 < t < 1.0 for t in thresholds if t is not None):
            raise ConfigError(f"--lambda {args.thresholds!r}: thresholds in (0, 1)")
    indicators = tuple(args.indicator) if args.indicator else (None,)
    for ind in indicators:
        indicator_kwargs(ind)  # a typed error for a bad spec, before any flight is read
    return Grid(
        signals=signals,
        indicators=indicators,
        detrend=_ints(args.detrend, "--detrend"),
        ac1=_ints(args.ac1, "--ac1"),
        windows=tuple(windows) or (None,),
        thresholds=thresholds,
    )


def _fmt(x: float | None, d: int = 2) -> str:
    return "–" if x is None else f"{x:.{d}f}"


def table(rows: list[SweepRow]) -> str:
    """Ranked rows as aligned text."""
    head = [
        "rank", "ok", "signals", "indicator", "MA", "window", "windows", "lambda", "TP",
        "SysID FP",
        "early FP", "lead med s", "err mean (std) s",
    ]  # fmt: skip
    body = [
        [
            str(r.rank),
            "yes" if r.feasible else "no",
            r.signals,
            r.indicator,
            str(r.detrend),
            str(r.ac1),
            r.windows,
            f"{r.threshold:g}",
            f"{r.tp}/{r.n_loc}",
            f"{r.sysid_fp}/{r.n_nominal}",
            str(r.early_fp),
            _fmt(r.lead_median_s),
            f"{_fmt(r.error_mean_s, 3)} ({_fmt(r.error_std_s, 3)})",
        ]
        for r in rows
    ]
    allr = [head, *body]
    widths = [max(len(x[i]) for x in allr) for i in range(len(head))]
    return "\n".join("  ".join(c.rjust(w) for c, w in zip(x, widths, strict=True)) for x in allr)


def run(args: argparse.Namespace) -> int:
    """Runs the command; returns the exit code."""
    if args.jobs < 1:
        raise ConfigError(f"--jobs {args.jobs}; allowed: >= 1")
    grid = parse_grid(args)
    specs = find_flights(args.dataset, args.data_root)
    if args.calibration:
        cal = find_flights(args.calibration, args.data_root)
        ev = specs
        names = {Path(s.path).resolve() for s in cal}
        overlap = [s.name for s in ev if Path(s.path).resolve() in names]
        if overlap:
            raise ConfigError(f"calibration and evaluation share flights: {overlap[:5]}")
    else:
        cal, ev = split_specs(specs, args.calibration_fraction)
    objective = Objective(args.max_sysid_fp_rate, args.max_early_fp_rate)
    tasks = make_tasks(
        grid,
        preset=args.preset,
        layout=args.layout,
        calibration=cal,
        evaluation=ev,
        rate_hz=args.rate,
        loc_reference=args.loc_reference,
    )
    if not args.json:
        print(
            f"sweep: {grid.size} grid point(s) in {len(tasks)} task(s) on {args.scheduler}"
            f"{'' if args.scheduler.startswith('tcp') else f' ({args.jobs} worker(s))'}\n"
            f"calibration split: {len(cal)} file(s) ({', '.join(s.name for s in cal[:6])}"
            f"{' ...' if len(cal) > 6 else ''})\n"
            f"evaluation split: {len(ev)} file(s) ({', '.join(s.name for s in ev[:6])}"
            f"{' ...' if len(ev) > 6 else ''})\nobjective: {objective.describe()}",
            flush=True,
        )
    bar = tqdm(
        total=len(tasks),
        unit="task",
        file=sys.stderr,
        disable=args.no_progress or not sys.stderr.isatty(),
    )
    try:
        rows = sweep(
            tasks, objective=objective, scheduler=args.scheduler, jobs=args.jobs,
            progress=bar.update,
        )  # fmt: skip
    finally:
        bar.close()
    if args.csv:
        with Path(args.csv).open("w", newline="", encoding="utf-8") as fh:
            w = csv.DictWriter(fh, fieldnames=list(SweepRow.__dataclass_fields__))
            w.writeheader()
            for r in rows:
                w.writerow({k: "" if v is None else v for k, v in r.as_dict().items()})
    if args.write_best and rows:
        best = rows[0]
        task = next(
            t
            for t in tasks
            if ",".join(t.signals) == best.signals
            and (t.indicator or "ac1") == best.indicator
            and (t.detrend is None or t.detrend == best.detrend)
            and (t.ac1 is None or t.ac1 == best.ac1)
            and (t.windows is None or ":".join(map(str, t.windows)) == best.windows)
        )
        save_profile(build_profile(task, best.threshold), args.write_best)
    if args.json:
        print(
            json.dumps(
                {"objective": objective.describe(), "rows": [r.as_dict() for r in rows]}, indent=2
            )
        )
        return 0
    print()
    print(table(rows[: args.top]))
    if len(rows) > args.top:
        print(f"... {len(rows) - args.top} more (--csv for all)")
    if args.write_best:
        print(f"best profile written to {args.write_best}")
    return 0
