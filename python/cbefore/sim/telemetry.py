"""ESC rotor-speed telemetry as Betaflight logs it with bidirectional DShot.

An ESC measures the electrical commutation period, with timing jitter; the bidirectional-DShot
frame carries the period in microseconds as a 9-bit mantissa with a 3-bit left shift, and
Betaflight turns it into eRPM/100 with ``(600000 + period/2) // period`` (integer). Mechanical
RPM is ``value * 100 / (poles / 2)``. Hover AC1 of the rotor-speed differences depends mostly on
this jitter (without it the physics alone gives AC1 ~0.9).
"""

from __future__ import annotations

import math

import numpy as np

from cbefore.sim.dynamics import FloatArray

__all__ = ["dshot_period_quantise", "esc_telemetry_rpm"]

_RPM_PER_RADS = 60.0 / (2.0 * math.pi)


def dshot_period_quantise(period_us: FloatArray) -> FloatArray:
    """Rounds periods [us] to what a 9-bit mantissa, 3-bit exponent frame can carry."""
    p = np.clip(np.round(period_us), 1.0, 511.0 * 128.0)
    shift = np.ceil(np.log2(np.maximum(p / 511.0, 1.0)))
    step = np.exp2(shift)
    return np.asarray(np.round(p / step) * step, dtype=np.float64)


def esc_telemetry_rpm(
    w_rads: FloatArray,
    *,
    poles: int,
    jitter_us: float,
    rng: np.random.Generator,
) -> FloatArray:
    """Telemetry RPM (mechanical, eRPM/100 steps) of true rotor speeds ``w_rads`` (any shape)."""
    rpm = np.maximum(w_rads * _RPM_PER_RADS, 1.0)
    erpm = rpm * (poles / 2.0)
    period = 60e6 / erpm
    if jitter_us > 0.0:
        period = period + jitter_us * rng.standard_normal(period.shape)
    period = dshot_period_quantise(np.maximum(period, 1.0))
    erpm100 = np.floor((600000.0 + period / 2.0) / period)
    # a stopped motor reports a huge period -> 0
    erpm100 = np.where(rpm < 50.0, 0.0, erpm100)
    return np.asarray(erpm100 * 100.0 / (poles / 2.0), dtype=np.float64)
