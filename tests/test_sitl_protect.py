"""Protection against the real ArduCopter SITL (``../shared/sitl``): ``--protect revert``.

The feed-forward recipe (ATC_RAT_RLL_FF/PIT_FF 8, ``fly.py``'s reliable crash: > 90 deg about
1.2 s after the change) with the real daemon protecting: it reverts the two parameters to the
values it read and saw flown nominally, the autopilot echoes them, and the copter does not lose
control. The same recipe with ``--protect mode:LAND``: the autopilot switches to LAND. A nominal
flight with revert protection: no action. Measured over repeated runs by
benches/sitl_protect.py (docs/results/sitl_protect.md); one run each here.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from shared_logs import SITL, need
from support import sitl
from support.protect_flight import calibrate_profile, fly_recipe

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


def test_ffhigh_with_revert_does_not_crash(profile_file: Path, tmp_path: Path) -> None:
    run = fly_recipe("ffhigh", "revert", profile_file, tmp_path, instance=INSTANCE)
    assert run.warnings_before_change == 0, run.events
    (action,) = run.actions
    assert action["what"] == "revert"
    assert set(action["params"]) == {"ATC_RAT_RLL_FF", "ATC_RAT_PIT_FF"}
    assert all(p == {"from": 8.0, "to": 0.0} for p in action["params"].values())
    assert [o["ok"] for o in run.outcomes] == [True]
    # the autopilot itself reports the parameters back at their earlier values
    assert run.revert_tb is not None and run.change_tb is not None
    assert run.revert_tb - run.change_tb < 1.2  # before the unprotected crash time
    assert not run.crash and run.loc_tb is None, (run.max_tilt_after, run.texts)
    # and it recovers: from 3 s after the revert it flies the position steps as nominally
    # (about 24 deg at most, docs/results/sitl_protect.md). How far it tilts before that
    # depends on how late the revert lands (23-33 deg in the benchmark, 78 deg once in a
    # loaded CI run at 0.8 s), so that is measured there, not asserted here.
    assert run.max_tilt_since(run.revert_tb + 3.0) < 35.0, run.tilt[-50:]
    said = [t for _, _, t in run.texts]
    assert "cbefore: PROTECT revert 2 param(s)" in said
    assert any(t.startswith("cbefore: revert OK") for t in said), said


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
