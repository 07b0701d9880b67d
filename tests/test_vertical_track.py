"""The recorded vertical track (:func:`cbefore.flyaway_kind.tlog_vertical_track`) against
pymavlink: built from the reader's Rust-decoded GLOBAL_POSITION_INT / NAV_CONTROLLER_OUTPUT
columns, it must equal, bit for bit, the track read the old way with pymavlink's ``mavutil``
reader (``tests/support/vertical_reference.py``), on every shared SITL tlog, every recorded
SITL flyaway (``data/sitl-flyaway``) and generated tlogs that carry NAV_CONTROLLER_OUTPUT
(the recorded flights do not), messages of other systems and components, and none at all.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import pytest

from cbefore.flyaway_kind import VerticalTrack, log_vertical_track, tlog_vertical_track
from cbefore.sources import read_log
from cbefore.sources.mavlink import TlogWriter, load_dialect
from shared_logs import SITL
from support.vertical_reference import pymavlink_vertical_track

REPO = Path(__file__).resolve().parents[1]
FLY_TLOGS = sorted((REPO / "data" / "sitl-flyaway").glob("*.tlog"))
SITL_TLOGS = sorted(SITL.glob("*.tlog")) if SITL.is_dir() else []
RECORDED = [pytest.param(p, id=p.name) for p in FLY_TLOGS] + [
    pytest.param(p, id=p.name, marks=pytest.mark.slow) for p in SITL_TLOGS
]
#: The recorded missions' commanded altitude (the flyaway study's manifest), m.
COMMANDED_ALT_M = 15.0


def _bits(a: npt.NDArray[Any] | None) -> Any:
    """Float64 values as their bit patterns (NaN and -0.0 compared exactly)."""
    return None if a is None else np.asarray(a, dtype=np.float64).view(np.uint64).tolist()


def _assert_same_track(got: VerticalTrack, want: VerticalTrack) -> None:
    for name in ("t_s", "above_target_m", "climb_mps", "recent_tilt_deg"):
        assert _bits(getattr(got, name)) == _bits(getattr(want, name)), name


def test_recorded_flights_are_covered() -> None:
    assert len(FLY_TLOGS) >= 10  # the repository's own recorded flyaways


@pytest.mark.parametrize("path", RECORDED)
def test_track_of_a_recorded_tlog_equals_pymavlinks(path: Path) -> None:
    log = read_log(path)[0]
    want = pymavlink_vertical_track(path, log, COMMANDED_ALT_M)
    assert len(want.t_s) > 100  # the autopilot streams GLOBAL_POSITION_INT
    _assert_same_track(tlog_vertical_track(log, COMMANDED_ALT_M), want)
    unknown = tlog_vertical_track(log)  # no NAV_CONTROLLER_OUTPUT, no commanded altitude
    assert np.isnan(unknown.above_target_m).all()
    _assert_same_track(
        unknown,
        VerticalTrack(want.t_s, unknown.above_target_m, want.climb_mps, want.recent_tilt_deg),
    )


def _write_flight(path: Path, *, position: bool, nav: bool) -> None:
    """An ArduPilot-style quad tlog: HEARTBEAT, ATTITUDE + ESC_TELEMETRY_1_TO_4 at 100 Hz;
    optionally GLOBAL_POSITION_INT at 10 Hz and NAV_CONTROLLER_OUTPUT at 5 Hz from the
    autopilot (1, 1), and the same messages with other values from a companion (1, 191) and
    another vehicle (2, 1), which the track must ignore."""
    d = load_dialect()
    with path.open("wb") as fh:
        ap = TlogWriter(fh, 1, 1)
        others = [TlogWriter(fh, 1, 191), TlogWriter(fh, 2, 1)]
        t0 = 1_800_000_000.0
        for i in range(2000):
            t = t0 + i * 0.01
            if i % 100 == 0:
                ap.send(ap.mav.heartbeat_encode(2, d.MAV_AUTOPILOT_ARDUPILOTMEGA, 209, 5, 4), t)
            roll = 1.2 if 900 <= i < 920 else 0.05 * np.sin(i / 30)  # a tilted spell
            ap.send(ap.mav.attitude_encode(10 * i, roll, -0.02, 0.3, 0.0, 0.0, 0.0), t + 1e-4)
            rpm = [9000 + (i * 13 + 97 * k) % 500 for k in range(4)]
            z = [0, 0, 0, 0]
            ap.send(ap.mav.esc_telemetry_1_to_4_encode(z, z, z, z, rpm, z), t + 2e-4)
            if position and i % 10 == 3:
                vz = int(300 * np.sin(i / 150))  # cm/s, both signs and 0
                rel = 15_000 + int(2000 * np.cos(i / 200))  # mm
                gpi = (10 * i, 0, 0, rel + 500_000, rel, 0, 0, vz, 0)
                ap.send(ap.mav.global_position_int_encode(*gpi), t + 3e-4)
                for k, w in enumerate(others):
                    bad = (10 * i, 1, 1, 9, 99_000 * (k + 1), 7, 7, -4000, 9)
                    w.send(w.mav.global_position_int_encode(*bad), t + 4e-4)
            if nav and i % 20 == 7:
                err = float(np.float32(1.5 * np.sin(i / 90))) if i % 100 else 0.0
                ap.send(ap.mav.nav_controller_output_encode(0, 0, 0, 0, 0, err, 0, 0), t + 5e-4)
                for w in others:
                    w.send(w.mav.nav_controller_output_encode(0, 0, 0, 0, 0, -77.0, 0, 0), t)


@pytest.mark.parametrize(
    ("position", "nav"), [(True, True), (True, False), (False, True)], ids=["nav", "no-nav", "none"]
)
def test_track_of_a_generated_tlog_equals_pymavlinks(
    position: bool, nav: bool, tmp_path: Path
) -> None:
    path = tmp_path / "flight.tlog"
    _write_flight(path, position=position, nav=nav)
    log = read_log(path)[0]
    for commanded in (None, COMMANDED_ALT_M):
        want = pymavlink_vertical_track(path, log, commanded)
        _assert_same_track(tlog_vertical_track(log, commanded), want)
    track = log_vertical_track(log)
    if not position:  # no GLOBAL_POSITION_INT: no track, as before
        assert track is None
        return
    assert track is not None and len(track.t_s) == 200  # the autopilot's only
    assert np.all(np.abs(track.climb_mps) <= 3.0)  # not the others' 40 m/s
    if nav:  # the height above target follows NAV_CONTROLLER_OUTPUT, not relative_alt
        assert np.all(np.abs(track.above_target_m) <= 1.5)
    else:
        assert np.isnan(track.above_target_m).all()
    tilt = track.recent_tilt_deg
    assert tilt is not None and np.nanmax(tilt) > 60.0  # the tilted spell is seen


def test_track_needs_the_readers_columns(tmp_path: Path) -> None:
    path = tmp_path / "flight.tlog"
    _write_flight(path, position=True, nav=False)
    log = read_log(path)[0]
    with pytest.raises(ValueError, match="no receive times or position messages"):
        tlog_vertical_track(replace(log, messages={}))
