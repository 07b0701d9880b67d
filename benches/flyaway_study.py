"""Which indicator moves before a simulated resonance flyaway, on which signal, how early.

    python benches/flyaway_study.py [--seeds 1000-1009] [--json out.json]

Calibration seeds only (the evaluation uses seeds 0..; docs/results). For each platform, the
project simulator's ``flyaway`` and ``nominal`` flights of the same seeds; per signal (``u_p``,
``u_q``, ``u_r`` from the layout's eq. 2, and ``u_t``: the collective, the mean rotor speed) the
preset's moving-average detrend, then four indicators over the detrended signal:

* ``ac1``: lag-1 autocorrelation over the preset's AC1 window (the paper's E_k);
* ``ar2 L5``: AR(2) root modulus, 1.25 s window, lag 10 ms (``cbefore.rolling_ar2`` defaults);
* ``ar2 L1``: the same with lag one sample (resolves up to rate/2, the resonance is 55-110 Hz);
* ``logvar``: log10 of the variance over the AC1 window.

The threshold of an indicator is the 99.9th percentile of its values on the nominal flights
after the warm-up (1 s); the table says how many nominal flights ever exceed it (the nominal
maximum is no use: AC1 reaches 1.0 on every platform's aggressive nominal flights). A flyaway
*crosses* at the first sample after its manoeuvre start (resonance onset) above the threshold;
lead = flyaway label - crossing.
Also: the indicator's median over the last 0.5 s before the label against the nominal median.
The simulator is not changed; this reads its flights.
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

import cbefore
from cbefore.profiles import builtin_profile
from cbefore.sim import LAYOUT, simulate

F = npt.NDArray[np.float64]
SIGNALS = ("u_p", "u_q", "u_r", "u_t")
INDICATORS = ("ac1", "ar2 L5", "ar2 L1", "logvar")
WARMUP_S = 1.0
PLATFORM_PRESETS = {"cinego": "cinego", "datacan75": "datacan75"}


def signals_of(rpm: F) -> dict[str, F]:
    """The three rotor-speed differences and the collective (mean rotor speed)."""
    u = cbefore.rotor_speed_differences(rpm, LAYOUT)
    return {"u_p": u[:, 0], "u_q": u[:, 1], "u_r": u[:, 2], "u_t": rpm.mean(axis=1)}


def _rolling_var(x: F, n: int) -> F:
    out = np.full(x.size, np.nan)
    if x.size < n:
        return out
    c1 = np.concatenate([[0.0], np.cumsum(x)])
    c2 = np.concatenate([[0.0], np.cumsum(x * x)])
    s1 = c1[n:] - c1[:-n]
    s2 = c2[n:] - c2[:-n]
    out[n - 1 :] = np.maximum(s2 / n - (s1 / n) ** 2, 0.0)
    return out


def indicators_of(x: F, level: F, ma: int, ac: int, rate_hz: float) -> dict[str, F]:
    """The four indicators of one signal ``x`` (not yet detrended)."""
    d = np.asarray(cbefore.rolling_detrend(x, ma))
    d0 = np.nan_to_num(d)
    n_ar = round(1.25 * rate_hz)
    return {
        "ac1": np.asarray(cbefore.rolling_ac1(d0, ac)),
        "ar2 L5": np.asarray(
            cbefore.rolling_ar2(d0, level, window=n_ar, lag=round(0.01 * rate_hz)).indicator
        ),
        "ar2 L1": np.asarray(cbefore.rolling_ar2(d0, level, window=n_ar, lag=1).indicator),
        "logvar": np.log10(_rolling_var(d0, ac) + 1e-12),
    }


@dataclass
class FlightIndicators:
    t: F
    start_s: float
    label_s: float | None
    values: dict[tuple[str, str], F]


def run_flight(scenario: str, platform: str, seed: int) -> FlightIndicators:
    f = simulate(scenario, platform, seed)
    prof = builtin_profile(PLATFORM_PRESETS[platform], layout=LAYOUT)
    _, ma, ac = prof.ews_specs[0]
    level = np.abs(f.rpm).mean(axis=1)
    values = {}
    for sig, x in signals_of(f.rpm).items():
        for ind, v in indicators_of(x, level, ma, ac, f.rate_hz).items():
            values[(sig, ind)] = v
    return FlightIndicators(f.t_s, f.manoeuvre_start_s, f.flyaway_time_s, values)


def study(platform: str, seeds: list[int]) -> dict[str, object]:
    nominal = [run_flight("nominal", platform, s) for s in seeds]
    flyaway = [run_flight("flyaway", platform, s) for s in seeds]
    labelled = [f for f in flyaway if f.label_s is not None]
    rows = []
    for key in [(s, i) for s in SIGNALS for i in INDICATORS]:
        nom = np.concatenate([fl.values[key][fl.t >= WARMUP_S] for fl in nominal])
        nom = nom[np.isfinite(nom)]
        thr = float(np.percentile(nom, 99.9))
        nom_over = sum(bool(np.any(fl.values[key][fl.t >= WARMUP_S] > thr)) for fl in nominal)
        leads: list[float] = []
        before: list[float] = []
        for fl in labelled:
            assert fl.label_s is not None
            v = fl.values[key]
            w = (fl.t >= fl.label_s - 0.5) & (fl.t < fl.label_s)
            before.append(float(np.nanmedian(v[w])))
            idx = np.flatnonzero((fl.t >= fl.start_s) & (fl.t < fl.label_s) & (v > thr))
            if idx.size:
                leads.append(float(fl.label_s - fl.t[idx[0]]))
        rows.append(
            {
                "signal": key[0],
                "indicator": key[1],
                "nominal_median": float(np.median(nom)),
                "nominal_p99.9": thr,
                "nominal_flights_over": nom_over,
                "n_nominal": len(nominal),
                "flyaway_median_last_0.5s": float(np.median(before)),
                "crossed": len(leads),
                "n_flyaway": len(labelled),
                "lead_median_s": float(np.median(leads)) if leads else None,
                "lead_min_s": float(np.min(leads)) if leads else None,
            }
        )
    gaps = [fl.label_s - fl.start_s for fl in labelled if fl.label_s is not None]
    return {
        "platform": platform,
        "seeds": seeds,
        "n_flyaway_labelled": len(labelled),
        "onset_to_label_median_s": float(np.median(gaps)) if gaps else None,
        "rows": rows,
    }


def _fmt(x: object, d: int = 2) -> str:
    return "–" if x is None else f"{x:.{d}f}" if isinstance(x, float) else str(x)


def table(res: dict[str, object]) -> str:
    lines = [
        f"{res['platform']}: {res['n_flyaway_labelled']} labelled flyaways, seeds "
        f"{res['seeds'][0]}-{res['seeds'][-1]}, onset-to-label median "  # type: ignore[index]
        f"{_fmt(res['onset_to_label_median_s'])} s",
        "| signal | indicator | nominal median | nominal p99.9 | nominal flights over "
        "| flyaway median, last 0.5 s | flyaways crossed before label | lead median / min, s |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in res["rows"]:  # type: ignore[attr-defined]
        lines.append(
            f"| {r['signal']} | {r['indicator']} | {_fmt(r['nominal_median'])} "
            f"| {_fmt(r['nominal_p99.9'])} | {r['nominal_flights_over']}/{r['n_nominal']} "
            f"| {_fmt(r['flyaway_median_last_0.5s'])} "
            f"| {r['crossed']}/{r['n_flyaway']} | {_fmt(r['lead_median_s'])} / "
            f"{_fmt(r['lead_min_s'])} |"
        )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", default="1000-1009", help="calibration seeds, a-b")
    ap.add_argument("--platform", action="append", choices=sorted(PLATFORM_PRESETS))
    ap.add_argument("--json", help="write the numbers here too")
    a = ap.parse_args(argv)
    lo, _, hi = a.seeds.partition("-")
    seeds = list(range(int(lo), int(hi or lo) + 1))
    out = [study(p, seeds) for p in a.platform or sorted(PLATFORM_PRESETS)]
    for r in out:
        print(table(r))
        print()
    if a.json:
        with open(a.json, "w", encoding="utf-8") as fh:
            json.dump(out, fh, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
