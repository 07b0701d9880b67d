"""``cbefore replay``: run the monitor over a recorded flight log and summarise what it said.

The log is read with :func:`cbefore.sources.read_log`, fed through
:class:`cbefore.StreamMonitor` (resampling to the profile's rate) with ``push_many`` in chunks
of :data:`CHUNK_ROWS` rows (bit-identical to a single call), and summarised: duration,
telemetry rate, first warning and its dt_LOC, first "LOC now", the LOC label from attitude
(paper eq. 1) and the lead time, resampler counters, degraded / too-slow time and data-quality
issues. ``--json`` prints the summary as one JSON object, ``--events`` writes one JSON line per
state change.

Telemetry slower than the profile needs is refused (exit 4), never upsampled: use ``--rate HZ``
to rescale a preset's windows to the log's rate.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import sys
from collections.abc import Iterable
from pathlib import Path
from typing import IO, Any

import numpy as np
import numpy.typing as npt

import cbefore
from cbefore.errors import InputError, TelemetryTooSlowError
from cbefore.profiles import profile_from_args
from cbefore.sources import RotorSpeedLog, read_log

__all__ = ["CHUNK_ROWS", "register", "replay_log", "run"]

#: Rows per ``push_many`` call (progress granularity; results do not depend on it).
CHUNK_ROWS = 20_000
#: A motor whose reading does not change for this long while others do is reported stuck, s.
STUCK_S = 1.0
STATE_FORECAST = cbefore.STATE_NAMES.index("forecast")
STATE_LOC = cbefore.STATE_NAMES.index("loc")
STATE_DEGRADED = cbefore.STATE_NAMES.index("degraded")


class _TooSlow(TelemetryTooSlowError):
    """TelemetryTooSlowError with the CLI's remedy appended."""

    def __init__(self, source: object, measured_hz: float, required_hz: float, hint: str) -> None:
        super().__init__(source, measured_hz, required_hz)
        self.hint = hint

    def __str__(self) -> str:
        return f"{super().__str__()}; {self.hint}"


def register(subparsers: Any) -> None:
    """Adds the ``replay`` command to the CLI's subparsers."""
    p: argparse.ArgumentParser = subparsers.add_parser(
        "replay",
        help="run the monitor over a flight log and summarise its warnings",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("file", metavar="FILE", help="flight log (.tlog, .ulg, .bbl/.bfl, .csv)")
    src = p.add_mutually_exclusive_group()
    src.add_argument("--preset", help=f"built-in preset ({', '.join(cbefore.PRESETS)})")
    src.add_argument("--profile", metavar="FILE", help="profile JSON (cbefore calibrate)")
    p.add_argument(
        "--layout",
        help="motor layout naming the log's ESC order (required with --preset); "
        f"built-in: {', '.join(cbefore.BUILTIN_LAYOUTS)}",
    )
    p.add_argument(
        "--rate",
        default="auto",
        help="with --preset: rescale its windows to HZ (keeping durations); "
        "'auto' (default) keeps the preset's own rate and refuses slower telemetry",
    )
    p.add_argument("--format", dest="fmt", help="log format (default: from extension/magic)")
    p.add_argument("--log-index", type=int, help="only this log of the file (0-based)")
    p.add_argument("--method", choices=("linear", "zoh"), default="linear", help="resampling")
    p.add_argument("--idle-rpm", type=float, help="with --preset: idle speed of the gate, RPM")
    p.add_argument("--events", metavar="OUT.jsonl", help="write one JSON line per state change")
    p.add_argument("--json", action="store_true", help="print the summary as one JSON object")
    p.set_defaults(func=run)


def _finite_or_none(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


def _quality(log: RotorSpeedLog) -> tuple[npt.NDArray[np.bool_], list[str]]:
    """Rows usable by the monitor and human-readable issues (NaN/negative/stuck RPM, time)."""
    rpm, t = log.rpm, log.t_s
    issues: list[str] = []
    nonfinite = ~np.all(np.isfinite(rpm), axis=1)
    negative = np.any(rpm < 0, axis=1) & ~nonfinite
    if nonfinite.any():
        issues.append(f"{int(nonfinite.sum())} rows with NaN/inf RPM dropped")
    if negative.any():
        issues.append(
            f"{int(negative.sum())} rows with negative RPM dropped (reverse rotation or corrupt)"
        )
    ok = ~(nonfinite | negative)
    if t.size > 1:
        back = int(np.sum(np.diff(t) < 0))
        if back:
            issues.append(f"time goes backwards {back} times (rows dropped by the resampler)")
    # stuck: a motor constant for > STUCK_S while another motor changes and it is spinning
    if ok.sum() > 2 and rpm.shape[1] > 1:
        r, tt = rpm[ok], t[ok]
        changes = np.diff(r, axis=0) != 0
        anyother = changes.sum(axis=1)
        for k in range(r.shape[1]):
            same = ~changes[:, k] & (anyother > 0) & (r[1:, k] > 0)
            if not same.any():
                continue
            # longest run of `same`
            edges = np.diff(np.concatenate(([0], same.astype(np.int8), [0])))
            starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
            dur = tt[ends] - tt[starts]
            j = int(np.argmax(dur))
            if dur[j] > STUCK_S:
                issues.append(
                    f"motor {k} stuck at {r[starts[j], k]:.0f} RPM for {dur[j]:.2f} s "
                    f"from t={tt[starts[j]]:.2f} s while the others change"
                )
    return ok, issues


def _concat(parts: list[dict[str, Any]]) -> dict[str, Any]:
    if len(parts) == 1:
        return parts[0]
    out: dict[str, Any] = {}
    for k in parts[0]:
        if k == "events":
            out[k] = [e for p in parts for e in p[k]]
        else:
            out[k] = np.concatenate([p[k] for p in parts])
    return out


def push_chunked(
    sm: cbefore.StreamMonitor,
    t_s: npt.NDArray[np.float64],
    rpm: npt.NDArray[np.float64],
    armed: npt.NDArray[np.bool_] | None,
    chunk_rows: int = CHUNK_ROWS,
    progress: Any = None,
) -> dict[str, Any]:
    """Feeds the rows in chunks of ``chunk_rows``; returns the concatenated result columns."""
    parts: list[dict[str, Any]] = []
    n = t_s.shape[0]
    for a in range(0, n, chunk_rows):
        b = min(a + chunk_rows, n)
        res = sm.push_many(
            np.ascontiguousarray(t_s[a:b]),
            np.ascontiguousarray(rpm[a:b]),
            None if armed is None else np.ascontiguousarray(armed[a:b]),
        )
        d: dict[str, Any] = dict(res.to_dict())
        d["events"] = list(res.events)
        parts.append(d)
        if progress is not None:
            progress.update(b - a)
    return _concat(parts)


def _first(mask: npt.NDArray[np.bool_]) -> int | None:
    idx = np.flatnonzero(mask)
    return int(idx[0]) if idx.size else None


def replay_log(
    log: RotorSpeedLog,
    profile: cbefore.Profile,
    *,
    method: str = "linear",
    events_out: IO[str] | None = None,
    progress: Any = None,
    rate_hint: bool = True,
) -> dict[str, Any]:
    """Runs one log through a fresh StreamMonitor; returns its summary dict."""
    sm = cbefore.StreamMonitor(profile, method=method)
    required = float(sm.required_rate_hz)
    measured = log.measured_rate_hz
    if measured < required:
        hint = (
            f"with --preset, `--rate {math.floor(measured)}` rescales the preset's windows to "
            "this rate (slow telemetry is never upsampled)"
            if rate_hint
            else "calibrate a profile at this rate"
        )
        raise _TooSlow(f"{log.path} (log {log.index})", measured, required, hint)
    if log.n_motors != profile.layout.motor_count:
        raise InputError(
            f"{log.path} (log {log.index}): the log has {log.n_motors} rotor speeds, layout "
            f"`{profile.layout.name}` has {profile.layout.motor_count} motors"
        )
    ok, issues = _quality(log)
    if not ok.any():
        raise InputError(f"{log.path} (log {log.index}): no row has valid rotor speeds")
    t_s = np.ascontiguousarray(log.t_s[ok])
    rpm = np.ascontiguousarray(log.rpm[ok])
    armed = log.armed_at(t_s)
    cols = push_chunked(sm, t_s, rpm, armed, progress=progress)
    t = cols["t"]
    state = cols["state"]
    dt_loc = cols["dt_loc_s"]
    rate = float(profile.sample_rate_hz)
    names = cbefore.STATE_NAMES
    warn_i = _first((state == STATE_FORECAST) | (state == STATE_LOC))
    loc_i = _first(cols["loc_now"].astype(bool) | (state == STATE_LOC))
    label = log.loc_time_s()

    def at(i: int | None) -> dict[str, Any] | None:
        if i is None:
            return None
        ti = float(t[i])
        return {
            "t_s": ti,
            "t_log_s": log.to_log_time(ti),
            "state": names[int(state[i])],
            "dt_loc_s": _finite_or_none(float(dt_loc[i])),
        }

    first_warning = at(warn_i)
    lead = None
    if first_warning is not None and label is not None:
        lead = label - first_warning["t_s"]
    changes = np.flatnonzero(np.diff(state.astype(np.int16), prepend=-1) != 0)
    if events_out is not None:
        sigs = list(profile.signals)
        wins = [int(w) for w in profile.detector_windows]
        for i in changes:
            ev = {
                "log_index": log.index,
                "t": float(t[i]),
                "t_log": log.to_log_time(float(t[i])),
                "state": names[int(state[i])],
                "state_code": int(state[i]),
                "dt_loc": _finite_or_none(float(dt_loc[i])),
                "window_probability": {
                    str(w): _finite_or_none(float(v))
                    for w, v in zip(wins, cols["window_probability"][i], strict=True)
                },
                "posterior": {
                    s: {
                        str(w): _finite_or_none(float(v))
                        for w, v in zip(wins, cols["posterior"][i][k], strict=True)
                    }
                    for k, s in enumerate(sigs)
                },
            }
            events_out.write(json.dumps(ev, allow_nan=False) + "\n")
    counts = np.bincount(state, minlength=len(names))
    state_time = {names[k]: float(counts[k]) / rate for k in range(len(names))}
    input_events: dict[str, int] = {}
    for _, kind in cols["events"]:
        input_events[kind] = input_events.get(kind, 0) + 1
    stats = dict(sm.stats)
    if stats.get("gaps"):
        issues.append(f"{stats['gaps']} telemetry gaps (monitor restarted after each)")
    if stats.get("too_slow"):
        issues.append(f"{stats['too_slow']} too-slow spells (monitor degraded)")
    summary: dict[str, Any] = {
        "log_index": log.index,
        "format": log.format,
        "motor_order_hint": log.motor_order,
        "n_motors": log.n_motors,
        "rows": log.n_samples,
        "duration_s": log.duration_s,
        "measured_rate_hz": measured,
        "profile_rate_hz": rate,
        "required_rate_hz": required,
        "time_source": log.meta.get("time_source"),
        "processed_samples": len(t),
        "first_warning": first_warning,
        "first_loc_now": at(loc_i),
        "loc_label": (None if label is None else {"t_s": label, "t_log_s": log.to_log_time(label)}),
        "attitude_available": log.attitude is not None,
        "lead_time_s": lead,
        "warnings": int(
            np.sum(np.diff((state == STATE_FORECAST) | (state == STATE_LOC), prepend=False) > 0)
        ),
        "state_changes": len(changes),
        "state_time_s": state_time,
        "degraded_s": state_time["degraded"],
        "resampler": stats,
        "input_events": input_events,
        "issues": issues,
        "degraded": bool(issues) or state_time["degraded"] > 0,
        "meta": {k: v for k, v in log.meta.items() if _jsonable(v)},
    }
    return summary


def _jsonable(v: object) -> bool:
    try:
        json.dumps(v, allow_nan=False)
    except (TypeError, ValueError):
        return False
    return True


def _fmt_t(d: dict[str, Any] | None, log_clock: bool) -> str:
    if d is None:
        return "none"
    s = f"{d['t_s']:.2f} s"
    if log_clock and abs(d["t_log_s"] - d["t_s"]) > 0.005:
        s += f" (log time {d['t_log_s']:.2f} s)"
    return s


def format_summary(path: str, profile: cbefore.Profile, logs: Iterable[dict[str, Any]]) -> str:
    """The human-readable summary."""
    out = [f"replay {path}", f"  profile: {profile.name} @ {profile.sample_rate_hz:g} Hz"]
    for s in logs:
        tl = s["format"] == "tlog"
        out.append(
            f"log {s['log_index']} ({s['format']}, {s['n_motors']} motors, order hint "
            f"{s['motor_order_hint']}): {s['duration_s']:.2f} s, telemetry "
            f"{s['measured_rate_hz']:.1f} Hz -> {s['processed_samples']} samples"
        )
        fw = s["first_warning"]
        w = _fmt_t(fw, tl)
        if fw is not None:
            dt = fw["dt_loc_s"]
            w += f" [{fw['state']}, dt_LOC {dt:.2f} s]" if dt is not None else f" [{fw['state']}]"
        out.append(f"  first warning:  {w}   ({s['warnings']} warnings)")
        out.append(f"  first LOC now:  {_fmt_t(s['first_loc_now'], tl)}")
        if s["attitude_available"]:
            out.append(f"  LOC label (|roll| or |pitch| > 90 deg): {_fmt_t(s['loc_label'], tl)}")
        else:
            out.append("  LOC label: no attitude in the log")
        if s["lead_time_s"] is not None:
            out.append(f"  lead time (label - first warning): {s['lead_time_s']:.2f} s")
        r = s["resampler"]
        out.append(
            f"  resampler: {r.get('accepted', 0)} accepted, {r.get('duplicates', 0)} duplicates, "
            f"{r.get('out_of_order', 0)} out of order, {r.get('gaps', 0)} gaps, "
            f"{r.get('too_slow', 0)} too slow; degraded {s['degraded_s']:.2f} s"
        )
        for issue in s["issues"]:
            out.append(f"  DEGRADED: {issue}")
    return "\n".join(out)


def run(args: argparse.Namespace) -> int:
    """Entry point of ``cbefore replay``."""
    profile = profile_from_args(args)
    logs = read_log(args.file, args.fmt)
    if args.log_index is not None:
        chosen = [lg for lg in logs if lg.index == args.log_index]
        if not chosen:
            raise InputError(
                f"{args.file}: no log {args.log_index}; the file has logs "
                f"{', '.join(str(lg.index) for lg in logs)}"
            )
        logs = chosen
    total = sum(lg.n_samples for lg in logs)
    from tqdm import tqdm

    show = not args.json and sys.stderr.isatty() and total > CHUNK_ROWS
    summaries: list[dict[str, Any]] = []
    with contextlib.ExitStack() as stack:
        ev_fh: IO[str] | None = None
        if args.events:
            ev_fh = stack.enter_context(Path(args.events).open("w", encoding="utf-8"))
        bar = stack.enter_context(tqdm(total=total, unit="rows", file=sys.stderr, disable=not show))
        for lg in logs:
            summaries.append(
                replay_log(
                    lg,
                    profile,
                    method=args.method,
                    events_out=ev_fh,
                    progress=bar,
                    rate_hint=bool(args.preset),
                )
            )
    if args.json:
        doc = {
            "command": "replay",
            "file": str(args.file),
            "profile": profile.name,
            "layout": profile.layout.name,
            "profile_rate_hz": float(profile.sample_rate_hz),
            "method": args.method,
            "logs": summaries,
        }
        print(json.dumps(doc, allow_nan=False))
    else:
        print(format_summary(str(args.file), profile, summaries))
    return 0
