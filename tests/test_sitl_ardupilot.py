"""The real daemon against the real ArduCopter SITL (``../shared/sitl``), flown with pymavlink.

The vehicle is SITL's ``--model quad``: ArduPilot's Quad-Plus (FRAME_TYPE 0), monitored with the
``ardupilot-quadplus`` layout and a profile calibrated on the shared SITL nominal tlog (a
different flight from any flown here). Every flight runs at ``--speedup`` and every flight-time
check is on the autopilot's clock (ATTITUDE ``time_boot_ms``). References: loss of control is
|roll| or |pitch| > 90 deg in ATTITUDE (paper eq. 1), the daemon's warnings are its
STATUSTEXT as ArduPilot forwards it to the ground station, and its event log.

Flights (module fixtures, one autopilot each, torn down even when a test fails):
* nominal: take-off, hover, position steps, landing; no warning, no false gap;
* ffhigh: the same start, then rate feed-forward 8 (``fly.py``'s reliable crash): a warning
  before LOC;
* restart: the autopilot killed and started again under the running daemon;
* zero rpm: ``SIM_VIB_MOT_MAX`` 0, so ESC telemetry streams rpm 0 while armed and flying.
"""

from __future__ import annotations

import math
import signal
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import cbefore
from cbefore.sources import read_log
from support import sitl
from support.harness import Daemon, read_event_log, wait_for

SPEEDUP = 4.0
ALT = 10.0
WARNING = 4  # MAV_SEVERITY_WARNING: the daemon's forecast; CRITICAL (2) is its LOC

pytestmark = pytest.mark.skipif(
    not sitl.ardupilot_binary().is_file(), reason=f"no ArduCopter SITL at {sitl.SITL_DIR}"
)


@pytest.fixture(scope="module")
def profile_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The 200 Hz {u_p, u_q} profile of the shared nominal SITL tlog, Quad-Plus layout."""
    return sitl.ardupilot_profile(tmp_path_factory.mktemp("sitl_profile") / "sitl_quadplus.json")


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("sitl_ardupilot")


def _daemon(tmp: Path, s: sitl.Sitl, profile: Path) -> Daemon:
    d = Daemon(tmp, s.daemon_url, "--profile", str(profile))
    d.wait_ready(30.0)
    return d


@pytest.fixture(scope="module")
def nominal(run_dir: Path, profile_file: Path) -> Iterator[sitl.Flight]:
    with sitl.ardupilot(run_dir / "nominal", speedup=SPEEDUP) as s:
        d = _daemon(run_dir, s, profile_file)
        try:
            marks = sitl.fly_ardupilot(s.gcs, "none", ALT)
            flight = sitl.finish_flight(d, s, marks)
        finally:
            d.stop(signal.SIGKILL)
    yield flight


@pytest.fixture(scope="module")
def ffhigh(run_dir: Path, profile_file: Path) -> Iterator[sitl.Flight]:
    with sitl.ardupilot(run_dir / "ffhigh", speedup=SPEEDUP) as s:
        d = _daemon(run_dir, s, profile_file)
        try:
            marks = sitl.fly_ardupilot(s.gcs, "ffhigh", ALT)
            flight = sitl.finish_flight(d, s, marks)
        finally:
            d.stop(signal.SIGKILL)
    yield flight


# --- nominal flight ----------------------------------------------------------------------------


def test_nominal_flight_reaches_nominal_without_warning(nominal: sitl.Flight) -> None:
    m = nominal.marks
    assert nominal.gcs.loc_time() is None and nominal.gcs.max_tilt_deg() < 45.0
    states = [e["state"] for e in nominal.states()]
    assert "nominal" in states, states
    # no forecast or LOC at any time: take-off, hover, position steps, landing
    bad = [e for e in nominal.states() if e["state"] in ("forecast", "loc")]
    assert not bad, [(e["t"], e["state"], e.get("dt_loc")) for e in bad]
    # A too-slow notice states the rate SITL delivered: at --speedup 4 on a loaded 2-core
    # machine it can dip (128 Hz once, at the stream's start, in a full-suite run). It is not a
    # false LOC or gap alarm; every other WARNING is.
    warnings = [w for w in nominal.daemon_texts(WARNING) if "Hz needed" not in w[2]]
    assert not warnings, warnings
    # the landing ended disarmed and the daemon followed it
    assert states[-1] == "inactive", states[-6:]
    assert m["landed"] > m["moved"] > m["airborne"]


def test_nominal_flight_has_no_gap(nominal: sitl.Flight) -> None:
    # the link was loopback and never interrupted: the daemon saw no gap and no link loss
    counters = nominal.events[-1]["counters"]
    assert counters["gaps_by_timer"] == 0 and counters["link_losses"] == 0, counters
    assert counters["vectors"] == counters["esc_messages"] > 0, counters
    assert not [e for e in nominal.events if e["event"] == "link" and not e["up"]]


def test_nominal_flight_degraded_states_name_their_true_reason(nominal: sitl.Flight) -> None:
    degraded = [e for e in nominal.states() if e["state"] == "degraded"]
    named = [e["reason"] for e in degraded]
    assert all(r is not None and r not in ("gap", "link_lost") for r in named), named
    assert not [x for x in nominal.gcs.forwarded_texts if "gap" in x[2]]


def test_quadplus_layout_reads_roll_and_pitch_of_sitl(nominal: sitl.Flight) -> None:
    # Independent check of the layout on the real autopilot: the rolling difference of
    # ardupilot-quadplus follows the roll acceleration the controller commands (it is the
    # controller's own output), much better than the Quad-X formula on the same speeds.
    rows = [(tb, rpm) for tb, rpm in nominal.gcs.esc_rpm if tb is not None and max(rpm) > 0]
    t = np.array([r[0] for r in rows])
    rpm = np.array([r[1][:4] for r in rows])
    att_t = np.array([a.tb for a in nominal.gcs.attitude])
    roll = np.unwrap(np.radians([a.roll_deg for a in nominal.gcs.attitude]))
    pitch = np.unwrap(np.radians([a.pitch_deg for a in nominal.gcs.attitude]))
    keep = np.r_[True, np.diff(att_t) > 0]
    att_t, roll, pitch = att_t[keep], roll[keep], pitch[keep]
    air = (t > nominal.marks["airborne"]) & (t < nominal.marks["moved"])

    def corr(layout: str, axis: int, angle: np.ndarray) -> float:
        u = cbefore.rotor_speed_differences(rpm[air], layout)[:, axis]
        acc = np.gradient(np.gradient(angle, att_t), att_t)
        a = np.interp(t[air], att_t, acc)
        k = 20  # 0.1 s moving average on both
        box = np.ones(k) / k
        return float(np.corrcoef(np.convolve(u, box, "valid"), np.convolve(a, box, "valid"))[0, 1])

    plus_p, plus_q = corr("ardupilot-quadplus", 0, roll), corr("ardupilot-quadplus", 1, pitch)
    x_p = corr("ardupilot-quadx", 0, roll)
    assert plus_p > 0.3 and plus_q > 0.3, (plus_p, plus_q)
    assert plus_p > x_p + 0.1, (plus_p, x_p)


def test_dataflash_bin_of_the_flight_reads(nominal: sitl.Flight) -> None:
    bins = nominal.logs(".bin")
    assert bins, f"no DataFlash log under {nominal.folder}"
    logs = read_log(bins[-1])
    assert len(logs) == 1
    log = logs[0]
    assert log.format == "dataflash" and log.rpm.shape[1] == 4
    assert log.attitude is not None and log.armed is not None
    armed_t, armed = log.armed
    assert armed.any() and not armed[-1], "armed once, disarmed after the landing"
    # rotor speed while armed and flying: SIM_VIB_MOT_MAX 250 x motor command x 60
    flying = log.rpm[(log.rpm > 0).all(axis=1)]
    assert flying.shape[0] > 100 and 3000 < np.median(flying) < 15000, np.median(flying)
    # the log's attitude is the one the ground station heard in ATTITUDE (both on the
    # autopilot's boot clock): compare at the ground station's samples while airborne
    att_t, roll, pitch = log.attitude
    gcs = [
        a for a in nominal.gcs.attitude if nominal.marks["airborne"] < a.tb < nominal.marks["moved"]
    ]
    g_t = np.array([a.tb for a in gcs])
    for logged, heard in ((roll, [a.roll_deg for a in gcs]), (pitch, [a.pitch_deg for a in gcs])):
        diff = np.abs(np.interp(g_t, att_t, logged) - np.array(heard))
        assert np.median(diff) < 0.5 and np.percentile(diff, 95) < 3.0, np.percentile(
            diff, [50, 95]
        )
    # armed from before take-off to after the touchdown, on the same clock
    t_arm = armed_t[armed][0]
    t_disarm = armed_t[~armed & (armed_t > t_arm)][0]
    # (``landed`` is when the ground station's 1 Hz HEARTBEAT first said disarmed)
    assert t_arm < nominal.marks["airborne"]
    assert nominal.marks["landed"] - 2.0 < t_disarm <= nominal.marks["landed"], (
        t_disarm,
        nominal.marks,
    )


# --- crash recipe ------------------------------------------------------------------------------


def test_ffhigh_warns_before_loc(ffhigh: sitl.Flight) -> None:
    change = ffhigh.marks["change"]
    loc = ffhigh.gcs.loc_time(change)
    assert loc is not None, f"ffhigh did not crash (max tilt {ffhigh.gcs.max_tilt_deg(change)})"
    # nothing before the change (take-off, hover, steps)
    # (a too-slow notice states the rate SITL delivered, see the nominal test; not a false alarm)
    early = [
        x
        for x in ffhigh.daemon_texts(WARNING)
        if x[0] is not None and x[0] < change and "Hz needed" not in x[2]
    ]
    assert not early, early
    forecasts = [e for e in ffhigh.states() if e["state"] in ("forecast", "loc")]
    assert forecasts and forecasts[0]["t"] is not None
    first_t = forecasts[0]["t"]
    assert change <= first_t < loc, (change, first_t, loc)
    # and the ground station heard it (forwarded STATUSTEXT) before LOC, on the sender clock
    heard = [x for x in ffhigh.daemon_texts(WARNING) if x[0] is not None and x[0] >= change]
    assert heard and heard[0][0] < loc, (heard[:3], loc)
    print(f"ffhigh: change {change:.3f} first warning {first_t:.3f} (heard {heard[0][0]:.3f}) "
          f"LOC {loc:.3f}: lead {loc - first_t:.3f} s")  # fmt: skip


# --- autopilot restart -------------------------------------------------------------------------


def test_reconnects_and_monitors_after_autopilot_restart(run_dir: Path, profile_file: Path) -> None:
    with sitl.ardupilot(run_dir / "restart", speedup=SPEEDUP) as s:
        d = _daemon(run_dir, s, profile_file)
        try:

            def acks() -> list[dict[str, Any]]:
                return [e for e in d.events() if e["event"] == "ack" and e["result"] == 0]

            wait_for(lambda: len(acks()) >= 1, 30.0, "the ESC stream request acknowledged")
            s.restart()  # kill -9 of the whole SITL, started again on the same ports
            wait_for(
                lambda: [e for e in d.events() if e["event"] == "link" and e["up"]][1:],
                60.0,
                "the daemon's link to come back",
            )
            n_before = len(acks())
            sitl.ardupilot_takeoff(s.gcs, ALT)
            s.gcs.fly_for(6.0)
            assert len(acks()) >= n_before
        finally:
            d.stop(signal.SIGTERM)
    events = read_event_log(d)
    links = [e for e in events if e["event"] == "link"]
    assert [e["up"] for e in links][:3] == [True, False, True], links
    up_again = links[2]["mono"]
    # asked again for ESC telemetry after the restart, and monitored the new flight
    assert [e for e in events if e["event"] == "ack" and e["mono"] > up_again]
    after = [e["state"] for e in events if e["event"] == "state" and e["mono"] > up_again]
    assert "nominal" in after, after
    assert "forecast" not in after and "loc" not in after, after


# --- rotor speed 0 while armed -----------------------------------------------------------------


@pytest.fixture(scope="module")
def zero_rpm(run_dir: Path, profile_file: Path) -> Iterator[sitl.Flight]:
    with sitl.ardupilot(run_dir / "zero_rpm", speedup=SPEEDUP, vib_mot_max=0.0) as s:
        d = _daemon(run_dir, s, profile_file)
        try:
            marks: dict[str, float] = {}
            sitl.ardupilot_takeoff(s.gcs, ALT)
            marks["airborne"] = s.gcs.tb or math.nan
            s.gcs.fly_for(12.0)
            marks["end"] = s.gcs.tb or math.nan
            flight = sitl.finish_flight(d, s, marks)
        finally:
            d.stop(signal.SIGKILL)
    yield flight


def test_zero_rpm_stream_arrives_while_flying(zero_rpm: sitl.Flight) -> None:
    # the scenario: a 200 Hz ESC stream whose rpm are all 0 while the copter flies
    m = zero_rpm.marks
    rows = [rpm for tb, rpm in zero_rpm.gcs.esc_rpm if tb is not None and m["airborne"] < tb]
    assert len(rows) > 150 * (m["end"] - m["airborne"]), len(rows)
    assert all(r == 0 for rpm in rows for r in rpm)
    counters = zero_rpm.events[-1]["counters"]
    assert counters["esc_messages"] > 150 * (m["end"] - m["airborne"]), counters
    assert not [e for e in zero_rpm.states() if e["state"] in ("forecast", "loc", "nominal")]


def test_zero_rpm_daemon_says_not_monitored(zero_rpm: sitl.Flight) -> None:
    reasons = [e["reason"] for e in zero_rpm.states()]
    assert "rotors_stopped" in reasons, reasons
    said = [x for x in zero_rpm.gcs.forwarded_texts if "not monitored" in x[2].lower()]
    assert said and said[0][0] is not None and said[0][0] < zero_rpm.marks["end"], said
