"""Records one ArduCopter SITL vibration flight as a tlog: the real flight code under injected
accelerometer vibration, with the simulator's true state (``SIM_STATE``) in the log for the label.

Flight: ``SIM_VIB_MOT_MAX`` 250 (rotor speeds in ``ESC_TELEMETRY_1_TO_4``), wind from the seed,
the recipe's filter parameters before take-off, GUIDED take-off to ``COMMANDED_ALT_M``, hover
``HOVER_S`` (the nominal part the monitor warms up on), then the recipe's vibration parameters
in one go (the onset, ``vib_onset_s``), then hover at the same commanded altitude until the copter
is ``LABEL_ABOVE_M`` above it (then ``AFTER_LABEL_S`` more), falls below 1 m, or ``WATCH_S``
pass; force-disarm.

Vibration in ArduPilot's SITL (``AP_InertialSensor_SITL``): ``SIM_VIB_FREQ_X/Y/Z`` add a sine at
that frequency to each accelerometer axis with the amplitude of the accelerometer noise
(``SIM_ACC1_RND``, m/s/s); ``INS_ACCEL_FILTER`` is the low-pass the controller sees after it.
This is how ArduPilot's own autotest raises vibration (its vibration failsafe test).
"""

from __future__ import annotations

import math
import os
import random
import shutil
import signal
import subprocess
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

os.environ.setdefault("MAVLINK20", "1")  # ESC_TELEMETRY_* are MAVLink 2 messages
from pymavlink import mavutil

SITL_DIR = Path(
    os.environ.get("CBEFORE_SITL_DIR", Path(__file__).resolve().parents[3] / "shared" / "sitl")
)
COMMANDED_ALT_M = 15.0
HOVER_S = 10.0
WATCH_S = 15.0
LABEL_ABOVE_M = 3.0  # the label rule (labels.py); the recorder stops AFTER_LABEL_S after it
AFTER_LABEL_S = 3.0
MSG_SIM_STATE = 108


@dataclass(frozen=True)
class Recipe:
    """One vibration recipe: parameters set before take-off (``pre``) and at the onset (``onset``)."""

    name: str
    pre: dict[str, float]
    onset: dict[str, float]
    note: str
    expect_flyaway: bool


#: Recipes. The frequencies are jittered by the seed (+-3 %), amplitudes are fixed.
RECIPES: dict[str, Recipe] = {
    r.name: r
    for r in [
        Recipe(
            "vibz-clip",
            {"INS_ACCEL_FILTER": 20.0},
            {
                "SIM_VIB_FREQ_X": 0.0,
                "SIM_VIB_FREQ_Y": 0.0,
                "SIM_VIB_FREQ_Z": 190.0,
                "SIM_ACC1_RND": 200.0,
                "SIM_ACC2_RND": 200.0,
            },
            "z vibration of 200 m/s/s (~20 g, beyond a 16 g accelerometer range) on both IMUs",
            True,
        ),
        Recipe(
            "vibxyz-clip",
            {"INS_ACCEL_FILTER": 20.0},
            {
                "SIM_VIB_FREQ_X": 170.0,
                "SIM_VIB_FREQ_Y": 180.0,
                "SIM_VIB_FREQ_Z": 190.0,
                "SIM_ACC1_RND": 200.0,
                "SIM_ACC2_RND": 200.0,
            },
            "vibration of 200 m/s/s on all three axes, both IMUs",
            True,
        ),
        Recipe(
            "biasz",
            {},
            {"SIM_ACC1_BIAS_Z": 2.0, "SIM_ACC2_BIAS_Z": 2.0},
            "accelerometer z bias of 2 m/s/s, ArduPilot's vibration-failsafe autotest; no vibration injected",
            True,
        ),
        Recipe(
            "vibxyz-alias",
            {"INS_ACCEL_FILTER": 80.0, "INS_GYRO_FILTER": 80.0},
            {
                "SIM_VIB_FREQ_X": 995.0,
                "SIM_VIB_FREQ_Y": 1003.0,
                "SIM_VIB_FREQ_Z": 1002.0,
                "SIM_ACC1_RND": 60.0,
                "SIM_ACC2_RND": 60.0,
            },
            "vibration near the sample rate, filters opened: aliasing to a few Hz",
            True,
        ),
        Recipe(
            "vibz-sub",
            {"INS_ACCEL_FILTER": 20.0},
            {
                "SIM_VIB_FREQ_X": 0.0,
                "SIM_VIB_FREQ_Y": 0.0,
                "SIM_VIB_FREQ_Z": 190.0,
                "SIM_ACC1_RND": 20.0,
                "SIM_ACC2_RND": 20.0,
            },
            "z vibration well inside the range: nominal control",
            False,
        ),
        Recipe(
            "vibxyz-sub",
            {"INS_ACCEL_FILTER": 20.0},
            {
                "SIM_VIB_FREQ_X": 170.0,
                "SIM_VIB_FREQ_Y": 180.0,
                "SIM_VIB_FREQ_Z": 190.0,
                "SIM_ACC1_RND": 10.0,
                "SIM_ACC2_RND": 10.0,
            },
            "three-axis vibration, small: nominal control",
            False,
        ),
    ]
}


@dataclass
class FlightRecord:
    """What the recorder did, for the manifest (times: autopilot ``time_boot_ms`` seconds)."""

    name: str
    recipe: str
    seed: int
    params: dict[str, float]
    wind: dict[str, float]
    onset_tb_s: float | None = None
    params_acked: dict[str, float] = field(default_factory=dict)
    events: list[dict[str, Any]] = field(default_factory=list)
    outcome: str = "unknown"


def seeded_params(recipe: Recipe, seed: int) -> tuple[dict[str, float], dict[str, float]]:
    """The recipe's onset parameters with frequencies jittered by ``seed``, and the wind."""
    rng = random.Random(seed * 1000 + sum(map(ord, recipe.name)))
    onset = {
        k: (round(v * rng.uniform(0.97, 1.03), 1) if k.startswith("SIM_VIB_FREQ") and v > 0 else v)
        for k, v in recipe.onset.items()
    }
    wind = {
        "SIM_WIND_SPD": round(rng.uniform(1.0, 4.0), 2),
        "SIM_WIND_DIR": round(rng.uniform(0, 360), 1),
    }
    return onset, wind


class Gcs:
    """A small pymavlink GCS on one SITL link that records every received frame to a tlog."""

    def __init__(self, url: str, tlog: Path) -> None:
        for _ in range(120):
            try:
                self.m = mavutil.mavlink_connection(
                    url,
                    source_system=255,
                    source_component=190,
                    dialect="ardupilotmega",
                    autoreconnect=False,
                )
                break
            except OSError:
                time.sleep(0.5)
        else:
            raise RuntimeError(f"cannot connect to {url}")
        self.m.setup_logfile(str(tlog), mode="wb")
        self.tb: float | None = None
        self.armed = False
        self.mode: int | None = None
        self.rel_alt: float | None = None
        self.true_alt: float | None = None
        self.home_true: float | None = None
        self.pv: dict[str, float] = {}
        self.texts: list[tuple[float | None, str]] = []
        self._hb = 0.0

    def pump(self, dur: float, until: Any = None) -> bool:
        end = time.monotonic() + dur
        while time.monotonic() < end:
            now = time.monotonic()
            if now - self._hb >= 1.0:
                self.m.mav.heartbeat_send(
                    mavutil.mavlink.MAV_TYPE_GCS, mavutil.mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0
                )
                self._hb = now
            msg = self.m.recv_match(blocking=True, timeout=0.02)
            while msg is not None:
                self._handle(msg)
                msg = self.m.recv_match(blocking=False)
            if until is not None and until():
                return True
        return False

    def _handle(self, msg: Any) -> None:
        t = msg.get_type()
        if t == "BAD_DATA" or msg.get_srcSystem() != 1 or msg.get_srcComponent() != 1:
            return
        if t == "ATTITUDE":
            self.tb = msg.time_boot_ms / 1000.0
        elif t == "HEARTBEAT":
            self.armed = bool(msg.base_mode & mavutil.mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
            self.mode = msg.custom_mode
        elif t == "GLOBAL_POSITION_INT":
            self.rel_alt = msg.relative_alt / 1000.0
        elif t == "SIM_STATE":
            self.true_alt = float(msg.alt)
        elif t == "PARAM_VALUE":
            self.pv[msg.param_id] = msg.param_value
        elif t == "STATUSTEXT":
            self.texts.append((self.tb, msg.text))
            print(f"  [tb={self.tb}] {msg.text}", flush=True)

    def cmd(self, command: int, *params: float) -> None:
        p = list(params) + [0.0] * (7 - len(params))
        self.m.mav.command_long_send(1, 1, command, 0, *p)

    def set_param(self, name: str, value: float) -> float | None:
        for _ in range(5):
            self.pv.pop(name, None)
            self.m.mav.param_set_send(
                1, 1, name.encode(), float(value), mavutil.mavlink.MAV_PARAM_TYPE_REAL32
            )
            if self.pump(1.0, lambda: name in self.pv):
                return self.pv[name]
        return None

    def interval(self, msgid: int, hz: float) -> None:
        self.cmd(mavutil.mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, msgid, int(1e6 / hz))
        self.pump(0.2)

    def hold(self, alt: float) -> None:
        """GUIDED position target: here (0, 0) at ``alt`` m above home."""
        self.m.mav.set_position_target_local_ned_send(
            0,
            1,
            1,
            mavutil.mavlink.MAV_FRAME_LOCAL_NED,
            0b110111111000,
            0,
            0,
            -alt,
            0,
            0,
            0,
            0,
            0,
            0,
            0,
            0,
        )


def _start_sitl(instance: int, workdir: Path) -> subprocess.Popen[bytes]:
    cmd = [
        str(SITL_DIR / "arducopter"),
        "--model",
        "quad",
        "--speedup",
        "1",
        "--defaults",
        str(SITL_DIR / "copter.parm"),
        f"-I{instance}",
        "-w",
    ]
    return subprocess.Popen(
        cmd,
        cwd=workdir,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )


def fly(recipe: Recipe, seed: int, instance: int, out: Path, name: str) -> FlightRecord:
    """Runs SITL instance ``instance``, flies ``recipe`` with ``seed``, writes ``out/name.tlog``."""
    onset, wind = seeded_params(recipe, seed)
    rec = FlightRecord(
        name=name, recipe=recipe.name, seed=seed, params={**recipe.pre, **onset}, wind=wind
    )
    workdir = Path(tempfile.mkdtemp(prefix=f"flyaway-I{instance}-"))
    proc = _start_sitl(instance, workdir)
    try:
        time.sleep(1.0)
        g = Gcs(f"tcp:127.0.0.1:{5760 + 10 * instance}", out / f"{name}.tlog")
        _flight(g, recipe, onset, wind, rec)
        g.m.close()
    finally:
        os.killpg(proc.pid, signal.SIGTERM)
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
        shutil.rmtree(workdir, ignore_errors=True)
    return rec


def _ev(g: Gcs, rec: FlightRecord, ev: str, **kw: Any) -> None:
    d = {"ev": ev, "tb": g.tb, **kw}
    rec.events.append(d)
    print(f"[{rec.name} tb={g.tb}] {ev} {kw}", flush=True)


def _flight(
    g: Gcs, recipe: Recipe, onset: dict[str, float], wind: dict[str, float], rec: FlightRecord
) -> None:
    ml = mavutil.mavlink
    g.pump(3.0, lambda: g.tb is not None)
    g.m.wait_heartbeat(timeout=30)
    g.interval(MSG_SIM_STATE, 10)
    g.interval(ml.MAVLINK_MSG_ID_ATTITUDE, 2)
    g.interval(ml.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, 10)
    for k, v in {"SIM_VIB_MOT_MAX": 250.0, **wind, **recipe.pre}.items():
        rec.params_acked[k] = g.set_param(k, v)
    g.pump(2.0)
    g.cmd(ml.MAV_CMD_DO_SET_MODE, 1, 4)
    g.pump(1.0)
    t0 = time.monotonic()
    while not g.armed:
        if g.mode != 4:
            g.cmd(ml.MAV_CMD_DO_SET_MODE, 1, 4)
        g.cmd(ml.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        g.pump(3.0, lambda: g.armed)
        if time.monotonic() - t0 > 180:
            raise RuntimeError("could not arm")
    # the fast streams only from here on: keeps the tlog small
    g.interval(ml.MAVLINK_MSG_ID_ATTITUDE, 200)
    g.interval(ml.MAVLINK_MSG_ID_ESC_TELEMETRY_1_TO_4, 200)
    g.home_true = g.true_alt
    _ev(g, rec, "armed", home_true_alt=g.home_true)
    g.cmd(ml.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, COMMANDED_ALT_M)
    g.pump(30.0, lambda: g.rel_alt is not None and g.rel_alt > COMMANDED_ALT_M - 0.7)
    g.hold(COMMANDED_ALT_M)
    _ev(g, rec, "at_alt", rel_alt=g.rel_alt)
    g.pump(HOVER_S)
    _ev(g, rec, "onset")
    rec.onset_tb_s = g.tb
    for k, v in onset.items():
        rec.params_acked[k] = g.set_param(k, v)

    def stop() -> bool:
        above = _above(g)
        return above < 1.0 or above > COMMANDED_ALT_M + LABEL_ABOVE_M

    end = time.monotonic() + WATCH_S
    while time.monotonic() < end:
        g.hold(COMMANDED_ALT_M)
        if g.pump(2.0, stop):
            _ev(g, rec, "past_label_or_ground", true_above_home=_above(g))
            g.pump(AFTER_LABEL_S)
            break
    _ev(g, rec, "end_watch", rel_alt=g.rel_alt, true_above_home=_above(g))
    g.cmd(ml.MAV_CMD_COMPONENT_ARM_DISARM, 0, 21196)
    g.pump(1.0)


def _above(g: Gcs) -> float:
    """True altitude above the true altitude at arming (SIM_STATE), for the stop test."""
    if g.true_alt is None or g.home_true is None:
        return math.nan
    return g.true_alt - g.home_true
