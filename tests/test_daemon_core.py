"""Tests of the daemon's decisions in-process, with time passed in (no sockets, no clock).

Each piece of :mod:`cbefore.daemon` alone, then :class:`cbefore.daemon.DaemonCore` fed real
pymavlink messages (:mod:`support.core_messages`) of simulated flights on a simulated local
clock. The profile is :func:`support.flights.calibrated_profile` (the ``profile`` fixture).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

import cbefore
from cbefore.daemon import (
    DaemonConfig,
    DaemonCore,
    Event,
    Heartbeat,
    NamedValue,
    Notice,
    SenderTimer,
    SetMessageInterval,
    StatusText,
    StatusTextLimiter,
    StreamRequester,
    Vehicle,
    classify_heartbeat,
    heartbeat_status,
    parse_connect,
    state_message,
)
from cbefore.daemon.states import WIRE_CODES
from cbefore.errors import ConfigError
from cbefore.sim import simulate
from support.core_messages import CoreMessages, core_with_vehicle, drive, state_changes
from support.flights import LATE_MANOEUVRE


def _first_state_time(flight: Any, prof: cbefore.Profile, states: tuple[str, ...]) -> float | None:
    r = cbefore.Monitor(prof).run(flight.rpm)
    names = np.asarray(cbefore.STATE_NAMES)[r.state]
    idx = np.flatnonzero(np.isin(names, states))
    return float(flight.t_s[idx[0]]) if idx.size else None


def test_chosen_flight_warns_before_loc_offline(profile: cbefore.Profile, loc_flight: Any) -> None:
    tw = _first_state_time(loc_flight, profile, ("forecast",))
    assert tw is not None and loc_flight.loc_time_s is not None
    assert tw < loc_flight.loc_time_s - 0.3
    late = simulate("yaw-loc", "cinego", 0, overrides=LATE_MANOEUVRE)
    tl = _first_state_time(late, profile, ("forecast",))
    assert tl is not None and late.loc_time_s is not None and 8.0 < tl < late.loc_time_s
    for seed in (0, 1):
        nominal = simulate("nominal", "cinego", seed)
        assert _first_state_time(nominal, profile, ("loc",)) is None


# --------------------------------------------------------------------------- core logic
def test_classify_heartbeat() -> None:
    assert classify_heartbeat(1, 2, 12) == "vehicle"  # PX4 quad
    assert classify_heartbeat(1, 13, 3) == "vehicle"  # ArduPilot hexa
    assert classify_heartbeat(190, 2, 12) == "ignore"  # not the autopilot component
    assert classify_heartbeat(1, 6, 8) == "ignore"  # GCS
    assert classify_heartbeat(191, 18, 8) == "ignore"  # onboard computer
    assert classify_heartbeat(1, 1, 3) == "not_multirotor"  # plane
    v = Vehicle(1, 1, 2, 3)
    assert v.kind == "ardupilot" and v.esc_message_ids(4) == (11030,)
    assert Vehicle(1, 1, 14, 3).esc_message_ids(8) == (11030, 11031)
    assert Vehicle(1, 1, 2, 12).esc_message_ids(4) == (291,)


def test_statustext_limiter_dedupe_burst_latest_wins() -> None:
    lim = StatusTextLimiter(burst=2, refill_s=1.0, dedupe_s=2.0)
    w = StatusText(4, "cbefore: LOC in 0.40s")
    assert lim.submit(0.0, "forecast", w) == w
    assert lim.submit(0.1, "forecast", StatusText(4, "cbefore: LOC in 0.30s")) is None  # dedupe
    assert lim.submit(0.2, "nominal", StatusText(6, "cbefore: nominal")) is not None
    # bucket empty: queued, the latest wins
    assert lim.submit(0.3, "degraded:gap", StatusText(5, "gap")) is None
    assert lim.submit(0.4, "warming_up", StatusText(6, "warm")) is None
    assert lim.poll(0.5) is None
    released = lim.poll(1.5)
    assert released is not None and released.text == "warm"
    # WARNING and CRITICAL pass without a token
    assert lim.submit(1.55, "forecast", StatusText(4, "cbefore: LOC in 0.2s")) is not None
    assert lim.submit(1.6, "loc", StatusText(2, "cbefore: LOC now")) is not None
    assert lim.submit(1.7, "loc", StatusText(2, "cbefore: LOC now")) is None
    assert len(StatusText(4, "x" * 80).text) == 50


def test_state_messages_fit_statustext() -> None:
    for state in (*cbefore.STATE_NAMES, "waiting"):
        for reason in (None, *cbefore.REASON_NAMES, "no_telemetry", "link_lost"):
            sev, text, key = state_message(state, reason, 12345.678, 199.7, 450.0)
            assert len(text) <= 50 and text.startswith("cbefore:") and 0 <= sev <= 7 and key
    assert state_message("forecast", dt_loc_s=0.4213) == (4, "cbefore: LOC in 0.42s", "forecast")
    assert state_message("loc")[0] == 2
    # every reason a degraded state can carry has its own text: none is a "telemetry gap"
    degraded = {r: state_message("degraded", r)[1] for r in cbefore.REASON_NAMES if r != "none"}
    assert [r for r, t in degraded.items() if "gap" in t] == ["gap"], degraded
    assert len(set(degraded.values())) == len(degraded), degraded
    assert state_message("degraded", "too_slow", None, 200.0, 450.0)[1] == (
        "cbefore: ESC 200Hz < 450Hz needed"
    )


def test_stream_requester_backoff_and_acks() -> None:
    v = Vehicle(1, 1, 2, 12)
    rq = StreamRequester(v, {291: 500.0, 30: 50.0}, rerequest_s=2.0, max_rerequest_s=8.0)
    first = rq.poll(0.0, esc_fresh=False)
    assert [(r.message_id, r.interval_us) for r in first] == [(291, 2000), (30, 20000)]
    assert rq.poll(1.0, False) == []
    assert len(rq.poll(2.0, False)) == 2  # re-request after 2 s
    assert rq.poll(5.0, False) == [] and len(rq.poll(6.0, False)) == 2  # then after 4 s
    assert rq.on_ack(0) == 291 and rq.on_ack(3) == 30 and rq.results == {291: 0, 30: 3}
    assert rq.expired(10.0) == [30, 291]  # the later requests were never acknowledged
    assert rq.expired(20.0) == []  # reported once
    assert rq.poll(20.0, True) == [] and rq.poll(21.0, True) == []  # stream flows
    assert rq.poll(22.5, False) == [] and len(rq.poll(23.1, False)) == 2  # stopped: 2 s
    rq.restart()
    assert len(rq.poll(23.2, False)) == 2
    rq.link_down()  # requests into a link that went away are forgotten, not timed out
    assert rq.expired(30.0) == [] and rq.on_ack(0) is None


def test_wire_codes_are_a_fixed_table() -> None:
    """HEARTBEAT custom_mode / cbf_state numbers: the table of docs/deployment.md, one entry
    for every state of the core (a new core state must get a new number, not shift these)."""
    assert dict(WIRE_CODES) == {
        "inactive": 0,
        "warming_up": 1,
        "nominal": 2,
        "forecast": 3,
        "loc": 4,
        "degraded": 5,
        "waiting": 6,
        "oscillation": 7,
    }
    assert set(WIRE_CODES) == {*cbefore.STATE_NAMES, "waiting"}
    assert {state: heartbeat_status(state) for state in WIRE_CODES} == {
        "inactive": 3,  # MAV_STATE_STANDBY
        "warming_up": 3,
        "nominal": 4,  # MAV_STATE_ACTIVE
        "forecast": 4,
        "loc": 4,
        "oscillation": 4,
        "degraded": 5,  # MAV_STATE_CRITICAL
        "waiting": 1,  # MAV_STATE_BOOT
    }
    doc = (Path(__file__).resolve().parents[1] / "docs" / "deployment.md").read_text()
    for state, code in WIRE_CODES.items():
        row = next(line for line in doc.splitlines() if line.startswith(f"| {state}"))
        assert f"| {code} |" in row and f"({heartbeat_status(state)})" in row, row


def test_core_refuses_a_state_without_wire_code(
    profile: cbefore.Profile, monkeypatch: pytest.MonkeyPatch
) -> None:
    import cbefore.daemon.states as states_module

    states = (*states_module.DAEMON_STATES, "spinning")  # a state the core might gain
    monkeypatch.setattr(states_module, "DAEMON_STATES", states)
    with pytest.raises(cbefore.CbeforeError, match="spinning"):
        DaemonCore(profile, DaemonConfig(), now=0.0)


def test_core_heartbeat_carries_the_wire_code(profile: cbefore.Profile) -> None:
    flight = simulate("nominal", "cinego", 0, duration_s=5.0)
    core, msgs = core_with_vehicle(profile)
    acts = drive(core, msgs, flight, 1.0)
    seen = {(a.system_status, a.custom_mode) for _, a in acts if isinstance(a, Heartbeat)}
    assert {(3, 0), (3, 1), (4, 2)} <= seen, seen  # inactive, warming up, nominal
    nv = {a.value for _, a in acts if isinstance(a, NamedValue) and a.name == "cbf_state"}
    assert {0.0, 1.0, 2.0} <= nv


def test_sender_timer() -> None:
    t = SenderTimer()
    assert t.now(5.0) is None
    t.sample(100.0, 5.0)
    assert t.now(5.0) == 100.0 and t.now(5.25) == pytest.approx(100.25) and t.now(4.0) == 100.0


def test_parse_connect_loopback_default() -> None:
    assert parse_connect("udpin:14550").url == "udpin:127.0.0.1:14550"
    assert parse_connect("udp::14550").url == "udpin:127.0.0.1:14550"
    assert parse_connect("udpin:127.0.0.1:14550").warning is None
    exposed = parse_connect("udpin:0.0.0.0:14550")
    assert exposed.url == "udpin:0.0.0.0:14550" and exposed.warning
    assert parse_connect("tcp:192.168.1.2:5760").kind == "tcp"
    assert parse_connect("udpout:10.0.0.1:14550").warning is None  # sends, does not listen
    s = parse_connect("/dev/ttyACM0,57600")
    assert (s.kind, s.url, s.baud) == ("serial", "/dev/ttyACM0", 57600)
    for bad in ("", "foo", "udpin:127.0.0.1:x", "http:1:2", "udpin:70000"):
        with pytest.raises(ConfigError):
            parse_connect(bad)


def test_core_gap_degraded_within_100ms_and_fresh_windows(profile: cbefore.Profile) -> None:
    flight = simulate("yaw-loc", "cinego", 0, overrides=LATE_MANOEUVRE)
    msgs = CoreMessages()
    core = DaemonCore(profile, DaemonConfig(), now=0.0)
    acts = [(0.0, a) for a in core.on_message(msgs.heartbeat(), 0.0)]
    reqs = [a for _, a in acts if isinstance(a, SetMessageInterval)]
    assert {r.message_id for r in reqs} == {291, 30} and reqs[0].interval_us == 2000
    core.on_message(msgs.ack(), 0.01)
    core.on_message(msgs.ack(), 0.01)
    t0 = 1.0
    acts += drive(core, msgs, flight, t0, skip=lambda t: 3.0 <= t < 3.6)
    states = state_changes(acts)
    degraded = [s for s in states if s[1] == "degraded" and s[2] == "gap"]
    assert degraded, states
    last_before_gap = t0 + float(flight.t_s[flight.t_s < 3.0][-1])
    assert degraded[0][0] - last_before_gap <= 0.1
    after = [s for s in states if s[0] > degraded[0][0]]
    assert [s[1] for s in after[:3]] == ["inactive", "warming_up", "nominal"]
    # no alert caused by the gap: nothing between the gap and the manoeuvre
    assert not [s for s in after if s[1] in ("forecast", "loc") and s[0] < t0 + 8.0]
    warn = [s for s in after if s[1] == "forecast"]
    assert warn and warn[0][0] < t0 + flight.loc_time_s
    texts = [(a.severity, a.text) for _, a in acts if isinstance(a, StatusText)]
    assert (5, "cbefore: degraded: telemetry gap") in texts
    assert any(sev == 4 and t.startswith("cbefore: LOC in ") for sev, t in texts)
    hbs = [a for _, a in acts if isinstance(a, Heartbeat)]
    assert {h.system_status for h in hbs} >= {3, 4}
    nvs = {a.name for _, a in acts if isinstance(a, NamedValue)}
    assert nvs == {"cbf_dtloc", "cbf_p", "cbf_state"}


def _state_records(actions: list[tuple[float, Any]]) -> list[dict[str, Any]]:
    return [a.record for _, a in actions if isinstance(a, Event) and a.record["event"] == "state"]


def test_core_event_time_is_the_autopilots_clock(profile: cbefore.Profile) -> None:
    """A state line's ``t`` is the autopilot's own clock (ESC_STATUS ``time_usec``), which
    here starts at 100 s while the local clock starts at 1 s: the monitor's clock is anchored
    to local arrival, and ``t`` must not be."""
    flight = simulate("yaw-loc", "cinego", 0, overrides=LATE_MANOEUVRE)
    core, msgs = core_with_vehicle(profile)
    recs = _state_records(drive(core, msgs, flight, 1.0, skip=lambda t: 3.0 <= t < 3.6))
    stepped = [r for r in recs if r["sample"] is not None]
    assert any(r["state"] == "forecast" for r in stepped), recs
    stamps = 100.0 + flight.t_s
    for r in stepped:  # on-grid 500 Hz input: each step is at one of the stamps sent
        assert float(np.min(np.abs(stamps - r["t"]))) < 1e-6, r
        assert -1e-9 <= r["esc_time_us"] / 1e6 - r["t"] < 0.01, r
    first = stepped[0]  # before the gap, grid sample k is the flight's sample k
    assert first["t"] == pytest.approx(float(stamps[first["sample"]]), abs=1e-9)
    # the gap timer's line reports the last step before the silence, at its stamp
    gap = next(r for r in recs if r["reason"] == "gap")
    last = 100.0 + float(flight.t_s[flight.t_s < 3.0][-1])
    assert gap["t"] == pytest.approx(last, abs=1e-6) and gap["mono"] - 1.0 - 3.0 > 0.04, gap


def test_core_event_time_ardupilot_attitude_clock(profile_200: cbefore.Profile) -> None:
    """ArduPilot: ESC_TELEMETRY has no stamp; ``t`` is the ``time_boot_ms`` of the ATTITUDE
    sent with it (whole ms, here from 50 s)."""
    flight = simulate("yaw-loc", "cinego", 0, rate_hz=200.0)
    core, msgs = core_with_vehicle(profile_200, autopilot=3)
    recs = []
    for t, rpm in zip(flight.t_s, flight.rpm, strict=True):
        now = 1.0 + float(t)
        core.on_timer(now)
        for m in (msgs.attitude(50.0 + float(t)), msgs.esc_telemetry(rpm)):
            acts = core.on_message(m, now + 0.0002)
            recs += _state_records([(now, a) for a in acts])
    stepped = [r for r in recs if r["sample"] is not None]
    assert any(r["state"] == "forecast" for r in stepped), recs
    stamps = np.floor((50.0 + flight.t_s) * 1000) / 1000  # the whole-ms ATTITUDE stamps
    for r in stepped:  # a stamp plus at most the 0.5 ms ATTITUDE/ESC pairing
        assert -1e-9 <= r["t"] - float(stamps[r["sample"]]) <= 0.0005 + 1e-9, r


def test_core_link_closed_is_degraded_at_once_and_cleared_by_traffic(
    profile: cbefore.Profile,
) -> None:
    flight = simulate("nominal", "cinego", 0, duration_s=4.0)
    core, msgs = core_with_vehicle(profile)
    drive(core, msgs, flight, 1.0)
    acts = core.on_link_closed(5.5)
    assert state_changes([(5.5, a) for a in acts]) == [(5.5, "degraded", "link_lost")]
    assert core.counters["link_losses"] == 1
    assert core.on_link_closed(5.6) == []  # once
    # the runner logs link events itself; traffic clears the state without another one
    acts = core.on_message(msgs.heartbeat(), 6.0)
    assert not [a for a in acts if isinstance(a, Event) and a.record["event"] == "link"]
    assert core.link_lost is False


def _requests_and_ack_notices(acts: list[Any]) -> tuple[list[Any], list[str]]:
    reqs = [a for a in acts if isinstance(a, SetMessageInterval)]
    notes = [a.text for a in acts if isinstance(a, Notice) and "COMMAND_ACK" in a.text]
    return reqs, notes


def test_core_requests_nothing_into_a_closed_link(profile: cbefore.Profile) -> None:
    """A closed link (TCP reset) gets no SET_MESSAGE_INTERVAL and its requests do not time out
    into "no COMMAND_ACK" notices; the first traffic after the reconnect requests again."""
    flight = simulate("nominal", "cinego", 0, duration_s=3.0)
    core, msgs = core_with_vehicle(profile)
    core.on_message(msgs.ack(), 0.01)  # both first requests acknowledged
    core.on_message(msgs.ack(), 0.01)
    drive(core, msgs, flight, 1.0)  # the stream flows until local 4.0
    acts = core.on_link_closed(4.1)
    for k in range(1600):  # 16 s of timer while the runner reconnects
        acts += core.on_timer(4.1 + k * 0.01)
    assert _requests_and_ack_notices(acts) == ([], [])
    acts = core.on_link_opened(20.2) + core.on_message(msgs.heartbeat(), 20.3)
    acts += core.on_timer(20.31)
    reqs, _ = _requests_and_ack_notices(acts)
    assert {r.message_id for r in reqs} == {291, 30}


def test_core_silent_link_requests_time_out_only_while_heard(profile: cbefore.Profile) -> None:
    """An autopilot that goes silent (UDP: no close to see) is re-requested while its link is
    still up; once the link is lost (3 s) those requests are forgotten, not reported."""
    flight = simulate("nominal", "cinego", 0, duration_s=3.0)
    core, msgs = core_with_vehicle(profile)
    core.on_message(msgs.ack(), 0.01)
    core.on_message(msgs.ack(), 0.01)
    drive(core, msgs, flight, 1.0)
    acts: list[Any] = []
    for k in range(1600):
        acts += core.on_timer(4.01 + k * 0.01)
    reqs, notes = _requests_and_ack_notices(acts)
    assert core.link_lost and notes == [], notes
    assert reqs and all(a.message_id in (291, 30) for a in reqs)
    # only the requests of the 3 s before the loss (at 2 s after the stream stopped)
    assert len(reqs) == 2


def test_core_rate_drop_notice_names_a_drop_not_the_stream_rate(
    profile: cbefore.Profile,
) -> None:
    flight = simulate("nominal", "cinego", 0, duration_s=5.0)
    core, msgs = core_with_vehicle(profile)
    k = iter(range(10**9))
    # 500 Hz, then 2 of every 5 samples from 3 s: the 0.1 s window trips, the 1 s rate is fine
    acts = drive(core, msgs, flight, 1.0, skip=lambda t: t >= 3.0 and next(k) % 5 >= 2)
    notes = [a.text for _, a in acts if isinstance(a, Notice) and a.text.startswith("ESC")]
    assert len(notes) == 1 and notes[0].startswith("ESC telemetry rate dropped"), notes
    assert ("degraded", "too_slow") in [(s, r) for _, s, r in state_changes(acts)]


def test_core_too_slow_and_foreign_systems(profile: cbefore.Profile) -> None:
    slow = simulate("nominal", "cinego", 3, rate_hz=200.0)
    msgs = CoreMessages()
    intruder = CoreMessages(sysid=7)
    core2 = DaemonCore(profile, DaemonConfig(target_system=1), now=0.0)
    assert core2.on_message(intruder.heartbeat(), 0.0) == [] and core2.vehicle is None
    core2.on_message(msgs.heartbeat(), 0.0)
    assert core2.vehicle is not None and core2.vehicle.sysid == 1
    core2.on_message(intruder.esc(1.0, [1, 2, 3, 4]), 0.1)
    assert core2.counters["ignored_system"] >= 1 and core2.counters["vectors"] == 0
    acts = drive(core2, msgs, slow, 1.0)
    states = state_changes(acts)
    assert ("degraded", "too_slow") in [(s, r) for _, s, r in states]
    texts = [a.text for _, a in acts if isinstance(a, StatusText)]
    assert "cbefore: ESC 200Hz < 450Hz needed" in texts
    assert not [s for s in states if s[1] in ("forecast", "loc")]
