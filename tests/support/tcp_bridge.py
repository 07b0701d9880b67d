"""A router-style TCP bridge for the ``tcpin`` tests: it connects to both ends.

:class:`TcpBridge` connects to the autopilot's TCP server and to the daemon's ``tcpin``
listener and pumps bytes both ways, the way mavlink-router does with a ``TcpEndpoint``;
:meth:`TcpBridge.cut` drops the daemon side for a while (a restarting router), bytes meanwhile
are lost.
"""

from __future__ import annotations

import contextlib
import select
import socket
import threading
import time

__all__ = ["TcpBridge"]


class TcpBridge:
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

    def start(self) -> TcpBridge:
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
