"""Opt-in protection: act on a LOC forecast that comes soon after a rate-controller change.

``cbefore monitor --protect revert`` or ``--protect mode:NAME`` (off by default; the risks are
in docs/deployment.md, "Protection"). :class:`Protector` watches the allowlisted parameters
(:class:`cbefore.daemon.params.ParamTracker`) and the daemon's state. When the state turns to
``forecast`` or ``loc`` within ``window_s`` of someone changing an allowlisted parameter, it
acts once per episode:

* ``revert``: PARAM_SET of every allowlisted parameter that differs from its known-good value
  (the value flown nominally for ``good_after_s``), then waits for each PARAM_VALUE echo; a
  missing echo is re-sent every ``echo_timeout_s`` up to ``retries`` times, a wrong or missing
  echo after that is a reported failure;
* ``mode:NAME``: MAV_CMD_DO_SET_MODE with the autopilot's custom mode for NAME (pymavlink's
  ArduCopter and PX4 mode tables), then waits for its COMMAND_ACK the same way; a refusal is a
  reported failure.

With ``early_p`` (``--protect-early-p``) it also acts, inside the window only, as soon as the
largest detector-window probability reaches ``early_p`` (below the profile's threshold, so
before the forecast): the early trigger for changes that diverge faster than the forecast
comes (docs/results/sitl_protect.md measures it).

An episode ends when the monitor has been nominal for ``good_after_s`` again; a forecast in the
same episode never acts twice. Every action and outcome is an event-log line (``protect``) and
a STATUSTEXT; a forecast with no recent change is logged once per episode (``no_action``).
Times: ``now`` is local seconds (the re-send timeouts are about the link), ``t`` the monitor's
clock (the autopilot's, so the window and the known-good time are flight time also in a SITL
run at ``--speedup``); both are passed in.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from cbefore import mavlink_ids as mav
from cbefore.daemon.actions import (
    Action,
    Event,
    Notice,
    ParamRequestRead,
    ParamSet,
    SetMode,
    StatusText,
)
from cbefore.daemon.params import ParamTracker, default_params, same_value
from cbefore.daemon.vehicle import Vehicle
from cbefore.errors import ConfigError

__all__ = ["ProtectConfig", "Protector", "mode_numbers"]

_WARNING_STATES = ("forecast", "loc")
#: Rounds of PARAM_REQUEST_READ for the names not read yet.
_REQUEST_ROUNDS = 3


def _link() -> Any:
    """The daemon's link dialect (loaded once the link decoded anything): MAV_CMD_DO_SET_MODE
    and MAV_PARAM_TYPE are not among the enums ``cbefore.mavlink_ids`` vendors."""
    from cbefore.sources._dialect import load_link_dialect

    return load_link_dialect()


def mode_numbers(name: str, kind: str, mav_type: int) -> tuple[int, int, int] | None:
    """(base_mode, custom_mode, custom_sub_mode) of mode ``name`` for MAV_CMD_DO_SET_MODE on an
    autopilot ``kind`` (``px4``, else ArduPilot) of MAV_TYPE ``mav_type``; None when unknown."""
    from pymavlink import mavutil

    if kind == "px4":
        px4 = mavutil.px4_map.get(name)
        return None if px4 is None else (int(px4[0]), int(px4[1]), int(px4[2]))
    table = mavutil.mode_mapping_byname(mav_type) or {}
    number = table.get(name)
    return None if number is None else (mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, int(number), 0)


def _known_mode(name: str) -> bool:
    from pymavlink import mavutil

    return name in mavutil.px4_map or name in (mavutil.mode_mapping_byname(2) or {})


@dataclass(frozen=True, kw_only=True)
class ProtectConfig:
    """Settings of :class:`Protector` (local seconds)."""

    #: ``revert`` or ``mode``.
    action: str
    #: The mode of ``mode`` (ArduCopter or PX4 name, e.g. ALT_HOLD, LAND, ALTCTL).
    mode: str | None = None
    #: Act only on a forecast within this long of an allowlisted change, (0, 600] s.
    window_s: float = 10.0
    #: The allowlist (exact names or fnmatch patterns); None: the autopilot's rate controllers
    #: (:func:`cbefore.daemon.params.default_params`).
    params: tuple[str, ...] | None = None
    #: Values flown nominally this long are known good; an episode ends after this long
    #: nominal, (0, 600] s.
    good_after_s: float = 5.0
    #: An unanswered PARAM_SET / DO_SET_MODE is sent again after this long, (0, 10] s.
    echo_timeout_s: float = 0.3
    #: Sends of each PARAM_SET / DO_SET_MODE before it is reported failed, 1..10.
    retries: int = 3
    #: Parameters not read yet are requested again this often, (0, 600] s.
    request_s: float = 2.0
    #: Also act within the window once the largest window probability reaches this, (0, 1);
    #: None: only on a forecast or LOC.
    early_p: float | None = None

    def __post_init__(self) -> None:
        if self.action not in ("revert", "mode"):
            raise ConfigError(f"--protect: unknown action {self.action!r} (revert or mode:NAME)")
        if self.action == "mode" and (self.mode is None or not _known_mode(self.mode)):
            raise ConfigError(
                f"--protect mode:{self.mode}: not an ArduCopter or PX4 mode name "
                "(e.g. ALT_HOLD, LAND, LOITER; PX4: ALTCTL, POSCTL, LAND)"
            )
        for name, lo, hi in (
            ("window_s", 0.0, 600.0),
            ("good_after_s", 0.0, 600.0),
            ("echo_timeout_s", 0.0, 10.0),
            ("request_s", 0.0, 600.0),
        ):
            v = float(getattr(self, name))
            if not (math.isfinite(v) and lo < v <= hi):
                raise ConfigError(f"protect {name} must be > {lo:g} and <= {hi:g}, got {v:g}")
        if self.early_p is not None and not 0.0 < self.early_p < 1.0:
            raise ConfigError(f"--protect-early-p must be in (0, 1), got {self.early_p:g}")
        if not 1 <= self.retries <= 10:
            raise ConfigError(f"protect retries must be 1..10, got {self.retries}")
        if self.params is not None and not self.params:
            raise ConfigError("--protect-params: empty allowlist")

    @staticmethod
    def parse(text: str, **kwargs: Any) -> ProtectConfig:
        """From ``--protect`` text: ``revert`` or ``mode:NAME``."""
        action, _, mode = text.partition(":")
        if action == "mode":
            return ProtectConfig(action="mode", mode=mode.strip().upper(), **kwargs)
        if mode:
            raise ConfigError(f"--protect {text}: revert takes no argument")
        return ProtectConfig(action=action, **kwargs)


class Protector:
    """Tracks the allowlisted parameters of ``vehicle`` and acts (module doc)."""

    def __init__(self, config: ProtectConfig, vehicle: Vehicle) -> None:
        self.config = config
        self.vehicle = vehicle
        names = config.params or default_params(vehicle.kind)
        self.tracker = ParamTracker(tuple(names), config.good_after_s, config.window_s)
        self.mode = (
            mode_numbers(config.mode, vehicle.kind, vehicle.mav_type)
            if config.action == "mode" and config.mode is not None
            else None
        )
        self.acted = False  # an action in this episode
        self._no_action_said = False
        self.pending: dict[str, list[float]] = {}  # name -> [target, sends, last send]
        self._mode_pending: list[float] | None = None  # [sends, last send]
        self._revert_failed = False  # a parameter of the current revert failed
        self._next_request = -math.inf
        self._rounds = 0
        self.actions = 0
        self.failures = 0

    def _target(self) -> tuple[int, int]:
        return self.vehicle.sysid, self.vehicle.compid

    def start(self, now: float) -> list[Action]:
        """At the vehicle's discovery (or after the link is back): request the parameters."""
        out: list[Action] = []
        if self.config.action == "mode" and self.mode is None:
            out.append(
                Notice(
                    f"--protect mode:{self.config.mode}: no such mode on this "
                    f"{self.vehicle.kind} autopilot; protection is off"
                )
            )
        self._next_request = now
        out += self._request(now)
        return out

    def _request(self, now: float) -> list[Action]:
        """PARAM_REQUEST_READ of the names not read yet, every ``request_s``, at most
        ``_REQUEST_ROUNDS`` times (a name the autopilot does not have is never answered)."""
        missing = self.tracker.missing()
        if now < self._next_request or not missing or self._rounds >= _REQUEST_ROUNDS:
            return []
        self._next_request = now + self.config.request_s
        self._rounds += 1
        out: list[Action] = [ParamRequestRead(*self._target(), n) for n in missing]
        if self._rounds == _REQUEST_ROUNDS:
            out.append(
                Notice(f"protect: no PARAM_VALUE yet for {', '.join(missing)}; last request")
            )
        return out

    # ------------------------------------------------------------------------ inputs
    def on_message(self, msg: Any, mtype: str, now: float, t: float | None) -> list[Action]:
        """PARAM_VALUE and COMMAND_ACK of the vehicle (``t``: the monitor's clock, or None)."""
        if mtype == "PARAM_VALUE":
            name, value = str(msg.param_id), float(msg.param_value)
            return self._on_param_value(name, value, int(msg.param_type), now, t)
        if mtype == "COMMAND_ACK" and int(msg.command) == _link().MAV_CMD_DO_SET_MODE:
            return self._on_mode_ack(int(msg.result), now)
        return []

    def _on_param_value(
        self, name: str, value: float, ptype: int, now: float, t: float | None
    ) -> list[Action]:
        out: list[Action] = []
        p = self.pending.get(name)
        own = p is not None and same_value(value, p[0])
        ch = self.tracker.on_value(name, value, ptype, -math.inf if t is None else t, own=own)
        if ch is not None:
            rec = {"event": "param", "mono": now, "t": t, "name": name, "old": ch.old}
            rec["value"] = value
            rec["own"] = own
            out.append(Event(rec))
        if p is None:
            return out
        del self.pending[name]
        if not own:  # the autopilot answered with another value (clamped, or a GCS wrote again)
            self._revert_failed = True
            out += self._outcome(now, False, f"{name} echo {value:g}, not {p[0]:g}")
        elif not self.pending and not self._revert_failed:
            out += self._outcome(now, True, "revert confirmed by PARAM_VALUE echo")
        return out

    def _on_mode_ack(self, result: int, now: float) -> list[Action]:
        if self._mode_pending is None:
            return []
        self._mode_pending = None
        if result == mav.MAV_RESULT_ACCEPTED:
            return self._outcome(now, True, f"mode {self.config.mode} accepted (COMMAND_ACK)")
        answer = mav.enum_name("MAV_RESULT", result) or str(result)
        return self._outcome(now, False, f"mode {self.config.mode} refused: {answer}")

    def on_state(
        self, state: str, reason: str | None, now: float, t: float, p_max: float | None = None
    ) -> list[Action]:
        """The daemon's (shown) state at local ``now``, monitor time ``t``, with the largest
        window probability ``p_max`` of the last step: known-good values, episodes, the
        trigger."""
        out: list[Action] = []
        if self.tracker.on_state(state, reason, t):
            good = dict(self.tracker.good)
            rec = {"event": "protect", "mono": now, "t": t, "what": "known_good", "values": good}
            out.append(Event(rec))
        if self.tracker.nominal_for(t) >= self.config.good_after_s:
            self.acted = False
            self._no_action_said = False
        early = self.config.early_p
        early_hit = early is not None and p_max is not None and p_max >= early
        if (state not in _WARNING_STATES and not early_hit) or self.acted:
            return out
        last = self.tracker.last_change
        if last is None or t - last > self.config.window_s:
            if not self._no_action_said and state in _WARNING_STATES:
                self._no_action_said = True
                since = None if last is None or not math.isfinite(last) else t - last
                rec = {"event": "protect", "mono": now, "what": "no_action", "state": state}
                rec.update(why="no allowlisted change within the window", since_change_s=since)
                out.append(Event(rec))
            return out
        self.acted = True
        self.actions += 1
        out += (
            self._revert(now, t - last)
            if self.config.action == "revert"
            else self._set_mode(now, t - last)
        )
        return out

    # ----------------------------------------------------------------------- actions
    def _announce(self, now: float, what: str, text: str, **fields: Any) -> list[Action]:
        rec = {"event": "protect", "mono": now, "what": what, "action": self.config.action}
        rec.update(fields)
        return [
            StatusText(mav.MAV_SEVERITY_CRITICAL, text),
            Event(rec),
            Notice(f"protect: {what}: {fields}"),
        ]

    def _revert(self, now: float, since: float) -> list[Action]:
        changed = self.tracker.changed_since_good()
        if not changed:
            why = "no known-good values yet" if not self.tracker.good else "nothing differs"
            self.failures += 1
            return self._announce(
                now,
                "failed",
                f"cbefore: PROTECT revert: {why}"[:50],
                ok=False,
                why=why,
                since_change_s=since,
            )
        out = self._announce(
            now,
            "revert",
            f"cbefore: PROTECT revert {len(changed)} param(s)",
            params={n: {"from": cur, "to": good} for n, (good, cur) in changed.items()},
            since_change_s=since,
        )
        self._revert_failed = False
        for name, (good, _cur) in changed.items():
            self.pending[name] = [good, 1.0, now]
            out.append(self._param_set(name, good))
        return out

    def _param_set(self, name: str, value: float) -> ParamSet:
        ptype = self.tracker.types.get(name, _link().MAV_PARAM_TYPE_REAL32)
        return ParamSet(*self._target(), name, value, ptype)

    def _set_mode(self, now: float, since: float) -> list[Action]:
        if self.mode is None:
            self.failures += 1
            return self._announce(
                now,
                "failed",
                f"cbefore: PROTECT: no mode {self.config.mode}"[:50],
                ok=False,
                why="mode unknown to this autopilot",
            )
        self._mode_pending = [1.0, now]
        base, custom, sub = self.mode
        out = self._announce(
            now,
            "set_mode",
            f"cbefore: PROTECT mode {self.config.mode}",
            mode=self.config.mode,
            custom_mode=custom,
            since_change_s=since,
        )
        out.append(SetMode(*self._target(), base, custom, sub))
        return out

    def _outcome(self, now: float, ok: bool, why: str) -> list[Action]:
        if not ok:
            self.failures += 1
        verb = "OK" if ok else "FAILED"
        text = f"cbefore: {self.config.action} {verb}: {why}"[:50]
        rec = {"event": "protect", "mono": now, "what": "outcome", "action": self.config.action}
        rec.update(ok=ok, why=why)
        sev = mav.MAV_SEVERITY_WARNING if ok else mav.MAV_SEVERITY_CRITICAL
        return [StatusText(sev, text), Event(rec), Notice(f"protect: {verb}: {why}")]

    def poll(self, now: float) -> list[Action]:
        """Re-sends unanswered actions, reports the ones out of retries, re-requests params."""
        out = self._request(now)
        cfg = self.config
        for name, p in list(self.pending.items()):
            if now - p[2] < cfg.echo_timeout_s:
                continue
            if p[1] >= cfg.retries:
                del self.pending[name]
                self._revert_failed = True
                out += self._outcome(now, False, f"no PARAM_VALUE echo of {name}")
                continue
            p[1] += 1
            p[2] = now
            out.append(self._param_set(name, p[0]))
        m = self._mode_pending
        if m is not None and now - m[1] >= cfg.echo_timeout_s and self.mode is not None:
            if m[0] >= cfg.retries:
                self._mode_pending = None
                out += self._outcome(now, False, "no COMMAND_ACK for DO_SET_MODE")
            else:
                m[0] += 1
                m[1] = now
                out.append(SetMode(*self._target(), *self.mode))
        return out
