"""The ESC rotor-speed assembler for decoded pymavlink messages (live links, pymavlink path).

:class:`EscAssembler` feeds pymavlink message objects to the Rust assembler of
``cbefore-mavlink`` (``cbefore._core.EscAssembler``), the same one the Rust tlog path runs over
a whole file, so the rules (sender clocks, ESC grouping, ATTITUDE pairing; docs/readers.md
"Time source") exist once.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from cbefore import _core
from cbefore import mavlink_ids as mav
from cbefore.sources.base import FloatArray

__all__ = ["ClockResets", "EscAssembler"]


@dataclass(frozen=True)
class ClockResets:
    """Read-only view of one sender clock's re-anchorings."""

    resets: int


class EscAssembler:
    """Assembles full rotor-speed vectors from decoded pymavlink messages.

    Feed every message (with its receive time, seconds) to :meth:`feed`; it returns
    ``(t_s, rpm)`` when a message completes a vector (all ESC groups of one time), else None.
    ``t_s`` is on the sender's clock anchored to receive time. ATTITUDE messages are used as
    the sender clock of ESC_TELEMETRY (which has none).

    ``n_motors``: when known (e.g. from the HEARTBEAT's MAV_TYPE) vectors have that length;
    when None the ESC groups are learned from the first cycle (the first vector is skipped)
    and vectors have 4 entries per group (unused slots of the last group read 0).
    """

    def __init__(self, n_motors: int | None = None, *, max_clock_age_s: float = 0.05) -> None:
        self._asm = _core.EscAssembler(n_motors, max_clock_age_s=max_clock_age_s)

    @property
    def n_motors(self) -> int | None:
        """The motor count given at construction."""
        return self._asm.n_motors

    @property
    def max_clock_age_s(self) -> float:
        """How old an ATTITUDE may be to time an ESC_TELEMETRY, seconds."""
        return self._asm.max_clock_age_s

    @property
    def groups(self) -> list[int] | None:
        """First-ESC index of each group (known after the first cycle)."""
        return self._asm.groups

    @property
    def source(self) -> str | None:
        """``"ESC_STATUS"`` or ``"ESC_TELEMETRY"`` once an ESC message was seen."""
        return self._asm.source

    @property
    def emitted(self) -> int:
        """Vectors completed."""
        return self._asm.emitted

    @property
    def incomplete(self) -> int:
        """Vectors dropped incomplete."""
        return self._asm.incomplete

    @property
    def receive_time_rows(self) -> int:
        """Messages timed by receive time (no sender time)."""
        return self._asm.receive_time_rows

    @property
    def extrapolated_rows(self) -> int:
        """ESC_TELEMETRY timed by the last ATTITUDE extrapolated by receive time."""
        return self._asm.extrapolated_rows

    @property
    def usec_clock(self) -> ClockResets:
        """The ``time_usec`` clock's re-anchorings."""
        return ClockResets(self._asm.usec_clock_resets)

    @property
    def boot_clock(self) -> ClockResets:
        """The ``time_boot_ms`` clock's re-anchorings."""
        return ClockResets(self._asm.boot_clock_resets)

    @property
    def clock_resets(self) -> int:
        """Re-anchorings of both sender clocks."""
        return self._asm.usec_clock_resets + self._asm.boot_clock_resets

    def sender_time_boot(self, msg: Any, recv_s: float) -> float:
        """Maps a ``time_boot_ms`` message (ATTITUDE...) onto the continuous clock."""
        return self._asm.attitude(int(msg.time_boot_ms), recv_s)

    def feed(self, msg: Any, recv_s: float) -> tuple[float, FloatArray] | None:
        """Feeds one decoded message; returns a completed ``(t_s, rpm)`` or None."""
        mid = msg.get_msgId()
        if mid == mav.MAVLINK_MSG_ID_ESC_STATUS:
            return self._asm.esc_status(int(msg.index), int(msg.time_usec), msg.rpm, recv_s)
        first = mav.ESC_TELEMETRY_FIRST_INDEX.get(mid)
        if first is not None:
            return self._asm.esc_telemetry(first, msg.rpm, recv_s)
        if mid == mav.MAVLINK_MSG_ID_ATTITUDE and getattr(msg, "time_boot_ms", 0):
            self._asm.attitude(int(msg.time_boot_ms), recv_s)
        return None
