"""Rate limiting and de-duplication of the daemon's STATUSTEXT, so a GCS is not flooded.

Rules (docs/deployment.md, "What it publishes"):

* a message with the same ``key`` as the last one sent within ``dedupe_s`` is dropped;
* WARNING and more severe (forecast, LOC, too slow) pass at once, never queued behind chatter
  (still de-duplicated; they use up a token when there is one);
* others (NOTICE, INFO) need a token of a bucket of ``burst`` tokens refilled one per
  ``refill_s``; without one they wait in a single slot where the latest message wins (messages
  describe the current state, so an older pending one is stale) and :meth:`poll` releases it.

Times are local seconds, passed in.
"""

from __future__ import annotations

import math

from cbefore import mavlink_ids as mav
from cbefore.daemon.actions import StatusText

__all__ = ["StatusTextLimiter"]


class StatusTextLimiter:
    """Token bucket + de-duplication + "latest wins" slot for STATUSTEXT (module docstring)."""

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
        if msg.severity <= mav.MAV_SEVERITY_WARNING:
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
