"""Fault injection on the byte-stream links: TCP and serial (a pseudo-terminal).

The fake autopilot serves a nominal flight and a yaw-LOC flight (manoeuvre at 8 s) on TCP;
:class:`support.stream_proxy.StreamProxy` impairs the bytes and hands them to a real ``cbefore monitor``
subprocess over TCP (``tcp:127.0.0.1:PORT``) or a pty behind a stable device path (the daemon's
serial code: pyserial, EIO on unplug, reopen). Every case cuts the stream into random chunks
(frames split across reads). Each checks, like tests/test_fault_injection.py: the daemon keeps
running and exits 0 on SIGTERM, the event log lost no line, no forecast/LOC before the
manoeuvre, the LOC flight warned before its label from a ``nominal`` state, the STATUSTEXT reached
the autopilot; and per fault: corruption and byte loss counted as BAD_DATA, a stall or an unplug
reported degraded within 100 ms (daemon clock), an unplug reconnected.
"""

from __future__ import annotations

import json
import math
import signal
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest

from support.fake_autopilot import FakeAutopilot, free_tcp_port
from support.fault_proxy import Fault, Window
from support.flights import MANOEUVRE_S, SEPARATOR_S, chain_starts, loc_flight, nominal_flight
from support.harness import Daemon, read_event_log, wait_for
from support.stream_proxy import StreamProxy

SPEED = 6.0
ALWAYS = (0.0, 1e9)
RESULTS: dict[str, dict[str, Any]] = {}


@dataclass
class LinkCase:
    """``faults``: (flight index or None for the whole stream, t0, t1, fault)."""

    name: str
    mode: str  # tcp | serial
    faults: list[tuple[int | None, float, float, Fault]] = field(default_factory=list)

    def windows(self, starts: list[float]) -> list[Window]:
        out = [Window(s - SEPARATOR_S, s, Fault("gap")) for s in starts[1:]]
        for i, a, b, f in self.faults:
            base = 0.0 if i is None else starts[i]
            out.append(Window(base + a, base + b, f))
        return out


def _nominal_and_before_manoeuvre(f: Fault) -> list[tuple[int | None, float, float, Fault]]:
    return [(0, 1.0, 11.0, f), (1, 1.5, 3.5, f)]


CORRUPT = Fault("corrupt", p=1e-4)  # bit error rate of a noisy UART: ~1 % of frames
BYTE_DROP = Fault("drop", p=0.02, hi=40)  # overruns: a run of 1-40 bytes lost
CASES = [
    LinkCase("tcp split", "tcp"),
    LinkCase("tcp corrupt 1e-4/byte", "tcp", [(None, *ALWAYS, CORRUPT)]),
    LinkCase("tcp byte runs lost", "tcp", _nominal_and_before_manoeuvre(BYTE_DROP)),
    LinkCase(
        "tcp stalls 0.5 s (83 ms local)",
        "tcp",
        [(0, 3.0, 3.5, Fault("stall")), (0, 7.0, 7.5, Fault("stall"))],
    ),
    LinkCase("tcp reset mid-frame", "tcp", [(0, 2.0, 2.5, Fault("unplug"))]),
    LinkCase("serial split", "serial"),
    LinkCase(
        "serial corrupt + byte runs lost",
        "serial",
        [(None, *ALWAYS, CORRUPT), *_nominal_and_before_manoeuvre(BYTE_DROP)],
    ),
    LinkCase("serial unplug + replug", "serial", [(0, 2.0, 2.5, Fault("unplug"))]),
]


def _run_case(
    daemons: Callable[..., Daemon], profile_file: Path, case: LinkCase, tmp: Path
) -> tuple[Daemon, FakeAutopilot, StreamProxy, list[float]]:
    flights = [nominal_flight(), loc_flight()]
    starts = chain_starts(flights)
    port = free_tcp_port()
    fake = FakeAutopilot(flights, tcp_port=port, speed=SPEED).start()
    proxy = StreamProxy(
        port,
        case.windows(starts),
        fake,
        mode=case.mode,
        tmp=tmp,
        seed=3,
    ).start()
    d = daemons(proxy.connect, "--profile", str(profile_file))
    try:
        wait_for(fake.finished_stream.is_set, 90, "the end of the stream")
        time.sleep(0.5)
        assert d.proc.poll() is None, d.stderr()
        assert d.stop() == 0, d.stderr()
    finally:
        proxy.stop()
        fake.stop()
    return d, fake, proxy, starts


@pytest.mark.parametrize("case", CASES, ids=[c.name.replace(" ", "_") for c in CASES])
def test_byte_stream_link_faults(
    daemons: Callable[..., Daemon], profile_file: Path, case: LinkCase, tmp_path: Path
) -> None:
    d, fake, proxy, starts = _run_case(daemons, profile_file, case, tmp_path)
    events = read_event_log(d)  # no line lost, state chain intact
    states = [e for e in events if e["event"] == "state"]
    summary = events[-1]
    boot0 = fake.stream_start_boot_s

    def ft(e: dict[str, Any]) -> float:
        return float(e["esc_time_us"]) / 1e6 - boot0

    loc_start = starts[-1]
    manoeuvre = loc_start + MANOEUVRE_S
    loc_label = loc_flight().loc_time_s
    assert loc_label is not None
    loc_t = loc_start + float(loc_label)
    alerts = [e for e in states if e["state"] in ("forecast", "loc")]
    early = [e for e in alerts if e["esc_time_us"] is None or ft(e) < manoeuvre]
    assert not early, ("alerts before the manoeuvre", early[:2])
    trace = [(e["state"], e["reason"], e["esc_time_us"]) for e in states]
    assert alerts, ("no warning of the LOC flight", proxy.counts, trace, d.stderr()[-2000:])
    assert alerts[0]["prev"] == "nominal", trace
    lead = loc_t - ft(alerts[0])
    assert lead > 0, trace
    heard = [text for _, sev, text in fake.statustexts() if sev <= 4 and "LOC" in text]
    assert heard, fake.statustexts()

    kinds = {f.kind for _, _, _, f in case.faults}
    counters = summary["counters"]
    res: dict[str, Any] = {
        "lead_s": lead,
        "esc_messages": counters["esc_messages"],
        "bad_data": counters["bad_data"],
        "connects": summary["connects"],
        "proxy": proxy.counts,
        "states": len(states),
    }
    if kinds & {"corrupt", "drop"}:
        assert proxy.counts.get("corrupt", 0) + proxy.counts.get("drop", 0) > 0
        assert counters["bad_data"] > 0, counters
    if "stall" in kinds or "unplug" in kinds:
        # degraded within 100 ms of the fault's start, on the local monotonic clock
        latencies = []
        for kind, t0 in proxy.started:
            if kind not in ("stall", "unplug"):
                continue
            after = [e for e in states if e["mono"] > t0 and e["state"] == "degraded"]
            assert after, (kind, trace)
            latencies.append((kind, after[0]["reason"], (after[0]["mono"] - t0) * 1e3))
        res["degraded_ms"] = latencies
        expected = sum(1 for _, _, _, f in case.faults if f.kind in ("stall", "unplug"))
        assert len(latencies) == expected, latencies
        assert all(ms < 100.0 for _, _, ms in latencies), latencies
        # a closed link is told at once, not found later by the gap timer
        want = {"stall": "gap", "unplug": "link_lost"}
        assert all(reason == want[kind] for kind, reason, _ in latencies), latencies
    if "unplug" in kinds:
        assert summary["connects"] >= 2, summary
        links = [e for e in events if e["event"] == "link"]
        assert [e["up"] for e in links][:3] == [True, False, True], links
        assert "reconnecting" in d.stderr()
    RESULTS[case.name] = res
    print(f"\nLINK {case.name}: {json.dumps(res, default=str)}")
    assert math.isfinite(lead)


def test_serial_device_absent_at_start_is_waited_for(
    daemons: Callable[..., Daemon], profile_file: Path, tmp_path: Path
) -> None:
    """A USB adapter not plugged in yet at boot: the daemon retries instead of exiting."""
    dev = tmp_path / "ttyNOTYET"
    d = daemons(f"serial:{dev},921600", "--profile", str(profile_file))
    wait_for(lambda: d.stderr().count("cannot connect") >= 2, 20, "two connect attempts")
    assert d.proc.poll() is None, d.stderr()
    assert d.stop(signal.SIGTERM) == 0
    events = read_event_log(d)
    assert events[-1]["connects"] == 0
