"""Built-in profiles and profile files.

A monitor needs a nominal reference distribution of each early-warning signal. The proper one
comes from nominal flights of the same vehicle (``cbefore calibrate``). When none exists yet,
:func:`builtin_profile` gives an *assumed nominal* reference, a normal distribution per signal
matched to the AC1 statistics of real Betaflight flights (median and 95th percentile, see
docs/algorithm.md "Assumed nominal reference"), together with the paper's assumed LOC
distribution U[0.9, 1.0]. It is a starting point, weaker than a calibrated profile.
"""

from __future__ import annotations

import argparse
import math
import os
from pathlib import Path

from cbefore._core import ASSUMED_LOC_RANGE, BUILTIN_LAYOUTS, MAX_PROFILE_BYTES, Profile, Reference
from cbefore.errors import ConfigError, ProfileError

__all__ = [
    "ASSUMED_NOMINAL",
    "builtin_profile",
    "load_profile",
    "profile_from_args",
    "profile_from_cli",
    "save_profile",
]

#: (median, p95) of AC1 per signal measured on real Betaflight 4.5.1 flights
#: (../shared/docs/real-log-statistics.md), by detrend window class.
_REAL_AC1_STATS: dict[str, dict[str, tuple[float, float]]] = {
    # detrend MA 25 (cinego): mean of the three real flights
    "ma25": {"u_p": (0.45, 0.92), "u_q": (0.42, 0.91), "u_r": (0.27, 0.86)},
    # detrend MA 10 (datacan75) and 8 (damselfly): mean of the two measured flights
    "ma10": {"u_p": (0.17, 0.79), "u_q": (0.18, 0.79), "u_r": (0.08, 0.58)},
}

_Z95 = 1.6448536269514722


def _assumed(stats: dict[str, tuple[float, float]]) -> dict[str, tuple[float, float]]:
    return {k: (med, (p95 - med) / _Z95) for k, (med, p95) in stats.items()}


#: Assumed nominal normal (mu, sigma) per preset and signal.
ASSUMED_NOMINAL: dict[str, dict[str, tuple[float, float]]] = {
    "cinego": _assumed(_REAL_AC1_STATS["ma25"]),
    "datacan75": _assumed(_REAL_AC1_STATS["ma10"]),
    "damselfly": _assumed(_REAL_AC1_STATS["ma10"]),
}


def builtin_profile(
    preset: str,
    *,
    layout: str,
    rate_hz: float | None = None,
    idle_speed: float | None = None,
    settle_time_s: float | None = None,
) -> Profile:
    """The paper's preset with assumed nominal and assumed LOC references.

    ``layout`` must be named (ESC numbering differs between autopilots); ``rate_hz`` rescales
    the windows to another telemetry rate keeping their durations.
    """
    if preset not in ASSUMED_NOMINAL:
        raise ProfileError(f"unknown preset `{preset}`; known: {', '.join(ASSUMED_NOMINAL)}")
    nominal = {
        sig: Reference.normal(mu, sigma) for sig, (mu, sigma) in ASSUMED_NOMINAL[preset].items()
    }
    return Profile.from_preset(
        preset,
        layout=layout,
        nominal=nominal,
        rate_hz=rate_hz,
        idle_speed=idle_speed,
        settle_time_s=settle_time_s,
        name=f"{preset} (assumed nominal, assumed LOC)",
        provenance=(
            "built-in: nominal N(mu, sigma) per signal matched to real Betaflight AC1 "
            f"median/p95; LOC U[{ASSUMED_LOC_RANGE[0]}, {ASSUMED_LOC_RANGE[1]}] "
            "(paper's assumed distribution)"
        ),
    )


#: Largest profile file read, bytes: the core's limit on the text.
MAX_PROFILE_FILE_BYTES = MAX_PROFILE_BYTES


def load_profile(path: str | os.PathLike[str]) -> Profile:
    """Reads and validates a JSON profile file (size-limited, strict schema)."""
    p = Path(path)
    try:
        size = p.stat().st_size
    except OSError as e:
        raise ProfileError(f"{p}: cannot read profile: {e.strerror}") from e
    if size > MAX_PROFILE_FILE_BYTES:
        raise ProfileError(f"{p}: profile is {size} bytes, more than {MAX_PROFILE_FILE_BYTES}")
    try:
        text = p.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as e:
        raise ProfileError(f"{p}: cannot read profile: {e}") from e
    try:
        return Profile.from_json(text)
    except ProfileError as e:
        raise ProfileError(f"{p}: {e}") from e
    except Exception as e:  # a ConfigError from a field inside the profile
        raise ProfileError(f"{p}: {e}") from e


def save_profile(profile: Profile, path: str | os.PathLike[str]) -> None:
    """Writes ``profile`` as JSON (atomically: temp file + rename)."""
    p = Path(path)
    tmp = p.with_name(p.name + ".tmp")
    tmp.write_text(profile.to_json() + "\n", encoding="utf-8")
    os.replace(tmp, p)


def profile_from_cli(
    *,
    profile: str | None,
    preset: str | None,
    layout: str | None,
    rate: str | float | None,
    idle_rpm: float | None,
) -> Profile:
    """The profile the CLI options name (shared by ``replay`` and ``monitor``).

    ``--profile FILE`` loads a profile (``--rate``/``--idle-rpm`` do not apply; ``--layout``
    must match it); ``--preset NAME`` needs ``--layout`` and builds :func:`builtin_profile`,
    rescaled to ``--rate`` Hz when given (``None`` or ``"auto"``: the preset's 500 Hz).
    """
    rate_given = rate is not None and rate != "auto"
    if profile:
        if rate_given or idle_rpm is not None:
            raise ConfigError("--rate and --idle-rpm apply to --preset, not to --profile")
        prof = load_profile(profile)
        if layout and layout != prof.layout.name:
            raise ConfigError(
                f"--layout {layout} differs from the profile's layout {prof.layout.name}"
            )
        return prof
    if not preset:
        raise ConfigError("give --preset NAME or --profile FILE")
    if not layout:
        raise ConfigError(
            "--layout is required with --preset (ESC numbering differs between autopilots); "
            f"built-in: {', '.join(BUILTIN_LAYOUTS)}"
        )
    rate_hz: float | None = None
    if rate_given:
        try:
            rate_hz = float(rate)  # type: ignore[arg-type]
        except ValueError as e:
            raise ConfigError(f"--rate must be a number of Hz or 'auto', got {rate!r}") from e
        if not math.isfinite(rate_hz) or rate_hz <= 0:
            raise ConfigError(f"--rate must be positive, got {rate!r}")
    return builtin_profile(preset, layout=layout, rate_hz=rate_hz, idle_speed=idle_rpm)


def profile_from_args(args: argparse.Namespace) -> Profile:
    """:func:`profile_from_cli` from parsed ``--profile/--preset/--layout/--rate/--idle-rpm``."""
    return profile_from_cli(
        profile=args.profile,
        preset=args.preset,
        layout=args.layout,
        rate=args.rate,
        idle_rpm=args.idle_rpm,
    )
