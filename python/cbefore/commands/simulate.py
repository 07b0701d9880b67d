"""``cbefore simulate`` (one flight) and ``cbefore dataset`` (many flights + manifest).

    cbefore simulate --scenario yaw-loc --platform cinego --seed 7 -o flight.tlog
    cbefore dataset -o DIR --platform cinego --loc 50 --nominal 12 --flyaway 3 --jobs 2

Each flight file gets a ``<file>.labels.json`` sidecar; ``dataset`` also writes
``manifest.json`` listing every flight with its labels. Flights are pure functions of
(scenario, platform, seed): ``dataset`` gives flight k of each scenario the seed
``seed_start + k``.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

from cbefore import __version__
from cbefore.sim import PLATFORMS, SCENARIOS, simulate
from cbefore.sim.writers import labels_path, write_flight

__all__ = ["register"]

_SCENARIO_SHORT = {"yaw-loc": "loc", "nominal": "nominal", "flyaway": "flyaway"}


def _add_common(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--platform",
        default="cinego",
        choices=sorted(PLATFORMS),
        help="vehicle (default: cinego)",
    )
    p.add_argument(
        "--rate",
        type=float,
        default=500.0,
        metavar="HZ",
        help="telemetry rate, must divide 2000 Hz (default: 500)",
    )
    p.add_argument(
        "--drop",
        type=float,
        default=0.0,
        metavar="P",
        help="fraction of telemetry samples dropped at random (default: 0)",
    )
    p.add_argument(
        "--duration",
        type=float,
        default=None,
        metavar="S",
        help="flight length in seconds (default: the scenario's; LOC flights end 0.5 s after LOC)",
    )


def register(subparsers: Any) -> None:
    """Adds the ``simulate`` and ``dataset`` subcommands."""
    sim = subparsers.add_parser(
        "simulate",
        help="simulate one flight and write it as .tlog or .csv (+ .labels.json)",
        description=(
            "Simulate one multirotor flight (Betaflight-like controller, ESC telemetry) and "
            "write it with a label sidecar. Format from the output extension."
        ),
    )
    sim.add_argument("--scenario", required=True, choices=SCENARIOS, help="flight scenario")
    sim.add_argument("--seed", type=int, default=0, help="random seed (default: 0)")
    sim.add_argument("-o", "--output", required=True, type=Path, help="output .tlog or .csv")
    _add_common(sim)
    sim.set_defaults(func=_run_simulate)

    ds = subparsers.add_parser(
        "dataset",
        help="simulate a labelled data set of LOC, nominal and flyaway flights",
        description=(
            "Simulate many flights into a directory: flight files, label sidecars and a "
            "manifest.json listing every flight with its labels."
        ),
    )
    ds.add_argument("-o", "--output", required=True, type=Path, help="output directory")
    ds.add_argument("--loc", type=int, default=50, metavar="N", help="yaw-LOC flights (50)")
    ds.add_argument("--nominal", type=int, default=12, metavar="N", help="nominal flights (12)")
    ds.add_argument("--flyaway", type=int, default=0, metavar="N", help="flyaway flights (0)")
    ds.add_argument("--seed-start", type=int, default=0, metavar="S", help="first seed (0)")
    ds.add_argument("--format", choices=("tlog", "csv"), default="tlog", help="file format")
    ds.add_argument("--jobs", type=int, default=1, metavar="N", help="worker processes (1)")
    ds.add_argument("--no-progress", action="store_true", help="no progress bar")
    _add_common(ds)
    ds.set_defaults(func=_run_dataset)


def _check_common(args: argparse.Namespace) -> str | None:
    seed = args.seed_start if hasattr(args, "seed_start") else args.seed
    if seed < 0:
        return "seeds must be >= 0"
    if not 0.0 <= args.drop < 1.0:
        return "--drop must be in [0, 1)"
    if args.duration is not None and args.duration <= 0.0:
        return "--duration must be > 0"
    return None


def _run_simulate(args: argparse.Namespace) -> int:
    problem = _check_common(args)
    out: Path = args.output
    if problem is None and out.suffix.lower() not in (".tlog", ".csv"):
        problem = f"output {out} must end in .tlog or .csv"
    if problem:
        print(f"cbefore simulate: error: {problem}", file=sys.stderr)
        return 2
    flight = simulate(
        args.scenario,
        args.platform,
        args.seed,
        rate_hz=args.rate,
        duration_s=args.duration,
        drop_prob=args.drop,
    )
    out.parent.mkdir(parents=True, exist_ok=True)
    write_flight(flight, out)
    loc = "none" if flight.loc_time_s is None else f"{flight.loc_time_s:.3f} s"
    print(
        f"{out}: {flight.scenario} on {flight.platform}, seed {flight.seed}, "
        f"{len(flight.t_s)} samples at {flight.rate_hz:g} Hz, {flight.duration_s:.2f} s, "
        f"manoeuvre at {flight.manoeuvre_start_s:.3f} s, LOC {loc}; labels in "
        f"{labels_path(out).name}"
    )
    return 0


def _one(job: tuple[str, str, int, float, float | None, float, str, str]) -> dict[str, Any]:
    scenario, platform, seed, rate, duration, drop, fmt, path = job
    flight = simulate(scenario, platform, seed, rate_hz=rate, duration_s=duration, drop_prob=drop)
    write_flight(flight, path, fmt)
    return {"file": Path(path).name, "labels_file": labels_path(path).name, **flight.labels}


def _run_dataset(args: argparse.Namespace) -> int:
    problem = _check_common(args)
    if problem is None and min(args.loc, args.nominal, args.flyaway) < 0:
        problem = "flight counts must be >= 0"
    if problem is None and args.jobs < 1:
        problem = "--jobs must be >= 1"
    if problem:
        print(f"cbefore dataset: error: {problem}", file=sys.stderr)
        return 2
    out: Path = args.output
    out.mkdir(parents=True, exist_ok=True)
    jobs: list[tuple[str, str, int, float, float | None, float, str, str]] = []
    for scenario, count in (
        ("yaw-loc", args.loc),
        ("nominal", args.nominal),
        ("flyaway", args.flyaway),
    ):
        for k in range(count):
            seed = args.seed_start + k
            name = f"{args.platform}_{_SCENARIO_SHORT[scenario]}_{seed:04d}.{args.format}"
            jobs.append(
                (
                    scenario,
                    args.platform,
                    seed,
                    args.rate,
                    args.duration,
                    args.drop,
                    args.format,
                    str(out / name),
                )
            )
    from tqdm import tqdm

    bar = tqdm(total=len(jobs), unit="flight", disable=args.no_progress, file=sys.stderr)
    results: list[dict[str, Any]] = []
    try:
        if args.jobs == 1 or len(jobs) <= 1:
            for job in jobs:
                results.append(_one(job))
                bar.update()
        else:
            # spawn: forking a process that may hold threads is unsafe (and warns on 3.12+)
            ctx = multiprocessing.get_context("spawn")
            with ProcessPoolExecutor(max_workers=args.jobs, mp_context=ctx) as pool:
                for res in pool.map(_one, jobs):
                    results.append(res)
                    bar.update()
    finally:
        bar.close()
    manifest = {
        "cbefore_version": __version__,
        "platform": args.platform,
        "format": args.format,
        "rate_hz": args.rate,
        "layout": "betaflight-quadx",
        "seed_start": args.seed_start,
        "counts": {"yaw-loc": args.loc, "nominal": args.nominal, "flyaway": args.flyaway},
        "flights": results,
    }
    (out / "manifest.json").write_text(json.dumps(manifest, indent=2) + "\n", encoding="utf-8")
    n_loc = sum(1 for r in results if r["loc"])
    print(
        f"{out}: {len(results)} flights ({n_loc} reached LOC), manifest.json written",
    )
    return 0
