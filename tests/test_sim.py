"""Tests of the flight simulator (cbefore.sim) and the simulate/dataset commands.

No mocks: every test runs the real closed loop. Seeds are parametrised so a regression in the
physics shows up as a failing seed, not as a changed average.
"""

from __future__ import annotations

import argparse
import json
import math
import struct
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import cbefore
from cbefore.errors import ConfigError
from cbefore.sim import PLATFORMS, Flight, Platform, simulate
from cbefore.sim.writers import labels_path, write_flight

PLATFORM_NAMES = sorted(PLATFORMS)
#: The paper's Table 3 detrend windows.
PAPER_MA = {"cinego": 25, "datacan75": 10}


def _ac1(flight: Flight, ma: int) -> np.ndarray[Any, Any]:
    return np.asarray(
        cbefore.ews(flight.rpm, layout="betaflight-quadx", detrend_window=ma, ac1_window=50)
    )


def _tilt_deg(flight: Flight) -> np.ndarray[Any, Any]:
    c = np.cos(np.radians(flight.roll_deg)) * np.cos(np.radians(flight.pitch_deg))
    return np.degrees(np.arccos(np.clip(c, -1.0, 1.0)))


def _eq1_loc(flight: Flight) -> float | None:
    idx = np.flatnonzero((np.abs(flight.roll_deg) > 90.0) | (np.abs(flight.pitch_deg) > 90.0))
    return None if len(idx) == 0 else float(flight.t_s[idx[0]])


# --------------------------------------------------------------------------- yaw-induced LOC


@pytest.mark.parametrize("platform", PLATFORM_NAMES)
@pytest.mark.parametrize("seed", range(8))
def test_yaw_loc_reaches_loc_and_ac1_rises(platform: str, seed: int) -> None:
    f = simulate("yaw-loc", platform, seed)
    assert f.loc_time_s is not None, "yaw-LOC flight never lost control"
    dt_loc = f.loc_time_s - f.manoeuvre_start_s
    assert 1.5 < dt_loc < 5.0, dt_loc
    # the label is eq. 1 on the logged attitude, and the flight ends ~0.5 s later (crash)
    assert f.loc_time_s == pytest.approx(_eq1_loc(f))
    assert 0.45 <= f.duration_s - f.loc_time_s <= 0.55
    assert f.armed.all() and f.rpm.shape == (len(f.t_s), 4)
    # the closed loop goes unstable during the manoeuvre, not before: hover is level
    hover = (f.t_s > 2.5) & (f.t_s < f.manoeuvre_start_s)
    assert _tilt_deg(f)[hover].max() < 20.0
    # critical slowing down: AC1 of u_p, u_q rises towards 1 before LOC
    e = _ac1(f, PAPER_MA[platform])
    pre = (f.t_s >= f.loc_time_s - 0.3) & (f.t_s < f.loc_time_s)
    for axis in (0, 1):
        pre_med = float(np.nanmedian(e[pre, axis]))
        hover_med = float(np.nanmedian(e[hover, axis]))
        assert pre_med > 0.8, (axis, pre_med)
        assert pre_med > hover_med + 0.3, (axis, pre_med, hover_med)


def test_yaw_loc_oscillates_near_the_yaw_rotation_frequency() -> None:
    f = simulate("yaw-loc", "cinego", 3)
    assert f.loc_time_s is not None
    m = (f.t_s > f.loc_time_s - 1.0) & (f.t_s < f.loc_time_s - 0.1)
    x = f.roll_deg[m] - f.roll_deg[m].mean()
    spec = np.abs(np.fft.rfft(x * np.hanning(len(x))))
    freq = np.fft.rfftfreq(len(x), 1.0 / f.rate_hz)
    peak = float(freq[1:][np.argmax(spec[1:])])
    assert 3.0 < peak < 12.0, peak


@pytest.mark.parametrize("platform", PLATFORM_NAMES)
@pytest.mark.parametrize("seed", range(3))
def test_yaw_rate_zero_stays_stable(platform: str, seed: int) -> None:
    f = simulate("yaw-loc", platform, seed, overrides={"yaw_max_dps": 0.0})
    assert f.loc_time_s is None
    assert f.end_reason == "end of scenario"
    assert _tilt_deg(f)[f.t_s > 2.5].max() < 25.0


@pytest.mark.parametrize("platform", PLATFORM_NAMES)
def test_fast_motors_do_not_lose_control(platform: str) -> None:
    # the LOC needs the motor lag: with ~5 ms motors the same manoeuvre is survived
    f = simulate("yaw-loc", platform, 1, overrides={"motor_tau_s": 0.005})
    assert f.loc_time_s is None


# --------------------------------------------------------------------------- nominal flights


@pytest.mark.parametrize("platform", PLATFORM_NAMES)
@pytest.mark.parametrize("seed", range(8))
def test_nominal_never_loses_control(platform: str, seed: int) -> None:
    f = simulate("nominal", platform, seed)
    assert f.loc_time_s is None and f.flyaway_time_s is None
    assert np.abs(f.roll_deg).max() < 90.0 and np.abs(f.pitch_deg).max() < 90.0
    assert f.duration_s > f.manoeuvre_start_s + 5.0
    # aggressive: tilts of tens of degrees and roll/pitch rates of hundreds of deg/s
    man = f.t_s > f.manoeuvre_start_s
    assert _tilt_deg(f)[man].max() > 30.0
    rates = np.abs(np.gradient(f.roll_deg, f.t_s))[man]
    assert np.percentile(rates, 99.5) > 150.0


def test_nominal_reaches_the_papers_envelope() -> None:
    peak_rate, peak_acc = 0.0, 0.0
    for seed in range(4):
        f = simulate("nominal", "cinego", seed)
        man = f.t_s > f.manoeuvre_start_s
        rate = np.hypot(np.gradient(f.roll_deg, f.t_s), np.gradient(f.pitch_deg, f.t_s))
        peak_rate = max(peak_rate, float(rate[man].max()))
        # thrust acceleration from the true rotor speeds
        w = f.rpm_true[man] * 2.0 * math.pi / 60.0
        acc = PLATFORMS["cinego"].thrust_coeff * (w**2).sum(axis=1) / PLATFORMS["cinego"].mass_kg
        peak_acc = max(peak_acc, float(acc.max()))
    assert 300.0 < peak_rate < 800.0
    assert 25.0 < peak_acc < 70.0


# --------------------------------------------------------------------------- flyaway


@pytest.mark.parametrize("seed", range(3))
def test_flyaway_climbs_without_large_tilt(seed: int) -> None:
    f = simulate("flyaway", "cinego", seed)
    assert f.flyaway_time_s is not None and f.flyaway_time_s > f.manoeuvre_start_s
    assert f.loc_time_s is None
    assert f.altitude_m.max() > f.params["hover_alt_m"] + 10.0
    assert _tilt_deg(f)[f.t_s > 2.5].max() < 45.0
    # the rotor speeds oscillate much more than in hover
    hover = (f.t_s > 2.5) & (f.t_s < f.manoeuvre_start_s)
    late = f.t_s > f.flyaway_time_s
    assert f.rpm_true[late].std(axis=0).mean() > 3.0 * f.rpm_true[hover].std(axis=0).mean()


# --------------------------------------------------------------------------- calibration


@pytest.mark.parametrize("platform", PLATFORM_NAMES)
def test_nominal_telemetry_matches_real_betaflight_logs(platform: str) -> None:
    """AC1 (MA 25, AC1 window 50, 500 Hz) and one-step RPM noise of nominal flights within the
    ranges measured on real Betaflight 4.5.1 logs (shared/docs/real-log-statistics.md)."""
    acs, noise = [], []
    for seed in range(6):
        f = simulate("nominal", platform, seed)
        flying = (f.t_s > 1.5) & (f.rpm.mean(axis=1) > 3000.0)
        acs.append(_ac1(f, 25)[flying])
        d = np.diff(f.rpm, axis=0)[flying[1:]]
        noise.append(d.std(axis=0).mean() / f.rpm[flying].mean())
    e = np.concatenate(acs)
    for axis in range(3):
        v = e[:, axis][np.isfinite(e[:, axis])]
        assert 0.1 <= np.median(v) <= 0.8, (axis, np.median(v))
        assert 0.77 <= np.percentile(v, 95) <= 1.0, (axis, np.percentile(v, 95))
    assert 0.005 < float(np.median(noise)) < 0.013, noise


def test_telemetry_is_quantised_like_bidirectional_dshot() -> None:
    f = simulate("nominal", "cinego", 0, duration_s=4.0)
    poles = PLATFORMS["cinego"].motor_poles
    erpm100 = f.rpm * (poles / 2.0) / 100.0
    np.testing.assert_allclose(erpm100, np.round(erpm100), atol=1e-6)
    # without jitter the telemetry is much smoother than with it
    quiet = simulate("nominal", "cinego", 0, duration_s=4.0, overrides={"esc_jitter_us": 0.0})
    assert np.diff(quiet.rpm, axis=0).std() < 0.7 * np.diff(f.rpm, axis=0).std()


# --------------------------------------------------------------------------- determinism, API


def test_same_seed_same_flight_and_labels_regenerate() -> None:
    a = simulate("yaw-loc", "datacan75", 5)
    b = simulate("yaw-loc", "datacan75", 5)
    for name in ("t_s", "rpm", "roll_deg", "pitch_deg", "yaw_deg", "armed"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    assert a.labels == b.labels
    json.dumps(a.labels)  # serialisable
    c = simulate("yaw-loc", "datacan75", 6)
    assert not np.array_equal(a.rpm[:1000], c.rpm[:1000])
    lab = a.labels
    for key in ("scenario", "platform", "seed", "rate_hz", "manoeuvre_start_s", "loc_time_s"):
        assert key in lab
    assert {"motor_tau_s", "motor_delay_s", "yaw_ramp_dps2", "gain_p"} <= set(lab["params"])


def test_rate_duration_and_dropped_samples() -> None:
    f = simulate("nominal", "cinego", 2, rate_hz=250.0, duration_s=5.0)
    assert np.allclose(np.diff(f.t_s), 0.004)
    assert f.duration_s == pytest.approx(5.0 - 0.004, abs=1e-6)
    g = simulate("nominal", "cinego", 2, duration_s=5.0, drop_prob=0.1)
    assert 0.85 * 2500 < len(g.t_s) < 0.95 * 2500
    assert np.all(np.diff(g.t_s) > 0)
    assert g.labels["params"]["drop_prob"] == 0.1


def test_bad_names_and_options_raise_config_error() -> None:
    with pytest.raises(ConfigError, match="platform"):
        simulate("yaw-loc", "nope", 0)
    with pytest.raises(ConfigError, match="scenario"):
        simulate("loop", "cinego", 0)
    with pytest.raises(ConfigError, match="rate_hz"):
        simulate("nominal", "cinego", 0, rate_hz=333.0)
    with pytest.raises(ConfigError, match="parameter"):
        simulate("nominal", "cinego", 0, overrides={"nonsense": 1})
    with pytest.raises(ConfigError):
        Platform(
            name="bad",
            mass_kg=1.0,
            diagonal_m=0.2,
            prop_diameter_m=0.1,
            inertia_kgm2=(1e-3, 1e-3, 2e-3),
            rotor_inertia_kgm2=1e-6,
            thrust_coeff=1e-9,  # cannot lift itself
            torque_coeff=1e-11,
            max_rpm=20000.0,
            idle_rpm=2000.0,
        )


def test_custom_platform_flies() -> None:
    base = PLATFORMS["cinego"]
    heavier = Platform(**{**base.__dict__, "name": "cinego-heavy", "mass_kg": 0.30})
    f = simulate("nominal", heavier, 1, duration_s=6.0)
    assert f.platform == "cinego-heavy" and f.loc_time_s is None


# --------------------------------------------------------------------------- writers


def test_csv_round_trip(tmp_path: Path) -> None:
    from cbefore.sources.csvlog import read_csv

    f = simulate("yaw-loc", "cinego", 4)
    p = write_flight(f, tmp_path / "f.csv")
    text = p.read_text().splitlines()
    assert "# layout: betaflight-quadx" in text and "# source: cbefore-sim" in text
    assert "t_s,rpm_0,rpm_1,rpm_2,rpm_3,roll_deg,pitch_deg,armed" in text
    log = read_csv(p)[0]
    np.testing.assert_allclose(log.t_s, f.t_s, atol=1e-6)
    np.testing.assert_allclose(log.rpm, f.rpm, rtol=1e-10)
    assert log.attitude is not None and log.armed is not None
    np.testing.assert_allclose(log.attitude[1], f.roll_deg, atol=1e-6)
    assert log.armed[1].all()
    side = json.loads(labels_path(p).read_text())
    assert side["seed"] == 4 and side["labels"]["loc_time_s"] == f.loc_time_s
    assert side["cbefore_version"] == cbefore.__version__


def _tlog_messages(path: Path) -> list[tuple[int, Any]]:
    """Walks [8-byte big-endian us][MAVLink 2 frame] records, decoding with the dialect."""
    from cbefore.sources.mavlink import load_dialect

    mav = load_dialect().MAVLink(None)
    data = path.read_bytes()
    out, i = [], 0
    while i < len(data):
        (ts,) = struct.unpack(">Q", data[i : i + 8])
        assert data[i + 8] == 0xFD, "not a MAVLink 2 frame"
        n = 10 + data[i + 9] + 2
        out.append((ts, mav.decode(bytearray(data[i + 8 : i + 8 + n]))))
        i += 8 + n
    return out


def test_tlog_parses_with_pymavlink(tmp_path: Path) -> None:
    f = simulate("nominal", "cinego", 3, duration_s=4.0)
    p = write_flight(f, tmp_path / "f.tlog")
    msgs = _tlog_messages(p)
    esc = [m for _, m in msgs if m.get_type() == "ESC_STATUS"]
    att = [m for _, m in msgs if m.get_type() == "ATTITUDE"]
    hb = [m for _, m in msgs if m.get_type() == "HEARTBEAT"]
    assert len(esc) == len(f.t_s) == len(att)
    assert len(hb) == math.floor(f.duration_s) + 1
    assert all(h.base_mode & 128 for h in hb)
    rpm = np.array([m.rpm for m in esc])
    np.testing.assert_array_equal(rpm, np.round(f.rpm).astype(int))
    np.testing.assert_array_equal([m.index for m in esc], 0)
    np.testing.assert_allclose([m.time_usec for m in esc], np.round(f.t_s * 1e6))
    np.testing.assert_allclose([m.roll for m in att], np.radians(f.roll_deg), atol=1e-6)
    ts = np.array([t for t, _ in msgs])
    assert np.all(np.diff(ts) >= 0)
    # deterministic bytes
    q = write_flight(f, tmp_path / "g.tlog")
    assert p.read_bytes() == q.read_bytes()


def test_tlog_reads_back_with_cbefore_reader(tmp_path: Path) -> None:
    from cbefore.sources.mavlink import read_tlog

    f = simulate("yaw-loc", "datacan75", 2)
    p = write_flight(f, tmp_path / "f.tlog")
    log = read_tlog(p)[0]
    assert log.n_samples == len(f.t_s)
    np.testing.assert_array_equal(log.rpm, np.round(f.rpm))


# --------------------------------------------------------------------------- commands


def _cli(*argv: str) -> int:
    from cbefore.commands import simulate as cmd

    parser = argparse.ArgumentParser()
    cmd.register(parser.add_subparsers())
    args = parser.parse_args(list(argv))
    code: int = args.func(args)
    return code


def test_simulate_command(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "flight.csv"
    args = ("simulate", "--scenario", "yaw-loc", "--platform", "cinego", "--seed", "7")
    assert _cli(*args, "-o", str(out)) == 0
    assert out.exists() and labels_path(out).exists()
    assert "LOC" in capsys.readouterr().out
    assert _cli(*args, "-o", str(tmp_path / "flight.bin")) == 2


def test_dataset_command(tmp_path: Path) -> None:
    out = tmp_path / "ds"
    code = _cli(
        "dataset", "-o", str(out), "--platform", "cinego", "--loc", "2", "--nominal", "1",
        "--flyaway", "1", "--seed-start", "3", "--format", "csv", "--jobs", "2", "--no-progress",
        "--duration", "6",
    )  # fmt: skip
    assert code == 0
    manifest = json.loads((out / "manifest.json").read_text())
    flights = manifest["flights"]
    assert [fl["scenario"] for fl in flights] == ["yaw-loc", "yaw-loc", "nominal", "flyaway"]
    assert [fl["seed"] for fl in flights] == [3, 4, 3, 3]
    for fl in flights:
        assert (out / fl["file"]).exists() and (out / fl["labels_file"]).exists()
    # a flight in the data set is the flight simulate() gives for its labels
    again = simulate("nominal", "cinego", 3, duration_s=6.0)
    assert flights[2]["n_samples"] == len(again.t_s)
