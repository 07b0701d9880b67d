"""Flight-log readers: every format becomes a list of :class:`RotorSpeedLog`.

``read_log(path, fmt=None)`` picks the reader from ``fmt`` or the file's extension/magic bytes.
Formats: MAVLink ``.tlog`` (:mod:`cbefore.sources.mavlink`), PX4 ``.ulg``
(:mod:`cbefore.sources.ulog`), Betaflight and INDIflight blackbox ``.bbl``/``.bfl``
(:mod:`cbefore.sources.blackbox`), ArduPilot DataFlash ``.bin``
(:mod:`cbefore.sources.dataflash`) and CSV (:mod:`cbefore.sources.csvlog`). Attitude is read
where the log has it, else estimated from gyro and accelerometer
(:mod:`cbefore.sources.attitude`; ``RotorSpeedLog.attitude_source`` says which). Readers raise
only :class:`cbefore.errors.LogReadError` (naming the file and the problem).
"""

from __future__ import annotations

from cbefore.sources.base import RotorSpeedLog
from cbefore.sources.registry import FORMATS, detect_format, read_log

__all__ = ["FORMATS", "RotorSpeedLog", "detect_format", "read_log"]
