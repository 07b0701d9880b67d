"""Protection against the real ArduCopter SITL (``../shared/sitl``): ``--protect revert``.

The feed-forward recipe (ATC_RAT_RLL_FF/PIT_FF 8, ``fly.py``'s reliable crash: > 90 deg
0.86-1.3 s after the change) with the real daemon protecting: it reverts the two parameters to
the values it read and saw flown nominally and the autopilot echoes them, on the forecast (a
race with LOC, not asserted) and with the early trigger (``--protect-early-p 0.8``: the copter
does not lose control). The same recipe with ``--protect mode:LAND``: the autopilot switches to
LAND. A nominal flight with revert protection: no action. Measured over repeated runs by
benches/sitl_protect.py (docs/results/sitl_protect.md); one run each here.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from shared_logs import SITL, need
from support import sitl
from support.protect_flight import ProtectRun, calibrate_profile, fly_recipe

NOMINAL_TLOG = SITL / "ardupilot-copter-4.7dev-sitl-nominal-aggressive-1.tlog"
#: This checkout's ArduCopter instance for these tests (-I; the lead's allocation).
INSTANCE = int(os.environ.get("CBEFORE_SITL_PROTECT_INSTANCE", "8"))

pytestmark = [
    pytest.mark.slow,
    pytest.mark.skipif(
        not sitl.ardupilot_binary().is_file(), reason=f"no ArduCopter SITL at {sitl.SITL_DIR}"
    ),
]


@pytest.fixture(scope="module")
def profile_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("sitl_protect_profile") / "sitl_quadplus.json"
    return calibrate_profile(need(NOMINAL_TLOG), out)


def _assert_reverted(run: ProtectRun) -> None:
    assert run.warnings_before_change == 0, run.events
    (action,) = run.actions
    assert action["what"] == "revert"
    assert set(action["params"]) == {"ATC_RAT_RLL_FF", "ATC_RAT_PIT_FF"}
    assert all(p == {"from": 8.0, "to": 0.0} for p in action["params"].values())
    assert [o["ok"] for o in run.outcomes] == [True]
    # the autopilot itself reports the parameters back at their earlier values
    assert run.revert_tb is not None and run.change_tb is not None
    said = [t for _, _, t in run.texts]
    assert "cbefore: PROTECT revert 2 param(s)" in said
    assert any(t.startswith("cbefore: revert OK") for t in said), said


def test_ffhigh_forecast_revert_is_confirmed_by_the_autopilot(
    profile_file: Path, tmp_path: Path
) -> None:
    # Acting on the forecast: the revert goes out with the first warning and ArduCopter echoes
    # the old values. Whether that is in time is a race this test does not assert: the warning
    # comes 0.57-0.80 s after the change and LOC 0.86-1.3 s after it, so the forecast revert
    # saved 3/3 benchmark runs and most CI runs but not all (one CI run: warning and revert at
    # 0.80 s, LOC at 0.86 s). The crash counts are measured in docs/results/sitl_protect.md;
    # the early trigger below is what makes the rescue reliable.
    run = fly_recipe("ffhigh", "revert", profile_file, tmp_path, instance=INSTANCE)
    _assert_reverted(run)
    assert run.warning_tb is not None and run.revert_tb is not None
    assert run.revert_tb - run.warning_tb < 0.3, (run.warning_tb, run.revert_tb)


def test_ffhigh_with_early_revert_does_not_crash(profile_file: Path, tmp_path: Path) -> None:
    run = fly_recipe(
        "ffhigh", "revert", profile_file, tmp_path, instance=INSTANCE,
        daemon_args=("--protect-early-p", "0.8"),
    )  # fmt: skip
    _assert_reverted(run)
    assert run.revert_tb is not None and run.change_tb is not None
    # 0.21-0.25 s after the change in the benchmark: well before the earliest LOC seen (0.86 s)
    assert run.revert_tb - run.change_tb < 0.6, (run.change_tb, run.revert_tb)
    assert not run.crash and run.loc_tb is None, (run.max_tilt_after, run.texts)
    # and it flies on: from 3 s after the revert it flies the position steps as nominally
    # (about 24 deg at most, docs/results/sitl_protect.md)
    assert run.max_tilt_since(run.revert_tb + 3.0) < 35.0, run.tilt[-50:]


def test_nominal_flight_with_revert_takes_no_action(profile_file: Path, tmp_path: Path) -> None:
    run = fly_recipe("none", "revert", profile_file, tmp_path, instance=INSTANCE)
    assert not run.crash and run.loc_tb is None
    assert run.actions == [] and run.outcomes == [], run.protect_events
    assert not [t for _, _, t in run.texts if "PROTECT" in t]


def test_ffhigh_with_mode_land_is_switched_by_the_autopilot(
    profile_file: Path, tmp_path: Path
) -> None:
    # mode:NAME acts on the same forecast; the autopilot's own HEARTBEAT must then report the
    # mode (pymavlink's ArduCopter mode table, not the daemon's, is the reference). LAND does
    # not undo the feed-forward change, so this checks the action, not a rescue (the rescue
    # rate of a mode switch is measured in docs/results/sitl_protect.md).
    from pymavlink import mavutil

    land = mavutil.mode_mapping_acm.get(9)
    assert land == "LAND"
    run = fly_recipe("ffhigh", "mode:LAND", profile_file, tmp_path, instance=INSTANCE, watch_s=8.0)
    assert run.warnings_before_change == 0, run.events
    (action,) = run.actions
    assert action["what"] == "set_mode" and action["mode"] == "LAND", action
    assert [o["ok"] for o in run.outcomes] == [True], run.outcomes
    assert run.change_tb is not None and run.warning_tb is not None
    switched = [tb for tb, mode in run.modes if mode == 9 and tb is not None]
    assert switched and run.change_tb < switched[0] < run.warning_tb + 1.0, run.modes
    said = [t for _, _, t in run.texts]
    assert any(t.startswith("cbefore: PROTECT mode LAND") for t in said), said
