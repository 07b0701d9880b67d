"""The state-change event record: one schema for replay's ``--events`` file and the daemon's
event log.

A :class:`StateEventBuilder` is made once per profile (it knows the signal labels and the
window sizes) and turns one state change into a JSON-ready dict::

    {"event": "state", "t": 12.302, "state": "forecast", "state_code": 3,
     "reason": "none", "reason_code": 0, "prev": "nominal", "dt_loc": 0.41,
     "window_probability": {"150": 0.93, "500": 0.71, "750": 0.52},
     "posterior": {"u_p/ma25/ac50": {"150": 0.95, ...}, ...},
     "ews": {"u_p/ma25/ac50": 0.91, ...}, "health": "ok", ...extra}

``t`` is seconds on the clock that drives the monitor (a log's ``t_s``, the daemon's sender
clock). ``reason`` is a core reason name (``REASON_NAMES``; ``reason_code`` its code) or, for
reasons a caller adds on top (the daemon's ``link_lost``), that name with ``reason_code``
null. Undefined numbers (NaN, infinities) are null, so every record is strict JSON.
``extra`` holds the caller's own fields (replay: ``log_index``, ``t_log``; the daemon: its
local clock, message timestamps, the alert sent); they may not replace schema keys.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from typing import Any

from cbefore._core import REASON_CODES, STATE_CODES, Profile, StepResult

__all__ = ["SCHEMA_KEYS", "StateEventBuilder", "json_line"]

#: The keys every state record has, in order.
SCHEMA_KEYS = (
    "event",
    "t",
    "state",
    "state_code",
    "reason",
    "reason_code",
    "prev",
    "dt_loc",
    "window_probability",
    "posterior",
    "ews",
    "health",
)


def _num(x: float | None) -> float | None:
    if x is None:
        return None
    v = float(x)
    return v if math.isfinite(v) else None


class StateEventBuilder:
    """Builds state-change records for one profile (see the module doc)."""

    def __init__(self, profile: Profile) -> None:
        self.signals: tuple[str, ...] = tuple(profile.signals)
        self.windows: tuple[str, ...] = tuple(str(w) for w in profile.detector_windows)

    def _per_window(self, values: Sequence[float]) -> dict[str, float | None]:
        if len(values) != len(self.windows):
            raise ValueError(f"{len(values)} values for {len(self.windows)} detector windows")
        return {w: _num(v) for w, v in zip(self.windows, values, strict=True)}

    def record(
        self,
        *,
        t: float,
        state: str,
        reason: str | None,
        prev: str | None,
        dt_loc_s: float | None,
        window_probability: Sequence[float],
        posterior: Sequence[Sequence[float]],
        ews: Sequence[float],
        health: str | None,
        extra: Mapping[str, Any] | None = None,
    ) -> dict[str, Any]:
        """One record; ``posterior`` is ``[signal][window]``, ``ews`` one value per signal."""
        if state not in STATE_CODES and state != "waiting":
            raise ValueError(f"unknown state {state!r}")
        if len(posterior) != len(self.signals) or len(ews) != len(self.signals):
            raise ValueError(f"posterior/ews rows do not match the {len(self.signals)} signals")
        rec: dict[str, Any] = {
            "event": "state",
            "t": _num(t),
            "state": state,
            "state_code": STATE_CODES.get(state),
            "reason": reason,
            "reason_code": REASON_CODES.get(reason) if reason is not None else None,
            "prev": prev,
            "dt_loc": _num(dt_loc_s),
            "window_probability": self._per_window(window_probability),
            "posterior": {
                s: self._per_window(p) for s, p in zip(self.signals, posterior, strict=True)
            },
            "ews": {s: _num(e) for s, e in zip(self.signals, ews, strict=True)},
            "health": health,
        }
        for k, v in (extra or {}).items():
            if k in rec:
                raise ValueError(f"extra field {k!r} would replace a schema key")
            rec[k] = v
        return rec

    def from_step(
        self,
        r: StepResult,
        *,
        prev: str | None,
        health: str | None,
        state: str | None = None,
        reason: str | None = None,
        extra: Mapping[str, Any] | None = None,
    ) -> dict[str, Any]:
        """The record of a live result ``r``; ``state``/``reason`` override the result's own
        (e.g. ``degraded`` with the stream's reason from ``StreamMonitor.status``)."""
        return self.record(
            t=r.t,
            state=state or r.state,
            reason=reason or r.reason,
            prev=prev,
            dt_loc_s=r.dt_loc_s,
            window_probability=r.window_probability,
            posterior=r.posterior,
            ews=r.ews,
            health=health,
            extra=extra,
        )


def json_line(record: Mapping[str, Any]) -> str:
    """The record as one strict-JSON line (with the newline)."""
    return json.dumps(record, allow_nan=False) + "\n"
