"""Tests of ``cbefore monitor``: the core logic with time passed in, then the real daemon.

The end-to-end tests run ``python -m cbefore monitor`` as a subprocess against
``tests/support/fake_autopilot.py`` (pymavlink, UDP/TCP on loopback, simulated flights, mostly
accelerated: sender timestamps advance at flight time while packets go out faster) and check
what comes back over the same link (STATUSTEXT, NAMED_VALUE_FLOAT, HEARTBEAT) and the event log.
The profile is :func:`support.flights.calibrated_profile` (the ``profile`` fixture).
"""

from __future__ import annotations

import contextlib
import random
import select
import signal
import socket
import threading
import time
from collections.abc import Callable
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
from support.fake_autopilot import FakeAutopilot, free_tcp_port, free_udp_port
from support.fault_proxy import Fault, FaultProxy, Window
from support.flights import LATE_MANOEUVRE, LAYOUT
from support.harness import Daemon, assert_warned_before_loc, play_out, wait_for


@pytest.fixture(scope="module")
def loc_flight() -> Any:
    return simulate("yaw-loc", "cinego", 0)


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
        for reason in (None, "gap", "too_slow", "no_telemetry", "link_lost"):
            sev, text, key = state_message(state, reason, 12345.678, 199.7, 450.0)
            assert len(text) <= 50 and text.startswith("cbefore:") and 0 <= sev <= 7 and key
    assert state_message("forecast", dt_loc_s=0.4213) == (4, "cbefore: LOC in 0.42s", "forecast")
    assert state_message("loc")[0] == 2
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
    }
    assert set(WIRE_CODES) == {*cbefore.STATE_NAMES, "waiting"}
    assert {state: heartbeat_status(state) for state in WIRE_CODES} == {
        "inactive": 3,  # MAV_STATE_STANDBY
        "warming_up": 3,
        "nominal": 4,  # MAV_STATE_ACTIVE
        "forecast": 4,
        "loc": 4,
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

    states = (*states_module.DAEMON_STATES, "oscillating")  # a state the core might gain
    monkeypatch.setattr(states_module, "DAEMON_STATES", states)
    with pytest.raises(cbefore.CbeforeError, match="oscillating"):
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


# ---------------------------------------------------------------------- the real daemon
def _check_outputs(fake: FakeAutopilot) -> None:
    hbs = [r.msg for r in fake.messages("HEARTBEAT")]
    assert hbs, "no HEARTBEAT from the daemon"
    hb = hbs[-1]
    assert (hb.get_srcSystem(), hb.get_srcComponent(), hb.type, hb.autopilot) == (1, 191, 18, 8)
    names = {str(r.msg.name) for r in fake.messages("NAMED_VALUE_FLOAT")}
    assert {"cbf_dtloc", "cbf_p", "cbf_state"} <= names


def test_px4_accelerated_warns_before_loc_and_sigint(
    daemons: Callable[..., Daemon], profile_file: Path, loc_flight: Any
) -> None:
    port = free_udp_port()
    d = daemons(f"udpin:127.0.0.1:{port}", "--profile", str(profile_file))
    fake = FakeAutopilot([loc_flight], target=("127.0.0.1", port), speed=4.0).start()
    try:
        wait_for(fake.finished_stream.is_set, 30, "the stream to finish")
        wait_for(lambda: any(s[1] <= 2 for s in fake.statustexts()), 3, "LOC STATUSTEXT")
        time.sleep(0.3)
    finally:
        fake.stop()
    assert d.stop(signal.SIGINT) == 0
    reqs = {(mid, iv) for _, mid, iv in fake.requests}
    assert (291, 2000) in reqs and (30, 20000) in reqs
    assert_warned_before_loc(fake, loc_flight, "LOC in")
    _check_outputs(fake)
    ev = d.events()
    assert ev[0]["event"] == "start" and ev[-1]["event"] == "summary" and ev[-1]["signal"] == 2
    fc = next(e for e in d.states() if e["state"] == "forecast")
    assert len(fc["window_probability"]) == 3 and len(fc["posterior"]) == 2
    assert fc["dt_loc"] > 0 and fc["alert"].startswith("cbefore: LOC in")
    # t is the fake autopilot's own clock: its stamps are boot time (20 s + local time since
    # it started, accelerated), and the forecast's step is one of the flight's samples
    stamps = fake.stream_start_boot_s + loc_flight.t_s
    assert float(np.min(np.abs(stamps - fc["t"]))) < 2e-6, (fc["t"], stamps[:3])
    assert -1e-9 <= fc["esc_time_us"] / 1e6 - fc["t"] < 0.01, fc
    assert ev[-1]["stream"]["accepted"] == len(loc_flight.t_s)
    assert "autopilot found: system 1 component 1, px4" in d.stderr()


def test_realtime_px4_stream(
    daemons: Callable[..., Daemon], profile_file: Path, loc_flight: Any
) -> None:
    port = free_udp_port()
    d = daemons(f"udpin:127.0.0.1:{port}", "--profile", str(profile_file))
    fake = FakeAutopilot([loc_flight], target=("127.0.0.1", port), speed=1.0)
    fake.record_sends = True
    fake.start()
    play_out(fake, 20, linger=0.2)
    assert d.stop() == 0
    assert_warned_before_loc(fake, loc_flight, marker="")
    summary = d.events()[-1]
    assert summary["measured_rate_hz"] == pytest.approx(500.0, rel=0.02)
    assert summary["processing_latency_us"]["p50"] < 2000
    # receipt-to-alert: the alert left the daemon soon after the packet that caused it arrived
    fc = next(e for e in d.states() if e["state"] == "forecast")
    assert fc["sent_mono"] - fc["recv_mono"] < 0.01


def test_gap_loss_dup_reorder_corrupt_and_intruder(
    daemons: Callable[..., Daemon], profile_file: Path
) -> None:
    flight = simulate("yaw-loc", "cinego", 0, overrides=LATE_MANOEUVRE)
    daemon_port = free_udp_port()
    everywhere = (0.0, 1e9)
    windows = [
        Window(3.0, 3.6, Fault("gap")),  # flight seconds: 300 ms of local silence at 2x
        Window(*everywhere, Fault("drop", p=0.02)),
        Window(*everywhere, Fault("dup", p=0.02)),
        Window(*everywhere, Fault("reorder", p=0.02)),
        Window(*everywhere, Fault("corrupt", p=0.01)),
    ]
    proxy = FaultProxy(("127.0.0.1", daemon_port), windows, seed=3)
    d = daemons(
        f"udpin:127.0.0.1:{daemon_port}", "--profile", str(profile_file), "--target-system", "1"
    )
    speed = 2.0
    fake = FakeAutopilot([flight], target=proxy.address, speed=speed)
    proxy.source = fake
    proxy.start()
    intruder = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    other = FakeAutopilot(
        [simulate("nominal", "cinego", 5)], target=("127.0.0.1", daemon_port), sysid=7
    )
    fake.start()
    other.start()
    rng = random.Random(1)
    try:
        deadline = time.monotonic() + 30
        while not fake.finished_stream.is_set() and time.monotonic() < deadline:
            intruder.sendto(rng.randbytes(rng.randint(1, 300)), ("127.0.0.1", daemon_port))
            time.sleep(0.05)
        time.sleep(0.3)
    finally:
        fake.stop()
        other.stop()
        proxy.stop()
        intruder.close()
    assert d.stop() == 0
    assert proxy.counts["drop"] > 0 and proxy.counts["dup"] > 0
    assert proxy.counts["reorder"] > 0 and proxy.counts["corrupt"] > 0
    states = d.states()
    gap_start = windows[0].first_mono
    assert gap_start is not None
    deg = [e for e in states if e["state"] == "degraded" and e["mono"] > gap_start - 0.01]
    assert deg and deg[0]["reason"] == "gap" and deg[0]["mono"] - gap_start < 0.1, deg[:1]
    after = [e for e in states if e["mono"] > deg[0]["mono"]]
    names = [e["state"] for e in after]
    # Fresh windows after the gap: inactive, then warming up, then nominal. On a loaded machine
    # the fake autopilot itself can stall for > 50 ms; the daemon then (correctly) reports
    # another gap, so only the order of the recovery is asserted, and any extra degraded
    # state must be a gap.
    assert names and names[0] == "inactive", names[:5]
    assert "warming_up" in names and "nominal" in names[names.index("warming_up") :], names
    extra = [e for e in after if e["state"] == "degraded"]
    assert all(e.get("reason") == "gap" for e in extra), extra[:3]
    # the gap itself raises no alert; the manoeuvre (flight time 8 s) does, before LOC
    stream_start = fake.stream_start_mono
    assert stream_start is not None
    manoeuvre_mono = stream_start + 8.0 / speed
    alerts = [e for e in states if e["state"] in ("forecast", "loc")]
    assert alerts and all(e["mono"] > manoeuvre_mono for e in alerts), alerts
    warn = [ft for ft, sev, text in fake.statustexts() if sev == 4 and "LOC in" in text]
    assert warn and warn[0] is not None and warn[0] < flight.loc_time_s, (
        fake.statustexts(),
        alerts,
    )
    summary = d.events()[-1]
    assert summary["stream"]["duplicates"] > 0 and summary["stream"]["out_of_order"] > 0
    assert summary["counters"]["bad_data"] > 0 and summary["counters"]["ignored_system"] > 0
    # no request was sent to the intruder (sysid 7)
    assert not other.requests


def test_udp_link_loss_and_autopilot_restart(
    daemons: Callable[..., Daemon], profile_file: Path
) -> None:
    port = free_udp_port()
    d = daemons(f"udpin:127.0.0.1:{port}", "--profile", str(profile_file), "--link-timeout", "1")
    flights = [simulate("nominal", "cinego", 1)]
    first = FakeAutopilot(flights, target=("127.0.0.1", port), speed=4.0).start()
    wait_for(lambda: any(e["state"] == "warming_up" for e in d.states()), 15, "warming up")
    first.silence(1.8)  # the link goes quiet (no heartbeat either), then comes back
    time.sleep(2.0)
    wait_for(lambda: "restored" in d.stderr(), 5, "link restored")
    first.stop()
    # the autopilot reboots: new socket, clock from zero, streams only when asked again
    second = FakeAutopilot(flights, target=("127.0.0.1", port), speed=4.0, boot_offset_s=1.0)
    second.start()
    try:
        wait_for(second.finished_stream.is_set, 20, "the second stream")
        time.sleep(0.2)
    finally:
        second.stop()
    assert d.stop() == 0
    err = d.stderr()
    assert "link lost" in err and "restored" in err
    assert "no COMMAND_ACK" not in err  # requests of the lost link were dropped, not timed out
    assert second.requests, "the daemon did not request the stream again"
    reasons = [e["reason"] for e in d.states() if e["state"] == "degraded"]
    assert "link_lost" in reasons
    late = [e for e in d.states() if e["mono"] > (second.stream_start_mono or 0.0)]
    assert "nominal" in [e["state"] for e in late]
    assert d.events()[-1]["assembler"]["clock_resets"] >= 1


class _TcpBridge:
    """A router that connects to both ends: the autopilot's TCP server and the daemon's
    ``tcpin`` listener, pumping bytes both ways; :meth:`cut` drops the daemon side for a while
    (a restarting router), bytes meanwhile are lost."""

    def __init__(self, autopilot_port: int, daemon_port: int) -> None:
        self.up = socket.create_connection(("127.0.0.1", autopilot_port), timeout=5.0)
        self.daemon_port = daemon_port
        self.down: socket.socket | None = None
        self.cut_until = 0.0
        self.connects = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def start(self) -> _TcpBridge:
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(5)
        for sock in (self.up, self.down):
            if sock is not None:
                sock.close()

    def cut(self, seconds: float) -> None:
        self.cut_until = time.monotonic() + seconds

    def _run(self) -> None:
        while not self._stop.is_set():
            now = time.monotonic()
            if self.down is not None and now < self.cut_until:
                self.down.close()
                self.down = None
            if self.down is None and now >= self.cut_until:
                try:
                    self.down = socket.create_connection(("127.0.0.1", self.daemon_port), 0.2)
                    self.connects += 1
                except OSError:  # the daemon is listening again only after its backoff
                    time.sleep(0.05)
            socks = [self.up] + ([self.down] if self.down is not None else [])
            ready, _, _ = select.select(socks, [], [], 0.01)
            for sock in ready:
                try:
                    data = sock.recv(65536)
                except OSError:
                    data = b""
                if sock is self.up:
                    if self.down is not None and data:
                        with contextlib.suppress(OSError):
                            self.down.sendall(data)
                elif data:
                    self.up.sendall(data)
                else:  # the daemon closed its side
                    self.down.close()
                    self.down = None


def test_tcpin_listener_accepts_relistens_and_warns(
    daemons: Callable[..., Daemon], profile_file: Path, loc_flight: Any
) -> None:
    ap_port, d_port = free_tcp_port(), free_tcp_port()
    fake = FakeAutopilot([loc_flight], tcp_port=ap_port, speed=2.0).start()
    d = daemons(f"tcpin:127.0.0.1:{d_port}", "--profile", str(profile_file))
    wait_for(lambda: "connected: tcpin" in d.stderr(), 10, "the listener")
    bridge = _TcpBridge(ap_port, d_port).start()
    try:
        wait_for(lambda: (fake.flight_time(time.monotonic()) or 0.0) > 2.0, 20, "2 s of flight")
        bridge.cut(0.6)  # the router restarts: the daemon sees its client close
        wait_for(fake.finished_stream.is_set, 30, "the stream")
        time.sleep(0.3)
    finally:
        bridge.stop()
        fake.stop()
    assert d.stop() == 0
    events = d.events()
    links = [(e["up"], e.get("why")) for e in events if e["event"] == "link"]
    assert links[:3] == [(True, None), (False, "connection closed by peer"), (True, None)], links
    assert bridge.connects >= 2
    reasons = [e["reason"] for e in d.states() if e["state"] == "degraded"]
    assert reasons and reasons[0] == "link_lost"
    # after the router came back, the daemon warned before LOC, and the warning reached the
    # autopilot through the listener's accepted socket
    assert_warned_before_loc(fake, loc_flight)


def test_udpout_sends_first_and_warns(
    daemons: Callable[..., Daemon], profile_file: Path, loc_flight: Any
) -> None:
    """``udpout``: the daemon sends to a fixed address (an autopilot or router listening) and
    takes the replies on its own ephemeral port."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    port = int(sock.getsockname()[1])
    d = daemons(f"udpout:127.0.0.1:{port}", "--profile", str(profile_file))
    sock.settimeout(10.0)
    _, daemon_addr = sock.recvfrom(65536)  # its HEARTBEAT: now the autopilot knows where
    sock.settimeout(None)
    fake = FakeAutopilot([loc_flight], target=daemon_addr, speed=4.0, sock=sock).start()
    play_out(fake, 30)
    assert d.stop() == 0
    assert {mid for _, mid, _ in fake.requests} >= {291}
    assert_warned_before_loc(fake, loc_flight)


def test_tcp_reconnect_with_backoff(daemons: Callable[..., Daemon], profile_file: Path) -> None:
    port = free_tcp_port()
    flights = [simulate("nominal", "cinego", 2)]
    first = FakeAutopilot(flights, tcp_port=port, speed=4.0).start()
    d = daemons(f"tcp:127.0.0.1:{port}", "--profile", str(profile_file))
    try:
        wait_for(lambda: first.esc_sent > 500, 15, "the first TCP stream")
    finally:
        first.stop()  # closes the server and the connection
    wait_for(lambda: "reconnecting" in d.stderr(), 5, "the reconnect loop")
    time.sleep(1.5)  # connection refused meanwhile: backoff
    second = FakeAutopilot(flights, tcp_port=port, speed=4.0).start()
    try:
        wait_for(lambda: second.esc_sent > 800, 20, "the stream after reconnecting")
        wait_for(lambda: second.messages("HEARTBEAT"), 5, "daemon heartbeat over TCP")
    finally:
        second.stop()
    assert d.stop() == 0
    err = d.stderr()
    assert err.count("connected: tcp:127.0.0.1") >= 2 and "cannot connect" in err
    assert "no COMMAND_ACK" not in err  # nothing was requested into the closed link
    assert second.requests
    assert d.events()[-1]["connects"] >= 2


def test_autopilot_without_esc_telemetry(
    daemons: Callable[..., Daemon], profile_file: Path
) -> None:
    port = free_udp_port()
    d = daemons(f"udpin:127.0.0.1:{port}", "--profile", str(profile_file))
    fake = FakeAutopilot(
        [simulate("nominal", "cinego", 0)], target=("127.0.0.1", port), send_esc=False
    ).start()
    try:
        wait_for(lambda: "no ESC telemetry" in d.stderr(), 12, "the no-telemetry message")
        wait_for(
            lambda: any("no ESC telemetry" in t for _, _, t in fake.statustexts()), 3, "STATUSTEXT"
        )
        wait_for(lambda: any(r.msg.system_status == 5 for r in fake.messages("HEARTBEAT")), 3, "hb")
    finally:
        fake.stop()
    assert d.proc.poll() is None, "the daemon must keep waiting"
    assert d.stop() == 0
    assert len([r for r in fake.requests if r[1] == 291]) >= 2  # re-requested (0 s, 2 s)
    assert "DSHOT_TEL_CFG" in d.stderr()


def test_ardupilot_style_rate_check_and_signing(
    daemons: Callable[..., Daemon], tmp_path: Path
) -> None:
    flight = simulate("nominal", "cinego", 4, rate_hz=200.0)
    key = bytes(range(32))
    key_file = tmp_path / "key.hex"
    key_file.write_text(key.hex() + "\n")
    # a 500 Hz preset refuses 200 Hz telemetry and says so
    port = free_udp_port()
    d = daemons(f"udpin:127.0.0.1:{port}", "--preset", "cinego", "--layout", LAYOUT)
    fake = FakeAutopilot([flight], target=("127.0.0.1", port), style="ardupilot", speed=4.0)
    fake.start()
    try:
        wait_for(lambda: "too slow" in d.stderr(), 15, "the too-slow report")
        wait_for(lambda: any("< 450Hz" in t for _, _, t in fake.statustexts()), 3, "STATUSTEXT")
    finally:
        fake.stop()
    assert d.stop() == 0
    assert {mid for _, mid, _ in fake.requests} >= {11030, 30}
    assert "ardupilot" in d.stderr() and "never upsamples" in d.stderr()
    # rescaled to 200 Hz it runs; and everything it sends is signed with the key
    port = free_udp_port()
    d = daemons(
        f"udpin:127.0.0.1:{port}",
        *("--preset", "cinego", "--layout", LAYOUT, "--rate", "200"),
        *("--signing-key-file", str(key_file)),
    )
    fake = FakeAutopilot(
        [flight], target=("127.0.0.1", port), style="ardupilot", speed=4.0, signing_key=key
    ).start()
    play_out(fake, 20)
    assert d.stop() == 0
    assert ("ESC_TELEMETRY_1_TO_4", 5000) in {
        ("ESC_TELEMETRY_1_TO_4", iv) for _, mid, iv in fake.requests if mid == 11030
    }
    got = [r.msg for r in fake.received]
    assert got and all(getattr(m, "_signed", False) for m in got)  # unsigned would be rejected
    states = [e["state"] for e in d.states()]
    assert "nominal" in states and "degraded" not in states[: states.index("nominal")]
    assert d.events()[-1]["measured_rate_hz"] == pytest.approx(200.0, rel=0.02)


def test_require_signed_drops_unsigned_autopilot(
    daemons: Callable[..., Daemon], tmp_path: Path
) -> None:
    flight = simulate("nominal", "cinego", 4, rate_hz=200.0)
    key = bytes(range(32))
    key_file = tmp_path / "key.hex"
    key_file.write_text(key.hex() + "\n")
    args = ("--preset", "cinego", "--layout", LAYOUT, "--rate", "200")
    # an unsigned autopilot is never accepted: the daemon keeps waiting for a HEARTBEAT
    port = free_udp_port()
    d = daemons(f"udpin:127.0.0.1:{port}", *args, "--signing-key-file", str(key_file),
                "--require-signed")  # fmt: skip
    d.wait_ready()
    fake = FakeAutopilot([flight], target=("127.0.0.1", port), style="ardupilot", speed=4.0)
    fake.start()
    try:
        time.sleep(2.0)
    finally:
        fake.stop()
    assert d.stop() == 0
    assert not fake.requests  # it never asked this autopilot for telemetry
    assert not [e for e in d.states() if e["state"] in ("warming_up", "nominal")]
    # the same autopilot signing with the key is accepted
    port = free_udp_port()
    d = daemons(f"udpin:127.0.0.1:{port}", *args, "--signing-key-file", str(key_file),
                "--require-signed")  # fmt: skip
    fake = FakeAutopilot(
        [flight],
        target=("127.0.0.1", port),
        style="ardupilot",
        speed=4.0,
        signing_key=key,
        sign_outgoing=True,
    ).start()
    play_out(fake, 20)
    assert d.stop() == 0
    assert fake.requests
    assert "nominal" in [e["state"] for e in d.states()]


def _rss_kb(pid: int) -> int:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1])
    raise AssertionError("no VmRSS")


@pytest.mark.slow
def test_memory_flat_over_long_accelerated_run(
    daemons: Callable[..., Daemon], profile_file: Path
) -> None:
    flights = [simulate("nominal", "cinego", s) for s in range(3)] * 2  # 70 s of flight
    port = free_udp_port()
    d = daemons(f"udpin:127.0.0.1:{port}", "--profile", str(profile_file))
    fake = FakeAutopilot(flights, target=("127.0.0.1", port), speed=5.0).start()
    samples: list[tuple[float, int]] = []
    try:
        wait_for(lambda: fake.esc_sent > 0, 15, "the stream")
        t0 = time.monotonic()
        while not fake.finished_stream.is_set() and time.monotonic() - t0 < 30:
            samples.append((time.monotonic() - t0, _rss_kb(d.proc.pid)))
            time.sleep(0.25)
    finally:
        fake.stop()
    assert d.stop() == 0
    warm = [kb for t, kb in samples if t >= 4.0]
    assert len(warm) > 20
    growth_mb = (max(warm[-5:]) - min(warm[:5])) / 1024
    print(f"RSS after warm-up {min(warm[:5]) / 1024:.1f} MB, growth {growth_mb:.2f} MB")
    assert growth_mb < 3.0, samples
    assert d.events()[-1]["counters"]["vectors"] > 30_000


def test_signing_key_sources(tmp_path: Path) -> None:
    from cbefore.commands.monitor import load_signing_key

    key = bytes(range(32))
    assert load_signing_key(key.hex(), None) == key
    assert load_signing_key(None, None) is None
    hex_file = tmp_path / "key.hex"
    hex_file.write_text(key.hex().upper() + "\n", encoding="ascii")
    assert load_signing_key(None, str(hex_file)) == key
    raw_file = tmp_path / "key.bin"
    raw_file.write_bytes(key)
    assert load_signing_key(None, str(raw_file)) == key
    for bad in (b"", b"abc", key + b"\x00", b"0" * 10_000_000):
        raw_file.write_bytes(bad)
        with pytest.raises(ConfigError, match="expected 64 hex digits"):
            load_signing_key(None, str(raw_file))
    with pytest.raises(ConfigError, match="64 hex digits"):
        load_signing_key("zz" * 32, None)
    with pytest.raises(ConfigError, match="No such file"):
        load_signing_key(None, str(tmp_path / "missing"))


def test_monitor_layout_must_match_the_profile(
    profile_file: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """--layout with --profile: the profile's own layout is accepted, another is refused."""
    from cbefore.cli import main

    args = ["monitor", "--profile", str(profile_file), "--connect", "udpin:127.0.0.1:1"]
    assert main([*args, "--layout", "px4-quadx"]) == 3
    assert "--layout px4-quadx differs from the profile's layout " + LAYOUT in (
        capsys.readouterr().err
    )
    assert main([*args, "--layout", LAYOUT, "--max-runtime", "0.2"]) == 0


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--tick-ms", "0"], "--tick-ms: tick_s must be >= 0.001 and <= 0.05 s"),
        (["--tick-ms", "60"], "--tick-ms: tick_s must be >= 0.001 and <= 0.05 s"),
        (["--udp-rcvbuf", "100"], "--udp-rcvbuf: udp_rcvbuf must be 4096..268435456"),
        (["--link-timeout", "0"], "--link-timeout: link_timeout_s must be > 0"),
        (["--attitude-rate", "-1"], "--attitude-rate: attitude_hz must be > 0"),
        (["--require-signed"], "--require-signed: require_signed needs a signing key"),
        (["--signing-link-id", "300"], "--signing-link-id: signing_link_id must be 0..255"),
        (["--target-system", "0"], "--target-system: target_system must be 1..255"),
        (["--max-runtime", "0"], "--max-runtime: max_runtime_s must be > 0"),
        (["--connect", "bogus"], "expected udpin:HOST:PORT"),
    ],
)
def test_monitor_rejects_bad_options_before_starting(
    args: list[str], message: str, capsys: pytest.CaptureFixture[str]
) -> None:
    from cbefore.cli import main

    code = main(["monitor", "--preset", "cinego", "--layout", "px4-quadx", *args])
    assert code == 3
    assert message in capsys.readouterr().err
