"""``cbefore demo``: the monitor at work in one command, on a built-in default, no data needed.

1. Simulates calibration flights of a built-in platform (nominal and yaw-induced LOC, seeds
   1000+), and two unseen test flights (one yaw-LOC, one nominal; ``--seed``).
2. Calibrates: nominal references from the nominal flights, data-driven LOC references from the
   LOC flights (or the paper's assumed U[0.9, 1] with ``--loc-reference assumed``). Signals
   whose AC1 shows no critical slowing down before LOC in the calibration flights (LOC median
   not above the nominal 75th percentile) are left out of the stack, and the report says so.
3. Runs the unseen flights through the one streaming path (as replay) and prints a timeline (manoeuvre start, first
   forecast and its dt_LOC, "LOC now", LOC label) and writes a PNG per flight.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from cbefore._core import STATE_CODES, Profile
from cbefore.calibration import Calibration, calibrate
from cbefore.plots import close, plot_monitor_run
from cbefore.profiles import save_profile
from cbefore.sim import PLATFORMS, simulate
from cbefore.sim.flight import Flight
from cbefore.stream import StreamResult, run_stream

__all__ = ["register", "run"]

CALIBRATION_SEED = 1000
PRESET_FOR_PLATFORM = {"cinego": "cinego", "datacan75": "datacan75"}


def register(subparsers: Any) -> None:
    """Adds the ``demo`` command."""
    p: argparse.ArgumentParser = subparsers.add_parser(
        "demo",
        help="simulate, calibrate and forecast LOC on a built-in platform (no data needed)",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--platform", default="cinego", choices=sorted(PRESET_FOR_PLATFORM))
    p.add_argument("--seed", type=int, default=7, help="seed of the two unseen test flights")
    p.add_argument("--calibration-flights", type=int, default=6, help="per scenario (>= 1)")
    p.add_argument("--loc-reference", choices=("data", "assumed"), default="data")
    p.add_argument("-o", "--out", default="cbefore-demo", help="output folder (PNG, profile)")
    p.set_defaults(func=run)


def _timeline(name: str, flight: Flight, res: StreamResult) -> list[str]:
    t, dt, state = res.t, res.dt_loc_s, res.state
    lines = [f"{name} flight ({flight.scenario}, seed {flight.seed}, {flight.duration_s:.2f} s):"]
    filling = (STATE_CODES["inactive"], STATE_CODES["warming_up"])
    active = np.flatnonzero(~np.isin(state, filling))
    if active.size:
        lines.append(f"  {t[active[0]]:6.2f} s  monitor ready (windows filled)")
    lines.append(f"  {flight.manoeuvre_start_s:6.2f} s  manoeuvre starts")
    warn = np.flatnonzero(np.isfinite(dt))
    first_now = np.flatnonzero(np.asarray(res.loc_now))
    if warn.size:
        i = int(warn[0])
        kind = (
            "LOC now" if dt[i] == 0 else f"forecast: LOC in {dt[i]:.2f} s (at {t[i] + dt[i]:.2f} s)"
        )
        lines.append(f"  {t[i]:6.2f} s  first warning, {kind}")
    else:
        lines.append("           no warning")
    if first_now.size and (not warn.size or first_now[0] != warn[0]):
        lines.append(f"  {t[first_now[0]]:6.2f} s  LOC now (largest window detects)")
    if flight.loc_time_s is not None:
        lines.append(f"  {flight.loc_time_s:6.2f} s  LOC (|roll| or |pitch| > 90 deg)")
        if warn.size:
            lead = flight.loc_time_s - t[int(warn[0])]
            err = t[int(warn[0])] + dt[int(warn[0])] - flight.loc_time_s
            lines.append(f"           lead time {lead:.2f} s, forecast error {err:+.2f} s")
    else:
        lines.append("           no LOC in this flight" + (" (false alarm)" if warn.size else ""))
    return lines


def _select_signals(cal: Calibration) -> tuple[list[str], list[str]]:
    keep, notes = [], []
    for s in cal.summaries:
        name = s.label.split("/")[0]
        if s.loc_median is not None and s.loc_median > s.nominal_q75:
            keep.append(name)
        else:
            notes.append(
                f"{name}: AC1 before LOC (median {s.loc_median:.2f}) is not above the nominal "
                f"75th percentile ({s.nominal_q75:.2f}): no critical slowing down on this axis "
                "here, left out of the stack"
            )
    return keep, notes


def run(args: argparse.Namespace) -> int:
    """Runs the demo; returns the exit code."""
    t0 = time.perf_counter()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    preset = PRESET_FOR_PLATFORM[args.platform]
    n = max(1, args.calibration_flights)
    layout = "betaflight-quadx"
    plat = PLATFORMS[args.platform]
    print(
        f"cbefore demo: simulated {args.platform}-like quadrotor ({plat.mass_kg * 1000:.0f} g, "
        f"{plat.diagonal_m * 1000:.0f} mm), paper preset {preset}"
    )
    print(f"simulating {n} nominal + {n} yaw-LOC calibration flights ...", flush=True)
    seeds = range(CALIBRATION_SEED, CALIBRATION_SEED + n)
    nominal = [simulate("nominal", args.platform, s).to_log() for s in seeds]
    loc_flights = [simulate("yaw-loc", args.platform, s).to_log() for s in seeds]
    # A probe of every signal: the ones without critical slowing down are dropped below, so
    # their overlapping references are expected here, not refused.
    probe = calibrate(nominal, loc_flights, preset=preset, layout=layout, refuse_overlap=False)
    signals, notes = _select_signals(probe)
    if not signals:
        print("no signal shows critical slowing down before LOC; cannot build a monitor")
        return 1
    cal = calibrate(
        nominal,
        loc_flights if args.loc_reference == "data" else (),
        preset=preset,
        layout=layout,
        signals=signals,
        name=f"demo {args.platform}",
    )
    print(cal.report())
    for note in notes:
        print(f"note: {note}")
    profile_path = out / "profile.json"
    save_profile(cal.profile, profile_path)
    print(f"profile written to {profile_path}\n")

    profile: Profile = cal.profile
    for name, scenario in (("unseen LOC", "yaw-loc"), ("unseen nominal", "nominal")):
        flight = simulate(scenario, args.platform, args.seed)
        res = run_stream(flight.to_log(), profile)
        for line in _timeline(name, flight, res):
            print(line)
        png = out / f"demo-{scenario}.png"
        fig = plot_monitor_run(
            res,
            profile,
            rpm=flight.rpm,
            rpm_t=flight.t_s,
            attitude=(flight.t_s, flight.roll_deg, flight.pitch_deg),
            loc_time_s=flight.loc_time_s,
            manoeuvre_start_s=flight.manoeuvre_start_s,
            title=f"cbefore demo: {name} flight ({scenario}, {args.platform}, seed {args.seed})",
            path=png,
        )
        close(fig)
        print(f"  plot: {png}\n")
    print(
        f"done in {time.perf_counter() - t0:.1f} s. One flight shows one outcome; "
        "`cbefore evaluate` measures rates over many flights."
    )
    sys.stdout.flush()
    return 0
