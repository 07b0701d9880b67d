"""ArduPilot DataFlash ``.bin`` logs: the shared SITL crash log and tests/data's small one.

References: pymavlink's DFReader read here message by message (not through the reader), the
autopilot's own ATT for the estimated attitude, hand-made ESC report sequences for the row rule.
"""

from __future__ import annotations

import functools
import os
import struct
from pathlib import Path

import numpy as np
import pytest

from cbefore.errors import LogReadError
from cbefore.sources import detect_format, read_log
from cbefore.sources.attitude import estimate_roll_pitch_deg, frd_to_betaflight
from cbefore.sources.dataflash_rows import RowAssembler, motor_number, motor_outputs
from shared_logs import (
    MEDIAN_TOL_DEG,
    P95_TOL_DEG,
    SHARED_BIN,
    SITL_BIN_50HZ,
    need,
    read_shared,
)


@functools.cache
def messages(path: Path) -> dict[str, list[dict[str, object]]]:
    """ESC, ATT, IMU (instance 0), ARM and PARM messages as dicts, in log order."""
    os.environ.setdefault("MAVLINK20", "1")
    from pymavlink import DFReader

    r = DFReader.DFReader_binary(str(need(path)))
    out: dict[str, list[dict[str, object]]] = {k: [] for k in ("ESC", "ATT", "IMU", "ARM")}
    try:
        while (m := r.recv_match(type=list(out))) is not None:
            if m.get_type() != "IMU" or m.I == 0:
                out[m.get_type()].append(m.to_dict())
    finally:
        r.close()
    return out


def _col(rows: list[dict[str, object]], key: str) -> np.ndarray:
    return np.asarray([r[key] for r in rows], dtype=np.float64)


@pytest.mark.parametrize(("path", "rate"), [(SHARED_BIN, 100.0), (SITL_BIN_50HZ, 50.0)])
def test_rotor_speed_is_esc_rpm_per_instance(path: Path, rate: float) -> None:
    lg = read_shared(path)[0]
    esc = messages(path)["ESC"]
    assert detect_format(path) == "dataflash" and lg.format == "dataflash"
    assert lg.motor_order == "ardupilot" and lg.n_motors == 4
    for k in range(4):
        mine = [r for r in esc if r["Instance"] == k]
        np.testing.assert_array_equal(lg.rpm[:, k], _col(mine, "RPM"))
        np.testing.assert_allclose(lg.t_s, _col(mine, "TimeUS") * 1e-6)  # SITL: one TimeUS
    assert lg.measured_rate_hz == pytest.approx(rate, rel=0.01)
    assert lg.meta["esc_rate_hz"] == {
        f"instance {k}": pytest.approx(rate, rel=0.01) for k in range(4)
    }
    assert lg.meta["time_source"].startswith("ArduPilot boot clock")


@pytest.mark.parametrize("path", [SHARED_BIN, SITL_BIN_50HZ])
def test_attitude_and_arming_as_logged(path: Path) -> None:
    lg = read_shared(path)[0]
    msgs = messages(path)
    assert lg.attitude is not None and lg.attitude_source == "logged"
    np.testing.assert_allclose(lg.attitude[0], _col(msgs["ATT"], "TimeUS") * 1e-6)
    np.testing.assert_allclose(lg.attitude[1], _col(msgs["ATT"], "Roll"))
    np.testing.assert_allclose(lg.attitude[2], _col(msgs["ATT"], "Pitch"))
    assert lg.meta["att_rate_hz"] == pytest.approx(10.0, rel=0.01)
    assert lg.armed is not None
    arm = msgs["ARM"]
    # ARM is a change: before the first one the state is its opposite
    assert lg.armed[1][-len(arm) :].tolist() == [bool(r["ArmState"]) for r in arm]
    assert lg.armed_at(np.array([lg.t_s[0]]))[0] == (not bool(arm[0]["ArmState"]))


def test_shared_bin_labels_the_crash() -> None:
    lg = read_shared(SHARED_BIN)[0]
    att = messages(SHARED_BIN)["ATT"]
    tilt = np.maximum(np.abs(_col(att, "Roll")), np.abs(_col(att, "Pitch")))
    first = _col(att, "TimeUS")[np.argmax(tilt > 90)] * 1e-6
    assert lg.loc_time_s() == pytest.approx(first) == pytest.approx(128.449433)
    assert lg.meta["frame"] == "QUAD/PLUS" and lg.meta["frame_type"] == 0
    armed = lg.armed_at(np.array([43.0, 44.0, 134.0]))
    assert armed is not None and armed.tolist() == [False, True, False]


def test_small_bin_was_armed_from_its_start() -> None:
    """LOG_DISARMED 0: the file opens just after arming and misses its own ARM message."""
    lg = read_shared(SITL_BIN_50HZ)[0]
    assert [r["ArmState"] for r in messages(SITL_BIN_50HZ)["ARM"]] == [0]
    armed = lg.armed_at(lg.t_s)
    assert armed is not None and armed[0] and not armed[-1]
    assert lg.meta["frame"] == "QUAD/X" and lg.meta["frame_type"] == 1
    assert lg.rpm.max() > 5000  # it flew


@pytest.mark.parametrize("path", [SHARED_BIN, SITL_BIN_50HZ])
def test_estimated_attitude_agrees_with_att(path: Path) -> None:
    """Blackbox Explorer filter on the logged IMU (25 Hz) vs the autopilot's ATT (10 Hz).

    Nominal flight: from 2 s after the first ATT to 2 s before the first |tilt| > 90 deg.
    """
    msgs = messages(path)
    imu, att = msgs["IMU"], msgs["ATT"]
    t = _col(imu, "TimeUS") * 1e-6
    gyro = np.degrees(frd_to_betaflight(np.column_stack([_col(imu, f"Gyr{a}") for a in "XYZ"])))
    acc = frd_to_betaflight(np.column_stack([_col(imu, f"Acc{a}") for a in "XYZ"])) / 9.80665
    roll, pitch = estimate_roll_pitch_deg(t, gyro, acc)
    ok = np.isfinite(roll)
    ta = _col(att, "TimeUS") * 1e-6
    err_roll = np.abs((np.interp(ta, t[ok], roll[ok]) - _col(att, "Roll") + 180) % 360 - 180)
    err_pitch = np.abs(np.interp(ta, t[ok], pitch[ok]) - _col(att, "Pitch"))
    tilt = np.maximum(np.abs(_col(att, "Roll")), np.abs(_col(att, "Pitch")))
    end = ta[np.argmax(tilt > 90)] if np.any(tilt > 90) else ta[-1]
    flying = (ta > ta[0] + 2.0) & (ta < end - 2.0)
    for err in (err_roll[flying], err_pitch[flying]):
        assert np.median(err) < MEDIAN_TOL_DEG and np.percentile(err, 95) < P95_TOL_DEG


def test_slow_esc_log_says_how_to_raise_the_rate() -> None:
    lg = read_shared(SITL_BIN_50HZ)[0]
    assert lg.measured_rate_hz == pytest.approx(50.0, rel=0.01)
    assert lg.rate_remedy is not None
    for param in ("SERVO_BLH_TRATE", "SERVO_BLH_BDMASK", "LOG_FILE_RATEMAX"):
        assert param in lg.rate_remedy


# --------------------------------------------------------------------------- rows and motors


def test_rows_wait_for_every_motor_and_take_the_latest_report() -> None:
    # BLHeli-style round robin: instance 2 reports at half the rate, times not simultaneous
    rows = RowAssembler([0, 1, 2])
    reports = [
        (1000, 0, 10.0), (1200, 1, 11.0), (1400, 2, 12.0),  # row at 1400
        (2000, 0, 20.0), (2200, 1, 21.0),
        (3000, 0, 30.0), (3200, 1, 31.0), (3400, 2, 32.0),  # row at 3400, 20/21 superseded
        (4000, 0, 40.0),
    ]  # fmt: skip
    for r in reports:
        rows.feed(*r)
    assert rows.t_us == [1400, 3400]
    assert rows.rpm == [10.0, 11.0, 12.0, 30.0, 31.0, 32.0]
    assert rows.superseded == 2
    assert rows.max_spread_us == 400


def test_motor_order_follows_servo_functions() -> None:
    assert [motor_number(f) for f in (33, 36, 40, 82, 85, 70, 0)] == [1, 4, 8, 9, 12, None, None]
    # outputs 1..4 wired as motors 3, 1, 4, 2; output 5 a gimbal (function 7): dropped
    params = {f"SERVO{i}_FUNCTION": f for i, f in enumerate([35, 33, 36, 34, 7], start=1)}
    assert motor_outputs(params, [0, 1, 2, 3, 4]) == [1, 3, 0, 2]
    assert motor_outputs({}, [0, 1, 2, 3]) == [0, 1, 2, 3]


# --------------------------------------------------------------------------- refused input


def _patched(src: Path, dst: Path, old: bytes, new: bytes) -> Path:
    data = need(src).read_bytes()
    assert len(old) == len(new) and old in data
    dst.write_bytes(data.replace(old, new))
    return dst


def test_plane_and_heli_logs_are_refused(tmp_path: Path) -> None:
    p = _patched(SITL_BIN_50HZ, tmp_path / "plane.bin", b"ArduCopter V4", b"ArduPlane  V4")
    with pytest.raises(LogReadError, match=r"ArduPlane .* not a multirotor"):
        read_log(p)
    # PARM FRAME_CLASS (name padded to 16 bytes, then the float value) 1.0 -> 6.0 (HELI)
    name = b"FRAME_CLASS".ljust(16, b"\0")
    one, six = struct.pack("<f", 1.0), struct.pack("<f", 6.0)
    p = _patched(SITL_BIN_50HZ, tmp_path / "heli.bin", name + one, name + six)
    with pytest.raises(LogReadError, match=r"FRAME_CLASS 6 \(HELI\) is not a multirotor"):
        read_log(p)


def test_truncated_bin_keeps_what_is_there(tmp_path: Path) -> None:
    data = need(SITL_BIN_50HZ).read_bytes()
    p = tmp_path / "cut.bin"
    p.write_bytes(data[: len(data) // 2 + 7])
    lg = read_log(p)[0]
    full = read_shared(SITL_BIN_50HZ)[0]
    assert 0.2 * full.n_samples < lg.n_samples < full.n_samples
    np.testing.assert_array_equal(lg.rpm, full.rpm[: lg.n_samples])


def test_not_a_dataflash_file(tmp_path: Path) -> None:
    p = tmp_path / "x.bin"
    p.write_bytes(b"\xa3\x95" + bytes(range(256)) * 4)
    with pytest.raises(LogReadError) as e:
        read_log(p)
    assert str(p) in str(e.value)
    p.write_text("hello")
    with pytest.raises(LogReadError, match="not an ArduPilot DataFlash log"):
        read_log(p, fmt="dataflash")
