"""The state the daemon shows, over time: a hold so a flat signal does not flap, and the repeat
of warnings that last.

The monitor decides each sample's state and reason (``StreamMonitor.status``); two rules of
*announcing* live here, because they are about what a person on the GCS sees, not about the
detection:

* :class:`FlatSignalHold`. SITL and real ESCs report rpm in steps (SITL: ~18 rpm, often the
  same on all four motors in a still hover), so a rotor-speed difference can be constant over an
  indicator window and the core says ``flat_signal`` for a few tenths of a second, then not,
  then again. The hold shows a flat spell at once (the state on the wire stays true) but leaves
  it only after ``exit_s`` without a flat sample, so nearby spells merge into one. A warning, or
  any other degraded reason, ends the hold at once.
* :func:`notice_delay`. The STATUSTEXT of a flat spell waits until the monitor said flat for
  ``flat_notice_s``, and that of rotors stopped while armed for ``stopped_notice_s`` (ArduPilot
  reports rpm 0 for about a second after arming): a short spell is in the event log and on the
  wire (``cbf_state``, HEARTBEAT), not on the GCS screen. If it ends unsaid, the return to the
  state last said is not said either.
* :class:`Repeater`. A state that lasts and matters (``loc``, ``forecast``, the
  ``oscillation`` advisory, rotors stopped while armed) is announced again every
  ``repeat_s``: a bounded limit cycle can last 50 s, and one STATUSTEXT at its start is easy
  to miss.

:class:`Announcer` puts them together with the STATUSTEXT limiter for the core. Times are
local seconds, passed in.
"""

from __future__ import annotations

import math
from typing import Any

from cbefore.daemon.actions import StatusText
from cbefore.daemon.config import DaemonConfig
from cbefore.daemon.limiter import StatusTextLimiter
from cbefore.daemon.texts import repeat_message, state_message

__all__ = ["REPEATED", "Announcer", "FlatSignalHold", "Repeater", "notice_delay", "repeated"]

#: Shown (state, reason) pairs that the flat hold keeps showing the flat spell over: the
#: monitor working again, or the windows refilling. Anything else passes at once.
_HOLD_OVER = frozenset(
    {("nominal", "none"), ("warming_up", "filling"), ("degraded", "detector_lost")}
)

#: States whose announcement is repeated while they last.
REPEATED = frozenset({"loc", "forecast", "oscillation"})

Shown = tuple[str, str | None]


def notice_delay(reason: str | None, flat_notice_s: float, stopped_notice_s: float) -> float:
    """How long a state with ``reason`` lasts before its STATUSTEXT is sent (0: at once)."""
    if reason == "flat_signal":
        return flat_notice_s
    if reason == "rotors_stopped":
        return stopped_notice_s
    return 0.0


def repeated(state: str, reason: str | None) -> bool:
    """True when ``state``/``reason`` is announced again while it lasts."""
    return state in REPEATED or reason == "rotors_stopped"


class FlatSignalHold:
    """Keeps a flat-signal spell shown until ``exit_s`` passed without one (module doc)."""

    def __init__(self, exit_s: float) -> None:
        self.exit_s = exit_s
        self.since: float | None = None  # start of the shown flat spell
        self._clear_since: float | None = None  # the monitor stopped saying flat (held)

    @property
    def raw_flat(self) -> bool:
        """True while the monitor itself says flat (not only the hold)."""
        return self.since is not None and self._clear_since is None

    def filter(self, shown: Shown, raw: Shown, now: float) -> Shown:
        """The pair to show at ``now``: ``raw`` (the monitor's), or ``shown`` while held."""
        if raw[1] == "flat_signal":
            if self.since is None:
                self.since = now
            self._clear_since = None
            return raw
        if self.since is None:
            return raw
        if raw in _HOLD_OVER:
            if self._clear_since is None:
                self._clear_since = now
            if now - self._clear_since < self.exit_s:
                return shown
        self.since = None
        self._clear_since = None
        return raw


class Repeater:
    """Says when a lasting warning is due to be announced again (every ``repeat_s``)."""

    def __init__(self, repeat_s: float) -> None:
        self.repeat_s = repeat_s
        self.since = math.nan
        self._last = math.nan
        self.count = 0

    def started(self, now: float) -> None:
        """A new state was announced (or deliberately not) at ``now``."""
        self.since = now
        self._last = now

    def due(self, state: str, reason: str | None, now: float) -> bool:
        """True when ``state``/``reason`` lasts and ``repeat_s`` passed since it was last said."""
        if not repeated(state, reason) or not now - self._last >= self.repeat_s:
            return False
        self._last = now
        self.count += 1
        return True


class Announcer:
    """Which STATUSTEXT the core sends when: state changes (deferred for short flat and
    rotors-stopped spells), the deferred notices and the repeats, through one limiter."""

    def __init__(self, config: DaemonConfig) -> None:
        self.config = config
        self.limiter = StatusTextLimiter(
            config.statustext_burst, config.statustext_refill_s, config.statustext_dedupe_s
        )
        self.flat_hold = FlatSignalHold(config.flat_exit_s)
        self.repeater = Repeater(config.warning_repeat_s)
        self._said_key: str | None = None  # key of the last state STATUSTEXT submitted
        self._notice_at: float | None = None  # the current state's STATUSTEXT is deferred

    def submit(self, now: float, key: str, severity: int, text: str) -> StatusText | None:
        """Through the limiter: the STATUSTEXT to send now, or None."""
        return self.limiter.submit(now, key, StatusText(severity, text))

    def route(self, actions: list[Any], now: float) -> list[Any]:
        """``actions`` with each STATUSTEXT passed through the limiter (keyed by its text)."""
        out = []
        for a in actions:
            if isinstance(a, StatusText):
                a = self.limiter.submit(now, f"text:{a.text}", a)
            if a is not None:
                out.append(a)
        return out

    def changed(
        self, reason: str | None, message: tuple[int, str, str], now: float
    ) -> StatusText | None:
        """The STATUSTEXT of a change to a state with ``reason`` and ``message``
        (:func:`cbefore.daemon.texts.state_message`), or None: deferred, limited, or a return
        to the state last said after a spell that was never said."""
        sev, text, key = message
        unsaid = self._notice_at is not None
        cfg = self.config
        delay = notice_delay(reason, cfg.flat_notice_s, cfg.stopped_notice_s)
        self._notice_at = now + delay if delay > 0.0 else None
        self.repeater.started(now)
        if self._notice_at is not None or (unsaid and key == self._said_key):
            return None
        self._said_key = key
        return self.submit(now, key, sev, text)

    def lasting(
        self, state: str, reason: str | None, dt_loc_s: float | None, now: float
    ) -> tuple[StatusText | None, dict[str, Any] | None]:
        """A deferred notice now due, or the repeat of a lasting warning: (STATUSTEXT or None,
        the ``repeat`` event record or None)."""
        if self._notice_at is not None:
            still = reason != "flat_signal" or self.flat_hold.raw_flat
            if now < self._notice_at or not still:
                return None, None
            self._notice_at = None
            sev, text, key = state_message(state, reason)
            self._said_key = key
            self.repeater.started(now)
            return self.submit(now, key, sev, text), None
        if not self.repeater.due(state, reason, now):
            return None, None
        since = now - self.repeater.since
        sev, text, key = repeat_message(state, since, dt_loc_s)
        st = self.submit(now, f"{key}:repeat", sev, text)
        dt = dt_loc_s if dt_loc_s is not None and math.isfinite(dt_loc_s) else None
        rec = {"event": "repeat", "mono": now, "state": state, "reason": reason, "since_s": since}
        rec.update(dt_loc=dt, alert=st.text if st is not None else None)
        return st, rec
