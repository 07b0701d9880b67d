"""Clocks of the daemon: the monitor runs on the sender's clock, the daemon on local time.

The monitor is fed rotor speeds stamped on the autopilot's clock, made continuous by
:class:`cbefore.sources.mavlink.EscAssembler`. When nothing arrives, nothing stamps a sample,
yet the monitor must still see the gap: :class:`SenderTimer` carries the sender clock forward
at local speed from the last sample.
"""

from __future__ import annotations

__all__ = ["AutopilotClock", "SenderTimer"]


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


class AutopilotClock:
    """Maps the monitor's clock back to the autopilot's own, for the event log.

    The monitor's clock (:class:`cbefore.sources.mavlink.EscAssembler`) is the autopilot's
    stamps shifted by a constant: the first stamp is anchored to its local arrival time (so
    the monitor's times read like CLOCK_MONOTONIC), and re-anchored when the autopilot's clock
    resets (a reboot), so that it never runs back. Subtracting the shift in force gives the
    autopilot's time again: seconds since its boot as it stamps them (PX4: ESC_STATUS
    ``time_usec``; ArduPilot: the ``time_boot_ms`` of the ATTITUDE that times its
    ESC_TELEMETRY, 1 ms resolution), restarting near 0 after a reboot.

    :meth:`sample` takes each vector's monitor time and the autopilot stamp it came from
    (None when it had none: the assembler then used the receive time, and so does nothing
    here map back).
    """

    def __init__(self) -> None:
        self.shift: float | None = None

    def sample(self, monitor_s: float, autopilot_s: float | None) -> None:
        """Records the vector at monitor time ``monitor_s`` stamped ``autopilot_s``."""
        self.shift = None if autopilot_s is None else monitor_s - autopilot_s

    def autopilot_time(self, monitor_s: float | None) -> float | None:
        """The autopilot's time of monitor time ``monitor_s`` (None when unknown)."""
        if monitor_s is None or self.shift is None:
            return None
        return monitor_s - self.shift
