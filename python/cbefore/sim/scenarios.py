"""Flight scenarios: per-seed randomised parameters and the pilot's command arrays.

Every flight starts armed on the ground with the motors at idle, takes off at ~0.5 s, climbs to
a hover altitude and hovers until ``manoeuvre_start_s`` (3.5-5 s, so a monitor has warmed up and
settled). Then, by scenario:

``yaw-loc``
    The paper's benchmark. The yaw-rate command ramps from 0 to +-``yaw_max_dps`` (2000 deg/s)
    at ``yaw_ramp_dps2``; roll/pitch sticks stay centred (angle mode holds level). Nothing about
    the attitude is scripted: motor lag and transport delay rotate the roll/pitch control out of
    phase in the fast-yawing body frame, the tilt loop goes unstable and |roll| or |pitch|
    passes 90 deg. ``yaw_max_dps=0`` gives the control flight that stays stable.
``nominal``
    Aggressive flying in angle mode: random tilt steps up to ~60 deg (roll/pitch rates up to
    ~500 deg/s), punch-outs (throttle boosts, up to ~50 m/s^2 on the CineGo), moderate yaw
    (up to ~400 deg/s). Never past 90 deg.
``flyaway``
    A structural resonance of the flight-controller mount: from the manoeuvre start its
    coupling to the motor-command activity grows, so gyro vibration feeds the D term, which
    makes more motor chatter, which excites more vibration. The oscillation grows until the
    mixer saturates; airmode then centres the throttle (Betaflight's ``applyMixerAdjustment``)
    and the vehicle climbs away although the pilot cuts the throttle. Roll/pitch stay small.
"""

from __future__ import annotations

import math
import zlib
from dataclasses import dataclass
from typing import Any

import numpy as np

from cbefore.errors import ConfigError
from cbefore.sim.controller import ControllerConfig
from cbefore.sim.dynamics import PHYSICS_HZ, PILOT_HZ, Commands, FloatArray
from cbefore.sim.platforms import Platform

__all__ = ["SCENARIOS", "draw_params", "make_commands", "rng_for"]

#: Scenario names.
SCENARIOS: tuple[str, ...] = ("yaw-loc", "nominal", "flyaway")

_DEG = math.pi / 180.0


def rng_for(scenario: str, platform: str, seed: int) -> np.random.Generator:
    """The flight's random generator: a pure function of (scenario, platform, seed)."""
    if seed < 0:
        raise ConfigError(f"seed must be >= 0, got {seed}")
    key = [seed, zlib.crc32(scenario.encode()), zlib.crc32(platform.encode())]
    return np.random.default_rng(np.random.SeedSequence(key))


@dataclass(frozen=True)
class _Range:
    lo: float
    hi: float

    def draw(self, rng: np.random.Generator) -> float:
        return float(rng.uniform(self.lo, self.hi))


def draw_params(
    scenario: str, platform: Platform, rng: np.random.Generator, overrides: dict[str, Any]
) -> dict[str, Any]:
    """All randomised parameters of one flight (JSON-serialisable), then ``overrides``."""
    if scenario not in SCENARIOS:
        raise ConfigError(f"unknown scenario `{scenario}`; known: {', '.join(SCENARIOS)}")
    prm: dict[str, Any] = {
        "motor_tau_s": _Range(*platform.motor_tau_s).draw(rng),
        "motor_delay_s": _Range(*platform.motor_delay_s).draw(rng),
        "esc_jitter_us": _Range(*platform.esc_jitter_us).draw(rng),
        "turbulence_torque": _Range(*platform.turbulence_torque).draw(rng),
        "gain_p": _Range(0.9, 1.1).draw(rng),
        "gain_i": _Range(0.8, 1.2).draw(rng),
        "gain_d": _Range(0.85, 1.15).draw(rng),
        "gain_level": _Range(0.9, 1.1).draw(rng),
        "hover_alt_m": _Range(2.0, 4.0).draw(rng),
        "manoeuvre_start_s": round(_Range(3.5, 5.0).draw(rng), 3),
        "noise_seed": int(rng.integers(0, 2**31 - 1)),
    }
    if scenario == "yaw-loc":
        prm["yaw_max_dps"] = 2000.0
        prm["yaw_ramp_dps2"] = _Range(900.0, 1400.0).draw(rng)
        prm["yaw_sign"] = 1 if rng.random() < 0.5 else -1
        prm["duration_s"] = prm["manoeuvre_start_s"] + 8.0
    elif scenario == "nominal":
        prm["max_tilt_deg"] = _Range(45.0, 62.0).draw(rng)
        prm["max_yaw_dps"] = _Range(150.0, 400.0).draw(rng)
        prm["max_boost"] = _Range(0.25, 0.6).draw(rng)
        prm["duration_s"] = prm["manoeuvre_start_s"] + _Range(6.0, 8.0).draw(rng)
    else:
        prm["resonance_hz"] = _Range(55.0, 110.0).draw(rng)
        prm["vib_loop_gain"] = _Range(1.5, 2.5).draw(rng)
        prm["vib_ramp_s"] = _Range(1.0, 2.0).draw(rng)
        prm["vib_base_rads"] = _Range(0.05, 0.15).draw(rng)
        prm["vib_max_dterm"] = _Range(0.45, 0.75).draw(rng)
        prm["duration_s"] = prm["manoeuvre_start_s"] + 6.0
    for key, value in overrides.items():
        if key not in prm:
            raise ConfigError(
                f"unknown parameter `{key}` for scenario `{scenario}`; known: {', '.join(prm)}"
            )
        prm[key] = value
    return prm


def _pt1(x: FloatArray, alpha: float) -> FloatArray:
    """First-order low-pass y += alpha (x - y), starting at x[0]."""
    out = np.empty_like(x)
    y = float(x[0]) if len(x) else 0.0
    for i, v in enumerate(x.tolist()):
        y += alpha * (v - y)
        out[i] = y
    return out


def _coloured(rng: np.random.Generator, n: int, corner_hz: float, fs: float) -> FloatArray:
    """Unit-variance first-order (AR(1)) coloured noise."""
    a = math.exp(-2.0 * math.pi * corner_hz / fs)
    white = rng.standard_normal(n) * math.sqrt(1.0 - a * a)
    out = np.empty(n)
    y = float(rng.standard_normal())
    for i, v in enumerate(white.tolist()):
        y = a * y + v
        out[i] = y
    return out


def _narrowband(rng: np.random.Generator, n: int, f0: float, zeta: float, fs: float) -> FloatArray:
    """Unit-variance noise shaped by a lightly damped resonance at ``f0`` (FFT shaping)."""
    spec = np.fft.rfft(rng.standard_normal(n))
    f = np.fft.rfftfreq(n, 1.0 / fs)
    s = 1j * f / f0
    h = 1.0 / (1.0 + 2.0 * zeta * s + s * s)
    x = np.fft.irfft(spec * h, n)
    return np.asarray(x / (x.std() + 1e-12), dtype=np.float64)


def make_commands(
    scenario: str, platform: Platform, prm: dict[str, Any], ctrl: ControllerConfig
) -> Commands:
    """The pilot's setpoints and the disturbances for one flight (``ctrl``: the flight's tune,
    which scales the flyaway's vibration feedback to a loop gain)."""
    rng = np.random.default_rng(int(prm["noise_seed"]))
    n = round(float(prm["duration_s"]) * PILOT_HZ)
    t = np.arange(n) / PILOT_HZ
    t0 = float(prm["manoeuvre_start_s"])

    alt_ref = np.clip((t - 0.5) / 1.5, 0.0, 1.0) * float(prm["hover_alt_m"])
    roll_sp = np.zeros(n)
    pitch_sp = np.zeros(n)
    yaw_sp = np.zeros(n)
    boost = np.zeros(n)
    vib_gain = np.zeros(n)
    vib_base = 0.0
    vib_max = 1.0

    # hover: small pilot corrections (a human never holds the sticks perfectly still)
    roll_sp += 1.0 * _DEG * _coloured(rng, n, 0.5, PILOT_HZ)
    pitch_sp += 1.0 * _DEG * _coloured(rng, n, 0.5, PILOT_HZ)
    yaw_sp += 5.0 * _DEG * _coloured(rng, n, 0.5, PILOT_HZ)

    if scenario == "yaw-loc":
        ramp = np.clip((t - t0) * float(prm["yaw_ramp_dps2"]), 0.0, float(prm["yaw_max_dps"]))
        yaw_sp += int(prm["yaw_sign"]) * ramp * _DEG
    elif scenario == "nominal":
        tilt = float(prm["max_tilt_deg"]) * _DEG
        ymax = float(prm["max_yaw_dps"]) * _DEG
        bmax = float(prm["max_boost"])
        i = round(t0 * PILOT_HZ)
        while i < n:
            seg = round(rng.uniform(0.25, 1.2) * PILOT_HZ)
            kind = rng.choice(4, p=[0.45, 0.2, 0.2, 0.15])
            j = min(n, i + seg)
            if kind == 0:  # tilt step (bank / pitch into a turn or a dash)
                roll_sp[i:j] += rng.uniform(-tilt, tilt)
                pitch_sp[i:j] += rng.uniform(-tilt, tilt) * 0.8
                yaw_sp[i:j] += rng.uniform(-ymax, ymax) * 0.5
            elif kind == 1:  # punch-out
                boost[i:j] = rng.uniform(0.3, 1.0) * bmax
                j = min(n, i + round(rng.uniform(0.15, 0.5) * PILOT_HZ))
            elif kind == 2:  # yaw spin
                yaw_sp[i:j] += rng.uniform(-ymax, ymax)
            # kind 3: back to level
            i = j
        # stick smoothing of a human thumb: ~40 ms
        a = 1.0 - math.exp(-1.0 / (0.04 * PILOT_HZ))
        roll_sp = _pt1(roll_sp, a)
        pitch_sp = _pt1(pitch_sp, a)
        yaw_sp = _pt1(yaw_sp, a)
        boost = _pt1(boost, a)
    else:
        # feedback gain [rad/s of vibration per unit of D-term activity] that makes the loop
        # vibration -> gyro filter -> D term -> activity envelope have gain `vib_loop_gain`
        f0 = float(prm["resonance_hz"])
        att = 1.0 / math.sqrt(1.0 + (f0 / ctrl.dterm_lpf_hz) ** 2)
        att /= math.sqrt(1.0 + (f0 / ctrl.gyro_lpf_hz) ** 2)
        d_per_rads = ctrl.kd * 2.0 * math.pi * f0 * att * 2.0 / math.pi
        g_abs = float(prm["vib_loop_gain"]) / d_per_rads
        vib_gain = np.clip((t - t0) / float(prm["vib_ramp_s"]), 0.0, 1.0) * g_abs
        vib_base = float(prm["vib_base_rads"])
        # saturation of the vibration: a D-term amplitude of `vib_max_dterm` (mixer units)
        vib_max = float(prm["vib_max_dterm"]) / (d_per_rads * math.pi / 2.0)

    # disturbances
    frac = float(prm["turbulence_torque"])
    tau_rp = frac * platform.roll_authority * platform.inertia_kgm2[0]
    tau_y = 3.0 * frac * platform.yaw_authority * platform.inertia_kgm2[2]
    turb = np.stack(
        [
            tau_rp * _coloured(rng, n, 3.0, PILOT_HZ),
            tau_rp * _coloured(rng, n, 3.0, PILOT_HZ),
            tau_y * _coloured(rng, n, 3.0, PILOT_HZ),
        ],
        axis=1,
    )
    n_phys = n * (PHYSICS_HZ // PILOT_HZ)
    gyro_noise = platform.gyro_noise_rads * rng.standard_normal((n_phys, 3))
    if scenario == "flyaway":
        f0 = float(prm["resonance_hz"])
        vib = np.stack([_narrowband(rng, n_phys, f0, 0.05, PHYSICS_HZ) for _ in range(2)], axis=1)
    else:
        vib = np.zeros((n_phys, 2))
    return Commands(
        roll_sp=roll_sp,
        pitch_sp=pitch_sp,
        yaw_rate_sp=yaw_sp,
        alt_ref=alt_ref,
        throttle_boost=boost,
        turb=turb,
        gyro_noise=gyro_noise,
        vib=vib,
        vib_gain=vib_gain,
        vib_base=vib_base,
        vib_max=vib_max,
    )
