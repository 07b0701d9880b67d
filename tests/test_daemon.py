"""Tests of the real ``cbefore monitor`` (the core's decisions alone: tests/test_daemon_core.py).

The end-to-end tests run ``python -m cbefore monitor`` as a subprocess against
``tests/support/fake_autopilot.py`` (pymavlink, UDP/TCP on loopback, simulated flights, mostly
accelerated: sender timestamps advance at flight time while packets go out faster) and check
what comes back over the same link (STATUSTEXT, NAMED_VALUE_FLOAT, HEARTBEAT) and the event log.
The profile is :func:`support.flights.calibrated_profile` (the ``profile`` fixture).
"""

from __future__ import annotations

import random
import signal
import socket
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from cbefore.errors import ConfigError
from cbefore.sim import simulate
from support.fake_autopilot import FakeAutopilot, free_tcp_port, free_udp_port
from support.fault_proxy import Fault, FaultProxy, Window
from support.flights import LATE_MANOEUVRE, LAYOUT
from support.harness import Daemon, assert_warned_before_loc, play_out, wait_for
from support.tcp_bridge import TcpBridge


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
    # another gap, or too slow when the stream resumes in a burst after the silence, so only
    # the order of the recovery is asserted, and any extra degraded state must be one of these
    # two timing reasons (never what the drop/dup/reorder/corrupt faults would wrongly cause:
    # invalid input, a lost detector, a flat signal).
    assert names and names[0] == "inactive", names[:5]
    assert "warming_up" in names and "nominal" in names[names.index("warming_up") :], names
    extra = [e for e in after if e["state"] == "degraded"]
    assert all(e.get("reason") in ("gap", "too_slow") for e in extra), extra[:3]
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


def test_tcpin_listener_accepts_relistens_and_warns(
    daemons: Callable[..., Daemon], profile_file: Path, loc_flight: Any
) -> None:
    ap_port, d_port = free_tcp_port(), free_tcp_port()
    fake = FakeAutopilot([loc_flight], tcp_port=ap_port, speed=2.0).start()
    d = daemons(f"tcpin:127.0.0.1:{d_port}", "--profile", str(profile_file))
    wait_for(lambda: "connected: tcpin" in d.stderr(), 10, "the listener")
    bridge = TcpBridge(ap_port, d_port).start()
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
