"""Real pymavlink messages to drive :class:`cbefore.daemon.DaemonCore` in-process.

Messages are encoded and decoded with cbefore's dialect, so the core sees exactly what the
runner hands it. :func:`drive` feeds a simulated flight on a simulated local clock with the
timer called every ``tick_s``.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import cbefore
from cbefore.daemon import DaemonConfig, DaemonCore, Event, StatusText
from cbefore.sources.mavlink import load_dialect

__all__ = ["CoreMessages", "core_with_vehicle", "drive", "feed_tlog", "state_changes", "texts"]


class CoreMessages:
    """Encodes and decodes messages of system ``sysid``, component 1 (the autopilot)."""

    def __init__(self, sysid: int = 1) -> None:
        self.mod = load_dialect()
        self.tx = self.mod.MAVLink(None, srcSystem=sysid, srcComponent=1)
        self.rx = self.mod.MAVLink(None)

    def _rt(self, msg: Any) -> Any:
        return self.rx.decode(bytearray(msg.pack(self.tx)))

    def heartbeat(self, autopilot: int = 12, armed: bool = True, mav_type: int = 2) -> Any:
        return self._rt(self.tx.heartbeat_encode(mav_type, autopilot, 129 if armed else 1, 0, 4))

    def esc(self, t_s: float, rpm: Any) -> Any:
        """ESC_STATUS stamped ``t_s`` (sender seconds)."""
        r = [int(x) for x in rpm]
        return self._rt(self.tx.esc_status_encode(0, int(t_s * 1e6), r, [0.0] * 4, [0.0] * 4))

    def attitude(self, t_s: float) -> Any:
        """ATTITUDE stamped ``t_s`` (sender seconds, whole ms)."""
        return self._rt(self.tx.attitude_encode(int(t_s * 1000), 0.0, 0.0, 0.0, 0.0, 0.0, 0.0))

    def esc_telemetry(self, rpm: Any) -> Any:
        """ESC_TELEMETRY_1_TO_4 (ArduPilot; no stamp)."""
        r = [int(x) for x in rpm]
        return self._rt(
            self.tx.esc_telemetry_1_to_4_encode([0] * 4, [0] * 4, [0] * 4, [0] * 4, r, [0] * 4)
        )

    def ack(self, result: int = 0, command: int | None = None) -> Any:
        cmd = self.mod.MAV_CMD_SET_MESSAGE_INTERVAL if command is None else command
        return self._rt(self.tx.command_ack_encode(cmd, result))

    def param_value(self, name: str, value: float, index: int = 0, count: int = 1) -> Any:
        """PARAM_VALUE of a float parameter (MAV_PARAM_TYPE_REAL32), as ArduPilot sends it."""
        real32 = self.mod.MAV_PARAM_TYPE_REAL32
        return self._rt(self.tx.param_value_encode(name.encode(), value, real32, count, index))


def core_with_vehicle(
    profile: cbefore.Profile, config: DaemonConfig | None = None, autopilot: int = 12
) -> tuple[DaemonCore, CoreMessages]:
    """A daemon core that has heard the vehicle's HEARTBEAT (PX4 by default) at local time 0."""
    msgs = CoreMessages()
    core = DaemonCore(profile, config or DaemonConfig(), now=0.0)
    core.on_message(msgs.heartbeat(autopilot), 0.0)
    return core, msgs


def drive(
    core: DaemonCore,
    msgs: CoreMessages,
    flight: Any,
    t0: float,
    skip: Callable[[float], bool] = lambda t: False,
    tick_s: float = 0.01,
    sender0: float = 100.0,
    extra: Sequence[tuple[float, Any]] = (),
    respond: Callable[[Any], list[Any]] | None = None,
) -> list[tuple[float, Any]]:
    """Feeds a flight in real time on a simulated local clock (sample ``t`` arrives at local
    ``t0 + t + 0.3 ms``, stamped ``sender0 + t``); the timer every ``tick_s``. ``extra`` are
    (flight time, message) fed before the sample at that time; ``respond(action)`` returns the
    autopilot's answers to an action, fed at once. Returns (local time, action) pairs."""
    out: list[tuple[float, Any]] = []
    pending = sorted(extra, key=lambda e: e[0])
    next_tick = t0

    def feed(acts: list[Any], now: float) -> None:
        for a in acts:
            out.append((now, a))
            for answer in respond(a) if respond is not None else []:
                feed(core.on_message(answer, now), now)

    for t, rpm in zip(flight.t_s, flight.rpm, strict=True):
        now = t0 + float(t) + 0.0003
        while next_tick <= now:
            feed(core.on_timer(next_tick), next_tick)
            next_tick += tick_s
        while pending and pending[0][0] <= float(t):
            feed(core.on_message(pending.pop(0)[1], now), now)
        if not skip(float(t)):
            feed(core.on_message(msgs.esc(sender0 + float(t), rpm), now), now)
    return out


def state_changes(actions: list[tuple[float, Any]]) -> list[tuple[float, str, str | None]]:
    """(local time, state, reason) of the state events among ``actions``."""
    return [
        (now, a.record["state"], a.record["reason"])
        for now, a in actions
        if isinstance(a, Event) and a.record["event"] == "state"
    ]


def feed_tlog(
    profile: cbefore.Profile, path: Any, config: DaemonConfig | None = None, tick_s: float = 0.01
) -> list[tuple[float, Any]]:
    """Feeds a recorded tlog (e.g. a real SITL flight) to a fresh core, every message at its
    recorded receive time (the tlog stamp) as local time, the timer every ``tick_s``; returns
    (local time, action) pairs."""
    from pymavlink import mavutil

    conn = mavutil.mavlink_connection(str(path), dialect="ardupilotmega")
    out: list[tuple[float, Any]] = []
    core: DaemonCore | None = None
    next_tick = 0.0
    try:
        while (msg := conn.recv_match()) is not None:
            now = float(msg._timestamp)
            if core is None:
                core = DaemonCore(profile, config or DaemonConfig(), now=now)
                next_tick = now
            while next_tick <= now:
                out += [(next_tick, a) for a in core.on_timer(next_tick)]
                next_tick += tick_s
            out += [(now, a) for a in core.on_message(msg, now)]
    finally:
        conn.close()
    return out


def texts(actions: list[tuple[float, Any]]) -> list[tuple[float, int, str]]:
    """(local time, severity, text) of the STATUSTEXTs among ``actions``."""
    return [(now, a.severity, a.text) for now, a in actions if isinstance(a, StatusText)]
