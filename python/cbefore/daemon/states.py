"""The daemon's states and how they appear on the wire.

The daemon's state is the monitor's (``cbefore.STATE_NAMES``) plus ``waiting`` (no autopilot
HEARTBEAT, or no ESC telemetry yet). It is published as

* the HEARTBEAT's ``system_status`` (:func:`heartbeat_status`);
* a number, :data:`WIRE_CODES`, sent as the HEARTBEAT's ``custom_mode`` and as the
  ``cbf_state`` NAMED_VALUE_FLOAT (:func:`named_values`).

The numbers are a wire protocol that GCS scripts and autopilot scripts read, so they are fixed
in the table below and documented (docs/deployment.md); they are *not* the core's state codes
(``StepResult.state_code``), which may be renumbered when the core gains a state. A core state
without an entry here stops the daemon at start (:func:`check_wire_codes`) and fails the test of
the table, instead of silently shifting the others.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from types import MappingProxyType

import cbefore
from cbefore import mavlink_ids as mav
from cbefore.daemon.actions import NamedValue
from cbefore.errors import CbeforeError

__all__ = [
    "DAEMON_STATES",
    "WIRE_CODES",
    "check_wire_codes",
    "heartbeat_status",
    "largest_probability",
    "named_values",
    "state_code",
]

#: Daemon state -> its number on the wire (HEARTBEAT ``custom_mode``, ``cbf_state``). Never
#: renumber an entry; a new state takes the next free number.
WIRE_CODES: Mapping[str, int] = MappingProxyType(
    {
        "inactive": 0,
        "warming_up": 1,
        "nominal": 2,
        "forecast": 3,
        "loc": 4,
        "degraded": 5,
        "waiting": 6,
        "oscillation": 7,
    }
)

#: Daemon states: the monitor's states (``cbefore.STATE_NAMES``) plus ``waiting``.
DAEMON_STATES: tuple[str, ...] = (*cbefore.STATE_NAMES, "waiting")


def check_wire_codes() -> None:
    """Raises :class:`cbefore.errors.CbeforeError` when a daemon state has no wire code (a state
    the core gained): the daemon must not start with states it cannot publish."""
    missing = [s for s in DAEMON_STATES if s not in WIRE_CODES]
    if missing:
        raise CbeforeError(f"daemon states without a wire code in WIRE_CODES: {missing}")


def state_code(state: str) -> int:
    """The wire number of daemon ``state`` (:data:`WIRE_CODES`)."""
    return WIRE_CODES[state]


def heartbeat_status(state: str) -> int:
    """HEARTBEAT ``system_status`` (MAV_STATE) of daemon ``state``: BOOT while waiting, STANDBY
    while inactive or warming up, ACTIVE while monitoring (forecast, LOC and the oscillation
    advisory are the monitor working; the warning itself is the STATUSTEXT), CRITICAL while
    degraded."""
    return {
        "waiting": mav.MAV_STATE_BOOT,
        "inactive": mav.MAV_STATE_STANDBY,
        "warming_up": mav.MAV_STATE_STANDBY,
        "nominal": mav.MAV_STATE_ACTIVE,
        "forecast": mav.MAV_STATE_ACTIVE,
        "loc": mav.MAV_STATE_ACTIVE,
        "oscillation": mav.MAV_STATE_ACTIVE,
        "degraded": mav.MAV_STATE_CRITICAL,
    }[state]


def largest_probability(result: cbefore.StepResult | None) -> float | None:
    """The largest finite detector-window probability of ``result`` (None: none)."""
    if result is None:
        return None
    probs = [x for x in result.window_probability if math.isfinite(x)]
    return max(probs) if probs else None


def named_values(state: str, result: cbefore.StepResult | None) -> list[NamedValue]:
    """The NAMED_VALUE_FLOATs of daemon ``state`` with the monitor's last step ``result``:
    ``cbf_dtloc`` (time to LOC, s; -1 when none), ``cbf_p`` (largest window probability, 0
    unless monitoring), ``cbf_state`` (:data:`WIRE_CODES`)."""
    dt = -1.0
    p = 0.0
    if result is not None and state in ("forecast", "loc", "nominal", "oscillation"):
        d = result.dt_loc_s
        dt = float(d) if d is not None and math.isfinite(d) else -1.0
        p = largest_probability(result) or 0.0
    return [
        NamedValue("cbf_dtloc", dt),
        NamedValue("cbf_p", p),
        NamedValue("cbf_state", float(state_code(state))),
    ]
