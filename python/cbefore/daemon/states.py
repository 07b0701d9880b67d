"""The daemon's states and how they appear on the wire.

The daemon's state is the monitor's (``cbefore.STATE_NAMES``) plus ``waiting`` (no autopilot
HEARTBEAT, or no ESC telemetry yet). It is published as the HEARTBEAT's ``system_status``
(:func:`heartbeat_status`) and, as a number, as the HEARTBEAT's ``custom_mode`` and the
``cbf_state`` NAMED_VALUE_FLOAT (:func:`state_code`). docs/deployment.md has the table.
"""

from __future__ import annotations

import cbefore
from cbefore import mavlink_ids as mav

__all__ = ["DAEMON_STATES", "heartbeat_status", "state_code"]

#: Daemon states: the monitor's states (``cbefore.STATE_NAMES``, same codes) plus ``waiting``.
DAEMON_STATES: tuple[str, ...] = (*cbefore.STATE_NAMES, "waiting")


def state_code(state: str) -> int:
    """The number of ``state`` sent as HEARTBEAT ``custom_mode`` and ``cbf_state``."""
    return DAEMON_STATES.index(state)


def heartbeat_status(state: str) -> int:
    """HEARTBEAT ``system_status`` (MAV_STATE) of daemon ``state``: BOOT while waiting, STANDBY
    while inactive or warming up, ACTIVE while monitoring (forecast and LOC are the monitor
    working; the warning itself is the STATUSTEXT), CRITICAL while degraded."""
    return {
        "waiting": mav.MAV_STATE_BOOT,
        "inactive": mav.MAV_STATE_STANDBY,
        "warming_up": mav.MAV_STATE_STANDBY,
        "nominal": mav.MAV_STATE_ACTIVE,
        "forecast": mav.MAV_STATE_ACTIVE,
        "loc": mav.MAV_STATE_ACTIVE,
        "degraded": mav.MAV_STATE_CRITICAL,
    }[state]
