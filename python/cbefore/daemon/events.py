"""The daemon's JSONL event log: one JSON object per line, flushed per line.

Lines have an ``event`` key: ``start``, ``vehicle`` (autopilot identified), ``ack``
(COMMAND_ACK of a stream request), ``link`` (lost/restored), ``state`` (a state change, with
``t`` on the sender's clock, ``dt_loc``, per-window probabilities, per-signal posteriors, EWS,
health) and ``summary`` (counters and latency at exit). Non-finite numbers are written as
``null``, so every line is strict JSON.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
from pathlib import Path
from typing import IO, Any

__all__ = ["EventLog"]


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
