"""Which indicator moves before a simulated resonance flyaway, on which signal, how early.

    python benches/flyaway_study.py [--seeds 1000-1009] [--json out.json] [--sitl]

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
The simulator is not changed; this reads its flights. ``--sitl`` adds the same table for the
ArduCopter SITL vibration flyaways (benches/sitl_flyaway.py), thresholds from the shared SITL
nominal tlogs.
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt

import cbefore
from cbefore.profiles import builtin_profile
from cbefore.sim import LAYOUT, simulate
from cbefore.sources import read_log

F = npt.NDArray[np.float64]
SIGNALS = ("u_p", "u_q", "u_r", "u_t")
INDICATORS = ("ac1", "ar2 L5", "ar2 L1", "logvar")
WARMUP_S = 1.0
PLATFORM_PRESETS = {"cinego": "cinego", "datacan75": "datacan75"}
SITL_RATE_HZ = 200.0
#: ``--model quad`` with copter.parm's FRAME_TYPE 0 is ArduPilot's Quad-Plus frame
SITL_LAYOUT = "ardupilot-quadplus"
ROOT = Path(__file__).resolve().parents[1]
SHARED_SITL = ROOT.parent / "shared" / "data" / "sitl"


def signals_of(rpm: F, layout: str = LAYOUT) -> dict[str, F]:
    """The three rotor-speed differences and the collective (mean rotor speed)."""
    u = cbefore.rotor_speed_differences(rpm, layout)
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


def _indicators(
    t: F, rpm: F, start: float, label: float | None, preset: str, layout: str, rate: float
) -> FlightIndicators:
    prof = builtin_profile(preset, layout=layout, rate_hz=rate)
    _, ma, ac = prof.ews_specs[0]
    level = np.abs(rpm).mean(axis=1)
    values = {}
    for sig, x in signals_of(rpm, layout).items():
        for ind, v in indicators_of(x, level, ma, ac, rate).items():
            values[(sig, ind)] = v
    return FlightIndicators(t, start, label, values)


def run_flight(scenario: str, platform: str, seed: int) -> FlightIndicators:
    f = simulate(scenario, platform, seed)
    # a nominal flight's thresholds use it all after the warm-up, not only its manoeuvres
    start = 0.0 if scenario == "nominal" else f.manoeuvre_start_s
    return _indicators(
        f.t_s, f.rpm, start, f.flyaway_time_s, PLATFORM_PRESETS[platform], LAYOUT, f.rate_hz
    )


def _sitl_flight(path: Path, start: float | None, label: float | None) -> FlightIndicators:
    log = read_log(str(path))[0]
    flying = np.flatnonzero(log.rpm.mean(axis=1) > 0)
    # nominal: from 5 s after the motors spin up (take-off) to 5 s before they stop
    t0 = float(log.t_s[flying[0]]) + 5.0 if start is None else start
    keep = log.t_s <= float(log.t_s[flying[-1]]) - (5.0 if start is None else 0.0)
    return _indicators(log.t_s[keep], log.rpm[keep], t0, label, "cinego", SITL_LAYOUT, SITL_RATE_HZ)


def study_sitl(manifest: Path, data: Path, nominal: list[Path]) -> dict[str, object]:
    """The same table on the ArduCopter SITL flights of ``manifest`` (``data/sitl-flyaway``),
    thresholds from the shared SITL nominal tlogs (cinego windows rescaled to 200 Hz)."""
    doc = json.loads(manifest.read_text())
    fly = [
        _sitl_flight(
            data / f["file"], f["labels"]["manoeuvre_start_s"], f["labels"]["flyaway_time_s"]
        )
        for f in doc["flights"]
        if f["labels"]["flyaway_time_s"] is not None
    ]
    controls = [
        _sitl_flight(data / f["file"], f["labels"]["manoeuvre_start_s"], None)
        for f in doc["flights"]
        if f["labels"]["flyaway_time_s"] is None and f["altitude_loss_time_s"] is None
    ]
    seeds = sorted({int(f["seed"]) for f in doc["flights"]})
    nom = [_sitl_flight(p, None, None) for p in nominal]
    return compare(f"ArduCopter SITL ({len(nom)} nominal tlogs)", seeds, nom, fly, controls)


def study(platform: str, seeds: list[int]) -> dict[str, object]:
    nominal = [run_flight("nominal", platform, s) for s in seeds]
    flyaway = [run_flight("flyaway", platform, s) for s in seeds]
    return compare(platform, seeds, nominal, flyaway)


def compare(
    name: str,
    seeds: list[int],
    nominal: list[FlightIndicators],
    flyaway: list[FlightIndicators],
    controls: list[FlightIndicators] | None = None,
) -> dict[str, object]:
    """The table rows: thresholds from ``nominal`` (values at t >= WARMUP_S, or from each
    flight's ``start_s`` when it is later), crossings on the labelled ``flyaway`` flights, and
    how many ``controls`` (vibration without a flyaway) exceed the threshold after their onset."""
    labelled = [f for f in flyaway if f.label_s is not None]
    rows = []

    def nominal_part(fl: FlightIndicators, key: tuple[str, str]) -> F:
        return fl.values[key][fl.t >= max(WARMUP_S, fl.start_s)]

    for key in [(s, i) for s in SIGNALS for i in INDICATORS]:
        nom = np.concatenate([nominal_part(fl, key) for fl in nominal])
        nom = nom[np.isfinite(nom)]
        thr = float(np.percentile(nom, 99.9))
        nom_over = sum(bool(np.any(nominal_part(fl, key) > thr)) for fl in nominal)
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
        if controls is not None:
            rows[-1]["controls_over"] = sum(
                bool(np.any(c.values[key][c.t >= c.start_s] > thr)) for c in controls
            )
            rows[-1]["n_controls"] = len(controls)
    gaps = [fl.label_s - fl.start_s for fl in labelled if fl.label_s is not None]
    return {
        "platform": name,
        "seeds": seeds,
        "n_flyaway_labelled": len(labelled),
        "onset_to_label_median_s": float(np.median(gaps)) if gaps else None,
        "rows": rows,
    }


def _fmt(x: object, d: int = 2) -> str:
    return "–" if x is None else f"{x:.{d}f}" if isinstance(x, float) else str(x)


def table(res: dict[str, object]) -> str:
    rows = res["rows"]
    ctrl = bool(rows) and "controls_over" in rows[0]  # type: ignore[index,operator]
    lines = [
        f"{res['platform']}: {res['n_flyaway_labelled']} labelled flyaways, seeds "
        f"{res['seeds'][0]}-{res['seeds'][-1]}, onset-to-label median "  # type: ignore[index]
        f"{_fmt(res['onset_to_label_median_s'])} s",
        "| signal | indicator | nominal median | nominal p99.9 | nominal flights over "
        "| flyaway median, last 0.5 s | flyaways crossed before label | lead median / min, s |"
        + (" vibration controls over |" if ctrl else ""),
        "|---|---|---|---|---|---|---|---|" + ("---|" if ctrl else ""),
    ]
    for r in res["rows"]:  # type: ignore[attr-defined]
        lines.append(
            f"| {r['signal']} | {r['indicator']} | {_fmt(r['nominal_median'])} "
            f"| {_fmt(r['nominal_p99.9'])} | {r['nominal_flights_over']}/{r['n_nominal']} "
            f"| {_fmt(r['flyaway_median_last_0.5s'])} "
            f"| {r['crossed']}/{r['n_flyaway']} | {_fmt(r['lead_median_s'])} / "
            f"{_fmt(r['lead_min_s'])} |"
            + (f" {r['controls_over']}/{r['n_controls']} |" if ctrl else "")
        )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", default="1000-1009", help="calibration seeds, a-b")
    ap.add_argument("--platform", action="append", choices=sorted(PLATFORM_PRESETS))
    ap.add_argument("--json", help="write the numbers here too")
    ap.add_argument(
        "--sitl",
        action="store_true",
        help="also the ArduCopter SITL flyaways of docs/results/sitl_flyaway_manifest.json",
    )
    a = ap.parse_args(argv)
    lo, _, hi = a.seeds.partition("-")
    seeds = list(range(int(lo), int(hi or lo) + 1))
    out = [study(p, seeds) for p in a.platform or sorted(PLATFORM_PRESETS)]
    if a.sitl:
        nominal = sorted(SHARED_SITL.glob("*nominal*.tlog"))
        out.append(
            study_sitl(
                ROOT / "docs/results/sitl_flyaway_manifest.json",
                ROOT / "data/sitl-flyaway",
                nominal,
            )
        )
    for r in out:
        print(table(r))
        print()
    if a.json:
        with open(a.json, "w", encoding="utf-8") as fh:
            json.dump(out, fh, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
