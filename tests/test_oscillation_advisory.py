"""The bounded-oscillation advisory (issue 12 item 4, issue 15 item 7) on the real SITL tlogs.

The shared ArduCopter SITL flights (``../shared/data/sitl``): two bounded, motor-saturated
oscillations (rate P or D raised, no crash) and four crashes. The core's ``oscillation`` state
must take the bounded ones out of the LOC warnings and leave every crash warned before LOC with
the lead it had; the daemon must say it with its own STATUSTEXT and event. References: the
logs' own attitude (eq. 1 and the 60 deg bound) and the amplitude recomputed with numpy from the
logged rotor speeds.
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

import cbefore
from cbefore.calibration import calibrate
from cbefore.commands.replay import format_summary, replay_log
from cbefore.daemon import DaemonConfig, Event, Heartbeat
from cbefore.daemon.attitude import TiltFeed
from cbefore.daemon.texts import OSCILLATION_TEXT
from cbefore.evaluation import EvalConfig, evaluate
from cbefore.evaluation.dataset import find_flights
from cbefore.stream import StreamResult, onsets, run_stream
from shared_logs import SITL, need, read_shared
from support.core_messages import feed_tlog, state_changes, texts

NOMINAL_1 = SITL / "ardupilot-copter-4.7dev-sitl-nominal-aggressive-1.tlog"
NOMINAL_2 = SITL / "ardupilot-copter-4.7dev-sitl-nominal-aggressive-2.tlog"
P_RAISED = SITL / "ardupilot-copter-4.7dev-sitl-rate-p-raised-oscillation-no-crash.tlog"
D_RAISED = SITL / "ardupilot-copter-4.7dev-sitl-rate-d-raised-oscillation-no-crash.tlog"
#: crash -> LOC label (eq. 1 on the reader's t_s clock, docs/results/sitl_manifest.json)
CRASHES = {
    SITL / "ardupilot-copter-4.7dev-sitl-ff8-crash.tlog": 127.924,
    SITL / "ardupilot-copter-4.7dev-sitl-mistuned-crash.tlog": 68.026,
    SITL / "ardupilot-copter-4.7dev-sitl-rate-ff-raised-crash.tlog": 84.9,
    SITL / "ardupilot-copter-4.7dev-sitl-rate-p-lowered-crash.tlog": 90.128,
}
MANIFEST = Path(__file__).resolve().parents[1] / "docs" / "results" / "sitl_manifest.json"


@pytest.fixture(scope="module")
def profile() -> cbefore.Profile:
    """The docs/results SITL 2sig profile: calibrated on nominal flight 1 only (PLUS frame)."""
    cal = calibrate(
        list(read_shared(need(NOMINAL_1))),
        preset="cinego",
        layout="ardupilot-quadplus",
        rate_hz=200.0,
        signals=["u_p", "u_q"],
    )
    return cal.profile


def _tilt(log: cbefore.RotorSpeedLog, t: np.ndarray) -> np.ndarray:
    """max(|roll|, |pitch|) of the log's own attitude at the last sample at or before ``t``."""
    assert log.attitude is not None
    at, roll, pitch = log.attitude
    i = np.searchsorted(at, t, side="right") - 1
    return np.maximum(np.abs(roll), np.abs(pitch))[np.maximum(i, 0)]


def _numpy_amplitude(log: cbefore.RotorSpeedLog, t_end: float, window_s: float = 1.0) -> float:
    """The advisory's amplitude from the logged rows of the last ``window_s`` before ``t_end``:
    plus frame (motors front 0 / back 1 / right 2 / left 3), u_p = m1 - m0, u_q = m2 - m3."""
    m = (log.t_s > t_end - window_s) & (log.t_s <= t_end)
    r = log.rpm[m]
    up, uq = r[:, 1] - r[:, 0], r[:, 2] - r[:, 3]
    return float(np.sqrt(up.var() + uq.var()) / r.mean())


def _run(profile: cbefore.Profile, path) -> tuple[cbefore.RotorSpeedLog, StreamResult]:
    log = read_shared(need(path))[0]
    return log, run_stream(log, profile)


@pytest.mark.parametrize("path", [P_RAISED, D_RAISED], ids=["p-raised", "d-raised"])
def test_bounded_oscillation_is_an_advisory_not_a_loc_warning(profile, path) -> None:
    log, res = _run(profile, path)
    osc = res.oscillation
    assert osc.sum() / profile.sample_rate_hz > 25.0  # the 30 s limit cycle, nearly all of it
    assert not np.isfinite(res.dt_loc_s).any()  # no LOC forecast issued at any time
    assert not (res.state == cbefore.STATE_CODES["loc"]).any()
    # eq. 1 agrees: never LOC, and the advisory only while the tilt is within 60 deg
    assert _tilt(log, res.t).max() < 90.0
    assert _tilt(log, res.t[osc]).max() <= 60.0
    # at its onset the logged rotor speeds oscillate at ~2x the collective (motors saturated)
    t_on = res.t[onsets(osc)[0]]
    assert _numpy_amplitude(log, t_on) > 1.5
    i = onsets(osc)[0]
    assert res.oscillation_amplitude[i] == pytest.approx(_numpy_amplitude(log, t_on), rel=0.1)


def test_without_attitude_the_limit_cycle_stays_a_loc_warning(profile) -> None:
    """The rule cannot vouch for a bounded cycle it cannot see: no attitude, no advisory, and
    the p-raised flight is warned of as LOC (as before the advisory existed)."""
    log = read_shared(need(P_RAISED))[0]
    res = run_stream(dataclasses.replace(log, attitude=None), profile)
    assert not res.oscillation.any()
    assert np.isfinite(res.dt_loc_s).any()


@pytest.mark.parametrize("path", list(CRASHES), ids=lambda p: p.stem.split("sitl-")[1])
def test_crashes_keep_their_loc_warning_and_lead(profile, path) -> None:
    log, res = _run(profile, path)
    loc_t = CRASHES[path]
    warn = res.t[onsets(np.isfinite(res.dt_loc_s))]
    assert warn.size and warn[0] < loc_t
    # no advisory before LOC: it would have replaced the warning
    assert not res.oscillation[res.t < loc_t].any()
    # the same first warning as with the advisory switched off
    doc = json.loads(profile.to_json())
    doc["config"]["oscillation"] = {
        **dict(enabled=False, window_s=1.0, amplitude_on=0.5, amplitude_off=0.3),
        **dict(trigger_s=1.5, release_s=0.5, max_tilt_deg=60.0),
    }
    off = run_stream(log, cbefore.Profile.from_json(json.dumps(doc)))
    assert res.t[onsets(np.isfinite(off.dt_loc_s))][0] == warn[0]


def test_nominal_flight_gets_neither(profile) -> None:
    _, res = _run(profile, NOMINAL_2)
    assert not res.oscillation.any() and not np.isfinite(res.dt_loc_s).any()


def test_replay_reports_the_advisory_apart_from_warnings(profile) -> None:
    s = replay_log(read_shared(need(P_RAISED))[0], profile)
    assert s["first_warning"] is None and s["warnings"] == 0
    assert s["oscillation_episodes"] == 1 and s["state_time_s"]["oscillation"] > 25.0
    assert s["first_oscillation"]["state"] == "oscillation"
    assert "oscillation advisory" in format_summary(str(P_RAISED), profile, [s])


def test_evaluate_counts_the_advisory_in_its_own_column(profile) -> None:
    specs = [s for s in find_flights(MANIFEST, data_root=SITL) if "oscillation" in s.name]
    ev = evaluate(specs, EvalConfig(profiles=(("2sig", profile),)))
    s = ev.summaries()[0]
    assert (s.n_nominal, s.tn, s.sysid_fp, s.oscillation_nominal) == (2, 2, 0, 2)
    rows = [o for o in ev.outcomes if o.method == "C-BeFore [2sig]"]
    assert all(o.n_oscillation >= 1 and o.n_warnings == 0 for o in rows)


def test_daemon_says_the_advisory_with_its_own_text_and_event(profile) -> None:
    """The real p-raised tlog through the daemon core: the advisory's STATUSTEXT and its
    repeats, a state event with the amplitude and tilt, custom_mode 7; no LOC text."""
    cfg = DaemonConfig()
    acts = feed_tlog(profile, need(P_RAISED), cfg)
    said = [x for _, _, x in texts(acts)]
    assert OSCILLATION_TEXT in said
    assert "cbefore: oscillating 5s, bounded: check gains" in said
    assert not [x for x in said if "LOC" in x], said
    ev = [
        a.record
        for _, a in acts
        if isinstance(a, Event)
        and a.record["event"] == "state"
        and a.record["state"] == "oscillation"
    ]
    assert ev and ev[0]["oscillation_amplitude"] > 0.5 and 0.0 <= ev[0]["tilt_deg"] <= 60.0
    assert ev[0]["alert"] == OSCILLATION_TEXT and ev[0]["reason"] == "none"
    assert 7 in {a.custom_mode for _, a in acts if isinstance(a, Heartbeat)}
    on = [t for t, s, _ in state_changes(acts) if s == "oscillation"]
    reps = [a.record for _, a in acts if isinstance(a, Event) and a.record["event"] == "repeat"]
    assert on and all(r["state"] == "oscillation" for r in reps) and len(reps) >= 4


def test_tilt_feed_goes_unknown_when_attitude_stops() -> None:
    feed = TiltFeed(0.5)
    assert math.isnan(feed.tilt_deg(0.0))
    feed.on_attitude(SimpleNamespace(roll=math.radians(-20.0), pitch=math.radians(35.0)), 1.0)
    assert feed.tilt_deg(1.4) == pytest.approx(35.0)
    assert math.isnan(feed.tilt_deg(1.6))
