"""An impairing UDP proxy between the fake autopilot and the daemon, for fault injection.

Every datagram from the autopilot (one MAVLink 2 frame in the PX4 style of
``support/fake_autopilot.py``) is placed on the *flight clock* of its source (ESC_STATUS by its own
``time_usec``, anything else by the time it arrives) and the faults whose window holds that
flight time are applied to it, in the order given:

* ``Fault("drop", p=0.3)``      drop with probability ``p``
* ``Fault("dup", p=0.2)``       send twice with probability ``p``
* ``Fault("reorder", p=0.2)``   hold back with probability ``p`` and send after the next one
* ``Fault("corrupt", p=0.05)``  flip 1-3 random bits anywhere in the frame (header included)
* ``Fault("delay", lo=0.02, hi=0.05)``  delay by U(lo, hi) s of local time, order kept (FIFO)
* ``Fault("gap")``              drop everything (HEARTBEAT too): the link is silent
* ``Fault("rate", keep=(2, 5))``  forward 2 of every 5 rotor-speed datagrams (500 Hz -> 200 Hz)

ArduPilot-style datagrams (ATTITUDE + ESC_TELEMETRY_1_TO_4, the ATTITUDE's ``time_boot_ms`` as
the clock) count as rotor-speed datagrams too (:func:`support.frames.esc_stamp_us`).

:attr:`FaultProxy.stalls` lists the silences longer than 40 ms of local time between ESC frames
outside any fault window: hiccups of the sending side (a loaded machine), not faults.
Replies of the daemon go back to the last autopilot address unchanged. :attr:`FaultProxy.log`
records, per fault window, when the fault first hit (local monotonic and sender time) and the
last ESC frame forwarded before it, so latencies can be measured against the daemon's log.
"""

from __future__ import annotations

import collections
import random
import select
import socket
import threading
import time
from dataclasses import dataclass, field
from typing import Any

from .frames import esc_stamp_us


@dataclass(frozen=True)
class Fault:
    """One impairment (see the module docstring)."""

    kind: str
    p: float = 0.0
    lo: float = 0.0
    hi: float = 0.0
    keep: tuple[int, int] = (1, 1)

    def label(self) -> str:
        if self.kind in ("drop", "dup", "reorder", "corrupt"):
            return f"{self.kind} {self.p:.0%}"
        if self.kind == "delay":
            return f"delay {self.lo * 1e3:.0f}-{self.hi * 1e3:.0f} ms"
        if self.kind == "rate":
            return f"rate x{self.keep[0]}/{self.keep[1]}"
        return self.kind


@dataclass
class Window:
    """``fault`` applies to frames with flight time in [t0, t1)."""

    t0: float
    t1: float
    fault: Fault
    first_mono: float | None = None  # local time the fault first acted on a frame
    first_sender_us: int | None = None  # sender stamp of the first ESC frame inside
    last_esc_before_mono: float | None = None  # last ESC frame forwarded before the window
    last_esc_before_us: int | None = None
    last_esc_inside_us: int | None = None
    frames: int = 0


@dataclass
class FaultProxy:
    """UDP proxy autopilot -> daemon applying :class:`Window` faults on the flight clock."""

    daemon: tuple[str, int]
    windows: list[Window] = field(default_factory=list)
    seed: int = 0
    source: Any = None  # the FakeAutopilot whose flight clock the windows use

    def __post_init__(self) -> None:
        self.rng = random.Random(self.seed)
        self.front = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.front.bind(("127.0.0.1", 0))
        self.back = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.back.bind(("127.0.0.1", 0))
        self.client: tuple[str, int] | None = None
        self.counts: collections.Counter[str] = collections.Counter()
        self._held: bytes | None = None
        self._queue: collections.deque[tuple[float, bytes]] = collections.deque()
        self._rate_k = 0
        self._last_esc_mono: float | None = None
        self._last_esc_us: int | None = None
        self.stalls: list[tuple[float, float]] = []  # (local time, silence s) outside faults
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="fault-proxy", daemon=True)

    @property
    def address(self) -> tuple[str, int]:
        a = self.front.getsockname()
        return str(a[0]), int(a[1])

    def start(self) -> FaultProxy:
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(5)
        self.front.close()
        self.back.close()

    # ------------------------------------------------------------------ faults
    def _flight_time(self, stamp_us: int | None, now: float) -> float | None:
        src = self.source
        if src is None or src.stream_start_mono is None:
            return None
        if stamp_us is not None:
            return stamp_us / 1e6 - float(src.stream_start_boot_s)
        return float(src.flight_time(now))

    def _emit(self, pkt: bytes, now: float, delay: float | None) -> None:
        if delay is not None or self._queue:
            last = self._queue[-1][0] if self._queue else now
            self._queue.append((max(last, now + (delay or 0.0)), pkt))
            return
        self.back.sendto(pkt, self.daemon)

    def _forward(self, data: bytes) -> None:
        now = time.monotonic()
        us = esc_stamp_us(data)
        ft = self._flight_time(us, now)
        active = [w for w in self.windows if ft is not None and w.t0 <= ft < w.t1]
        if us is not None:
            for w in self.windows:
                if ft is not None and ft < w.t0:
                    w.last_esc_before_mono = now
                    w.last_esc_before_us = us
        out = [data]
        delay: float | None = None
        for w in active:
            f = w.fault
            w.frames += 1
            hit = False
            if us is not None:
                w.last_esc_inside_us = us
            if f.kind == "gap":
                hit = True
                out = []
            elif f.kind == "rate":
                if us is not None:
                    num, den = f.keep
                    k = self._rate_k
                    self._rate_k += 1
                    if (k + 1) * num // den == k * num // den:
                        hit = True
                        out = []
            elif f.kind == "drop":
                if self.rng.random() < f.p:
                    hit = True
                    out = []
            elif f.kind == "dup":
                if self.rng.random() < f.p:
                    hit = True
                    out = out + out
            elif f.kind == "reorder":
                if self._held is None and out and self.rng.random() < f.p:
                    hit = True
                    self._held = out[0]
                    out = []
            elif f.kind == "corrupt":
                if out and self.rng.random() < f.p:
                    hit = True
                    b = bytearray(out[0])
                    for _ in range(self.rng.randint(1, 3)):
                        b[self.rng.randrange(len(b))] ^= 1 << self.rng.randrange(8)
                    out = [bytes(b), *out[1:]]
            elif f.kind == "delay":
                hit = True
                delay = self.rng.uniform(f.lo, f.hi)
            else:
                raise ValueError(f"unknown fault {f.kind!r}")
            if hit:
                self.counts[f.kind] += 1
                if w.first_mono is None:
                    w.first_mono = now
                    w.first_sender_us = us if us is not None else self._last_esc_us
            if not out:
                break
        for pkt in out:
            self._emit(pkt, now, delay)
        if out and self._held is not None:  # the held frame goes after the next one
            held, self._held = self._held, None
            self._emit(held, now, delay)
        if us is not None and out:
            if not active and self._last_esc_mono is not None and now - self._last_esc_mono > 0.04:
                self.stalls.append((now, now - self._last_esc_mono))  # the sender hiccupped
            self._last_esc_mono = now
            self._last_esc_us = us
        self.counts["forwarded"] += len(out)

    def _flush(self) -> float:
        now = time.monotonic()
        while self._queue and self._queue[0][0] <= now:
            self.back.sendto(self._queue.popleft()[1], self.daemon)
        return self._queue[0][0] - now if self._queue else 0.05

    def _run(self) -> None:
        while not self._stop.is_set():
            timeout = min(0.05, max(0.0, self._flush()))
            ready, _, _ = select.select([self.front, self.back], [], [], timeout)
            for s in ready:
                try:
                    data, addr = s.recvfrom(65536)
                except OSError:
                    continue
                if s is self.front:
                    self.client = addr
                    self._forward(data)
                elif self.client is not None:
                    self.front.sendto(data, self.client)
