"""Writes tests/data/ardupilot-copter-sitl-x-hover-esc50hz.bin: a short real ArduCopter DataFlash log.

Runs the ArduCopter SITL binary of ../shared/sitl (instance ``-I 7``, a temporary folder,
``--speedup``), flies arm in ALT_HOLD -> climb to ~5 m on the throttle (RC override) -> hover
-> LAND -> auto-disarm with a small pymavlink GCS, and copies the DataFlash log the autopilot
wrote. ALT_HOLD needs no GPS fix, so the flight starts a few seconds after boot (GUIDED waits
~40 s for the EKF to use GPS, and the log covers that wait too). Every wait runs on the
autopilot's clock (ATTITUDE.time_boot_ms), so the speedup does not change the flight.

The vehicle is a Quad-X (``--model x``, ``FRAME_TYPE 1``) so that ``ardupilot-quadx`` is its
layout; ``SIM_VIB_MOT_MAX 250`` makes SITL report ESC rpm; ``LOG_BITMASK 130`` (ATTITUDE_MED +
IMU) and ``LOG_FILE_RATEMAX 50`` (logged messages at most 50 Hz each, SITL's 400 Hz SIM2 too) keep the
file small. The rate limit also caps ESC (100 Hz otherwise) at 50 Hz: a slow-ESC log.

    python tests/data/make_sitl_dataflash.py [--speedup 8] [--out tests/data/...bin]
"""

from __future__ import annotations

import argparse
import math
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from pymavlink import mavutil

ROOT = Path(__file__).resolve().parents[2]
SITL = ROOT.parent / "shared" / "sitl"
INSTANCE = 7
PARAMS = {
    "FRAME_CLASS": 1,
    "FRAME_TYPE": 1,  # X
    "SIM_VIB_MOT_MAX": 250,
    "LOG_BITMASK": 130,  # ATTITUDE_MED (ATT 10 Hz) + IMU
    "LOG_FILE_RATEMAX": 50,
    "LOG_DISARMED": 0,
    "LOG_REPLAY": 0,
    "ARMING_CHECK": 0,  # arm before the EKF uses GPS (ALT_HOLD needs only baro + attitude)
}


class Gcs:
    """Minimal GCS on one SITL link; ``now`` is the autopilot's boot clock, s."""

    def __init__(self, url: str) -> None:
        deadline = time.monotonic() + 60
        while True:
            try:
                self.m = mavutil.mavlink_connection(url, source_system=255, autoreconnect=False)
                break
            except OSError:
                if time.monotonic() > deadline:
                    raise
                time.sleep(0.5)
        self.m.wait_heartbeat(timeout=60)
        self.now = 0.0
        self.armed = False
        self.alt = 0.0
        self.last_hb = 0.0
        self.throttle = 1000
        self.last_rc = 0.0

    def pump(self, sim_s: float, until: object = None, wall_limit_s: float = 300.0) -> bool:
        """Processes messages for ``sim_s`` autopilot seconds or until ``until()``."""
        end = None
        wall_end = time.monotonic() + wall_limit_s
        while time.monotonic() < wall_end:
            if time.monotonic() - self.last_hb > 1.0:
                self.m.mav.heartbeat_send(6, 8, 0, 0, 0)  # MAV_TYPE_GCS, MAV_AUTOPILOT_INVALID
                self.last_hb = time.monotonic()
            if time.monotonic() - self.last_rc > 0.1:
                rc = [1500, 1500, self.throttle, 1500, 0, 0, 0, 0]
                self.m.mav.rc_channels_override_send(1, 1, *rc)
                self.last_rc = time.monotonic()
            msg = self.m.recv_match(blocking=True, timeout=0.05)
            if msg is None:
                continue
            t = msg.get_type()
            if t == "ATTITUDE":
                self.now = msg.time_boot_ms / 1000.0
                end = self.now + sim_s if end is None else end
            elif t == "HEARTBEAT" and msg.get_srcComponent() == 1:
                self.armed = bool(msg.base_mode & 128)
            elif t == "GLOBAL_POSITION_INT":
                self.alt = msg.relative_alt / 1000.0
            elif t == "STATUSTEXT":
                print(f"[{self.now:7.2f}] {msg.text}", flush=True)
            if until is not None and until():  # type: ignore[operator]
                return True
            if end is not None and self.now >= end:
                return False
        raise TimeoutError("SITL did not advance")

    def cmd(self, command: int, *p: float) -> None:
        params = [*p, 0, 0, 0, 0, 0, 0, 0][:7]
        self.m.mav.command_long_send(1, 1, command, 0, *params)

    def interval(self, msg_id: int, hz: float) -> None:
        self.cmd(mavutil.mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, 1e6 / hz)
        self.pump(0.2)


def fly(gcs: Gcs) -> None:
    ml = mavutil.mavlink
    gcs.interval(ml.MAVLINK_MSG_ID_ATTITUDE, 50)
    gcs.interval(ml.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, 10)
    gcs.pump(6.0)  # gyro calibration and EKF attitude alignment after boot
    t0 = gcs.now
    while not gcs.armed:
        gcs.cmd(ml.MAV_CMD_DO_SET_MODE, 1, 2)  # ALT_HOLD
        gcs.pump(0.5)
        gcs.cmd(ml.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        gcs.pump(2.0, lambda: gcs.armed)
        if gcs.now - t0 > 60:
            sys.exit("could not arm")
    print(f"armed at {gcs.now:.2f} s", flush=True)
    gcs.throttle = 1750  # climb
    gcs.pump(15.0, lambda: gcs.alt > 4.5)
    gcs.throttle = 1500  # hold altitude
    gcs.pump(4.0)
    gcs.cmd(ml.MAV_CMD_DO_SET_MODE, 1, 9)  # LAND: descends and disarms on touchdown
    gcs.pump(30.0, lambda: not gcs.armed)
    gcs.throttle = 1000
    print(f"disarmed at {gcs.now:.2f} s (alt {gcs.alt:.2f} m)", flush=True)
    gcs.pump(1.0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--speedup", type=float, default=8.0)
    ap.add_argument(
        "--out", type=Path, default=ROOT / "tests/data/ardupilot-copter-sitl-x-hover-esc50hz.bin"
    )
    a = ap.parse_args()
    with tempfile.TemporaryDirectory() as d:
        defaults = Path(d) / "x.parm"
        defaults.write_text("".join(f"{k} {v}\n" for k, v in PARAMS.items()))
        proc = subprocess.Popen(
            [
                str(SITL / "arducopter"),
                "--model",
                "x",
                "--speedup",
                str(a.speedup),
                "--defaults",
                f"{SITL / 'copter.parm'},{defaults}",
                f"-I{INSTANCE}",
                "-w",
            ],
            cwd=d,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        try:
            gcs = Gcs(f"tcp:127.0.0.1:{5760 + 10 * INSTANCE}")
            fly(gcs)
            gcs.m.close()
        finally:
            proc.terminate()
            try:
                proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                proc.kill()
        logs = sorted((Path(d) / "logs").glob("*.BIN"), key=lambda p: p.stat().st_size)
        if not logs:
            sys.exit("SITL wrote no DataFlash log")
        shutil.copyfile(logs[-1], a.out)
    size = a.out.stat().st_size
    print(f"wrote {a.out} ({size / 1e6:.2f} MB, {math.ceil(size / 1024)} KiB)")


if __name__ == "__main__":
    main()
