"""The overlap measure of calibration's refusal rule on real and low-pass-filtered telemetry.

For each real nominal Betaflight log in ../shared/data/real (at >= 500 Hz), raw and low-pass
filtered by scipy (4th-order Butterworth, zero phase, at each cutoff), and each indicator (AC1,
the presets', and the AR(2) modulus at its default 1.25 s / 10 ms), calibrates the CineGo
preset with the assumed LOC reference and prints, per signal, the nominal median and the
fraction of the nominal reference at or above the LOC reference's lower quartile (the core's
``Profile.separation``; calibrate refuses above ``MAX_NOMINAL_IN_LOC``). docs/algorithm.md
section 13 quotes this table.

    python scripts/indicator_overlap.py [--cutoffs 40,15]
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

import numpy as np
import scipy.signal

from cbefore import MAX_NOMINAL_IN_LOC
from cbefore.calibration import calibrate
from cbefore.sources import read_log

REAL = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "real"
LOGS = (
    "betaflight-4.5.1-btfl_003.bbl",
    "betaflight-4.5.1-btfl_004.bbl",
    "betaflight-4.5.1-acro-2khz-sample-short.bfl",
)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cutoffs", default="40,15", help="low-pass cutoffs, Hz, comma-separated")
    args = ap.parse_args()
    cutoffs: list[float | None] = [None, *(float(c) for c in args.cutoffs.split(","))]
    print(f"refused above {100 * MAX_NOMINAL_IN_LOC:g}% nominal in LOC")
    print("log | low-pass | indicator | per signal: nominal median, % nominal in LOC | verdict")
    for name in LOGS:
        log = read_log(REAL / name)[0]
        fs = 1.0 / float(np.median(np.diff(log.t_s)))
        for cutoff in cutoffs:
            rpm = log.rpm
            if cutoff is not None:
                sos = scipy.signal.butter(4, cutoff, fs=fs, output="sos")
                rpm = scipy.signal.sosfiltfilt(sos, log.rpm, axis=0)
            flight = dataclasses.replace(log, rpm=rpm)
            for indicator in ("ac1", "ar2"):
                cal = calibrate(
                    [flight],
                    preset="cinego",
                    layout="betaflight-quadx",
                    indicator=indicator,
                    refuse_overlap=False,
                )
                sep = cal.profile.separation()
                cells = ", ".join(
                    f"{label.split('/')[0]} {med:.2f} {100 * frac:.1f}%"
                    for label, _, frac, med in sep
                )
                refused = any(frac > MAX_NOMINAL_IN_LOC for _, _, frac, _ in sep)
                lp = "raw" if cutoff is None else f"{cutoff:g} Hz"
                print(
                    f"{name} ({fs:.0f} Hz) | {lp} | {indicator} | {cells} | "
                    f"{'refused' if refused else 'accepted'}",
                    flush=True,
                )


if __name__ == "__main__":
    main()
