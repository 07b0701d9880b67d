"""The MAVLink vocabulary cbefore uses (message ids, commands, enum values, vehicle rules),
generated from the MAVLink XML, so no number of common.xml is typed twice.

Every value comes from the Rust crate ``cbefore-mavlink``, whose build script generates them
from its vendored XML (``crates/cbefore-mavlink/xml``: the decoded messages' definitions and
``enums.xml``, verbatim copies of the enums cbefore reads) and which the binding exposes as
:func:`cbefore._core.tlog_messages` and :func:`cbefore._core.mavlink_enums`. Reading them loads
no pymavlink: its generated dialect module (``sources/_dialect.py``) costs ~0.5 s of CPU and
~95 MiB of memory, and only the live link and the pymavlink reference reader need it. Names
resolve on first access (``__getattr__``); import the module::

    from cbefore import mavlink_ids as mav

    if int(msg.command) == mav.MAV_CMD_SET_MESSAGE_INTERVAL: ...

The plain names are MAVLink's own. The derived tables below are cbefore's rules written
with those names: which MAV_TYPEs are multirotors (and their motor count), which are
components rather than vehicles, where each ESC_TELEMETRY message's ESCs start.

Why here and not in ``sources/``: this is what the readers (``sources/mavlink.py``) and the
daemon (``cbefore.daemon``) share, and the daemon is not a log source.
"""

from __future__ import annotations

import functools
from collections.abc import Mapping
from types import MappingProxyType
from typing import TYPE_CHECKING, Any

from cbefore import _core

# The constants are module attributes resolved on access (see ``__getattr__``).
__all__ = ["enum_name", "message_name"]

# ------------------------------------------------------------------- names of the dialect
MAVLINK_MSG_ID_HEARTBEAT: int
MAVLINK_MSG_ID_ATTITUDE: int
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


@functools.cache
def _values() -> dict[str, int]:
    """Every generated name: ``MAVLINK_MSG_ID_<message>`` of the decoded messages and each
    vendored enum entry."""
    values = {f"MAVLINK_MSG_ID_{m['name']}": int(m["id"]) for m in _core.tlog_messages()}
    for entries in _enums().values():
        values.update(entries)
    return values


@functools.cache
def _enums() -> dict[str, list[tuple[str, int]]]:
    return _core.mavlink_enums()


@functools.cache
def _message_names() -> dict[int, str]:
    return {int(m["id"]): str(m["name"]) for m in _core.tlog_messages()}


def _multirotor_motors(v: dict[str, int]) -> Mapping[int, int | None]:
    return MappingProxyType({v[f"MAV_TYPE_{k}"]: n for k, n in _MOTORS_BY_TYPE.items()})


def _non_vehicle_types(v: dict[str, int]) -> frozenset[int]:
    return frozenset(v[f"MAV_TYPE_{k}"] for k in _COMPONENT_TYPES)


def _esc_telemetry_first_index(v: dict[str, int]) -> Mapping[int, int]:
    groups = ("1_TO_4", "5_TO_8", "9_TO_12")
    return MappingProxyType(
        {v[f"MAVLINK_MSG_ID_ESC_TELEMETRY_{g}"]: 4 * k for k, g in enumerate(groups)}
    )


_DERIVED = {
    "MULTIROTOR_MOTORS": _multirotor_motors,
    "NON_VEHICLE_TYPES": _non_vehicle_types,
    "ESC_TELEMETRY_FIRST_INDEX": _esc_telemetry_first_index,
}


def message_name(msg_id: int) -> str:
    """MAVLink's name of message ``msg_id`` (``ESC_STATUS``) among those cbefore decodes (the
    ones it reads or requests), ``#id`` for any other."""
    return _message_names().get(msg_id, f"#{msg_id}")


def enum_name(enum: str, value: int) -> str | None:
    """Name of ``value`` in the vendored enum ``enum`` without the enum's prefix
    (``enum_name("MAV_RESULT", 3) == "UNSUPPORTED"``); None when it has no such entry."""
    for name, v in _enums().get(enum, []):
        if v == value:
            return name.removeprefix(f"{enum}_")
    return None


if not TYPE_CHECKING:  # mypy sees the declarations above; a typo is an error there

    def __getattr__(name: str) -> Any:
        """Resolves a declared name from the generated values on first access and keeps it."""
        if name in _DERIVED:
            value = _DERIVED[name](_values())
        elif name in __annotations__:
            value = _values()[name]
        else:
            raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
        globals()[name] = value
        return value
