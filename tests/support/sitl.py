"""A real autopilot for the tests: ArduCopter SITL or PX4 SITL (SIH) started in a fresh folder,
and a pymavlink ground station to fly it.

* :func:`ardupilot` starts ``../shared/sitl/arducopter --model quad`` (ArduPilot's PLUS quad,
  FRAME_TYPE 0) on its own ``-I`` instance with ``--speedup``; its MAVLink TCP ports are
  ``5760 + 10 I`` (serial0, the ground station here), ``5762 + 10 I`` (serial1, free for the
  daemon) and ``5763 + 10 I``.
* :func:`px4` starts ``../shared/px4-sitl/run.sh``: fixed UDP ports, the ground station listens
  on 14550, the onboard link (the daemon) on 14540.

Both are context managers that yield a :class:`Sitl` (the process, its folder, its ports and a
connected :class:`Gcs`) and always kill the autopilot's process group on exit, also when the
test fails. An instance is held under a file lock for the whole test, so parallel test runs
(pytest-xdist, two checkouts) never share ports. Absent binaries skip the test with the reason.

Timing: under ``--speedup`` the wall clock says nothing about flight time, so every wait here
that is about the flight (hover N s, watch N s after a gain change) runs on the sender's clock,
``ATTITUDE.time_boot_ms`` (:attr:`Gcs.tb`); wall-clock timeouts only bound a hung run.

The flight logic follows ``../shared/sitl/fly.py`` (measured recipes there).
"""

from __future__ import annotations

import contextlib
import fcntl
import math
import os
import shutil
import signal
import subprocess
import tempfile
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest

from cbefore.sources._dialect import DIALECT_NAME, load_dialect

__all__ = [
    "ARDUPILOT_RECIPES",
    "PX4_RECIPES",
    "Flight",
    "Gcs",
    "Sitl",
    "SitlError",
    "ardupilot",
    "ardupilot_binary",
    "ardupilot_profile",
    "finish_flight",
    "fly_ardupilot",
    "fly_px4",
    "px4",
    "px4_run_script",
]

_SHARED = Path(__file__).resolve().parents[2] / ".." / "shared"
#: ArduCopter SITL binary and its default copter parameters (override: CBEFORE_SITL_DIR).
SITL_DIR = Path(os.environ.get("CBEFORE_SITL_DIR", _SHARED / "sitl")).resolve()
#: PX4 SITL folder with run.sh (override: CBEFORE_PX4_SITL_DIR).
PX4_DIR = Path(os.environ.get("CBEFORE_PX4_SITL_DIR", _SHARED / "px4-sitl")).resolve()
#: ArduCopter -I instances the tests may use (this checkout's share of the machine).
INSTANCES = tuple(int(i) for i in os.environ.get("CBEFORE_SITL_INSTANCES", "1,2,3,4").split(","))
LOCK_DIR = Path(tempfile.gettempdir()) / "cbefore-sitl-locks"

#: In-flight gain changes of ``fly.py`` (ArduCopter parameter, value); outcomes in the SITL README.
ARDUPILOT_RECIPES: dict[str, list[tuple[str, float]]] = {
    "none": [],
    "p2filt": [
        ("ATC_RAT_RLL_P", 2.0),
        ("ATC_RAT_PIT_P", 2.0),
        ("ATC_RAT_RLL_FLTE", 1.0),
        ("ATC_RAT_PIT_FLTE", 1.0),
        ("INS_GYRO_FILTER", 5.0),
    ],
    "ffhigh": [("ATC_RAT_RLL_FF", 8.0), ("ATC_RAT_PIT_FF", 8.0)],
    "p1filt": [("ATC_RAT_RLL_P", 1.0), ("ATC_RAT_PIT_P", 1.0), ("INS_GYRO_FILTER", 5.0)],
}
#: PX4 rate-controller changes (PX4 SITL README: P -0.3 flips and crashes, P 8 oscillates).
PX4_RECIPES: dict[str, list[tuple[str, float]]] = {
    "none": [],
    "roll_p_negative": [("MC_ROLLRATE_P", -0.3)],
    "roll_p_8": [("MC_ROLLRATE_P", 8.0)],
}

# ArduCopter custom modes (Copter's mode numbers).
COPTER_GUIDED = 4
COPTER_LAND = 9


class SitlError(AssertionError):
    """The autopilot did not do what the ground station asked (a test failure, with why)."""


def ardupilot_binary() -> Path:
    return SITL_DIR / "arducopter"


def px4_run_script() -> Path:
    return PX4_DIR / "run.sh"


def _require(path: Path, what: str) -> None:
    if not (path.is_file() and os.access(path, os.X_OK)):
        pytest.skip(f"{what} not available: {path} is missing or not executable")


@contextlib.contextmanager
def _locked(names: list[str], timeout: float = 600.0) -> Iterator[str]:
    """Holds an exclusive file lock on the first free name of ``names`` (waits for one)."""
    LOCK_DIR.mkdir(parents=True, exist_ok=True)
    end = time.monotonic() + timeout
    while True:
        for name in names:
            fd = os.open(LOCK_DIR / f"{name}.lock", os.O_CREAT | os.O_RDWR, 0o666)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                os.close(fd)
                continue
            try:
                yield name
            finally:
                fcntl.flock(fd, fcntl.LOCK_UN)
                os.close(fd)
            return
        if time.monotonic() > end:
            raise SitlError(f"no free SITL instance among {names} after {timeout} s")
        time.sleep(0.5)


def _kill_group(proc: subprocess.Popen[bytes], extra_pid: int | None = None) -> None:
    """SIGTERM, then SIGKILL, to the process group ``proc`` leads (it was started with
    ``start_new_session``, so the group id is its pid) and to ``extra_pid`` (PX4, which
    ``run.sh`` starts in that group and leaves running)."""
    for sig, wait in ((signal.SIGTERM, 3.0), (signal.SIGKILL, 5.0)):
        with contextlib.suppress(ProcessLookupError, PermissionError):
            os.killpg(proc.pid, sig)
        if extra_pid is not None:
            with contextlib.suppress(ProcessLookupError):
                os.kill(extra_pid, sig)
        try:
            proc.wait(wait)
        except subprocess.TimeoutExpired:
            continue
        deadline = time.monotonic() + wait
        while extra_pid is not None and _alive(extra_pid) and time.monotonic() < deadline:
            time.sleep(0.05)
        if extra_pid is None or not _alive(extra_pid):
            return


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return True


@dataclass
class Attitude:
    tb: float  # sender clock, s (time_boot_ms / 1000)
    roll_deg: float
    pitch_deg: float


@dataclass
class Gcs:
    """A pymavlink ground station (system 255, component 190) with the vehicle's state from
    what it hears: sender clock, armed, mode, altitude, ATTITUDE history, STATUSTEXT, params."""

    conn: Any
    target_system: int = 1
    target_component: int = 1
    tb: float | None = None
    armed: bool = False
    mode: int | None = None
    alt: float | None = None
    attitude: list[Attitude] = field(default_factory=list)
    texts: list[tuple[float | None, int, str]] = field(default_factory=list)
    params: dict[str, float] = field(default_factory=dict)
    acks: list[tuple[int, int]] = field(default_factory=list)
    esc_rpm: list[tuple[float | None, tuple[float, ...]]] = field(default_factory=list)
    #: STATUSTEXT of other components of the vehicle's system, stamped with the sender clock
    #: of the last ATTITUDE heard before it (a late stamp: lead times from it are lower bounds)
    forwarded_texts: list[tuple[float | None, int, str]] = field(default_factory=list)
    #: (sender time, custom_mode) at every change of the autopilot's HEARTBEAT mode
    modes: list[tuple[float | None, int]] = field(default_factory=list)
    on_message: Callable[[Any], None] | None = None
    _hb_sent: float = 0.0

    # --- receiving -------------------------------------------------------------------------
    def _handle(self, msg: Any) -> None:
        t = msg.get_type()
        if t == "BAD_DATA" or msg.get_srcSystem() != self.target_system:
            return
        if msg.get_srcComponent() != self.target_component:
            if t == "STATUSTEXT":  # e.g. the daemon's (component 191), forwarded by ArduPilot
                self.forwarded_texts.append((self.tb, int(msg.severity), str(msg.text)))
            if self.on_message is not None:
                self.on_message(msg)
            return
        if t == "ATTITUDE":
            self.tb = msg.time_boot_ms / 1000.0
            self.attitude.append(Attitude(self.tb, math.degrees(msg.roll), math.degrees(msg.pitch)))
        elif t == "HEARTBEAT":
            self.armed = bool(msg.base_mode & 128)  # MAV_MODE_FLAG_SAFETY_ARMED
            if int(msg.custom_mode) != self.mode:
                self.modes.append((self.tb, int(msg.custom_mode)))
            self.mode = int(msg.custom_mode)
        elif t == "GLOBAL_POSITION_INT":
            self.alt = msg.relative_alt / 1000.0
        elif t == "STATUSTEXT":
            self.texts.append((self.tb, int(msg.severity), str(msg.text)))
        elif t == "PARAM_VALUE":
            self.params[str(msg.param_id)] = float(msg.param_value)
        elif t == "COMMAND_ACK":
            self.acks.append((int(msg.command), int(msg.result)))
        elif t == "ESC_TELEMETRY_1_TO_4":
            self.esc_rpm.append((self.tb, tuple(float(r) for r in msg.rpm)))
        elif t == "ESC_STATUS":
            self.esc_rpm.append((msg.time_usec / 1e6, tuple(float(r) for r in msg.rpm)))
        if self.on_message is not None:
            self.on_message(msg)

    def pump(self, wall_s: float, until: Callable[[], bool] | None = None) -> bool:
        """Reads messages for up to ``wall_s`` wall seconds (heartbeat at 1 Hz); True as soon
        as ``until()`` holds."""
        end = time.monotonic() + wall_s
        while True:
            now = time.monotonic()
            if now - self._hb_sent >= 1.0:
                self.conn.mav.heartbeat_send(6, 8, 0, 0, 0)  # MAV_TYPE_GCS, AUTOPILOT_INVALID
                self._hb_sent = now
            msg = self.conn.recv_match(blocking=True, timeout=0.02)
            while msg is not None:
                self._handle(msg)
                msg = self.conn.recv_match(blocking=False)
            if until is not None and until():
                return True
            if now >= end:
                return False

    def wait(self, cond: Callable[[], bool], wall_s: float, what: str) -> None:
        if not self.pump(wall_s, cond):
            raise SitlError(f"timed out after {wall_s} s (wall) waiting for {what}")

    def fly_for(self, sender_s: float, until: Callable[[], bool] | None = None) -> bool:
        """Pumps for ``sender_s`` seconds of the autopilot's clock (not the wall's); True early
        when ``until()`` holds. Wall bound: 10 s + 4x the span (a stalled autopilot fails)."""
        self.wait(lambda: self.tb is not None, 30.0, "ATTITUDE (the sender clock)")
        assert self.tb is not None
        end = self.tb + sender_s

        def done() -> bool:
            return (until is not None and until()) or (self.tb is not None and self.tb >= end)

        self.wait(done, 10.0 + 4.0 * sender_s, f"{sender_s} s of sender time")
        return until is not None and until()

    # --- sending ---------------------------------------------------------------------------
    def command(self, command: int, *params: float) -> None:
        p = [float(x) for x in params] + [0.0] * (7 - len(params))
        self.conn.mav.command_long_send(self.target_system, self.target_component, command, 0, *p)

    def command_ack(self, command: int, *params: float, wall_s: float = 5.0) -> int:
        """Sends COMMAND_LONG and returns the COMMAND_ACK result for it (retries 3 times)."""
        for _ in range(3):
            n = len(self.acks)
            self.command(command, *params)
            if self.pump(wall_s / 3, lambda n=n: any(c == command for c, _ in self.acks[n:])):
                return next(r for c, r in self.acks[n:] if c == command)
        raise SitlError(f"no COMMAND_ACK for command {command}")

    def set_message_interval(self, msgid: int, hz: float) -> None:
        result = self.command_ack(511, msgid, 1e6 / hz)  # MAV_CMD_SET_MESSAGE_INTERVAL
        if result != 0:
            raise SitlError(f"SET_MESSAGE_INTERVAL {msgid} at {hz} Hz refused ({result})")

    def set_param(self, name: str, value: float, tries: int = 5) -> float:
        """PARAM_SET, checked by its PARAM_VALUE echo; returns the echoed value."""
        for _ in range(tries):
            self.params.pop(name, None)
            self.conn.mav.param_set_send(
                self.target_system, self.target_component, name.encode(), float(value), 9
            )  # MAV_PARAM_TYPE_REAL32
            if self.pump(2.0, lambda: name in self.params):
                echoed = self.params[name]
                if not math.isclose(echoed, value, rel_tol=1e-5, abs_tol=1e-6):
                    raise SitlError(f"{name} set to {value} but the autopilot echoed {echoed}")
                return echoed
        raise SitlError(f"no PARAM_VALUE echo for {name}")

    def get_param(self, name: str) -> float:
        for _ in range(5):
            self.params.pop(name, None)
            self.conn.mav.param_request_read_send(
                self.target_system, self.target_component, name.encode(), -1
            )
            if self.pump(2.0, lambda: name in self.params):
                return self.params[name]
        raise SitlError(f"no PARAM_VALUE for {name}")

    def set_mode(self, custom_mode: int, wall_s: float = 20.0) -> None:
        """MAV_CMD_DO_SET_MODE with MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, until HEARTBEAT shows it."""
        end = time.monotonic() + wall_s
        while self.mode != custom_mode:
            self.command(176, 1, custom_mode)  # MAV_CMD_DO_SET_MODE
            self.pump(1.0, lambda: self.mode == custom_mode)
            if time.monotonic() > end:
                raise SitlError(f"mode {custom_mode} not reached (mode {self.mode})")

    def arm(self, wall_s: float = 120.0, before: Callable[[], None] | None = None) -> None:
        """MAV_CMD_COMPONENT_ARM_DISARM until HEARTBEAT says armed (retried while the EKF or
        GPS is not ready); ``before`` runs before every try (e.g. re-asserting the mode)."""
        end = time.monotonic() + wall_s
        while not self.armed:
            if before is not None:
                before()
            self.command(400, 1)  # MAV_CMD_COMPONENT_ARM_DISARM
            if self.pump(2.0, lambda: self.armed):
                return
            if time.monotonic() > end:
                texts = [t for _, _, t in self.texts[-8:]]
                raise SitlError(f"could not arm in {wall_s} s; last texts {texts}")

    def disarm(self, force: bool = True) -> None:
        self.command(400, 0, 21196 if force else 0)

    def goto_local(self, north: float, east: float, alt: float) -> None:
        """SET_POSITION_TARGET_LOCAL_NED position target (ArduCopter GUIDED)."""
        self.conn.mav.set_position_target_local_ned_send(
            0, self.target_system, self.target_component, 1, 0b110111111000,
            north, east, -alt, 0, 0, 0, 0, 0, 0, 0, 0,
        )  # fmt: skip

    def land(self) -> None:
        self.command(21)  # MAV_CMD_NAV_LAND

    def max_tilt_deg(self, since_tb: float = -math.inf) -> float:
        return max(
            (max(abs(a.roll_deg), abs(a.pitch_deg)) for a in self.attitude if a.tb >= since_tb),
            default=0.0,
        )

    def loc_time(self, since_tb: float = -math.inf) -> float | None:
        """Sender time of the first ATTITUDE with abs(roll) or abs(pitch) > 90 deg."""
        for a in self.attitude:
            if a.tb >= since_tb and max(abs(a.roll_deg), abs(a.pitch_deg)) > 90.0:
                return a.tb
        return None

    def close(self) -> None:
        with contextlib.suppress(Exception):
            self.conn.close()


def _connect(url: str, wall_s: float, proc: subprocess.Popen[bytes], log: Path) -> Gcs:
    load_dialect()  # cbefore's dialect: ardupilotmega + ESC_STATUS #291; MAVLink 2
    from pymavlink import mavutil

    end = time.monotonic() + wall_s
    while True:
        if proc.poll() is not None and not url.startswith("udp"):
            raise SitlError(f"autopilot exited ({proc.returncode}): {_tail(log)}")
        try:
            conn = mavutil.mavlink_connection(
                url, source_system=255, source_component=190, dialect=DIALECT_NAME,
                autoreconnect=False,
            )  # fmt: skip
            break
        except OSError:
            if time.monotonic() > end:
                raise SitlError(f"cannot connect to {url}: {_tail(log)}") from None
            time.sleep(0.2)
    gcs = Gcs(conn)
    gcs.wait(lambda: gcs.mode is not None, wall_s, f"HEARTBEAT on {url}")
    return gcs


def _tail(path: Path, n: int = 600) -> str:
    try:
        return path.read_text(errors="replace")[-n:]
    except OSError:
        return "(no output)"


@dataclass
class Sitl:
    """A running autopilot: its process, folder, the daemon's connect string, a ground station."""

    kind: str  # "ardupilot" or "px4"
    proc: subprocess.Popen[bytes]
    folder: Path
    daemon_url: str
    gcs: Gcs
    instance: int | None = None
    speedup: float = 1.0
    pid: int | None = None  # PX4: the px4 process run.sh started
    _restart: Callable[[], tuple[subprocess.Popen[bytes], Gcs]] | None = None

    def stop(self) -> None:
        """Closes the ground station and kills the autopilot's process group."""
        self.gcs.close()
        _kill_group(self.proc, self.pid)

    def restart(self) -> None:
        """Kills the autopilot and starts it again in the same folder and instance (an
        autopilot reboot as the daemon's link sees it); a new ground station connects."""
        if self._restart is None:
            raise NotImplementedError(f"restart of {self.kind}")
        self.stop()
        self.proc, self.gcs = self._restart()


def _fresh_folder(base: Path | None, name: str) -> Path:
    if base is None:
        return Path(tempfile.mkdtemp(prefix=f"cbefore-{name}-"))
    folder = base / name
    if folder.exists():
        shutil.rmtree(folder)
    folder.mkdir(parents=True)
    return folder


def _start_arducopter(
    run: Path, inst: int, speedup: float, wipe: bool, esc_hz: float, vib_mot_max: float
) -> tuple[subprocess.Popen[bytes], Gcs]:
    out = run / "arducopter.out"
    cmd = [
        str(ardupilot_binary()), "--model", "quad", "--speedup", f"{speedup:g}",
        "--defaults", str(SITL_DIR / "copter.parm"), f"-I{inst}", *(["-w"] if wipe else []),
    ]  # fmt: skip
    with out.open("ab") as fout:
        proc = subprocess.Popen(
            cmd, cwd=run, stdout=fout, stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL, start_new_session=True,
        )  # fmt: skip
    try:
        # serial0 first: SITL waits for it before it opens serial1 (the daemon's)
        gcs = _connect(f"tcp:127.0.0.1:{5760 + 10 * inst}", 60.0, proc, out)
        gcs.set_message_interval(30, esc_hz)  # ATTITUDE
        gcs.set_message_interval(11030, esc_hz)  # ESC_TELEMETRY_1_TO_4
        gcs.set_message_interval(33, 10)  # GLOBAL_POSITION_INT
        gcs.set_param("SIM_VIB_MOT_MAX", vib_mot_max)
        gcs.fly_for(0.1)  # the sender clock is running
    except BaseException:
        _kill_group(proc)
        raise
    return proc, gcs


@contextlib.contextmanager
def ardupilot(
    folder: Path | None = None,
    *,
    speedup: float = 4.0,
    vib_mot_max: float = 250.0,
    esc_hz: float = 200.0,
    instance: int | None = None,
) -> Iterator[Sitl]:
    """ArduCopter SITL (``--model quad``, the copter defaults) in ``folder``/ardupilot-I<n>,
    started fresh (``-w``), with ``SIM_VIB_MOT_MAX`` set (rotor speed in ESC telemetry; 0
    makes every rpm 0) and the ground station's ATTITUDE and ESC telemetry at ``esc_hz`` on
    serial0. The daemon's link is serial1 (:attr:`Sitl.daemon_url`)."""
    _require(ardupilot_binary(), "ArduCopter SITL")
    names = [f"ardupilot-I{i}" for i in ((instance,) if instance is not None else INSTANCES)]
    with _locked(names) as name:
        inst = int(name.rsplit("I", 1)[1])
        run = _fresh_folder(folder, name)
        proc, gcs = _start_arducopter(run, inst, speedup, True, esc_hz, vib_mot_max)
        url = f"tcp:127.0.0.1:{5762 + 10 * inst}"
        sitl = Sitl("ardupilot", proc, run, url, gcs, inst, speedup)
        sitl._restart = lambda: _start_arducopter(run, inst, speedup, False, esc_hz, vib_mot_max)
        try:
            yield sitl
        finally:
            sitl.stop()


def ardupilot_takeoff(gcs: Gcs, alt: float = 10.0, wall_s: float = 180.0) -> None:
    """GUIDED, arm (retried until the EKF has GPS), MAV_CMD_NAV_TAKEOFF to ``alt`` m, wait."""
    gcs.set_mode(COPTER_GUIDED)
    gcs.arm(wall_s, before=lambda: gcs.set_mode(COPTER_GUIDED))
    gcs.command(22, 0, 0, 0, 0, 0, 0, alt)  # MAV_CMD_NAV_TAKEOFF
    gcs.fly_for(60.0, lambda: gcs.alt is not None and gcs.alt > alt - 0.7)
    if gcs.alt is None or gcs.alt < alt - 0.7:
        raise SitlError(f"take-off to {alt} m reached only {gcs.alt} m")


def land(gcs: Gcs, sender_s: float = 60.0) -> None:
    """MAV_CMD_NAV_LAND and wait (sender time) until the autopilot disarms on the ground."""
    gcs.land()
    if not gcs.fly_for(sender_s, lambda: not gcs.armed):
        raise SitlError(f"still armed {sender_s} s after LAND (alt {gcs.alt})")


@contextlib.contextmanager
def px4(
    folder: Path | None = None, *, speed_factor: float = 1.0, esc_hz: float = 100.0
) -> Iterator[Sitl]:
    """PX4 SITL (SIH quadrotor) started by ``run.sh`` in a fresh folder; the ground station on
    UDP 14550, the daemon's onboard link ``udpin:127.0.0.1:14540`` (fixed ports: one at a time).
    ``speed_factor`` is PX4's ``PX4_SIM_SPEED_FACTOR``; the ground station gets ATTITUDE at
    50 Hz and ESC_STATUS at ``esc_hz``."""
    script = px4_run_script()
    _require(script, "PX4 SITL")
    with _locked(["px4"]):
        run = _fresh_folder(folder, "px4")
        script = _px4_with_module_links(script, run / "px4-sitl")
        env = dict(os.environ, PX4_SIM_SPEED_FACTOR=f"{speed_factor:g}")
        proc = subprocess.Popen(
            [str(script), str(run / "run")], stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL, start_new_session=True, env=env,
        )  # fmt: skip
        pid: int | None = None
        gcs: Gcs | None = None
        try:
            assert proc.stdout is not None
            first = proc.stdout.readline().decode().strip()
            pid = int(first) if first.isdigit() else None
            proc.wait(10)
            proc.stdout.close()
            if pid is None:
                raise SitlError(f"run.sh printed no PID: {first!r}")
            gcs = _connect("udpin:127.0.0.1:14550", 60.0, proc, run / "run" / "px4.out")
            gcs.set_message_interval(30, 50)  # ATTITUDE (the sender clock, LOC)
            gcs.set_message_interval(33, 10)  # GLOBAL_POSITION_INT (altitude)
            gcs.set_message_interval(291, esc_hz)  # ESC_STATUS
            gcs.fly_for(0.1)
            yield Sitl("px4", proc, run, "udpin:127.0.0.1:14540", gcs, None, speed_factor, pid)
        finally:
            if gcs is not None:
                gcs.close()
            _kill_group(proc, pid)
            if pid is not None and _alive(pid):
                with contextlib.suppress(ProcessLookupError):
                    os.kill(pid, signal.SIGKILL)


def _px4_with_module_links(script: Path, shadow: Path) -> Path:
    """``script`` itself when its ``bin/px4-*`` module links are usable, else a copy of the
    PX4 folder in ``shadow`` made of symlinks, with the module links restored.

    PX4's startup scripts call ``px4-param``, ``px4-commander``, ... which are symlinks to
    ``px4``. A copy that lost the symlinks holds 3-byte files containing ``px4`` (not
    executable), and PX4 then stops with "no autostart file found".
    """
    bin_dir = script.parent / "bin"
    probe = bin_dir / "px4-param"
    if probe.is_symlink() or os.access(probe, os.X_OK):
        return script
    (shadow / "bin").mkdir(parents=True)
    for entry in bin_dir.iterdir():
        link = shadow / "bin" / entry.name
        is_module_link = entry.name.startswith("px4-") and entry.stat().st_size < 64
        if is_module_link and entry.read_text().strip() == "px4":
            link.symlink_to("px4")
        else:
            link.symlink_to(entry)
    (shadow / "etc").symlink_to(script.parent / "etc")
    (shadow / "run.sh").symlink_to(script)
    return shadow / "run.sh"


def px4_takeoff(gcs: Gcs, alt: float = 2.0, wall_s: float = 120.0) -> None:
    """MAV_CMD_NAV_TAKEOFF (NaN parameters: PX4's defaults), arm, wait until ``alt`` m."""
    nan = math.nan
    end = time.monotonic() + wall_s
    while not gcs.armed:
        gcs.command(22, nan, 0, 0, nan, nan, nan, nan)
        gcs.command(400, 1)  # MAV_CMD_COMPONENT_ARM_DISARM
        gcs.pump(2.0, lambda: gcs.armed)
        if time.monotonic() > end:
            raise SitlError(f"PX4 did not arm; last texts {[t for *_, t in gcs.texts[-8:]]}")
    gcs.fly_for(30.0, lambda: gcs.alt is not None and gcs.alt > alt)
    if gcs.alt is None or gcs.alt < alt:
        raise SitlError(f"PX4 take-off reached only {gcs.alt} m")


@dataclass
class Flight:
    """What one SITL flight with the daemon left behind, for the tests to check: the ground
    station, the daemon's event log and stderr, sender-clock marks of the flight's phases, the
    run folder (with the autopilot's onboard logs)."""

    gcs: Gcs
    events: list[dict[str, Any]]
    stderr: str
    marks: dict[str, float] = field(default_factory=dict)
    folder: Path | None = None

    def states(self) -> list[dict[str, Any]]:
        return [e for e in self.events if e["event"] == "state"]

    def warnings_before(self, t: float) -> list[dict[str, Any]]:
        """The daemon's forecast and LOC states before sender time ``t``."""
        return [
            e
            for e in self.states()
            if e["state"] in ("forecast", "loc") and (e["t"] is None or e["t"] < t)
        ]

    def daemon_texts(self, max_severity: int = 4) -> list[tuple[float | None, int, str]]:
        """The daemon's STATUSTEXT as the ground station heard it (forwarded by the
        autopilot), of ``max_severity`` (MAV_SEVERITY, default WARNING) or worse."""
        return [x for x in self.gcs.forwarded_texts if x[1] <= max_severity and "cbefore" in x[2]]

    def logs(self, suffix: str) -> list[Path]:
        """The onboard logs of the flight (``.bin``, ``.ulg``), oldest first."""
        if self.folder is None:
            return []
        found = [p for p in self.folder.rglob("*") if p.suffix.lower() == suffix.lower()]
        return sorted((p for p in found if p.name != "eeprom.bin"), key=lambda p: p.stat().st_mtime)


def finish_flight(daemon: Any, s: Sitl, marks: dict[str, float]) -> Flight:
    """Stops ``daemon`` (a :class:`support.harness.Daemon`) with SIGTERM, checks it exited 0
    and its event log is intact, and records the flight."""
    from .harness import read_event_log

    code = daemon.stop(signal.SIGTERM)
    assert code == 0, daemon.stderr()[-2000:]
    return Flight(s.gcs, read_event_log(daemon), daemon.stderr(), marks, s.folder)


# --- the flights the tests and benches/sitl_live.py fly ----------------------------------------

#: Position steps (north, east) in m of :func:`fly_ardupilot`, 6 s each.
MOVES = [(20.0, 0.0), (20.0, 20.0), (0.0, 0.0)]
#: Steps that excite the copter after a gain change, 4 s each, until LOC.
EXCITE = [(15.0, 0.0), (0.0, 15.0), (0.0, 0.0), (-15.0, 0.0)]


def fly_ardupilot(
    gcs: Gcs, recipe: str, alt: float = 10.0, hover_s: float = 6.0
) -> dict[str, float]:
    """GUIDED take-off to ``alt``, hover, :data:`MOVES`; then for ``none`` a landing until
    disarmed, else the gain change of ``ARDUPILOT_RECIPES[recipe]`` and :data:`EXCITE` steps
    until LOC. Returns the sender-clock marks: start, airborne, moved, then landed or change
    (set just before the first PARAM_SET), and end."""
    marks = {"start": gcs.tb or 0.0}
    ardupilot_takeoff(gcs, alt)
    marks["airborne"] = gcs.tb or math.nan
    gcs.fly_for(hover_s)
    for n, e in MOVES:
        gcs.goto_local(n, e, alt)
        gcs.fly_for(6.0)
    marks["moved"] = gcs.tb or math.nan
    if recipe == "none":
        land(gcs)
        marks["landed"] = gcs.tb or math.nan
        gcs.fly_for(2.0)
    else:
        gcs.fly_for(3.0)
        marks["change"] = gcs.tb or math.nan
        for name, value in ARDUPILOT_RECIPES[recipe]:
            gcs.set_param(name, value)
        for step in [*EXCITE, None]:
            if gcs.fly_for(4.0, lambda: gcs.loc_time(marks["change"]) is not None) or not step:
                break
            gcs.goto_local(*step, alt)
        gcs.fly_for(1.0)
    marks["end"] = gcs.tb or math.nan
    return marks


def fly_px4(gcs: Gcs, recipe: str, hover_s: float = 8.0) -> dict[str, float]:
    """PX4 take-off, hover; then for ``none`` a landing until disarmed, else the change of
    ``PX4_RECIPES[recipe]`` and up to 8 s waiting for LOC. Marks: start, airborne, hovered
    (= change, just before the first PARAM_SET), landed, end."""
    marks = {"start": gcs.tb or 0.0}
    px4_takeoff(gcs, 2.0)
    marks["airborne"] = gcs.tb or math.nan
    gcs.fly_for(hover_s)
    marks["hovered"] = gcs.tb or math.nan
    if recipe == "none":
        land(gcs)
        marks["landed"] = gcs.tb or math.nan
    else:
        marks["change"] = marks["hovered"]
        for name, value in PX4_RECIPES[recipe]:
            gcs.set_param(name, value)
        gcs.fly_for(8.0, lambda: gcs.loc_time(marks["hovered"]) is not None)
    gcs.fly_for(3.0)
    marks["end"] = gcs.tb or math.nan
    return marks


# --- the daemon's profile for ArduCopter SITL --------------------------------------------------

#: The calibration flight: a nominal aggressive SITL flight in ../shared/data (fly.py, not
#: flown by the tests).
SITL_NOMINAL_TLOG = _SHARED / "data" / "sitl" / "ardupilot-copter-4.7dev-sitl-nominal-aggressive-1.tlog"  # fmt: skip
#: Activity gate of that profile: ArduCopter never commands less than MOT_SPIN_MIN (default
#: 0.15) in flight, which SITL reports as 0.15 x SIM_VIB_MOT_MAX 250 x 60 rpm; below it the
#: copter is on the ground spooling down. (With the gate off, idle 0, one touchdown in three
#: was monitored and warned: forecast then LOC at rpm < 250, still armed, 0.5 s before disarm.)
SITL_IDLE_RPM = 0.15 * 250 * 60


def ardupilot_profile(out: Path) -> Path:
    """Calibrates the 200 Hz {u_p, u_q} profile (preset cinego's method, Quad-Plus layout,
    :data:`SITL_IDLE_RPM` gate) on :data:`SITL_NOMINAL_TLOG` into ``out``; skips the test when
    the flight is absent."""
    if not SITL_NOMINAL_TLOG.is_file():
        pytest.skip(f"calibration flight {SITL_NOMINAL_TLOG} absent")
    from cbefore.cli import main

    argv = ["calibrate", str(SITL_NOMINAL_TLOG), "--preset", "cinego"]
    argv += ["--layout", "ardupilot-quadplus", "--rate", "200", "--signals", "u_p,u_q"]
    argv += ["--idle-rpm", f"{SITL_IDLE_RPM:g}", "-o", str(out)]
    if main(argv) != 0:
        raise SitlError(f"calibration on {SITL_NOMINAL_TLOG} failed")
    return out
