"""The vehicle the daemon monitors: which HEARTBEAT is a multirotor's autopilot, and what to ask
it for.

PX4 (MAV_AUTOPILOT_PX4) sends rotor speeds in ESC_STATUS (#291, stamped ``time_usec``);
ArduPilot (MAV_AUTOPILOT_ARDUPILOTMEGA) in ESC_TELEMETRY_1_TO_4 and following (#11030..,
unstamped: the ATTITUDE of the same scheduler pass is their clock). Ids and MAV_TYPE rules come
from :mod:`cbefore.mavlink_ids`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from cbefore import mavlink_ids as mav
from cbefore.daemon.actions import Action, Fatal, Notice

__all__ = ["Vehicle", "VehicleFinder", "classify_heartbeat"]


@dataclass
class Vehicle:
    """The autopilot the daemon monitors, from its HEARTBEAT."""

    sysid: int
    compid: int
    mav_type: int
    autopilot: int
    armed: bool | None = None

    @property
    def kind(self) -> str:
        """``px4``, ``ardupilot`` or ``generic``."""
        if self.autopilot == mav.MAV_AUTOPILOT_PX4:
            return "px4"
        if self.autopilot == mav.MAV_AUTOPILOT_ARDUPILOTMEGA:
            return "ardupilot"
        return "generic"

    @property
    def n_motors(self) -> int | None:
        """Motor count from MAV_TYPE (quad 4, hexa 6, ...); None for a generic multirotor."""
        return mav.MULTIROTOR_MOTORS[self.mav_type]

    def esc_message_ids(self, n_motors: int) -> tuple[int, ...]:
        """ESC telemetry message ids to request for ``n_motors`` motors."""
        if self.kind == "ardupilot":
            first = mav.MAVLINK_MSG_ID_ESC_TELEMETRY_1_TO_4
            return tuple(first + k for k in range((n_motors + 3) // 4))
        return (mav.MAVLINK_MSG_ID_ESC_STATUS,)

    def vertical_message_ids(self) -> tuple[int, ...]:
        """Message ids of the vertical state (:mod:`cbefore.flyaway_kind`) to request:
        GLOBAL_POSITION_INT from every autopilot, NAV_CONTROLLER_OUTPUT (the altitude error)
        from ArduPilot, which sends it in every flight mode. Their ids come from the link's
        dialect (the tlog readers do not decode them, so :mod:`cbefore.mavlink_ids` has not)."""
        from cbefore.sources._dialect import load_link_dialect

        link = load_link_dialect()
        if self.kind == "ardupilot":
            return (
                int(link.MAVLINK_MSG_ID_GLOBAL_POSITION_INT),
                int(link.MAVLINK_MSG_ID_NAV_CONTROLLER_OUTPUT),
            )
        return (int(link.MAVLINK_MSG_ID_GLOBAL_POSITION_INT),)


def classify_heartbeat(compid: int, mav_type: int, autopilot: int) -> str:
    """``vehicle`` for a multirotor autopilot's HEARTBEAT, ``not_multirotor`` for another
    vehicle's autopilot, ``ignore`` for GCS, companion and other components."""
    if compid != mav.MAV_COMP_ID_AUTOPILOT1 or autopilot == mav.MAV_AUTOPILOT_INVALID:
        return "ignore"
    if mav_type in mav.MULTIROTOR_MOTORS:
        return "vehicle"
    if mav_type in mav.NON_VEHICLE_TYPES:
        return "ignore"
    return "not_multirotor"


class VehicleFinder:
    """Picks the vehicle out of the HEARTBEATs heard: the first multirotor autopilot whose motor
    count fits the profile's layout (``n_motors``, of layout ``layout_name``)."""

    def __init__(self, n_motors: int, layout_name: str) -> None:
        self.n_motors = n_motors
        self.layout_name = layout_name
        self._reported_types: set[int] = set()

    def find(self, msg: Any) -> tuple[Vehicle | None, list[Action]]:
        """The vehicle of HEARTBEAT ``msg`` if it is one, and what to say about it: a notice
        for a vehicle that is not a multirotor (once per MAV_TYPE), a fatal error for a
        multirotor whose motor count differs from the profile's."""
        src = int(msg.get_srcSystem())
        kind = classify_heartbeat(int(msg.get_srcComponent()), int(msg.type), int(msg.autopilot))
        if kind == "ignore":
            return None, []
        if kind == "not_multirotor":
            mav_type = int(msg.type)
            if mav_type in self._reported_types:
                return None, []
            self._reported_types.add(mav_type)
            text = (
                f"system {src} is MAV_TYPE {mav_type}, not a multirotor; cbefore monitors "
                "multirotors only (still waiting)"
            )
            return None, [Notice(text)]
        v = Vehicle(src, int(msg.get_srcComponent()), int(msg.type), int(msg.autopilot))
        v.armed = bool(int(msg.base_mode) & mav.MAV_MODE_FLAG_SAFETY_ARMED)
        if v.n_motors is not None and v.n_motors != self.n_motors:
            text = (
                f"vehicle {src} has {v.n_motors} motors (MAV_TYPE {v.mav_type}) but the "
                f"profile's layout {self.layout_name} has {self.n_motors}"
            )
            return None, [Fatal(text)]
        return v, []
