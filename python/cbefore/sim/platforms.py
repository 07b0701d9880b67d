"""Vehicle definitions for the simulator: a :class:`Platform` dataclass and the built-ins.

The two built-in platforms follow the paper's Table 1 (mass, hub-to-hub diagonal, propeller,
motor kV and battery); the remaining coefficients (inertia, thrust and torque coefficients,
motor lag) are physically plausible estimates for such vehicles, documented in
``docs/simulator.md``. Define another vehicle by constructing a :class:`Platform` and passing it
to :func:`cbefore.sim.simulate` instead of a name::

    from cbefore.sim import Platform, simulate
    mine = Platform(name="mine", mass_kg=0.5, diagonal_m=0.2, ...)
    flight = simulate("nominal", mine, seed=1)

All quantities are SI (kg, m, s, rad/s, N, N m) unless the field name says otherwise. The body
frame is x forward, y right, z down (FRD); motors use Betaflight Quad-X numbering.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from cbefore.errors import ConfigError

__all__ = [
    "BETAFLIGHT_QUADX_SPIN",
    "PLATFORMS",
    "Platform",
    "get_platform",
]

#: Spin of Betaflight Quad-X motors 1..4 seen from above: +1 clockwise, -1 counter-clockwise
#: (1 rear-right CW, 2 front-right CCW, 3 rear-left CCW, 4 front-left CW; "props in").
BETAFLIGHT_QUADX_SPIN: tuple[int, int, int, int] = (1, -1, -1, 1)

_RPM_PER_RADS = 60.0 / (2.0 * math.pi)


@dataclass(frozen=True)
class Platform:
    """Physical parameters of a Quad-X multirotor (Betaflight motor order).

    Attributes:
        name: identifier used in labels and file names.
        mass_kg: take-off mass including battery [kg].
        diagonal_m: hub-to-hub diagonal [m]; each motor sits at diagonal/2 from the centre.
        prop_diameter_m: propeller diameter [m] (documentation only).
        inertia_kgm2: principal moments of inertia (Jx, Jy, Jz) [kg m^2].
        rotor_inertia_kgm2: inertia of one rotor (propeller + bell) about its axis [kg m^2].
        thrust_coeff: k_T in T = k_T w^2 [N / (rad/s)^2].
        torque_coeff: k_Q in Q = k_Q w^2 [N m / (rad/s)^2] (aerodynamic drag torque of a rotor).
        max_rpm: rotor speed at full command [RPM, mechanical].
        idle_rpm: rotor speed at zero command while armed (Betaflight motor idle) [RPM].
        motor_tau_s: (low, high) range of the first-order motor time constant [s]; each flight
            draws one value.
        motor_delay_s: (low, high) range of the pure transport delay from command to motor [s].
        yaw_damping: aerodynamic yaw damping c_r in tau_z = -c_r r [N m s].
        tilt_damping: rotor-induced roll/pitch rate damping [N m s].
        linear_drag: translational drag coefficient [N s / m].
        motor_poles: magnet poles of the motors (eRPM = RPM * poles / 2).
        esc_jitter_us: (low, high) range of the ESC commutation-period jitter, standard
            deviation [microseconds]; the main source of telemetry noise.
        turbulence_torque: (low, high) range of the turbulence torque standard deviation, as a
            fraction of the hover roll torque authority (dimensionless).
        gyro_noise_rads: gyro white noise standard deviation [rad/s].
        crossover_rads: design crossover of the roll/pitch rate loop [rad/s]; the rate-PID
            gains are derived from it and the plant (see :mod:`cbefore.sim.controller`).
        level_gain: angle-mode gain [(rad/s) per rad of attitude error].
        spin: spin of motors 1..4 (+1 CW, -1 CCW seen from above).
    """

    name: str
    mass_kg: float
    diagonal_m: float
    prop_diameter_m: float
    inertia_kgm2: tuple[float, float, float]
    rotor_inertia_kgm2: float
    thrust_coeff: float
    torque_coeff: float
    max_rpm: float
    idle_rpm: float
    motor_tau_s: tuple[float, float] = (0.026, 0.034)
    motor_delay_s: tuple[float, float] = (0.0035, 0.0045)
    yaw_damping: float = 0.0
    tilt_damping: float = 0.0
    linear_drag: float = 0.0
    motor_poles: int = 14
    esc_jitter_us: tuple[float, float] = (2.0, 4.0)
    turbulence_torque: tuple[float, float] = (0.002, 0.006)
    gyro_noise_rads: float = 0.02
    crossover_rads: float = 18.0
    level_gain: float = 9.0
    spin: tuple[int, int, int, int] = field(default=BETAFLIGHT_QUADX_SPIN)

    def __post_init__(self) -> None:
        positive = {
            "mass_kg": self.mass_kg,
            "diagonal_m": self.diagonal_m,
            "rotor_inertia_kgm2": self.rotor_inertia_kgm2,
            "thrust_coeff": self.thrust_coeff,
            "torque_coeff": self.torque_coeff,
            "max_rpm": self.max_rpm,
            "crossover_rads": self.crossover_rads,
        }
        for key, value in positive.items():
            if not (math.isfinite(value) and value > 0.0):
                raise ConfigError(f"platform `{self.name}`: {key} must be > 0, got {value}")
        if any(not (j > 0.0) for j in self.inertia_kgm2):
            raise ConfigError(f"platform `{self.name}`: inertia_kgm2 must be positive")
        if not 0.0 <= self.idle_rpm < self.max_rpm:
            raise ConfigError(f"platform `{self.name}`: need 0 <= idle_rpm < max_rpm")
        if self.motor_poles < 2 or self.motor_poles % 2:
            raise ConfigError(f"platform `{self.name}`: motor_poles must be even and >= 2")
        for key, rng in (
            ("motor_tau_s", self.motor_tau_s),
            ("motor_delay_s", self.motor_delay_s),
            ("esc_jitter_us", self.esc_jitter_us),
            ("turbulence_torque", self.turbulence_torque),
        ):
            if not 0.0 <= rng[0] <= rng[1]:
                raise ConfigError(
                    f"platform `{self.name}`: {key} must be (low, high), 0<=low<=high"
                )
        if self.motor_tau_s[0] <= 0.0:
            raise ConfigError(f"platform `{self.name}`: motor_tau_s must be > 0")
        if self.thrust_to_weight <= 1.2:
            raise ConfigError(
                f"platform `{self.name}`: thrust-to-weight {self.thrust_to_weight:.2f} too low"
            )

    @property
    def arm_xy_m(self) -> float:
        """|x| = |y| of each motor in the body frame [m] (Quad-X, 45 degree arms)."""
        return 0.5 * self.diagonal_m / math.sqrt(2.0)

    @property
    def max_rads(self) -> float:
        """Rotor speed at full command [rad/s]."""
        return self.max_rpm / _RPM_PER_RADS

    @property
    def idle_rads(self) -> float:
        """Rotor speed at zero command [rad/s]."""
        return self.idle_rpm / _RPM_PER_RADS

    @property
    def hover_rads(self) -> float:
        """Rotor speed in hover [rad/s]."""
        return math.sqrt(self.mass_kg * 9.80665 / (4.0 * self.thrust_coeff))

    @property
    def hover_command(self) -> float:
        """Motor command (0..1) that holds hover."""
        return (self.hover_rads - self.idle_rads) / (self.max_rads - self.idle_rads)

    @property
    def thrust_to_weight(self) -> float:
        """Maximum total thrust over weight."""
        return 4.0 * self.thrust_coeff * self.max_rads**2 / (self.mass_kg * 9.80665)

    @property
    def roll_authority(self) -> float:
        """Roll angular acceleration per unit of mixer roll command at hover [rad/s^2]."""
        span = self.max_rads - self.idle_rads
        return (
            8.0 * self.thrust_coeff * self.hover_rads * self.arm_xy_m * span / self.inertia_kgm2[0]
        )

    @property
    def yaw_authority(self) -> float:
        """Steady yaw angular acceleration per unit of mixer yaw command at hover [rad/s^2]."""
        span = self.max_rads - self.idle_rads
        return 8.0 * self.torque_coeff * self.hover_rads * span / self.inertia_kgm2[2]


#: Built-in vehicles, by name.
PLATFORMS: dict[str, Platform] = {
    # CineGo-like: 265 g, 155 mm, 76 mm props, Emax Eco 1407 3300 kV on 4S, Betaflight.
    "cinego": Platform(
        name="cinego",
        mass_kg=0.265,
        diagonal_m=0.155,
        prop_diameter_m=0.076,
        inertia_kgm2=(3.0e-4, 3.0e-4, 5.5e-4),
        rotor_inertia_kgm2=1.2e-6,
        thrust_coeff=3.2e-7,
        torque_coeff=0.006 * 3.2e-7,
        max_rpm=36000.0,
        idle_rpm=3000.0,
        yaw_damping=2.5e-4,
        tilt_damping=2.0e-4,
        linear_drag=0.05,
        motor_poles=14,
        esc_jitter_us=(2.0, 4.0),
        turbulence_torque=(0.001, 0.004),
        gyro_noise_rads=0.02,
        crossover_rads=18.0,
        level_gain=13.0,
    ),
    # DataCan75-like tiny whoop: 56 g, 75 mm, 35 mm props, TC0803 15000 kV on 2S, Betaflight.
    "datacan75": Platform(
        name="datacan75",
        mass_kg=0.056,
        diagonal_m=0.075,
        prop_diameter_m=0.035,
        inertia_kgm2=(2.0e-5, 2.0e-5, 3.6e-5),
        rotor_inertia_kgm2=3.0e-8,
        thrust_coeff=1.22e-8,
        torque_coeff=0.005 * 1.22e-8,
        max_rpm=70000.0,
        idle_rpm=6500.0,
        yaw_damping=1.2e-5,
        tilt_damping=1.0e-5,
        linear_drag=0.02,
        motor_poles=12,
        esc_jitter_us=(0.7, 1.4),
        turbulence_torque=(0.001, 0.004),
        gyro_noise_rads=0.02,
        crossover_rads=15.0,
        level_gain=9.0,
    ),
}


def get_platform(platform: str | Platform) -> Platform:
    """The built-in platform of that name, or ``platform`` itself if it is a Platform."""
    if isinstance(platform, Platform):
        return platform
    try:
        return PLATFORMS[platform]
    except KeyError:
        raise ConfigError(
            f"unknown platform `{platform}`; known: {', '.join(sorted(PLATFORMS))}"
        ) from None
