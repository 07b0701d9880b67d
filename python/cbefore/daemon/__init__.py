"""``cbefore monitor``: the companion-computer daemon.

It connects to an autopilot over MAVLink, requests the ESC telemetry the profile needs, feeds
the rotor speeds on the sender's clock to :class:`cbefore.StreamMonitor` and publishes what the
monitor says as its own MAVLink component (HEARTBEAT, STATUSTEXT, NAMED_VALUE_FLOAT) and as a
JSONL event log. See ``docs/deployment.md``.

Layout, one concept per module; every decision is a plain class with time passed in:

* :mod:`~cbefore.daemon.core`: :class:`DaemonCore`, messages and timer calls in, actions out;
* :mod:`~cbefore.daemon.actions`: the actions (messages to send, log lines, notices);
* :mod:`~cbefore.daemon.vehicle`: which HEARTBEAT is the autopilot, what to request of it;
* :mod:`~cbefore.daemon.requester`: SET_MESSAGE_INTERVAL requests and their COMMAND_ACKs;
* :mod:`~cbefore.daemon.limiter`: STATUSTEXT rate limit and de-duplication;
* :mod:`~cbefore.daemon.states`, :mod:`~cbefore.daemon.texts`: state codes on the wire, texts;
* :mod:`~cbefore.daemon.clock`: the sender clock between samples;
* :mod:`~cbefore.daemon.attitude`: the tilt from ATTITUDE for the oscillation advisory;
* :mod:`~cbefore.daemon.config`: :class:`DaemonConfig` and its checks;
* :mod:`~cbefore.daemon.events`: the JSONL event log;
* :mod:`~cbefore.daemon.link`: connection strings, pymavlink connections (I/O);
* :mod:`~cbefore.daemon.runner`: the thin I/O loop.
"""

from __future__ import annotations

from cbefore.daemon.actions import (
    Action,
    Event,
    Fatal,
    Heartbeat,
    NamedValue,
    Notice,
    SetMessageInterval,
    StatusText,
)
from cbefore.daemon.clock import SenderTimer
from cbefore.daemon.config import DaemonConfig, DaemonConfigError
from cbefore.daemon.core import DaemonCore
from cbefore.daemon.limiter import StatusTextLimiter
from cbefore.daemon.link import LinkSpec, parse_connect
from cbefore.daemon.requester import StreamRequester
from cbefore.daemon.states import DAEMON_STATES, heartbeat_status, state_code
from cbefore.daemon.texts import state_message
from cbefore.daemon.vehicle import Vehicle, VehicleFinder, classify_heartbeat

__all__ = [
    "DAEMON_STATES",
    "Action",
    "DaemonConfig",
    "DaemonConfigError",
    "DaemonCore",
    "Event",
    "Fatal",
    "Heartbeat",
    "LinkSpec",
    "NamedValue",
    "Notice",
    "SenderTimer",
    "SetMessageInterval",
    "StatusText",
    "StatusTextLimiter",
    "StreamRequester",
    "Vehicle",
    "VehicleFinder",
    "classify_heartbeat",
    "heartbeat_status",
    "parse_connect",
    "state_code",
    "state_message",
]
