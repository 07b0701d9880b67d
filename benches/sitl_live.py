"""Live runs of the real daemon against the real autopilots: lead time per crash recipe.

Flies ArduCopter SITL (``../shared/sitl``, ``--model quad`` = Quad-Plus, ``--speedup``) and PX4
SITL (``../shared/px4-sitl``, SIH, ``PX4_SIM_SPEED_FACTOR``) with the flights of the SITL tests
(:func:`support.sitl.fly_ardupilot`, :func:`support.sitl.fly_px4`): take-off, hover, position
steps (ArduPilot), then either a landing (``none``) or an in-flight gain change, with
``cbefore monitor`` connected to the autopilot's second link. Per run it reports, all on the
autopilot's clock (ATTITUDE ``time_boot_ms``): LOC (first |roll| or |pitch| > 90 deg after the
change), the daemon's first forecast/LOC state after the change (event log ``t``), when the
ground station heard the daemon's STATUSTEXT (ArduPilot forwards it; a lower bound of the
lead), the lead time LOC - first warning, warnings before the change, and degraded states.

ArduPilot's daemon profile: :func:`support.sitl.ardupilot_profile` (calibrated on the shared
nominal SITL tlog, not a flight flown here). PX4's: ``--preset cinego --layout px4-quadx --rate
100`` (no PX4 calibration flight exists).

Usage: ``python benches/sitl_live.py [--runs 3] [--px4-runs 3] [--markdown docs/results/sitl_live.md]``
(about 30 s per ArduPilot run and 15 s per PX4 run on 2 cores).
"""

from __future__ import annotations

import argparse
import math
import signal
import statistics
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))
from support import sitl
from support.harness import Daemon


def _run(
    kind: str, recipe: str, folder: Path, profile: Path | None, speed: float
) -> dict[str, Any]:
    t0 = time.monotonic()
    if kind == "ardupilot":
        assert profile is not None
        ctx = sitl.ardupilot(folder, speedup=speed)
        args = ["--profile", str(profile)]
    else:
        ctx = sitl.px4(folder, speed_factor=speed)
        args = ["--preset", "cinego", "--layout", "px4-quadx", "--rate", "100"]
    with ctx as s:
        d = Daemon(folder, s.daemon_url, *args)
        try:
            d.wait_ready(30.0)
            fly = sitl.fly_ardupilot if kind == "ardupilot" else sitl.fly_px4
            marks = fly(s.gcs, recipe)
            f = sitl.finish_flight(d, s, marks)
        finally:
            d.stop(signal.SIGKILL)
    change = f.marks.get("change", math.inf)
    loc = f.gcs.loc_time(f.marks["airborne"])
    after = [e for e in f.states() if e["state"] in ("forecast", "loc") and e["t"] is not None]
    after = [e for e in after if e["t"] >= change]
    first = after[0]["t"] if after else None
    heard = [x[0] for x in f.daemon_texts() if x[0] is not None and x[0] >= change]
    degraded = [e.get("reason") for e in f.states() if e["state"] == "degraded"]
    return {
        "kind": kind,
        "recipe": recipe,
        "loc_after_change_s": None if loc is None else loc - change,
        "first_warning_after_change_s": None if first is None else first - change,
        "lead_s": None if (loc is None or first is None or first > loc) else loc - first,
        "heard_lead_s": None if (loc is None or not heard or heard[0] > loc) else loc - heard[0],
        "false_warnings": len(f.warnings_before(change)),
        "degraded": len(degraded),
        "degraded_reasons": sorted({str(r) for r in degraded}),
        "max_tilt_deg": f.gcs.max_tilt_deg(f.marks["airborne"]),
        "bad_data_share": f.events[-1]["counters"]["bad_data"]
        / max(1, f.events[-1]["counters"]["messages"]),
        "wall_s": time.monotonic() - t0,
    }


def _fmt(x: float | None, nd: int = 2) -> str:
    return "–" if x is None else f"{x:.{nd}f}"


def _markdown(rows: list[dict[str, Any]], argv: list[str]) -> str:
    lines = [
        "| autopilot | recipe | run | LOC after change, s | first warning after change, s "
        "| lead, s | lead heard by GCS, s | warnings before change | degraded states (reasons) "
        "| max tilt, deg |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    counts: dict[tuple[str, str], int] = {}
    for r in rows:
        k = (r["kind"], r["recipe"])
        counts[k] = counts.get(k, 0) + 1
        lines.append(
            f"| {r['kind']} | {r['recipe']} | {counts[k]} | {_fmt(r['loc_after_change_s'])} "
            f"| {_fmt(r['first_warning_after_change_s'])} | {_fmt(r['lead_s'])} "
            f"| {_fmt(r['heard_lead_s'])} | {r['false_warnings']} "
            f"| {r['degraded']} ({', '.join(r['degraded_reasons']) or '-'}) "
            f"| {r['max_tilt_deg']:.0f} |"
        )
    lines += [
        "",
        "| autopilot | recipe | n | crashed | warned before LOC | lead median / min / max, s |",
    ]
    lines += ["|---|---|---|---|---|---|"]
    for kind, recipe in counts:
        rs = [r for r in rows if (r["kind"], r["recipe"]) == (kind, recipe)]
        crashed = [r for r in rs if r["loc_after_change_s"] is not None]
        leads = [r["lead_s"] for r in crashed if r["lead_s"] is not None]
        span = (
            f"{statistics.median(leads):.2f} / {min(leads):.2f} / {max(leads):.2f}"
            if leads
            else "–"
        )
        warned = "–" if recipe == "none" else f"{len(leads)}/{len(crashed)}"
        lines.append(f"| {kind} | {recipe} | {len(rs)} | {len(crashed)} | {warned} | {span} |")
    lines += ["", f"Command: `python benches/sitl_live.py {' '.join(argv)}`"]
    return "\n".join(lines) + "\n"


def main() -> int:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--runs", type=int, default=3, help="ArduPilot runs per recipe")
    ap.add_argument("--recipes", default="ffhigh,p2filt,none", help="ArduPilot recipes")
    ap.add_argument("--px4-runs", type=int, default=3)
    ap.add_argument("--px4-recipes", default="roll_p_negative,none")
    ap.add_argument("--speedup", type=float, default=4.0)
    ap.add_argument("--markdown", type=Path, help="write the tables here")
    args = ap.parse_args()
    rows: list[dict[str, Any]] = []
    with tempfile.TemporaryDirectory(prefix="cbefore-sitl-live-") as tmp:
        base = Path(tmp)
        profile = sitl.ardupilot_profile(base / "profile.json") if args.runs else None
        plan = [("ardupilot", r) for r in args.recipes.split(",") for _ in range(args.runs)]
        plan += [("px4", r) for r in args.px4_recipes.split(",") for _ in range(args.px4_runs)]
        for i, (kind, recipe) in enumerate(plan):
            row = _run(kind, recipe, base / f"run{i}", profile, args.speedup)
            rows.append(row)
            print(
                {k: (round(v, 3) if isinstance(v, float) else v) for k, v in row.items()},
                flush=True,
            )
    md = _markdown(rows, sys.argv[1:])
    print(md)
    if args.markdown is not None:
        args.markdown.write_text(md, encoding="utf-8")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
