"""Protection measured on the real ArduCopter SITL: crash or not, without and with ``--protect``.

    python benches/sitl_protect.py                         # the table in docs/results
    python benches/sitl_protect.py --runs 1 --recipes ffhigh --protect off,revert   # quick

For every recipe (``tests/support/sitl.py`` ARDUPILOT_RECIPES: ffhigh, p2filt, p1filt, none)
and protection setting (``off``, ``revert``, ``mode:ALT_HOLD``, ...), ``--runs`` flights of
:func:`support.protect_flight.fly_recipe`: the real SITL (``--model quad``, PLUS frame) at
``--speedup``, the real daemon with the 200 Hz Quad-Plus profile calibrated on the shared nominal
SITL tlog (a different flight), take-off, hover and position steps, then the recipe's gain
change from the ground station and 16 s of position steps. Per run: crash (|roll| or |pitch|
> 90 deg, or below 1 m armed), the first warning after the change and the lead it gave
before LOC, the protective actions and their outcome. ``--workers`` runs go to free -I instances in
parallel (``CBEFORE_SITL_INSTANCES``, default 8,9), one process each. Writes ``--out`` (markdown) and prints it.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))
# the ArduCopter -I instances this checkout may use; support.sitl picks a free one per flight
os.environ.setdefault("CBEFORE_SITL_INSTANCES", "8,9")

from support.protect_flight import ProtectRun, calibrate_profile, fly_recipe  # noqa: E402

NOMINAL_TLOG = (
    ROOT.parent / "shared/data/sitl/ardupilot-copter-4.7dev-sitl-nominal-aggressive-1.tlog"
)


#: The cells beyond recipes x protect: a mode switch, the ground-station oracle of how early a
#: revert must come for p2filt, the early trigger, and a benign retune.
EXTRA_CELLS = (
    "ffhigh/mode:ALT_HOLD",
    "p2filt/gcs:0.2",
    "p2filt/gcs:0.35",
    "p2filt/gcs:0.5",
    "p2filt/revert+early0.8",
    "ffhigh/revert+early0.8",
    "benign/off",
    "benign/revert",
    "benign/revert+early0.8",
)
#: Window-probability levels of the early-detection replay (the profile's threshold is 0.88).
EARLY_P = (0.5, 0.6, 0.7, 0.8)


def early_detection(run: ProtectRun, profile: Path) -> dict[str, Any]:
    """Replays the ESC rows the ground station heard through a fresh ``StreamMonitor`` of the
    daemon's profile (the same core path) and finds, for each level in :data:`EARLY_P`, the
    first sample after the change whose largest detector-window probability reaches it, and
    the largest probability while flying before the change (a trigger armed only after a
    change would not have seen those, but they say how close nominal flight comes)."""
    import numpy as np

    import cbefore
    from cbefore.profiles import load_profile

    rows = [(t, r[:4]) for t, r in run.esc if t is not None]
    if not rows or run.change_tb is None:
        return {}
    t = np.array([r[0] for r in rows])
    rpm = np.array([r[1] for r in rows], dtype=float)
    keep = np.r_[True, np.diff(t) > 0]  # ESC_TELEMETRY has no stamp: the ATTITUDE's
    res = cbefore.StreamMonitor(load_profile(profile)).push_many(t[keep], rpm[keep])
    wp = np.asarray(res.window_probability)
    top = np.where(
        np.isfinite(wp).any(axis=1), np.nanmax(np.nan_to_num(wp, nan=-1.0), axis=1), np.nan
    )
    tt = np.asarray(res.t)
    after = tt >= run.change_tb
    out: dict[str, Any] = {}
    for p in EARLY_P:
        hit = np.flatnonzero(after & (top >= p))
        out[f"early_{p:g}"] = float(tt[hit[0]] - run.change_tb) if hit.size else None
    before = (~after) & np.isfinite(top)
    out["max_p_before_change"] = float(top[before].max()) if before.any() else None
    return out


def _one(job: tuple[str, str, int, str, float, str]) -> dict[str, Any]:
    recipe, protect, k, profile, speedup, tmp = job
    gcs_revert = None
    daemon_args: tuple[str, ...] = ()
    spec = protect
    if protect.startswith("gcs:"):  # oracle: the ground station reverts after a fixed delay
        gcs_revert = float(protect.split(":", 1)[1])
    elif "+early" in protect:  # the early trigger, in a 2 s window
        spec, level = protect.split("+early")
        daemon_args = ("--protect-early-p", level, "--protect-window-s", "2")
    t0 = time.monotonic()
    folder = Path(tmp) / f"{recipe}-{protect.replace(':', '_')}-{k}"
    folder.mkdir(parents=True, exist_ok=True)
    try:
        run = fly_recipe(
            recipe,
            None if protect == "off" or gcs_revert is not None else spec,
            Path(profile),
            folder,
            speedup=speedup,
            gcs_revert_after_s=gcs_revert,
            daemon_args=daemon_args,
        )
    except AssertionError as e:  # the autopilot did not fly as asked: reported, not counted
        return {"recipe": recipe, "protect": protect, "k": k, "error": str(e)[:200]}
    row = _row(run, k, time.monotonic() - t0)
    row["protect"] = protect
    row.update(early_detection(run, Path(profile)))
    return row


def _row(run: ProtectRun, k: int, wall: float) -> dict[str, Any]:
    acts = run.actions
    return {
        "recipe": run.recipe,
        "protect": run.protect or "off",
        "k": k,
        "crash": run.crash,
        "loc": run.loc_tb is not None,
        "max_tilt": run.max_tilt_after,
        "warn_delay_s": run.warn_delay_s,
        "lead_s": run.lead_s,
        "false_warnings": run.warnings_before_change,
        "action": acts[0]["what"] if acts else None,
        "action_delay_s": (run.revert_tb - run.change_tb)
        if run.revert_tb is not None and run.change_tb is not None
        else None,
        "outcome": [o["ok"] for o in run.outcomes],
        "wall_s": wall,
    }


def _fmt(x: float | None, unit: str = "") -> str:
    return "-" if x is None else f"{x:.2f}{unit}"


def _median(xs: list[float | None]) -> float | None:
    v = [x for x in xs if x is not None]
    return statistics.median(v) if v else None


def _range(xs: list[float | None]) -> str:
    v = [x for x in xs if x is not None]
    if not v:
        return "-"
    return (
        f"{statistics.median(v):.2f} [{min(v):.2f}, {max(v):.2f}]" if len(v) > 1 else f"{v[0]:.2f}"
    )


def report(rows: list[dict[str, Any]], args: argparse.Namespace, cmd: str) -> str:
    ok = [r for r in rows if "error" not in r]
    bad = [r for r in rows if "error" in r]
    lines = [
        "# Protection on the real ArduCopter SITL",
        "",
        f"Produced by `{cmd}` ({time.strftime('%Y-%m-%d', time.gmtime())}).",
        "",
        "Real ArduCopter 4.7.0-dev SITL (`--model quad`: PLUS frame), `--speedup "
        f"{args.speedup:g}`, the real daemon with the 200 Hz {{u_p, u_q}} `ardupilot-quadplus` "
        "profile calibrated on the shared nominal SITL tlog (`calibrate --idle-rpm 2250`, not a "
        "flight flown here). Each run: take-off to 10 m, hover, three position steps, then the "
        "recipe's gain change from the ground station (PARAM_SET, echo checked) and 16 s of "
        "position steps. Crash = |roll| or |pitch| > 90 deg (paper eq. 1) or below 1 m while "
        "armed, after the change. Times are flight time (the autopilot's ATTITUDE clock). "
        "`warn` = first forecast/LOC state of the daemon after the change, minus the change; "
        "`lead` = LOC minus that warning (runs with LOC); `revert` = the autopilot's PARAM_VALUE "
        "reporting the recipe's parameters back, minus the change. Medians [min, max].",
        "",
        "| recipe | protect | n | crashed | warned | warn after change, s | lead before LOC, s "
        "| actions (outcome ok) | revert after change, s | max tilt after change, deg "
        "| warnings before change |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    keys = sorted(
        {(r["recipe"], r["protect"]) for r in ok}, key=lambda k: (k[0], k[1] != "off", k[1])
    )
    for recipe, protect in keys:
        g = [r for r in ok if (r["recipe"], r["protect"]) == (recipe, protect)]
        n = len(g)
        crashed = sum(r["crash"] for r in g)
        warned = sum(r["warn_delay_s"] is not None for r in g)
        acted = [r for r in g if r["action"] is not None]
        oks = sum(all(r["outcome"]) and bool(r["outcome"]) for r in acted)
        lines.append(
            f"| {recipe} | {protect} | {n} | {crashed}/{n} | {warned}/{n} "
            f"| {_range([r['warn_delay_s'] for r in g])} | {_range([r['lead_s'] for r in g])} "
            f"| {len(acted)} ({oks}) | {_range([r['action_delay_s'] for r in g])} "
            f"| {_range([r['max_tilt'] for r in g])} | {sum(r['false_warnings'] for r in g)} |"
        )
    lines += [
        "",
        "Early detection, offline: the ESC rows the ground station heard replayed through a "
        "fresh `StreamMonitor` of the same profile (runs without protection). First sample "
        "after the change whose largest detector-window probability reaches p, s after the "
        "change; and the largest probability while flying before the change (nominal flight).",
        "",
        "| recipe | n | " + " | ".join(f"p >= {p:g}" for p in EARLY_P) + " | max p before change |",
        "|---|---|" + "---|" * (len(EARLY_P) + 1),
    ]
    for recipe in sorted({r["recipe"] for r in ok}):
        g = [r for r in ok if r["recipe"] == recipe and r["protect"] == "off" and "early_0.5" in r]
        if not g:
            continue
        cols = [_range([r[f"early_{p:g}"] for r in g]) for p in EARLY_P]
        lines.append(
            f"| {recipe} | {len(g)} | "
            + " | ".join(cols)
            + f" | {_range([r['max_p_before_change'] for r in g])} |"
        )
    if bad:
        lines += ["", "Runs that did not fly as asked (not counted):", ""]
        lines += [f"- {r['recipe']} {r['protect']} #{r['k']}: {r['error']}" for r in bad]
    lines += [
        "",
        "Per run:",
        "",
        "| recipe | protect | # | crash | warn, s | lead, s | action | revert, s | outcome | tilt | wall, s |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in sorted(ok, key=lambda r: (r["recipe"], r["protect"], r["k"])):
        lines.append(
            f"| {r['recipe']} | {r['protect']} | {r['k']} | {'yes' if r['crash'] else 'no'} "
            f"| {_fmt(r['warn_delay_s'])} | {_fmt(r['lead_s'])} | {r['action'] or '-'} "
            f"| {_fmt(r['action_delay_s'])} | {r['outcome'] or '-'} | {r['max_tilt']:.0f} "
            f"| {r['wall_s']:.0f} |"
        )
    return "\n".join(lines) + "\n"


def main() -> int:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--recipes", default="ffhigh,p2filt,p1filt,none")
    ap.add_argument("--protect", default="off,revert", help="comma list: off, revert, mode:NAME")
    ap.add_argument(
        "--extra",
        default=",".join(EXTRA_CELLS),
        help="more recipe/protect cells: mode:NAME, gcs:D (the ground station reverts D s after "
        "the change: how early a revert must come), revert+earlyP (--protect-early-p P in a 2 s "
        "window); '' for none",
    )
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--speedup", type=float, default=4.0)
    ap.add_argument("--workers", type=int, default=2, help="flights in parallel (one -I each)")
    ap.add_argument("--out", default=str(ROOT / "docs/results/sitl_protect.md"))
    args = ap.parse_args()
    tmp = tempfile.mkdtemp(prefix="cbefore-sitl-protect-")
    profile = calibrate_profile(NOMINAL_TLOG, Path(tmp) / "sitl_quadplus.json")
    cells = [(r, p) for r in args.recipes.split(",") for p in args.protect.split(",")]
    if args.extra:
        cells += [tuple(c.split("/", 1)) for c in args.extra.split(",")]  # type: ignore[misc]
    jobs = [
        (recipe, protect, k, str(profile), args.speedup, tmp)
        for k in range(args.runs)
        for recipe, protect in cells
    ]
    rows: list[dict[str, Any]] = []
    with ProcessPoolExecutor(args.workers) as pool:
        for row in pool.map(_one, jobs):
            rows.append(row)
            print(row, flush=True)
    cmd = "python benches/sitl_protect.py " + " ".join(sys.argv[1:])
    text = report(rows, args, cmd.strip())
    Path(args.out).write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
