"""Calibration-only exploration of the AR(2) root-modulus indicator (issue 12 item 1/2).

    python benches/ar2_explore.py --data /tmp/cbefore-study [--out docs/results/ar2_explore.md]

Over the **calibration** flights of both simulated platforms only (``PLATFORM/cal`` and
``PLATFORM/select`` of ``benches/recommend.py``'s data; never the evaluation seeds), for each
(window, lag, amplitude floor) it computes the AR(2) indicator (``cbefore.rolling_ar2``) of the
detrended ``u_p`` and ``u_q`` (the profile's moving-average detrend, ``cbefore.rolling_detrend``)
and reports how a plain threshold on ``max(E_p, E_q)`` separates them:

* LOC flights: the first sample above the threshold after the manoeuvre start and before the
  LOC label (TP, lead time), or before the manoeuvre start (early);
* nominal flights: any sample above the threshold while flying (SysID FP);
* AC1 (the profile's lag-1 AC1 of the same detrended signal) scored the same way, as the
  comparison.

A plain threshold is not the cascade (which compares nominal and LOC references), so this only
ranks parameters by separation; the cascade's numbers come from ``benches/recommend.py``.
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
PRESET_DETREND = {"cinego": 25, "datacan75": 10}  # samples at 500 Hz (paper presets)
AC1_WINDOW = 50
RATE_HZ = 500.0
#: Activity: samples after this time from the first sample (take-off and settle), s.
SETTLE_S = 1.0


@dataclass
class Trace:
    """One flight's indicator (max over u_p, u_q) on the 500 Hz grid, with labels."""

    name: str
    platform: str
    category: str  # loc | nominal
    t: np.ndarray
    ind: np.ndarray
    manoeuvre_s: float | None
    loc_s: float | None


def load(data: Path, splits: tuple[str, ...]) -> list[tuple[str, dict, np.ndarray, np.ndarray]]:
    """(platform, manifest entry, t, rpm) of every flight of the splits."""
    from cbefore.sources import read_log

    out = []
    for plat in PRESET_DETREND:
        for split in splits:
            man = json.loads((data / plat / split / "manifest.json").read_text())
            for f in man["flights"]:
                if f["scenario"] == "flyaway":
                    continue
                (log,) = read_log(data / plat / split / f["file"])
                out.append((plat, f, log.t_s, log.rpm))
    return out


def indicator_traces(
    flights: list, kind: str, window_s: float, lag_s: float, floor: float, detrend_s: float | None
) -> list[Trace]:
    import cbefore

    traces = []
    for plat, f, t, rpm in flights:
        u = cbefore.rotor_speed_differences(rpm, "betaflight-quadx")  # (N, 3): u_p, u_q, u_r
        level = np.mean(np.abs(rpm), axis=1)
        per = []
        for k in (0, 1):
            det = PRESET_DETREND[plat] if detrend_s is None else round(detrend_s * RATE_HZ)
            d = cbefore.rolling_detrend(u[:, k], det)
            if kind == "ac1":
                per.append(cbefore.rolling_ac1(d, AC1_WINDOW))
            else:
                r = cbefore.rolling_ar2(
                    d,
                    level,
                    window=round(window_s * RATE_HZ),
                    lag=max(1, round(lag_s * RATE_HZ)),
                    min_rms_fraction=floor,
                )
                per.append(r.indicator)
        ind = np.fmax(per[0], per[1])
        cat = "loc" if f["loc_time_s"] is not None else "nominal"
        traces.append(Trace(f["file"], plat, cat, t, ind, f["manoeuvre_start_s"], f["loc_time_s"]))
    return traces


def score(traces: list[Trace], thr: float) -> dict[str, float]:
    tp = early = fn = fp = n_loc = n_nom = 0
    leads = []
    for tr in traces:
        act = tr.t >= tr.t[0] + SETTLE_S
        above = act & (tr.ind > thr)
        if tr.category == "nominal":
            n_nom += 1
            fp += int(above.any())
            continue
        n_loc += 1
        idx = np.flatnonzero(above & (tr.t < tr.loc_s))
        if idx.size == 0:
            fn += 1
        elif tr.manoeuvre_s is not None and tr.t[idx[0]] < tr.manoeuvre_s:
            early += 1
        else:
            tp += 1
            leads.append(tr.loc_s - tr.t[idx[0]])
    return {
        "tp": tp,
        "n_loc": n_loc,
        "early": early,
        "fp": fp,
        "n_nom": n_nom,
        "lead_med": float(np.median(leads)) if leads else float("nan"),
    }


def main() -> int:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--data", type=Path, default=Path("/tmp/cbefore-study"))
    ap.add_argument("--out", type=Path, default=REPO / "docs" / "results" / "ar2_explore.md")
    args = ap.parse_args()
    flights = load(args.data, ("cal", "select"))
    n_loc = sum(1 for _, f, _, _ in flights if f["loc_time_s"] is not None)
    lines = [
        "# AR(2) exploration on calibration flights only",
        "",
        f"Generated by `python benches/ar2_explore.py --data {args.data}`: "
        f"{len(flights)} calibration flights (cal seeds 1000.., select seeds 2000.., both "
        f"platforms; {n_loc} reach LOC), never an evaluation seed. Indicator = "
        "max over u_p, u_q; a plain threshold (not the cascade). Columns per platform: "
        "TP/LOC, early, SysID FP/nominal, median lead s.",
        "",
        "| indicator | detrend s | window s | lag s | floor | threshold | cinego | datacan75 |",
        "|---|---|---|---|---|---|---|---|",
    ]
    grid = [("ac1", None, 0.1, 0.002, 0.0)] + [
        ("ar2", det, w, lag, 0.0)
        for det in (None, 0.05, 0.1, 0.2)
        for w in (1.0, 1.25, 1.5)
        for lag in (0.006, 0.01, 0.014)
    ]
    best: list[tuple[float, str]] = []
    for kind, det, w, lag, fl in grid:
        traces = indicator_traces(flights, kind, w, lag, fl, det)
        thrs = (
            (0.85, 0.9, 0.92, 0.95, 0.97) if kind == "ac1" else (0.8, 0.85, 0.88, 0.9, 0.92, 0.94)
        )
        for thr in thrs:
            cells = []
            worst = 1.0
            for plat in PRESET_DETREND:
                s = score([t for t in traces if t.platform == plat], thr)
                cells.append(
                    f"{s['tp']}/{s['n_loc']}, {s['early']}, {s['fp']}/{s['n_nom']}, "
                    f"{s['lead_med']:.2f}"
                )
                # balanced accuracy of this platform, the worse platform ranks the point
                worst = min(worst, 0.5 * (s["tp"] / s["n_loc"] + 1 - s["fp"] / s["n_nom"]))
            dtxt = "preset" if det is None else f"{det:g}"
            lab = (
                f"| {kind} | {dtxt} | {w:g} | {lag:g} | {fl:g} | {thr:g} | "
                + " | ".join(cells)
                + " |"
            )
            lines.append(lab)
            best.append((worst, lab))
        print(f"{kind} {det} {w} {lag} {fl} done", flush=True)
    best.sort(key=lambda x: -x[0])
    lines += ["", "Best by the worse platform's balanced accuracy (TP rate + TN rate) / 2:", ""]
    lines += [f"* {b:.3f}: `{lab}`" for b, lab in best[:8]]
    args.out.write_text("\n".join(lines) + "\n", encoding="utf-8")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
