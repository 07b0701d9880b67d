"""Roll and pitch for the LOC label: from a logged quaternion, or estimated from gyro + accelerometer.

Betaflight blackbox logs carry the gyro and the accelerometer but no attitude. The Betaflight
Blackbox Explorer (``src/imu.js``, from MultiWii/Baseflight) estimates it with a complementary
filter on the gravity vector: each frame the vector is rotated by the gyro's angle increments
(a full rotation matrix, no small-angle approximation), then pulled towards the accelerometer,
``v = (v * 600 + acc) / 601``, but only while ``0.85 g < |acc| < 1.15 g``; roll =
``atan2(v_y, v_z)``, pitch = ``atan2(-v_x, hypot(v_y, v_z))``. :func:`estimate_roll_pitch_deg`
is that filter with the pull written as a time constant, so that it does not change with the
log rate (the Explorer's per-frame factor is 0.3 s at 2 kHz, 1.2 s at 500 Hz, 24 s at 25 Hz).
The time constant is 5 s: a multirotor's accelerometer points along the thrust, not gravity,
while it accelerates for a few seconds (position steps), and a calibrated MEMS gyro drifts by
well under 0.5 deg/s. Measured against logged attitude (INDIflight quaternion, ArduPilot ATT):
1.2 s gave a 95th-percentile error of 7.4 / 10.7 deg (roll / pitch) in the SITL position steps,
5 s gives 2.7 / 5.9 deg there and <= 0.7 / 2.1 deg on INDIflight; docs/readers.md has the table.

Frames: the input is Betaflight's sensor frame, x forward, y left, z up (the accelerometer
reads +1 g on z in level rest; the gyro is right-handed about those axes). ArduPilot's IMU is
forward-right-down; :func:`frd_to_betaflight` converts. The output is the aerospace
convention of every reader: roll positive right side down, pitch positive nose up (the
Explorer's own pitch has the opposite sign).
"""

from __future__ import annotations

import math

import numpy as np

from cbefore.sources.base import FloatArray

__all__ = [
    "ESTIMATOR_TIME_CONSTANT_S",
    "estimate_roll_pitch_deg",
    "frd_to_betaflight",
    "quaternion_roll_pitch_deg",
]

#: Time constant of the accelerometer pull, seconds (see the module docstring).
ESTIMATOR_TIME_CONSTANT_S = 5.0
#: Accelerometer magnitudes (g) inside which it corrects the gyro (the Explorer's 0.85-1.15 g).
ACC_GATE_G = (0.85, 1.15)
#: A longer step between samples than this restarts the estimate from the accelerometer, s.
MAX_STEP_S = 0.5


def quaternion_roll_pitch_deg(q: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Roll and pitch (ZYX Euler, degrees) of ``(N, 4)`` quaternions (w, x, y, z), FRD body.

    The quaternions are normalised first (a logged one is rounded to the log's resolution).
    """
    with np.errstate(invalid="ignore", divide="ignore"):
        q = q / np.linalg.norm(q, axis=1, keepdims=True)
    w, x, y, z = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
    roll = np.degrees(np.arctan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y)))
    pitch = np.degrees(np.arcsin(np.clip(2.0 * (w * y - z * x), -1.0, 1.0)))
    return roll.astype(np.float64), pitch.astype(np.float64)


def frd_to_betaflight(v: FloatArray) -> FloatArray:
    """``(N, 3)`` vectors from a forward-right-down frame to Betaflight's forward-left-up one."""
    out: FloatArray = np.asarray(v, dtype=np.float64) * np.array([1.0, -1.0, -1.0])
    return out


def estimate_roll_pitch_deg(
    t_s: FloatArray,
    gyro_dps: FloatArray,
    acc_g: FloatArray,
    *,
    time_constant_s: float = ESTIMATOR_TIME_CONSTANT_S,
) -> tuple[FloatArray, FloatArray]:
    """Roll and pitch (degrees, aerospace signs) from gyro (deg/s) and accelerometer (g).

    ``gyro_dps`` and ``acc_g`` are ``(N, 3)`` in Betaflight's sensor frame, sampled at ``t_s``.
    Rows before the first accelerometer sample inside the gate, and after a step longer than
    0.5 s until the next one, are NaN (no estimate). Non-finite samples are skipped.
    """
    if not time_constant_s > 0:
        raise ValueError(f"time_constant_s must be > 0, got {time_constant_s!r}")
    n = int(t_s.shape[0])
    if gyro_dps.shape != (n, 3) or acc_g.shape != (n, 3):
        raise ValueError(f"gyro {gyro_dps.shape} and acc {acc_g.shape} must be ({n}, 3)")
    roll = np.full(n, np.nan)
    pitch = np.full(n, np.nan)
    lo2, hi2 = ACC_GATE_G[0] ** 2, ACC_GATE_G[1] ** 2
    rad = math.pi / 180.0
    cos, sin, atan2, sqrt, isfinite = math.cos, math.sin, math.atan2, math.sqrt, math.isfinite
    ts = t_s.tolist()
    gyro = gyro_dps.tolist()
    acc = acc_g.tolist()
    vx = vy = vz = 0.0
    have = False
    t_prev = 0.0
    for i in range(n):
        t = ts[i]
        ax, ay, az = acc[i]
        gx, gy, gz = gyro[i]
        if not (isfinite(t) and isfinite(ax + ay + az) and isfinite(gx + gy + gz)):
            continue
        mag2 = ax * ax + ay * ay + az * az
        in_gate = lo2 < mag2 < hi2
        dt = t - t_prev
        if have and dt > MAX_STEP_S:
            have = False
        if not have:
            if not in_gate:
                continue
            vx, vy, vz = ax, ay, az
            have = True
        elif dt > 0.0:
            # Rotate the gravity estimate by this step's gyro angles (Explorer's rotateVector).
            dx, dy, dz = gx * rad * dt, gy * rad * dt, gz * rad * dt
            cx, sx, cy, sy, cz, sz = cos(dx), sin(dx), cos(dy), sin(dy), cos(dz), sin(dz)
            m10 = sz * cx + sx * cz * sy
            m11 = cz * cx - sx * sz * sy
            m20 = sx * sz - cz * cx * sy
            m21 = sx * cz + sz * cx * sy
            vx, vy, vz = (
                vx * cz * cy + vy * m10 + vz * m20,
                -vx * cy * sz + vy * m11 + vz * m21,
                vx * sy - vy * sx * cy + vz * cy * cx,
            )
            if in_gate:
                a = dt / (time_constant_s + dt)
                vx += (ax - vx) * a
                vy += (ay - vy) * a
                vz += (az - vz) * a
        t_prev = t
        roll[i] = atan2(vy, vz)
        pitch[i] = atan2(vx, sqrt(vy * vy + vz * vz))
    return np.degrees(roll), np.degrees(pitch)
