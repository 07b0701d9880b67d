"""Betaflight-like flight controller configuration and gain design.

The controller itself runs inside the integration loop of :mod:`cbefore.sim.dynamics` (plain
float arithmetic, for speed); this module holds its parameters:

* outer loop: angle mode (Betaflight ``pidLevel``): roll/pitch rate setpoint =
  ``level_gain * (angle setpoint - Euler angle)``, limited to ``angle_rate_limit_rads``; yaw is
  rate-commanded. Horizon mode adds ``horizon_mix`` times the stick rate.
* inner loop: rate PID per axis on the PT1-filtered gyro, P and I on the error, D on the
  measurement (PT1-filtered derivative of the gyro), I clamped to ``iterm_limit``; PID sums
  limited to ``pidsum_limit`` (roll/pitch) and ``pidsum_limit_yaw`` as Betaflight's
  ``pidsum_limit``/``pidsum_limit_yaw`` (500/400 of 1000).
* mixer: Quad-X, Betaflight's ``applyMixerAdjustment``: if the motor-mix range exceeds 1 the mix
  is scaled by 1/range and, with airmode, the throttle is centred at 0.5; otherwise the throttle
  is constrained so no motor saturates (airmode) - the root of airmode flyaways.

Gains are in mixer units (fraction of the motor command range) per rad/s. :func:`design_gains`
derives them from the platform's roll authority and the design crossover, so the same tune fits
any :class:`~cbefore.sim.platforms.Platform`.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

from cbefore.sim.platforms import Platform

__all__ = ["ControllerConfig", "design_gains"]


@dataclass(frozen=True)
class ControllerConfig:
    """Gains and limits of the Betaflight-like controller (mixer units per rad/s)."""

    kp: float
    ki: float
    kd: float
    kp_yaw: float
    ki_yaw: float
    level_gain: float = 9.0
    """Angle-mode gain [(rad/s) per rad]; Betaflight angle strength ~50-60."""
    angle_rate_limit_rads: float = 10.5
    """Largest roll/pitch rate the angle loop commands [rad/s] (~600 deg/s)."""
    horizon_mix: float = 0.0
    """Horizon mode: weight of the stick rate added to the angle-loop rate (0 = angle mode)."""
    gyro_lpf_hz: float = 200.0
    dterm_lpf_hz: float = 90.0
    iterm_limit: float = 0.25
    pidsum_limit: float = 0.5
    pidsum_limit_yaw: float = 0.4
    airmode: bool = True

    def scaled(self, p: float, i: float, d: float, level: float) -> ControllerConfig:
        """A copy with roll/pitch P, I, D and the level gain multiplied by the factors."""
        return replace(
            self,
            kp=self.kp * p,
            ki=self.ki * i,
            kd=self.kd * d,
            level_gain=self.level_gain * level,
        )


def design_gains(platform: Platform) -> ControllerConfig:
    """A tune for ``platform``: rate-loop crossover ``platform.crossover_rads``, D zero at
    ~40 rad/s, I zero at ~6 rad/s; yaw crossover ~8 rad/s on the steady yaw authority."""
    kp = platform.crossover_rads / platform.roll_authority
    kp_yaw = 8.0 / platform.yaw_authority
    return ControllerConfig(
        kp=kp,
        ki=6.0 * kp,
        kd=0.025 * kp,
        kp_yaw=kp_yaw,
        ki_yaw=2.0 * kp_yaw,
        level_gain=platform.level_gain,
    )
