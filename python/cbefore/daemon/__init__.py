"""``cbefore monitor``: the companion-computer daemon.

It connects to an autopilot over MAVLink, requests the ESC telemetry the profile needs, feeds
the rotor speeds on the sender's clock to :class:`cbefore.StreamMonitor` and publishes what the
monitor says as its own MAVLink component (HEARTBEAT, STATUSTEXT, NAMED_VALUE_FLOAT) and as a
JSONL event log. See ``docs/deployment.md``.

Layout: :mod:`cbefore.daemon.core` holds every decision (which heartbeat is the autopilot, when
to request streams, state -> messages, rate limiting, de-duplication, the sender-clock timer) as
plain classes with time passed in; :mod:`cbefore.daemon.link` parses connection strings and
opens/reopens pymavlink connections; :mod:`cbefore.daemon.runner` is the thin I/O loop.
"""

from __future__ import annotations

from cbefore.daemon.core import (
    DAEMON_STATES,
    Action,
    DaemonConfig,
    DaemonCore,
    Event,
    Heartbeat,
    NamedValue,
    Notice,
    SenderTimer,
    SetMessageInterval,
    StatusText,
    StatusTextLimiter,
    StreamRequester,
    Vehicle,
    classify_heartbeat,
    state_message,
)
from cbefore.daemon.link import LinkSpec, parse_connect

__all__ = [
    "DAEMON_STATES",
    "Action",
    "DaemonConfig",
    "DaemonCore",
    "Event",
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
    "classify_heartbeat",
    "parse_connect",
    "state_message",
]
