"""The daemon's JSONL event log: one JSON object per line, flushed per line.

Lines have an ``event`` key: ``start``, ``vehicle`` (autopilot identified), ``ack``
(COMMAND_ACK of a stream request), ``link`` (lost/restored), ``state`` (a state change: the
record of :class:`cbefore.events.StateEventBuilder`, one schema with replay's ``--events``, plus
the daemon's clocks and the alert sent), ``repeat`` (a lasting warning announced again),
``param``/``protect`` (parameter changes seen and protective actions, :mod:`cbefore.daemon.protect`)
and ``summary`` (counters and latency at exit). Non-finite numbers are written as ``null``, so every line is
strict JSON.

Clocks of a ``state`` line: ``t`` is the autopilot's own clock (seconds as it stamps its
telemetry: ESC_STATUS ``time_usec``, or for ArduPilot the ``time_boot_ms`` of the ATTITUDE sent
with the ESC_TELEMETRY; :class:`cbefore.daemon.clock.AutopilotClock`), null when the telemetry
carried no stamp; ``mono``, ``recv_mono`` and ``sent_mono`` are the companion computer's
CLOCK_MONOTONIC; ``esc_time_us`` is the raw stamp of the last ESC packet. docs/deployment.md
has every field.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
from pathlib import Path
from typing import IO, TYPE_CHECKING, Any

if TYPE_CHECKING:
    import cbefore
    from cbefore.daemon.actions import StatusText
    from cbefore.daemon.core import DaemonCore
    from cbefore.events import StateEventBuilder

__all__ = ["EventLog", "finite", "finite_list", "state_record", "summary_record"]


def finite(x: float | None) -> float | None:
    """``x`` as a float, None when it is None or not finite."""
    if x is None:
        return None
    x = float(x)
    return x if math.isfinite(x) else None


def finite_list(xs: list[float]) -> list[float | None]:
    """:func:`finite` of each value."""
    return [finite(x) for x in xs]


def state_record(
    builder: StateEventBuilder,
    *,
    state: str,
    prev: str,
    reason: str | None,
    t: float | None,
    mono: float,
    recv_mono: float | None,
    esc_time_us: int | None,
    dt_loc: float | None,
    result: cbefore.StepResult | None,
    stream: cbefore.StreamMonitor,
    severity: int,
    alert: StatusText | None,
) -> dict[str, Any]:
    """The ``state`` line of a change to ``state``: the shared record of
    :class:`cbefore.events.StateEventBuilder` (the schema replay's ``--events`` writes) with the
    daemon's fields added (docs/deployment.md lists them). ``result`` is the monitor's step that
    caused it (None for a change the daemon decided: gap timer, link lost, no telemetry; its
    numbers are then null), ``severity`` that of its STATUSTEXT, ``alert`` the STATUSTEXT sent
    (None when rate-limited or held back)."""
    extra = {
        "mono": mono,
        "recv_mono": recv_mono,
        "esc_time_us": esc_time_us,
        "sample": result.sample if result is not None else None,
        "rate_hz": finite(stream.measured_rate_hz),
        "recent_rate_hz": finite(stream.recent_rate_hz),
        "alert": alert.text if alert is not None else None,
        "severity": severity,
        "oscillation_amplitude": None if result is None else finite(result.oscillation_amplitude),
        "tilt_deg": finite(stream.tilt),
    }
    n_sig, n_win = len(builder.signals), len(builder.windows)
    r = result
    nan_w = [math.nan] * n_win
    return builder.record(
        t=math.nan if t is None else t,
        state=state,
        reason=reason,
        prev=prev,
        dt_loc_s=dt_loc,
        window_probability=r.window_probability if r is not None else nan_w,
        posterior=r.posterior if r is not None else [nan_w] * n_sig,
        ews=r.ews if r is not None else [math.nan] * n_sig,
        health=stream.health,
        extra=extra,
    )


def summary_record(core: DaemonCore) -> dict[str, Any]:
    """The counters of ``core`` for the final ``summary`` line."""
    asm, stream, p = core.assembler, core.stream, core.protector
    return {
        "state": core.state,
        "counters": dict(core.counters),
        "stream": dict(stream.stats),
        "measured_rate_hz": finite(stream.measured_rate_hz),
        "required_rate_hz": stream.required_rate_hz,
        "assembler": {
            "emitted": asm.emitted,
            "incomplete": asm.incomplete,
            "clock_resets": asm.usec_clock.resets + asm.boot_clock.resets,
        },
        "statustext": {"sent": core.limiter.sent, "dropped": core.limiter.dropped},
        "requests_sent": core.requester.requests_sent if core.requester else 0,
        "protect": None if p is None else {"actions": p.actions, "failures": p.failures},
    }


def _clean(x: Any) -> Any:
    if isinstance(x, float):
        return x if math.isfinite(x) else None
    if isinstance(x, dict):
        return {str(k): _clean(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_clean(v) for v in x]
    return x


class EventLog:
    """Appends JSON lines to ``path`` (nothing when ``path`` is None)."""

    def __init__(self, path: str | os.PathLike[str] | None) -> None:
        self.path = Path(path) if path is not None else None
        self._fh: IO[str] | None = None
        if self.path is not None:
            self._fh = self.path.open("a", encoding="utf-8", buffering=1)
        self.lines = 0

    def write(self, record: dict[str, Any]) -> None:
        """Writes one line and flushes it."""
        if self._fh is None:
            return
        self._fh.write(json.dumps(_clean(record), allow_nan=False, separators=(",", ":")) + "\n")
        self._fh.flush()
        self.lines += 1

    def close(self) -> None:
        """Flushes, syncs to disk and closes."""
        if self._fh is None:
            return
        self._fh.flush()
        with contextlib.suppress(OSError):
            os.fsync(self._fh.fileno())
        self._fh.close()
        self._fh = None
