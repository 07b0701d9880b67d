"""An impairing byte-stream proxy for the daemon's TCP and serial links.

The fake autopilot serves its MAVLink stream on TCP (``FakeAutopilot(tcp_port=...)``); the
proxy reads it as a client and hands it to the daemon either on a TCP port the daemon connects
to (``tcp:127.0.0.1:PORT``) or on a pseudo-terminal (``/dev/pts/N`` behind a stable symlink, the
daemon's serial path: pyserial, ``in_waiting``, EIO on unplug). Byte streams have no packets,
so the faults are byte-level. They are placed on the flight clock of the data itself: the proxy
splits the (clean) upstream into frames and takes the flight time from each ESC_STATUS stamp, so a
fake autopilot that falls behind the wall clock under load still gets its faults where the test
put them:

* always: the stream is cut into chunks of 1..``max_chunk`` bytes at random (frames split
  across reads, several frames in one read);
* ``Fault("corrupt", p=...)``  flip one random bit of each byte with probability ``p``;
* ``Fault("drop", p=..., hi=n)``  drop a run of 1..n bytes at each chunk with probability ``p``
  (a UART overrun, a serial-to-TCP bridge losing bytes);
* ``Fault("gap")``            drop every byte in the window (mid-frame at both ends);
* ``Fault("stall")``          hold everything for the window (a TCP retransmission stall, a
  blocked USB endpoint), then deliver it in one burst;
* ``Fault("unplug")``         at the window's start close the daemon's side (TCP: the socket,
  mid-frame; serial: the pty, whose slave then reads EIO like an unplugged USB adapter), drop
  the stream for the window, then offer a new connection (TCP: accept again; serial: a new pty
  behind the same symlink).

Bytes from the daemon go to the autopilot unchanged. :attr:`StreamProxy.counts` counts what
each fault did (``lost_no_reader``: bytes while the daemon had no connection);
:attr:`StreamProxy.started` holds (kind, local monotonic time) of each window's first
activation, the reference for latencies (for an unplug: the moment just before the close).
"""

from __future__ import annotations

import contextlib
import os
import random
import select
import socket
import threading
import time
import tty
from pathlib import Path
from typing import Any

from .fault_proxy import Fault, Window
from .frames import esc_stamp_us, split_frames


class StreamProxy:
    """Autopilot TCP server -> impaired bytes -> daemon on TCP (``mode="tcp"``) or a pty."""

    def __init__(
        self,
        upstream_port: int,
        windows: list[Window],
        source: Any,
        *,
        mode: str,
        tmp: Path,
        seed: int = 0,
        max_chunk: int = 300,
    ) -> None:
        if mode not in ("tcp", "serial"):
            raise ValueError(mode)
        self.upstream_port = upstream_port
        self.windows = windows
        self.source = source  # the FakeAutopilot: its stream start maps stamps to flight time
        self._t: float | None = None  # flight time of the last ESC frame read from upstream
        self._up_buf = bytearray()
        self.mode = mode
        self.rng = random.Random(seed)
        self.max_chunk = max_chunk
        self.counts: dict[str, int] = {}
        self.started: list[tuple[str, float]] = []
        self._seen: set[int] = set()
        self.bytes_out = 0
        self._stop = threading.Event()
        self._up: socket.socket | None = None
        self._held = bytearray()
        self._unplugged_window: Window | None = None
        # daemon side
        self._listen: socket.socket | None = None
        self._down: socket.socket | None = None
        self._master: int | None = None
        self._slave: int | None = None
        self.device = tmp / "ttyCBEFORE0"
        if mode == "tcp":
            srv = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
            srv.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            srv.bind(("127.0.0.1", 0))
            srv.listen(1)
            self._listen = srv
        else:
            self._new_pty()
        self._thread = threading.Thread(target=self._run, name="stream-proxy", daemon=True)

    @property
    def connect(self) -> str:
        """The daemon's ``--connect``."""
        if self.mode == "tcp":
            assert self._listen is not None
            return f"tcp:127.0.0.1:{self._listen.getsockname()[1]}"
        return f"serial:{self.device},921600"

    def start(self) -> StreamProxy:
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(5.0)
        self._close_down()
        for s in (self._up, self._listen):
            if s is not None:
                s.close()

    # ---------------------------------------------------------------- daemon side
    def _new_pty(self) -> None:
        master, slave = os.openpty()
        tty.setraw(slave)  # no echo, no line discipline before pyserial configures it
        os.set_blocking(master, False)
        self._master, self._slave = master, slave
        tmp_link = self.device.with_suffix(".new")
        with contextlib.suppress(FileNotFoundError):
            tmp_link.unlink()
        tmp_link.symlink_to(os.ttyname(slave))
        tmp_link.replace(self.device)

    def _close_down(self) -> None:
        if self._down is not None:
            self._down.close()
            self._down = None
        for fd in (self._master, self._slave):
            if fd is not None:
                with contextlib.suppress(OSError):
                    os.close(fd)
        self._master = self._slave = None

    def _down_ready(self) -> bool:
        return self._down is not None or self._master is not None

    def _write_down(self, data: bytes) -> None:
        try:
            if self._down is not None:
                self._down.sendall(data)
            elif self._master is not None:
                view = memoryview(data)
                while view:
                    try:
                        n = os.write(self._master, view)
                    except BlockingIOError:
                        # nobody reads the device (daemon not (re)opened yet): a UART's
                        # bytes are lost the same way
                        self._inc("pty_full_bytes", len(view))
                        break
                    view = view[n:]
            else:
                return
            self.bytes_out += len(data)
        except OSError:
            self._inc("write_error")

    # --------------------------------------------------------------------- faults
    def _inc(self, k: str, n: int = 1) -> None:
        self.counts[k] = self.counts.get(k, 0) + n

    def _active(self, t: float | None) -> list[Fault]:
        if t is None:
            return []
        out = []
        for i, w in enumerate(self.windows):
            if w.t0 <= t < w.t1:
                out.append(w.fault)
                if w.fault.kind != "unplug":  # an unplug starts when _unplug closes
                    self._first_activation(i)
        return out

    def _first_activation(self, i: int) -> None:
        """Records window ``i``'s start time once."""
        if i not in self._seen:
            self._seen.add(i)
            self.started.append((self.windows[i].fault.kind, time.monotonic()))

    def _due_unplug(self, t: float | None) -> int | None:
        """Index of the unplug window that starts at ``t`` and has not acted yet."""
        if t is None or self._unplugged_window is not None:
            return None
        for i, w in enumerate(self.windows):
            if w.fault.kind == "unplug" and w.t0 <= t < w.t1 and i not in self._seen:
                return i
        return None

    def _unplug(self, i: int) -> None:
        # the reference time is taken just before the close: taken after it, the thread could
        # lose the CPU in between, the daemon's link_lost then predated the reference and the
        # test saw only a later state (the CI flake of docs/reliability.md)
        self._first_activation(i)
        self._unplugged_window = self.windows[i]
        if self.mode == "tcp" and self._down is not None:
            # RST, not FIN (linger 0); the last chunk sent usually ended mid-frame
            self._down.setsockopt(
                socket.SOL_SOCKET, socket.SO_LINGER, b"\x01\x00\x00\x00\x00\x00\x00\x00"
            )
        self._close_down()
        self._inc("unplug")

    def _replug_check(self, t: float | None) -> None:
        w = self._unplugged_window
        if w is not None and t is not None and t >= w.t1:
            self._unplugged_window = None
            if self.mode == "serial":
                self._new_pty()

    def _impair(self, data: bytes, faults: list[Fault]) -> bytes:
        out = bytearray(data)
        for f in faults:
            if f.kind == "corrupt":
                for i in range(len(out)):
                    if self.rng.random() < f.p:
                        out[i] ^= 1 << self.rng.randrange(8)
                        self._inc("corrupt")
            elif f.kind == "drop" and out and self.rng.random() < f.p:
                n = self.rng.randint(1, max(1, int(f.hi)))
                i = self.rng.randrange(len(out))
                del out[i : i + n]
                self._inc("drop", 1)
        return bytes(out)

    # ----------------------------------------------------------------------- loop
    def _run(self) -> None:
        up = socket.create_connection(("127.0.0.1", self.upstream_port), timeout=5.0)
        up.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        up.setblocking(False)
        self._up = up
        while not self._stop.is_set():
            rd: list[int] = [up.fileno()]
            if self._listen is not None and self._down is None and self._unplugged_window is None:
                rd.append(self._listen.fileno())
            if self._down is not None:
                rd.append(self._down.fileno())
            if self._master is not None:
                rd.append(self._master)
            ready, _, _ = select.select(rd, [], [], 0.005)
            for fd in ready:
                if self._listen is not None and fd == self._listen.fileno():
                    conn, _ = self._listen.accept()
                    conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
                    self._down = conn
                elif fd == up.fileno():
                    self._from_autopilot(up)
                else:
                    self._from_daemon(fd, up)

    def _from_autopilot(self, up: socket.socket) -> None:
        try:
            data = up.recv(65536)
        except BlockingIOError:
            return
        if not data:
            self._stop.set()
            return
        self._up_buf += data
        out = bytearray()  # frames to deliver, impaired per run of frames under the same faults
        out_faults: list[Fault] = []
        for frame in split_frames(self._up_buf):  # the fake autopilot's stream is clean
            stamp = esc_stamp_us(frame)
            if stamp is not None and self.source.stream_start_mono is not None:
                self._t = stamp / 1e6 - float(self.source.stream_start_boot_s)
            self._replug_check(self._t)
            due = self._due_unplug(self._t)
            if due is not None:
                self._deliver(out, out_faults)  # what came before the unplug still arrives
                out, out_faults = bytearray(), []
                self._unplug(due)
            faults = self._active(self._t)
            if self._unplugged_window is not None or not self._down_ready():
                self._inc("lost_no_reader", len(frame))
                continue
            if any(f.kind == "gap" for f in faults):
                self._inc("gap_bytes", len(frame))
                continue
            if any(f.kind == "stall" for f in faults):
                self._held += frame
                continue
            if self._held:  # the stall is over: its burst goes first, in order
                self._deliver(out, out_faults)
                out, out_faults = bytearray(), []
                self._release_held()
            if faults != out_faults:
                self._deliver(out, out_faults)
                out, out_faults = bytearray(), faults
            out += frame
        self._deliver(out, out_faults)

    def _deliver(self, data: bytes | bytearray, faults: list[Fault]) -> None:
        if data:
            self._send_chunks(self._impair(bytes(data), faults))

    def _release_held(self) -> None:
        self._inc("stall_burst_bytes", len(self._held))
        self._send_chunks(bytes(self._held))
        self._held.clear()

    def _send_chunks(self, data: bytes) -> None:
        i = 0
        while i < len(data):
            n = self.rng.randint(1, self.max_chunk)
            self._write_down(data[i : i + n])
            i += n

    def _from_daemon(self, fd: int, up: socket.socket) -> None:
        try:
            if self._down is not None and fd == self._down.fileno():
                data = self._down.recv(65536)
                if not data:
                    self._down.close()
                    self._down = None
                    return
            else:
                data = os.read(fd, 65536)
        except (BlockingIOError, InterruptedError):
            return
        except OSError:  # EIO: the daemon closed its side of the pty
            return
        with contextlib.suppress(OSError):
            up.sendall(data)
