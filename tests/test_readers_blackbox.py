"""Blackbox logs: INDIflight, estimated attitude, damaged (trimmed) files.

References are independent of the reader: orangebox frames decoded here, scipy's Rotation for
the quaternion, the INDIflight learner's own motor-effectiveness estimates for the motor
numbering, files trimmed at runtime.
"""

from __future__ import annotations

import functools
import logging
import math
import re
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import cbefore
from cbefore.errors import LogReadError
from cbefore.sources import read_log
from cbefore.sources.attitude import estimate_roll_pitch_deg
from shared_logs import (
    ACRO_2KHZ,
    INDIFLIGHT_LOGS,
    MEDIAN_TOL_DEG,
    P95_TOL_DEG,
    REAL,
    need,
    read_shared,
)

BTFL_003 = REAL / "betaflight-4.5.1-btfl_003.bbl"
#: eq. 1 (|roll| or |pitch| > 90 deg) from the logged quaternion, s from the first frame
INDIFLIGHT_LOC_S = {"LOG00230": 9.634299, "LOG00267": 1.300802, "LOG00340": 1.573062}


def _wrap(d: np.ndarray) -> np.ndarray:
    return np.asarray((d + 180.0) % 360.0 - 180.0)


@functools.cache
def frames(path: Path, wanted: tuple[str, ...]) -> dict[str, np.ndarray]:
    """Columns of every frame of log 1 decoded by orangebox ('' -> NaN), plus frame types."""
    from orangebox import Parser

    logging.getLogger("orangebox").setLevel(logging.ERROR)
    p = Parser.load(str(need(path)), 1)
    idx = [p.field_names.index(w) for w in wanted]
    rows, kinds = [], []
    for fr in p.frames():
        rows.append([fr.data[j] if fr.data[j] != "" else math.nan for j in idx])
        kinds.append(fr.type.value)
    a = np.asarray(rows, dtype=np.float64)
    out = {w: a[:, k] for k, w in enumerate(wanted)}
    out["_type"] = np.asarray(kinds)
    return out


INDI_FIELDS = (
    "time",
    *(f"omegaUnfiltered[{i}]" for i in range(8)),
    *(f"omega[{i}]" for i in range(4)),
    *(f"quat[{i}]" for i in range(4)),
    *(f"gyroADC[{i}]" for i in range(3)),
    *(f"accSmooth[{i}]" for i in range(3)),
    *(f"fx_p_rls_x[{i}]" for i in range(4)),
    *(f"fx_q_rls_x[{i}]" for i in range(4)),
    "flightModeFlags",
)


def _logged_roll_pitch(c: dict[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    q = np.column_stack([c[f"quat[{i}]"] for i in range(4)])  # w, x, y, z
    ypr = Rotation.from_quat(q[:, [1, 2, 3, 0]]).as_euler("ZYX", degrees=True)
    return ypr[:, 2], ypr[:, 1]


# --------------------------------------------------------------------------- INDIflight


@pytest.mark.parametrize("path", INDIFLIGHT_LOGS, ids=lambda p: p.stem)
def test_indiflight_rotor_speed_is_unfiltered_omega(path: Path) -> None:
    lg = read_shared(path)[0]
    c = frames(path, INDI_FIELDS)
    assert lg.meta["firmware_family"] == "indiflight" and lg.format == "blackbox"
    assert lg.motor_order == "betaflight" and lg.meta["frames_before_first_iframe"] == 0
    # 8 omegaUnfiltered slots are logged, 4 motors: slots 4..7 are never used
    assert lg.n_motors == 4 and not np.any(c["omegaUnfiltered[4]"])
    want = np.column_stack([c[f"omegaUnfiltered[{i}]"] for i in range(4)]) * 60 / (2 * np.pi)
    np.testing.assert_allclose(lg.rpm, want, rtol=1e-12)
    assert lg.measured_rate_hz == pytest.approx(504.3, abs=0.5)


@pytest.mark.parametrize("path", INDIFLIGHT_LOGS, ids=lambda p: p.stem)
def test_indiflight_filtered_omega_would_not_carry_the_indicator(path: Path) -> None:
    """The lag-1 autocorrelation of omega[] (low-pass filtered) sits near 1 in nominal flight.

    Windows of the paper's DamselFly preset (an INDIflight quad): detrend 8, AC1 25 samples.
    """
    c = frames(path, INDI_FIELDS)
    t = (c["time"] - c["time"][0]) * 1e-6
    start = INDIFLIGHT_LOC_S[path.stem.rsplit("-", 1)[1]] + 3.0
    nominal = (t > start) & (t < t[-1] - 3.0)

    def ac1(base: str) -> np.ndarray:
        rpm = np.column_stack([c[f"{base}[{i}]"][nominal] for i in range(4)])
        e = cbefore.ews(rpm, layout="betaflight-quadx", detrend_window=8, ac1_window=25)
        return np.asarray(np.nanmedian(e, axis=0))

    assert np.all(ac1("omega") > 0.85)
    assert np.all(ac1("omegaUnfiltered") < 0.5)


@pytest.mark.parametrize("path", INDIFLIGHT_LOGS, ids=lambda p: p.stem)
def test_indiflight_attitude_is_the_logged_quaternion(path: Path) -> None:
    lg = read_shared(path)[0]
    c = frames(path, INDI_FIELDS)
    assert lg.attitude is not None and lg.attitude_source == "logged"
    at, roll, pitch = lg.attitude
    want_roll, want_pitch = _logged_roll_pitch(c)
    np.testing.assert_allclose(at, (c["time"] - c["time"][0]) * 1e-6)
    ok = np.abs(want_pitch) < 89.0  # away from the Euler singularity
    assert np.max(np.abs(_wrap(roll - want_roll))[ok]) < 1e-6
    assert np.max(np.abs(pitch - want_pitch)) < 1e-6
    # eq. 1 label: the hand throw tumbles the quad past 90 deg
    loc = lg.loc_time_s()
    assert loc == pytest.approx(INDIFLIGHT_LOC_S[path.stem.rsplit("-", 1)[1]], abs=1e-6)


@pytest.mark.parametrize("path", INDIFLIGHT_LOGS, ids=lambda p: p.stem)
def test_indiflight_armed_flag(path: Path) -> None:
    lg = read_shared(path)[0]
    c = frames(path, INDI_FIELDS)
    fm = c["flightModeFlags"]
    known = np.isfinite(fm)
    armed = lg.armed_at(lg.t_s)
    assert armed is not None
    np.testing.assert_array_equal(armed[known], (fm[known].astype(int) & 1) == 1)
    assert armed.mean() > 0.85


@pytest.mark.parametrize("path", INDIFLIGHT_LOGS, ids=lambda p: p.stem)
def test_indiflight_motor_numbering_is_betaflight_quadx(path: Path) -> None:
    """The INDI learner's roll/pitch effectiveness per motor has Betaflight Quad-X's signs.

    In the forward-right-down body frame more thrust on motor i gives a roll moment of sign
    -y_i and a pitch moment of sign +x_i; fx_p/fx_q_rls_x are the learner's estimates of those
    effectivenesses at the end of the flight, (x, y) = (forward, right) of the layout.
    """
    c = frames(path, INDI_FIELDS)
    layout = cbefore.MotorLayout.builtin("betaflight-quadx").motors
    roll_eff = np.sign([c[f"fx_p_rls_x[{i}]"][-1] for i in range(4)])
    pitch_eff = np.sign([c[f"fx_q_rls_x[{i}]"][-1] for i in range(4)])
    assert roll_eff.tolist() == [-np.sign(y) for _, y, _ in layout]
    assert pitch_eff.tolist() == [np.sign(x) for x, _, _ in layout]


def _with_revision(src: Path, dst: Path, old: bytes, new: bytes) -> Path:
    data = need(src).read_bytes()
    assert len(old) == len(new) and data.count(b"H Firmware revision:" + old) == 1
    dst.write_bytes(data.replace(b"H Firmware revision:" + old, b"H Firmware revision:" + new))
    return dst


def test_firmware_is_told_apart_by_the_header_not_the_fields(tmp_path: Path) -> None:
    if not INDIFLIGHT_LOGS:
        pytest.skip("shared test data not present")
    # INDIflight fields, Betaflight header: read as Betaflight, which needs eRPM[]
    p = _with_revision(INDIFLIGHT_LOGS[0], tmp_path / "a.bfl", b"Indiflight", b"Betaflight")
    with pytest.raises(LogReadError, match=r"no eRPM\[i\] fields"):
        read_log(p)
    # Betaflight fields, INDIflight header: needs omegaUnfiltered[]
    p = _with_revision(BTFL_003, tmp_path / "b.bbl", b"Betaflight", b"Indiflight")
    with pytest.raises(LogReadError, match=r"INDIflight log .* without omegaUnfiltered"):
        read_log(p)


# --------------------------------------------------------------------------- estimated attitude


@pytest.mark.parametrize("path", INDIFLIGHT_LOGS, ids=lambda p: p.stem)
def test_estimated_attitude_agrees_with_the_indiflight_quaternion(path: Path) -> None:
    """Blackbox Explorer filter on gyroADC + accSmooth vs the autopilot's own attitude.

    INDIflight logs gyro at high resolution (header blackbox_high_resolution 1: deg/s x 10)
    and accSmooth in acc_1G = 2048 units, like Betaflight. Nominal flight: from 2 s after the
    throw's tumble (last |tilt| > 90 deg) to the end; the tumble itself is checked apart.
    """
    c = frames(path, INDI_FIELDS)
    t = (c["time"] - c["time"][0]) * 1e-6
    gyro = np.column_stack([c[f"gyroADC[{i}]"] for i in range(3)]) / 10.0
    acc = np.column_stack([c[f"accSmooth[{i}]"] for i in range(3)]) / 2048.0
    roll, pitch = estimate_roll_pitch_deg(t, gyro, acc)
    want_roll, want_pitch = _logged_roll_pitch(c)
    tumble = np.flatnonzero((np.abs(want_roll) > 90) | (np.abs(want_pitch) > 90))
    nominal = t > t[tumble[-1]] + 2.0
    err_roll = np.abs(_wrap(roll - want_roll))[nominal]
    err_pitch = np.abs(pitch - want_pitch)[nominal]
    assert np.median(err_roll) < MEDIAN_TOL_DEG and np.median(err_pitch) < MEDIAN_TOL_DEG
    assert np.percentile(err_roll, 95) < P95_TOL_DEG
    assert np.percentile(err_pitch, 95) < P95_TOL_DEG
    # through the tumble (400+ deg/s): eq. 1 fires within 10 ms of the logged attitude's
    est = np.flatnonzero((np.abs(roll) > 90) | (np.abs(pitch) > 90))
    assert abs(t[est[0]] - t[tumble[0]]) < 0.01


def test_betaflight_reader_estimates_with_the_header_units() -> None:
    """The reader's estimate is the filter fed gyroADC * gyro_scale and accSmooth / acc_1G."""
    lg = read_shared(ACRO_2KHZ)[0]
    names = ("time", *(f"gyroADC[{i}]" for i in range(3)), *(f"accSmooth[{i}]" for i in range(3)))
    c = frames(ACRO_2KHZ, names)
    t = (c["time"] - c["time"][0]) * 1e-6
    gyro = np.column_stack([c[f"gyroADC[{i}]"] for i in range(3)])  # gyro_scale 1.0, deg/s
    acc = np.column_stack([c[f"accSmooth[{i}]"] for i in range(3)]) / 2048.0
    roll, pitch = estimate_roll_pitch_deg(t, gyro, acc)
    assert lg.attitude is not None and lg.attitude_source == "estimated"
    assert lg.meta["attitude_method"].startswith("estimated from gyroADC + accSmooth")
    np.testing.assert_allclose(lg.attitude[1], roll[np.isfinite(roll)])
    np.testing.assert_allclose(lg.attitude[2], pitch[np.isfinite(pitch)])
    # the acro flight flips: eq. 1 labels the first flip (a deliberate one) as LOC
    assert lg.loc_time_s() == pytest.approx(3.44, abs=0.01)


# --------------------------------------------------------------------------- damaged files


def _trimmed(src: Path, dst: Path, cut: int) -> Path:
    """``src`` with its frame stream cut at byte ``cut`` (header kept), as uploads are."""
    data = need(src).read_bytes()
    header_end = 0  # the header is the run of "H name:value" lines the file starts with
    while m := re.compile(rb"H [^\n]*\n").match(data, header_end):
        header_end = m.end()
    assert 0 < header_end < cut
    dst.write_bytes(data[:header_end] + data[cut:])
    return dst


@pytest.mark.parametrize("cut", [150_000, 150_123, 300_007])
def test_trimmed_betaflight_file_starts_at_its_first_iframe(tmp_path: Path, cut: int) -> None:
    lg = read_log(_trimmed(BTFL_003, tmp_path / "cut.bbl", cut))[0]
    assert lg.meta["frames_before_first_iframe"] > 0
    # no garbage rows (negative or absurd rpm) and no jump to the first I-frame's time
    assert lg.rpm.min() >= 0 and lg.rpm.max() < 40_000
    assert np.diff(lg.t_s).max() < 0.01
    # the first row is that I-frame of the untrimmed file, decoded by orangebox
    names = ("time", *(f"eRPM[{i}]" for i in range(4)))
    c = frames(BTFL_003, names)
    k = int(np.flatnonzero(c["time"] == lg.meta["time_origin_us"])[0])
    assert c["_type"][k] == "I"
    want = np.column_stack([c[f"eRPM[{i}]"][k:] for i in range(4)]) * 100 / 7
    np.testing.assert_allclose(lg.rpm, want)
    assert lg.duration_s == pytest.approx((c["time"][-1] - c["time"][k]) * 1e-6)


def test_trimmed_indiflight_file_starts_at_its_first_iframe(tmp_path: Path) -> None:
    if not INDIFLIGHT_LOGS:
        pytest.skip("shared test data not present")
    src = INDIFLIGHT_LOGS[1]
    lg = read_log(_trimmed(src, tmp_path / "cut.bfl", 1_000_003))[0]
    assert lg.meta["frames_before_first_iframe"] > 0
    assert np.diff(lg.t_s).max() < 0.01
    c = frames(src, INDI_FIELDS)
    k = int(np.flatnonzero(c["time"] == lg.meta["time_origin_us"])[0])
    assert c["_type"][k] == "I"
    want = np.column_stack([c[f"omegaUnfiltered[{i}]"][k:] for i in range(4)]) * 60 / (2 * np.pi)
    np.testing.assert_allclose(lg.rpm, want)
