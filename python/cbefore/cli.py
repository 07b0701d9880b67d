"""The ``cbefore`` command line: ``cbefore <command> --help`` for each command.

Exit codes: 0 success, 1 a run that completed with a finding the command reports as failure,
2 usage errors (argparse), 3 unreadable or invalid input (logs, profiles), 4 telemetry too slow
for the profile, 5 a calibration refused because its nominal and LOC references overlap,
130 interrupted.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

from cbefore import __version__
from cbefore.errors import (
    CbeforeError,
    LogReadError,
    ReferencesOverlapError,
    TelemetryTooSlowError,
)

EXIT_OK = 0
EXIT_FINDING = 1
EXIT_USAGE = 2
EXIT_BAD_INPUT = 3
EXIT_TOO_SLOW = 4
EXIT_REFUSED = 5
EXIT_INTERRUPTED = 130

#: Command modules under ``cbefore.commands``, in ``--help`` order.
COMMANDS: tuple[str, ...] = (
    "demo",
    "simulate",
    "calibrate",
    "replay",
    "monitor",
    "evaluate",
    "plot",
    "sweep",
)


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The top-level parser: with ``command`` (one of :data:`COMMANDS`) only that command is
    registered, so a run imports the module of its own command and nothing of the others
    (matplotlib, dask, the simulator); otherwise every command (``cbefore --help``, usage
    errors listing the commands)."""
    parser = argparse.ArgumentParser(
        prog="cbefore",
        description=(
            "Streaming C-BeFore monitor: forecasts controller-induced loss of control of "
            "multirotors from rotor-speed telemetry (critical slowing down)."
        ),
    )
    parser.add_argument("--version", action="version", version=f"cbefore {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in (command,) if command in COMMANDS else COMMANDS:
        module = importlib.import_module(f"cbefore.commands.{name}")
        module.register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Runs the CLI; returns the exit code (never raises for expected errors)."""
    argv = sys.argv[1:] if argv is None else list(argv)
    parser = build_parser(argv[0] if argv else None)
    args = parser.parse_args(argv)
    func = getattr(args, "func", None)
    if func is None:
        parser.print_help()
        return EXIT_USAGE
    try:
        code: int = func(args)
    except TelemetryTooSlowError as e:
        print(f"cbefore: error: {e}", file=sys.stderr)
        return EXIT_TOO_SLOW
    except ReferencesOverlapError as e:
        print(f"cbefore: error: {e}", file=sys.stderr)
        return EXIT_REFUSED
    except (LogReadError, CbeforeError, OSError) as e:
        print(f"cbefore: error: {e}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("cbefore: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    return code


if __name__ == "__main__":
    sys.exit(main())
