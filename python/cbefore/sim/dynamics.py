"""Rigid-body multirotor dynamics and the closed loop, integrated at a fixed physics rate.

Model (body frame FRD: x forward, y right, z down; world NED; Betaflight Quad-X motors):

* attitude: unit quaternion, ``q' = q (x) (0, omega) / 2``, renormalised every step;
* body rates: Euler's equations ``J omega' = tau - omega x J omega - omega x h_r`` with the
  rotors' angular momentum ``h_r = J_r sum_j s_j w_j e_z`` (gyroscopic coupling) and the
  reaction torque of rotor acceleration ``-J_r sum_j s_j w_j'`` on yaw;
* rotors: command -> transport delay -> first-order lag (time constant tau_m) -> speed clamped
  to [0, w_max]; thrust ``k_T w^2``, drag torque ``k_Q w^2``;
* torques: roll ``y0 (T3 + T4 - T1 - T2)``, pitch ``x0 (T2 + T4 - T1 - T3)``, yaw
  ``-k_Q sum s_j w_j^2 - c_r r``, rotor damping ``-c_pq (p, q)``, plus turbulence torques;
* translation: thrust along -z_body, gravity, linear drag; ground contact only before
  take-off (the flight is in free air afterwards).

The Betaflight-like controller (:mod:`cbefore.sim.controller`) and a simple pilot (attitude
and yaw-rate setpoints from the scenario, throttle from an altitude-holding pilot) run inside the
same loop. The loop is written with plain floats: small numpy operations per step would be an
order of magnitude slower.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from cbefore.sim.controller import ControllerConfig
from cbefore.sim.platforms import Platform

__all__ = ["PHYSICS_HZ", "PILOT_HZ", "Commands", "PhysicsResult", "run_closed_loop"]

#: Integration (and controller) rate [Hz].
PHYSICS_HZ = 2000
#: Rate of the scenario's command arrays [Hz] (one pilot sample every 4 physics steps).
PILOT_HZ = 500
_PILOT_DIV = PHYSICS_HZ // PILOT_HZ

FloatArray = npt.NDArray[np.float64]


@dataclass
class Commands:
    """Pilot inputs and disturbances, one value per pilot sample (``PILOT_HZ``) unless noted.

    ``roll_sp``/``pitch_sp`` are angle setpoints [rad], ``yaw_rate_sp`` [rad/s], ``alt_ref``
    the altitude the pilot holds [m], ``throttle_boost`` an extra throttle (punch-outs),
    ``turb`` (n, 3) turbulence torques [N m], ``gyro_noise`` (n * 4, 3) gyro noise at the
    physics rate [rad/s]; ``vib`` (n * 4, 2) unit-variance narrow-band vibration and
    ``vib_gain`` (n,) its feedback gain [rad/s per unit of D-term activity], ``vib_base`` its
    floor and ``vib_max`` its saturation [rad/s] (flyaway scenario; zeros otherwise).
    """

    roll_sp: FloatArray
    pitch_sp: FloatArray
    yaw_rate_sp: FloatArray
    alt_ref: FloatArray
    throttle_boost: FloatArray
    turb: FloatArray
    gyro_noise: FloatArray
    vib: FloatArray
    vib_gain: FloatArray
    vib_base: float = 0.0
    vib_max: float = 1.0


@dataclass
class PhysicsResult:
    """Samples of the closed loop at the output rate."""

    t_s: FloatArray
    w_rads: FloatArray  # (N, 4) true rotor speeds, Betaflight order
    quat: FloatArray  # (N, 4) w, x, y, z (body to NED)
    alt_m: FloatArray
    climb_ms: FloatArray
    throttle: FloatArray
    mix_range: FloatArray
    loc_index: int | None  # first output sample with |roll| or |pitch| > 90 deg


def run_closed_loop(
    platform: Platform,
    ctrl: ControllerConfig,
    cmd: Commands,
    *,
    motor_tau_s: float,
    motor_delay_s: float,
    output_div: int,
    stop_after_loc_s: float = 0.5,
    max_climb_m: float = 30.0,
    flyaway_climb_m: float = 3.0,
    stop_after_flyaway_s: float = 2.0,
) -> PhysicsResult:
    """Integrates the closed loop over the command arrays; records every ``output_div`` steps.

    Stops ``stop_after_loc_s`` after the first |roll| or |pitch| > 90 deg (a crash), or when the
    vehicle has climbed ``max_climb_m`` above the pilot's reference, or ``stop_after_flyaway_s``
    after it first climbed ``flyaway_climb_m`` above it (a flyaway has left the arena).
    """
    n_pilot = len(cmd.roll_sp)
    n_steps = n_pilot * _PILOT_DIV
    dt = 1.0 / PHYSICS_HZ
    g0 = 9.80665

    # ---- platform constants
    m = platform.mass_kg
    jx, jy, jz = platform.inertia_kgm2
    jr = platform.rotor_inertia_kgm2
    kt = platform.thrust_coeff
    kq = platform.torque_coeff
    xy0 = platform.arm_xy_m
    w_max = platform.max_rads
    w_idle = platform.idle_rads
    span = w_max - w_idle
    c_r = platform.yaw_damping
    c_pq = platform.tilt_damping
    c_lin = platform.linear_drag
    hover_cmd = platform.hover_command
    # pilot: vertical acceleration per unit throttle at hover
    a_thr = 8.0 * kt * platform.hover_rads * span / m
    kv_pilot = 2.5 / a_thr
    kz_pilot = 1.2 * kv_pilot

    # ---- controller constants
    kp, ki, kd = ctrl.kp, ctrl.ki, ctrl.kd
    kpy, kiy = ctrl.kp_yaw, ctrl.ki_yaw
    k_lvl = ctrl.level_gain
    rate_lim = ctrl.angle_rate_limit_rads
    hmix = ctrl.horizon_mix
    a_gyro = 1.0 - math.exp(-2.0 * math.pi * ctrl.gyro_lpf_hz * dt)
    a_dterm = 1.0 - math.exp(-2.0 * math.pi * ctrl.dterm_lpf_hz * dt)
    a_env = 1.0 - math.exp(-2.0 * math.pi * 1.5 * dt)
    i_lim = ctrl.iterm_limit
    lim = ctrl.pidsum_limit
    lim_y = ctrl.pidsum_limit_yaw
    airmode = ctrl.airmode
    a_mot = 1.0 - math.exp(-dt / motor_tau_s)
    inv_tau = 1.0 / motor_tau_s
    n_delay = max(1, round(motor_delay_s * PHYSICS_HZ))

    # ---- inputs as Python lists (fast scalar indexing)
    roll_sp_l = cmd.roll_sp.tolist()
    pitch_sp_l = cmd.pitch_sp.tolist()
    yaw_sp_l = cmd.yaw_rate_sp.tolist()
    alt_l = cmd.alt_ref.tolist()
    boost_l = cmd.throttle_boost.tolist()
    turb_x = cmd.turb[:, 0].tolist()
    turb_y = cmd.turb[:, 1].tolist()
    turb_z = cmd.turb[:, 2].tolist()
    gn_p = cmd.gyro_noise[:, 0].tolist()
    gn_q = cmd.gyro_noise[:, 1].tolist()
    gn_r = cmd.gyro_noise[:, 2].tolist()
    vib_on = bool(np.any(cmd.vib_gain > 0.0)) or cmd.vib_base > 0.0
    vib_p = cmd.vib[:, 0].tolist() if vib_on else []
    vib_q = cmd.vib[:, 1].tolist() if vib_on else []
    vib_g = cmd.vib_gain.tolist()
    vib_base = cmd.vib_base
    vib_max = cmd.vib_max

    # ---- state
    qw, qx, qy, qz = 1.0, 0.0, 0.0, 0.0
    p = q = r = 0.0
    vn = ve = vd = 0.0
    alt = 0.0
    airborne = False
    w1 = w2 = w3 = w4 = w_idle
    buf1 = [w_idle] * n_delay
    buf2 = [w_idle] * n_delay
    buf3 = [w_idle] * n_delay
    buf4 = [w_idle] * n_delay
    bi = 0
    gf_p = gf_q = gf_r = 0.0
    prev_gp = prev_gq = 0.0
    d_p = d_q = 0.0
    i_p = i_q = i_r = 0.0
    env = 0.0
    thr_pilot = 0.0
    roll = pitch = 0.0

    out_n = n_steps // output_div + 1
    o_t: list[float] = []
    o_w: list[tuple[float, float, float, float]] = []
    o_q: list[tuple[float, float, float, float]] = []
    o_alt: list[float] = []
    o_climb: list[float] = []
    o_thr: list[float] = []
    o_rng: list[float] = []
    loc_index: int | None = None
    flyaway_seen = False
    stop_step = n_steps
    mix_range = 0.0
    thr = 0.0

    sqrt = math.sqrt
    atan2 = math.atan2
    asin = math.asin
    rad90 = 0.5 * math.pi

    for k in range(n_steps):
        if k >= stop_step:
            break
        kp_i = k // _PILOT_DIV
        # ------------------------------------------------ attitude (Euler ZYX) for the loops
        sinp = 2.0 * (qw * qy - qz * qx)
        if sinp > 1.0:
            sinp = 1.0
        elif sinp < -1.0:
            sinp = -1.0
        roll = atan2(2.0 * (qw * qx + qy * qz), 1.0 - 2.0 * (qx * qx + qy * qy))
        pitch = asin(sinp)

        # ------------------------------------------------ pilot (throttle) at PILOT_HZ
        if k % _PILOT_DIV == 0:
            cz = 1.0 - 2.0 * (qx * qx + qy * qy)  # cos(tilt)
            tilt_comp = 1.0 / max(cz, 0.5) if cz > 0.0 else 1.0
            want = (
                hover_cmd * tilt_comp
                + kz_pilot * (alt_l[kp_i] - alt)
                - kv_pilot * (-vd)
                + boost_l[kp_i]
            )
            thr_pilot += 0.08 * (want - thr_pilot)
            thr = min(1.0, max(0.0, thr_pilot))
            tx = turb_x[kp_i]
            ty = turb_y[kp_i]
            tz = turb_z[kp_i]

        # ------------------------------------------------ gyro + filters
        gp = p + gn_p[k]
        gq = q + gn_q[k]
        gr = r + gn_r[k]
        if vib_on:
            amp = vib_g[kp_i] * env
            amp = vib_base + vib_max * amp / (vib_max + amp)
            gp += amp * vib_p[k]
            gq += amp * vib_q[k]
        gf_p += a_gyro * (gp - gf_p)
        gf_q += a_gyro * (gq - gf_q)
        gf_r += a_gyro * (gr - gf_r)

        # ------------------------------------------------ outer loop (angle / horizon)
        sp_p = k_lvl * (roll_sp_l[kp_i] - roll)
        sp_q = k_lvl * (pitch_sp_l[kp_i] - pitch)
        if sp_p > rate_lim:
            sp_p = rate_lim
        elif sp_p < -rate_lim:
            sp_p = -rate_lim
        if sp_q > rate_lim:
            sp_q = rate_lim
        elif sp_q < -rate_lim:
            sp_q = -rate_lim
        sp_r = yaw_sp_l[kp_i]
        if hmix:
            sp_p += hmix * k_lvl * roll_sp_l[kp_i]
            sp_q += hmix * k_lvl * pitch_sp_l[kp_i]

        # ------------------------------------------------ rate PID, D on measurement
        e_p = sp_p - gf_p
        e_q = sp_q - gf_q
        e_r = sp_r - gf_r
        d_p += a_dterm * ((gf_p - prev_gp) * PHYSICS_HZ - d_p)
        d_q += a_dterm * ((gf_q - prev_gq) * PHYSICS_HZ - d_q)
        prev_gp = gf_p
        prev_gq = gf_q
        if airborne:
            i_p = min(i_lim, max(-i_lim, i_p + ki * e_p * dt))
            i_q = min(i_lim, max(-i_lim, i_q + ki * e_q * dt))
            i_r = min(i_lim, max(-i_lim, i_r + kiy * e_r * dt))
        dterm_p = kd * d_p
        dterm_q = kd * d_q
        u_p = kp * e_p + i_p - dterm_p
        u_q = kp * e_q + i_q - dterm_q
        u_r = kpy * e_r + i_r
        u_p = min(lim, max(-lim, u_p))
        u_q = min(lim, max(-lim, u_q))
        u_r = min(lim_y, max(-lim_y, u_r))
        if vib_on:
            env += a_env * (abs(dterm_p) + abs(dterm_q) - env)

        # ------------------------------------------------ mixer (Quad-X, Betaflight order)
        # roll: left motors (3, 4) +; pitch (nose up): front (2, 4) +; yaw (+z): CCW (2, 3) +
        m1 = -u_p - u_q - u_r
        m2 = -u_p + u_q + u_r
        m3 = u_p - u_q + u_r
        m4 = u_p + u_q - u_r
        mx = max(m1, m2, m3, m4)
        mn = min(m1, m2, m3, m4)
        mix_range = mx - mn
        t_mix = thr
        if mix_range > 1.0:
            s = 1.0 / mix_range
            m1 *= s
            m2 *= s
            m3 *= s
            m4 *= s
            mx *= s
            mn *= s
            if airmode:
                t_mix = 0.5
        elif airmode or t_mix > 0.5:
            t_mix = min(max(t_mix, -mn), 1.0 - mx)
        o1 = min(1.0, max(0.0, t_mix + m1))
        o2 = min(1.0, max(0.0, t_mix + m2))
        o3 = min(1.0, max(0.0, t_mix + m3))
        o4 = min(1.0, max(0.0, t_mix + m4))

        # ------------------------------------------------ motors: delay, then first-order lag
        c1 = buf1[bi]
        c2 = buf2[bi]
        c3 = buf3[bi]
        c4 = buf4[bi]
        buf1[bi] = w_idle + span * o1
        buf2[bi] = w_idle + span * o2
        buf3[bi] = w_idle + span * o3
        buf4[bi] = w_idle + span * o4
        bi += 1
        if bi == n_delay:
            bi = 0
        wd1 = (c1 - w1) * inv_tau
        wd2 = (c2 - w2) * inv_tau
        wd3 = (c3 - w3) * inv_tau
        wd4 = (c4 - w4) * inv_tau
        w1 += a_mot * (c1 - w1)
        w2 += a_mot * (c2 - w2)
        w3 += a_mot * (c3 - w3)
        w4 += a_mot * (c4 - w4)

        # ------------------------------------------------ forces and torques
        s1 = w1 * w1
        s2 = w2 * w2
        s3 = w3 * w3
        s4 = w4 * w4
        thrust = kt * (s1 + s2 + s3 + s4)
        tau_x = xy0 * kt * (s3 + s4 - s1 - s2) - c_pq * p + tx
        tau_y = xy0 * kt * (s2 + s4 - s1 - s3) - c_pq * q + ty
        tau_z = -kq * (s1 + s4 - s2 - s3) - jr * (wd1 + wd4 - wd2 - wd3) - c_r * r + tz
        h_r = jr * (w1 + w4 - w2 - w3)

        if not airborne:
            # on the ground: level, no rotation, until thrust exceeds weight
            if thrust > m * g0 * 1.02:
                airborne = True
            else:
                p = q = r = 0.0
                vn = ve = vd = 0.0
                i_p = i_q = i_r = 0.0
        if airborne:
            # Euler's equations with gyroscopic coupling of the rotors
            pd_ = ((jy - jz) * q * r - q * h_r + tau_x) / jx
            qd_ = ((jz - jx) * p * r + p * h_r + tau_y) / jy
            rd_ = ((jx - jy) * p * q + tau_z) / jz
            p += pd_ * dt
            q += qd_ * dt
            r += rd_ * dt
            # quaternion kinematics q' = 0.5 q (x) (0, p, q, r)
            dw = -0.5 * (qx * p + qy * q + qz * r)
            dx = 0.5 * (qw * p + qy * r - qz * q)
            dy = 0.5 * (qw * q + qz * p - qx * r)
            dz = 0.5 * (qw * r + qx * q - qy * p)
            qw += dw * dt
            qx += dx * dt
            qy += dy * dt
            qz += dz * dt
            nq = 1.0 / sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
            qw *= nq
            qx *= nq
            qy *= nq
            qz *= nq
            # translation (NED): thrust along -z_body
            f = thrust / m
            an = -f * 2.0 * (qx * qz + qw * qy) - c_lin * vn / m
            ae = -f * 2.0 * (qy * qz - qw * qx) - c_lin * ve / m
            ad = -f * (1.0 - 2.0 * (qx * qx + qy * qy)) + g0 - c_lin * vd / m
            vn += an * dt
            ve += ae * dt
            vd += ad * dt
            alt -= vd * dt

        # ------------------------------------------------ record
        if k % output_div == 0:
            o_t.append(k * dt)
            o_w.append((w1, w2, w3, w4))
            o_q.append((qw, qx, qy, qz))
            o_alt.append(alt)
            o_climb.append(-vd)
            o_thr.append(thr)
            o_rng.append(mix_range)
            if loc_index is None and (abs(roll) > rad90 or abs(pitch) > rad90):
                loc_index = len(o_t) - 1
                stop_step = min(stop_step, k + round(stop_after_loc_s * PHYSICS_HZ))
            if not flyaway_seen and alt > alt_l[kp_i] + flyaway_climb_m:
                flyaway_seen = True
                stop_step = min(stop_step, k + round(stop_after_flyaway_s * PHYSICS_HZ))
            if alt > alt_l[kp_i] + max_climb_m:
                stop_step = k + 1

    n_out = len(o_t)
    assert n_out <= out_n
    return PhysicsResult(
        t_s=np.asarray(o_t, dtype=np.float64),
        w_rads=np.asarray(o_w, dtype=np.float64).reshape(n_out, 4),
        quat=np.asarray(o_q, dtype=np.float64).reshape(n_out, 4),
        alt_m=np.asarray(o_alt, dtype=np.float64),
        climb_ms=np.asarray(o_climb, dtype=np.float64),
        throttle=np.asarray(o_thr, dtype=np.float64),
        mix_range=np.asarray(o_rng, dtype=np.float64),
        loc_index=loc_index,
    )
