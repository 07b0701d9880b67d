"""Flight labels: when the dangerous manoeuvre starts and when LOC happens.

Sources, in order: a sidecar ``<log>.labels.json`` (written by ``cbefore simulate`` /
``cbefore dataset``; times in seconds on the reader's ``t_s`` clock, i.e. from the first
rotor-speed sample), then the log's attitude (paper eq. 1: first sample with |roll| or
|pitch| > 90 deg; source ``"attitude (estimated)"`` when the reader estimated it from gyro and
accelerometer, see :mod:`cbefore.sources.attitude`). A log with neither has no LOC label.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from cbefore.errors import LogReadError
from cbefore.sources.base import RotorSpeedLog

__all__ = ["FlightLabels", "labels_for", "read_sidecar", "sidecar_path"]

#: Largest sidecar read, bytes.
MAX_SIDECAR_BYTES = 1024 * 1024


@dataclass(frozen=True)
class FlightLabels:
    """Labels of one flight; times on the log's ``t_s`` clock, seconds."""

    loc_time_s: float | None
    manoeuvre_start_s: float | None
    scenario: str | None
    source: str  # "sidecar", "attitude", "attitude (estimated)" or "none"
    flyaway_time_s: float | None = None

    @property
    def is_loc(self) -> bool:
        """True for a flight that reaches LOC (eq. 1)."""
        return self.loc_time_s is not None


def sidecar_path(log_path: str | os.PathLike[str]) -> Path:
    """``<log>.labels.json`` next to the log."""
    p = Path(log_path)
    return p.with_name(p.name + ".labels.json")


def _opt_float(d: dict[str, Any], key: str, path: Path) -> float | None:
    v = d.get(key)
    if v is None:
        return None
    if isinstance(v, bool) or not isinstance(v, int | float):
        raise LogReadError(path, f"label `{key}` must be a number or null, got {v!r}")
    return float(v)


def read_sidecar(log_path: str | os.PathLike[str]) -> dict[str, Any] | None:
    """The sidecar's ``labels`` object, or None when there is no sidecar."""
    p = sidecar_path(log_path)
    if not p.exists():
        return None
    try:
        if p.stat().st_size > MAX_SIDECAR_BYTES:
            raise LogReadError(p, "label sidecar is too large")
        doc = json.loads(p.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
        raise LogReadError(p, f"cannot read label sidecar: {e}") from e
    labels = doc.get("labels") if isinstance(doc, dict) else None
    if not isinstance(labels, dict):
        raise LogReadError(p, "label sidecar has no `labels` object")
    return labels


def labels_for(log: RotorSpeedLog) -> FlightLabels:
    """Labels of ``log`` from its sidecar, else from its attitude (eq. 1)."""
    side = read_sidecar(log.path)
    if side is not None:
        p = sidecar_path(log.path)
        scenario = side.get("scenario")
        return FlightLabels(
            loc_time_s=_opt_float(side, "loc_time_s", p),
            manoeuvre_start_s=_opt_float(side, "manoeuvre_start_s", p),
            scenario=str(scenario) if scenario is not None else None,
            source="sidecar",
            flyaway_time_s=_opt_float(side, "flyaway_time_s", p),
        )
    if log.attitude is not None:
        return FlightLabels(
            loc_time_s=log.loc_time_s(),
            manoeuvre_start_s=None,
            scenario=None,
            source="attitude (estimated)" if log.attitude_source == "estimated" else "attitude",
        )
    return FlightLabels(loc_time_s=None, manoeuvre_start_s=None, scenario=None, source="none")
