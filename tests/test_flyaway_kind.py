"""The kind of a warning, flyaway or LOC (issue 17; :mod:`cbefore.flyaway_kind`).

Against independent references: hand-computed rule tables; the simulator's flyaway and yaw-LOC
flights with the flyaway profile of docs/results/flyaway_profile (calibrated without flyaway
data); the recorded ArduCopter SITL vibration flyaways (``data/sitl-flyaway``, their labels
from the true SIM_STATE altitude) and the shared SITL LOC crash, whose GLOBAL_POSITION_INT
pymavlink decodes; the daemon core fed those tlogs and flights, as on the live link.
"""

from __future__ import annotations

import io
import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from pymavlink import mavutil

import cbefore
from cbefore.calibration import calibrate
from cbefore.commands.replay import replay_log
from cbefore.daemon import DaemonConfig, Event
from cbefore.daemon.texts import flyaway_message
from cbefore.errors import LogReadError
from cbefore.evaluation.flyaway import kind_confusion
from cbefore.evaluation.metrics import FlightOutcome
from cbefore.flyaway_kind import (
    FLYAWAY_ABOVE_TARGET_M,
    FLYAWAY_CLIMB_MPS,
    FLYAWAY_CLIMB_ONLY_MPS,
    KindRule,
    VerticalState,
    VerticalTracker,
    first_warning_kind,
    oscillation_mask,
    tlog_vertical_track,
    warning_kind,
)
from cbefore.sim import simulate
from cbefore.sources import read_log
from cbefore.stream import run_stream
from shared_logs import SITL, need
from support.core_messages import core_with_vehicle, drive, feed_tlog, texts
from support.flights import LATE_MANOEUVRE

REPO = Path(__file__).resolve().parents[1]
FLY_DATA = REPO / "data" / "sitl-flyaway"
PROFILES = REPO / "docs" / "results" / "flyaway_profile"
VIBXYZ_CLIP_2 = FLY_DATA / "ardupilot-copter-4.7dev-sitl-vibxyz-clip-seed2.tlog"
VIBZ_CLIP_1 = FLY_DATA / "ardupilot-copter-4.7dev-sitl-vibz-clip-seed1.tlog"
FF8_CRASH = SITL / "ardupilot-copter-4.7dev-sitl-ff8-crash.tlog"
NOMINAL_1 = SITL / "ardupilot-copter-4.7dev-sitl-nominal-aggressive-1.tlog"


def _mix(platform: str) -> cbefore.Profile:
    path = PROFILES / f"{platform}_mix_l1w125m25_d50_l0.45.json"
    return cbefore.Profile.from_json(path.read_text(encoding="utf-8"))


@pytest.fixture(scope="module")
def sitl_profile() -> cbefore.Profile:
    """The SITL flyaway study's 3-signal C-BeFore profile (docs/results/sitl_flyaway.md):
    calibrated on the shared SITL nominal flight only, no flyaway data."""
    logs = list(read_log(need(NOMINAL_1)))
    return calibrate(
        logs, preset="cinego", layout="ardupilot-quadplus", rate_hz=200.0,
        signals=["u_p", "u_q", "u_r"],
    ).profile  # fmt: skip


def test_vertical_rule_table() -> None:
    """Hand table at and around each threshold; unknown parts never make a flyaway."""
    a, c, c1 = FLYAWAY_ABOVE_TARGET_M, FLYAWAY_CLIMB_MPS, FLYAWAY_CLIMB_ONLY_MPS
    table: list[tuple[VerticalState | None, str]] = [
        (None, "loc"),
        (VerticalState(None, None), "loc"),
        (VerticalState(a, c), "flyaway"),  # both at their threshold
        (VerticalState(a - 0.01, c), "loc"),  # not high enough
        (VerticalState(a, c - 0.01), "loc"),  # high but not climbing (holding, sinking back)
        (VerticalState(10.0, -1.0), "loc"),
        (VerticalState(None, c1), "flyaway"),  # no commanded altitude: the climb alone
        (VerticalState(float("nan"), c1 - 0.01), "loc"),
        (VerticalState(0.0, c1), "flyaway"),  # an altitude error of 0 does not veto a climb
        (VerticalState(0.0, c1 - 0.01), "loc"),
        (VerticalState(a, c1, 59.0), "flyaway"),
        (VerticalState(a, c1, 60.0), "loc"),  # tilted within the last second: a crash
        (VerticalState(a, None), "loc"),
        (VerticalState(a, float("nan")), "loc"),
    ]
    for v, want in table:
        assert warning_kind(None, v) == want, v
    # the signals' share decides alone from a majority on
    assert warning_kind(0.5, None) == "flyaway" and warning_kind(0.49, None) == "loc"
    assert warning_kind(0.0, VerticalState(a, c)) == "flyaway"


def test_oscillation_signals_and_share_by_hand() -> None:
    """The flyaway profile's lag-1-sample AR(2) pair is its oscillation pair; the share is
    that pair's mean posterior over the sum of both pairs' means at the window of largest
    stacked probability (hand-computed)."""
    prof = _mix("cinego")
    assert oscillation_mask(prof) == [False, False, True, True]
    rule = KindRule(prof)
    post = [[0.1, 0.2, 0.3], [0.3, 0.2, 0.1], [0.9, 0.0, 1.0], [0.7, 0.0, 0.6]]
    wp = [0.5, 0.1, 0.4]  # window 0 has the largest stacked probability
    assert rule.share(post, wp) == pytest.approx(0.8 / (0.8 + 0.2))
    assert rule.share(post, [float("nan")] * 3) is None
    assert rule.share([[0.0] * 3] * 4, wp) is None  # no posterior mass: nothing to share
    # the paper's AC1 stack has no oscillation signal: the vertical state alone decides
    ac1 = KindRule(cbefore.Profile.from_json((PROFILES / "cinego_ref10.json").read_text()))
    assert not ac1.has_oscillation_signals and ac1.share(post, wp) is None


@pytest.mark.parametrize("platform", ["cinego", "datacan75"])
def test_simulated_flyaway_says_flyaway_and_yaw_loc_says_loc(platform: str) -> None:
    """Held-out simulated flights (seed 0) with the flyaway profile: the flyaway's first
    warning comes before its label and is a flyaway's; the yaw-LOC's is a LOC's (the study
    measured every held-out flight: docs/results/flyaway_kind.md)."""
    prof = _mix(platform)
    fly = simulate("flyaway", platform, 0)
    loc = simulate("yaw-loc", platform, 0)
    assert fly.flyaway_time_s is not None and loc.loc_time_s is not None
    for flight, event, want in ((fly, fly.flyaway_time_s, "flyaway"), (loc, loc.loc_time_s, "loc")):
        res = run_stream(flight.to_log(), prof)
        warn = np.asarray(res.t)[np.isfinite(np.asarray(res.dt_loc_s))]
        first = float(warn[warn >= flight.manoeuvre_start_s][0])
        assert first < event
        assert first_warning_kind(res, prof, first) == want, (platform, flight.scenario)


def test_tlog_vertical_track_is_the_tlogs_global_position(sitl_profile: cbefore.Profile) -> None:
    """The track of a real SITL flyaway tlog is its autopilot's GLOBAL_POSITION_INT as
    pymavlink decodes it (relative_alt - commanded, -vz), on the reader's clock; it rises
    above the commanded altitude before the true-altitude flyaway label."""
    log = next(iter(read_log(VIBXYZ_CLIP_2)))
    track = tlog_vertical_track(log, commanded_alt_m=15.0)
    conn = mavutil.mavlink_connection(str(VIBXYZ_CLIP_2), dialect="ardupilotmega")
    rel, vz = [], []
    while (m := conn.recv_match(type="GLOBAL_POSITION_INT")) is not None:
        if (m.get_srcSystem(), m.get_srcComponent()) == (1, 1):
            rel.append(m.relative_alt / 1000.0)
            vz.append(m.vz / 100.0)
    conn.close()
    assert len(track.t_s) == len(rel) > 100
    np.testing.assert_allclose(track.above_target_m, np.asarray(rel) - 15.0)
    np.testing.assert_allclose(track.climb_mps, -np.asarray(vz))
    assert np.all(np.diff(track.t_s) >= 0) and log.t_s[0] - 1 <= track.t_s[0]
    label = json.loads(VIBXYZ_CLIP_2.with_name(VIBXYZ_CLIP_2.name + ".labels.json").read_text())
    fly_t = label["labels"]["flyaway_time_s"]
    before = track.t_s < fly_t
    assert np.max(track.above_target_m[before]) > FLYAWAY_ABOVE_TARGET_M


def test_replay_says_the_sitl_kinds(sitl_profile: cbefore.Profile) -> None:
    """Replay of the real SITL flights: the vibration flyaway that climbs fast is said
    FLYAWAY (before its label), the LOC crash is said LOC; the vibration flyaway whose EKF
    believes it is *below* the commanded altitude is said LOC: the known miss, stated."""
    out = {}
    for path in (VIBXYZ_CLIP_2, VIBZ_CLIP_1, need(FF8_CRASH)):
        ev = io.StringIO()
        summary = replay_log(next(iter(read_log(path))), sitl_profile, events_out=ev)
        recs = [json.loads(line) for line in ev.getvalue().splitlines()]
        out[path.name] = (summary["first_warning"], recs)
    fw, recs = out[VIBXYZ_CLIP_2.name]
    assert fw["kind"] == "flyaway"  # climbing 30 m/s (EKF) at the first warning
    said = [r for r in recs if r.get("kind") == "flyaway"]
    assert said and said[0]["t"] < 68.24  # the flyaway label (manifest)
    assert out[need(FF8_CRASH).name][0]["kind"] == "loc"
    assert not [r for r in out[need(FF8_CRASH).name][1] if r.get("kind") == "flyaway"]
    assert out[VIBZ_CLIP_1.name][0]["kind"] == "loc"  # the miss
    # every warning state record carries its kind; other states carry null
    for _, rs in out.values():
        for r in rs:
            if r["event"] == "state":
                assert (r["kind"] is not None) == (r["state"] in ("forecast", "loc")), r


def test_kind_confusion_counts() -> None:
    """The evaluation's confusion line counts by outcome (hand-made rows)."""

    def row(cat: str, outcome: str, kind: str | None) -> FlightOutcome:
        return FlightOutcome("f", "C-BeFore [p]", cat, outcome, warning_kind=kind)

    rows = [
        row("flyaway", "flyaway_detected", "flyaway"),
        row("flyaway", "flyaway_detected", "loc"),
        row("flyaway", "flyaway_missed", None),
        row("flyaway", "flyaway_early", "loc"),  # not in time: not counted
        row("loc", "TP", "loc"),
        row("loc", "TP", "flyaway"),
        row("loc", "TP", "loc"),
        row("nominal", "SysID_FP", "loc"),
    ]
    assert kind_confusion(rows) == [
        "warning kind [C-BeFore [p]]: said FLYAWAY on flyaways warned in time 1/2, "
        "LOC warned in time 1/3, false alarms 0/1"
    ]


def _said(acts: list[tuple[float, Any]]) -> list[str]:
    return [t for _, _, t in texts(acts)]


def _kind_events(acts: list[tuple[float, Any]]) -> list[dict[str, Any]]:
    return [a.record for _, a in acts if isinstance(a, Event) and "kind" in a.record]


def test_daemon_says_flyaway_on_the_sitl_vibration_flyaway(sitl_profile: cbefore.Profile) -> None:
    """The daemon core fed the real SITL flyaway tlog (GLOBAL_POSITION_INT as the autopilot
    sent it): a FLYAWAY STATUSTEXT before the flyaway label, the state or kind event says
    ``flyaway``; fed the LOC crash tlog it says LOC and never FLYAWAY."""
    acts = feed_tlog(sitl_profile, VIBXYZ_CLIP_2)
    fly = [(now, t) for now, _, t in texts(acts) if t.startswith("cbefore: FLYAWAY")]
    assert fly, _said(acts)
    assert all(len(t) <= 50 for _, t in fly)
    assert any(r["kind"] == "flyaway" for r in _kind_events(acts))
    log = next(iter(read_log(VIBXYZ_CLIP_2)))
    assert log.t_log_s is not None
    first_recv = float(fly[0][0])  # tlog receive clock (absolute)
    conn = mavutil.mavlink_connection(str(VIBXYZ_CLIP_2), dialect="ardupilotmega")
    t0 = float(conn.recv_match()._timestamp)
    conn.close()
    t_reader = float(np.interp(first_recv - t0, log.t_log_s, log.t_s))
    assert t_reader < 68.24  # the manifest's flyaway label
    crash = feed_tlog(sitl_profile, need(FF8_CRASH))
    said = _said(crash)
    assert any(t.startswith("cbefore: LOC") for t in said), said
    assert not [t for t in said if "FLYAWAY" in t], said


def test_daemon_flyaway_profile_on_a_simulated_flyaway() -> None:
    """A simulated flyaway (no vertical messages at all) with the flyaway profile: its
    oscillation pair makes the first warning a FLYAWAY; a yaw-LOC stays LOC."""
    prof = _mix("cinego")
    for scenario, word in (("flyaway", "FLYAWAY"), ("yaw-loc", "LOC in")):
        flight = simulate(scenario, "cinego", 0)
        core, msgs = core_with_vehicle(prof)
        acts = drive(core, msgs, flight, 1.0)
        warn = [t for t in _said(acts) if "LOC" in t or "FLYAWAY" in t]
        assert warn and word in warn[0], (scenario, warn)
        states = [r for r in _kind_events(acts) if r["event"] == "state" and r["kind"]]
        assert states[0]["kind"] == ("flyaway" if scenario == "flyaway" else "loc")


def test_daemon_kind_changes_when_the_climb_shows(profile: cbefore.Profile) -> None:
    """A warning of the 2-signal profile (no oscillation pair) on a simulated yaw-LOC flight,
    with ArduPilot-style vertical messages fed from 0.2 s into the warning: climbing 3 m/s at
    2 m above the commanded altitude. The LOC text comes first, then a FLYAWAY one and a
    ``kind`` event; the repeat of the lasting warning says FLYAWAY too."""
    from cbefore.sources._dialect import load_link_dialect

    flight = simulate("yaw-loc", "cinego", 0, overrides=LATE_MANOEUVRE)
    res = run_stream(flight.to_log(), profile)
    warn_t = np.asarray(res.t)[np.isfinite(np.asarray(res.dt_loc_s))]
    assert warn_t.size
    t_climb = float(warn_t[0]) + 0.2
    link = load_link_dialect()
    tx = link.MAVLink(None, srcSystem=1, srcComponent=1)
    dec = link.MAVLink(None)

    def rt(m: Any) -> Any:
        return dec.decode(bytearray(m.pack(tx)))

    extra = []
    for k in range(40):
        t = t_climb + 0.1 * k
        extra.append(
            (t, rt(link.MAVLink_global_position_int_message(0, 0, 0, 0, 0, 0, 0, -300, 0)))
        )
        extra.append((t, rt(link.MAVLink_nav_controller_output_message(0, 0, 0, 0, 0, -2.0, 0, 0))))
    core, msgs = core_with_vehicle(profile, DaemonConfig(warning_repeat_s=1.0))
    acts = drive(core, msgs, flight, 1.0, extra=extra)
    said = _said(acts)
    first_loc = next(i for i, t in enumerate(said) if t.startswith("cbefore: LOC"))
    fly = [i for i, t in enumerate(said) if t.startswith("cbefore: FLYAWAY")]
    assert fly and fly[0] > first_loc, said
    kinds = [r for r in _kind_events(acts) if r["event"] == "kind"]
    assert kinds and kinds[0]["kind"] == "flyaway"
    fed = sum(t <= float(flight.t_s[-1]) for t, _ in extra)  # the flight ends after its LOC
    assert core.counters["vertical_messages"] == fed > 0


def test_flyaway_texts_fit_statustext() -> None:
    for args in (("forecast", 0.4321), ("forecast", None), ("loc",), ("loc", None, 12.0)):
        _, text, key = flyaway_message(*args)  # type: ignore[arg-type]
        assert text.startswith("cbefore: FLYAWAY") and len(text) <= 50 and key.startswith("flyaway")
    assert flyaway_message("forecast", 0.4321)[1] == "cbefore: FLYAWAY, LOC in 0.43s"


def test_tracker_forgets_stale_state() -> None:
    tr = VerticalTracker(max_age_s=1.0)
    assert tr.state(0.0) is None

    class Msg:
        vz = -250  # cm/s, down positive: climbing 2.5 m/s
        alt_error = -1.5

    tr.on_message(Msg(), "GLOBAL_POSITION_INT", 0.0)
    tr.on_message(Msg(), "NAV_CONTROLLER_OUTPUT", 0.5)
    assert tr.state(0.9) == VerticalState(1.5, 2.5)
    assert tr.state(1.2) == VerticalState(1.5, None)  # the climb is stale
    assert tr.state(1.6) is None


def test_calibrate_takes_a_flyaway_label_for_loc_and_refuses_it_as_nominal(
    tmp_path: Path,
) -> None:
    """A simulated flyaway flight given as a LOC flight calibrates with its flyaway label as
    the event (provenance says so); given as nominal it is refused, naming why."""
    from cbefore.sim.writers import write_flight

    nom = write_flight(simulate("nominal", "cinego", 1000), tmp_path / "nom.csv")
    fly = write_flight(simulate("flyaway", "cinego", 1000), tmp_path / "fly.csv")
    nominal = list(read_log(nom))
    flyaway = list(read_log(fly))
    cal = calibrate(nominal, flyaway, preset="cinego", layout="betaflight-quadx",
                    signals=["u_p", "u_q"], refuse_overlap=False)  # fmt: skip
    assert "fly.csv (flyaway label)" in cal.profile.provenance
    with pytest.raises(LogReadError, match="flyaway label"):
        calibrate(nominal + flyaway, preset="cinego", layout="betaflight-quadx")
