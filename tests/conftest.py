"""Fixtures shared by the daemon test modules."""

from __future__ import annotations

import signal
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

from test_daemon import Daemon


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
