"""Decisions of the daemon, without I/O: time is always passed in.

:class:`DaemonCore` takes decoded pymavlink messages (``on_message(msg, now)``) and timer calls
(``on_timer(now)``) and returns :data:`~cbefore.daemon.actions.Action` values that the I/O loop
(:mod:`cbefore.daemon.runner`) carries out in order: MAVLink messages to send, JSONL events to
write, lines for stderr. ``now`` is a local monotonic time in seconds; the monitor itself is fed
the *sender's* clock only (:class:`cbefore.sources.mavlink.EscAssembler`), and the gap timer maps
local time onto it (:class:`~cbefore.daemon.clock.SenderTimer`), so no clock is read in here.

It puts together the pieces of the package: :mod:`~cbefore.daemon.vehicle` (which HEARTBEAT is
the autopilot), :mod:`~cbefore.daemon.requester` (stream requests and ACKs),
:mod:`~cbefore.daemon.shown` (when it is said: holds, repeats, the STATUSTEXT limiter),
:mod:`~cbefore.daemon.texts` (what is said),
:mod:`~cbefore.daemon.states` (state codes on the wire) and :mod:`~cbefore.daemon.config`.
"""

from __future__ import annotations

import math
from typing import Any

import cbefore
from cbefore import mavlink_ids as mav
from cbefore.daemon.actions import Action, Event, Heartbeat, NamedValue, Notice, StatusText
from cbefore.daemon.attitude import TiltFeed
from cbefore.daemon.clock import AutopilotClock, SenderTimer
from cbefore.daemon.config import DaemonConfig
from cbefore.daemon.events import state_record
from cbefore.daemon.protect import Protector
from cbefore.daemon.requester import StreamRequester
from cbefore.daemon.shown import Announcer
from cbefore.daemon.states import (
    check_wire_codes,
    heartbeat_status,
    largest_probability,
    named_values,
    state_code,
)
from cbefore.daemon.texts import no_esc_notice, rate_notice, refused_notice, state_message
from cbefore.daemon.vehicle import Vehicle, VehicleFinder
from cbefore.events import StateEventBuilder
from cbefore.sources.mavlink import EscAssembler

__all__ = ["DaemonCore"]

#: Counters of the summary line.
_COUNTERS = (
    "messages",
    "bad_data",
    "undecoded",
    "ignored_system",
    "esc_messages",
    "vectors",
    "state_changes",
    "gaps_by_timer",
    "acks",
    "link_losses",
    "repeats",
)
_ESC_TYPES = frozenset(
    {"ESC_STATUS", "ESC_TELEMETRY_1_TO_4", "ESC_TELEMETRY_5_TO_8", "ESC_TELEMETRY_9_TO_12"}
)


class DaemonCore:
    """The daemon's logic: messages and timer calls in, :data:`Action` lists out."""

    def __init__(self, profile: cbefore.Profile, config: DaemonConfig, now: float) -> None:
        check_wire_codes()
        self.profile = profile
        self.config = config
        self.stream = cbefore.StreamMonitor(profile, max_gap_s=config.max_gap_s)
        self.events = StateEventBuilder(profile)
        self.announcer = Announcer(config)
        self.limiter = self.announcer.limiter
        self.n_motors = profile.layout.motor_count
        self.assembler = EscAssembler(self.n_motors)
        self.timer = SenderTimer()
        self.autopilot_clock = AutopilotClock()
        self.tilt = TiltFeed(config.attitude_fresh_s)  # for the oscillation advisory
        self.finder = VehicleFinder(self.n_motors, profile.layout.name)
        self.vehicle: Vehicle | None = None
        self.requester: StreamRequester | None = None
        self.protector: Protector | None = None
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
        self.counters: dict[str, int] = dict.fromkeys(_COUNTERS, 0)

    # -------------------------------------------------------------------------- inputs
    def on_message(self, msg: Any, now: float) -> list[Action]:
        """Handles one decoded message received at local time ``now``."""
        out: list[Action] = []
        mtype = msg.get_type()
        self.counters["messages"] += 1
        if mtype == "BAD_DATA":
            self.counters["bad_data"] += 1
            return out
        if mtype.startswith("UNKNOWN"):  # a message the link's small dialect does not decode
            self.counters["undecoded"] += 1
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
        if self.protector is not None and mtype in ("PARAM_VALUE", "COMMAND_ACK"):
            t = self.timer.now(now)
            out += self.announcer.route(self.protector.on_message(msg, mtype, now, t), now)
        if mtype in _ESC_TYPES or mtype == "ATTITUDE":
            self._on_rotor_speed_source(msg, mtype, now, out)
        elif mtype == "HEARTBEAT":
            if int(msg.get_srcComponent()) == self.vehicle.compid:
                self.vehicle.armed = bool(int(msg.base_mode) & mav.MAV_MODE_FLAG_SAFETY_ARMED)
        elif (
            mtype == "COMMAND_ACK"
            and int(msg.command) == mav.MAV_CMD_SET_MESSAGE_INTERVAL
            and self.requester is not None
        ):
            self._on_ack(int(msg.result), now, out)
        return out

    def _on_rotor_speed_source(self, msg: Any, mtype: str, now: float, out: list[Action]) -> None:
        if mtype == "ESC_STATUS":
            self.last_esc_stamp_us = int(msg.time_usec)
        elif mtype == "ATTITUDE":
            self._att_stamp_us = int(msg.time_boot_ms) * 1000
            self.tilt.on_attitude(msg, now)
        else:
            self.last_esc_stamp_us = self._att_stamp_us
        if mtype != "ATTITUDE":
            self.counters["esc_messages"] += 1
            self.last_esc = now
        asm = self.assembler
        counted = (asm.receive_time_rows, asm.extrapolated_rows)
        vec = asm.feed(msg, now)
        if vec is None:
            return
        if asm.receive_time_rows != counted[0] or not self.last_esc_stamp_us:
            self.autopilot_clock.sample(vec[0], None)  # timed by its arrival: no stamp
        elif asm.extrapolated_rows == counted[1]:  # (extrapolated: the last shift holds)
            self.autopilot_clock.sample(vec[0], self.last_esc_stamp_us * 1e-6)
        self._push(vec[0], vec[1], now, out)

    def _on_ack(self, result: int, now: float, out: list[Action]) -> None:
        assert self.requester is not None
        self.counters["acks"] += 1
        mid = self.requester.on_ack(result)
        name = mav.message_name(mid) if mid is not None else None
        out.append(Event({"event": "ack", "mono": now, "message": name, "result": result}))
        if result != mav.MAV_RESULT_ACCEPTED:
            out.append(Notice(refused_notice(name, result)))

    def on_link_closed(self, now: float) -> list[Action]:
        """The connection itself went away at local ``now`` (TCP reset, serial device gone):
        degraded/link_lost at once instead of after the gap timer. The runner logs the event
        and reconnects; the first message from the vehicle afterwards clears it."""
        out: list[Action] = []
        if not self.link_lost:
            self._link_down()
            self._link_closed = True
        self._update_state(now, out)
        return out

    def _link_down(self) -> None:
        """The link is lost (closed, or silent for ``link_timeout_s``): no requests into it
        until traffic is back (:meth:`on_message` restarts them)."""
        self.link_lost = True
        self.counters["link_losses"] += 1
        if self.requester is not None:
            self.requester.link_down()

    def on_link_opened(self, now: float) -> list[Action]:
        """The runner (re)opened the connection at local ``now``. Streams are requested again
        once the vehicle is heard on it (the autopilot may have rebooted meanwhile)."""
        if self.requester is not None:
            self.requester.restart()
        return []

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
                self._link_down()
                out.append(
                    Notice(
                        f"no traffic from autopilot {self.vehicle.sysid} for "
                        f"{now - self.last_rx:.1f} s: link lost, waiting"
                    )
                )
                out.append(Event({"event": "link", "mono": now, "up": False}))
            if self.requester is not None and not self.link_lost:
                fresh = self.last_esc is not None and now - self.last_esc < cfg.esc_fresh_s
                out.extend(self.requester.poll(now, fresh))
                for mid in self.requester.expired(now):
                    if not fresh:
                        name = mav.message_name(mid)
                        out.append(Notice(f"no COMMAND_ACK for SET_MESSAGE_INTERVAL({name})"))
            self._no_esc_check(now, out)
            if self.protector is not None and not self.link_lost:
                out += self.announcer.route(self.protector.poll(now), now)
        self._update_state(now, out)
        if now >= self._next_hb:
            self._next_hb = max(self._next_hb + cfg.heartbeat_s, now)
            if self.vehicle is not None or cfg.announce_before_vehicle:
                out.append(Heartbeat(heartbeat_status(self.state), state_code(self.state)))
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
        """The NAMED_VALUE_FLOATs of the current state (:func:`states.named_values`)."""
        return named_values(self.state, self.last_result)

    def _maybe_vehicle(self, msg: Any, now: float, out: list[Action]) -> None:
        src = int(msg.get_srcSystem())
        if self.config.target_system is not None and src != self.config.target_system:
            self.counters["ignored_system"] += 1
            return
        v, said = self.finder.find(msg)
        out.extend(said)
        if v is None:
            return
        self.vehicle = v
        self.vehicle_found_at = now
        self.last_rx = now
        rate = self.profile.sample_rate_hz
        esc_ids = v.esc_message_ids(self.n_motors)
        rates = dict.fromkeys(esc_ids, rate)
        att_hz = rate if v.kind == "ardupilot" else self.config.attitude_hz
        rates[mav.MAVLINK_MSG_ID_ATTITUDE] = att_hz
        cfg = self.config
        self.requester = StreamRequester(
            v,
            rates,
            rerequest_s=cfg.rerequest_s,
            max_rerequest_s=cfg.max_rerequest_s,
            ack_timeout_s=cfg.ack_timeout_s,
        )
        names = [mav.message_name(m) for m in esc_ids]
        out.append(
            Notice(
                f"autopilot found: system {src} component {v.compid}, {v.kind}, MAV_TYPE "
                f"{v.mav_type}; requesting {', '.join(names)} at {rate:g} Hz"
            )
        )
        rec = {"event": "vehicle", "mono": now, "sysid": src, "compid": v.compid}
        rec.update(autopilot=v.kind, mav_type=v.mav_type, esc_messages=names, rate_hz=rate)
        out.append(Event(rec))
        out.extend(self.requester.poll(now, False))
        if cfg.protect is not None:
            self.protector = Protector(cfg.protect, v)
            out += self.announcer.route(self.protector.start(now), now)

    def _push(self, t: float, rpm: Any, now: float, out: list[Action]) -> None:
        self.counters["vectors"] += 1
        self.ever_esc = True
        self.timer.sample(t, now)
        armed = self.vehicle.armed if self.vehicle is not None else None
        self.stream.set_tilt(self.tilt.tilt_deg(now))
        results, _outcome = self.stream.push(t, rpm, armed)
        if results:
            self.last_result = results[-1]
            # a state change inside a burst is announced too (unless the input overrides)
            if self.stream.health == "ok" and not self.link_lost:
                for r in results[:-1]:
                    self._show((r.state, r.reason), now, out, r)
        self._update_state(now, out)

    def _derive(self, now: float) -> tuple[str, str | None]:
        """The daemon's (state, reason) before the flat hold: the link and the vehicle, then
        the stream's status (the monitor's, or degraded with the input's reason: gap, too
        slow, invalid input)."""
        if self.vehicle is None:
            return ("waiting", None)
        if self.link_lost:
            return ("degraded", "link_lost")
        if not self.ever_esc:
            found = self.vehicle_found_at if self.vehicle_found_at is not None else now
            if now - found > self.config.no_esc_warn_s:
                return ("degraded", "no_telemetry")
            return ("waiting", None)  # as before the vehicle was heard: no state change
        return self.stream.status

    def _show(self, raw: tuple[str, str | None], now: float, out: list[Action], r: Any) -> None:
        state, reason = self.announcer.flat_hold.filter((self.state, self.reason), raw, now)
        if state != self.state or reason != self.reason:
            self._set_state(state, reason, now, out, r)

    @property
    def _shown(self) -> tuple[str, str | None]:
        return (self.state, self.reason)

    def _update_state(self, now: float, out: list[Action]) -> None:
        self._show(self._derive(now), now, out, self.last_result)
        self._announce_lasting(now, out)
        t = self.timer.now(now)
        if self.protector is not None and t is not None:
            # the monitor's own probabilities, whatever the shown state (a flat hold)
            usable = not self.link_lost and self.stream.health == "ok"
            p = largest_probability(self.last_result) if usable else None
            out += self.announcer.route(self.protector.on_state(*self._shown, now, t, p), now)
        limiting = self.stream.limiting_rate_hz
        if self.state == "degraded" and self.reason == "too_slow":
            if not self._rate_reported and limiting is not None:
                self._rate_reported = True
                req, long = self.stream.required_rate_hz, self.stream.measured_rate_hz
                out.append(Notice(rate_notice(limiting, req, long)))
        else:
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
        st = self.announcer.changed(reason, (sev, text, key), now)
        if st is not None:
            out.append(st)
        t = self.autopilot_clock.autopilot_time(r.t if r is not None else self.timer.now(now))
        rec = state_record(
            self.events,
            state=state,
            prev=prev,
            reason=reason,
            t=t,
            mono=now,
            recv_mono=self.last_esc,
            esc_time_us=self.last_esc_stamp_us,
            dt_loc=dt,
            result=r,
            stream=self.stream,
            severity=sev,
            alert=st,
        )
        out.append(Event(rec))
        detail = f" ({reason})" if reason else ""
        out.append(Notice(f"state {prev} -> {state}{detail}: {text}"))

    def _announce_lasting(self, now: float, out: list[Action]) -> None:
        r = self.last_result
        dt = r.dt_loc_s if r is not None and self.state in ("forecast", "loc") else None
        st, rec = self.announcer.lasting(self.state, self.reason, dt, now)
        if st is not None:
            out.append(st)
        if rec is not None:
            self.counters["repeats"] += 1
            out.append(Event(rec))

    def _no_esc_check(self, now: float, out: list[Action]) -> None:
        v = self.vehicle
        if v is None or self.vehicle_found_at is None or self.ever_esc:
            return
        waited = now - self.vehicle_found_at
        if waited <= self.config.no_esc_warn_s:
            return
        if now - self._last_no_esc_notice < self.config.no_esc_repeat_s:
            return
        self._last_no_esc_notice = now
        names = [mav.message_name(m) for m in v.esc_message_ids(self.n_motors)]
        out.append(Notice(no_esc_notice(v.sysid, v.kind, names, waited)))
        if self.state == "degraded" and self.reason == "no_telemetry" and waited > 10.0:
            st = self.limiter.submit(
                now,
                "no_esc_repeat",
                StatusText(mav.MAV_SEVERITY_WARNING, "cbefore: no ESC telemetry"),
            )
            if st is not None:
                out.append(st)
