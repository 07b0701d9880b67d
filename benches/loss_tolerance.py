"""How much telemetry loss the chain tolerates: the measurement behind ``min_rate_fraction``.

    python benches/loss_tolerance.py [--data /tmp/cbefore-reference/cinego] [--profile FILE]
                                     [--loss 0,0.05,0.1,0.15,0.2,0.3,0.4,0.6] [--loc 20]
                                     [--trials 2] [--seed 0] [--json out.json]

Samples of simulated CineGo flights (``--data``: a ``cbefore dataset`` folder with an
``eval``/``cal`` split as ``benches/reference_result.py`` writes it; generated there when
missing) are dropped at random (i.i.d., each with probability ``p``), the rest is resampled
linearly to the profile's rate by the same ``StreamMonitor`` as the daemon with the rate check
effectively off (``min_rate_fraction`` 0.01), and the cascade's warnings are classified as in
``cbefore evaluate``. Per loss: LOC flights warned in time, nominal flights without any
warning, median lead, and the median AC1 of each signal on the nominal flights (interpolated
samples are averages of their neighbours: they raise AC1, the quantity the detectors watch).

The loss at which false alarms or the AC1 shift appear is what the resampler must refuse: it
sets the default ``min_rate_fraction`` (docs/algorithm.md section 8).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import numpy.typing as npt

from cbefore import Profile, StreamMonitor
from cbefore.evaluation.baselines import cascade_warnings
from cbefore.evaluation.dataset import find_flights, load_flight_file
from cbefore.evaluation.metrics import classify
from cbefore.profiles import load_profile


def _cb(*args: str) -> None:
    print("$ cbefore " + " ".join(args), flush=True)
    subprocess.run([sys.executable, "-m", "cbefore", *args], check=True)


def ensure_data(data: Path, n_loc: int) -> Path:
    """Writes the eval/cal data set and the assumed-LOC {u_p,u_q} profile when missing."""
    profile = data / "profile_2sig_assumed.json"
    if not (data / "eval").is_dir():
        _cb(
            "dataset",
            "-o",
            str(data / "eval"),
            "--platform",
            "cinego",
            "--loc",
            str(n_loc),
            "--nominal",
            "12",
            "--flyaway",
            "0",
            "--seed-start",
            "0",
            "--format",
            "csv",
            "--no-progress",
        )
    if not profile.is_file():
        if not (data / "cal").is_dir():
            _cb(
                "dataset",
                "-o",
                str(data / "cal"),
                "--platform",
                "cinego",
                "--loc",
                "0",
                "--nominal",
                "10",
                "--flyaway",
                "0",
                "--seed-start",
                "1000",
                "--format",
                "csv",
                "--no-progress",
            )
        cal = sorted(str(p) for p in (data / "cal").glob("cinego_nominal_*.csv"))
        _cb(
            "calibrate",
            *cal,
            "--preset",
            "cinego",
            "--layout",
            "betaflight-quadx",
            "--signals",
            "u_p,u_q",
            "-o",
            str(profile),
            "--name",
            "cinego 2sig assumed-LOC",
        )
    return profile


def drop(
    t: npt.NDArray[np.float64], rpm: npt.NDArray[np.float64], p: float, rng: np.random.Generator
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """Keeps each row with probability 1 - p (the first always)."""
    keep: npt.NDArray[np.bool_] = np.asarray(rng.random(t.shape[0]) >= p)
    keep[0] = True
    return t[keep], rpm[keep]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--data", type=Path, default=Path("/tmp/cbefore-reference/cinego"))
    ap.add_argument("--profile", type=Path, default=None)
    ap.add_argument("--loss", default="0,0.05,0.1,0.15,0.2,0.3,0.4,0.6")
    ap.add_argument("--loc", type=int, default=20, help="LOC flights used (first N)")
    ap.add_argument("--trials", type=int, default=2, help="loss draws per flight and level")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", type=Path, default=None)
    a = ap.parse_args(argv)
    profile_path = a.profile or ensure_data(a.data, a.loc)
    prof: Profile = load_profile(profile_path)
    specs = find_flights(a.data / "eval")
    flights = [fl for s in specs for fl in load_flight_file(s)]
    loc = [f for f in flights if f.category == "loc"][: a.loc]
    nominal = [f for f in flights if f.category == "nominal"]
    losses = [float(x) for x in a.loss.split(",")]
    rows = []
    print(
        f"profile {profile_path.name}: {len(loc)} LOC and {len(nominal)} nominal flights, "
        f"{a.trials} draws per loss",
        flush=True,
    )
    print(
        "loss  TP/LOC  TN/nominal  lead_med_s  "
        + "  ".join(f"AC1med_{s}" for s in prof.signals)
        + "  AC1p95_"
        + prof.signals[-1],
        flush=True,
    )
    for p in losses:
        t0 = time.perf_counter()
        tp = tn = n_loc = n_nom = 0
        leads: list[float] = []
        ac1: list[np.ndarray] = []
        for trial in range(a.trials if p > 0 else 1):
            for i, fl in enumerate(loc + nominal):
                rng = np.random.default_rng([a.seed, trial, i, int(p * 1e6)])
                t, rpm = drop(fl.log.t_s, fl.log.rpm, p, rng)
                sm = StreamMonitor(prof, min_rate_fraction=0.01)
                res = sm.push_many(t, rpm, fl.log.armed_at(t))
                lab = fl.labels
                o = classify(
                    flight=fl.name,
                    method="cascade",
                    category=fl.category,
                    warnings=cascade_warnings(res),
                    loc_time_s=lab.loc_time_s,
                    manoeuvre_start_s=lab.manoeuvre_start_s,
                    scenario=lab.scenario,
                )
                if fl.category == "loc":
                    n_loc += 1
                    if o.outcome == "TP":
                        tp += 1
                        if o.lead_time_s is not None:
                            leads.append(o.lead_time_s)
                else:
                    n_nom += 1
                    tn += o.outcome == "TN"
                    e = res.ews
                    ac1.append(e[np.all(np.isfinite(e), axis=1)])
        allac1 = np.concatenate(ac1)
        med = np.median(allac1, axis=0)
        p95 = float(np.quantile(allac1[:, -1], 0.95))
        row = {
            "loss": p,
            "tp": tp,
            "n_loc": n_loc,
            "tn": tn,
            "n_nominal": n_nom,
            "lead_median_s": float(np.median(leads)) if leads else None,
            "ac1_median": {s: float(m) for s, m in zip(prof.signals, med, strict=True)},
            "ac1_p95_last": p95,
        }
        rows.append(row)
        lead = f"{row['lead_median_s']:.3f}" if leads else "-"
        print(
            f"{p:4.2f}  {tp:3d}/{n_loc:<3d} {tn:4d}/{n_nom:<6d} {lead:>10}  "
            + "  ".join(f"{m:9.3f}" for m in med)
            + f"  {p95:9.3f}"
            f"   ({time.perf_counter() - t0:.0f} s)",
            flush=True,
        )
    if a.json:
        a.json.write_text(json.dumps({"profile": str(profile_path), "rows": rows}, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
