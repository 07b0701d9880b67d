"""Calibration and flight labels: references equal the E_k an independent computation gives,
LOC references come from the span before the label, errors are typed, the CLI round-trips."""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import scipy.signal

import cbefore
from cbefore.calibration import calibrate, ews_trace
from cbefore.errors import (
    ConfigError,
    LogReadError,
    ReferencesOverlapError,
    TelemetryTooSlowError,
)
from cbefore.labels import labels_for, sidecar_path
from cbefore.profiles import load_profile
from cbefore.sim import simulate
from cbefore.sim.writers import write_flight
from cbefore.sources import read_log
from cbefore.sources.csvlog import write_csv
from shared_logs import REAL, read_shared

SHARED = Path(__file__).resolve().parents[1].parent / "shared" / "data"
LAYOUT = "betaflight-quadx"


@pytest.fixture(scope="module")
def flights():
    nominal = [simulate("nominal", "cinego", s) for s in (11, 12)]
    loc = [simulate("yaw-loc", "cinego", s) for s in (11, 12)]
    return nominal, loc


def test_nominal_reference_is_every_active_ews_value(flights):
    nominal, _ = flights
    cal = calibrate([f.to_log() for f in nominal], preset="cinego", layout=LAYOUT, max_atoms=0)
    # Independent: the building-block EWS (tested against pandas) on the samples after the
    # activity gate's 1 s settle (500 samples at 500 Hz; windows restart at activation).
    want = {k: [] for k in range(3)}
    for f in nominal:
        e = cbefore.ews(f.rpm[500:], layout=LAYOUT, detrend_window=25, ac1_window=50)
        for k in range(3):
            want[k].append(e[np.isfinite(e[:, k]), k])
    for k, (_, nom) in enumerate(cal.profile.references):
        got = np.sort(np.asarray(nom.atoms))
        exp = np.sort(np.concatenate(want[k]))
        assert got.shape == exp.shape
        np.testing.assert_allclose(got, exp, atol=1e-9)
    # Assumed LOC distribution without LOC flights (paper's U[0.9, 1]).
    for loc_ref, _ in cal.profile.references:
        assert loc_ref.kind == "uniform" and loc_ref.quantile(0.0) == 0.9
    rep = cal.report()
    assert "assumed U[0.9, 1.0]" in rep and "u_r/ma25/ac50" in rep
    s = cal.summaries[0]
    assert s.nominal_q25 <= s.nominal_median <= s.nominal_q75 <= s.nominal_p95


def test_loc_reference_is_the_span_before_the_label(flights):
    nominal, loc = flights
    cal = calibrate(
        [f.to_log() for f in nominal],
        [f.to_log() for f in loc],
        preset="cinego",
        layout=LAYOUT,
        signals=["u_p", "u_q"],
        max_atoms=0,
    )
    assert cal.profile.signals == ["u_p/ma25/ac50", "u_q/ma25/ac50"]
    span = 750 / 500.0
    for k in range(2):
        parts = []
        for f in loc:
            tr = ews_trace(f.to_log(), cal.profile)
            sel = tr.active & (tr.t_s <= f.loc_time_s) & (tr.t_s > f.loc_time_s - span)
            v = tr.ews[sel, k]
            parts.append(v[np.isfinite(v)])
        want = np.sort(np.concatenate(parts))
        got = np.sort(np.asarray(cal.profile.references[k][0].atoms))
        np.testing.assert_array_equal(got, want)
        # critical slowing down: AC1 just before LOC is far above the nominal median
        assert np.median(got) > 0.9 > cal.summaries[k].nominal_median


def test_calibration_errors_are_typed(flights):
    nominal, _ = flights
    with pytest.raises(ConfigError):
        calibrate([], preset="cinego", layout=LAYOUT)
    with pytest.raises(LogReadError):  # a LOC flight without any LOC label
        calibrate([nominal[0].to_log()], [nominal[1].to_log()], preset="cinego", layout=LAYOUT)
    with pytest.raises(ConfigError):
        calibrate([nominal[0].to_log()], preset="cinego", layout=LAYOUT, signals=["u_x"])


@pytest.mark.skipif(not (SHARED / "real").is_dir(), reason="shared real logs not present")
def test_too_slow_telemetry_is_refused():
    log = read_log(SHARED / "real" / "px4-sitl-hexa-sample_px4_events.ulg")[0]
    with pytest.raises(TelemetryTooSlowError, match="rate_hz=4 "):
        calibrate([log], preset="cinego", layout="px4-hexax")


SITL_200HZ = SHARED / "sitl" / "ardupilot-copter-4.7dev-sitl-nominal-aggressive-1.tlog"


@pytest.mark.skipif(not SITL_200HZ.is_file(), reason="shared SITL logs not present")
def test_calibrate_cli_names_its_own_rate_option(tmp_path):
    """200 Hz ArduPilot telemetry with the 500 Hz preset: refused (exit 4) with calibrate's
    own ``--rate`` as the remedy; with it, the profile is written."""
    base = [sys.executable, "-m", "cbefore", "calibrate", str(SITL_200HZ), "--preset", "cinego"]
    base += ["--layout", "ardupilot-quadplus", "-o", str(tmp_path / "p.json")]
    r = subprocess.run(base, capture_output=True, text=True, timeout=300)
    assert r.returncode == 4, r.stderr
    assert "too slow" in r.stderr and "`--rate 200` calibrates" in r.stderr
    assert "Traceback" not in r.stderr and r.stderr.count("\n") == 1
    r = subprocess.run([*base, "--rate", "200"], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert load_profile(tmp_path / "p.json").sample_rate_hz == 200.0


def test_labels_from_sidecar_and_attitude(tmp_path, flights):
    _, loc = flights
    f = loc[0]
    path = write_flight(f, tmp_path / "f.csv")
    assert sidecar_path(path).exists()
    lab = labels_for(read_log(path)[0])
    assert lab.source == "sidecar" and lab.loc_time_s == f.loc_time_s
    assert lab.manoeuvre_start_s == f.manoeuvre_start_s and lab.scenario == "yaw-loc"
    sidecar_path(path).unlink()
    lab = labels_for(read_log(path)[0])
    # CSV keeps roll/pitch, so eq. 1 gives the same first sample beyond 90 deg
    assert lab.source == "attitude" and lab.loc_time_s == pytest.approx(f.loc_time_s, abs=1e-6)
    sidecar_path(path).write_text("{not json")
    with pytest.raises(LogReadError):
        labels_for(read_log(path)[0])
    sidecar_path(path).write_text(json.dumps({"labels": {"loc_time_s": "soon"}}))
    with pytest.raises(LogReadError):
        labels_for(read_log(path)[0])


def test_calibrate_cli_writes_a_profile_replay_accepts(tmp_path, flights):
    nominal, loc = flights
    nom_paths = [str(write_flight(f, tmp_path / f"n{i}.csv")) for i, f in enumerate(nominal)]
    loc_paths = [str(write_flight(f, tmp_path / f"l{i}.csv")) for i, f in enumerate(loc)]
    out = tmp_path / "profile.json"
    cmd = [sys.executable, "-m", "cbefore", "calibrate", *nom_paths, "--loc", *loc_paths]
    cmd += ["--preset", "cinego", "--layout", LAYOUT, "--signals", "u_p,u_q", "-o", str(out)]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert "data-driven" in r.stdout and "u_q/ma25/ac50" in r.stdout
    p = load_profile(out)
    assert p.signals == ["u_p/ma25/ac50", "u_q/ma25/ac50"]
    assert "2 nominal flight(s)" in p.provenance and "2 LOC flight(s)" in p.provenance
    assert all(name in p.provenance for name in ("n0.csv", "n1.csv", "l0.csv", "l1.csv"))
    r = subprocess.run(
        [sys.executable, "-m", "cbefore", "replay", loc_paths[0], "--profile", str(out),
         "--layout", LAYOUT, "--json"],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    json.loads(r.stdout)
    # unreadable input: exit 3 and a one-line error, no traceback
    bad = tmp_path / "bad.csv"
    bad.write_bytes(b"\x00\xff garbage")
    r = subprocess.run(
        [sys.executable, "-m", "cbefore", "calibrate", str(bad), "--preset", "cinego",
         "--layout", LAYOUT, "-o", str(tmp_path / "x.json")],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert r.returncode == 3 and "Traceback" not in r.stderr and "bad.csv" in r.stderr


# ----------------------------------------------------------------------------- refusal


@pytest.fixture(scope="module")
def real_and_filtered():
    """A real nominal Betaflight flight (1017 Hz ESC rpm) and the same rotor speeds low-pass
    filtered by scipy (4th-order Butterworth at 40 Hz, zero phase): telemetry that cannot
    carry critical slowing down at a lag of one 500 Hz sample."""
    log = read_shared(REAL / "betaflight-4.5.1-btfl_003.bbl")[0]
    fs = 1.0 / float(np.median(np.diff(log.t_s)))
    sos = scipy.signal.butter(4, 40.0, fs=fs, output="sos")
    filtered = dataclasses.replace(log, rpm=scipy.signal.sosfiltfilt(sos, log.rpm, axis=0))
    return log, filtered


def test_low_pass_filtered_rpm_is_refused_with_the_measured_reason(real_and_filtered):
    raw, filtered = real_and_filtered
    kw = dict(preset="cinego", layout=LAYOUT, max_atoms=0)
    ok = calibrate([raw], **kw)  # the real flight itself passes with AC1
    assert all(s.nominal_in_loc <= cbefore.MAX_NOMINAL_IN_LOC for s in ok.summaries)
    with pytest.raises(ReferencesOverlapError) as e:
        calibrate([filtered], **kw)
    err = e.value
    assert isinstance(err, ConfigError) and err.limit == cbefore.MAX_NOMINAL_IN_LOC
    assert err.signal == "u_p/ma25/ac50" and err.nominal_in_loc > 0.9
    assert "indicator='ar2'" in str(err) and "u_p/ma25/ac50" in str(err)
    # The measured fraction is the nominal E_k at or above the assumed LOC reference's lower
    # quartile (0.925 of U[0.9, 1]), counted here with numpy on the same E_k values.
    same = calibrate([filtered], **kw, refuse_overlap=False)
    atoms = np.asarray(same.profile.references[0][1].atoms)
    assert err.nominal_in_loc == pytest.approx(np.mean(atoms >= 0.925), abs=1e-12)
    assert same.summaries[0].nominal_median > 0.95  # the "median 0.97" case
    assert "refused above 50%" in same.report()
    # The way out the error names: an AR(2) modulus at a 10 ms lag sees through the filter.
    ar2 = calibrate([filtered], **kw, indicator="ar2")
    assert all(s.nominal_in_loc <= cbefore.MAX_NOMINAL_IN_LOC for s in ar2.summaries)
    assert [i["kind"] for i in ar2.profile.indicators] == ["ar2_modulus"] * 3
    assert "assumed U[0.9391, 1.0]" in ar2.report()
    # So does the same fit read as a damping ratio, against the rate-free U[0.9, 1].
    ar2d = calibrate([filtered], **kw, indicator="ar2d")
    assert all(s.nominal_in_loc <= cbefore.MAX_NOMINAL_IN_LOC for s in ar2d.summaries)
    assert [i["kind"] for i in ar2d.profile.indicators] == ["ar2_damping"] * 3
    assert "assumed U[0.9, 1.0]" in ar2d.report()


def test_calibrate_cli_refuses_with_exit_5_and_its_own_options(tmp_path, real_and_filtered):
    _, filtered = real_and_filtered
    path = tmp_path / "filtered.csv"
    write_csv(path, filtered.t_s, filtered.rpm)
    out = tmp_path / "p.json"
    base = [sys.executable, "-m", "cbefore", "calibrate", str(path), "--preset", "cinego"]
    base += ["--layout", LAYOUT, "-o", str(out)]
    r = subprocess.run(base, capture_output=True, text=True, timeout=300)
    assert r.returncode == 5, r.stderr
    assert (
        "overlap" in r.stderr and "--indicator ar2" in r.stderr and "--detrend-window" in r.stderr
    )
    assert "Traceback" not in r.stderr and r.stderr.count("\n") == 1 and not out.exists()
    r = subprocess.run(
        [*base, "--indicator", "ar2", "--ar2-window-s", "1.0", "--ar2-lag-s", "0.01"],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    p = load_profile(out)
    assert p.signals == ["u_p/ma25/ar500l5", "u_q/ma25/ar500l5", "u_r/ma25/ar500l5"]
    assert "in LOC" in r.stdout
    r = subprocess.run([*base, "--allow-overlap"], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert load_profile(out).signals[0] == "u_p/ma25/ac50"
