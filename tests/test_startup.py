"""What a command imports: ``cbefore replay`` and ``cbefore monitor`` load only what they use.

Each command runs in a fresh interpreter (``cbefore.cli.main``, as the console script calls
it); the test compares the top-level packages it imported, beyond those a bare interpreter of
the same environment imports, with the set the command needs. The costly ones it must not load
(issue 14): matplotlib, dask, scipy, pandas and the plotting, evaluation and simulator modules
for every command that does not plot, evaluate or simulate, and pymavlink except on a live link.
Import sets, not timings: docs/performance.md measures the time and memory.
"""

from __future__ import annotations

import json
import socket
import subprocess
import sys
from pathlib import Path

import pytest

SITL_LOG = (
    Path(__file__).resolve().parents[2]
    / "shared/data/sitl/ardupilot-copter-4.7dev-sitl-nominal-aggressive-1.tlog"
)
#: Never imported by replay or monitor.
HEAVY = {"matplotlib", "dask", "scipy", "pandas", "pyulog", "orangebox"}
HEAVY_OWN = ("cbefore.plots", "cbefore.evaluation", "cbefore.sim", "cbefore.calibration")

_REPORT = """
import json, sys
sys.stdout.flush()
print("\\n@@" + json.dumps(sorted(sys.modules)), file=sys.stderr)
"""


def _modules(code: str) -> set[str]:
    out = subprocess.run(
        [sys.executable, "-c", code + _REPORT],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert out.returncode == 0, out.stderr[-2000:]
    return set(json.loads(out.stderr.rsplit("@@", 1)[1]))


def _cli(argv: list[str]) -> str:
    return (
        "import sys\nfrom cbefore.cli import main\n"
        f"try:\n    code = main({argv!r})\nexcept SystemExit as e:\n    code = e.code\n"
        "assert code == 0, code\n"
    )


@pytest.fixture(scope="module")
def bare() -> set[str]:
    return _modules("")


def _packages(mods: set[str], bare: set[str]) -> set[str]:
    """Top-level packages outside the standard library that ``mods`` adds to ``bare``."""
    tops = {m.split(".")[0] for m in mods - bare}
    return {t for t in tops if t not in sys.stdlib_module_names and not t.startswith("_")}


@pytest.mark.skipif(not SITL_LOG.is_file(), reason="needs ../shared/data (the SITL log)")
def test_replay_imports_numpy_and_cbefore_only(bare: set[str]) -> None:
    argv = ["replay", str(SITL_LOG), "--preset", "cinego", "--layout", "ardupilot-quadx"]
    mods = _modules(_cli([*argv, "--rate", "200", "--json"]))
    # tqdm: replay's progress bar (imported, disabled when stderr is no terminal); no
    # pymavlink: the Rust decoder reads the log, the enum values come from the binding
    assert _packages(mods, bare) == {"cbefore", "numpy", "tqdm"}
    assert not [m for m in mods if m.startswith(HEAVY_OWN)]


@pytest.mark.parametrize("command", ["replay", "monitor", "calibrate"])
def test_help_of_a_command_imports_no_other_command(command: str, bare: set[str]) -> None:
    mods = _modules(_cli([command, "--help"]))
    assert not _packages(mods, bare) & (HEAVY | {"pymavlink"})
    others = {f"cbefore.commands.{c}" for c in ("demo", "plot", "sweep", "evaluate", "simulate")}
    assert not mods & others


def test_monitor_link_adds_pymavlink_only(bare: set[str]) -> None:
    """The daemon's modules and an open UDP link (pymavlink and its generated dialect): the
    state of ``cbefore monitor`` once it runs."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    code = (
        "from cbefore.cli import build_parser\n"
        "build_parser('monitor')\n"
        "import cbefore.daemon.runner\n"
        "from cbefore.daemon.link import Link, parse_connect\n"
        f"link = Link(parse_connect('udpin:127.0.0.1:{port}'), 1, 191)\n"
    )
    mods = _modules(code)
    # fastcrc: pymavlink's CRC; serial: pyserial, when pymavlink finds it
    assert _packages(mods, bare) - {"pymavlink", "fastcrc", "serial"} == {"cbefore", "numpy"}
    assert not [m for m in mods if m.startswith(HEAVY_OWN)]


def test_full_help_still_lists_every_command() -> None:
    from cbefore.cli import COMMANDS, build_parser

    text = build_parser().format_help()
    assert all(c in text for c in COMMANDS)
    # one command's parser has that command only, and parses as the full one does
    one = build_parser("replay")
    assert one.parse_args(["replay", "x.tlog", "--preset", "cinego"]).command == "replay"
