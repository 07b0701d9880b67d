"""Which blackbox firmware wrote a log, and its rules for rotor speed and attitude.

Betaflight and TU Delft's INDIflight (a Betaflight fork with INDI control; the paper's
DamselFly runs it) write the same blackbox format, and both headers say ``Firmware type:
Cleanflight``. They are told apart by the first word of ``Firmware revision`` (``Betaflight
4.5.1 (77d01ba3b) STM32F405``, ``Indiflight 5.0.0 (norevision) STM32H743``), never by which
fields happen to be logged.

- Betaflight: rotor speed from bidirectional DShot ``eRPM[i]`` = eRPM / 100, so mechanical
  RPM = value * 100 / (motor_poles / 2). No attitude is logged: it is estimated from
  ``gyroADC`` and ``accSmooth`` (:mod:`cbefore.sources.attitude`).
- INDIflight: rotor speed ``omegaUnfiltered[i]`` in rad/s (from bidirectional DShot; the
  ``omega[i]`` next to it is low-pass filtered, which puts the paper's lag-1 autocorrelation
  near 1 in nominal flight, so it cannot carry the early warning), one per ``motor[i]`` field
  (8 slots are logged, the unused ones are 0). Attitude is logged: ``quat[0..3]`` (w, x, y, z,
  forward-right-down body to north-east-down) scaled by ``UNIT_FLOAT_TO_SIGNED16VB`` = 8127.

Both: gyro deg/s = ``gyroADC`` * ``gyro_scale`` / (10 with ``blackbox_high_resolution``),
accelerometer g = ``accSmooth`` / ``acc_1G``; armed = arm-switch bit 0 (BOXARM) of the slow
frame's ``flightModeFlags``. Motor numbering is Betaflight's in both (see docs/readers.md).
"""

from __future__ import annotations

import math
import re
import struct
from dataclasses import dataclass
from typing import Any

__all__ = [
    "INDIFLIGHT_QUAT_SCALE",
    "BlackboxFirmware",
    "firmware_of",
    "gyro_deg_per_unit",
    "indexed_fields",
]

#: INDIflight's ``UNIT_FLOAT_TO_SIGNED16VB``: a value in [-1, 1] is logged times this.
INDIFLIGHT_QUAT_SCALE = (127 << 6) - 1
#: rad/s -> RPM.
RAD_S_TO_RPM = 60.0 / (2.0 * math.pi)

_INDEXED = re.compile(r"^(\w+)\[(\d+)\]$")


@dataclass(frozen=True)
class BlackboxFirmware:
    """The firmware family of a blackbox log and what its header calls it."""

    family: str  # "betaflight", "indiflight" or "unknown"
    revision: str

    @property
    def rotor_field(self) -> str:
        """Base name of the rotor-speed fields of this firmware."""
        return "omegaUnfiltered" if self.family == "indiflight" else "eRPM"


def firmware_of(headers: dict[str, Any]) -> BlackboxFirmware:
    """The firmware family from the ``Firmware revision`` header (see module docstring)."""
    revision = str(headers.get("Firmware revision", "")).strip()
    first = revision.split(" ", 1)[0].lower()
    family = first if first in ("betaflight", "indiflight") else "unknown"
    return BlackboxFirmware(family=family, revision=revision)


def indexed_fields(names: list[str], base: str) -> list[tuple[int, int]]:
    """``(i, column)`` of the fields ``base[i]`` in ``names``, by ``i``."""
    out = []
    for j, n in enumerate(names):
        m = _INDEXED.match(n)
        if m and m.group(1) == base:
            out.append((int(m.group(2)), j))
    return sorted(out)


def gyro_deg_per_unit(headers: dict[str, Any]) -> float:
    """deg/s per logged ``gyroADC`` unit (``gyro_scale`` float bits, high-resolution / 10)."""
    raw = headers.get("gyro_scale", 0x3F800000)
    if isinstance(raw, int):
        scale = float(struct.unpack("<f", struct.pack("<I", raw & 0xFFFFFFFF))[0])
    elif isinstance(raw, float):
        scale = raw
    else:
        scale = float("nan")
    if headers.get("blackbox_high_resolution") == 1:
        scale /= 10.0
    return scale
