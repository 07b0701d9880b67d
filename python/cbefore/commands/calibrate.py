"""``cbefore calibrate``: build a profile (references of the early-warning signals) from
nominal flights and, optionally, LOC flights; print a short report.

``cbefore calibrate NOMINAL_LOGS... [--loc LOC_LOGS...] --preset NAME --layout NAME -o FILE``
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from tqdm import tqdm

import cbefore
from cbefore._core import (
    DEFAULT_AR2_LAG_S,
    DEFAULT_AR2_WINDOW_S,
    DEFAULT_MAX_ATOMS,
    MAX_NOMINAL_IN_LOC,
    SIGNAL_NAMES,
)
from cbefore.calibration import ASSUMED_LOC_TEXT, calibrate, overlap_hint
from cbefore.errors import ConfigError, ReferencesOverlapError, TelemetryTooSlowError
from cbefore.labels import LABEL_RULE_HELP, parse_label_rule
from cbefore.profiles import save_profile
from cbefore.sources import RotorSpeedLog, read_log

__all__ = ["register", "run"]


def register(subparsers: Any) -> None:
    """Adds the ``calibrate`` command."""
    p: argparse.ArgumentParser = subparsers.add_parser(
        "calibrate",
        help="build a profile from nominal (and LOC) flight logs",
        description=(
            "Builds a monitor profile: the nominal reference of each early-warning signal from "
            "the nominal flights (while the activity gate says flying), and the LOC reference "
            "from the E_k values in the last detector-window span before the LOC label of each "
            "LOC flight (sidecar .labels.json or attitude > 90 deg), or the paper's assumed "
            f"{ASSUMED_LOC_TEXT} (AC1) without LOC flights. Telemetry slower than the "
            "profile's rate needs is refused, never upsampled: --rate HZ rescales the preset's "
            "windows. A profile whose nominal reference has more than "
            f"{100 * MAX_NOMINAL_IN_LOC:g}% of its mass at or above the LOC reference's lower "
            "quartile is refused (exit code 5): that telemetry cannot tell nominal flight "
            "from LOC with this indicator."
        ),
    )
    p.add_argument("nominal", nargs="+", metavar="NOMINAL_LOG", help="nominal flight logs")
    p.add_argument("--loc", nargs="+", default=[], metavar="LOC_LOG", help="LOC flight logs")
    p.add_argument("--preset", required=True, choices=cbefore.PRESETS, help="paper preset")
    p.add_argument(
        "--layout", required=True, choices=cbefore.BUILTIN_LAYOUTS, help="motor layout (ESC order)"
    )
    p.add_argument("-o", "--output", required=True, metavar="FILE", help="profile JSON to write")
    p.add_argument("--rate", type=float, help="telemetry rate, Hz (rescales the preset's windows)")
    p.add_argument(
        "--signals",
        help=(
            "comma-separated signals to stack, of "
            f"{','.join(SIGNAL_NAMES)} (u_t: the collective, mean rotor speed; "
            "default: u_p,u_q,u_r)"
        ),
    )
    p.add_argument(
        "--indicator",
        choices=("ac1", "ar2", "ar2d"),
        help=(
            "early-warning indicator of every signal: ac1 (lag-1 autocorrelation, the paper's "
            "and the presets'), ar2 (modulus of the complex roots of an AR(2) fit at lags "
            "L, 2L) or ar2d (that root pair's damping, 1 - zeta, the same at any mode "
            "frequency); default: the preset's (ac1)"
        ),
    )
    p.add_argument(
        "--detrend-window",
        type=int,
        metavar="SAMPLES",
        help="moving-average detrend window, samples at the profile's rate (default: preset's)",
    )
    p.add_argument(
        "--ac1-window",
        type=int,
        metavar="SAMPLES",
        help="AC1 window, samples at the profile's rate (ac1 only; default: preset's)",
    )
    p.add_argument(
        "--ar2-window-s",
        type=float,
        metavar="S",
        help=f"AR(2) trailing window, seconds (ar2/ar2d only; default {DEFAULT_AR2_WINDOW_S:g})",
    )
    p.add_argument(
        "--ar2-lag-s",
        type=float,
        metavar="S",
        help=(
            "AR(2) lag L between the regressors, seconds, rounded to whole samples, >= 1 "
            f"(ar2/ar2d only; default {DEFAULT_AR2_LAG_S:g})"
        ),
    )
    p.add_argument(
        "--ar2-trend",
        choices=("constant", "none"),
        help="AR(2) intercept: constant (default) or none (ar2/ar2d only)",
    )
    p.add_argument(
        "--ar2-min-rms-fraction",
        type=float,
        metavar="F",
        help=(
            "AR(2) amplitude floor: indicator 0 when the window's rms is below F times the "
            "mean rotor speed (unit-free, 0 disables; ar2/ar2d only; default 0)"
        ),
    )
    p.add_argument(
        "--forecast-horizons-s",
        metavar="S,S,...",
        help=(
            "forecast horizon of each detector window, seconds, comma-separated, the last 0 "
            "(default: the paper's (D_d - D_w) / rate)"
        ),
    )
    p.add_argument("--idle-rpm", type=float, help="activity gate: idle speed (input units)")
    p.add_argument("--settle-s", type=float, help="activity gate: settle time, s (default 1)")
    p.add_argument(
        "--loc-window-s", type=float, help="LOC reference span before the label, s (default D_d)"
    )
    p.add_argument(
        "--max-atoms",
        type=int,
        default=DEFAULT_MAX_ATOMS,
        help=f"reference atoms (0: keep all; default {DEFAULT_MAX_ATOMS})",
    )
    p.add_argument(
        "--allow-overlap",
        action="store_true",
        help=(
            "write the profile even when nominal and LOC references overlap beyond the rule "
            "(e.g. to reproduce the paper's u_p,u_q,u_r stack); the report shows the overlap"
        ),
    )
    p.add_argument("--method", choices=("linear", "zoh"), default="linear", help="resampling")
    p.add_argument("--name", help="profile name")
    p.add_argument("--label-rule", default="eq1", metavar="RULE", help=LABEL_RULE_HELP)
    p.set_defaults(func=run)


def _read_all(paths: list[str], what: str) -> list[RotorSpeedLog]:
    logs: list[RotorSpeedLog] = []
    for path in tqdm(paths, desc=f"reading {what}", disable=not sys.stderr.isatty(), leave=False):
        logs.extend(read_log(path))
    return logs


#: The way out of a refused profile, in this command's options.
OVERLAP_HINT = overlap_hint(
    indicator="--indicator ar2 (--ar2-window-s, --ar2-lag-s)",
    rate="--rate",
    windows="--detrend-window / --ac1-window",
    signals="--signals",
    loc="--loc flights",
)


def _floats(text: str | None, option: str) -> list[float] | None:
    if text is None:
        return None
    try:
        return [float(v) for v in text.split(",")]
    except ValueError:
        raise ConfigError(f"{option} {text!r}: expected comma-separated numbers") from None


def run(args: argparse.Namespace) -> int:
    """Runs the command; returns the exit code."""
    label_rule = parse_label_rule(args.label_rule)
    signals = [s.strip() for s in args.signals.split(",")] if args.signals else None
    if signals is not None and not all(signals):
        raise ConfigError(f"--signals {args.signals!r}: empty name")
    horizons = _floats(args.forecast_horizons_s, "--forecast-horizons-s")
    nominal = _read_all(args.nominal, "nominal logs")
    loc = _read_all(args.loc, "LOC logs")
    bar = tqdm(total=len(nominal) + len(loc), desc="calibrating", disable=not sys.stderr.isatty())

    def progress(_: str) -> None:
        bar.update(1)

    try:
        cal = calibrate(
            nominal,
            loc,
            preset=args.preset,
            layout=args.layout,
            rate_hz=args.rate,
            signals=signals,
            detrend_window=args.detrend_window,
            ac1_window=args.ac1_window,
            indicator=args.indicator,
            ar2_window_s=args.ar2_window_s,
            ar2_lag_s=args.ar2_lag_s,
            ar2_trend=args.ar2_trend,
            ar2_min_rms_fraction=args.ar2_min_rms_fraction,
            forecast_horizons_s=horizons,
            refuse_overlap=not args.allow_overlap,
            idle_speed=args.idle_rpm,
            settle_time_s=args.settle_s,
            max_atoms=args.max_atoms,
            loc_window_s=args.loc_window_s,
            method=args.method,
            name=args.name,
            progress=progress,
            label_rule=label_rule,
        )
    except ReferencesOverlapError as e:
        raise e.with_hint(OVERLAP_HINT) from None
    except TelemetryTooSlowError as e:
        raise e.with_hint(
            f"`--rate {e.suggested_rate_hz}` calibrates the preset's windows at this rate "
            "(slow telemetry is never upsampled)"
        ) from None
    finally:
        bar.close()
    out = Path(args.output)
    save_profile(cal.profile, out)
    print(cal.report())
    print(f"wrote {out}")
    return 0
