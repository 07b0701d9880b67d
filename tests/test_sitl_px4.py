"""The real daemon against the real PX4 SITL (``../shared/px4-sitl``, SIH quadrotor).

PX4 sends rotor speed in ESC_STATUS (#291, cbefore's dialect), asked for at 100 Hz by the daemon
(``--preset cinego --layout px4-quadx --rate 100``) on PX4's onboard link (UDP 14540); the
ground station is on the GCS link (UDP 14550). PX4 runs at ``PX4_SIM_SPEED_FACTOR`` and every
flight-time check is on PX4's clock (ATTITUDE ``time_boot_ms``, ESC_STATUS ``time_usec``).

The ``.ulg`` logs esc_status every 12 ms (83 Hz), while the onboard link delivers ESC_STATUS at
the requested 100 Hz; the README's "100 Hz" is the link rate.

Flights (module fixtures, torn down even when a test fails):
* nominal: PX4 take-off (MAV_CMD_NAV_TAKEOFF, arm), hover, MAV_CMD_NAV_LAND until PX4 disarms;
* negative roll-rate P: ``MC_ROLLRATE_P`` -0.3 in the hover (PX4 SITL README: flips and
  crashes). A sign flip diverges at once, with no slowing down for an early-warning signal to
  see; the test records what the daemon did and checks the crash and the log, not a lead time.
The flight's ``.ulg`` is reader input: rotor speed, attitude and arming.
"""

from __future__ import annotations

import math
import signal
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from cbefore.sources import read_log
from support import sitl
from support.harness import Daemon

SPEED = 4.0  # PX4_SIM_SPEED_FACTOR
ESC_HZ = 100.0

pytestmark = pytest.mark.skipif(
    not sitl.px4_run_script().is_file(), reason=f"no PX4 SITL at {sitl.PX4_DIR}"
)


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("sitl_px4")


def _fly(run: Path, name: str, recipe: str) -> sitl.Flight:
    with sitl.px4(run / name, speed_factor=SPEED) as s:
        d = Daemon(
            run, s.daemon_url, "--preset", "cinego", "--layout", "px4-quadx",
            "--rate", f"{ESC_HZ:g}",
        )  # fmt: skip
        try:
            d.wait_ready(30.0)
            marks = sitl.fly_px4(s.gcs, recipe)
            flight = sitl.finish_flight(d, s, marks)
        finally:
            d.stop(signal.SIGKILL)
    return flight


@pytest.fixture(scope="module")
def nominal(run_dir: Path) -> Iterator[sitl.Flight]:
    yield _fly(run_dir, "nominal", "none")


@pytest.fixture(scope="module")
def roll_p_negative(run_dir: Path) -> Iterator[sitl.Flight]:
    yield _fly(run_dir, "roll_p_negative", "roll_p_negative")


def test_px4_esc_status_at_100hz(nominal: sitl.Flight) -> None:
    vehicle = [e for e in nominal.events if e["event"] == "vehicle"]
    assert vehicle and vehicle[0]["autopilot"] == "px4", vehicle
    assert vehicle[0]["esc_messages"] == ["ESC_STATUS"], vehicle
    acks = [e for e in nominal.events if e["event"] == "ack"]
    assert any(e["message"] == "ESC_STATUS" and e["result"] == 0 for e in acks), acks
    # the daemon's ESC_STATUS rate over 1 s on PX4's clock (time_usec), none lost or repeated
    summary = nominal.events[-1]
    assert abs(summary["measured_rate_hz"] - ESC_HZ) < 0.05 * ESC_HZ, summary
    stream = summary["stream"]
    assert stream["accepted"] > 10 * ESC_HZ and stream["gaps"] == stream["duplicates"] == 0, stream
    # the ground station decodes ESC_STATUS too: four hover speeds near 8400 rpm
    m = nominal.marks
    hover = [
        rpm[:4] for t, rpm in nominal.gcs.esc_rpm if m["airborne"] + 3 < (t or 0) < m["hovered"]
    ]
    assert hover and 7500 < float(np.median(hover)) < 9500, np.median(hover)


def test_px4_nominal_flight_without_warning(nominal: sitl.Flight) -> None:
    m = nominal.marks
    assert nominal.gcs.loc_time() is None and nominal.gcs.max_tilt_deg() < 30.0
    assert any("Disarmed by landing" in text for _, _, text in nominal.gcs.texts)
    states = [e["state"] for e in nominal.states()]
    assert "nominal" in states, states
    assert not nominal.warnings_before(math.inf), nominal.warnings_before(math.inf)
    counters = nominal.events[-1]["counters"]
    assert counters["gaps_by_timer"] == 0 and counters["link_losses"] == 0, counters
    # no degraded state claims a gap or a lost link (in 1 of 3 nominal runs of
    # benches/sitl_live.py a short too_slow or an unnamed degraded state came up: the rate on
    # PX4's clock dipped under load at speed factor 4, and issue 15 item 2; both are reported)
    degraded = [e for e in nominal.states() if e["state"] == "degraded"]
    assert not [e for e in degraded if e["reason"] in ("gap", "link_lost")], degraded
    # after PX4 disarmed on the ground the daemon stops monitoring
    assert states[-1] == "inactive", states
    assert m["landed"] > m["hovered"] > m["airborne"]


def test_px4_ulog_of_the_flight_reads(nominal: sitl.Flight) -> None:
    ulgs = nominal.logs(".ulg")
    assert ulgs, f"no .ulg under {nominal.folder}"
    logs = read_log(ulgs[-1])
    assert len(logs) == 1
    log = logs[0]
    assert log.format == "ulog" and log.rpm.shape[1] == 4
    # esc_status as logged: every 12 ms (83 Hz; measured here at speed factors 1 and 4), not
    # the 100 Hz of the PX4 SITL README; the onboard link still sends ESC_STATUS at 100 Hz
    dt = np.diff(log.t_s)
    assert abs(np.median(dt) - 0.012) < 0.001, np.median(dt)
    assert log.armed is not None and log.attitude is not None
    # the reader's clock is PX4's boot clock less the log's start (meta time_origin_us)
    boot = log.meta["time_origin_us"] * 1e-6
    armed_t, armed = log.armed
    armed_t = armed_t + boot
    t_arm = armed_t[armed][0]
    t_disarm = armed_t[~armed & (armed_t > t_arm)][0]
    m = nominal.marks
    assert t_arm < m["airborne"] and m["hovered"] < t_disarm <= m["landed"] + 0.1
    # the logged attitude is what the ground station heard (same boot clock)
    att_t, roll, pitch = log.attitude
    att_t = att_t + boot
    gcs = [a for a in nominal.gcs.attitude if m["airborne"] < a.tb < m["hovered"]]
    g_t = np.array([a.tb for a in gcs])
    for logged, heard in ((roll, [a.roll_deg for a in gcs]), (pitch, [a.pitch_deg for a in gcs])):
        diff = np.abs(np.interp(g_t, att_t, logged) - np.array(heard))
        assert np.median(diff) < 0.5 and np.percentile(diff, 95) < 3.0, np.percentile(
            diff, [50, 95]
        )
    # rotor speed in hover: SIH_ESC_RPM_MAX 12000 x sqrt(command), ~8400 rpm
    hover = log.rpm[(log.t_s + boot > m["airborne"] + 3) & (log.t_s + boot < m["hovered"])]
    assert 7500 < float(np.median(hover)) < 9500


def test_px4_negative_roll_rate_p_crashes_sih(roll_p_negative: sitl.Flight) -> None:
    f = roll_p_negative
    m = f.marks
    loc = f.gcs.loc_time(m["hovered"])
    assert loc is not None, f"no LOC after MC_ROLLRATE_P -0.3 (max tilt {f.gcs.max_tilt_deg()})"
    assert loc - m["hovered"] < 3.0, (loc, m)
    # no warning before the change (take-off, hover); what came after is reported, not assumed
    assert not f.warnings_before(m["hovered"]), f.warnings_before(m["hovered"])
    after = [
        (e["t"], e["state"]) for e in f.states() if e["t"] is not None and e["t"] >= m["hovered"]
    ]
    print(
        f"PX4 MC_ROLLRATE_P -0.3: LOC {loc - m['hovered']:.3f} s after the change; daemon {after}"
    )
