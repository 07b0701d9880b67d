"""Writers for simulated flights: CSV, MAVLink ``.tlog`` and the ``.labels.json`` sidecar.

CSV (the format :mod:`cbefore.sources.csvlog` reads)::

    # layout: betaflight-quadx
    # source: cbefore-sim
    t_s,rpm_0,rpm_1,rpm_2,rpm_3,roll_deg,pitch_deg,armed

``rpm_j`` is ESC index j (0-based) in the layout's order, i.e. Betaflight motor j + 1.

tlog: a sequence of [8-byte big-endian uint64 receive time, microseconds][MAVLink 2 packet]:
``HEARTBEAT`` at 1 Hz (MAV_TYPE_QUADROTOR, armed flag 128 in ``base_mode``), ``ESC_STATUS``
(#291; index 0, ``time_usec`` = flight time, rpm[4], voltage[4], current[4]) and ``ATTITUDE``
(rad, rad/s) at the telemetry rate. Receive times are a fixed epoch plus the flight time, so a
flight always gives the same bytes. The dialect with ESC_STATUS comes from
:func:`cbefore.sources.mavlink.load_dialect` (PyPI pymavlink has none that includes it).

Sidecar ``<file>.labels.json``: ``{"labels": Flight.labels, "seed": ..., "cbefore_version": ...}``.
"""

from __future__ import annotations

import json
import os
import struct
from pathlib import Path
from typing import Any

import numpy as np

from cbefore import __version__
from cbefore.errors import ConfigError
from cbefore.sim.flight import Flight
from cbefore.sim.platforms import get_platform

__all__ = [
    "TLOG_EPOCH_S",
    "labels_path",
    "write_csv",
    "write_flight",
    "write_labels",
    "write_tlog",
]

#: Receive-time origin of written tlogs: 2024-01-01T00:00:00Z (seconds since the Unix epoch).
TLOG_EPOCH_S = 1_704_067_200
_TS = struct.Struct(">Q")


def labels_path(path: str | os.PathLike[str]) -> Path:
    """``<file>.labels.json`` next to ``path``."""
    p = Path(path)
    return p.with_name(p.name + ".labels.json")


def write_labels(flight: Flight, path: str | os.PathLike[str]) -> Path:
    """Writes the label sidecar of the flight file ``path``; returns the sidecar's path."""
    out = labels_path(path)
    doc = {"labels": flight.labels, "seed": flight.seed, "cbefore_version": __version__}
    out.write_text(json.dumps(doc, indent=2, sort_keys=True) + "\n", encoding="utf-8")
    return out


def write_csv(flight: Flight, path: str | os.PathLike[str]) -> Path:
    """Writes the flight as CSV (see the module docstring)."""
    p = Path(path)
    meta = {
        "layout": flight.layout,
        "source": "cbefore-sim",
        "scenario": flight.scenario,
        "platform": flight.platform,
        "seed": str(flight.seed),
        "rate_hz": f"{flight.rate_hz:g}",
    }
    n_motors = flight.rpm.shape[1]
    header = ["t_s", *(f"rpm_{j}" for j in range(n_motors)), "roll_deg", "pitch_deg", "armed"]
    cols = np.column_stack(
        [flight.t_s, flight.rpm, flight.roll_deg, flight.pitch_deg, flight.armed.astype(float)]
    )
    fmt = ["%.6f"] + ["%.12g"] * n_motors + ["%.6f", "%.6f", "%d"]
    with p.open("w", encoding="utf-8", newline="\n") as fh:
        for k, v in meta.items():
            fh.write(f"# {k}: {v}\n")
        fh.write(",".join(header) + "\n")
        np.savetxt(fh, cols, delimiter=",", fmt=fmt)
    return p


def _battery(flight: Flight) -> tuple[np.ndarray[Any, Any], np.ndarray[Any, Any]]:
    """Per-ESC voltage [V] and current [A]: a simple sagging pack, current ~ (w / w_max)^3."""
    try:
        plat = get_platform(flight.platform)
        max_rpm = plat.max_rpm
        cells = 4.0 if plat.mass_kg > 0.1 else 2.0
        i_max = 25.0 if plat.mass_kg > 0.1 else 5.0
    except ConfigError:
        max_rpm = max(float(np.max(flight.rpm)), 1.0)
        cells, i_max = 4.0, 20.0
    load = np.clip(flight.rpm / max_rpm, 0.0, 1.2) ** 3
    current = i_max * load
    volt = cells * (4.1 - 0.35 * np.mean(load, axis=1, keepdims=True)) * np.ones_like(load)
    return volt, current


def write_tlog(flight: Flight, path: str | os.PathLike[str]) -> Path:
    """Writes the flight as a MAVLink 2 tlog (see the module docstring)."""
    from cbefore import mavlink_ids as ids
    from cbefore.sources.mavlink import load_dialect

    dialect = load_dialect()
    mav = dialect.MAVLink(None, srcSystem=1, srcComponent=1)
    t = flight.t_s
    roll = np.radians(flight.roll_deg)
    pitch = np.radians(flight.pitch_deg)
    yaw = np.radians(flight.yaw_deg)
    if len(t) > 1:
        rates = [np.gradient(np.unwrap(a), t) for a in (roll, pitch, yaw)]
    else:
        rates = [np.zeros_like(t)] * 3
    volt, current = _battery(flight)
    rpm_i = np.round(flight.rpm).astype(np.int64)
    base_us = TLOG_EPOCH_S * 1_000_000
    chunks: list[bytes] = []
    next_hb = 0.0
    for i in range(len(t)):
        ti = float(t[i])
        t_us = round(ti * 1e6)
        stamp = _TS.pack(base_us + t_us)
        while ti >= next_hb:
            armed = bool(flight.armed[i])
            hb = mav.heartbeat_encode(
                ids.MAV_TYPE_QUADROTOR,
                ids.MAV_AUTOPILOT_GENERIC,
                (ids.MAV_MODE_FLAG_SAFETY_ARMED if armed else 0)
                | ids.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                0,
                ids.MAV_STATE_ACTIVE if armed else ids.MAV_STATE_STANDBY,
            )
            chunks.append(_TS.pack(base_us + round(next_hb * 1e6)) + hb.pack(mav))
            next_hb += 1.0
        esc = mav.esc_status_encode(
            0,
            t_us,
            [int(v) for v in rpm_i[i, :4]],
            [float(v) for v in volt[i, :4]],
            [float(v) for v in current[i, :4]],
        )
        chunks.append(stamp + esc.pack(mav))
        att = mav.attitude_encode(
            round(ti * 1000.0) & 0xFFFFFFFF,
            float(roll[i]),
            float(pitch[i]),
            float(yaw[i]),
            float(rates[0][i]),
            float(rates[1][i]),
            float(rates[2][i]),
        )
        chunks.append(stamp + att.pack(mav))
    p = Path(path)
    p.write_bytes(b"".join(chunks))
    return p


def write_flight(
    flight: Flight, path: str | os.PathLike[str], fmt: str | None = None, *, labels: bool = True
) -> Path:
    """Writes ``flight`` as ``fmt`` (``csv`` or ``tlog``; default from the extension) plus its
    label sidecar; returns the flight file's path."""
    p = Path(path)
    kind = (fmt or p.suffix.lstrip(".")).lower()
    if kind == "csv":
        write_csv(flight, p)
    elif kind == "tlog":
        write_tlog(flight, p)
    else:
        raise ConfigError(f"unknown flight file format `{kind}` for {p} (use .csv or .tlog)")
    if labels:
        write_labels(flight, p)
    return p
