"""The daemon's I/O loop: select on the link, feed :class:`DaemonCore`, carry out its actions.

One thread. Each pass waits for the link until the next timer tick (``config.tick_s``), drains
every datagram/byte chunk that is already there (so the gap timer never fires while data sits in
the socket), then runs the timer. Received bytes are decoded with pymavlink's parser
(``robust_parsing``: garbage becomes BAD_DATA and is counted). A TCP link that closes and a
serial device that disappears (or is not there yet) are reopened with exponential backoff (0.5 s
doubling to 5 s) while the core keeps running its timers (the state goes to degraded/link_lost). SIGINT and SIGTERM end the loop; the event log gets a summary
line, is flushed and synced, and the process exits 0.
"""

from __future__ import annotations

import gc
import math
import select
import signal
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from types import FrameType
from typing import Any

import cbefore
from cbefore import mavlink_ids as mav
from cbefore.daemon.actions import Action, Event, Fatal, Notice, StatusText
from cbefore.daemon.config import DaemonConfig, DaemonConfigError, check_range
from cbefore.daemon.core import DaemonCore
from cbefore.daemon.events import EventLog, summary_record
from cbefore.daemon.link import UDP_RCVBUF_BYTES, Link, LinkClosed, LinkSpec
from cbefore.daemon.wire import send_action
from cbefore.errors import ConfigError

__all__ = ["LatencyHistogram", "RunnerOptions", "run_daemon"]


class LatencyHistogram:
    """Fixed-size histogram of latencies (1 us bins up to 20 ms, then one overflow bin)."""

    def __init__(self, max_us: int = 20_000) -> None:
        self.counts = [0] * (max_us + 1)
        self.n = 0
        self.max_us = max_us
        self.worst_us = 0

    def add(self, seconds: float) -> None:
        """Adds one latency."""
        us = max(0, int(seconds * 1e6))
        self.worst_us = max(self.worst_us, us)
        self.counts[min(us, self.max_us)] += 1
        self.n += 1

    def percentile(self, q: float) -> float | None:
        """The ``q``-th percentile in microseconds (None when empty)."""
        if self.n == 0:
            return None
        rank = math.ceil(q / 100.0 * self.n)
        acc = 0
        for us, c in enumerate(self.counts):
            acc += c
            if acc >= rank:
                return float(us)
        return float(self.max_us)


@dataclass(kw_only=True)
class RunnerOptions:
    """What :func:`run_daemon` needs besides the profile, checked at construction
    (:class:`~cbefore.daemon.config.DaemonConfigError` names a bad field)."""

    spec: LinkSpec
    #: Event log path (JSON lines appended), None for none.
    events: str | None = None
    #: System id of what the daemon sends, 1..255 (None: the autopilot's).
    source_system: int | None = None
    #: MAVLink 2 signing key, 32 bytes (None: nothing is signed).
    signing_key: bytes | None = None
    #: Signing link id, 0..255.
    signing_link_id: int = 0
    #: With a signing key: drop incoming messages that are not signed with it (pymavlink drops
    #: badly signed ones whenever signing is set up).
    require_signed: bool = False
    config: DaemonConfig | None = None
    #: Stop after this many seconds, > 0 (None: run until SIGINT/SIGTERM).
    max_runtime_s: float | None = None
    #: UDP receive buffer asked of the kernel, 4096..268435456 bytes.
    udp_rcvbuf: int = UDP_RCVBUF_BYTES

    def __post_init__(self) -> None:
        for name, value, lo in (
            ("source_system", self.source_system, 1),
            ("signing_link_id", self.signing_link_id, 0),
        ):
            if value is not None and not lo <= value <= 255:
                raise DaemonConfigError(name, f"{name} must be {lo}..255, got {value}")
        if self.signing_key is not None and len(self.signing_key) != 32:
            raise DaemonConfigError("signing_key", "signing_key must be 32 bytes")
        if self.require_signed and self.signing_key is None:
            raise DaemonConfigError("require_signed", "require_signed needs a signing key")
        if self.max_runtime_s is not None:
            check_range("max_runtime_s", self.max_runtime_s, 0.0, math.inf, "s")
        if not 4096 <= self.udp_rcvbuf <= 256 << 20:
            raise DaemonConfigError(
                "udp_rcvbuf", f"udp_rcvbuf must be 4096..268435456 bytes, got {self.udp_rcvbuf}"
            )


class _Stop:
    def __init__(self) -> None:
        self.requested = False
        self.signal: int | None = None

    def __call__(self, signum: int, frame: FrameType | None) -> None:
        self.requested = True
        self.signal = signum


def _log(text: str) -> None:
    print(f"cbefore monitor: {text}", file=sys.stderr, flush=True)


class _Runner:
    def __init__(self, profile: cbefore.Profile, opts: RunnerOptions) -> None:
        self.opts = opts
        self.config = opts.config or DaemonConfig()
        self.start = time.monotonic()
        self.core = DaemonCore(profile, self.config, self.start)
        self.events = EventLog(opts.events)
        self.link: Link | None = None
        self.latency = LatencyHistogram()
        self.last_sent_mono: float | None = None
        self.backoff_s = 0.5
        self.next_connect = self.start
        self.connects = 0
        self.bytes_in = 0

    # ------------------------------------------------------------------------ link
    def _source_system(self) -> int:
        if self.opts.source_system is not None:
            return self.opts.source_system
        if self.core.vehicle is not None:
            return self.core.vehicle.sysid
        return 1

    def _open(self, now: float) -> None:
        try:
            link = Link(
                self.opts.spec,
                self._source_system(),
                mav.MAV_COMP_ID_ONBOARD_COMPUTER,
                udp_rcvbuf=self.opts.udp_rcvbuf,
            )
        except (OSError, ConnectionError) as e:
            if not self.opts.spec.reconnects:
                raise
            _log(f"cannot connect to {self.opts.spec.url}: {e}; retry in {self.backoff_s:.1f} s")
            self.next_connect = now + self.backoff_s
            self.backoff_s = min(self.backoff_s * 2.0, 5.0)
            return
        if self.opts.signing_key is not None:
            link.conn.setup_signing(
                self.opts.signing_key,
                sign_outgoing=True,
                allow_unsigned_callback=_reject_unsigned
                if self.opts.require_signed
                else _allow_unsigned,
                link_id=self.opts.signing_link_id,
            )
        self.link = link
        self.connects += 1
        self.backoff_s = 0.5
        _log(f"connected: {self.opts.spec.url}")
        rec: dict[str, Any] = {"event": "link", "mono": now, "up": True, "connect": self.connects}
        if link.rcvbuf is not None:
            rec["rcvbuf"] = link.rcvbuf
            # Linux reports twice what it keeps for data; below the request, rmem_max capped it
            if link.rcvbuf < self.opts.udp_rcvbuf:
                _log(
                    f"UDP receive buffer {link.rcvbuf // 1024} kB, asked "
                    f"{self.opts.udp_rcvbuf // 1024} kB: the kernel capped it, so a CPU stall "
                    "drops telemetry sooner; raise net.core.rmem_max (docs/deployment.md)"
                )
        self.events.write(rec)
        self.execute(self.core.on_link_opened(now))

    def _drop_link(self, now: float, why: str) -> None:
        if self.link is not None:
            self.link.close()
        self.link = None
        _log(f"link closed ({why}); reconnecting in {self.backoff_s:.1f} s")
        self.events.write({"event": "link", "mono": now, "up": False, "why": why})
        self.execute(self.core.on_link_closed(now))
        self.next_connect = now + self.backoff_s
        self.backoff_s = min(self.backoff_s * 2.0, 5.0)

    # --------------------------------------------------------------------- actions
    def execute(self, actions: list[Action]) -> None:
        link = self.link
        for a in actions:
            if isinstance(a, Event):
                if a.record.get("alert") is not None and self.last_sent_mono is not None:
                    a.record["sent_mono"] = self.last_sent_mono
                self.events.write(a.record)
            elif isinstance(a, Notice):
                _log(a.text)
            elif isinstance(a, Fatal):
                raise ConfigError(a.text)
            elif link is not None:
                self._send(link, a)

    def _send(self, link: Link, a: Action) -> None:
        out = link.mav
        v = self.core.vehicle
        if v is not None and self.opts.source_system is None:
            out.srcSystem = v.sysid
        try:
            ms = int((time.monotonic() - self.start) * 1000)
            if send_action(out, a, ms) and isinstance(a, StatusText):
                self.last_sent_mono = time.monotonic()
        except OSError as e:
            if self.opts.spec.reconnects:
                raise LinkClosed(str(e)) from e

    # ------------------------------------------------------------------------ loop
    def run(self, stop: _Stop) -> int:
        cfg = self.config
        spec = self.opts.spec
        if spec.warning:
            _log(f"WARNING: {spec.warning}")
        self.events.write(
            {
                "event": "start",
                "mono": self.start,
                "connect": spec.url,
                "profile": self.core.profile.name,
                "rate_hz": self.core.profile.sample_rate_hz,
                "signals": self.core.profile.signals,
                "layout": self.core.profile.layout.name,
                "version": cbefore.__version__,
            }
        )
        _log(
            f"profile {self.core.profile.name!r} needs rotor speeds at "
            f">= {self.core.stream.required_rate_hz:.0f} Hz; waiting for the autopilot "
            f"HEARTBEAT on {spec.url}"
        )
        next_tick = time.monotonic()
        deadline = (
            self.start + self.opts.max_runtime_s if self.opts.max_runtime_s is not None else None
        )
        try:
            while not stop.requested:
                now = time.monotonic()
                if deadline is not None and now >= deadline:
                    break
                if self.link is None and now >= self.next_connect:
                    self._open(now)
                timeout = max(0.0, next_tick - now)
                if self.link is None:
                    time.sleep(min(timeout, cfg.tick_s))
                else:
                    try:
                        self._wait_and_read(timeout)
                    except LinkClosed as e:
                        self._drop_link(time.monotonic(), str(e))
                now = time.monotonic()
                if now >= next_tick:
                    next_tick = max(next_tick + cfg.tick_s, now)
                    try:
                        self.execute(self.core.on_timer(now))
                    except LinkClosed as e:
                        self._drop_link(now, str(e))
        finally:
            self._finish(stop)
        return 0

    def _wait_and_read(self, timeout: float) -> None:
        link = self.link
        assert link is not None
        fd = link.fileno()
        ready, _, _ = select.select([fd], [], [], timeout)
        if not ready:
            return
        for _ in range(256):  # drain what is there, bounded per pass
            data = link.read()
            if not data:
                return
            recv = time.monotonic()
            self.bytes_in += len(data)
            esc_before = self.core.counters["esc_messages"]
            for msg in link.parse(data):
                self.execute(self.core.on_message(msg, recv))
            if self.core.counters["esc_messages"] != esc_before:
                self.latency.add(time.monotonic() - recv)
            ready, _, _ = select.select([fd], [], [], 0.0)
            if not ready:
                return

    def _finish(self, stop: _Stop) -> None:
        now = time.monotonic()
        summary = summary_record(self.core)
        summary.update(
            {
                "event": "summary",
                "mono": now,
                "uptime_s": now - self.start,
                "signal": stop.signal,
                "connects": self.connects,
                "bytes_in": self.bytes_in,
                "processing_latency_us": {
                    "n": self.latency.n,
                    "p50": self.latency.percentile(50),
                    "p99": self.latency.percentile(99),
                    "max": self.latency.worst_us,
                },
            }
        )
        self.events.write(summary)
        self.events.close()
        if self.link is not None:
            self.link.close()
        lat = summary["processing_latency_us"]
        _log(
            f"stopped after {summary['uptime_s']:.1f} s: {summary['counters']['vectors']} "
            f"rotor-speed vectors, state {summary['state']}, processing latency p50 "
            f"{lat['p50']} us p99 {lat['p99']} us"
        )


def _allow_unsigned(mav: Any, msg_id: int) -> bool:
    """Incoming traffic may be unsigned (the autopilot link usually is); outgoing is signed."""
    return True


def _reject_unsigned(mav: Any, msg_id: int) -> bool:
    """``--require-signed``: only messages signed with the key are accepted."""
    return False


def run_daemon(
    profile: cbefore.Profile,
    opts: RunnerOptions,
    install_signals: bool = True,
    on_ready: Callable[[], None] | None = None,
) -> int:
    """Runs the daemon until SIGINT/SIGTERM (or ``opts.max_runtime_s``); returns 0."""
    stop = _Stop()
    old: list[tuple[signal.Signals, Any]] = []
    if install_signals:
        for s in (signal.SIGINT, signal.SIGTERM):
            old.append((s, signal.signal(s, stop)))
    try:
        runner = _Runner(profile, opts)
        gc.collect()
        gc.freeze()  # start-up objects (numpy, pymavlink, dialect) leave the GC's scans
        if on_ready is not None:
            on_ready()
        return runner.run(stop)
    finally:
        for s, h in old:
            signal.signal(s, h)
