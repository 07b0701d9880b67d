"""The vehicle's tilt for the core's bounded-oscillation advisory, from the ATTITUDE stream.

The advisory (docs/algorithm.md section 14) replaces a LOC warning only while the attitude is
known and bounded, so the tilt it gets must be current: :class:`TiltFeed` keeps the last
ATTITUDE's ``max(|roll|, |pitch|)`` in degrees and reports it as unknown (NaN) once it is older
than ``fresh_s`` of local time (PX4 sends ATTITUDE at ``attitude_hz``, ArduPilot with each ESC
packet; a stream that stopped must not vouch for a bounded cycle).
"""

from __future__ import annotations

import math
from typing import Any

__all__ = ["TiltFeed"]


class TiltFeed:
    """The last ATTITUDE's tilt, degrees, while it is younger than ``fresh_s``."""

    def __init__(self, fresh_s: float) -> None:
        self.fresh_s = fresh_s
        self._tilt = math.nan
        self._at: float | None = None

    def on_attitude(self, msg: Any, now: float) -> None:
        """An ATTITUDE message (roll and pitch in radians) received at local ``now``."""
        roll, pitch = float(msg.roll), float(msg.pitch)
        self._tilt = math.degrees(max(abs(roll), abs(pitch)))
        self._at = now

    def tilt_deg(self, now: float) -> float:
        """The tilt at local ``now``: NaN before any ATTITUDE or when the last is stale."""
        if self._at is None or now - self._at > self.fresh_s:
            return math.nan
        return self._tilt
