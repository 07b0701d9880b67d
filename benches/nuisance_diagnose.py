"""Why a profile warns on a healthy flight: the manoeuvre, indicator and posteriors at each warning.

    python benches/nuisance_diagnose.py DATASET --profile P.json [--flights a.csv,b.csv]
                                        [--markdown OUT.md]

For every flight of a simulated data set (``cbefore dataset``; default: every nominal flight
that warns and every LOC flight) it replays the profile through the one streaming path
(:func:`cbefore.stream.run_stream`) and reports, at the first warning: the time since the
manoeuvre start, the pilot's command segment then and in the indicator's window before it
(reconstructed from the flight's recorded parameters by the simulator's own functions:
tilt step, punch-out, yaw spin, level), each signal's indicator value and the window
probabilities, the AR(2) fit's mode (frequency and damping ``1 - zeta``, for an AR(2)
profile), and how long the warning lasts. Issue 12's nuisance-alarm diagnosis; it reads
the simulator, never changes it.

``--confirm T,T,...`` instead measures what a confirmation time would do (a warning raised only
once the monitor's warning has lasted T s without a break, PX4 FailureDetector-style
hysteresis), from the same replays: per T the nominal flights warned, the LOC flights warned
before LOC and their median lead; ``--profile`` given twice (e.g. a u_p-only and a u_q-only
profile) warns only while both warn ("both signals agree"). Run it on calibration flights
(``select``) to choose.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from cbefore import rolling_ar2
from cbefore.profiles import load_profile
from cbefore.sim import scenarios
from cbefore.sim.dynamics import PILOT_HZ
from cbefore.sources import read_log
from cbefore.stream import onsets, run_stream

KINDS = ("tilt", "punch", "yaw", "level")


def segments(labels: dict) -> list[tuple[float, float, str, float]]:
    """The nominal scenario's command segments ``(start s, end s, kind, size)`` (size: tilt
    deg, boost fraction, yaw deg/s), drawn as ``scenarios.make_commands`` draws them: its
    three hover-noise series first, then the segment loop (kept in step with that loop)."""
    prm = labels["params"]
    rng = np.random.default_rng(int(prm["noise_seed"]))
    n = round(float(prm["duration_s"]) * PILOT_HZ)
    for _ in range(3):
        scenarios._coloured(rng, n, 0.5, PILOT_HZ)
    tilt, ymax, bmax = float(prm["max_tilt_deg"]), float(prm["max_yaw_dps"]), prm["max_boost"]
    out = []
    i = round(float(prm["manoeuvre_start_s"]) * PILOT_HZ)
    while i < n:
        seg = round(rng.uniform(0.25, 1.2) * PILOT_HZ)
        kind = int(rng.choice(4, p=[0.45, 0.2, 0.2, 0.15]))
        j = min(n, i + seg)
        size = 0.0
        if kind == 0:
            r, p, _ = rng.uniform(-tilt, tilt), rng.uniform(-tilt, tilt) * 0.8, rng.uniform()
            size = float(np.hypot(r, p))
        elif kind == 1:
            size = float(rng.uniform(0.3, 1.0) * bmax)
            j = min(n, i + round(rng.uniform(0.15, 0.5) * PILOT_HZ))
        elif kind == 2:
            size = float(abs(rng.uniform(-ymax, ymax)))
        out.append((i / PILOT_HZ, j / PILOT_HZ, KINDS[kind], size))
        i = j
    return out


def describe(segs: list[tuple[float, float, str, float]], t0: float, t1: float) -> str:
    units = {"tilt": "deg", "punch": "", "yaw": "dps", "level": ""}
    parts = [
        f"{k} {s:.0f}{units[k]}" if k in ("tilt", "yaw") else (f"punch {s:.2f}" if s else k)
        for a, b, k, s in segs
        if b > t0 and a < t1
    ]
    return ", ".join(parts) or "hover"


def yaw_ramp(labels: dict, t: float) -> str:
    """The yaw-LOC scenario's command at ``t``: the yaw-rate ramp (no segments)."""
    prm = labels["params"]
    if "yaw_ramp_dps2" not in prm:
        return "hover"
    rate = min(max(t - float(prm["manoeuvre_start_s"]), 0.0) * prm["yaw_ramp_dps2"], 2000.0)
    return f"yaw ramp at {rate:.0f} dps"


def row(path: Path, profile_path: Path) -> dict | None:
    labels = json.loads(Path(str(path) + ".labels.json").read_text())["labels"]
    (log,) = read_log(path)
    res = run_stream(log, load_profile(profile_path))
    w = np.asarray(res.warning)
    on = onsets(w)
    if not on.size:
        return None
    i = int(on[0])
    t = res.t
    end = i + int(np.argmin(w[i:])) if not w[i:].all() else len(w)
    prof = load_profile(profile_path)
    win_s = max(spec[2] for spec in prof.ews_specs) / prof.sample_rate_hz
    segs = segments(labels) if labels["scenario"] == "nominal" else []
    ind = prof.indicators[0]
    modes = []
    if "lag" in ind:  # the AR(2) fit behind the indicator: its mode's frequency and damping
        for k in range(res.detrended.shape[1]):
            fit = rolling_ar2(res.detrended[:, k], window=ind["window"], lag=ind["lag"])
            hz = float(fit.frequency[i]) * prof.sample_rate_hz
            modes.append(f"{hz:.1f} Hz, {float(fit.damping[i]):.2f}")
    assert log.attitude is not None
    t_att, roll, pitch = log.attitude
    att = max(abs(float(np.interp(t[i], t_att, a))) for a in (roll, pitch))
    return {
        "flight": path.name,
        "scenario": labels["scenario"],
        "t_warn": float(t[i]),
        "after_start": float(t[i]) - float(labels["manoeuvre_start_s"]),
        "to_loc": (labels["loc_time_s"] - float(t[i])) if labels["loc_time_s"] else None,
        "warn_s": float(t[min(end, len(t) - 1)] - t[i]),
        "episodes": int(on.size),
        "ews": [float(x) for x in res.ews[i]],
        "wp": [float(x) for x in res.window_probability[i]],
        "now": describe(segs, float(t[i]) - 0.3, float(t[i])) if segs else yaw_ramp(labels, t[i]),
        "window": describe(segs, float(t[i]) - win_s, float(t[i])) if segs else "yaw ramp",
        "att": att,
        "modes": " / ".join(modes) or "-",
    }


def confirmed_onset(t: np.ndarray, w: np.ndarray, hold_s: float) -> float | None:
    """The first time the warning ``w`` has been on for ``hold_s`` without a break."""
    for o in onsets(w):
        off = np.flatnonzero(~w[o:])
        end = float(t[o + off[0]]) if off.size else float("inf")
        if end - float(t[o]) >= hold_s and float(t[o]) + hold_s <= float(t[-1]):
            return float(t[o]) + hold_s
    return None


def confirm_table(dataset: Path, names: list[str], profiles: list[Path], holds: list[float]) -> str:
    """Per confirmation time: nominal flights warned, LOC flights warned before LOC, median
    lead; with several profiles the warning is on only while every one of them warns."""
    lines = ["| confirmation s | nominal warned | LOC warned before LOC | median lead s |",
             "|---|---|---|---|"]  # fmt: skip
    runs = []
    for n in names:
        labels = json.loads(Path(str(dataset / n) + ".labels.json").read_text())["labels"]
        (log,) = read_log(dataset / n)
        results = [run_stream(log, load_profile(p)) for p in profiles]
        warn = np.logical_and.reduce([np.asarray(r.warning) for r in results])
        runs.append((labels["loc_time_s"], results[0].t, warn))
    for h in holds:
        fp, tp, leads = 0, 0, []
        for loc, t, w in runs:
            on = confirmed_onset(t, w, h)
            if loc is None:
                fp += on is not None
            elif on is not None and on < loc:
                tp += 1
                leads.append(loc - on)
        n_loc = sum(loc is not None for loc, _, _ in runs)
        lead = f"{np.median(leads):.2f}" if leads else "-"
        lines.append(f"| {h:g} | {fp}/{len(runs) - n_loc} | {tp}/{n_loc} | {lead} |")
    return "\n".join(lines) + "\n"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("dataset", type=Path)
    ap.add_argument(
        "--profile",
        type=Path,
        action="append",
        required=True,
        help="profile JSON; with --confirm repeatable: warn only while every profile warns",
    )
    ap.add_argument("--flights", default="", help="comma-separated file names (default: all)")
    ap.add_argument("--markdown", type=Path)
    ap.add_argument("--confirm", default="", help="confirmation times to measure, s (T,T,...)")
    args = ap.parse_args()
    man = json.loads((args.dataset / "manifest.json").read_text())
    names = [f["file"] for f in man["flights"] if f["scenario"] != "flyaway"]
    if args.flights:
        names = args.flights.split(",")
    if args.confirm:
        holds = [float(x) for x in args.confirm.split(",")]
        text = confirm_table(args.dataset, names, list(args.profile), holds)
        if args.markdown:
            args.markdown.write_text(text, encoding="utf-8")
        sys.stdout.write(text)
        return 0
    rows = [r for n in names if (r := row(args.dataset / n, args.profile[0])) is not None]
    lines = [
        "| flight | scenario | first warning s | after manoeuvre start s | to LOC s | warning "
        "lasts s | episodes | indicator per signal | AR(2) mode per signal: Hz, 1 - zeta | "
        "window probabilities | |attitude| deg | command in the last 0.3 s | commands in the "
        "indicator window |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        f2 = lambda xs: " / ".join(f"{x:.2f}" for x in xs)  # noqa: E731
        loc = "-" if r["to_loc"] is None else f"{r['to_loc']:.2f}"
        lines.append(
            f"| {r['flight']} | {r['scenario']} | {r['t_warn']:.2f} | {r['after_start']:.2f} | "
            f"{loc} | {r['warn_s']:.2f} | {r['episodes']} | {f2(r['ews'])} | {r['modes']} | {f2(r['wp'])} | "
            f"{r['att']:.0f} | {r['now']} | {r['window']} |"
        )
    text = "\n".join(lines) + "\n"
    if args.markdown:
        args.markdown.write_text(text, encoding="utf-8")
    sys.stdout.write(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
