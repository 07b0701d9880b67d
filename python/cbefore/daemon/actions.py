"""What the daemon core asks its I/O loop to do: the :data:`Action` values.

:class:`cbefore.daemon.core.DaemonCore` returns lists of them and the runner
(:mod:`cbefore.daemon.runner`) carries them out in order: MAVLink messages to send
(:class:`StatusText`, :class:`NamedValue`, :class:`Heartbeat`, :class:`SetMessageInterval`,
and for protection :class:`ParamRequestRead`, :class:`ParamSet`, :class:`SetMode`),
a line for the event log (:class:`Event`), a line for stderr (:class:`Notice`), or a
configuration error that ends the daemon (:class:`Fatal`). Each checks the MAVLink field limits
of what it carries at construction.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

__all__ = [
    "STATUSTEXT_MAX",
    "Action",
    "Event",
    "Fatal",
    "Heartbeat",
    "NamedValue",
    "Notice",
    "ParamRequestRead",
    "ParamSet",
    "SetMessageInterval",
    "SetMode",
    "StatusText",
]

#: Longest STATUSTEXT text (MAVLink field size).
STATUSTEXT_MAX = 50
#: Longest NAMED_VALUE_FLOAT name (MAVLink field size).
NAMED_VALUE_MAX = 10


@dataclass(frozen=True)
class StatusText:
    """A STATUSTEXT to send (``text`` cut to 50 characters, ASCII; MAV_SEVERITY ``severity``)."""

    severity: int
    text: str

    def __post_init__(self) -> None:
        clean = self.text.encode("ascii", "replace").decode("ascii")[:STATUSTEXT_MAX]
        object.__setattr__(self, "text", clean)


@dataclass(frozen=True)
class NamedValue:
    """A NAMED_VALUE_FLOAT to send (``name`` at most 10 characters)."""

    name: str
    value: float

    def __post_init__(self) -> None:
        if not 0 < len(self.name) <= NAMED_VALUE_MAX:
            raise ValueError(f"NAMED_VALUE_FLOAT name must be 1..10 chars, got {self.name!r}")


@dataclass(frozen=True)
class Heartbeat:
    """The daemon's own HEARTBEAT (MAV_TYPE_ONBOARD_CONTROLLER, MAV_AUTOPILOT_INVALID) with
    its ``system_status`` and ``custom_mode`` (:mod:`cbefore.daemon.states`)."""

    system_status: int
    custom_mode: int


@dataclass(frozen=True)
class SetMessageInterval:
    """``MAV_CMD_SET_MESSAGE_INTERVAL`` to the autopilot: ``message_id`` every ``interval_us``."""

    target_system: int
    target_component: int
    message_id: int
    interval_us: int


#: Longest parameter name (MAVLink ``param_id``).
PARAM_ID_MAX = 16


def _check_param_id(name: str) -> None:
    if not 0 < len(name) <= PARAM_ID_MAX or not name.isascii():
        raise ValueError(f"parameter name must be 1..16 ASCII chars, got {name!r}")


@dataclass(frozen=True)
class ParamRequestRead:
    """PARAM_REQUEST_READ of parameter ``name`` (by name: ``param_index`` -1)."""

    target_system: int
    target_component: int
    name: str

    def __post_init__(self) -> None:
        _check_param_id(self.name)


@dataclass(frozen=True)
class ParamSet:
    """PARAM_SET of ``name`` to ``value`` (MAV_PARAM_TYPE ``param_type``, as the autopilot
    reported it)."""

    target_system: int
    target_component: int
    name: str
    value: float
    param_type: int

    def __post_init__(self) -> None:
        _check_param_id(self.name)


@dataclass(frozen=True)
class SetMode:
    """``MAV_CMD_DO_SET_MODE`` (COMMAND_LONG): ``base_mode`` (param 1), the autopilot's
    ``custom_mode`` (param 2) and, for PX4, ``custom_sub_mode`` (param 3)."""

    target_system: int
    target_component: int
    base_mode: int
    custom_mode: int
    custom_sub_mode: int = 0


@dataclass
class Event:
    """One JSON line for the event log (the runner adds ``sent_mono`` to alert lines)."""

    record: dict[str, Any]


@dataclass(frozen=True)
class Notice:
    """A line for stderr (the journal under systemd)."""

    text: str


@dataclass(frozen=True)
class Fatal:
    """A configuration error that makes monitoring impossible: the runner exits with it."""

    text: str


Action = (
    StatusText
    | NamedValue
    | Heartbeat
    | SetMessageInterval
    | ParamRequestRead
    | ParamSet
    | SetMode
    | Event
    | Notice
    | Fatal
)
