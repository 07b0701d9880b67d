"""Multirotor flight simulator producing ESC rotor-speed telemetry with labels.

A rigid-body Quad-X model (quaternion attitude, gyroscopic coupling, first-order motors behind a
transport delay, thrust and torque ~ w^2, yaw damping, turbulence) flown by a Betaflight-like
controller (angle mode over a rate PID with D on measurement, airmode mixer), with Betaflight
bidirectional-DShot telemetry (period jitter, eRPM/100 quantisation) logged at 500 Hz.

    from cbefore.sim import simulate
    flight = simulate("yaw-loc", "cinego", seed=7)
    flight.rpm            # (N, 4) RPM, Betaflight motor order ("betaflight-quadx")
    flight.loc_time_s     # first |roll| or |pitch| > 90 deg, or None

See ``docs/simulator.md`` for the model, parameters, scenarios and calibration.
"""

from __future__ import annotations

from cbefore.sim.controller import ControllerConfig, design_gains
from cbefore.sim.flight import LAYOUT, Flight, simulate
from cbefore.sim.platforms import PLATFORMS, Platform, get_platform
from cbefore.sim.scenarios import SCENARIOS

__all__ = [
    "LAYOUT",
    "PLATFORMS",
    "SCENARIOS",
    "ControllerConfig",
    "Flight",
    "Platform",
    "design_gains",
    "get_platform",
    "simulate",
]
