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
from cbefore._core import DEFAULT_MAX_ATOMS
from cbefore.calibration import ASSUMED_LOC_TEXT, calibrate
from cbefore.errors import ConfigError, TelemetryTooSlowError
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
            f"{ASSUMED_LOC_TEXT} without LOC flights. Telemetry slower than the profile's rate "
            "needs is refused, never upsampled: --rate HZ rescales the preset's windows."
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
        help="comma-separated rotor-speed differences to stack (default: u_p,u_q,u_r)",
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
    p.add_argument("--method", choices=("linear", "zoh"), default="linear", help="resampling")
    p.add_argument("--name", help="profile name")
    p.set_defaults(func=run)


def _read_all(paths: list[str], what: str) -> list[RotorSpeedLog]:
    logs: list[RotorSpeedLog] = []
    for path in tqdm(paths, desc=f"reading {what}", disable=not sys.stderr.isatty(), leave=False):
        logs.extend(read_log(path))
    return logs


def run(args: argparse.Namespace) -> int:
    """Runs the command; returns the exit code."""
    signals = [s.strip() for s in args.signals.split(",")] if args.signals else None
    if signals is not None and not all(signals):
        raise ConfigError(f"--signals {args.signals!r}: empty name")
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
            idle_speed=args.idle_rpm,
            settle_time_s=args.settle_s,
            max_atoms=args.max_atoms,
            loc_window_s=args.loc_window_s,
            method=args.method,
            name=args.name,
            progress=progress,
        )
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
