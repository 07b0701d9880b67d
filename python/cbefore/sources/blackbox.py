"""Betaflight and INDIflight blackbox logs (``.bbl``/``.bfl``) via orangebox.

Each log inside a file is read separately (``Parser.load(path, log_index)``, 1-based there,
``RotorSpeedLog.index`` is 0-based). The firmware comes from the header
(:mod:`cbefore.sources.blackbox_firmware`): Betaflight rotor speed from ``eRPM[i]``, INDIflight
from ``omegaUnfiltered[i]``; attitude logged (INDIflight quaternion) or estimated from
``gyroADC``/``accSmooth`` (Betaflight). ``time`` is microseconds of the flight controller's
clock (the only clock, so it drives the monitor); ``armed`` is bit 0 (BOXARM) of
``flightModeFlags``.

Damaged files: a file trimmed before upload can start in the middle of the frame stream. Its
first P-frames are deltas against an I-frame that is not in the file, so they decode to garbage
(rotor speeds of -471..1171 RPM at a time near 0, then a jump of tens of seconds to the first
I-frame). Frames before the first I-frame are dropped and counted in
``meta["frames_before_first_iframe"]``.
"""

from __future__ import annotations

import logging
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from cbefore.errors import LogReadError
from cbefore.sources.attitude import (
    ESTIMATOR_TIME_CONSTANT_S,
    estimate_roll_pitch_deg,
    quaternion_roll_pitch_deg,
)
from cbefore.sources.base import BoolArray, FloatArray, RotorSpeedLog, check_rows
from cbefore.sources.blackbox_firmware import (
    INDIFLIGHT_QUAT_SCALE,
    RAD_S_TO_RPM,
    BlackboxFirmware,
    firmware_of,
    gyro_deg_per_unit,
    indexed_fields,
)

__all__ = ["read_blackbox"]

_GYRO = [f"gyroADC[{i}]" for i in range(3)]
_ACC = [f"accSmooth[{i}]" for i in range(3)]
_QUAT = [f"quat[{i}]" for i in range(4)]


def _parse(path: Path, log_index: int) -> Any:
    from orangebox import Parser

    return Parser.load(str(path), log_index)


def _num(v: object) -> float:
    return float(v) if isinstance(v, int | float) else float("nan")


def read_blackbox(path: str | Path) -> list[RotorSpeedLog]:
    """Reads every log of a Betaflight or INDIflight blackbox file."""
    p = Path(path)
    if p.stat().st_size == 0:
        raise LogReadError(p, "empty file")
    with p.open("rb") as fh:
        if not fh.read(64).startswith(b"H Product:Blackbox"):
            raise LogReadError(p, "not a Betaflight blackbox log (no `H Product:Blackbox` header)")
    logs: list[RotorSpeedLog] = []
    orange_log = logging.getLogger("orangebox")
    old_level = orange_log.level
    orange_log.setLevel(logging.ERROR)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", DeprecationWarning)
            first = _parse(p, 1)
            count = int(first.reader.log_count)
            for i in range(count):
                parser = first if i == 0 else _parse(p, i + 1)
                lg = _read_one(p, parser, i)
                if lg is not None:
                    logs.append(lg)
    finally:
        orange_log.setLevel(old_level)
    if not logs:
        raise LogReadError(p, "no log in the file has rotor-speed samples")
    return logs


@dataclass
class _Frames:
    """The wanted columns of every decoded frame from the first I-frame on."""

    columns: dict[str, FloatArray]
    before_first_iframe: int
    truncated: str | None


def _read_frames(parser: Any, wanted: list[str]) -> _Frames:
    from orangebox.types import FrameType

    names: list[str] = list(parser.field_names)
    idx = [names.index(n) for n in wanted]
    need = max(idx) if idx else 0
    rows: list[list[float]] = []
    frames = iter(parser.frames())
    truncated: str | None = None
    before = 0
    seen_iframe = False
    while True:
        try:
            fr = next(frames)
        except StopIteration:
            break
        except Exception as e:  # orangebox fails in many ways on a cut-off last frame
            truncated = f"{type(e).__name__}: {e}"
            break
        if not seen_iframe:
            # A P-frame is a delta against the frames before it: without an I-frame first, it
            # decodes against zeros (a file cut before upload).
            if fr.type is not FrameType.INTRA:
                before += 1
                continue
            seen_iframe = True
        d = fr.data
        if len(d) <= need:
            continue
        rows.append([_num(d[j]) for j in idx])
    arr = np.asarray(rows, dtype=np.float64).reshape(len(rows), len(wanted))
    return _Frames({n: arr[:, k] for k, n in enumerate(wanted)}, before, truncated)


def _rotor_fields(p: Path, index: int, fw: BlackboxFirmware, names: list[str]) -> list[str]:
    base = fw.rotor_field
    fields = [names[j] for _, j in indexed_fields(names, base)]
    if fw.family == "indiflight":
        n_motors = len(indexed_fields(names, "motor"))
        if not fields:
            raise LogReadError(
                p, f"log {index}: INDIflight log ({fw.revision}) without omegaUnfiltered[i] fields"
            )
        # 8 slots are logged; one per motor is used.
        return fields[:n_motors] if n_motors else fields
    if not fields:
        raise LogReadError(
            p,
            f"log {index}: no eRPM[i] fields (bidirectional DShot telemetry off, or "
            "the blackbox debug/field selection excludes RPM)",
        )
    return fields


def _read_one(p: Path, parser: Any, index: int) -> RotorSpeedLog | None:
    names: list[str] = list(parser.field_names)
    headers: dict[str, Any] = dict(parser.headers)
    fw = firmware_of(headers)
    rotor = _rotor_fields(p, index, fw, names)
    poles: Any = headers.get("motor_poles")
    if fw.family != "indiflight" and (not isinstance(poles, int) or poles < 2 or poles % 2):
        raise LogReadError(p, f"log {index}: header motor_poles={poles!r} is not a valid count")
    if "time" not in names:
        raise LogReadError(p, f"log {index}: no `time` field")
    att_fields = _QUAT if fw.family == "indiflight" else [*_GYRO, *_ACC]
    att_fields = att_fields if all(f in names for f in att_fields) else []
    extra = ["flightModeFlags"] if "flightModeFlags" in names else []
    frames = _read_frames(parser, ["time", *rotor, *extra, *att_fields])
    cols = frames.columns
    t_us = cols["time"]
    if t_us.size == 0:
        return None
    ok = np.isfinite(t_us)
    t_us = t_us[ok]
    raw = np.column_stack([cols[f][ok] for f in rotor])
    # INDIflight: rad/s; Betaflight: eRPM / 100 with motor_poles / 2 pole pairs.
    rpm = raw * (RAD_S_TO_RPM if fw.family == "indiflight" else 200.0 / float(poles))
    t0 = float(t_us[0]) if t_us.size else 0.0
    t_s = (t_us - t0) * 1e-6
    check_rows(p, t_s, rpm, f"log {index}")
    armed = None
    if extra:
        f = cols["flightModeFlags"][ok]
        known = np.isfinite(f)
        if np.any(known):
            armed = (t_s[known], (f[known].astype(np.int64) & 1).astype(bool))
    meta: dict[str, Any] = {
        "firmware": fw.revision or str(headers.get("Firmware type", "")),
        "firmware_family": fw.family,
        "rotor_speed_field": f"{fw.rotor_field}[i]",
        "motor_poles": poles,
        "vehicle_type": "multirotor",
        "craft_name": str(headers.get("Craft name", "")),
        "time_source": "flight controller clock (`time`, us)",
        "time_origin_us": t0,
        "looptime_us": headers.get("looptime"),
        "log_count": int(parser.reader.log_count),
        "log_index_1based": index + 1,
        # P-frames before the first I-frame (a file trimmed before upload) decode to garbage.
        "frames_before_first_iframe": frames.before_first_iframe,
        # Set when the log ends in a cut-off frame (a crash log is often cut short): the
        # complete frames before it are kept.
        "truncated": frames.truncated,
    }
    attitude, source = _attitude(fw, headers, cols, ok, t_s, att_fields, meta)
    return RotorSpeedLog(
        path=str(p),
        format="blackbox",
        index=index,
        t_s=t_s,
        rpm=rpm,
        motor_order="betaflight",
        attitude=attitude,
        armed=armed,
        meta=meta,
        t_log_s=t_s,
        attitude_source=source,
    )


def _attitude(
    fw: BlackboxFirmware,
    headers: dict[str, Any],
    cols: dict[str, FloatArray],
    ok: BoolArray,
    t_s: FloatArray,
    fields: list[str],
    meta: dict[str, Any],
) -> tuple[tuple[FloatArray, FloatArray, FloatArray] | None, str | None]:
    if not fields:
        wanted = _QUAT if fw.family == "indiflight" else [*_GYRO, *_ACC]
        meta["attitude_method"] = f"none: the log lacks {', '.join(wanted)}"
        return None, None
    if fw.family == "indiflight":
        q = np.column_stack([cols[f][ok] for f in _QUAT]) / INDIFLIGHT_QUAT_SCALE
        roll, pitch = quaternion_roll_pitch_deg(q)
        meta["attitude_method"] = "logged quaternion quat[0..3] / 8127"
        source = "logged"
    else:
        acc_1g = headers.get("acc_1G")
        scale = gyro_deg_per_unit(headers)
        if not isinstance(acc_1g, int) or acc_1g <= 0 or not np.isfinite(scale) or scale <= 0:
            meta["attitude_method"] = (
                f"none: header acc_1G={acc_1g!r} / gyro_scale={headers.get('gyro_scale')!r} unusable"
            )
            return None, None
        gyro = np.column_stack([cols[f][ok] for f in _GYRO]) * scale
        acc = np.column_stack([cols[f][ok] for f in _ACC]) / float(acc_1g)
        roll, pitch = estimate_roll_pitch_deg(t_s, gyro, acc)
        meta["attitude_method"] = (
            "estimated from gyroADC + accSmooth: Blackbox Explorer complementary filter, "
            f"time constant {ESTIMATOR_TIME_CONSTANT_S:g} s"
        )
        source = "estimated"
    good = np.isfinite(roll) & np.isfinite(pitch)
    if not np.any(good):
        meta["attitude_method"] += " (no usable sample)"
        return None, None
    meta["attitude_source"] = source
    return (t_s[good], roll[good], pitch[good]), source
