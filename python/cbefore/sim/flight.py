"""The :class:`Flight` record and :func:`simulate`, the simulator's entry point."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt

from cbefore.errors import ConfigError
from cbefore.sim.controller import ControllerConfig, design_gains
from cbefore.sim.dynamics import PHYSICS_HZ, FloatArray, run_closed_loop
from cbefore.sim.platforms import Platform, get_platform
from cbefore.sim.scenarios import draw_params, make_commands, rng_for
from cbefore.sim.telemetry import esc_telemetry_rpm
from cbefore.sources.base import RotorSpeedLog

__all__ = ["LAYOUT", "Flight", "simulate"]

#: Motor layout of :attr:`Flight.rpm` (cbefore layout name).
LAYOUT = "betaflight-quadx"

#: Climb above the hover altitude that labels a flyaway [m].
FLYAWAY_CLIMB_M = 3.0


@dataclass
class Flight:
    """One simulated flight: telemetry arrays at ``rate_hz`` and its labels.

    ``rpm`` is (N, 4) mechanical RPM as the ESC telemetry reports it (noise, jitter, eRPM/100
    quantisation), Betaflight motor order (layout ``betaflight-quadx``); ``rpm_true`` the true
    rotor speeds. ``loc_time_s`` is the first sample with |roll| > 90 or |pitch| > 90 deg (the
    paper's eq. 1), None if never; ``flyaway_time_s`` (flyaway scenario only, None otherwise: a
    nominal punch-out is a commanded climb) the first sample after the manoeuvre start at which
    the vehicle is ``FLYAWAY_CLIMB_M`` above its hover altitude.
    """

    t_s: FloatArray
    rpm: FloatArray
    roll_deg: FloatArray
    pitch_deg: FloatArray
    yaw_deg: FloatArray
    armed: npt.NDArray[np.bool_]
    scenario: str
    platform: str
    seed: int
    rate_hz: float
    manoeuvre_start_s: float
    loc_time_s: float | None
    flyaway_time_s: float | None
    end_reason: str
    params: dict[str, Any] = field(default_factory=dict)
    rpm_true: FloatArray = field(default_factory=lambda: np.zeros((0, 4)))
    altitude_m: FloatArray = field(default_factory=lambda: np.zeros(0))
    layout: str = LAYOUT

    @property
    def duration_s(self) -> float:
        """Time of the last sample [s]."""
        return float(self.t_s[-1]) if len(self.t_s) else 0.0

    @property
    def labels(self) -> dict[str, Any]:
        """The flight's labels (JSON-serialisable): everything needed to regenerate it."""
        return {
            "scenario": self.scenario,
            "platform": self.platform,
            "seed": self.seed,
            "rate_hz": self.rate_hz,
            "layout": self.layout,
            "manoeuvre_start_s": self.manoeuvre_start_s,
            "loc_time_s": self.loc_time_s,
            "flyaway_time_s": self.flyaway_time_s,
            "loc": self.loc_time_s is not None,
            "end_reason": self.end_reason,
            "duration_s": round(self.duration_s, 6),
            "n_samples": len(self.t_s),
            "params": dict(self.params),
        }

    def to_log(self) -> RotorSpeedLog:
        """The flight as a reader would return it (for calibration and evaluation in memory);
        its ``path`` names the flight (``sim:<scenario>/<platform>/<seed>``)."""
        return RotorSpeedLog(
            path=f"sim:{self.scenario}/{self.platform}/{self.seed}",
            format="sim",
            index=0,
            t_s=self.t_s,
            rpm=self.rpm,
            motor_order="betaflight",
            attitude=(self.t_s, self.roll_deg, self.pitch_deg),
            armed=(self.t_s, self.armed),
            meta={"labels": self.labels},
        )


def _euler_deg(quat: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    qw, qx, qy, qz = quat[:, 0], quat[:, 1], quat[:, 2], quat[:, 3]
    roll = np.arctan2(2.0 * (qw * qx + qy * qz), 1.0 - 2.0 * (qx * qx + qy * qy))
    pitch = np.arcsin(np.clip(2.0 * (qw * qy - qz * qx), -1.0, 1.0))
    yaw = np.arctan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))
    return np.degrees(roll), np.degrees(pitch), np.degrees(yaw)


def simulate(
    scenario: str,
    platform: str | Platform = "cinego",
    seed: int = 0,
    *,
    rate_hz: float = 500.0,
    duration_s: float | None = None,
    drop_prob: float = 0.0,
    overrides: dict[str, Any] | None = None,
    controller: ControllerConfig | None = None,
) -> Flight:
    """Simulates one flight of ``scenario`` (``yaw-loc``, ``nominal``, ``flyaway``).

    The flight is a pure function of (scenario, platform, seed) and the keyword options.
    ``rate_hz`` must divide the physics rate (2000 Hz: 1000, 500, 400, 250, 200, 100, ...);
    ``duration_s`` overrides the scenario's length (a LOC flight still ends 0.5 s after LOC);
    ``drop_prob`` drops that fraction of telemetry samples at random (irregular ``t_s``);
    ``overrides`` replaces randomised parameters by name (see ``Flight.params``), e.g.
    ``{"yaw_max_dps": 0.0}`` or ``{"motor_tau_s": 0.005}``; ``controller`` replaces the tune.
    """
    plat = get_platform(platform)
    if not (rate_hz > 0 and math.isfinite(rate_hz)):
        raise ConfigError(f"rate_hz must be > 0, got {rate_hz}")
    div = PHYSICS_HZ / rate_hz
    if abs(div - round(div)) > 1e-9 or round(div) < 1:
        raise ConfigError(
            f"rate_hz {rate_hz} must divide the physics rate {PHYSICS_HZ} Hz "
            "(e.g. 1000, 500, 400, 250, 200, 100)"
        )
    if not 0.0 <= drop_prob < 1.0:
        raise ConfigError(f"drop_prob must be in [0, 1), got {drop_prob}")
    ov = dict(overrides or {})
    if duration_s is not None:
        if duration_s <= 0.0:
            raise ConfigError(f"duration_s must be > 0, got {duration_s}")
        ov["duration_s"] = float(duration_s)
    rng = rng_for(scenario, plat.name, seed)
    prm = draw_params(scenario, plat, rng, ov)
    ctrl = (controller or design_gains(plat)).scaled(
        float(prm["gain_p"]), float(prm["gain_i"]), float(prm["gain_d"]), float(prm["gain_level"])
    )
    cmd = make_commands(scenario, plat, prm, ctrl)
    res = run_closed_loop(
        plat,
        ctrl,
        cmd,
        motor_tau_s=float(prm["motor_tau_s"]),
        motor_delay_s=float(prm["motor_delay_s"]),
        output_div=round(div),
        flyaway_climb_m=FLYAWAY_CLIMB_M if scenario == "flyaway" else math.inf,
    )
    roll, pitch, yaw = _euler_deg(res.quat)
    tel_rng = np.random.default_rng([int(prm["noise_seed"]), 1])
    rpm = esc_telemetry_rpm(
        res.w_rads, poles=plat.motor_poles, jitter_us=float(prm["esc_jitter_us"]), rng=tel_rng
    )
    t = res.t_s
    t0 = float(prm["manoeuvre_start_s"])
    # eq. 1 on the logged attitude (the loop's own check only decides when the crash ends it)
    loc_idx = np.flatnonzero((np.abs(roll) > 90.0) | (np.abs(pitch) > 90.0))
    loc_time = round(float(t[loc_idx[0]]), 6) if len(loc_idx) else None
    fly_time = None
    if scenario == "flyaway":
        climbed = (t >= t0) & (res.alt_m > float(prm["hover_alt_m"]) + FLYAWAY_CLIMB_M)
        fly_idx = np.flatnonzero(climbed)
        fly_time = round(float(t[fly_idx[0]]), 6) if len(fly_idx) else None
    if loc_time is not None:
        reason = "crash after loss of control"
    elif len(t) * round(div) < round(float(prm["duration_s"]) * PHYSICS_HZ) - round(div):
        reason = "flyaway left the arena"
    else:
        reason = "end of scenario"
    keep = np.ones(len(t), dtype=bool)
    if drop_prob > 0.0:
        keep = tel_rng.random(len(t)) >= drop_prob
        keep[0] = True
    return Flight(
        t_s=np.round(t[keep], 9),
        rpm=rpm[keep],
        roll_deg=roll[keep],
        pitch_deg=pitch[keep],
        yaw_deg=yaw[keep],
        armed=np.ones(int(keep.sum()), dtype=bool),
        scenario=scenario,
        platform=plat.name,
        seed=int(seed),
        rate_hz=float(rate_hz),
        manoeuvre_start_s=t0,
        loc_time_s=loc_time,
        flyaway_time_s=fly_time,
        end_reason=reason,
        params={**prm, "drop_prob": drop_prob},
        rpm_true=res.w_rads[keep] * (60.0 / (2.0 * math.pi)),
        altitude_m=res.alt_m[keep],
    )
