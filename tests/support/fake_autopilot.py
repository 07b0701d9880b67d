"""A fake autopilot for the daemon tests and the latency benchmark, written with pymavlink.

It streams simulated flights (:func:`cbefore.sim.simulate`) over UDP (or as a TCP server) on
loopback, the way PX4 or ArduPilot would:

* ``style="px4"``: HEARTBEAT (MAV_AUTOPILOT_PX4, QUADROTOR), ESC_STATUS #291 with ``time_usec``
  at the flight's rate (one datagram per message), ATTITUDE at 50 Hz;
* ``style="ardupilot"``: HEARTBEAT (MAV_AUTOPILOT_ARDUPILOTMEGA), ATTITUDE + ESC_TELEMETRY_1_TO_4
  packed in one datagram per scheduler pass (ESC_TELEMETRY has no timestamp).

Parameters (``params``, name -> value) are answered as ArduPilot does: PARAM_REQUEST_READ by
name with PARAM_VALUE (no answer for an unknown name), PARAM_SET with the new value's
PARAM_VALUE echo (``echo_params=False``: the echo is lost), and :meth:`FakeAutopilot.set_param`
(or ``param_changes`` at flight times) changes one the way a ground station on another link would,
announced by PARAM_VALUE. MAV_CMD_DO_SET_MODE is answered with COMMAND_ACK ``mode_result`` and,
when accepted, the HEARTBEAT's ``custom_mode`` changes.

Streaming starts when the daemon asks for the ESC message with MAV_CMD_SET_MESSAGE_INTERVAL,
which is answered with COMMAND_ACK (``answer_requests``); ``send_esc=False`` makes an autopilot
that acknowledges but never sends ESC telemetry. ``speed`` accelerates the stream: packets go out
``speed`` times faster than flight time while the sender timestamps advance at flight time (the
daemon runs on the sender's clock). Everything the daemon sends back is recorded in
:attr:`FakeAutopilot.received` with the local monotonic time and the flight time at receipt.

Run alone: ``python tests/support/fake_autopilot.py --port 14550 --speed 1 --seed 0``.
"""

from __future__ import annotations

import argparse
import math
import select
import socket
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from cbefore.sim import Flight, simulate
from cbefore.sources.mavlink import load_dialect


@dataclass
class Received:
    """A message the daemon sent, as received by the fake autopilot."""

    mono: float
    flight_t: float | None  # flight time (sender clock since stream start), None before
    msg: Any


class FakeAutopilot:
    """Streams ``flights`` back to back to ``target`` (UDP) or serves them on ``tcp_port``."""

    def __init__(
        self,
        flights: Sequence[Flight],
        *,
        target: tuple[str, int] | None = None,
        tcp_port: int | None = None,
        style: str = "px4",
        speed: float = 1.0,
        sysid: int = 1,
        answer_requests: bool = True,
        send_esc: bool = True,
        boot_offset_s: float = 20.0,
        attitude_hz: float = 50.0,
        signing_key: bytes | None = None,
        sign_outgoing: bool = False,
        record_sends: bool = False,
        sock: socket.socket | None = None,
        params: dict[str, float] | None = None,
        param_changes: Sequence[tuple[float, str, float]] = (),
        echo_params: bool = True,
        mode_result: int = 0,
    ) -> None:
        if (target is None) == (tcp_port is None):
            raise ValueError("give target (UDP) or tcp_port (TCP server)")
        self.flights = list(flights)
        self.target = target
        self.tcp_port = tcp_port
        self.style = style
        self.speed = speed
        self.sysid = sysid
        self.answer_requests = answer_requests
        self.send_esc = send_esc
        self.boot_offset_s = boot_offset_s
        self.attitude_hz = attitude_hz
        self.record_sends = record_sends
        mod = load_dialect()
        self.mod = mod
        self.mav = mod.MAVLink(None, srcSystem=sysid, srcComponent=1)
        self.rx = mod.MAVLink(None, srcSystem=sysid, srcComponent=1)
        self.rx.robust_parsing = True
        if signing_key is not None:
            self.rx.signing.secret_key = signing_key
            self.rx.signing.allow_unsigned_callback = lambda mav, msg_id: False
            if sign_outgoing:
                # MAVLink 2 signing timestamp: 10 us units since 2015-01-01 (the receiver
                # rejects timestamps more than a minute older than its own clock).
                self.mav.signing.secret_key = signing_key
                self.mav.signing.sign_outgoing = True
                self.mav.signing.link_id = 0
                self.mav.signing.timestamp = int((time.time() - 1420070400) * 100_000)
        self.received: list[Received] = []
        self.requests: list[tuple[float, int, int]] = []  # (mono, msg id, interval us)
        self.sent_esc_mono: dict[int, float] = {}  # sender stamp (us) -> local send time
        self.boot_mono = time.monotonic()
        self.stream_start_mono: float | None = None
        self.stream_start_boot_s = 0.0
        self.done = threading.Event()
        self.finished_stream = threading.Event()
        self._stop = threading.Event()
        self._silent_until = 0.0
        self._udp: socket.socket | None = None
        self._server: socket.socket | None = None
        self._conn: socket.socket | None = None
        if target is not None:
            self._udp = sock or socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            if sock is None:
                self._udp.bind(("127.0.0.1", 0))
        else:
            srv = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
            srv.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            srv.bind(("127.0.0.1", tcp_port or 0))
            srv.listen(1)
            self._server = srv
        self._thread = threading.Thread(target=self._run, name="fake-autopilot", daemon=True)
        self.esc_sent = 0
        self.params = dict(params or {})
        self.param_changes = sorted(param_changes)
        self.echo_params = echo_params
        self.mode_result = mode_result
        self.custom_mode = 4  # ArduCopter GUIDED
        self.param_sets: list[tuple[float | None, str, float]] = []  # flight time, name, value

    # ------------------------------------------------------------------ control
    @property
    def address(self) -> tuple[str, int]:
        """Local address of the UDP socket (what the daemon replies to)."""
        assert self._udp is not None
        addr = self._udp.getsockname()
        return str(addr[0]), int(addr[1])

    def start(self) -> FakeAutopilot:
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(5.0)
        for s in (self._conn, self._server, self._udp):
            if s is not None:
                s.close()

    def silence(self, seconds: float) -> None:
        """Sends nothing (not even HEARTBEAT) for ``seconds`` of local time."""
        self._silent_until = time.monotonic() + seconds

    def flight_time(self, mono: float) -> float | None:
        """Flight time (s, on the sender clock, from stream start) at local ``mono``."""
        if self.stream_start_mono is None:
            return None
        return (mono - self.stream_start_mono) * self.speed

    def boot_s(self, mono: float) -> float:
        return self.boot_offset_s + (mono - self.boot_mono) * self.speed

    def messages(self, mtype: str) -> list[Received]:
        return [r for r in list(self.received) if r.msg.get_type() == mtype]

    def statustexts(self) -> list[tuple[float | None, int, str]]:
        return [
            (r.flight_t, int(r.msg.severity), str(r.msg.text)) for r in self.messages("STATUSTEXT")
        ]

    # -------------------------------------------------------------------- I/O
    def _send(self, data: bytes) -> None:
        if time.monotonic() < self._silent_until:
            return
        try:
            if self._udp is not None:
                assert self.target is not None
                self._udp.sendto(data, self.target)
            elif self._conn is not None:
                self._conn.sendall(data)
        except OSError:
            if self._conn is not None:
                self._conn.close()
                self._conn = None

    def _sockets(self) -> list[socket.socket]:
        out = [s for s in (self._udp, self._server, self._conn) if s is not None]
        return out

    def _poll(self, timeout: float) -> None:
        socks = self._sockets()
        if not socks:
            time.sleep(timeout)
            return
        ready, _, _ = select.select(socks, [], [], max(0.0, timeout))
        for s in ready:
            if s is self._server:
                conn, _ = s.accept()
                conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
                if self._conn is not None:
                    self._conn.close()
                self._conn = conn
                continue
            try:
                data = s.recv(65536)
            except OSError:
                data = b""
            if not data:
                if s is self._conn:
                    self._conn.close()
                    self._conn = None
                continue
            now = time.monotonic()
            if now < self._silent_until:
                continue
            try:
                msgs = self.rx.parse_buffer(data) or []
            except Exception:
                msgs = []
            for m in msgs:
                if m.get_type() == "BAD_DATA":
                    continue
                self.received.append(Received(now, self.flight_time(now), m))
                if m.get_type() == "COMMAND_LONG":
                    self._on_command(m, now)
                elif m.get_type() in ("PARAM_REQUEST_READ", "PARAM_SET"):
                    self._on_param(m, now)

    def _param_value(self, name: str) -> None:
        names = sorted(self.params)
        real32 = self.mod.MAV_PARAM_TYPE_REAL32
        pv = self.mav.param_value_encode(
            name.encode(), self.params[name], real32, len(names), names.index(name)
        )
        self._send(pv.pack(self.mav))

    def set_param(self, name: str, value: float) -> None:
        """Changes ``name`` as a ground station on another link would (PARAM_VALUE out)."""
        self.params[name] = float(value)
        self._param_value(name)

    def _on_param(self, m: Any, now: float) -> None:
        if int(m.target_system) != self.sysid:
            return
        name = str(m.param_id)
        if name not in self.params:
            return  # ArduPilot does not answer an unknown name
        if m.get_type() == "PARAM_SET":
            self.params[name] = float(m.param_value)
            self.param_sets.append((self.flight_time(now), name, float(m.param_value)))
            if not self.echo_params:
                return
        self._param_value(name)

    def _on_command(self, m: Any, now: float) -> None:
        d = self.mod
        set_interval = d.MAV_CMD_SET_MESSAGE_INTERVAL
        if int(m.target_system) != self.sysid:
            return
        if int(m.command) == d.MAV_CMD_DO_SET_MODE:
            if self.mode_result == d.MAV_RESULT_ACCEPTED:
                self.custom_mode = int(m.param2)
            ack = self.mav.command_ack_encode(
                d.MAV_CMD_DO_SET_MODE, self.mode_result, 0, 0, 255, 191
            )
            self._send(ack.pack(self.mav))
            return
        if int(m.command) != set_interval:
            return
        mid, interval = int(m.param1), int(m.param2)
        self.requests.append((now, mid, interval))
        if not self.answer_requests:
            return
        ack = self.mav.command_ack_encode(
            set_interval, d.MAV_RESULT_ACCEPTED, 0, 0, 255, d.MAV_COMP_ID_ONBOARD_COMPUTER
        )
        self._send(ack.pack(self.mav))
        px4 = self.style == "px4"
        want = d.MAVLINK_MSG_ID_ESC_STATUS if px4 else d.MAVLINK_MSG_ID_ESC_TELEMETRY_1_TO_4
        if mid == want and self.send_esc and self.stream_start_mono is None:
            self.stream_start_mono = now
            self.stream_start_boot_s = self.boot_s(now)

    def _heartbeat(self, armed: bool) -> None:
        d = self.mod
        px4 = self.style == "px4"
        autopilot = d.MAV_AUTOPILOT_PX4 if px4 else d.MAV_AUTOPILOT_ARDUPILOTMEGA
        base = d.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        if armed:
            base |= d.MAV_MODE_FLAG_SAFETY_ARMED
        hb = self.mav.heartbeat_encode(
            d.MAV_TYPE_QUADROTOR, autopilot, base, self.custom_mode, d.MAV_STATE_ACTIVE
        )
        self._send(hb.pack(self.mav))

    # ------------------------------------------------------------------- loop
    def _run(self) -> None:
        hb_period = min(1.0, 1.0 / self.speed)
        next_hb = time.monotonic()
        flights = self.flights
        fi = 0
        i = 0
        t_base = 0.0  # flight time at which the current flight starts
        armed = False
        att_every = 1
        while not self._stop.is_set():
            now = time.monotonic()
            if now >= next_hb:
                self._heartbeat(armed)
                next_hb += hb_period
            due = next_hb
            if self.stream_start_mono is not None and fi < len(flights):
                f = flights[fi]
                rate = float(f.rate_hz)
                att_every = max(1, round(rate / self.attitude_hz))
                while fi < len(flights):
                    f = flights[fi]
                    t_rel = t_base + float(f.t_s[i])
                    t_send = self.stream_start_mono + t_rel / self.speed
                    if t_send > now:
                        due = min(due, t_send)
                        break
                    armed = bool(f.armed[i])
                    while self.param_changes and self.param_changes[0][0] <= t_rel:
                        _, name, value = self.param_changes.pop(0)
                        self.set_param(name, value)
                    self._sample(f, i, self.stream_start_boot_s + t_rel, att_every)
                    i += 1
                    if i >= len(f.t_s):
                        t_base += float(f.t_s[-1]) + 1.0 / rate
                        fi += 1
                        i = 0
                if fi >= len(flights):
                    armed = False
                    self.finished_stream.set()
            self._poll(min(max(0.0, due - time.monotonic()), 0.05))
        self.done.set()

    def _sample(self, f: Flight, i: int, sender_s: float, att_every: int) -> None:
        rpm = [int(max(0.0, min(65535.0, v))) for v in f.rpm[i]]
        ms = int(sender_s * 1000)
        roll = math.radians(float(f.roll_deg[i]))
        pitch = math.radians(float(f.pitch_deg[i]))
        if self.style == "px4":
            us = round(sender_s * 1e6)
            if self.send_esc:
                esc = self.mav.esc_status_encode(0, us, rpm, [16.0] * 4, [5.0] * 4)
                self._send(esc.pack(self.mav))
                self.esc_sent += 1
                if self.record_sends:
                    self.sent_esc_mono[us] = time.monotonic()
            if i % att_every == 0:
                att = self.mav.attitude_encode(ms, roll, pitch, 0.0, 0.0, 0.0, 0.0)
                self._send(att.pack(self.mav))
        else:
            att = self.mav.attitude_encode(ms, roll, pitch, 0.0, 0.0, 0.0, 0.0)
            data = att.pack(self.mav)
            if self.send_esc:
                esc = self.mav.esc_telemetry_1_to_4_encode(
                    [40] * 4, [1600] * 4, [500] * 4, [0] * 4, rpm, [i & 0xFFFF] * 4
                )
                data += esc.pack(self.mav)
                self.esc_sent += 1
                if self.record_sends:
                    self.sent_esc_mono[ms * 1000] = time.monotonic()
            self._send(data)


def free_udp_port() -> int:
    """A UDP port free on loopback right now."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def free_tcp_port() -> int:
    """A TCP port free on loopback right now."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def main() -> None:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--port", type=int, default=14550, help="daemon's UDP port on 127.0.0.1")
    ap.add_argument("--speed", type=float, default=1.0)
    ap.add_argument("--scenario", default="yaw-loc")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--style", choices=("px4", "ardupilot"), default="px4")
    ap.add_argument("--rate", type=float, default=500.0)
    a = ap.parse_args()
    flight = simulate(a.scenario, "cinego", a.seed, rate_hz=a.rate)
    fake = FakeAutopilot([flight], target=("127.0.0.1", a.port), style=a.style, speed=a.speed)
    fake.start()
    try:
        while not fake.finished_stream.wait(0.5):
            pass
        time.sleep(1.0)
    finally:
        fake.stop()
    for ft, sev, text in fake.statustexts():
        print(f"{ft if ft is None else round(ft, 3)} sev={sev} {text}")
    print("LOC label at", flight.loc_time_s, "ESC sent", fake.esc_sent)


if __name__ == "__main__":
    main()
