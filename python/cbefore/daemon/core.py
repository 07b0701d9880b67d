"""Decisions of the daemon, without I/O: time is always passed in.

:class:`DaemonCore` takes decoded pymavlink messages (``on_message(msg, now)``) and timer calls
(``on_timer(now)``) and returns :data:`Action` values that the I/O loop
(:mod:`cbefore.daemon.runner`) carries out in order: MAVLink messages to send, JSONL events to
write, lines for stderr. ``now`` is a local monotonic time in seconds; the monitor itself is fed
the *sender's* clock only (:class:`cbefore.sources.mavlink.EscAssembler`), and the gap timer maps
local time onto it (:class:`SenderTimer`), so no clock is read anywhere in here.

The pieces, each usable alone:

* :func:`classify_heartbeat`: which HEARTBEAT is the vehicle's autopilot.
* :class:`StreamRequester`: ``MAV_CMD_SET_MESSAGE_INTERVAL`` requests, COMMAND_ACK matching,
  periodic re-requests with backoff while the ESC stream is absent.
* :class:`StatusTextLimiter`: token bucket + de-duplication + "latest wins" queue for STATUSTEXT.
* :class:`SenderTimer`: sender time of "now" = sender time of the last sample + local time
  elapsed since it arrived.
* :func:`state_message`: daemon state -> (severity, text, key) of its STATUSTEXT.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import cbefore
from cbefore.sources.mavlink import MULTIROTOR_MOTORS, EscAssembler

__all__ = [
    "DAEMON_STATES",
    "HEARTBEAT_STATUS",
    "Action",
    "DaemonConfig",
    "DaemonCore",
    "Event",
    "Fatal",
    "Heartbeat",
    "NamedValue",
    "Notice",
    "SenderTimer",
    "SetMessageInterval",
    "StatusText",
    "StatusTextLimiter",
    "StreamRequester",
    "Vehicle",
    "classify_heartbeat",
    "state_message",
]

# MAVLink constants (common.xml) used here; kept literal so this module needs no dialect.
MAV_COMP_ID_AUTOPILOT1 = 1
MAV_COMP_ID_ONBOARD_COMPUTER = 191
MAV_TYPE_ONBOARD_CONTROLLER = 18
MAV_AUTOPILOT_GENERIC = 0
MAV_AUTOPILOT_ARDUPILOTMEGA = 3
MAV_AUTOPILOT_INVALID = 8
MAV_AUTOPILOT_PX4 = 12
MAV_CMD_SET_MESSAGE_INTERVAL = 511
MAV_MODE_FLAG_SAFETY_ARMED = 128
MAV_STATE_BOOT = 1
MAV_STATE_STANDBY = 3
MAV_STATE_ACTIVE = 4
MAV_STATE_CRITICAL = 5
SEVERITY_EMERGENCY = 0
SEVERITY_CRITICAL = 2
SEVERITY_WARNING = 4
SEVERITY_NOTICE = 5
SEVERITY_INFO = 6
MSG_ESC_STATUS = 291
MSG_ESC_TELEMETRY_1_TO_4 = 11030
MSG_ATTITUDE = 30
MSG_NAMES = {
    MSG_ESC_STATUS: "ESC_STATUS",
    MSG_ESC_TELEMETRY_1_TO_4: "ESC_TELEMETRY_1_TO_4",
    11031: "ESC_TELEMETRY_5_TO_8",
    11032: "ESC_TELEMETRY_9_TO_12",
    MSG_ATTITUDE: "ATTITUDE",
}
MAV_RESULT_NAMES = {
    0: "ACCEPTED",
    1: "TEMPORARILY_REJECTED",
    2: "DENIED",
    3: "UNSUPPORTED",
    4: "FAILED",
    5: "IN_PROGRESS",
    6: "CANCELLED",
}
_ESC_TYPES = frozenset(
    {"ESC_STATUS", "ESC_TELEMETRY_1_TO_4", "ESC_TELEMETRY_5_TO_8", "ESC_TELEMETRY_9_TO_12"}
)
#: Longest STATUSTEXT text (MAVLink field size).
STATUSTEXT_MAX = 50

#: Daemon states: the monitor's states (``cbefore.STATE_NAMES``, same codes) plus ``waiting``
#: (no autopilot heartbeat yet). The code is sent as the HEARTBEAT's ``custom_mode``.
DAEMON_STATES: tuple[str, ...] = (*cbefore.STATE_NAMES, "waiting")

#: Daemon state -> HEARTBEAT ``system_status`` (docs/deployment.md has the table).
HEARTBEAT_STATUS: dict[str, int] = {
    "waiting": MAV_STATE_BOOT,
    "inactive": MAV_STATE_STANDBY,
    "warming_up": MAV_STATE_STANDBY,
    "nominal": MAV_STATE_ACTIVE,
    "forecast": MAV_STATE_ACTIVE,
    "loc": MAV_STATE_ACTIVE,
    "degraded": MAV_STATE_CRITICAL,
}


# ----------------------------------------------------------------------------------- actions
@dataclass(frozen=True)
class StatusText:
    """A STATUSTEXT to send (``text`` at most 50 characters, ASCII)."""

    severity: int
    text: str

    def __post_init__(self) -> None:
        clean = self.text.encode("ascii", "replace").decode("ascii")[:STATUSTEXT_MAX]
        object.__setattr__(self, "text", clean)


@dataclass(frozen=True)
class NamedValue:
    """A NAMED_VALUE_FLOAT to send (``name`` at most 10 characters)."""

    name: str
    value: float

    def __post_init__(self) -> None:
        if not 0 < len(self.name) <= 10:
            raise ValueError(f"NAMED_VALUE_FLOAT name must be 1..10 chars, got {self.name!r}")


@dataclass(frozen=True)
class Heartbeat:
    """The daemon's own HEARTBEAT (MAV_TYPE_ONBOARD_CONTROLLER, MAV_AUTOPILOT_INVALID)."""

    system_status: int
    custom_mode: int


@dataclass(frozen=True)
class SetMessageInterval:
    """``MAV_CMD_SET_MESSAGE_INTERVAL`` to the autopilot."""

    target_system: int
    target_component: int
    message_id: int
    interval_us: int


@dataclass
class Event:
    """One JSON line for the event log (the runner adds ``sent_mono`` to alert lines)."""

    record: dict[str, Any]


@dataclass(frozen=True)
class Notice:
    """A line for stderr (the journal under systemd)."""

    text: str


@dataclass(frozen=True)
class Fatal:
    """A configuration error that makes monitoring impossible: the runner exits with it."""

    text: str


Action = StatusText | NamedValue | Heartbeat | SetMessageInterval | Event | Notice | Fatal


# ---------------------------------------------------------------------------------- pieces
@dataclass
class Vehicle:
    """The autopilot the daemon monitors, from its HEARTBEAT."""

    sysid: int
    compid: int
    mav_type: int
    autopilot: int
    armed: bool | None = None

    @property
    def kind(self) -> str:
        """``px4``, ``ardupilot`` or ``generic``."""
        return {MAV_AUTOPILOT_PX4: "px4", MAV_AUTOPILOT_ARDUPILOTMEGA: "ardupilot"}.get(
            self.autopilot, "generic"
        )

    @property
    def n_motors(self) -> int:
        """Motor count from MAV_TYPE (quad 4, hexa 6, ...)."""
        return MULTIROTOR_MOTORS[self.mav_type]

    def esc_message_ids(self, n_motors: int) -> tuple[int, ...]:
        """ESC telemetry message ids to request for ``n_motors`` motors."""
        if self.kind == "ardupilot":
            return tuple(MSG_ESC_TELEMETRY_1_TO_4 + k for k in range((n_motors + 3) // 4))
        return (MSG_ESC_STATUS,)


def classify_heartbeat(compid: int, mav_type: int, autopilot: int) -> str:
    """``vehicle`` for a multirotor autopilot's HEARTBEAT, ``not_multirotor`` for another
    vehicle's autopilot, ``ignore`` for GCS, companion and other components."""
    if compid != MAV_COMP_ID_AUTOPILOT1 or autopilot == MAV_AUTOPILOT_INVALID:
        return "ignore"
    if mav_type in MULTIROTOR_MOTORS:
        return "vehicle"
    if mav_type in (6, 18, 26, 27) or 30 <= mav_type <= 43:  # GCS, onboard, gimbal, ...
        return "ignore"
    return "not_multirotor"


class SenderTimer:
    """Maps local time onto the sender's clock for the gap timer.

    ``now(local) = sender time of the last sample + (local - its local arrival time)``, so a
    silent link advances the sender clock at local speed and the monitor sees a gap.
    """

    def __init__(self) -> None:
        self.last_sender: float | None = None
        self.last_local: float | None = None

    def sample(self, sender_s: float, local_s: float) -> None:
        """Records a sample at sender time ``sender_s`` that arrived at local ``local_s``."""
        self.last_sender = sender_s
        self.last_local = local_s

    def now(self, local_s: float) -> float | None:
        """Sender time corresponding to local ``local_s`` (None before the first sample)."""
        if self.last_sender is None or self.last_local is None:
            return None
        return self.last_sender + max(0.0, local_s - self.last_local)


class StatusTextLimiter:
    """Rate limit and de-duplication of STATUSTEXT so a GCS is not flooded.

    * a message with the same ``key`` as the last one sent within ``dedupe_s`` is dropped;
    * WARNING and more severe (forecast, LOC, too slow) pass at once, never queued behind
      chatter (still de-duplicated; they use up a token when there is one);
    * others (NOTICE, INFO) need a token of a bucket of ``burst`` tokens refilled one per ``refill_s``; without
      one they wait in a single slot where the latest message wins (messages describe the
      current state, so an older pending one is stale) and :meth:`poll` releases it.
    """

    def __init__(self, burst: int = 4, refill_s: float = 2.0, dedupe_s: float = 2.0) -> None:
        self.burst = burst
        self.refill_s = refill_s
        self.dedupe_s = dedupe_s
        self.tokens = float(burst)
        self._t_tokens: float | None = None
        self._last_key: str | None = None
        self._last_t = -math.inf
        self.pending: tuple[str, StatusText] | None = None
        self.sent = 0
        self.dropped = 0

    def _refill(self, now: float) -> None:
        if self._t_tokens is not None and now > self._t_tokens:
            self.tokens = min(
                float(self.burst), self.tokens + (now - self._t_tokens) / self.refill_s
            )
        self._t_tokens = now if self._t_tokens is None else max(now, self._t_tokens)

    def _send(self, now: float, key: str, msg: StatusText) -> StatusText:
        self._last_key = key
        self._last_t = now
        self.sent += 1
        return msg

    def submit(self, now: float, key: str, msg: StatusText) -> StatusText | None:
        """The message to send now, or None (queued or dropped)."""
        self._refill(now)
        if self.pending is not None:
            self.dropped += 1  # superseded
            self.pending = None
        if key == self._last_key and now - self._last_t < self.dedupe_s:
            self.dropped += 1
            return None
        if msg.severity <= SEVERITY_WARNING:
            self.tokens = max(0.0, self.tokens - 1.0)
            return self._send(now, key, msg)
        if self.tokens >= 1.0:
            self.tokens -= 1.0
            return self._send(now, key, msg)
        self.pending = (key, msg)
        return None

    def poll(self, now: float) -> StatusText | None:
        """Releases the pending message when a token is available."""
        self._refill(now)
        if self.pending is None or self.tokens < 1.0:
            return None
        key, msg = self.pending
        self.pending = None
        if key == self._last_key and now - self._last_t < self.dedupe_s:
            self.dropped += 1
            return None
        self.tokens -= 1.0
        return self._send(now, key, msg)


@dataclass
class _Pending:
    message_id: int
    sent_at: float


class StreamRequester:
    """Requests the ESC telemetry (and ATTITUDE) streams and checks the acknowledgements.

    :meth:`poll` returns the requests due: all of them at once when the ESC stream is not fresh
    and the re-request time has come (first immediately, then after ``rerequest_s``, doubling
    up to ``max_rerequest_s``); while the stream flows nothing is sent and the backoff resets.
    COMMAND_ACKs of SET_MESSAGE_INTERVAL are matched in order (the ACK does not name the
    message); :meth:`expired` reports requests without an ACK after ``ack_timeout_s``.
    """

    def __init__(
        self,
        vehicle: Vehicle,
        message_rates: dict[int, float],
        *,
        rerequest_s: float = 2.0,
        max_rerequest_s: float = 10.0,
        ack_timeout_s: float = 1.5,
    ) -> None:
        self.vehicle = vehicle
        self.message_rates = dict(message_rates)
        self.rerequest_s = rerequest_s
        self.max_rerequest_s = max_rerequest_s
        self.ack_timeout_s = ack_timeout_s
        self._interval = rerequest_s
        self._next: float | None = None  # None: request at the next poll
        self._pending: list[_Pending] = []
        self.results: dict[int, int] = {}  # message id -> last MAV_RESULT
        self._unacked: set[int] = set()
        self.requests_sent = 0

    def restart(self) -> None:
        """Request again at the next poll (link restored, autopilot rebooted)."""
        self._next = None
        self._interval = self.rerequest_s

    def poll(self, now: float, esc_fresh: bool) -> list[SetMessageInterval]:
        """Requests due at ``now``."""
        if esc_fresh:
            self._interval = self.rerequest_s
            self._next = now + self.rerequest_s
            return []
        if self._next is not None and now < self._next:
            return []
        self._next = now + self._interval
        self._interval = min(self._interval * 2.0, self.max_rerequest_s)
        out = []
        for mid, hz in self.message_rates.items():
            out.append(
                SetMessageInterval(self.vehicle.sysid, self.vehicle.compid, mid, round(1e6 / hz))
            )
            self._pending.append(_Pending(mid, now))
            self.requests_sent += 1
        del self._pending[: max(0, len(self._pending) - 32)]
        return out

    def on_ack(self, result: int) -> int | None:
        """Matches a SET_MESSAGE_INTERVAL COMMAND_ACK; returns the message id it answers."""
        if not self._pending:
            return None
        p = self._pending.pop(0)
        self.results[p.message_id] = result
        self._unacked.discard(p.message_id)
        return p.message_id

    def expired(self, now: float) -> list[int]:
        """Message ids whose request got no ACK within ``ack_timeout_s`` (each id reported
        once until an ACK arrives)."""
        late = {p.message_id for p in self._pending if now - p.sent_at > self.ack_timeout_s}
        self._pending = [p for p in self._pending if now - p.sent_at <= self.ack_timeout_s]
        out = sorted(late - self._unacked)
        self._unacked |= late
        return out


def _fmt_hz(x: float | None) -> str:
    return "?" if x is None else f"{x:.0f}"


def state_message(
    state: str,
    reason: str | None = None,
    dt_loc_s: float | None = None,
    measured_hz: float | None = None,
    required_hz: float | None = None,
) -> tuple[int, str, str]:
    """(severity, text, de-duplication key) of the STATUSTEXT announcing ``state``."""
    if state == "loc":
        return SEVERITY_CRITICAL, "cbefore: LOC now", "loc"
    if state == "forecast":
        dt = f"{dt_loc_s:.2f}s" if dt_loc_s is not None and math.isfinite(dt_loc_s) else "?"
        return SEVERITY_WARNING, f"cbefore: LOC in {dt}", "forecast"
    if state == "degraded":
        if reason == "too_slow":
            text = f"cbefore: ESC {_fmt_hz(measured_hz)}Hz < {_fmt_hz(required_hz)}Hz needed"
            return SEVERITY_WARNING, text, "degraded:too_slow"
        if reason == "no_telemetry":
            return SEVERITY_WARNING, "cbefore: no ESC telemetry, waiting", "degraded:no_telemetry"
        if reason == "link_lost":
            return SEVERITY_NOTICE, "cbefore: degraded: link lost", "degraded:link_lost"
        return SEVERITY_NOTICE, "cbefore: degraded: telemetry gap", f"degraded:{reason}"
    texts = {
        "nominal": "cbefore: nominal",
        "warming_up": "cbefore: warming up",
        "inactive": "cbefore: inactive (idle/disarmed)",
        "waiting": "cbefore: waiting for autopilot",
    }
    return SEVERITY_INFO, texts.get(state, f"cbefore: {state}"), state


# ------------------------------------------------------------------------------------ core
@dataclass
class DaemonConfig:
    """Timing and identity settings of the daemon (seconds, local clock)."""

    target_system: int | None = None
    tick_s: float = 0.01
    heartbeat_s: float = 1.0
    named_value_s: float = 0.1
    link_timeout_s: float = 3.0
    esc_fresh_s: float = 0.5
    no_esc_warn_s: float = 5.0
    no_esc_repeat_s: float = 30.0
    rerequest_s: float = 2.0
    max_rerequest_s: float = 10.0
    ack_timeout_s: float = 1.5
    attitude_hz: float = 50.0
    max_gap_s: float = 0.05
    statustext_burst: int = 4
    statustext_refill_s: float = 2.0
    statustext_dedupe_s: float = 2.0
    #: Send HEARTBEAT before any vehicle is found. Needed on links where the other end learns
    #: our address from what we send (``udpout``); elsewhere the daemon stays silent until it
    #: knows the vehicle's system id, which its messages then carry.
    announce_before_vehicle: bool = False
    extra: dict[str, Any] = field(default_factory=dict)


def _num(x: float | None) -> float | None:
    if x is None:
        return None
    x = float(x)
    return x if math.isfinite(x) else None


def _nums(xs: list[float]) -> list[float | None]:
    return [_num(x) for x in xs]


class DaemonCore:
    """The daemon's logic: messages and timer calls in, :data:`Action` lists out."""

    def __init__(self, profile: cbefore.Profile, config: DaemonConfig, now: float) -> None:
        self.profile = profile
        self.config = config
        self.stream = cbefore.StreamMonitor(profile, max_gap_s=config.max_gap_s)
        self.n_motors = profile.layout.motor_count
        self.assembler = EscAssembler(self.n_motors)
        self.timer = SenderTimer()
        self.limiter = StatusTextLimiter(
            config.statustext_burst, config.statustext_refill_s, config.statustext_dedupe_s
        )
        self.vehicle: Vehicle | None = None
        self.requester: StreamRequester | None = None
        self.started = now
        self.state = "waiting"
        self.reason: str | None = None
        self.last_result: cbefore.StepResult | None = None
        self.last_rx: float | None = None
        self.last_esc: float | None = None
        self.last_esc_stamp_us: int | None = None
        self._att_stamp_us: int | None = None
        self.vehicle_found_at: float | None = None
        self.link_lost = False
        self._link_closed = False  # link_lost because the runner saw the connection close
        self.ever_esc = False
        self._last_no_esc_notice = -math.inf
        self._next_hb = now
        self._next_nv = now
        self._rate_reported = False
        self._ignored_types: set[int] = set()
        self.counters: dict[str, int] = {
            "messages": 0,
            "bad_data": 0,
            "ignored_system": 0,
            "esc_messages": 0,
            "vectors": 0,
            "state_changes": 0,
            "gaps_by_timer": 0,
            "acks": 0,
            "link_losses": 0,
        }

    # -------------------------------------------------------------------------- inputs
    def on_message(self, msg: Any, now: float) -> list[Action]:
        """Handles one decoded message received at local time ``now``."""
        out: list[Action] = []
        mtype = msg.get_type()
        self.counters["messages"] += 1
        if mtype == "BAD_DATA" or mtype.startswith("UNKNOWN"):
            self.counters["bad_data"] += 1
            return out
        src = int(msg.get_srcSystem())
        if self.vehicle is None:
            if mtype == "HEARTBEAT":
                self._maybe_vehicle(msg, now, out)
            return out
        if src != self.vehicle.sysid:
            self.counters["ignored_system"] += 1
            return out
        self.last_rx = now
        if self.link_lost:
            self.link_lost = False
            out.append(Notice(f"link to autopilot {src} restored"))
            if not self._link_closed:  # else the runner logged the reconnect
                out.append(Event({"event": "link", "mono": now, "up": True}))
            self._link_closed = False
            if self.requester is not None:
                self.requester.restart()
        if mtype in _ESC_TYPES or mtype == "ATTITUDE":
            if mtype == "ESC_STATUS":
                self.last_esc_stamp_us = int(msg.time_usec)
            elif mtype == "ATTITUDE":
                self._att_stamp_us = int(msg.time_boot_ms) * 1000
            else:
                self.last_esc_stamp_us = self._att_stamp_us
            if mtype != "ATTITUDE":
                self.counters["esc_messages"] += 1
                self.last_esc = now
            vec = self.assembler.feed(msg, now)
            if vec is not None:
                self._push(vec[0], vec[1], now, out)
        elif mtype == "HEARTBEAT":
            if int(msg.get_srcComponent()) == self.vehicle.compid:
                self.vehicle.armed = bool(int(msg.base_mode) & MAV_MODE_FLAG_SAFETY_ARMED)
        elif (
            mtype == "COMMAND_ACK"
            and int(msg.command) == MAV_CMD_SET_MESSAGE_INTERVAL
            and self.requester is not None
        ):
            self.counters["acks"] += 1
            mid = self.requester.on_ack(int(msg.result))
            res = int(msg.result)
            name = MSG_NAMES.get(mid or -1, str(mid))
            out.append(Event({"event": "ack", "mono": now, "message": name, "result": res}))
            if res != 0:
                out.append(
                    Notice(
                        f"autopilot answered SET_MESSAGE_INTERVAL({name}) with "
                        f"{MAV_RESULT_NAMES.get(res, res)}; the stream may not come"
                    )
                )
        return out

    def on_link_closed(self, now: float) -> list[Action]:
        """The connection itself went away at local ``now`` (TCP reset, serial device gone):
        degraded/link_lost at once instead of after the gap timer. The runner logs the event
        and reconnects; the first message from the vehicle afterwards clears it."""
        out: list[Action] = []
        if not self.link_lost:
            self.link_lost = True
            self._link_closed = True
            self.counters["link_losses"] += 1
        self._update_state(now, out)
        return out

    def on_timer(self, now: float) -> list[Action]:
        """Periodic work at local time ``now`` (call every ``config.tick_s``)."""
        out: list[Action] = []
        cfg = self.config
        t_sender = self.timer.now(now)
        if t_sender is not None and self.stream.tick(t_sender):
            self.counters["gaps_by_timer"] += 1
        if self.vehicle is not None:
            if (
                not self.link_lost
                and self.last_rx is not None
                and now - self.last_rx > cfg.link_timeout_s
            ):
                self.link_lost = True
                self.counters["link_losses"] += 1
                out.append(
                    Notice(
                        f"no traffic from autopilot {self.vehicle.sysid} for "
                        f"{now - self.last_rx:.1f} s: link lost, waiting"
                    )
                )
                out.append(Event({"event": "link", "mono": now, "up": False}))
            if self.requester is not None:
                fresh = self.last_esc is not None and now - self.last_esc < cfg.esc_fresh_s
                for req in self.requester.poll(now, fresh):
                    out.append(req)
                for mid in self.requester.expired(now):
                    if not fresh:
                        out.append(
                            Notice(
                                f"no COMMAND_ACK for SET_MESSAGE_INTERVAL({MSG_NAMES.get(mid, mid)})"
                            )
                        )
            self._no_esc_check(now, out)
        self._update_state(now, out)
        if now >= self._next_hb:
            self._next_hb = max(self._next_hb + cfg.heartbeat_s, now)
            if self.vehicle is not None or cfg.announce_before_vehicle:
                code = DAEMON_STATES.index(self.state)
                out.append(Heartbeat(HEARTBEAT_STATUS[self.state], code))
        if now >= self._next_nv:
            self._next_nv = max(self._next_nv + cfg.named_value_s, now)
            if self.vehicle is not None:
                out.extend(self.named_values())
        st = self.limiter.poll(now)
        if st is not None:
            out.insert(0, st)
        return out

    # ------------------------------------------------------------------------ helpers
    def named_values(self) -> list[NamedValue]:
        """cbf_dtloc (time to LOC, s; -1 when none), cbf_p (largest window probability),
        cbf_state (daemon state code)."""
        r = self.last_result
        dt = -1.0
        p = 0.0
        if r is not None and self.state in ("forecast", "loc", "nominal"):
            d = r.dt_loc_s
            dt = float(d) if d is not None and math.isfinite(d) else -1.0
            probs = [x for x in r.window_probability if math.isfinite(x)]
            p = max(probs) if probs else 0.0
        return [
            NamedValue("cbf_dtloc", dt),
            NamedValue("cbf_p", p),
            NamedValue("cbf_state", float(DAEMON_STATES.index(self.state))),
        ]

    def _maybe_vehicle(self, msg: Any, now: float, out: list[Action]) -> None:
        src = int(msg.get_srcSystem())
        comp = int(msg.get_srcComponent())
        if self.config.target_system is not None and src != self.config.target_system:
            self.counters["ignored_system"] += 1
            return
        kind = classify_heartbeat(comp, int(msg.type), int(msg.autopilot))
        if kind == "ignore":
            return
        if kind == "not_multirotor":
            key = int(msg.type)
            if key not in self._ignored_types:
                self._ignored_types.add(key)
                out.append(
                    Notice(
                        f"system {src} is MAV_TYPE {key}, not a multirotor; cbefore monitors "
                        "multirotors only (still waiting)"
                    )
                )
            return
        v = Vehicle(src, comp, int(msg.type), int(msg.autopilot))
        v.armed = bool(int(msg.base_mode) & MAV_MODE_FLAG_SAFETY_ARMED)
        if v.n_motors != self.n_motors:
            out.append(
                Fatal(
                    f"vehicle {src} has {v.n_motors} motors (MAV_TYPE {v.mav_type}) but the "
                    f"profile's layout {self.profile.layout.name} has {self.n_motors}"
                )
            )
            return
        self.vehicle = v
        self.vehicle_found_at = now
        self.last_rx = now
        rate = self.profile.sample_rate_hz
        rates = dict.fromkeys(v.esc_message_ids(self.n_motors), rate)
        rates[MSG_ATTITUDE] = rate if v.kind == "ardupilot" else self.config.attitude_hz
        self.requester = StreamRequester(
            v,
            rates,
            rerequest_s=self.config.rerequest_s,
            max_rerequest_s=self.config.max_rerequest_s,
            ack_timeout_s=self.config.ack_timeout_s,
        )
        esc = ", ".join(MSG_NAMES[m] for m in v.esc_message_ids(self.n_motors))
        out.append(
            Notice(
                f"autopilot found: system {src} component {comp}, {v.kind}, MAV_TYPE "
                f"{v.mav_type}; requesting {esc} at {rate:g} Hz"
            )
        )
        out.append(
            Event(
                {
                    "event": "vehicle",
                    "mono": now,
                    "sysid": src,
                    "compid": comp,
                    "autopilot": v.kind,
                    "mav_type": v.mav_type,
                    "esc_messages": [MSG_NAMES[m] for m in v.esc_message_ids(self.n_motors)],
                    "rate_hz": rate,
                }
            )
        )
        out.extend(self.requester.poll(now, False))

    def _push(self, t: float, rpm: Any, now: float, out: list[Action]) -> None:
        self.counters["vectors"] += 1
        self.ever_esc = True
        self.timer.sample(t, now)
        armed = self.vehicle.armed if self.vehicle is not None else None
        results, _outcome = self.stream.push(t, rpm, armed)
        if results:
            self.last_result = results[-1]
            # a state change inside a burst is announced too
            for r in results[:-1]:
                if r.state != self.state and not self._overlay():
                    self._set_state(r.state, None, now, out, r)
        self._update_state(now, out)

    def _overlay(self) -> tuple[str, str | None] | None:
        """A degraded reason that overrides the monitor's own state, if any."""
        if self.link_lost:
            return ("degraded", "link_lost")
        h = self.stream.health
        if h == "too_slow":
            return ("degraded", "too_slow")
        if h == "gap":
            return ("degraded", "gap")
        return None

    def _derive(self, now: float) -> tuple[str, str | None]:
        if self.vehicle is None:
            return ("waiting", None)
        ov = self._overlay()
        if ov is not None:
            return ov
        if not self.ever_esc:
            found = self.vehicle_found_at if self.vehicle_found_at is not None else now
            if now - found > self.config.no_esc_warn_s:
                return ("degraded", "no_telemetry")
            return ("waiting", None)
        if self.last_result is None:
            return ("inactive", None)
        return (self.last_result.state, None)

    def _update_state(self, now: float, out: list[Action]) -> None:
        state, reason = self._derive(now)
        if state != self.state or (state == "degraded" and reason != self.reason):
            self._set_state(state, reason, now, out, self.last_result)
        if (
            state == "degraded"
            and reason == "too_slow"
            and not self._rate_reported
            and self.stream.limiting_rate_hz is not None
        ):
            self._rate_reported = True
            m = self.stream.limiting_rate_hz
            req = self.stream.required_rate_hz
            long = self.stream.measured_rate_hz
            if long is None or long < req:  # the stream's own rate (or all that is known yet)
                rate = m if long is None else long
                text = (
                    f"ESC telemetry arrives at {rate:.1f} Hz, too slow: the profile needs "
                    f">= {req:.1f} Hz and cbefore never upsamples (that would fake critical "
                    "slowing down). Raise the ESC telemetry rate on the autopilot or use a "
                    f"profile made for this rate (e.g. --preset ... --rate {rate:.0f})."
                )
            else:  # a drop caught by the short window while the 1 s rate is still fine
                text = (
                    f"ESC telemetry rate dropped ({m:.1f} Hz over the last moment, the profile "
                    f"needs >= {req:.1f} Hz): not monitored until the rate is back (cbefore "
                    "never upsamples: that would fake critical slowing down)."
                )
            out.append(Notice(text))
        elif state != "degraded" or reason != "too_slow":
            self._rate_reported = False

    def _set_state(
        self,
        state: str,
        reason: str | None,
        now: float,
        out: list[Action],
        r: cbefore.StepResult | None,
    ) -> None:
        prev = self.state
        self.state = state
        self.reason = reason
        self.counters["state_changes"] += 1
        dt = r.dt_loc_s if r is not None and state in ("forecast", "loc") else None
        sev, text, key = state_message(
            state, reason, dt, self.stream.limiting_rate_hz, self.stream.required_rate_hz
        )
        st = self.limiter.submit(now, key, StatusText(sev, text))
        if st is not None:
            out.append(st)
        rec: dict[str, Any] = {
            "event": "state",
            "t": _num(r.t) if r is not None else _num(self.timer.now(now)),
            "mono": now,
            "recv_mono": self.last_esc,
            "esc_time_us": self.last_esc_stamp_us,
            "state": state,
            "prev": prev,
            "reason": reason,
            "dt_loc": _num(dt),
            "window_probability": _nums(r.window_probability) if r is not None else None,
            "posterior": [_nums(p) for p in r.posterior] if r is not None else None,
            "ews": _nums(r.ews) if r is not None else None,
            "sample": r.sample if r is not None else None,
            "health": self.stream.health,
            "rate_hz": _num(self.stream.measured_rate_hz),
            "recent_rate_hz": _num(self.stream.recent_rate_hz),
            "alert": st.text if st is not None else None,
            "severity": sev,
        }
        out.append(Event(rec))
        detail = f" ({reason})" if reason else ""
        out.append(Notice(f"state {prev} -> {state}{detail}: {text}"))

    def _no_esc_check(self, now: float, out: list[Action]) -> None:
        if self.vehicle is None or self.vehicle_found_at is None or self.ever_esc:
            return
        waited = now - self.vehicle_found_at
        if waited <= self.config.no_esc_warn_s:
            return
        if now - self._last_no_esc_notice < self.config.no_esc_repeat_s:
            return
        self._last_no_esc_notice = now
        esc = ", ".join(MSG_NAMES[m] for m in self.vehicle.esc_message_ids(self.n_motors))
        hint = (
            "PX4: enable DShot telemetry (DSHOT_TEL_CFG / DSHOT_BIDIR_EN)"
            if self.vehicle.kind == "px4"
            else "ArduPilot: enable ESC telemetry (SERVO_BLH_* / SERVO_DSHOT_ESC, bidirectional DShot)"
        )
        out.append(
            Notice(
                f"no ESC telemetry ({esc}) from autopilot {self.vehicle.sysid} after "
                f"{waited:.0f} s; {hint}; still waiting and re-requesting"
            )
        )
        if self.state == "degraded" and self.reason == "no_telemetry" and waited > 10.0:
            st = self.limiter.submit(
                now, "no_esc_repeat", StatusText(SEVERITY_WARNING, "cbefore: no ESC telemetry")
            )
            if st is not None:
                out.append(st)

    def summary(self) -> dict[str, Any]:
        """Counters for the final log line."""
        return {
            "state": self.state,
            "counters": dict(self.counters),
            "stream": dict(self.stream.stats),
            "measured_rate_hz": _num(self.stream.measured_rate_hz),
            "required_rate_hz": self.stream.required_rate_hz,
            "assembler": {
                "emitted": self.assembler.emitted,
                "incomplete": self.assembler.incomplete,
                "clock_resets": self.assembler.usec_clock.resets + self.assembler.boot_clock.resets,
            },
            "statustext": {"sent": self.limiter.sent, "dropped": self.limiter.dropped},
            "requests_sent": self.requester.requests_sent if self.requester else 0,
        }
