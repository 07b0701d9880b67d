"""Prints the accuracy table of the estimated attitude (docs/readers.md "Estimated attitude").

The Blackbox Explorer filter (:func:`cbefore.sources.attitude.estimate_roll_pitch_deg`) on the
logged gyro + accelerometer of logs that also carry the autopilot's own attitude: the INDIflight
throws (gyroADC / accSmooth at 504 Hz vs the logged quaternion) and ArduPilot SITL DataFlash
logs (IMU at 25 Hz vs ATT at 10 Hz). Nominal flight: INDIflight from 2 s after the tumble
(last |tilt| > 90 deg) to the end; DataFlash from 2 s after the first ATT to 2 s before the first
|tilt| > 90 deg. "eq. 1 onset" is the estimate's first |tilt| > 90 deg minus the logged one;
"tumble" the median |error| from 0.5 s before the throw's tumble to 2 s after it (INDIflight).

    python tests/data/attitude_accuracy.py [--time-constant 5]
"""

from __future__ import annotations

import argparse
import logging
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from cbefore.sources.attitude import (
    ESTIMATOR_TIME_CONSTANT_S,
    estimate_roll_pitch_deg,
    frd_to_betaflight,
)

HERE = Path(__file__).resolve().parent
DATA = HERE.parents[1].parent / "shared" / "data"


def _wrap(d: np.ndarray) -> np.ndarray:
    return np.asarray((d + 180.0) % 360.0 - 180.0)


Result = tuple[np.ndarray, np.ndarray, float | None, str]


def indiflight(path: Path, tau: float) -> Result:
    from orangebox import Parser

    logging.getLogger("orangebox").setLevel(logging.ERROR)
    p = Parser.load(str(path), 1)
    names = ["time", *(f"gyroADC[{i}]" for i in range(3)), *(f"accSmooth[{i}]" for i in range(3))]
    names += [f"quat[{i}]" for i in range(4)]
    idx = [p.field_names.index(n) for n in names]
    a = np.asarray([[fr.data[j] for j in idx] for fr in p.frames()], dtype=np.float64)
    t = (a[:, 0] - a[0, 0]) * 1e-6
    # high-resolution blackbox: gyro in deg/s x 10; acc_1G 2048
    roll, pitch = estimate_roll_pitch_deg(
        t, a[:, 1:4] / 10.0, a[:, 4:7] / 2048.0, time_constant_s=tau
    )
    ypr = Rotation.from_quat(a[:, [8, 9, 10, 7]]).as_euler("ZYX", degrees=True)
    tumble = np.flatnonzero((np.abs(ypr[:, 2]) > 90) | (np.abs(ypr[:, 1]) > 90))
    nominal = t > t[tumble[-1]] + 2.0
    est = np.flatnonzero((np.abs(roll) > 90) | (np.abs(pitch) > 90))
    onset = float(t[est[0]] - t[tumble[0]]) if est.size else None
    er, ep = np.abs(_wrap(roll - ypr[:, 2])), np.abs(pitch - ypr[:, 1])
    around = (t > t[tumble[0]] - 0.5) & (t < t[tumble[-1]] + 2.0)
    tum = f"{np.nanmedian(er[around]):.1f} / {np.nanmedian(ep[around]):.1f}"
    return er[nominal], ep[nominal], onset, tum


def dataflash(path: Path, tau: float) -> Result:
    from pymavlink import DFReader

    r = DFReader.DFReader_binary(str(path))
    imu, att = [], []
    while (m := r.recv_match(type=["IMU", "ATT"])) is not None:
        if m.get_type() == "ATT":
            att.append((m.TimeUS * 1e-6, m.Roll, m.Pitch))
        elif m.I == 0:
            imu.append((m.TimeUS * 1e-6, m.GyrX, m.GyrY, m.GyrZ, m.AccX, m.AccY, m.AccZ))
    r.close()
    i, a = np.asarray(imu), np.asarray(att)
    gyro = np.degrees(frd_to_betaflight(i[:, 1:4]))
    roll, pitch = estimate_roll_pitch_deg(
        i[:, 0], gyro, frd_to_betaflight(i[:, 4:7]) / 9.80665, time_constant_s=tau
    )
    ok = np.isfinite(roll)
    er = np.abs(_wrap(np.interp(a[:, 0], i[ok, 0], roll[ok]) - a[:, 1]))
    ep = np.abs(np.interp(a[:, 0], i[ok, 0], pitch[ok]) - a[:, 2])
    tilt = np.maximum(np.abs(a[:, 1]), np.abs(a[:, 2]))
    end = a[np.argmax(tilt > 90), 0] if np.any(tilt > 90) else a[-1, 0]
    flying = (a[:, 0] > a[0, 0] + 2.0) & (a[:, 0] < end - 2.0)
    onset = None
    if np.any(tilt > 90):
        est = np.flatnonzero(np.maximum(np.abs(roll), np.abs(pitch)) > 90)
        onset = float(i[est[0], 0] - end) if est.size else None
    return er[flying], ep[flying], onset, "-"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--time-constant", type=float, default=ESTIMATOR_TIME_CONSTANT_S)
    tau = ap.parse_args().time_constant
    logs: list[tuple[str, Path, object]] = [
        (p.name, p, indiflight) for p in sorted((DATA / "real" / "indiflight").glob("*.bfl"))
    ]
    bins = [DATA / "sitl" / "ardupilot-copter-4.7dev-sitl-ff8-crash-dataflash.bin"]
    logs += [(p.name, p, dataflash) for p in [*bins, *sorted(HERE.glob("*.bin"))]]
    print(f"time constant {tau:g} s; |error| deg in nominal flight")
    print(
        "| log | median roll / pitch | p95 roll / pitch | max roll / pitch | eq. 1 onset | tumble |"
    )
    print("|---|---|---|---|---|---|")
    for name, path, fn in logs:
        er, ep, onset, tum = fn(path, tau)  # type: ignore[operator]
        on = "-" if onset is None else f"{onset * 1000:+.0f} ms"
        print(
            f"| {name} | {np.median(er):.2f} / {np.median(ep):.2f} | "
            f"{np.percentile(er, 95):.2f} / {np.percentile(ep, 95):.2f} | "
            f"{er.max():.1f} / {ep.max():.1f} | {on} | {tum} |"
        )


if __name__ == "__main__":
    main()
