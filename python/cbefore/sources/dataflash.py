"""ArduPilot DataFlash logs (``.bin``, what the autopilot writes to its SD card) via pymavlink.

Read with pymavlink's ``DFReader_binary``. Rotor speed: ``ESC`` messages, one per ESC
``Instance`` (0-based servo output; ``RPM`` is mechanical RPM, ArduPilot converts eRPM with
``SERVO_BLH_POLES``), put in ArduPilot's motor order by ``SERVOn_FUNCTION`` (33..40 = Motor1..8,
82..85 = Motor9..12; outputs that drive no motor are left out; without those parameters in the
log, instance order). Attitude: ``ATT`` ``Roll``/``Pitch`` (degrees, the autopilot's EKF), or,
without ``ATT``, estimated from ``IMU`` instance 0 (:mod:`cbefore.sources.attitude`). Armed:
``ARM.ArmState``, else ``EV`` ids 10 (ARMED) / 11 (DISARMED); these are changes, so before the
first one the state is its opposite (a log that starts at arming often misses its own ARM
message: the file opens a moment after). Time: ``TimeUS``, the autopilot's boot clock, in
seconds (``t_s`` = ``t_log_s`` = TimeUS / 1e6).

Rows (the ESC instances are separate messages with their own ``TimeUS``): a row is emitted
when every motor has reported since the last row; its time is the latest ``TimeUS`` among those
reports and its values are each motor's latest report. Nothing is interpolated, so the row rate
is the slowest motor's report rate. Reports replaced before their row completed are counted in
``meta["esc_superseded"]``, the largest ``TimeUS`` spread within a row in
``meta["esc_row_spread_max_ms"]``.

Rates: ArduPilot writes ``ESC`` from ``AP_ESC_Telem::update()``, a 100 Hz scheduler task, and
only when the ESC reported since the last write. BLHeli_32 serial telemetry reports
``SERVO_BLH_TRATE`` times per second per ESC (default 10); bidirectional DShot
(``SERVO_BLH_BDMASK``) reports every output frame, so ESC is logged at the 100 Hz cap.
``LOG_FILE_RATEMAX`` (``LOG_BLK_RATEMAX`` for flash-chip logging; default 0, no limit) caps every
logged message, ESC included (measured: 50 caps SITL's 100 Hz ESC at 50.0 Hz). No parameter
raises DataFlash ESC logging above 100 Hz, and ``LOG_BITMASK`` does not gate it. ``meta`` has
the measured per-motor, ATT and IMU rates.
"""

from __future__ import annotations

import contextlib
import io
from pathlib import Path
from typing import Any

import numpy as np

from cbefore.errors import LogReadError
from cbefore.sources.attitude import estimate_roll_pitch_deg, frd_to_betaflight
from cbefore.sources.base import BoolArray, FloatArray, RotorSpeedLog, check_rows, median_rate_hz
from cbefore.sources.dataflash_rows import RowAssembler, motor_outputs

__all__ = ["DATAFLASH_MAGIC", "RATE_REMEDY", "read_dataflash"]

#: Every DataFlash log starts with the FMT message describing FMT: 0xA3 0x95 0x80.
DATAFLASH_MAGIC = b"\xa3\x95\x80"

#: What raises the ESC logging rate (appended to "telemetry too slow" messages).
RATE_REMEDY = (
    "ArduPilot logs ESC at most 100 Hz per motor (a fixed 100 Hz task), only as often as the "
    "ESC reports (BLHeli_32 serial telemetry: SERVO_BLH_TRATE Hz, default 10; bidirectional "
    "DShot, SERVO_BLH_BDMASK: every output frame) and no faster than LOG_FILE_RATEMAX "
    "(LOG_BLK_RATEMAX on flash-chip boards; 0 = no limit)"
)

_TYPES = ["ESC", "ATT", "IMU", "ARM", "EV", "PARM", "MSG", "VER"]
_NOT_MULTIROTOR = ("ArduPlane", "Rover", "ArduRover", "ArduSub", "AntennaTracker", "Blimp")
#: FRAME_CLASS values of ArduCopter that are not multirotors (helicopters, single/coax).
_HELI_FRAME_CLASSES = {6: "HELI", 8: "SINGLE", 9: "COAX", 11: "HELI_DUAL", 13: "HELI_QUAD"}
_EV_ARMED, _EV_DISARMED = 10, 11
_G = 9.80665


class _Collected:
    """The messages the reader needs, as plain lists."""

    def __init__(self) -> None:
        self.esc: list[tuple[int, int, float]] = []  # (TimeUS, Instance, RPM)
        self.att: list[tuple[float, float, float]] = []
        self.imu: list[tuple[float, ...]] = []
        self.arm: list[tuple[float, bool]] = []
        self.ev: list[tuple[float, bool]] = []
        self.params: dict[str, float] = {}
        self.texts: list[str] = []
        self.firmware = ""
        self.first_us: float | None = None


def _open(path: Path) -> Any:
    """A ``DFReader_binary`` whose file is closed even when its constructor raises."""
    from pymavlink.DFReader import DFReader_binary

    reader = DFReader_binary.__new__(DFReader_binary)
    try:
        reader.__init__(str(path))
    except BaseException:
        for name in ("data_map", "filehandle"):
            obj = getattr(reader, name, None)
            if obj is not None:
                with contextlib.suppress(Exception):
                    obj.close()
        raise
    return reader


def _collect(path: Path) -> tuple[_Collected, int]:
    """Reads the needed messages; returns them and the number of diagnostics pymavlink printed."""
    out = _Collected()
    # pymavlink prints every skipped byte and bad message; keep them off the CLI's streams.
    noise = io.StringIO()
    with contextlib.redirect_stdout(noise), contextlib.redirect_stderr(noise):
        reader = _open(path)
        try:
            while True:
                m = reader.recv_match(type=_TYPES)
                if m is None:
                    break
                _take(out, m)
        finally:
            reader.close()
    return out, noise.getvalue().count("\n")


def _take(out: _Collected, m: Any) -> None:
    kind = m.get_type()
    if out.first_us is None and hasattr(m, "TimeUS"):
        out.first_us = float(m.TimeUS)
    if kind == "ESC":
        out.esc.append((int(m.TimeUS), int(m.Instance), float(m.RPM)))
    elif kind == "ATT":
        out.att.append((float(m.TimeUS), float(m.Roll), float(m.Pitch)))
    elif kind == "IMU":
        if int(getattr(m, "I", 0)) == 0:
            out.imu.append(
                (float(m.TimeUS), m.GyrX, m.GyrY, m.GyrZ, m.AccX, m.AccY, m.AccZ)  # FRD
            )
    elif kind == "ARM":
        out.arm.append((float(m.TimeUS), bool(int(m.ArmState))))
    elif kind == "EV":
        if int(m.Id) in (_EV_ARMED, _EV_DISARMED):
            out.ev.append((float(m.TimeUS), int(m.Id) == _EV_ARMED))
    elif kind == "PARM":
        out.params.setdefault(str(m.Name), float(m.Value))
    elif kind == "MSG":
        out.texts.append(str(m.Message))
    elif kind == "VER":
        out.firmware = str(getattr(m, "FWS", "")) or out.firmware


def read_dataflash(path: str | Path) -> list[RotorSpeedLog]:
    """Reads an ArduPilot DataFlash ``.bin`` log into one :class:`RotorSpeedLog`."""
    p = Path(path)
    if p.stat().st_size == 0:
        raise LogReadError(p, "empty file")
    with p.open("rb") as fh:
        if not fh.read(3).startswith(DATAFLASH_MAGIC[:2]):
            raise LogReadError(p, "not an ArduPilot DataFlash log (no 0xA3 0x95 message header)")
    got, diagnostics = _collect(p)
    firmware = got.firmware or next((s for s in got.texts if s.startswith("Ardu")), "")
    frame = next((s.split(":", 1)[1].strip() for s in got.texts if s.startswith("Frame:")), None)
    _check_vehicle(p, firmware, got.params)
    if not got.esc:
        raise LogReadError(
            p, "no ESC messages (no ESC telemetry: BLHeli_32 telemetry or bidirectional DShot)"
        )
    outputs = motor_outputs(got.params, sorted({inst for _, inst, _ in got.esc}))
    rows = RowAssembler(outputs)
    for t_us, inst, rpm in got.esc:
        rows.feed(t_us, inst, rpm)
    if not rows.t_us:
        raise LogReadError(p, f"ESC messages never covered every motor output {outputs}")
    t_s = np.asarray(rows.t_us, dtype=np.float64) * 1e-6
    rpm_arr = np.asarray(rows.rpm, dtype=np.float64).reshape(len(rows.t_us), len(outputs))
    check_rows(p, t_s, rpm_arr, "ESC")
    esc_rates = {}
    for inst in outputs:
        ti = np.asarray([t for t, i, _ in got.esc if i == inst], dtype=np.float64) * 1e-6
        esc_rates[f"instance {inst}"] = round(median_rate_hz(ti), 2)
    attitude, source, att_meta = _attitude(got)
    meta: dict[str, Any] = {
        "firmware": firmware,
        "frame": frame,
        "frame_class": _int_or_none(got.params.get("FRAME_CLASS")),
        "frame_type": _int_or_none(got.params.get("FRAME_TYPE")),
        "vehicle_type": "multirotor",
        "time_source": "ArduPilot boot clock (TimeUS, us)",
        "motor_outputs": [f"SERVO{i + 1}" for i in outputs],
        "esc_rate_hz": esc_rates,
        "esc_superseded": rows.superseded,
        "esc_row_spread_max_ms": round(rows.max_spread_us / 1000.0, 3),
        "ignored_esc_instances": sorted({i for _, i, _ in got.esc} - set(outputs)),
        "reader_diagnostics": diagnostics,
        **att_meta,
    }
    return [
        RotorSpeedLog(
            path=str(p),
            format="dataflash",
            index=0,
            t_s=t_s,
            rpm=rpm_arr,
            motor_order="ardupilot",
            attitude=attitude,
            armed=_armed(got),
            meta=meta,
            t_log_s=t_s,
            attitude_source=source,
            rate_remedy=RATE_REMEDY,
        )
    ]


def _check_vehicle(p: Path, firmware: str, params: dict[str, float]) -> None:
    name = firmware.split(" ", 1)[0]
    if name in _NOT_MULTIROTOR:
        raise LogReadError(p, f"firmware {firmware!r} is not a multirotor; refused")
    frame_class = params.get("FRAME_CLASS")
    if frame_class is not None and int(frame_class) in _HELI_FRAME_CLASSES:
        kind = _HELI_FRAME_CLASSES[int(frame_class)]
        raise LogReadError(
            p, f"FRAME_CLASS {int(frame_class)} ({kind}) is not a multirotor; refused"
        )


def _attitude(
    got: _Collected,
) -> tuple[tuple[FloatArray, FloatArray, FloatArray] | None, str | None, dict[str, Any]]:
    if got.att:
        a = np.asarray(got.att, dtype=np.float64)
        t = a[:, 0] * 1e-6
        meta = {"attitude_method": "logged ATT Roll/Pitch", "att_rate_hz": median_rate_hz(t)}
        meta["imu_rate_hz"] = median_rate_hz(np.asarray([r[0] for r in got.imu]) * 1e-6)
        return (t, a[:, 1], a[:, 2]), "logged", meta
    if len(got.imu) >= 2:
        m = np.asarray(got.imu, dtype=np.float64)
        t = m[:, 0] * 1e-6
        gyro = np.degrees(frd_to_betaflight(m[:, 1:4]))
        acc = frd_to_betaflight(m[:, 4:7]) / _G
        roll, pitch = estimate_roll_pitch_deg(t, gyro, acc)
        ok = np.isfinite(roll) & np.isfinite(pitch)
        meta = {
            "attitude_method": "estimated from IMU[0] GyrXYZ/AccXYZ (Blackbox Explorer filter)",
            "imu_rate_hz": median_rate_hz(t),
        }
        if np.any(ok):
            return (t[ok], roll[ok], pitch[ok]), "estimated", meta
    return None, None, {"attitude_method": "none: no ATT or IMU messages"}


def _int_or_none(v: float | None) -> int | None:
    return None if v is None or not np.isfinite(v) else int(v)


def _armed(got: _Collected) -> tuple[FloatArray, BoolArray] | None:
    events = got.arm or got.ev
    if not events:
        return None
    if got.first_us is not None and got.first_us < events[0][0]:
        events = [(got.first_us, not events[0][1]), *events]
    return (
        np.asarray([t for t, _ in events], dtype=np.float64) * 1e-6,
        np.asarray([a for _, a in events], dtype=bool),
    )
