"""How each :data:`~cbefore.daemon.actions.Action` goes on the wire: the pymavlink call that
sends it on the daemon's link (:func:`send_action`). Events, notices and fatal errors are not
MAVLink; the runner handles them itself.
"""

from __future__ import annotations

from typing import Any

from cbefore import mavlink_ids as mav
from cbefore.daemon.actions import (
    Action,
    Heartbeat,
    NamedValue,
    ParamRequestRead,
    ParamSet,
    SetMessageInterval,
    SetMode,
    StatusText,
)
from cbefore.sources._dialect import load_link_dialect

__all__ = ["send_action"]


def _command_long(out: Any, system: int, component: int, command: int, *params: float) -> None:
    p = [float(x) for x in params] + [0.0] * (7 - len(params))
    out.command_long_send(system, component, command, 0, *p)


def send_action(out: Any, a: Action, uptime_ms: int) -> bool:
    """Sends ``a`` with the pymavlink ``MAVLink`` object ``out``; ``uptime_ms`` is the
    NAMED_VALUE_FLOAT ``time_boot_ms`` (the daemon's uptime). False when ``a`` is not a MAVLink
    message (an event, a notice)."""
    if isinstance(a, StatusText):
        out.statustext_send(a.severity, a.text.encode("ascii"))
    elif isinstance(a, NamedValue):
        out.named_value_float_send(uptime_ms & 0xFFFFFFFF, a.name.encode("ascii"), a.value)
    elif isinstance(a, Heartbeat):
        out.heartbeat_send(
            mav.MAV_TYPE_ONBOARD_CONTROLLER, mav.MAV_AUTOPILOT_INVALID, 0, a.custom_mode,
            a.system_status,
        )  # fmt: skip
    elif isinstance(a, SetMessageInterval):
        _command_long(
            out, a.target_system, a.target_component, mav.MAV_CMD_SET_MESSAGE_INTERVAL,
            a.message_id, a.interval_us,
        )  # fmt: skip
    elif isinstance(a, ParamRequestRead):
        out.param_request_read_send(a.target_system, a.target_component, a.name.encode(), -1)
    elif isinstance(a, ParamSet):
        out.param_set_send(
            a.target_system, a.target_component, a.name.encode(), a.value, a.param_type
        )
    elif isinstance(a, SetMode):
        _command_long(
            out, a.target_system, a.target_component, load_link_dialect().MAV_CMD_DO_SET_MODE, a.base_mode,
            a.custom_mode, a.custom_sub_mode,
        )  # fmt: skip
    else:
        return False
    return True
