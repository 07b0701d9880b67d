"""``cbefore replay``: run the monitor over a recorded flight log and summarise what it said.

The log is read with :func:`cbefore.sources.read_log` and run through the one streaming path,
:func:`cbefore.stream.run_stream` (input cleaning, resampling to the profile's rate, the
too-slow rule and the monitor, all in the core), then summarised: duration, telemetry rate,
first warning and its dt_LOC, the number of warning episodes, first "LOC now", the
bounded-oscillation advisory (first, episodes, time; not a warning), the LOC label
from attitude (paper eq. 1) and the lead time, the input account (rows dropped, gaps, too-slow
spells), time per state and per degraded reason, and data-quality issues. ``--json`` prints
the summary as one JSON object, ``--events`` writes one JSON line per change of state or
reason (:mod:`cbefore.events`, the daemon's schema).

A log mostly slower than the profile needs is refused (exit 4), never upsampled: use
``--rate HZ`` to rescale a preset's windows to the log's rate.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import sys
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import IO, Any

import numpy as np
import numpy.typing as npt

import cbefore
from cbefore._core import REASON_NAMES, STATE_CODES, STATE_NAMES
from cbefore.errors import InputError, TelemetryTooSlowError
from cbefore.events import StateEventBuilder, json_line
from cbefore.flyaway_kind import log_vertical_track, warning_kinds
from cbefore.labels import EQ1, LABEL_RULE_HELP, LabelRule, loc_time_by_rule, parse_label_rule
from cbefore.profiles import profile_from_args
from cbefore.sources import RotorSpeedLog, read_log
from cbefore.stream import CHUNK_ROWS, StreamResult, onsets, run_stream

__all__ = ["register", "replay_log", "run"]

#: A motor whose reading does not change for this long while others do is reported stuck, s.
STUCK_S = 1.0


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
    p.add_argument(
        "--events", metavar="OUT.jsonl", help="write one JSON line per change of state or reason"
    )
    p.add_argument("--json", action="store_true", help="print the summary as one JSON object")
    p.add_argument("--label-rule", default="eq1", metavar="RULE", help=LABEL_RULE_HELP)
    p.set_defaults(func=run)


def _finite_or_none(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


def _stuck_motors(log: RotorSpeedLog) -> list[str]:
    """A motor constant for > STUCK_S while another changes and it is spinning (a report:
    the monitor still runs on it)."""
    rpm, t = log.rpm, log.t_s
    if log.n_samples <= 2 or rpm.shape[1] <= 1:
        return []
    # NaN != x, so an unusable reading breaks a run instead of extending it
    changes = np.diff(rpm, axis=0) != 0
    anyother = changes.sum(axis=1)
    out = []
    for k in range(rpm.shape[1]):
        same = ~changes[:, k] & (anyother > 0) & (rpm[1:, k] > 0)
        if not same.any():
            continue
        edges = np.diff(np.concatenate(([0], same.astype(np.int8), [0])))
        starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
        dur = t[ends] - t[starts]
        j = int(np.argmax(dur))
        if dur[j] > STUCK_S:
            out.append(
                f"motor {k} stuck at {rpm[starts[j], k]:.0f} RPM for {dur[j]:.2f} s "
                f"from t={t[starts[j]]:.2f} s while the others change"
            )
    return out


def _issues(log: RotorSpeedLog, res: StreamResult) -> list[str]:
    """Human-readable data-quality issues, from the core's account of the input."""
    st, ev = res.stats, res.event_counts()
    issues: list[str] = []
    if st["non_finite_rows"]:
        issues.append(f"{st['non_finite_rows']} rows with NaN/inf RPM dropped")
    if st["negative_rows"]:
        issues.append(
            f"{st['negative_rows']} rows with negative RPM dropped (reverse rotation or corrupt)"
        )
    if st["out_of_order"]:
        issues.append(
            f"time goes backwards: {st['out_of_order']} out-of-order rows dropped by the resampler"
        )
    issues.extend(_stuck_motors(log))
    if st["gaps"]:
        issues.append(f"{st['gaps']} telemetry gaps (monitor restarted after each)")
    if st["too_slow"]:
        issues.append(
            f"telemetry too slow in {ev.get('too_slow', 0)} spell(s): {st['too_slow']} samples "
            "not monitored"
        )
    if ev.get("invalid_input"):
        issues.append(f"{ev['invalid_input']} spell(s) of unusable rotor speeds (not monitored)")
    return issues


def _changes(res: StreamResult) -> npt.NDArray[np.intp]:
    """Rows where the (state, reason) pair changes (the first row included)."""
    key = res.state.astype(np.int32) * 256 + res.reason
    return np.flatnonzero(np.diff(key, prepend=-1) != 0)


def _write_events(
    out: IO[str],
    log: RotorSpeedLog,
    profile: cbefore.Profile,
    res: StreamResult,
    kinds: list[str | None],
) -> None:
    """One record per change of (state, reason), each with the warning's ``kind``
    (:mod:`cbefore.flyaway_kind`, null outside warnings), and a ``kind`` record where a
    warning changes kind without a state change (as the daemon's event log)."""
    changes = _changes(res)
    build = StateEventBuilder(profile)
    kind_changes = [
        int(i)
        for i in range(1, len(kinds))
        if kinds[i] is not None and kinds[i - 1] is not None and kinds[i] != kinds[i - 1]
    ]
    changed = set(int(i) for i in changes)
    for i in sorted(set(kind_changes) - changed):
        changes = np.append(changes, i)
    changes = np.sort(changes)
    for n, i in enumerate(changes):
        if int(i) not in changed:
            ti = float(res.t[i])
            rec_k = {"event": "kind", "t": ti, "state": STATE_NAMES[int(res.state[i])]}
            rec_k.update(kind=kinds[i], dt_loc=_finite_or_none(float(res.dt_loc_s[i])))
            rec_k.update(log_index=log.index, t_log=log.to_log_time(ti))
            out.write(json_line(rec_k))
            continue
        ti = float(res.t[i])
        prev_rows = [j for j in changes[:n] if int(j) in changed]
        prev = STATE_NAMES[int(res.state[prev_rows[-1]])] if prev_rows else None
        rec = build.record(
            t=ti,
            state=STATE_NAMES[int(res.state[i])],
            reason=REASON_NAMES[int(res.reason[i])],
            prev=prev,
            dt_loc_s=float(res.dt_loc_s[i]),
            window_probability=res.window_probability[i].tolist(),
            posterior=res.posterior[i].tolist(),
            ews=res.ews[i].tolist(),
            health=None,
            extra={"log_index": log.index, "t_log": log.to_log_time(ti), "kind": kinds[i]},
        )
        out.write(json_line(rec))


def replay_log(
    log: RotorSpeedLog,
    profile: cbefore.Profile,
    *,
    method: str = "linear",
    events_out: IO[str] | None = None,
    progress: Callable[[int], None] | None = None,
    rate_hint: bool = True,
    label_rule: LabelRule = EQ1,
) -> dict[str, Any]:
    """Runs one log through :func:`~cbefore.stream.run_stream`; returns its summary dict.

    ``rate_hint``: a refusal as too slow names ``--rate`` (the ``--preset`` remedy); without
    it, calibrating a profile at the log's rate. ``label_rule``: which attitude excursions
    are the LOC label (:mod:`cbefore.labels`)."""
    try:
        res = run_stream(log, profile, method=method, progress=progress)
    except TelemetryTooSlowError as e:
        hint = (
            f"with --preset, `--rate {e.suggested_rate_hz}` rescales the preset's windows to "
            "this rate (slow telemetry is never upsampled)"
            if rate_hint
            else "calibrate a profile at this rate"
        ) + (f"; {log.rate_remedy}" if log.rate_remedy else "")
        raise e.with_hint(hint) from None
    rate = float(profile.sample_rate_hz)
    t, state, dt_loc = res.t, res.state, res.dt_loc_s
    label = None if log.attitude is None else loc_time_by_rule(log.attitude, label_rule)
    episodes = onsets(res.warning)
    oscillation = onsets(res.oscillation)
    loc_rows = np.flatnonzero(res.loc_now | (state == STATE_CODES["loc"]))

    def at(i: int | None) -> dict[str, Any] | None:
        if i is None:
            return None
        ti = float(t[i])
        return {
            "t_s": ti,
            "t_log_s": log.to_log_time(ti),
            "state": STATE_NAMES[int(state[i])],
            "dt_loc_s": _finite_or_none(float(dt_loc[i])),
        }

    # the vertical state only names the kind of a warning: no warning, no track
    track = log_vertical_track(log) if np.isfinite(dt_loc).any() else None
    kinds = warning_kinds(res, profile, track)
    first_warning = at(int(episodes[0]) if episodes.size else None)
    if first_warning is not None:
        first_warning["kind"] = kinds[int(episodes[0])]
    lead = None
    if first_warning is not None and label is not None:
        lead = label - first_warning["t_s"]
    if events_out is not None:
        _write_events(events_out, log, profile, res, kinds)
    counts = np.bincount(state, minlength=len(STATE_NAMES))
    state_time = {STATE_NAMES[k]: float(counts[k]) / rate for k in range(len(STATE_NAMES))}
    degraded = state == STATE_CODES["degraded"]
    by_reason = np.bincount(res.reason[degraded], minlength=len(REASON_NAMES))
    issues = _issues(log, res)
    summary: dict[str, Any] = {
        "log_index": log.index,
        "format": log.format,
        "motor_order_hint": log.motor_order,
        "n_motors": log.n_motors,
        "rows": log.n_samples,
        "duration_s": log.duration_s,
        "measured_rate_hz": log.measured_rate_hz,
        "profile_rate_hz": rate,
        "required_rate_hz": res.required_rate_hz,
        "time_source": log.meta.get("time_source"),
        "processed_samples": len(res),
        "first_warning": first_warning,
        "first_loc_now": at(int(loc_rows[0]) if loc_rows.size else None),
        "first_oscillation": at(int(oscillation[0]) if oscillation.size else None),
        "oscillation_episodes": int(oscillation.size),
        "loc_label": (None if label is None else {"t_s": label, "t_log_s": log.to_log_time(label)}),
        "label_rule": label_rule.text,
        "attitude_available": log.attitude is not None,
        "attitude_source": log.attitude_source,
        "lead_time_s": lead,
        "warnings": int(episodes.size),
        "state_changes": int(_changes(res).size),
        "state_time_s": state_time,
        "degraded_s": state_time["degraded"],
        "degraded_reason_s": {
            REASON_NAMES[k]: float(n) / rate for k, n in enumerate(by_reason) if n
        },
        "resampler": dict(res.stats),
        "input_events": res.event_counts(),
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
            if fw.get("kind") == "flyaway":  # cbefore.flyaway_kind, as the daemon would say it
                w += " FLYAWAY"
        n = s["warnings"]
        out.append(f"  first warning:  {w}   ({n} warning episode{'s' if n != 1 else ''})")
        out.append(f"  first LOC now:  {_fmt_t(s['first_loc_now'], tl)}")
        if s["oscillation_episodes"]:
            n, dur = s["oscillation_episodes"], s["state_time_s"]["oscillation"]
            out.append(
                f"  oscillation advisory (bounded, motors saturated; not a LOC warning): "
                f"{_fmt_t(s['first_oscillation'], tl)} ({n} episode{'s' if n != 1 else ''}, "
                f"{dur:.1f} s)"
            )
        if s["attitude_available"]:
            est = ", estimated attitude" if s.get("attitude_source") == "estimated" else ""
            rule = s.get("label_rule", "eq1")
            how = "" if rule == "eq1" else f", label rule {rule}"
            out.append(
                f"  LOC label (|roll| or |pitch| > 90 deg{est}{how}): {_fmt_t(s['loc_label'], tl)}"
            )
        else:
            out.append("  LOC label: no attitude in the log")
        if s["lead_time_s"] is not None:
            out.append(f"  lead time (label - first warning): {s['lead_time_s']:.2f} s")
        r = s["resampler"]
        out.append(
            f"  resampler: {r.get('accepted', 0)} accepted, {r.get('duplicates', 0)} duplicates, "
            f"{r.get('out_of_order', 0)} out of order, {r.get('gaps', 0)} gaps, "
            f"{r.get('too_slow', 0)} too slow; {r.get('non_finite_rows', 0)} non-finite and "
            f"{r.get('negative_rows', 0)} negative rows dropped"
        )
        why = ", ".join(f"{k} {v:.2f} s" for k, v in s["degraded_reason_s"].items())
        out.append(f"  degraded {s['degraded_s']:.2f} s" + (f" ({why})" if why else ""))
        for issue in s["issues"]:
            out.append(f"  DEGRADED: {issue}")
    return "\n".join(out)


def run(args: argparse.Namespace) -> int:
    """Entry point of ``cbefore replay``."""
    profile = profile_from_args(args)
    label_rule = parse_label_rule(args.label_rule)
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
                    progress=bar.update,
                    rate_hint=bool(args.preset),
                    label_rule=label_rule,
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
