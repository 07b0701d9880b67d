"""PX4 ULog files (``.ulg``) via pyulog.

Rotor speed: topic ``esc_status`` (first instance), fields ``esc[i].esc_rpm`` for
``i < max(esc_count)``, time ``timestamp`` (microseconds of PX4's boot clock, the only clock,
which drives the monitor). Roll/pitch from ``vehicle_attitude`` quaternion ``q[0..3]``
(w, x, y, z). ``armed`` from ``vehicle_status.arming_state == 2`` (ARMED) when present. A log
whose ``vehicle_status.vehicle_type`` is never rotary wing (1) is refused.
"""

from __future__ import annotations

import warnings
from pathlib import Path
from typing import Any

import numpy as np

from cbefore.errors import LogReadError
from cbefore.sources.attitude import quaternion_roll_pitch_deg
from cbefore.sources.base import RotorSpeedLog, check_rows

__all__ = ["quaternion_roll_pitch_deg", "read_ulog"]

_PX4_VEHICLE_TYPES = {0: "unknown", 1: "rotary_wing", 2: "fixed_wing", 3: "rover", 4: "airship"}
_ARMING_STATE_ARMED = 2


def read_ulog(path: str | Path) -> list[RotorSpeedLog]:
    """Reads a PX4 ULog into one :class:`RotorSpeedLog`."""
    p = Path(path)
    if p.stat().st_size == 0:
        raise LogReadError(p, "empty file")
    with p.open("rb") as fh:
        if not fh.read(7).startswith(b"ULog\x01\x12\x35"):
            raise LogReadError(p, "not a ULog file (bad magic)")
    from pyulog import ULog

    # An open file object, so the file is closed even when pyulog raises mid-parse.
    with warnings.catch_warnings(), p.open("rb") as fh:
        warnings.simplefilter("ignore", DeprecationWarning)
        ulog = ULog(fh, ["esc_status", "vehicle_attitude", "vehicle_status"])
    topics: dict[str, Any] = {}
    for d in ulog.data_list:
        if d.multi_id == 0 or d.name not in topics:
            topics.setdefault(d.name, d)
    es = topics.get("esc_status")
    if es is None or len(es.data.get("timestamp", [])) == 0:
        raise LogReadError(p, "no rotor speeds: the log has no esc_status topic")
    data = es.data
    n = int(np.max(data["esc_count"])) if "esc_count" in data else 0
    if n <= 0:
        n = sum(1 for k in data if k.endswith(".esc_rpm"))
    cols = [f"esc[{i}].esc_rpm" for i in range(n)]
    missing = [c for c in cols if c not in data]
    if n == 0 or missing:
        raise LogReadError(p, f"esc_status lacks rpm fields {missing or cols}")
    t0 = float(ulog.start_timestamp)
    t_s = (np.asarray(data["timestamp"], dtype=np.float64) - t0) * 1e-6
    rpm = np.column_stack([np.asarray(data[c], dtype=np.float64) for c in cols])
    check_rows(p, t_s, rpm, "esc_status")
    vs = topics.get("vehicle_status")
    armed = None
    vtype_name = None
    if vs is not None and len(vs.data.get("timestamp", [])):
        vt = vs.data["timestamp"]
        if "vehicle_type" in vs.data:
            types = np.asarray(vs.data["vehicle_type"])
            if not np.any(types == 1):
                name = _PX4_VEHICLE_TYPES.get(int(types[0]), str(int(types[0])))
                raise LogReadError(
                    p, f"vehicle_type is {name}, not a multirotor (rotary wing); refused"
                )
            vtype_name = "rotary_wing"
        if "arming_state" in vs.data:
            armed = (
                (np.asarray(vt, dtype=np.float64) - t0) * 1e-6,
                np.asarray(vs.data["arming_state"]) == _ARMING_STATE_ARMED,
            )
    attitude = None
    va = topics.get("vehicle_attitude")
    if va is not None and all(f"q[{i}]" in va.data for i in range(4)):
        q = np.column_stack([np.asarray(va.data[f"q[{i}]"], dtype=np.float64) for i in range(4)])
        roll, pitch = quaternion_roll_pitch_deg(q)
        attitude = ((np.asarray(va.data["timestamp"], dtype=np.float64) - t0) * 1e-6, roll, pitch)
    info = ulog.msg_info_dict
    meta: dict[str, Any] = {
        "firmware": f"{info.get('sys_name', 'PX4')} {info.get('ver_sw', '')}".strip(),
        "hardware": info.get("ver_hw"),
        "vehicle_type": vtype_name,
        "esc_count": n,
        "time_source": "PX4 boot clock (esc_status.timestamp, us)",
        "time_origin_us": t0,
    }
    return [
        RotorSpeedLog(
            path=str(p),
            format="ulog",
            index=0,
            t_s=t_s,
            rpm=rpm,
            motor_order="px4",
            attitude=attitude,
            armed=armed,
            meta=meta,
            t_log_s=t_s,
            attitude_source="logged" if attitude is not None else None,
        )
    ]
