"""Settings of the daemon core (:class:`DaemonConfig`), checked once at construction.

Times are seconds of the local monotonic clock, rates Hz. Each field's docstring gives its unit
and allowed range; a value outside raises :class:`DaemonConfigError`, a
:class:`cbefore.errors.ConfigError` that names the field (``cbefore monitor`` adds the option
that set it).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import TYPE_CHECKING

from cbefore.errors import ConfigError

if TYPE_CHECKING:
    from cbefore.daemon.protect import ProtectConfig

__all__ = ["DaemonConfig", "DaemonConfigError"]


class DaemonConfigError(ConfigError):
    """A :class:`DaemonConfig` (or runner option) value out of its range; ``field`` names it."""

    def __init__(self, field: str, message: str) -> None:
        super().__init__(message)
        self.field = field


#: field -> (lowest, highest, unit, why); both ends allowed unless the lowest is 0 (then
#: excluded: a zero period or timeout would spin or never wait).
_RANGES: dict[str, tuple[float, float, str, str]] = {
    "tick_s": (0.001, 0.05, "s", "the gap timer's period: a gap must show within 100 ms"),
    "heartbeat_s": (0.0, 60.0, "s", ""),
    "named_value_s": (0.0, 60.0, "s", ""),
    "link_timeout_s": (0.0, 3600.0, "s", ""),
    "esc_fresh_s": (0.0, 60.0, "s", ""),
    "attitude_fresh_s": (0.0, 60.0, "s", ""),
    "no_esc_warn_s": (0.0, 3600.0, "s", ""),
    "no_esc_repeat_s": (0.0, 3600.0, "s", ""),
    "rerequest_s": (0.0, 600.0, "s", ""),
    "max_rerequest_s": (0.0, 3600.0, "s", ""),
    "ack_timeout_s": (0.0, 60.0, "s", ""),
    "attitude_hz": (0.0, 1000.0, "Hz", ""),
    "max_gap_s": (0.0, 1.0, "s", ""),
    "statustext_burst": (1.0, 100.0, "messages", ""),
    "statustext_refill_s": (0.0, 3600.0, "s", ""),
    "statustext_dedupe_s": (0.0, 3600.0, "s", "0 turns de-duplication off"),
    "flat_notice_s": (0.0, 3600.0, "s", ""),
    "flat_exit_s": (0.0, 60.0, "s", ""),
    "stopped_notice_s": (0.0, 3600.0, "s", ""),
    "warning_repeat_s": (1.0, 3600.0, "s", "a bounded rate: at most one repeat a second"),
}


def check_range(name: str, value: float, lo: float, hi: float, unit: str, why: str = "") -> None:
    """Raises :class:`DaemonConfigError` unless ``lo <= value <= hi`` (``lo < value`` when
    ``lo`` is 0 and ``name`` is not a ``*dedupe_s``)."""
    open_lo = lo == 0.0 and not name.endswith("dedupe_s")
    ok = math.isfinite(value) and (lo < value if open_lo else lo <= value) and value <= hi
    if not ok:
        lo_text = f"> {lo:g}" if open_lo else f">= {lo:g}"
        note = f" ({why})" if why else ""
        raise DaemonConfigError(
            name, f"{name} must be {lo_text} and <= {hi:g} {unit}{note}, got {value:g}"
        )


@dataclass(frozen=True, kw_only=True)
class DaemonConfig:
    """Timing and identity settings of the daemon core (seconds of local time, Hz)."""

    #: Monitor only this autopilot system id, 1..255 (None: the first multirotor heard).
    target_system: int | None = None
    #: Period of the timer (gap timer, heartbeat, requests), 0.001..0.05 s.
    tick_s: float = 0.01
    #: Period of the daemon's HEARTBEAT, (0, 60] s.
    heartbeat_s: float = 1.0
    #: Period of the NAMED_VALUE_FLOAT outputs, (0, 60] s.
    named_value_s: float = 0.1
    #: No traffic at all from the autopilot for this long = link lost, (0, 3600] s.
    link_timeout_s: float = 3.0
    #: The ESC stream counts as flowing while its last message is younger, (0, 60] s.
    esc_fresh_s: float = 0.5
    #: The last ATTITUDE's tilt feeds the oscillation advisory while younger than this,
    #: (0, 60] s; older, the tilt is unknown and the advisory cannot come on.
    attitude_fresh_s: float = 0.5
    #: No ESC telemetry this long after the autopilot was found = degraded/no_telemetry,
    #: (0, 3600] s.
    no_esc_warn_s: float = 5.0
    #: Repeat the no-telemetry notice this often, (0, 3600] s.
    no_esc_repeat_s: float = 30.0
    #: First re-request of an absent stream, (0, 600] s; doubles up to ``max_rerequest_s``.
    rerequest_s: float = 2.0
    #: Longest re-request interval, [rerequest_s, 3600] s.
    max_rerequest_s: float = 10.0
    #: A stream request without COMMAND_ACK this long is reported, (0, 60] s.
    ack_timeout_s: float = 1.5
    #: ATTITUDE rate asked of PX4, (0, 1000] Hz (ArduPilot: the ESC rate, its clock source).
    attitude_hz: float = 50.0
    #: The monitor's gap limit (``StreamMonitor(max_gap_s=...)``), sender seconds, (0, 1].
    max_gap_s: float = 0.05
    #: STATUSTEXT token bucket size, 1..100 messages.
    statustext_burst: int = 4
    #: One STATUSTEXT token back per this long, (0, 3600] s.
    statustext_refill_s: float = 2.0
    #: The same STATUSTEXT again within this long is dropped, [0, 3600] s.
    statustext_dedupe_s: float = 2.0
    #: A flat-signal spell (quantised rpm, :mod:`cbefore.daemon.shown`) gets its STATUSTEXT
    #: once it lasted this long, (0, 3600] s.
    flat_notice_s: float = 1.0
    #: Rotors stopped while armed gets its STATUSTEXT once it lasted this long, (0, 3600] s
    #: (ArduPilot reports rpm 0 for about a second after arming).
    stopped_notice_s: float = 3.0
    #: A flat-signal spell ends only after this long without a flat sample, (0, 60] s.
    flat_exit_s: float = 1.0
    #: A lasting LOC, forecast, oscillation or rotors-stopped state is announced again this often,
    #: [1, 3600] s.
    warning_repeat_s: float = 5.0
    #: Send HEARTBEAT before any vehicle is found. Needed on links where the other end learns
    #: our address from what we send (``udpout``); elsewhere the daemon stays silent until it
    #: knows the vehicle's system id, which its messages then carry.
    announce_before_vehicle: bool = False
    #: Opt-in protection (``--protect``; :mod:`cbefore.daemon.protect`), None: off.
    protect: ProtectConfig | None = None

    def __post_init__(self) -> None:
        if self.target_system is not None and not 1 <= self.target_system <= 255:
            raise DaemonConfigError(
                "target_system", f"target_system must be 1..255, got {self.target_system}"
            )
        for f in fields(self):
            if f.name in _RANGES:
                check_range(f.name, float(getattr(self, f.name)), *_RANGES[f.name])
        if self.max_rerequest_s < self.rerequest_s:
            raise DaemonConfigError(
                "max_rerequest_s",
                f"max_rerequest_s ({self.max_rerequest_s:g} s) must be >= rerequest_s "
                f"({self.rerequest_s:g} s)",
            )
