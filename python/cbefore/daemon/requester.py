"""Stream requests: ``MAV_CMD_SET_MESSAGE_INTERVAL`` for the ESC telemetry (and ATTITUDE), and
the COMMAND_ACKs that answer them.

:meth:`StreamRequester.poll` returns the requests due: all of them at once when the ESC stream
is not fresh and the re-request time has come (first immediately, then after ``rerequest_s``,
doubling up to ``max_rerequest_s``); while the stream flows nothing is sent and the backoff
resets. COMMAND_ACKs of SET_MESSAGE_INTERVAL are matched in order (the ACK does not name the
message); :meth:`StreamRequester.expired` reports requests without an ACK after
``ack_timeout_s``. While the link is down (:meth:`StreamRequester.link_down`) the caller does
not poll: requests sent into a closed or silent link would only time out. Times are local
seconds, passed in.
"""

from __future__ import annotations

from dataclasses import dataclass

from cbefore.daemon.actions import SetMessageInterval
from cbefore.daemon.vehicle import Vehicle

__all__ = ["StreamRequester"]

#: Requests remembered for matching ACKs; older ones are forgotten (never acknowledged).
_MAX_PENDING = 32


@dataclass
class _Pending:
    message_id: int
    sent_at: float


class StreamRequester:
    """Requests the ESC telemetry (and ATTITUDE) streams and checks the acknowledgements."""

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

    def link_down(self) -> None:
        """The link went away: requests in flight are forgotten, not timed out (their ACKs
        cannot come back); nothing is requested until :meth:`restart` (traffic again)."""
        self._pending.clear()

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
        del self._pending[: max(0, len(self._pending) - _MAX_PENDING)]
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
