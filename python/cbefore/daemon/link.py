"""MAVLink connection strings and pymavlink connections for the daemon.

:func:`parse_connect` checks a pymavlink-style connection string and makes listening sockets
default to loopback: ``udpin:14550``, ``udpin::14550`` and ``udp::14550`` bind 127.0.0.1; only an
explicit address binds elsewhere (``udpin:0.0.0.0:14550`` binds every interface, and
:attr:`LinkSpec.warning` says so). :class:`Link` opens the connection with cbefore's dialect
(ESC_STATUS #291) as component 191 and reads raw bytes without blocking; a TCP link that closes
or a serial device that goes away raises :class:`LinkClosed` so the runner can reconnect with
backoff.
"""

from __future__ import annotations

import contextlib
import errno
import ipaddress
import socket
import warnings
from dataclasses import dataclass
from typing import Any

from cbefore.errors import ConfigError
from cbefore.sources._dialect import LINK_DIALECT_NAME, load_link_dialect

__all__ = ["DEFAULT_CONNECT", "UDP_RCVBUF_BYTES", "Link", "LinkClosed", "LinkSpec", "parse_connect"]

#: Connection string when none is given: PX4/ArduPilot/mavlink-router forward here.
DEFAULT_CONNECT = "udpin:127.0.0.1:14550"
#: UDP receive buffer asked for: ~8 s of 500 Hz ESC telemetry, so that a daemon starved of CPU
#: for a moment (or swapped out) finds its datagrams queued, not dropped. The kernel caps it at
#: ``net.core.rmem_max`` (often 208 kB, ~0.5 s: raise it, docs/deployment.md).
UDP_RCVBUF_BYTES = 4 * 1024 * 1024
_LOOPBACK = "127.0.0.1"


class LinkClosed(Exception):
    """The link went away (TCP peer closed or reset)."""


@dataclass(frozen=True)
class LinkSpec:
    """A checked connection: ``kind`` udpin/udpout/tcp/tcpin/serial, pymavlink ``url``."""

    kind: str
    url: str
    host: str = ""
    port: int = 0
    baud: int = 921600
    warning: str | None = None

    @property
    def reconnects(self) -> bool:
        """Whether the runner reopens this link when it closes or cannot be opened: a TCP
        client (the peer restarted), a TCP listener whose client went away (listen again) and
        a serial device (a USB adapter re-plugged, or not there yet at boot)."""
        return self.kind in ("tcp", "tcpin", "serial")


def _split_host_port(rest: str, what: str) -> tuple[str, int]:
    if rest.count(":") == 0:
        host, port_s = "", rest
    else:
        host, _, port_s = rest.rpartition(":")
    try:
        port = int(port_s)
    except ValueError as e:
        raise ConfigError(f"{what}: port must be a number, got {port_s!r}") from e
    if not 0 < port < 65536:
        raise ConfigError(f"{what}: port {port} out of range")
    return host, port


def _exposed(host: str) -> bool:
    try:
        return not ipaddress.ip_address(host).is_loopback
    except ValueError:
        return host not in ("localhost",)


def parse_connect(url: str, baud: int = 921600) -> LinkSpec:
    """Checks ``url`` (pymavlink syntax) and applies the loopback default of listeners."""
    u = url.strip()
    if not u:
        raise ConfigError("--connect is empty")
    if u.startswith("/dev/") or u.startswith("serial:") or u.upper().startswith("COM"):
        dev = u.removeprefix("serial:")
        for sep in (",", ":"):
            if sep in dev:
                dev, _, b = dev.rpartition(sep)
                try:
                    baud = int(b)
                except ValueError as e:
                    raise ConfigError(f"--connect {url}: baud must be a number, got {b!r}") from e
                break
        if baud <= 0:
            raise ConfigError(f"--connect {url}: baud must be positive")
        return LinkSpec("serial", dev, baud=baud)
    scheme, sep, rest = u.partition(":")
    if not sep:
        raise ConfigError(
            f"--connect {url!r}: expected udpin:HOST:PORT, udpout:HOST:PORT, tcp:HOST:PORT, "
            "tcpin:HOST:PORT or a serial device (/dev/ttyACM0,921600)"
        )
    scheme = scheme.lower()
    if scheme == "udp":
        scheme = "udpin"
    if scheme not in ("udpin", "udpout", "tcp", "tcpin"):
        raise ConfigError(f"--connect {url!r}: unsupported scheme {scheme!r}")
    host, port = _split_host_port(rest, f"--connect {url}")
    listener = scheme in ("udpin", "tcpin")
    warning = None
    if not host:
        host = _LOOPBACK
    if listener and _exposed(host):
        warning = (
            f"listening on {host}:{port}, reachable beyond this machine: anyone who can reach "
            "it can feed the monitor and receive its alerts (consider --signing-key and a "
            "firewall; the default is loopback)"
        )
    return LinkSpec(scheme, f"{scheme}:{host}:{port}", host, port, baud, warning)


class Link:
    """A pymavlink connection opened with cbefore's dialect, read without blocking."""

    def __init__(
        self,
        spec: LinkSpec,
        source_system: int,
        source_component: int,
        udp_rcvbuf: int = UDP_RCVBUF_BYTES,
    ) -> None:
        self.spec = spec
        load_link_dialect()  # registers its module for mavutil, sets MAVLINK20
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", DeprecationWarning)
            from pymavlink import mavutil

            self.conn: Any = mavutil.mavlink_connection(
                spec.url,
                baud=spec.baud,
                dialect=LINK_DIALECT_NAME,
                source_system=source_system,
                source_component=source_component,
                retries=0,
                udp_timeout=10,
                robust_parsing=True,
                autoreconnect=False,
            )
        self.conn.mav.robust_parsing = True
        self.mav: Any = self.conn.mav
        #: Receive buffer the kernel granted (bytes, as it reports it; UDP only, else None).
        self.rcvbuf: int | None = None
        if spec.kind in ("udpin", "udpout"):
            sock = self.conn.port
            with contextlib.suppress(OSError):
                sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, udp_rcvbuf)
            self.rcvbuf = int(sock.getsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF))

    def fileno(self) -> int:
        """File descriptor for select() (a TCP listener's own socket until a client comes)."""
        port = self.conn.port
        if port is None and self.spec.kind == "tcpin":
            return int(self.conn.listen.fileno())
        return int(port.fileno())

    def _accept(self) -> None:
        """tcpin: takes the waiting client, if any. pymavlink's own accept runs inside its
        recv(), which this class bypasses; its write() then uses the accepted socket."""
        try:
            sock, _ = self.conn.listen.accept()
        except (BlockingIOError, InterruptedError):
            return
        except OSError as e:
            raise LinkClosed(f"listener: {e}") from e
        sock.setblocking(False)
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self.conn.port = sock
        self.conn.fd = sock.fileno()

    def read(self) -> bytes:
        """Bytes available now (b"" when none); raises :class:`LinkClosed` when a TCP peer
        closed or a serial device went away."""
        kind = self.spec.kind
        if kind == "tcpin" and self.conn.port is None:
            self._accept()
            return b""
        if kind in ("tcp", "tcpin"):
            try:
                data: bytes = self.conn.port.recv(65536)
            except BlockingIOError:
                return b""
            except OSError as e:
                if e.errno in (errno.EAGAIN, errno.EWOULDBLOCK):
                    return b""
                raise LinkClosed(str(e)) from e
            if not data:
                raise LinkClosed("connection closed by peer")
            return data
        if kind == "serial":
            port = self.conn.port
            try:
                n = max(1, int(port.in_waiting))
                return bytes(port.read(n))
            except OSError as e:  # serial.SerialException is an OSError: device gone
                raise LinkClosed(f"serial device: {e}") from e
        raw = self.conn.recv(65536)
        return raw if isinstance(raw, bytes) else bytes(raw, "latin-1") if raw else b""

    def parse(self, data: bytes) -> list[Any]:
        """Decoded messages of ``data`` (corrupt frames come back as BAD_DATA)."""
        try:
            msgs = self.mav.parse_buffer(data)
        except Exception:  # pymavlink raises MAVError/struct.error on some corrupt input
            return []
        return list(msgs) if msgs else []

    def close(self) -> None:
        """Closes the connection (errors ignored)."""
        with contextlib.suppress(OSError):
            self.conn.close()
