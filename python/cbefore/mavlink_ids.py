"""The MAVLink vocabulary cbefore uses (message ids, commands, enum values, vehicle rules),
read from the generated dialect, so no number of common.xml is typed twice.

Every value comes from cbefore's dialect module (:func:`cbefore.sources._dialect.load_dialect`,
pymavlink's generator run on ``cbefore/dialects/cbefore.xml``), which is loaded on the first
access of a name, not at import: loading it may run mavgen once and sets ``MAVLINK20``
(:func:`cbefore.sources._dialect.use_mavlink2`), and importing this module must do neither.
So import the module, not names from it (``from ... import NAME`` resolves the name, and loads
the dialect, at import time)::

    from cbefore import mavlink_ids as mav

    if int(msg.command) == mav.MAV_CMD_SET_MESSAGE_INTERVAL: ...

The plain names are the dialect's own. The derived tables below are cbefore's rules written
with the dialect's names: which MAV_TYPEs are multirotors (and their motor count), which are
components rather than vehicles, where each ESC_TELEMETRY message's ESCs start.

Why here and not in ``sources/_dialect.py``: that module makes and caches the generated code;
this one is what the readers (``sources/mavlink.py``) and the daemon (``cbefore.daemon``)
share of it, and the daemon is not a log source.
"""

from __future__ import annotations

from collections.abc import Mapping
from types import MappingProxyType, ModuleType
from typing import TYPE_CHECKING, Any

from cbefore.sources._dialect import load_dialect

# The constants are module attributes resolved on access (see ``__getattr__``).
__all__ = ["enum_name", "message_name"]

# ------------------------------------------------------------------- names of the dialect
MAVLINK_MSG_ID_HEARTBEAT: int
MAVLINK_MSG_ID_ATTITUDE: int
MAVLINK_MSG_ID_COMMAND_ACK: int
MAVLINK_MSG_ID_ESC_STATUS: int
MAVLINK_MSG_ID_ESC_TELEMETRY_1_TO_4: int
MAVLINK_MSG_ID_ESC_TELEMETRY_5_TO_8: int
MAVLINK_MSG_ID_ESC_TELEMETRY_9_TO_12: int
MAV_CMD_SET_MESSAGE_INTERVAL: int
MAV_COMP_ID_AUTOPILOT1: int
MAV_COMP_ID_ONBOARD_COMPUTER: int
MAV_TYPE_GENERIC: int
MAV_TYPE_QUADROTOR: int
MAV_TYPE_ONBOARD_CONTROLLER: int
MAV_TYPE_GENERIC_MULTIROTOR: int
MAV_AUTOPILOT_GENERIC: int
MAV_AUTOPILOT_ARDUPILOTMEGA: int
MAV_AUTOPILOT_INVALID: int
MAV_AUTOPILOT_PX4: int
MAV_MODE_FLAG_SAFETY_ARMED: int
MAV_MODE_FLAG_CUSTOM_MODE_ENABLED: int
MAV_STATE_BOOT: int
MAV_STATE_STANDBY: int
MAV_STATE_ACTIVE: int
MAV_STATE_CRITICAL: int
MAV_RESULT_ACCEPTED: int
MAV_SEVERITY_EMERGENCY: int
MAV_SEVERITY_CRITICAL: int
MAV_SEVERITY_WARNING: int
MAV_SEVERITY_NOTICE: int
MAV_SEVERITY_INFO: int

# ---------------------------------------------------------------------- cbefore's tables
#: Multirotor MAV_TYPE -> motor count; ``None`` for MAV_TYPE_GENERIC_MULTIROTOR, whose count
#: the type does not say (the profile's layout or the data then decide).
MULTIROTOR_MOTORS: Mapping[int, int | None]
#: MAV_TYPEs of components that are not a vehicle (GCS, companion, gimbal, camera, ...):
#: their HEARTBEATs never identify the vehicle.
NON_VEHICLE_TYPES: frozenset[int]
#: ESC_TELEMETRY_x_TO_y message id -> index of its first ESC (0, 4, 8).
ESC_TELEMETRY_FIRST_INDEX: Mapping[int, int]

_MOTORS_BY_TYPE = {
    "QUADROTOR": 4,
    "HEXAROTOR": 6,
    "OCTOROTOR": 8,
    "TRICOPTER": 3,
    "DECAROTOR": 10,
    "DODECAROTOR": 12,
    "GENERIC_MULTIROTOR": None,
}
_COMPONENT_TYPES = (
    "GCS",
    "ONBOARD_CONTROLLER",
    "GIMBAL",
    "ADSB",
    "CAMERA",
    "CHARGING_STATION",
    "FLARM",
    "SERVO",
    "ODID",
    "BATTERY",
    "PARACHUTE",
    "LOG",
    "OSD",
    "IMU",
    "GPS",
    "WINCH",
    "ILLUMINATOR",
    "GRIPPER",
)


def _multirotor_motors(d: ModuleType) -> Mapping[int, int | None]:
    return MappingProxyType({getattr(d, f"MAV_TYPE_{k}"): n for k, n in _MOTORS_BY_TYPE.items()})


def _non_vehicle_types(d: ModuleType) -> frozenset[int]:
    return frozenset(getattr(d, f"MAV_TYPE_{k}") for k in _COMPONENT_TYPES)


def _esc_telemetry_first_index(d: ModuleType) -> Mapping[int, int]:
    groups = ("1_TO_4", "5_TO_8", "9_TO_12")
    return MappingProxyType(
        {getattr(d, f"MAVLINK_MSG_ID_ESC_TELEMETRY_{g}"): 4 * k for k, g in enumerate(groups)}
    )


_DERIVED = {
    "MULTIROTOR_MOTORS": _multirotor_motors,
    "NON_VEHICLE_TYPES": _non_vehicle_types,
    "ESC_TELEMETRY_FIRST_INDEX": _esc_telemetry_first_index,
}


def message_name(msg_id: int) -> str:
    """The dialect's name of message ``msg_id`` (``ESC_STATUS``), ``#id`` when unknown."""
    cls = load_dialect().mavlink_map.get(msg_id)
    return str(cls.msgname) if cls is not None else f"#{msg_id}"


def enum_name(enum: str, value: int) -> str | None:
    """Name of ``value`` in the dialect's enum ``enum`` without the enum's prefix
    (``enum_name("MAV_RESULT", 3) == "UNSUPPORTED"``); None when it has no such entry."""
    entry = load_dialect().enums.get(enum, {}).get(value)
    if entry is None:
        return None
    return str(entry.name).removeprefix(f"{enum}_")


if not TYPE_CHECKING:  # mypy sees the declarations above; a typo is an error there

    def __getattr__(name: str) -> Any:
        """Resolves a declared name from the dialect on first access and keeps it."""
        if name in _DERIVED:
            value = _DERIVED[name](load_dialect())
        elif name in __annotations__:
            value = getattr(load_dialect(), name)
        else:
            raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
        globals()[name] = value
        return value
