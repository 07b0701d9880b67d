"""The real daemon in the tests: ``python -m cbefore monitor`` as a subprocess, and its output.

:class:`Daemon` starts it with an event log and a stderr file in the test's temp dir;
:func:`read_event_log` reads that log strictly (no line lost, state chain intact);
:func:`wait_for`, :func:`play_out` and :func:`assert_warned_before_loc` are the waits and the
warning check the end-to-end tests share.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from .fake_autopilot import FakeAutopilot

__all__ = ["Daemon", "assert_warned_before_loc", "play_out", "read_event_log", "wait_for"]


class Daemon:
    """``python -m cbefore monitor --connect CONNECT --events ... ARGS`` as a subprocess."""

    def __init__(self, tmp: Path, connect: str, *args: str) -> None:
        self.events_path = tmp / f"events_{time.monotonic_ns()}.jsonl"
        self.err_path = tmp / f"stderr_{time.monotonic_ns()}.txt"
        self._err = self.err_path.open("wb")
        env = dict(os.environ, PYTHONUNBUFFERED="1")  # MAVLINK20: the daemon sets it
        cmd = [sys.executable, "-m", "cbefore", "monitor", "--connect", connect]
        cmd += ["--events", str(self.events_path), *args]
        self.proc = subprocess.Popen(
            cmd, stdout=subprocess.DEVNULL, stderr=self._err, stdin=subprocess.DEVNULL, env=env
        )

    def stop(self, sig: int = signal.SIGTERM, timeout: float = 10.0) -> int:
        """Sends ``sig`` (killing it after ``timeout`` s) and returns the exit code."""
        if self.proc.poll() is None:
            self.proc.send_signal(sig)
        try:
            code = self.proc.wait(timeout)
        finally:
            if self.proc.poll() is None:
                self.proc.kill()
                self.proc.wait()
            self._err.close()
        return code

    def stderr(self) -> str:
        return self.err_path.read_text(errors="replace")

    def wait_ready(self, timeout: float = 30.0) -> None:
        """Waits until the daemon has opened its link (its signal handlers are in place by
        then): a test that only lets time pass must not spend it on the daemon's start-up."""
        wait_for(lambda: "connected: " in self.stderr(), timeout, "the daemon to connect")

    def events(self) -> list[dict[str, Any]]:
        """The event log's complete lines so far."""
        if not self.events_path.exists():
            return []
        lines = self.events_path.read_text().splitlines()
        return [json.loads(line) for line in lines if line.endswith("}")]

    def states(self) -> list[dict[str, Any]]:
        return [e for e in self.events() if e["event"] == "state"]


def read_event_log(d: Daemon) -> list[dict[str, Any]]:
    """The event log of a daemon stopped with SIGTERM, checked: it ends in a newline, every
    line is strict JSON, ``start`` first and ``summary`` last, every state line's ``prev`` is
    the state before it, and there are as many state lines as the daemon counted changes."""
    raw = d.events_path.read_text(encoding="utf-8")
    assert raw.endswith("\n"), "the event log ends in a partial line"
    lines = raw.split("\n")[:-1]
    events = [json.loads(line) for line in lines]  # every line is strict JSON
    assert events[0]["event"] == "start" and events[-1]["event"] == "summary"
    assert events[-1]["signal"] == signal.SIGTERM
    states = [e for e in events if e["event"] == "state"]
    prev = "waiting"
    for e in states:
        assert e["prev"] == prev, ("state chain broken", e)
        prev = e["state"]
    assert events[-1]["state"] == prev
    assert events[-1]["counters"]["state_changes"] == len(states), "state lines lost"
    return events


def wait_for(cond: Callable[[], Any], timeout: float, what: str) -> Any:
    """Polls ``cond`` every 20 ms until it is true (returned) or ``timeout`` s passed."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        v = cond()
        if v:
            return v
        time.sleep(0.02)
    raise AssertionError(f"timed out after {timeout} s waiting for {what}")


def play_out(fake: FakeAutopilot, timeout: float, linger: float = 0.3) -> None:
    """Waits for the fake autopilot's stream to end, lets the daemon answer, stops the fake."""
    try:
        wait_for(fake.finished_stream.is_set, timeout, "the stream to finish")
        time.sleep(linger)
    finally:
        fake.stop()


def assert_warned_before_loc(fake: FakeAutopilot, flight: Any, marker: str = "LOC") -> None:
    """The autopilot heard a WARNING STATUSTEXT containing ``marker`` before the flight's LOC."""
    texts = fake.statustexts()
    warn = [(ft, text) for ft, sev, text in texts if sev == 4 and marker in text]
    assert warn and warn[0][0] is not None and warn[0][0] < flight.loc_time_s, (warn, texts)
