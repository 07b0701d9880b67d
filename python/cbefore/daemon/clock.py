"""Clocks of the daemon: the monitor runs on the sender's clock, the daemon on local time.

The monitor is fed rotor speeds stamped on the autopilot's clock, made continuous by
:class:`cbefore.sources.mavlink.EscAssembler`. When nothing arrives, nothing stamps a sample,
yet the monitor must still see the gap: :class:`SenderTimer` carries the sender clock forward
at local speed from the last sample.
"""

from __future__ import annotations

__all__ = ["SenderTimer"]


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
