"""Fixtures shared by the daemon test modules."""

from __future__ import annotations

import signal
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

import cbefore
from cbefore.profiles import save_profile
from cbefore.sim import Flight, simulate
from support.flights import calibrated_profile
from support.harness import Daemon


@pytest.fixture(scope="session")
def loc_flight() -> Flight:
    """The yaw-LOC flight (seed 0) the daemon tests stream (manoeuvre at its default time)."""
    return simulate("yaw-loc", "cinego", 0)


@pytest.fixture(scope="session")
def profile() -> cbefore.Profile:
    """The {u_p, u_q} CineGo profile calibrated on four simulated nominal flights."""
    return calibrated_profile()


@pytest.fixture(scope="session")
def profile_file(profile: cbefore.Profile, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """:func:`profile` saved as JSON (the daemon's ``--profile``)."""
    p = tmp_path_factory.mktemp("profile") / "cinego_upq.json"
    save_profile(profile, p)
    return p


@pytest.fixture(scope="session")
def profile_200() -> cbefore.Profile:
    """The same calibration at 200 Hz (ArduPilot's ESC telemetry rate)."""
    return calibrated_profile(rate_hz=200.0)


@pytest.fixture(scope="session")
def profile_file_200(
    profile_200: cbefore.Profile, tmp_path_factory: pytest.TempPathFactory
) -> Path:
    """:func:`profile_200` saved as JSON."""
    p = tmp_path_factory.mktemp("profile") / "cinego_upq_200.json"
    save_profile(profile_200, p)
    return p


@pytest.fixture
def daemons(tmp_path: Path) -> Iterator[Callable[..., Daemon]]:
    """Starts real ``cbefore monitor`` subprocesses; kills any still running at teardown."""
    started: list[Daemon] = []

    def start(connect: str, *args: str) -> Daemon:
        d = Daemon(tmp_path, connect, *args)
        started.append(d)
        return d

    yield start
    for d in started:
        if d.proc.poll() is None:
            d.stop(signal.SIGKILL)
