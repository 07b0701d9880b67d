"""One streaming path for a whole log: :func:`run_stream`.

Replay, calibration, evaluation, sweeps and the demo run every log through this function, so a
profile is calibrated, scored and replayed on exactly the same numbers. It feeds
:class:`cbefore.StreamMonitor`, in which the core does everything that decides a number: input
cleaning (rows with a non-finite or negative rotor speed are dropped and counted), resampling
to the profile's rate, the too-slow rule, gaps, and the monitor. Rows go in chunks of
:data:`CHUNK_ROWS` (for progress; the result is bit-identical to one call). At the end the
core's verdict on the whole log decides whether it is refused (:func:`check_verdict`). The
log's attitude, where it has one, goes in as each row's tilt (:func:`row_tilt`: the last
attitude sample at or before the row, as the daemon has it live), which the core's
bounded-oscillation advisory needs. The daemon feeds the same ``StreamMonitor`` live, one row
at a time.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
import numpy.typing as npt

from cbefore._core import STATE_CODES, LogVerdict, Profile, StreamMonitor
from cbefore.errors import InputError, TelemetryTooSlowError
from cbefore.sources.base import RotorSpeedLog

__all__ = [
    "CHUNK_ROWS",
    "MonitorColumns",
    "StreamResult",
    "check_verdict",
    "log_name",
    "onsets",
    "row_tilt",
    "run_stream",
]

#: Rows per ``push_many`` call (progress granularity; results do not depend on it).
CHUNK_ROWS = 20_000

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]

_WARNING = (STATE_CODES["forecast"], STATE_CODES["loc"])
_OSCILLATION = STATE_CODES["oscillation"]
_INACTIVE = STATE_CODES["inactive"]


class MonitorColumns(Protocol):
    """The per-sample columns readers of a run use (baselines, plots): satisfied by a
    :class:`cbefore.RunResult` (``Monitor.run``) and a :class:`StreamResult`."""

    @property
    def t(self) -> FloatArray: ...
    @property
    def state(self) -> npt.NDArray[np.uint8]: ...
    @property
    def reason(self) -> npt.NDArray[np.uint8]: ...
    @property
    def detrended(self) -> FloatArray: ...
    @property
    def ews(self) -> FloatArray: ...
    @property
    def prior(self) -> FloatArray: ...
    @property
    def window_probability(self) -> FloatArray: ...
    @property
    def new_detection(self) -> BoolArray: ...
    @property
    def dt_loc_s(self) -> FloatArray: ...
    @property
    def loc_now(self) -> BoolArray: ...


def onsets(cond: BoolArray) -> npt.NDArray[np.intp]:
    """Indices where ``cond`` becomes True (index 0 when it starts True): one per episode."""
    c = np.asarray(cond, dtype=bool)
    if c.size == 0:
        return np.empty(0, dtype=np.intp)
    prev = np.concatenate(([False], c[:-1]))
    return np.flatnonzero(c & ~prev)


@dataclass(frozen=True, eq=False)
class StreamResult:
    """The monitor's output for one log, one row per uniform-rate sample, and the input's
    account. Columns are named and shaped as :class:`cbefore.RunResult`'s (``K`` signals,
    ``d`` windows): ``t`` (N,) grid time on the log's ``t_s`` clock, ``state`` / ``reason``
    codes, ``ews`` (N, K), ``prior`` / ``posterior`` (N, K, d), ``window_probability`` (N, d),
    ``dt_loc_s`` (N,) NaN without a forecast."""

    t: FloatArray
    sample: npt.NDArray[np.uint64]
    state: npt.NDArray[np.uint8]
    reason: npt.NDArray[np.uint8]
    detrended: FloatArray
    ews: FloatArray
    prior: FloatArray
    posterior: FloatArray
    window_probability: FloatArray
    new_detection: BoolArray
    active: BoolArray
    dt_loc_s: FloatArray
    loc_now: BoolArray
    #: The oscillation advisory's amplitude (rotor-speed differences relative to the collective).
    oscillation_amplitude: FloatArray
    #: Input events ``(row time, kind)`` as the core reported them (``INPUT_EVENTS``).
    events: tuple[tuple[float, str], ...]
    #: ``StreamMonitor.stats`` at the end (resampler counters and rows dropped by cleaning).
    stats: Mapping[str, int]
    #: The core's verdict on the whole log (``usable`` when :func:`run_stream` returned).
    verdict: LogVerdict
    #: The input rate the profile needs, Hz.
    required_rate_hz: float

    def __len__(self) -> int:
        return int(self.t.shape[0])

    @property
    def warning(self) -> BoolArray:
        """Rows with a forecast or LOC-now issued."""
        return np.isin(self.state, _WARNING)

    @property
    def oscillation(self) -> BoolArray:
        """Rows in the bounded-oscillation advisory (not a LOC warning)."""
        return np.asarray(self.state == _OSCILLATION)

    @property
    def monitored(self) -> BoolArray:
        """Rows where the activity gate let the monitor run (state not ``inactive``)."""
        return np.asarray(self.state != _INACTIVE)

    def event_counts(self) -> dict[str, int]:
        """How often each input event occurred."""
        out: dict[str, int] = {}
        for _, kind in self.events:
            out[kind] = out.get(kind, 0) + 1
        return out


def log_name(log: RotorSpeedLog) -> str:
    """``path (log i)``, how errors name a log."""
    return f"{log.path} (log {log.index})"


def check_verdict(verdict: LogVerdict, source: str, stats: Mapping[str, int]) -> None:
    """Raises what the core's verdict on a whole log means: TelemetryTooSlowError when most
    of it arrived too slowly for the profile, InputError when no row had usable rotor speeds.
    """
    if verdict.kind == "no_valid_rows":
        raise InputError(f"{source}: no row has valid rotor speeds")
    if verdict.kind == "too_slow":
        dropped = stats.get("non_finite_rows", 0) + stats.get("negative_rows", 0)
        err = TelemetryTooSlowError(
            source, float(verdict.rate_hz or 0.0), float(verdict.required_hz or 0.0)
        )
        if dropped:
            err = err.with_hint(
                f"{dropped} rows with unusable rotor speeds (non-finite or negative) were "
                "dropped; use a profile made for this rate"
            )
        raise err


def row_tilt(log: RotorSpeedLog) -> FloatArray | None:
    """Each row's tilt ``max(|roll|, |pitch|)``, degrees, from the last attitude sample at or
    before the row's ``t_s`` (NaN before the first); None when the log has no attitude."""
    if log.attitude is None:
        return None
    at, roll, pitch = log.attitude
    tilt = np.maximum(np.abs(np.asarray(roll, dtype=np.float64)), np.abs(pitch))
    i = np.searchsorted(np.asarray(at), log.t_s, side="right") - 1
    out = np.full(log.t_s.shape, np.nan)
    ok = i >= 0
    out[ok] = tilt[i[ok]]
    return out


def _concat(parts: list[dict[str, Any]]) -> dict[str, Any]:
    if len(parts) == 1:
        return parts[0]
    return {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}


def run_stream(
    log: RotorSpeedLog,
    profile: Profile,
    *,
    method: str = "linear",
    chunk_rows: int = CHUNK_ROWS,
    progress: Callable[[int], None] | None = None,
) -> StreamResult:
    """Runs ``log`` through a fresh ``StreamMonitor`` of ``profile`` (resampling ``method``
    ``linear`` or ``zoh``); ``progress(rows)`` is called after each chunk.

    Raises InputError when the log's motor count does not match the layout or no row is
    usable, TelemetryTooSlowError when the core's verdict refuses the log as too slow (the
    caller adds the remedy its users have, e.g. a ``--rate`` option).
    """
    if log.n_motors != profile.layout.motor_count:
        raise InputError(
            f"{log_name(log)}: the log has {log.n_motors} rotor speeds, layout "
            f"`{profile.layout.name}` has {profile.layout.motor_count} motors"
        )
    if chunk_rows < 1:
        raise InputError(f"chunk_rows = {chunk_rows}; allowed: >= 1")
    sm = StreamMonitor(profile, method=method)
    armed = log.armed_at(log.t_s)
    tilt = row_tilt(log)
    parts: list[dict[str, Any]] = []
    events: list[tuple[float, str]] = []
    n = log.n_samples
    for a in range(0, n, chunk_rows):
        b = min(a + chunk_rows, n)
        res = sm.push_many(
            np.ascontiguousarray(log.t_s[a:b]),
            np.ascontiguousarray(log.rpm[a:b]),
            None if armed is None else np.ascontiguousarray(armed[a:b]),
            None if tilt is None else np.ascontiguousarray(tilt[a:b]),
        )
        parts.append(dict(res.to_dict()))
        events.extend(res.events)
        if progress is not None:
            progress(b - a)
    if not parts:
        parts.append(dict(sm.push_many(np.empty(0), np.empty((0, log.n_motors))).to_dict()))
    stats = dict(sm.stats)
    verdict = sm.verdict()
    check_verdict(verdict, log_name(log), stats)
    c = {k: np.asarray(v) for k, v in _concat(parts).items()}
    return StreamResult(
        t=c["t"],
        sample=c["sample"],
        state=c["state"],
        reason=c["reason"],
        detrended=c["detrended"],
        ews=c["ews"],
        prior=c["prior"],
        posterior=c["posterior"],
        window_probability=c["window_probability"],
        new_detection=c["new_detection"],
        active=c["active"],
        dt_loc_s=c["dt_loc_s"],
        loc_now=c["loc_now"],
        oscillation_amplitude=c["oscillation_amplitude"],
        events=tuple(events),
        stats=stats,
        verdict=verdict,
        required_rate_hz=float(sm.required_rate_hz),
    )
