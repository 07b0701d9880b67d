"""The daemon says the monitor's true reason (issue 15 items 2, 3, 7; issue 16).

:class:`cbefore.daemon.DaemonCore` in-process, fed real SITL tlogs (``../shared/data/sitl``,
recorded from the real ArduCopter) and simulated flights with the input faults the live SITL
run found: a flat/quantised rpm signal (reported as a "telemetry gap" before), rpm 0 while
armed (a silent "warming up" for 73 s before), unusable rpm rows, and a LOC that lasts.
"""

from __future__ import annotations

import dataclasses
import itertools
from typing import Any

import numpy as np
import pytest

import cbefore
from cbefore.calibration import calibrate
from cbefore.daemon import DaemonConfig, Event
from cbefore.events import SCHEMA_KEYS
from cbefore.sim import simulate
from cbefore.sources import read_log
from shared_logs import SITL, need
from support.core_messages import core_with_vehicle, drive, feed_tlog, state_changes, texts

NOMINAL_1 = SITL / "ardupilot-copter-4.7dev-sitl-nominal-aggressive-1.tlog"
FF8_CRASH = SITL / "ardupilot-copter-4.7dev-sitl-ff8-crash.tlog"
MISTUNED = SITL / "ardupilot-copter-4.7dev-sitl-mistuned-crash.tlog"


@pytest.fixture(scope="module")
def sitl_profile() -> cbefore.Profile:
    """200 Hz {u_p, u_q, u_r} profile calibrated on the shared SITL nominal flight 1 (the
    docs/results/commands.txt calibration; the shared flights are PLUS frame, read here with
    the ardupilot-quadx layout as that calibration does)."""
    logs = list(read_log(need(NOMINAL_1)))
    cal = calibrate(
        logs,
        preset="cinego",
        layout="ardupilot-quadx",
        rate_hz=200.0,
        signals=["u_p", "u_q", "u_r"],
    )
    return cal.profile


def test_sitl_quantised_rpm_is_flat_signal_not_a_gap(sitl_profile: cbefore.Profile) -> None:
    """The real SITL flight (rpm in ~18 rpm steps, stream intervals <= 6 ms, no gap): the
    monitor's flat spells are logged as ``flat_signal``, never as a telemetry gap, and the
    spells shorter than ``flat_notice_s`` are not put on the GCS."""
    acts = feed_tlog(sitl_profile, need(FF8_CRASH))
    states = state_changes(acts)
    said = [t for _, _, t in texts(acts)]
    assert not [t for t in said if "gap" in t], said
    assert not [s for s in states if s[2] == "gap"], states
    flat = [s for s in states if s[2] == "flat_signal"]
    assert flat, states  # the true reason is in the event log
    assert not [t for t in said if "flat" in t], said  # each spell < 1 s: not announced
    # the crash is still warned of, before LOC is announced
    i_fc = next(i for i, t in enumerate(said) if t.startswith("cbefore: LOC in"))
    assert "cbefore: LOC now" in said[i_fc:]


def _flapping_flat(flight: Any, start: float, stop: float) -> Any:
    """``flight`` whose rpm report freezes (the ESC repeats its last values) for 0.3 s of every
    0.6 s in [start, stop): every rotor-speed difference is constant there, a flat signal."""
    phase = (flight.t_s - start) % 0.6
    frozen = (flight.t_s >= start) & (flight.t_s < stop) & (phase < 0.3)
    src = np.arange(len(flight.t_s))
    src[frozen] = 0
    return dataclasses.replace(flight, rpm=np.asarray(flight.rpm)[np.maximum.accumulate(src)])


def _flat_to_nominal(states: list[tuple[float, str, str | None]]) -> list[float]:
    return [
        b[0] for a, b in itertools.pairwise(states) if a[2] == "flat_signal" and b[1] == "nominal"
    ]


@pytest.mark.parametrize("exit_s", [0.001, 1.0])
def test_flat_signal_hold_does_not_flap(profile: cbefore.Profile, exit_s: float) -> None:
    """Flat spells every 0.6 s for 4 s: with the 1 s hold the state goes back from flat to
    nominal once, 1 s after the last spell (a forecast the monitor issues in between is shown
    at once); without it (0.001 s) the same input flaps flat/nominal every spell."""
    flight = _flapping_flat(simulate("nominal", "cinego", 0), 5.0, 9.0)
    core, msgs = core_with_vehicle(profile, DaemonConfig(flat_exit_s=exit_s))
    acts = drive(core, msgs, flight, 1.0)
    states = state_changes(acts)
    back = _flat_to_nominal(states)
    if exit_s == 1.0:
        assert len(back) == 1 and back[0] >= 1.0 + 9.0 + 1.0, states
        assert len([t for _, _, t in texts(acts) if "flat" in t]) <= 2
    else:
        assert len(back) >= 5, states


def test_rotors_stopped_while_armed_warns_and_repeats(profile: cbefore.Profile) -> None:
    """rpm 0 at full rate while armed (SITL with SIM_VIB_MOT_MAX 0): a WARNING that the vehicle
    is not monitored once it lasted ``stopped_notice_s``, repeated every ``warning_repeat_s``,
    not a silent "warming up"."""
    flight = simulate("nominal", "cinego", 1)
    zero = dataclasses.replace(flight, rpm=np.zeros_like(flight.rpm))
    cfg = DaemonConfig()
    core, msgs = core_with_vehicle(profile, cfg)
    acts = drive(core, msgs, zero, 1.0)
    states = state_changes(acts)
    assert [s for s in states if s[2] == "rotors_stopped"], states
    warn = [(t, sev, x) for t, sev, x in texts(acts) if "NOT monitored" in x]
    assert warn and warn[0][1] == 4 and warn[0][2].startswith("cbefore: rotors stopped while armed")
    first_data = 1.0 + float(flight.t_s[0])
    assert cfg.stopped_notice_s <= warn[0][0] - first_data <= cfg.stopped_notice_s + 1.5
    gaps = np.diff([t for t, _, _ in warn])
    duration = float(flight.t_s[-1])
    assert len(warn) >= 2 and (gaps >= cfg.warning_repeat_s - 0.02).all(), warn
    assert len(warn) <= duration / cfg.warning_repeat_s + 1


def test_invalid_rpm_rows_are_degraded_invalid_input(profile: cbefore.Profile) -> None:
    """Rows keep arriving but their rpm is negative (a broken ESC report) for 1 s: degraded
    with ``invalid_input`` and a WARNING that the vehicle is not monitored, not a stale
    nominal; monitoring resumes after."""
    flight = simulate("nominal", "cinego", 2)
    rpm = np.array(flight.rpm, dtype=float)
    bad = (flight.t_s >= 6.0) & (flight.t_s < 7.0)
    rpm[bad] = -1.0
    broken = dataclasses.replace(flight, rpm=rpm)
    core, msgs = core_with_vehicle(profile)
    acts = drive(core, msgs, broken, 1.0)
    states = state_changes(acts)
    inv = [s for s in states if s[2] == "invalid_input"]
    assert inv and inv[0][1] == "degraded" and 1.0 + 6.0 < inv[0][0] < 1.0 + 6.2, states
    assert any("unusable" in x and sev == 4 for _, sev, x in texts(acts))
    later = [s[1] for s in states if s[0] > inv[0][0]]
    assert "nominal" in later, states


def test_lasting_loc_is_repeated_at_a_bounded_rate(sitl_profile: cbefore.Profile) -> None:
    """The real SITL mistuned flight stays in LOC for more than 10 s: the LOC STATUSTEXT is
    repeated every ``warning_repeat_s`` while it lasts (one at its start only, before), each
    repeat in the event log."""
    cfg = DaemonConfig()
    acts = feed_tlog(sitl_profile, need(MISTUNED), cfg)
    loc = [(t, x) for t, sev, x in texts(acts) if sev == 2]
    assert loc[0][1] == "cbefore: LOC now" and len(loc) >= 3, loc
    assert loc[1][1] == "cbefore: LOC for 5s"
    assert (np.diff([t for t, _ in loc]) >= cfg.warning_repeat_s - 0.02).all(), loc
    reps = [a.record for _, a in acts if isinstance(a, Event) and a.record["event"] == "repeat"]
    assert len(reps) == len(loc) - 1 and all(r["state"] == "loc" for r in reps)


def test_state_lines_use_the_shared_event_schema(profile: cbefore.Profile) -> None:
    """The daemon's state lines are :class:`cbefore.events.StateEventBuilder` records (replay's
    schema) with the core's reason names and codes, plus the daemon's clocks."""
    core, msgs = core_with_vehicle(profile)
    acts = drive(core, msgs, simulate("yaw-loc", "cinego", 0), 1.0)
    recs = [a.record for _, a in acts if isinstance(a, Event) and a.record["event"] == "state"]
    assert recs
    for r in recs:
        assert tuple(r)[: len(SCHEMA_KEYS)] == SCHEMA_KEYS, r
        if r["state"] in cbefore.STATE_CODES:
            assert r["state_code"] == cbefore.STATE_CODES[r["state"]]
            assert r["reason_code"] == cbefore.REASON_CODES[r["reason"]], r
        assert {"mono", "recv_mono", "esc_time_us", "alert", "severity"} <= set(r)
    fc = next(r for r in recs if r["state"] == "forecast")
    assert fc["reason"] == "none" and set(fc["window_probability"]) == {
        str(w) for w in profile.detector_windows
    }
