"""Opt-in protection (issue 15): :mod:`cbefore.daemon.params` and :mod:`cbefore.daemon.protect`.

In-process :class:`cbefore.daemon.DaemonCore` fed a simulated flight that warns of LOC (PX4
style, ESC_STATUS) with PARAM_VALUE traffic as ArduPilot and PX4 send it, answering the
daemon's PARAM_SET / DO_SET_MODE the way the autopilot does (or not, for the failure modes);
then the real daemon against :class:`support.fake_autopilot.FakeAutopilot`. The real-autopilot
test is tests/test_sitl_protect.py.
"""

from __future__ import annotations

import itertools
from typing import Any

import pytest

import cbefore
from cbefore.daemon import DaemonConfig, Event, StatusText
from cbefore.daemon.actions import ParamRequestRead, ParamSet, SetMode
from cbefore.daemon.params import ARDUPILOT_RATE_PARAMS, PX4_RATE_PARAMS, ParamTracker
from cbefore.daemon.protect import ProtectConfig, mode_numbers
from cbefore.errors import ConfigError
from cbefore.sim import simulate
from support.core_messages import CoreMessages, core_with_vehicle, drive, state_changes
from support.fake_autopilot import FakeAutopilot, free_udp_port
from support.flights import LATE_MANOEUVRE
from support.harness import play_out, read_event_log, wait_for

GOOD = {"MC_ROLLRATE_P": 0.15, "MC_PITCHRATE_P": 0.15, "MC_ROLLRATE_FF": 0.0}


def _protect_events(acts: list[tuple[float, Any]], what: str | None = None) -> list[dict[str, Any]]:
    return [
        a.record
        for _, a in acts
        if isinstance(a, Event)
        and a.record["event"] == "protect"
        and (what is None or a.record["what"] == what)
    ]


def _run(
    profile: cbefore.Profile,
    protect: ProtectConfig,
    change_at: float | None,
    *,
    echo: bool = True,
    ack_result: int | None = 0,
) -> tuple[list[tuple[float, Any]], Any]:
    """The late-manoeuvre LOC flight (forecast a few s after 8 s) with MC_ROLLRATE_FF changed
    to 8 at flight time ``change_at`` (None: never); the autopilot answers reads, echoes sets
    (``echo``) and acknowledges DO_SET_MODE with ``ack_result`` (None: no answer)."""
    flight = simulate("yaw-loc", "cinego", 0, overrides=LATE_MANOEUVRE)
    msgs = CoreMessages()
    core, _ = core_with_vehicle(profile, DaemonConfig(protect=protect))
    params = dict(GOOD)

    def respond(a: Any) -> list[Any]:
        if isinstance(a, ParamRequestRead) and a.name in params:
            return [msgs.param_value(a.name, params[a.name])]
        if isinstance(a, ParamSet):
            params[a.name] = a.value
            return [msgs.param_value(a.name, a.value)] if echo else []
        if isinstance(a, SetMode) and ack_result is not None:
            return [msgs.ack(ack_result, command=msgs.mod.MAV_CMD_DO_SET_MODE)]
        return []

    # the reads the core asked for when it found the vehicle, answered at the first sample
    first = [msgs.param_value(n, v) for n, v in params.items()]
    extra = [(0.0, m) for m in first]
    if change_at is not None:
        extra.append((change_at, msgs.param_value("MC_ROLLRATE_FF", 8.0)))
    acts = drive(core, msgs, flight, 1.0, extra=extra, respond=respond)
    end = acts[-1][0]
    for k in range(1, 201):  # 2 s more of timer after the flight: retries run out
        acts += [(end + 0.01 * k, a) for a in core.on_timer(end + 0.01 * k)]
    return acts, params


def test_tracker_known_good_needs_nominal_time_after_a_change() -> None:
    tr = ParamTracker(("ATC_RAT_RLL_FF", "ATC_RAT_*_P"), good_after_s=5.0)
    assert tr.missing() == ["ATC_RAT_RLL_FF"]
    assert tr.on_value("ATC_RAT_RLL_FF", 0.0, 9, 0.0) is not None  # first reading
    assert tr.on_value("ATC_RAT_PIT_P", 0.135, 9, 0.0) is not None  # pattern
    assert tr.on_value("SIM_VIB_MOT_MAX", 250.0, 9, 0.0) is None  # not allowlisted
    assert not tr.on_state("nominal", "none", 1.0) and tr.on_state("nominal", "none", 6.0)
    assert tr.good == {"ATC_RAT_RLL_FF": 0.0, "ATC_RAT_PIT_P": 0.135}
    ch = tr.on_value("ATC_RAT_RLL_FF", 8.0, 9, 7.0)
    assert ch is not None and (ch.old, ch.new, ch.own) == (0.0, 8.0, False)
    assert tr.last_change == 7.0
    assert not tr.on_state("nominal", "none", 11.9)  # nominal since the change only 4.9 s
    assert tr.changed_since_good() == {"ATC_RAT_RLL_FF": (0.0, 8.0)}
    assert tr.on_state("nominal", "none", 12.1) and tr.good["ATC_RAT_RLL_FF"] == 8.0
    held = ParamTracker(("ATC_RAT_RLL_FF",), good_after_s=1.0, hold_s=10.0)
    held.on_value("ATC_RAT_RLL_FF", 0.0, 9, 0.0)
    assert held.on_state("nominal", "none", 0.0) is False and held.on_state("nominal", "none", 1.0)
    held.on_value("ATC_RAT_RLL_FF", 8.0, 9, 2.0)
    assert not held.on_state("nominal", "none", 11.9)  # nominal 9.9 s but within the window
    assert held.good == {"ATC_RAT_RLL_FF": 0.0} and held.on_state("nominal", "none", 12.0)
    # float32 on the wire: 0.135 comes back as 0.13500000536441803, the same value
    assert tr.on_value("ATC_RAT_PIT_P", 0.13500000536441803, 9, 13.0) is None


def test_default_allowlists_name_the_rate_controllers() -> None:
    assert len(ARDUPILOT_RATE_PARAMS) == 22 and "INS_GYRO_FILTER" in ARDUPILOT_RATE_PARAMS
    assert {"ATC_RAT_RLL_FF", "ATC_RAT_PIT_FLTE", "ATC_RAT_YAW_FLTT"} <= set(ARDUPILOT_RATE_PARAMS)
    assert {"MC_ROLLRATE_P", "MC_PITCHRATE_D", "MC_YAWRATE_K"} <= set(PX4_RATE_PARAMS)
    assert all(len(n) <= 16 for n in ARDUPILOT_RATE_PARAMS + PX4_RATE_PARAMS)


def test_mode_numbers_are_the_autopilots() -> None:
    """ArduCopter's mode numbers (ArduCopter mode.h: ALT_HOLD 2, LOITER 5, LAND 9) and PX4's
    main/sub modes (px4_custom_mode.h: ALTCTL main 2; AUTO 4 / AUTO_LAND 6)."""
    quad = 2  # MAV_TYPE_QUADROTOR
    assert mode_numbers("ALT_HOLD", "ardupilot", quad) == (1, 2, 0)
    assert mode_numbers("LAND", "ardupilot", quad) == (1, 9, 0)
    assert mode_numbers("LOITER", "ardupilot", quad) == (1, 5, 0)
    assert mode_numbers("ALTCTL", "px4", quad)[1:] == (2, 0)  # type: ignore[index]
    assert mode_numbers("LAND", "px4", quad)[1:] == (4, 6)  # type: ignore[index]
    assert mode_numbers("ALT_HOLD", "px4", quad) is None
    with pytest.raises(ConfigError, match="not an ArduCopter or PX4 mode"):
        ProtectConfig.parse("mode:HOVER_PLEASE")
    with pytest.raises(ConfigError, match="unknown action"):
        ProtectConfig.parse("explode")
    assert ProtectConfig.parse("mode:alt_hold").mode == "ALT_HOLD"


def test_revert_on_a_forecast_soon_after_a_change(profile: cbefore.Profile) -> None:
    """FF raised 2 s before the manoeuvre (after 3.5 s nominal: known good after 2 s): the
    forecast comes within the window, the daemon
    sets the one changed parameter back to its known-good value, the echo confirms it, and it
    acts once although the warning lasts."""
    acts, params = _run(profile, ProtectConfig(action="revert", good_after_s=2.0), change_at=6.0)
    # read at connect (core_with_vehicle); names the autopilot has not answered are asked
    # again, twice more
    reads = [a.name for _, a in acts if isinstance(a, ParamRequestRead)]
    assert sorted(reads) == sorted(2 * sorted(set(PX4_RATE_PARAMS) - set(GOOD)))
    sets = [(t, a) for t, a in acts if isinstance(a, ParamSet)]
    assert [(a.name, a.value) for _, a in sets] == [("MC_ROLLRATE_FF", 0.0)], sets
    assert params["MC_ROLLRATE_FF"] == 0.0
    fc = next(t for t, s, _ in state_changes(acts) if s in ("forecast", "loc"))
    assert sets[0][0] == pytest.approx(fc, abs=0.02)  # at the forecast, not later
    (act,) = _protect_events(acts, "revert")
    assert act["params"] == {"MC_ROLLRATE_FF": {"from": 8.0, "to": 0.0}}
    (outcome,) = _protect_events(acts, "outcome")
    assert outcome["ok"] is True
    texts = [a.text for _, a in acts if isinstance(a, StatusText)]
    assert "cbefore: PROTECT revert 1 param(s)" in texts
    assert any(t.startswith("cbefore: revert OK") for t in texts), texts
    own = [a.record for _, a in acts if isinstance(a, Event) and a.record["event"] == "param"]
    assert [(r["name"], r["value"], r["own"]) for r in own if r["old"] is not None] == [
        ("MC_ROLLRATE_FF", 8.0, False),
        ("MC_ROLLRATE_FF", 0.0, True),
    ]


def test_no_action_without_a_recent_change(profile: cbefore.Profile) -> None:
    """The same forecast with no change, or with the change outside the window: no action,
    logged once as no_action."""
    for change_at in (None, 0.5):
        acts, _params = _run(
            profile, ProtectConfig(action="revert", window_s=3.0, good_after_s=2.0), change_at
        )
        assert not [a for _, a in acts if isinstance(a, ParamSet | SetMode)]
        assert len(_protect_events(acts, "no_action")) == 1


def test_missing_echo_is_retried_then_reported(profile: cbefore.Profile) -> None:
    cfg = ProtectConfig(action="revert", retries=3, echo_timeout_s=0.3, good_after_s=2.0)
    acts, _ = _run(profile, cfg, change_at=6.0, echo=False)
    sets = [t for t, a in acts if isinstance(a, ParamSet)]
    assert len(sets) == 3 and all(b - a >= 0.3 - 1e-9 for a, b in itertools.pairwise(sets))
    (outcome,) = _protect_events(acts, "outcome")
    assert outcome["ok"] is False and "no PARAM_VALUE echo of MC_ROLLRATE_FF" in outcome["why"]
    assert outcome["mono"] >= sets[-1] + 0.3 - 1e-9
    assert any("FAILED" in a.text for _, a in acts if isinstance(a, StatusText))


@pytest.mark.parametrize(("ack", "ok"), [(0, True), (4, False), (None, False)])
def test_mode_switch_checks_the_command_ack(
    profile: cbefore.Profile, ack: int | None, ok: bool
) -> None:
    """mode:LAND on PX4: DO_SET_MODE with AUTO/AUTO_LAND; accepted, refused (MAV_RESULT_FAILED)
    or never answered (retried, then a failure)."""
    acts, _ = _run(
        profile, ProtectConfig(action="mode", mode="LAND", good_after_s=2.0), 6.0, ack_result=ack
    )
    modes = [a for _, a in acts if isinstance(a, SetMode)]
    assert modes and (modes[0].custom_mode, modes[0].custom_sub_mode) == (4, 6)
    assert len(modes) == (1 if ack is not None else 3)
    (outcome,) = _protect_events(acts, "outcome")
    assert outcome["ok"] is ok, outcome
    if ack == 4:
        assert "refused: FAILED" in outcome["why"]


def test_daemon_reverts_on_the_fake_autopilot(profile_file: Any, daemons: Any) -> None:
    """The real daemon (``cbefore monitor --protect revert``) against the fake autopilot: it
    reads the parameters at connect, sees a GCS raise MC_ROLLRATE_FF 2 s before the
    manoeuvre, and on the forecast the fake autopilot receives PARAM_SET back to 0 and echoes
    it; the event log has the action and its confirmed outcome."""
    flight = simulate("yaw-loc", "cinego", 0, overrides=LATE_MANOEUVRE)
    port = free_udp_port()
    fake = FakeAutopilot(
        [flight],
        target=("127.0.0.1", port),
        params=dict(GOOD),
        param_changes=[(6.0, "MC_ROLLRATE_FF", 8.0)],
    )
    d = daemons(
        f"udpin:127.0.0.1:{port}",
        "--profile",
        str(profile_file),
        "--protect",
        "revert",
        "--protect-good-s",
        "2",
    )
    d.wait_ready()
    fake.start()
    wait_for(lambda: fake.param_sets, 60, "the daemon's PARAM_SET")
    play_out(fake, 60)
    d.stop()
    events = read_event_log(d)
    assert [(n, v) for _, n, v in fake.param_sets] == [("MC_ROLLRATE_FF", 0.0)]
    t_set = fake.param_sets[0][0]
    assert t_set is not None and 6.0 < t_set < flight.loc_time_s
    prot = [e for e in events if e["event"] == "protect" and e["what"] in ("revert", "outcome")]
    assert [e["what"] for e in prot] == ["revert", "outcome"] and prot[1]["ok"] is True
    assert events[-1]["protect"] == {"actions": 1, "failures": 0}


def test_early_trigger_acts_before_the_forecast(profile: cbefore.Profile) -> None:
    """``early_p``: within the window the revert comes once the largest window probability
    reaches it, before the forecast; outside the window (no change) a high probability does
    nothing."""
    base = ProtectConfig(action="revert", good_after_s=2.0)
    late, _ = _run(profile, base, change_at=6.0)
    early, _ = _run(profile, ProtectConfig(action="revert", good_after_s=2.0, early_p=0.5), 6.0)
    t_late = next(t for t, a in late if isinstance(a, ParamSet))
    t_early = next(t for t, a in early if isinstance(a, ParamSet))
    fc = next(t for t, s, _ in state_changes(early) if s in ("forecast", "loc"))
    assert t_early < fc and t_early < t_late, (t_early, fc, t_late)
    quiet, _ = _run(profile, ProtectConfig(action="revert", good_after_s=2.0, early_p=0.5), None)
    assert not [a for _, a in quiet if isinstance(a, ParamSet)]
    with pytest.raises(ConfigError, match="early-p"):
        ProtectConfig(action="revert", early_p=1.5)
