"""The profile and the simulated flights the daemon tests stream.

The profile is calibrated on simulated nominal flights with the u_p/u_q stack (u_r's AC1 does
not rise on the simulator). The LOC flights move their manoeuvre to 8 s (``LATE_MANOEUVRE``),
so that faults can be placed before it; chained flights are separated by a silence of
``SEPARATOR_S`` so the monitor's windows restart between them (chained without it, the jump
between two flights is itself an alarm).
"""

from __future__ import annotations

import numpy as np

import cbefore
from cbefore.sim import Flight, simulate

__all__ = [
    "LATE_MANOEUVRE",
    "LAYOUT",
    "MANOEUVRE_S",
    "NOMINAL_SEED",
    "SEPARATOR_S",
    "calibrated_profile",
    "chain_starts",
    "loc_flight",
    "nominal_flight",
]

LAYOUT = "betaflight-quadx"
LATE_MANOEUVRE = {"manoeuvre_start_s": 8.0}
MANOEUVRE_S = float(LATE_MANOEUVRE["manoeuvre_start_s"])
SEPARATOR_S = 0.3
NOMINAL_SEED = 0  # no forecast on the clean stream with the u_p/u_q profile


def calibrated_profile(rate_hz: float = 500.0) -> cbefore.Profile:
    """The {u_p, u_q} CineGo profile calibrated on four simulated nominal flights (seeds
    100-103), at ``rate_hz``."""
    flights = [simulate("nominal", "cinego", s, rate_hz=rate_hz) for s in range(100, 104)]
    probe = cbefore.Profile.from_preset(
        "cinego",
        layout=LAYOUT,
        nominal={"u_p": [0.0, 0.5], "u_q": [0.0, 0.5]},
        signals=["u_p", "u_q"],
        rate_hz=rate_hz,
    )
    _, ma, ac = probe.ews_specs[0]
    e = np.concatenate(
        [
            np.asarray(cbefore.ews(f.rpm, layout=LAYOUT, detrend_window=ma, ac1_window=ac))[
                (f.t_s > 1.5) & (f.rpm.mean(axis=1) > 3000)
            ]
            for f in flights
        ]
    )
    nominal = {sig: e[:, k][np.isfinite(e[:, k])] for k, sig in enumerate(("u_p", "u_q"))}
    return cbefore.Profile.from_preset(
        "cinego",
        layout=LAYOUT,
        nominal=nominal,
        signals=["u_p", "u_q"],
        settle_time_s=1.0,
        rate_hz=rate_hz,
    )


def nominal_flight(seed: int = NOMINAL_SEED, rate_hz: float = 500.0) -> Flight:
    """A simulated nominal CineGo flight."""
    return simulate("nominal", "cinego", seed, rate_hz=rate_hz)


def loc_flight(rate_hz: float = 500.0) -> Flight:
    """The yaw-LOC flight (seed 0) with its manoeuvre at 8 s."""
    return simulate("yaw-loc", "cinego", 0, rate_hz=rate_hz, overrides=LATE_MANOEUVRE)


def chain_starts(flights: list[Flight]) -> list[float]:
    """Flight-clock start of each flight as the fake autopilot chains them."""
    out, base = [], 0.0
    for f in flights:
        out.append(base)
        base += float(f.t_s[-1]) + 1.0 / float(f.rate_hz)
    return out
