"""The bounded-oscillation advisory against the real ArduCopter SITL (``../shared/sitl``).

The ``p1filt`` recipe (rate P 1.0, gyro filter 5 Hz; SITL README: a violent limit cycle, roll
rate ~+-300 deg/s, tilt <= 37 deg for 45 s, no LOC) flown live with the real daemon connected:
the ground station must hear the advisory's STATUSTEXT (forwarded by ArduPilot) after the gain
change, the copter must not lose control by eq. 1 (ATTITUDE, |roll| or |pitch| > 90 deg), and
the daemon's event log must hold the ``oscillation`` state with the tilt it was given. This
flight was not used to choose the advisory's parameters (docs/algorithm.md section 14), so
whether a LOC warning came before the advisory is printed as the measured outcome, not assumed.
"""

from __future__ import annotations

import signal

import pytest

from cbefore.daemon.texts import OSCILLATION_TEXT
from support import sitl
from support.harness import Daemon

SPEEDUP = 4.0
ALT = 10.0
WARNING = 4  # MAV_SEVERITY_WARNING: the advisory's severity

pytestmark = pytest.mark.skipif(
    not sitl.ardupilot_binary().is_file(), reason=f"no ArduCopter SITL at {sitl.SITL_DIR}"
)


@pytest.mark.slow
def test_p1filt_limit_cycle_gets_the_advisory_heard_by_the_gcs(
    tmp_path_factory: pytest.TempPathFactory,
) -> None:
    run_dir = tmp_path_factory.mktemp("sitl_oscillation")
    profile = sitl.ardupilot_profile(run_dir / "sitl_quadplus.json")
    with sitl.ardupilot(run_dir / "p1filt", speedup=SPEEDUP) as s:
        d = Daemon(run_dir, s.daemon_url, "--profile", str(profile))
        d.wait_ready(30.0)
        try:
            marks = sitl.fly_ardupilot(s.gcs, "p1filt", ALT)
            flight = sitl.finish_flight(d, s, marks)
        finally:
            d.stop(signal.SIGKILL)
    change = flight.marks["change"]
    tilt = flight.gcs.max_tilt_deg(change)
    assert flight.gcs.loc_time(change) is None, f"p1filt lost control (tilt {tilt:.0f} deg)"
    heard = [x for x in flight.daemon_texts(WARNING) if x[2] == OSCILLATION_TEXT]
    assert heard and heard[0][0] is not None and heard[0][0] >= change, flight.daemon_texts()
    osc = [e for e in flight.states() if e["state"] == "oscillation"]
    assert osc, [(e["t"], e["state"]) for e in flight.states()]
    assert osc[0]["reason"] == "none" and 0.0 <= osc[0]["tilt_deg"] <= 60.0, osc[0]
    assert osc[0]["oscillation_amplitude"] >= 0.5, osc[0]
    early = flight.warnings_before(osc[0]["t"])
    early = [e for e in early if e["t"] is not None and e["t"] >= change]
    print(
        f"p1filt: change {change:.2f}, advisory {osc[0]['t']:.2f} (heard {heard[0][0]:.2f}), "
        f"max tilt {tilt:.1f} deg, LOC warnings before it: "
        f"{[(round(e['t'], 2), e['state']) for e in early]}"
    )
