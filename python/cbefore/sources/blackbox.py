"""Betaflight blackbox logs (``.bbl``/``.bfl``) via orangebox.

Each log inside a file is read separately (``Parser.load(path, log_index)``, 1-based there,
``RotorSpeedLog.index`` is 0-based). Rotor speed comes from the bidirectional-DShot fields
``eRPM[i]``, which hold eRPM/100: mechanical RPM = value * 100 / (motor_poles / 2), with
``motor_poles`` from the header. ``time`` is microseconds of the flight controller's clock (the
only clock, so it drives the monitor). Attitude is not logged by default (``attitude`` None).
``armed`` is the arm-switch bit (BOXARM, bit 0) of the slow frame's ``flightModeFlags``.
"""

from __future__ import annotations

import logging
import re
import warnings
from pathlib import Path
from typing import Any

import numpy as np

from cbefore.errors import LogReadError
from cbefore.sources.base import RotorSpeedLog, check_rows

__all__ = ["read_blackbox"]

_ERPM = re.compile(r"^eRPM\[(\d+)\]$")


def _parse(path: Path, log_index: int) -> Any:
    from orangebox import Parser

    return Parser.load(str(path), log_index)


def _num(v: object) -> float:
    return float(v) if isinstance(v, int | float) else float("nan")


def read_blackbox(path: str | Path) -> list[RotorSpeedLog]:
    """Reads every log of a Betaflight blackbox file."""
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


def _read_one(p: Path, parser: Any, index: int) -> RotorSpeedLog | None:
    names: list[str] = list(parser.field_names)
    headers: dict[str, Any] = dict(parser.headers)
    erpm_cols = sorted(
        ((int(m.group(1)), j) for j, n in enumerate(names) if (m := _ERPM.match(n))),
    )
    if not erpm_cols:
        raise LogReadError(
            p,
            f"log {index}: no eRPM[i] fields (bidirectional DShot telemetry off, or "
            "the blackbox debug/field selection excludes RPM)",
        )
    poles = headers.get("motor_poles")
    if not isinstance(poles, int) or poles < 2 or poles % 2:
        raise LogReadError(p, f"log {index}: header motor_poles={poles!r} is not a valid count")
    if "time" not in names:
        raise LogReadError(p, f"log {index}: no `time` field")
    ti = names.index("time")
    cols = [j for _, j in erpm_cols]
    fmi = names.index("flightModeFlags") if "flightModeFlags" in names else None
    t_list: list[float] = []
    rows: list[list[float]] = []
    fm: list[float] = []
    frames = iter(parser.frames())
    truncated: str | None = None
    while True:
        try:
            fr = next(frames)
        except StopIteration:
            break
        except Exception as e:  # orangebox fails in many ways on a cut-off last frame
            truncated = f"{type(e).__name__}: {e}"
            break
        d = fr.data
        if len(d) <= max([*cols, ti]):
            continue
        t_list.append(_num(d[ti]))
        rows.append([_num(d[j]) for j in cols])
        if fmi is not None:
            fm.append(_num(d[fmi]) if fmi < len(d) else float("nan"))
    if not rows:
        return None
    t_us = np.asarray(t_list, dtype=np.float64)
    ok = np.isfinite(t_us)
    t_us = t_us[ok]
    erpm = np.asarray(rows, dtype=np.float64)[ok]
    rpm = erpm * 100.0 / (poles / 2.0)
    t_s = (t_us - t_us[0]) * 1e-6
    check_rows(p, t_s, rpm, f"log {index}")
    armed = None
    if fmi is not None and fm:
        f = np.asarray(fm, dtype=np.float64)[ok]
        known = np.isfinite(f)
        if np.any(known):
            armed = (t_s[known], (f[known].astype(np.int64) & 1).astype(bool))
    meta: dict[str, Any] = {
        "firmware": str(headers.get("Firmware revision", headers.get("Firmware type", ""))),
        "motor_poles": poles,
        "vehicle_type": "multirotor",
        "craft_name": str(headers.get("Craft name", "")),
        "time_source": "flight controller clock (`time`, us)",
        "time_origin_us": float(t_us[0]),
        "looptime_us": headers.get("looptime"),
        "log_count": int(parser.reader.log_count),
        "log_index_1based": index + 1,
        # Set when the log ends in a cut-off frame (a crash log is often cut short): the
        # complete frames before it are kept.
        "truncated": truncated,
    }
    return RotorSpeedLog(
        path=str(p),
        format="blackbox",
        index=index,
        t_s=t_s,
        rpm=rpm,
        motor_order="betaflight",
        attitude=None,
        armed=armed,
        meta=meta,
        t_log_s=t_s,
    )
