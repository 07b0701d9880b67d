"""The shared flight logs (../shared/data) for the reader tests, each read once per process."""

from __future__ import annotations

import functools
from pathlib import Path

import pytest

from cbefore.sources import RotorSpeedLog, read_log

DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"
REAL = DATA / "real"
INDIFLIGHT = REAL / "indiflight"
SITL = DATA / "sitl"
HERE = Path(__file__).resolve().parent / "data"
#: The small DataFlash log made by tests/data/make_sitl_dataflash.py (ESC at 50 Hz).
SITL_BIN_50HZ = HERE / "ardupilot-copter-sitl-x-hover-esc50hz.bin"
SHARED_BIN = SITL / "ardupilot-copter-4.7dev-sitl-ff8-crash-dataflash.bin"
ACRO_2KHZ = REAL / "betaflight-4.5.1-acro-2khz-sample-short.bfl"
SEVEN_INCH_252HZ = REAL / "betaflight-4.5.3-7inch-252hz-btfl_005.bbl"
INDIFLIGHT_LOGS = sorted(INDIFLIGHT.glob("*.bfl")) if INDIFLIGHT.is_dir() else []

#: Tolerance of estimated against logged attitude in nominal flight, degrees: median and 95th
#: percentile of |error| (measured values: docs/readers.md "Estimated attitude").
MEDIAN_TOL_DEG = 2.0
P95_TOL_DEG = 8.0


def need(p: Path) -> Path:
    """``p``, or skip the test when the shared data is not next to the repository."""
    if not p.is_file():
        pytest.skip(f"shared test data {p} not present (expected next to the repository)")
    return p


@functools.cache
def read_shared(path: Path) -> tuple[RotorSpeedLog, ...]:
    """``read_log(path)``, cached: several tests look at the same large files."""
    return tuple(read_log(need(path)))
