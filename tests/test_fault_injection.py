"""Fault injection on the live path: fake autopilot -> impairing UDP proxy -> real daemon.

Each case runs ``python -m cbefore monitor`` as a subprocess and streams, over UDP on
127.0.0.1 through :class:`support.fault_proxy.FaultProxy`, a nominal simulated flight followed by a
yaw-LOC flight (manoeuvre at 8 s), separated by a 0.3 s silence so the monitor's windows restart
between the two (chained without it, the jump between two flights is itself an alarm). The
fault is applied during the nominal flight and during the LOC flight *before* the manoeuvre
only. Every case checks that

* the daemon keeps running, exits 0 on SIGTERM and its event log lost no line (every line is
  strict JSON ending in a newline, ``start`` first, ``summary`` last, every state event's
  ``prev`` is the state before it, and the number of state lines equals the daemon's own
  ``state_changes`` counter);
* no forecast/LOC alert happens during the nominal flight nor before the manoeuvre;
* the LOC flight is warned (forecast) before its LOC label, and the state just before that
  warning is ``nominal`` (the stream had recovered);
* gaps and rate drops are reported degraded (reason ``gap`` / ``too_slow``), with the latency
  measured on the daemon's own clock (``mono`` of the degraded line minus the local arrival of
  the last sample before the fault) or on the sender's clock (rate drop, see below).

Streaming is accelerated (sender timestamps advance at flight time, packets go out ``SPEED``
times faster); the daemon's gap timer maps local time onto the sender clock
(:class:`cbefore.daemon.SenderTimer`: last sender stamp + local time elapsed), so an accelerated
gap of G flight-seconds is G/SPEED seconds of local silence, which the timer reports after ~50 ms
of local silence when it is longer than that, and the first packet after it reports otherwise.
The real-time case (speed 1) runs 0.1 s and 1 s gaps where both clocks agree.
"""

from __future__ import annotations

import json
import math
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import cbefore
from cbefore.daemon import Event
from cbefore.daemon.link import UDP_RCVBUF_BYTES
from cbefore.sim import Flight
from support.core_messages import core_with_vehicle
from support.fake_autopilot import FakeAutopilot, free_udp_port
from support.fault_proxy import Fault, FaultProxy, Window
from support.flights import MANOEUVRE_S, SEPARATOR_S, chain_starts, loc_flight, nominal_flight
from support.harness import Daemon, read_event_log, wait_for

SPEED = 6.0
SECOND_NOMINAL_SEED = 4  # no forecast on the clean stream either, for the 10 s gap chain
INTRUDER_SEED = 5  # warns offline: if the daemon mixed it in, it would alert
RESULTS: dict[str, dict[str, Any]] = {}
INTRUDER = """
import sys, time
sys.path.insert(0, {tests!r})
from support.fake_autopilot import FakeAutopilot
from cbefore.sim import simulate
f = FakeAutopilot([simulate("nominal", "cinego", {seed})] * 4, target=("127.0.0.1", {port}),
                  sysid=7, speed=1.0)
print("ready", flush=True)
sys.stdin.readline()  # go
f.stream_start_mono = time.monotonic()  # streams without being asked
f.stream_start_boot_s = f.boot_s(f.stream_start_mono)
f.start()
sys.stdin.readline()  # stop: sent while the daemon still listens (at most {dur} s after go)
f.stop()
print(f.esc_sent, len(f.requests))
"""


def _loc_heard(fake: FakeAutopilot) -> bool:
    """The autopilot received a LOC warning STATUSTEXT (severity WARNING or worse)."""
    return any(sev <= 4 and "LOC" in text for _, sev, text in fake.statustexts())


@dataclass
class Case:
    """``faults``: (flight index, t0, t1 relative to that flight's start, fault)."""

    name: str
    faults: list[tuple[int, float, float, Fault]] = field(default_factory=list)
    degraded: str | None = None  # reason expected in every fault window
    speed: float = SPEED
    long_chain: bool = False  # nominal, nominal, LOC (the 10 s gap)
    mode: str = "proxy"  # proxy | restart | foreign | freeze
    daemon_args: tuple[str, ...] = ()
    #: px4: 500 Hz ESC_STATUS; ardupilot: 200 Hz ESC_TELEMETRY_1_TO_4 behind ATTITUDE (the
    #: clock), monitored with a 200 Hz profile
    style: str = "px4"

    @property
    def rate_hz(self) -> float:
        return 200.0 if self.style == "ardupilot" else 500.0

    def flights(self) -> list[Flight]:
        r = self.rate_hz
        if self.long_chain:
            return [
                nominal_flight(rate_hz=r),
                nominal_flight(SECOND_NOMINAL_SEED, r),
                loc_flight(r),
            ]
        return [nominal_flight(rate_hz=r), loc_flight(r)]

    def windows(self, flights: list[Flight]) -> list[Window]:
        starts = chain_starts(flights)
        out = [Window(s - SEPARATOR_S, s, Fault("gap")) for s in starts[1:]]
        out += [Window(starts[i] + a, starts[i] + b, f) for i, a, b, f in self.faults]
        return out


def _both(fault: Fault, nominal: tuple[float, float] = (2.0, 9.0)) -> list[Any]:
    """The fault during the nominal flight and before the LOC flight's manoeuvre."""
    return [(0, *nominal, fault), (1, 1.5, 3.5, fault)]


def _gap(nom_at: float, loc_at: float, g: float) -> list[Any]:
    return [(0, nom_at, nom_at + g, Fault("gap")), (1, loc_at, loc_at + g, Fault("gap"))]


CASES = [
    Case("drop 0%", _both(Fault("drop", p=0.0))),
    Case("drop 10%", _both(Fault("drop", p=0.1))),
    Case("drop 30%", _both(Fault("drop", p=0.3)), degraded="too_slow"),
    Case("drop 50%", _both(Fault("drop", p=0.5)), degraded="too_slow"),
    Case("duplicate 20%", _both(Fault("dup", p=0.2))),
    Case("reorder 20%", _both(Fault("reorder", p=0.2))),
    Case("corrupt 5%", _both(Fault("corrupt", p=0.05))),
    Case("delay 20-50 ms", _both(Fault("delay", lo=0.02, hi=0.05))),
    Case("gap 0.1 s accel", _gap(4.0, 3.0, 0.1), degraded="gap"),
    Case("gap 1 s accel", _gap(4.0, 3.0, 1.0), degraded="gap"),
    Case(
        "gap 10 s accel",
        [(1, -10.0, 0.0, Fault("gap")), (2, -7.0, 3.0, Fault("gap"))],
        degraded="gap",
        long_chain=True,
    ),
    Case(
        "gaps 0.1 s + 1 s real time",
        [*_gap(3.0, 2.5, 0.1), *_gap(6.0, 4.0, 1.0)],
        degraded="gap",
        speed=1.0,
    ),
    Case("rate 500->200->500 Hz", _both(Fault("rate", keep=(2, 5)), (3.0, 6.0)), "too_slow"),
    Case("autopilot restart", mode="restart", degraded="gap"),
    Case("foreign system id 7", mode="foreign"),
    Case("daemon frozen 0.1 s and 0.5 s (SIGSTOP)", mode="freeze"),
    Case(
        "daemon frozen, 64 kB receive buffer",
        mode="freeze",
        daemon_args=("--udp-rcvbuf", "65536"),
    ),
    # ArduPilot style: the rotor speeds are stamped by the ATTITUDE in front of them
    Case("ardupilot drop 5%", _both(Fault("drop", p=0.05)), style="ardupilot"),
    Case("ardupilot drop 50%", _both(Fault("drop", p=0.5)), "too_slow", style="ardupilot"),
    Case("ardupilot gap 1 s accel", _gap(4.0, 3.0, 1.0), "gap", style="ardupilot"),
    Case(
        "ardupilot rate 200->80->200 Hz",
        _both(Fault("rate", keep=(2, 5)), (3.0, 6.0)),
        "too_slow",
        style="ardupilot",
    ),
    Case("ardupilot restart", mode="restart", degraded="gap", style="ardupilot"),
]
#: (flight time at which to freeze the daemon, local seconds frozen)
FREEZES = [(3.0, 0.1), (7.0, 0.5)]
SLOW = {"gaps 0.1 s + 1 s real time"}


# ----------------------------------------------------------------------------- fixtures
def _offline_alerts(profile: cbefore.Profile, case: Case) -> tuple[list[float], float]:
    """Alert times (flight clock) of the chain streamed clean except for its gaps."""
    flights = case.flights()
    starts = chain_starts(flights)
    t = np.concatenate([s + f.t_s for s, f in zip(starts, flights, strict=True)])
    rpm = np.concatenate([f.rpm for f in flights])
    armed = np.concatenate([f.armed for f in flights])
    keep = np.ones(len(t), dtype=bool)
    for w in case.windows(flights):
        if w.fault.kind == "gap":
            keep &= ~((t >= w.t0) & (t < w.t1))
    res = cbefore.StreamMonitor(profile).push_many(t[keep], rpm[keep], armed[keep])
    names = np.asarray(cbefore.STATE_NAMES)[np.asarray(res.state)]
    alerts = np.asarray(res.t)[np.isin(names, ("forecast", "loc"))]
    loc = flights[-1].loc_time_s
    assert loc is not None
    return [float(x) for x in alerts], starts[-1] + float(loc)


@pytest.mark.parametrize(
    "case",
    [
        c
        for c in CASES
        if c.mode == "proxy" and c.name.startswith(("drop 0", "gap", "ardupilot gap"))
    ],
)
def test_clean_chain_offline(
    profile: cbefore.Profile, profile_200: cbefore.Profile, case: Case
) -> None:
    """The chosen flights (and their gaps) raise no alert before the manoeuvre, one before LOC."""
    alerts, loc_t = _offline_alerts(profile_200 if case.style == "ardupilot" else profile, case)
    manoeuvre = chain_starts(case.flights())[-1] + MANOEUVRE_S
    assert alerts and manoeuvre < alerts[0] < loc_t - 0.2, (alerts[:3], manoeuvre, loc_t)


# ----------------------------------------------------------------------------- analysis
def _latency(states: list[dict[str, Any]], w: Window, reason: str) -> dict[str, Any]:
    """First degraded line caused by window ``w`` and its latency."""
    assert w.first_mono is not None, f"the fault {w.fault.label()} never acted"
    assert w.last_esc_before_mono is not None
    after = [e for e in states if e["mono"] > w.last_esc_before_mono and e["state"] == "degraded"]
    assert after, f"no degraded state after {w.fault.label()} at {w.t0:.2f}"
    ev = after[0]
    assert ev["reason"] == reason, ev
    out: dict[str, Any] = {"reason": ev["reason"], "alert": ev["alert"]}
    if reason == "gap":
        timer = ev["recv_mono"] is not None and ev["mono"] - ev["recv_mono"] > 0.005
        if timer:  # detected by the gap timer: both ends are the daemon's own clock
            out["local_ms"] = (ev["mono"] - ev["recv_mono"]) * 1e3
            out["by"] = "timer"
        else:  # detected by the first packet after the gap (shorter than the timer)
            out["local_ms"] = (ev["mono"] - w.last_esc_before_mono) * 1e3
            out["by"] = "packet"
        out["proxy_ms"] = (ev["mono"] - w.last_esc_before_mono) * 1e3
    else:
        assert w.first_sender_us is not None and ev["esc_time_us"] is not None
        out["sender_ms"] = (ev["esc_time_us"] - w.first_sender_us) / 1e3
        out["by"] = "rate check"
    # the states after it, degraded lines (reason changes within the fault) left out
    out["recovered"] = [
        e["state"] for e in states if e["mono"] > ev["mono"] and e["state"] != "degraded"
    ][:3]
    return out


def _analyse(
    case: Case,
    d: Daemon,
    fake: FakeAutopilot,
    flights: list[Flight],
    windows: list[Window],
    boot0: float,
) -> dict[str, Any]:
    events = read_event_log(d)
    states = [e for e in events if e["event"] == "state"]
    summary = events[-1]
    starts = chain_starts(flights)
    loc_start = starts[-1]
    manoeuvre = loc_start + MANOEUVRE_S
    loc_label = flights[-1].loc_time_s
    assert loc_label is not None
    loc_t = loc_start + float(loc_label)

    def ft(e: dict[str, Any]) -> float:
        return float(e["esc_time_us"]) / 1e6 - boot0  # the sender's raw stamp

    alerts = [e for e in states if e["state"] in ("forecast", "loc")]
    t_start = fake.stream_start_mono or 0.0  # before it: the first autopilot (restart case)
    false_nominal = [e for e in alerts if e["mono"] < t_start or ft(e) < loc_start]
    false_loc = [e for e in alerts if loc_start <= ft(e) < manoeuvre]
    true = [e for e in alerts if e["mono"] >= t_start and ft(e) >= manoeuvre]
    assert not false_nominal, ("false alerts in the nominal flight", false_nominal[:2])
    assert not false_loc, ("alerts before the manoeuvre", false_loc[:2])
    trace = [(e["state"], e["reason"], round(ft(e), 3), e["dt_loc"]) for e in states]
    assert true, ("no warning of the LOC flight", trace)
    assert true[0]["prev"] == "nominal", ("not healthy before the manoeuvre", trace)
    lead = loc_t - ft(true[0])
    assert lead > 0, ("warned after the LOC label", loc_t, trace)
    # the STATUSTEXT left with the decision: sent_mono - recv_mono is local processing time,
    # which at SPEED x would be inflated SPEED-fold if converted to flight time, so the lead of
    # the STATUSTEXT is the decision's lead minus the (unscaled) local latency
    sent = true[0].get("sent_mono")
    assert sent is not None and true[0]["alert"], true[0]
    st_lead = lead - (sent - true[0]["recv_mono"])
    assert st_lead > 0
    assert _loc_heard(fake), fake.statustexts()  # and the autopilot got it
    res: dict[str, Any] = {
        "false_alerts": len(false_nominal) + len(false_loc),
        "lead_s": lead,
        "first_alert": true[0]["state"],
        "statustext_lead_s": st_lead,
        "statustext_ms": (sent - true[0]["recv_mono"]) * 1e3,
        "lines": len(events),
        "states": len(states),
        "stream": summary["stream"],
        "bad_data": summary["counters"]["bad_data"],
        "ignored_system": summary["counters"]["ignored_system"],
        "degraded": [],
    }
    if case.degraded is not None:
        for w in windows:
            if w in windows[: len(flights) - 1]:
                continue  # the separators
            res["degraded"].append(_latency(states, w, case.degraded))
    hb = {int(r.msg.system_status) for r in fake.messages("HEARTBEAT")}
    res["heartbeat_status"] = sorted(hb)
    res["statustexts"] = sorted({text for _, _, text in fake.statustexts()})
    return res


def _stream(
    daemons: Callable[..., Daemon], profile_file: Path, case: Case
) -> tuple[Daemon, FakeAutopilot, list[Flight], list[Window], float, dict[str, Any]]:
    port = free_udp_port()
    d = daemons(f"udpin:127.0.0.1:{port}", "--profile", str(profile_file), *case.daemon_args)
    flights = case.flights()
    windows = case.windows(flights)
    proxy = FaultProxy(("127.0.0.1", port), windows, seed=7)
    extra: dict[str, Any] = {}
    others: list[FakeAutopilot] = []
    proxy.start()
    try:
        if case.mode == "restart":
            first = FakeAutopilot(
                [flights[0]], target=proxy.address, speed=case.speed, style=case.style
            )
            proxy.source = first
            first.start()
            others.append(first)
            wait_for(lambda: (first.flight_time(time.monotonic()) or 0.0) > 6.0, 40, "6 s")
            first.stop()  # reboot: new socket, sequence numbers and boot clock from zero
            stop_mono = time.monotonic()
            fake = FakeAutopilot(
                flights,
                target=proxy.address,
                speed=case.speed,
                boot_offset_s=1.0,
                style=case.style,
            )
            extra["restart_mono"] = stop_mono
            extra["first_last_esc"] = proxy._last_esc_mono
        else:
            fake = FakeAutopilot(flights, target=proxy.address, speed=case.speed, style=case.style)
        total = chain_starts(flights)[-1] + float(flights[-1].t_s[-1])
        if case.mode == "foreign":
            # its own process, so that it does not starve the real autopilot of the GIL
            code = INTRUDER.format(
                tests=str(Path(__file__).resolve().parent),
                seed=INTRUDER_SEED,
                port=port,
                dur=total / case.speed,
            )
            intruder = subprocess.Popen(
                [sys.executable, "-c", code],
                stdin=subprocess.PIPE,
                stdout=subprocess.PIPE,
                text=True,
            )
            extra["intruder"] = intruder
            # its import and flight simulation take seconds on a loaded machine: the stream
            # starts only once it is ready to intrude on all of it
            assert intruder.stdout is not None
            assert intruder.stdout.readline().strip() == "ready"
        proxy.source = fake
        fake.start()
        if case.mode == "foreign":
            wait_for(lambda: any(e["event"] == "vehicle" for e in d.events()), 30, "vehicle")
            assert intruder.stdin is not None
            intruder.stdin.write("go\n")
            intruder.stdin.flush()
        if case.mode == "freeze":
            # a CPU-starved or swapped-out daemon: the kernel queues (and, once its socket
            # buffer is full, drops) datagrams meanwhile
            extra["freezes"] = []
            for at, dur in FREEZES:
                wait_for(lambda at=at: (fake.flight_time(time.monotonic()) or 0.0) > at, 60, "t")
                d.proc.send_signal(signal.SIGSTOP)
                time.sleep(dur)
                d.proc.send_signal(signal.SIGCONT)
                extra["freezes"].append((dur, time.monotonic()))
        wait_for(fake.finished_stream.is_set, total / case.speed + 60, "the stream to finish")
        if case.mode == "foreign":
            # the intruder stops before the daemon, so every message it counts was sent to a
            # listening daemon (it started only once the real vehicle was found: under load
            # that is seconds late, and a fixed-length run outlasted the daemon)
            assert intruder.stdin is not None
            intruder.stdin.write("stop\n")
            intruder.stdin.flush()
        # every case ends in a LOC flight: let a daemon that lags behind a loaded machine
        # finish its backlog, so that its warning reaches the autopilot before the autopilot
        # stops listening (the assertions below then judge its timing in sender time)
        end = time.monotonic() + 15.0
        while time.monotonic() < end and not _loc_heard(fake):
            time.sleep(0.05)
        time.sleep(0.3)
        assert d.proc.poll() is None, "the daemon died"
    finally:
        fake_ref = locals().get("fake")
        for f in [*others, *([fake_ref] if fake_ref is not None else [])]:
            f.stop()
        proxy.stop()
    assert d.stop() == 0
    if "intruder" in extra:
        try:
            out, _ = extra["intruder"].communicate(timeout=30)
        finally:
            if extra["intruder"].poll() is None:
                extra["intruder"].kill()
                extra["intruder"].wait()
        extra["intruder_esc"], extra["intruder_requests"] = map(int, out.split())
    extra["proxy_counts"] = dict(proxy.counts)
    extra["sender_stalls"] = len(proxy.stalls)
    return d, fake, flights, windows, fake.stream_start_boot_s, extra


@pytest.mark.parametrize(
    "case",
    [pytest.param(c, marks=pytest.mark.slow) if c.name in SLOW else c for c in CASES],
    ids=[c.name.replace(" ", "_") for c in CASES],
)
def test_fault_on_live_path(
    daemons: Callable[..., Daemon], profile_file: Path, profile_file_200: Path, case: Case
) -> None:
    prof = profile_file_200 if case.style == "ardupilot" else profile_file
    d, fake, flights, windows, boot0, extra = _stream(daemons, prof, case)
    res = _analyse(case, d, fake, flights, windows, boot0)
    counts = extra["proxy_counts"]
    kinds = {f.kind for _, _, _, f in case.faults}
    for k in kinds - {"gap"}:
        if k != "drop" or any(f.p > 0 for _, _, _, f in case.faults):
            assert counts.get(k, 0) > 0, (k, counts)
    if "corrupt" in kinds:
        assert res["bad_data"] > 0
    if "dup" in kinds:
        assert res["stream"]["duplicates"] > 0
    if "reorder" in kinds:
        assert res["stream"]["out_of_order"] > 0
    for deg in res["degraded"]:
        if deg["reason"] == "gap":
            assert deg["local_ms"] < 100.0, deg  # daemon clock
        if "rate" in kinds:
            assert deg["sender_ms"] < 100.0, deg  # the drop window (docs/algorithm.md 8)
        assert "nominal" in deg["recovered"] or deg["recovered"][:1] == ["inactive"], json.dumps(
            res["degraded"]
        )
    if case.name == "gap 10 s accel":
        assert 5 in res["heartbeat_status"]  # MAV_STATE_CRITICAL while degraded
        assert "cbefore: degraded: telemetry gap" in res["statustexts"]
    if case.mode == "restart":
        events = d.events()
        assert events[-1]["assembler"]["clock_resets"] >= 1
        assert fake.requests, "the daemon did not request the stream again"
        states = [e for e in events if e["event"] == "state"]
        deg = [
            e for e in states if e["state"] == "degraded" and e["mono"] > extra["first_last_esc"]
        ]
        assert deg and deg[0]["reason"] == "gap"
        res["degraded"] = [
            {"reason": "gap", "local_ms": (deg[0]["mono"] - deg[0]["recv_mono"]) * 1e3}
        ]
        assert res["degraded"][0]["local_ms"] < 100.0
    if case.mode == "freeze":
        events = d.events()
        states = [e for e in events if e["event"] == "state"]
        rcvbuf = next(e.get("rcvbuf", 0) for e in events if e["event"] == "link" and e["up"])
        res["rcvbuf"] = rcvbuf
        res["freezes"] = []
        for dur, cont in extra["freezes"]:
            # what the daemon said within 0.2 s of waking up (local ms after SIGCONT)
            woke = [
                (e["state"], e["reason"], round((e["mono"] - cont) * 1e3, 1))
                for e in states
                if cont - 0.01 <= e["mono"] < cont + 0.2
            ]
            res["freezes"].append({"frozen_s": dur, "after": woke})
            if rcvbuf < UDP_RCVBUF_BYTES:
                # capped by net.core.rmem_max: datagrams were dropped meanwhile, and the
                # hole in sender time must be reported as soon as it is seen
                deg = [w for w in woke if w[0] == "degraded"]
                assert deg and deg[0][2] < 100.0, (dur, woke)
        if rcvbuf >= UDP_RCVBUF_BYTES:
            # the socket held everything: nothing lost, no gap but the flights' separator
            starts = chain_starts(flights)
            sent = sum(
                int(np.count_nonzero(s + f.t_s < nxt - SEPARATOR_S))
                for s, f, nxt in zip(starts, flights, [*starts[1:], math.inf], strict=True)
            )  # every sample but the separators' silences
            assert res["stream"]["accepted"] == sent, (res["stream"], sent)
            assert res["stream"]["gaps"] == len(flights) - 1, res["stream"]
    if case.mode == "foreign":
        assert extra["intruder_esc"] > 1000 and extra["intruder_requests"] == 0
        assert res["ignored_system"] > extra["intruder_esc"] // 2
        vehicles = [e for e in d.events() if e["event"] == "vehicle"]
        assert [v["sysid"] for v in vehicles] == [1]
    res["proxy"] = counts
    res["sender_stalls"] = extra["sender_stalls"]
    RESULTS[case.name] = res
    print(f"\nFI {case.name}: {json.dumps(res, default=str)}")
    assert math.isfinite(res["lead_s"])


def _rate_drop_latency(profile: cbefore.Profile, keep: tuple[int, int]) -> float:
    """Sender seconds from a rate drop at 3 s to the daemon core's degraded/too_slow."""
    flight = nominal_flight()
    core, msgs = core_with_vehicle(profile)
    next_tick, k = 0.0, 0
    for t, rpm in zip(flight.t_s, flight.rpm, strict=True):
        now = 1.0 + float(t)
        while next_tick <= now:
            core.on_timer(next_tick)
            next_tick += 0.01
        if t >= 3.0:
            num, den = keep
            k += 1
            if k * num // den == (k - 1) * num // den:
                continue
        for a in core.on_message(msgs.esc(100.0 + float(t), rpm), now):
            r = a.record if isinstance(a, Event) else {}
            if r.get("state") == "degraded" and r.get("reason") == "too_slow":
                return float(r["esc_time_us"]) / 1e6 - 103.0
    raise AssertionError("never too_slow")


@pytest.mark.parametrize(
    ("keep", "bound_s"),
    [
        # 500 -> 200 Hz: the 0.1 s drop window falls below 0.75 x 500 Hz after
        # (1 - 0.75) x 50 / (500 - 200) s = 42 ms
        ((2, 5), 50 * 0.25 / 300),
        # 500 -> 250 Hz: 0.25 x 50 / 250 = 50 ms
        ((1, 2), 50 * 0.25 / 250),
        # 500 -> 400 Hz is above the drop threshold: the 1 s window catches it after
        # (500 - 450) / (500 - 400) s = 0.5 s
        ((4, 5), 50 / 100),
    ],
)
def test_rate_drop_latency(profile: cbefore.Profile, keep: tuple[int, int], bound_s: float) -> None:
    """Sender seconds from a rate drop to the daemon core's degraded/too_slow line
    (deterministic, no I/O): the rule of docs/algorithm.md section 8."""
    assert _rate_drop_latency(profile, keep) == pytest.approx(bound_s, abs=0.005)


def test_rate_drop_to_200hz_degraded_within_100ms(profile: cbefore.Profile) -> None:
    """The issue's bound for the live 500 -> 200 Hz case (also measured through the proxy)."""
    assert _rate_drop_latency(profile, (2, 5)) <= 0.1
