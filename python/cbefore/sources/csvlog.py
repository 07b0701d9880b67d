"""CSV rotor-speed logs (the format cbefore's simulator writes).

Format (docs/readers.md "CSV")::

    # layout: betaflight-quadx        <- optional leading `# key: value` lines -> meta
    # vehicle: sim quad
    t_s,rpm_0,rpm_1,rpm_2,rpm_3,roll_deg,pitch_deg,armed
    0.000,0,0,0,0,0.0,0.0,0
    0.002,1234.5,...

``t_s`` seconds (any origin), ``rpm_0..rpm_{M-1}`` mechanical RPM in ESC order (M >= 1,
consecutive); ``roll_deg``, ``pitch_deg`` (both or neither) and ``armed`` (0/1, true/false)
optional. Other columns are refused, so a misspelt header cannot be silently ignored.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import numpy as np

from cbefore.errors import LogReadError
from cbefore.sources.base import RotorSpeedLog, check_rows

__all__ = ["read_csv", "write_csv"]

_RPM = re.compile(r"^rpm_(\d+)$")
_TRUE = {"1", "true", "yes", "armed", "1.0"}
_FALSE = {"0", "false", "no", "disarmed", "0.0", ""}


def _armed(s: str | bytes) -> float:
    v = (s.decode() if isinstance(s, bytes) else s).strip().lower()
    if v in _TRUE:
        return 1.0
    if v in _FALSE:
        return 0.0
    raise ValueError(f"armed value {v!r} is not 0/1/true/false")


def read_csv(path: str | Path) -> list[RotorSpeedLog]:
    """Reads one CSV rotor-speed log."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except UnicodeDecodeError as e:
        raise LogReadError(p, f"not a text CSV file (byte {e.start} is not UTF-8)") from e
    if not text.strip():
        raise LogReadError(p, "empty file")
    lines = text.splitlines()
    meta: dict[str, Any] = {}
    i = 0
    while i < len(lines) and (lines[i].startswith("#") or not lines[i].strip()):
        comment = lines[i].lstrip("#").strip()
        if ":" in comment:
            k, v = comment.split(":", 1)
            meta[k.strip()] = v.strip()
        i += 1
    if i >= len(lines):
        raise LogReadError(p, "no header line `t_s,rpm_0,...`")
    header = [h.strip() for h in lines[i].split(",")]
    if not header or header[0] != "t_s":
        raise LogReadError(p, f"line {i + 1}: header must start with `t_s`, got `{lines[i][:60]}`")
    rpm_idx = [int(m.group(1)) for h in header if (m := _RPM.match(h))]
    if not rpm_idx or rpm_idx != list(range(len(rpm_idx))):
        raise LogReadError(p, f"line {i + 1}: need consecutive rpm_0..rpm_{{M-1}} columns")
    known = {"t_s", "roll_deg", "pitch_deg", "armed"} | {f"rpm_{k}" for k in rpm_idx}
    extra = [h for h in header if h not in known]
    if extra or len(set(header)) != len(header):
        raise LogReadError(p, f"line {i + 1}: unknown or repeated columns {extra or header}")
    if ("roll_deg" in header) != ("pitch_deg" in header):
        raise LogReadError(p, f"line {i + 1}: roll_deg and pitch_deg must come together")
    converters: dict[int | str, Any] = {}
    if "armed" in header:
        converters[header.index("armed")] = _armed
    body = [ln for ln in lines[i + 1 :] if ln.strip() and not ln.startswith("#")]
    if not body:
        raise LogReadError(p, "no data rows after the header")
    try:
        arr = np.loadtxt(body, delimiter=",", ndmin=2, dtype=np.float64, converters=converters)
    except ValueError as e:
        raise LogReadError(p, f"bad data row: {e}") from e
    if arr.shape[1] != len(header):
        raise LogReadError(p, f"rows have {arr.shape[1]} fields, header has {len(header)}")
    col = {h: j for j, h in enumerate(header)}
    t_s = np.ascontiguousarray(arr[:, 0])
    rpm = np.ascontiguousarray(arr[:, [col[f"rpm_{k}"] for k in rpm_idx]])
    check_rows(p, t_s, rpm, "csv")
    attitude = None
    if "roll_deg" in col:
        attitude = (t_s.copy(), arr[:, col["roll_deg"]].copy(), arr[:, col["pitch_deg"]].copy())
    armed = (t_s.copy(), arr[:, col["armed"]] > 0.5) if "armed" in col else None
    layout = str(meta.get("layout", ""))
    order = layout.split("-")[0] if layout else str(meta.get("motor_order", "unknown"))
    meta.setdefault("time_source", "t_s column")
    return [
        RotorSpeedLog(
            path=str(p),
            format="csv",
            index=0,
            t_s=t_s,
            rpm=rpm,
            motor_order=order,
            attitude=attitude,
            armed=armed,
            meta=meta,
            t_log_s=t_s,
        )
    ]


def write_csv(
    path: str | Path,
    t_s: np.ndarray[Any, Any],
    rpm: np.ndarray[Any, Any],
    *,
    roll_deg: np.ndarray[Any, Any] | None = None,
    pitch_deg: np.ndarray[Any, Any] | None = None,
    armed: np.ndarray[Any, Any] | None = None,
    meta: dict[str, str] | None = None,
) -> None:
    """Writes the CSV format :func:`read_csv` reads (for tests and tools)."""
    rpm = np.asarray(rpm, dtype=np.float64)
    cols = [np.asarray(t_s, dtype=np.float64)[:, None], rpm]
    header = ["t_s"] + [f"rpm_{k}" for k in range(rpm.shape[1])]
    if roll_deg is not None and pitch_deg is not None:
        cols += [np.asarray(roll_deg)[:, None], np.asarray(pitch_deg)[:, None]]
        header += ["roll_deg", "pitch_deg"]
    if armed is not None:
        cols.append(np.asarray(armed, dtype=np.float64)[:, None])
        header.append("armed")
    lines = [f"# {k}: {v}" for k, v in (meta or {}).items()] + [",".join(header)]
    with Path(path).open("w", encoding="utf-8") as fh:
        fh.write("\n".join(lines) + "\n")
        np.savetxt(fh, np.hstack(cols), delimiter=",", fmt="%.9g")
