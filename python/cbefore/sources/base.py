"""The common result type of every reader, :class:`RotorSpeedLog`, and shared checks."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from cbefore.errors import LogReadError

__all__ = [
    "ATTITUDE_SOURCES",
    "BoolArray",
    "FloatArray",
    "RotorSpeedLog",
    "check_rows",
    "median_rate_hz",
]

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]

#: Largest |roll| or |pitch| before loss of control is declared (paper eq. 1), degrees.
LOC_ANGLE_DEG = 90.0

#: Where ``RotorSpeedLog.attitude`` came from: written by the autopilot's own estimator, or
#: estimated by cbefore from the logged gyro and accelerometer (:mod:`cbefore.sources.attitude`).
ATTITUDE_SOURCES = ("logged", "estimated")


def median_rate_hz(t_s: FloatArray) -> float:
    """Rate from the median positive sample interval (0.0 when it cannot be measured)."""
    if t_s.size < 2:
        return 0.0
    d = np.diff(t_s)
    d = d[d > 0]
    if d.size == 0:
        return 0.0
    return float(1.0 / np.median(d))


@dataclass(frozen=True, eq=False)
class RotorSpeedLog:
    """One flight log's rotor speeds (and attitude / arming when the log has them).

    ``t_s`` is the clock that drives the monitor (see docs/readers.md "Time source");
    ``t_log_s`` is the same rows' time on the log's own record clock (seconds from the log's
    first message: tlog receive time, or ``t_s`` when the format has one clock). ``rpm`` is in
    ESC order; ``motor_order`` only hints which autopilot numbered the ESCs.

    ``attitude_source`` is ``"logged"`` (the autopilot's attitude) or ``"estimated"`` (from the
    log's gyro and accelerometer) when ``attitude`` is set, else None; a reader that leaves it
    unset with an attitude gets ``"logged"``. ``rate_remedy`` says, for a source that logs rotor
    speed slowly, which setting of the autopilot raises the rate (for too-slow messages).

    ``messages``: columns of other recorded messages the reader kept, by message name (tlog:
    ``GLOBAL_POSITION_INT`` and ``NAV_CONTROLLER_OUTPUT`` as the decoder gives them, header
    and fields, plus ``t_log_s``, each row's receive time on the ``t_log_s`` clock), so their
    users (:mod:`cbefore.flyaway_kind`) need not read the file again; empty for other formats.
    """

    path: str
    format: str
    index: int
    t_s: FloatArray
    rpm: FloatArray
    motor_order: str
    attitude: tuple[FloatArray, FloatArray, FloatArray] | None = None
    armed: tuple[FloatArray, BoolArray] | None = None
    meta: dict[str, Any] = field(default_factory=dict)
    t_log_s: FloatArray | None = None
    attitude_source: str | None = None
    rate_remedy: str | None = None
    messages: dict[str, dict[str, npt.NDArray[Any]]] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.attitude is None:
            source = None
        else:
            source = self.attitude_source or "logged"
            if source not in ATTITUDE_SOURCES:
                raise ValueError(f"attitude_source must be one of {ATTITUDE_SOURCES}: {source!r}")
        object.__setattr__(self, "attitude_source", source)

    @property
    def n_samples(self) -> int:
        """Rows."""
        return int(self.t_s.shape[0])

    @property
    def n_motors(self) -> int:
        """Columns of ``rpm``."""
        return int(self.rpm.shape[1])

    @property
    def duration_s(self) -> float:
        """Time from the first to the last row."""
        return float(self.t_s[-1] - self.t_s[0]) if self.n_samples else 0.0

    @property
    def measured_rate_hz(self) -> float:
        """Telemetry rate from the median row interval, Hz."""
        return median_rate_hz(self.t_s)

    def loc_time_s(self) -> float | None:
        """First time |roll| or |pitch| exceeds 90 deg (paper eq. 1), on ``t_s``'s clock."""
        if self.attitude is None:
            return None
        t, roll, pitch = self.attitude
        bad = (np.abs(roll) > LOC_ANGLE_DEG) | (np.abs(pitch) > LOC_ANGLE_DEG)
        idx = np.flatnonzero(bad)
        return float(t[idx[0]]) if idx.size else None

    def to_log_time(self, t: float) -> float:
        """Maps a time on ``t_s``'s clock to the log's record clock (``t_log_s``)."""
        if self.t_log_s is None or self.n_samples < 2:
            return float(t)
        return float(np.interp(t, self.t_s, self.t_log_s))

    def armed_at(self, t_s: FloatArray) -> BoolArray | None:
        """The armed flag at each of ``t_s`` (last known state; False before the first)."""
        if self.armed is None:
            return None
        at, av = self.armed
        if at.size == 0:
            return None
        idx = np.searchsorted(at, t_s, side="right") - 1
        out = np.zeros(t_s.shape, dtype=bool)
        ok = idx >= 0
        out[ok] = av[idx[ok]]
        return out


def check_rows(path: str | Path, t_s: FloatArray, rpm: FloatArray, what: str) -> None:
    """Raises LogReadError when the rows cannot be used (no rows, non-finite time)."""
    if t_s.ndim != 1 or rpm.ndim != 2 or rpm.shape[0] != t_s.shape[0]:
        raise LogReadError(path, f"{what}: inconsistent shapes {t_s.shape} / {rpm.shape}")
    if t_s.shape[0] == 0:
        raise LogReadError(path, f"{what}: no rotor-speed samples")
    if rpm.shape[1] == 0:
        raise LogReadError(path, f"{what}: no rotor-speed columns")
    if not np.all(np.isfinite(t_s)):
        raise LogReadError(path, f"{what}: non-finite timestamps")
