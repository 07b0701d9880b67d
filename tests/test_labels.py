"""The label rule (issue 12 item 6): eq. 1 against ``recovering:S``, on the real logs that flip
(acro 2 kHz, the 252 Hz 7-inch log 2, the INDIflight throws), the ArduPilot SITL crash and a
simulated yaw-LOC, through labels_for, replay, calibrate and evaluate."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from cbefore.errors import ConfigError, LogReadError
from cbefore.evaluation import EvalConfig, evaluate
from cbefore.evaluation.dataset import FlightSpec
from cbefore.labels import (
    EQ1,
    RECOVERY_HOLD_S,
    Excursion,
    LabelRule,
    excursions,
    labels_for,
    loc_time_by_rule,
    parse_label_rule,
)
from cbefore.profiles import builtin_profile
from cbefore.sim import simulate
from cbefore.sim.writers import write_flight
from cbefore.sources import read_log
from shared_logs import ACRO_2KHZ, INDIFLIGHT_LOGS, SEVEN_INCH_252HZ, SITL, need, read_shared

RULE = parse_label_rule("recovering:1.5")


def _att(t: list[float], roll: list[float]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    ta = np.asarray(t, dtype=np.float64)
    return ta, np.asarray(roll, dtype=np.float64), np.zeros_like(ta)


def test_parse_label_rule() -> None:
    assert parse_label_rule("eq1") is EQ1
    r = parse_label_rule("recovering:2")
    assert (r.kind, r.recovery_s, r.hold_s, r.text) == (
        "recovering",
        2.0,
        RECOVERY_HOLD_S,
        "recovering:2",
    )
    r = parse_label_rule("recovering:1.5:0.5")
    assert (r.recovery_s, r.hold_s, r.text) == (1.5, 0.5, "recovering:1.5:0.5")
    for bad in ("", "eq2", "recovering", "recovering:", "recovering:x", "recovering:0",
                "recovering:-1", "recovering:nan", "recovering:1:2:3"):  # fmt: skip
        with pytest.raises(ConfigError, match="label-rule"):
            parse_label_rule(bad)


def test_excursions_hand_table() -> None:
    """10 Hz attitude, hold 1 s: a 0.2 s flip upright for 2 s (recovered at 1.2 s); then a
    tumble whose upright passes last 0.3 s, merged into one excursion from 3.2 s until it stays
    upright from 4.0 s to the end (4.0 .. 5.1 s >= 1 s)."""
    t = [round(0.1 * i, 1) for i in range(52)]
    roll = [0.0] * 52
    for i in (10, 11):  # 1.0, 1.1 s
        roll[i] = 150.0
    for i in (32, 33, 37, 38, 39):  # 3.2-3.3 s, upright 3.4-3.6 s, 3.7-3.9 s
        roll[i] = -170.0
    att = _att(t, roll)
    assert excursions(att, 1.0) == [Excursion(1.0, 1.2), Excursion(3.2, 4.0)]
    assert loc_time_by_rule(att, EQ1) == 1.0
    # recovered within 0.2 s and 0.8 s: both not LOC under recovering:1
    assert loc_time_by_rule(att, LabelRule("recovering", 1.0)) is None
    # recovering:0.5: the tumble took 0.8 s, so LOC at its first sample
    assert loc_time_by_rule(att, LabelRule("recovering", 0.5)) == 3.2
    # a hold of 2.5 s: the first flip's 2 s upright are too short, so it merges with the tumble
    assert excursions(att, 2.5) == [Excursion(1.0, None)]
    assert loc_time_by_rule(att, LabelRule("recovering", 10.0, 2.5)) == 1.0


def test_excursion_to_the_end_of_the_log_is_loc() -> None:
    """Beyond 90 deg at the last sample, or upright for less than the hold when the log ends:
    no recovery is seen, so LOC."""
    t = [0.1 * i for i in range(20)]
    assert excursions(_att(t, [0.0] * 15 + [120.0] * 5), 1.0) == [Excursion(1.5, None)]
    late = _att(t, [0.0] * 14 + [120.0] * 2 + [0.0] * 4)  # upright 1.6 .. 1.9 s
    assert loc_time_by_rule(late, RULE) == pytest.approx(1.4)
    assert loc_time_by_rule(_att(t, [0.0] * 20), RULE) is None


def test_acro_2khz_flips_are_loc_by_eq1_and_recovered_by_the_rule() -> None:
    (lg,) = read_shared(ACRO_2KHZ)
    assert labels_for(lg).loc_time_s == pytest.approx(3.44, abs=0.01)
    assert labels_for(lg).is_loc
    lab = labels_for(lg, RULE)
    assert not lab.is_loc and lab.rule == "recovering:1.5"
    assert lg.attitude is not None
    exc = excursions(lg.attitude, RULE.hold_s)
    assert len(exc) == 4  # four flips, each back upright within 0.2 s
    assert all(x.recovered_at_s is not None and x.recovered_at_s - x.start_s < 0.2 for x in exc)


def test_252hz_log2_flips_are_loc_by_eq1_and_recovered_by_the_rule() -> None:
    lg = read_shared(SEVEN_INCH_252HZ)[2]
    assert labels_for(lg).loc_time_s == pytest.approx(126.49, abs=0.01)
    assert labels_for(lg, RULE).loc_time_s is None


def test_indiflight_throws_become_nominal() -> None:
    if not INDIFLIGHT_LOGS:
        pytest.skip("INDIflight logs not present")
    for path in INDIFLIGHT_LOGS:
        (lg,) = read_shared(path)
        assert labels_for(lg).is_loc, path.name  # the throw's tumble is beyond 90 deg
        t0 = labels_for(lg).loc_time_s
        assert t0 is not None and t0 < 10.0
        assert labels_for(lg, RULE).loc_time_s is None, path.name


def test_sitl_tumbling_crash_stays_loc() -> None:
    """The mistuned ArduPilot SITL crash tumbles (back below 90 deg for tenths of a second
    between turns): LOC at the same first sample under both rules."""
    (lg,) = read_shared(need(SITL / "ardupilot-copter-4.7dev-sitl-mistuned-crash.tlog"))
    t1 = labels_for(lg).loc_time_s
    assert t1 is not None
    assert labels_for(lg, RULE).loc_time_s == t1


def test_simulated_yaw_loc_stays_loc_under_both(tmp_path: Path) -> None:
    fl = simulate("yaw-loc", "cinego", 3)
    assert fl.loc_time_s is not None
    path = write_flight(fl, tmp_path / "cinego_loc_0003.csv")
    (lg,) = read_log(path)
    eq1, rec = labels_for(lg), labels_for(lg, RULE)
    assert eq1.source == rec.source == "sidecar"
    assert eq1.loc_time_s == rec.loc_time_s == pytest.approx(fl.loc_time_s)
    # the same with the sidecar removed: from the CSV's attitude
    path.with_name(path.name + ".labels.json").unlink()
    (lg,) = read_log(path)
    assert labels_for(lg).source == "attitude"
    assert labels_for(lg, RULE).loc_time_s == pytest.approx(fl.loc_time_s, abs=0.003)


def test_evaluate_counts_a_recovered_flip_as_nominal() -> None:
    spec = FlightSpec(path=str(need(ACRO_2KHZ)))
    prof = builtin_profile("cinego", layout="betaflight-quadx")
    ev = evaluate([spec], EvalConfig(profiles=(("b", prof),), label_rule=RULE))
    (o,) = ev.outcomes
    assert o.category == "nominal" and o.outcome in ("TN", "SysID_FP")
    assert o.loc_time_s is None


def test_replay_reports_the_label_under_the_rule() -> None:
    """The CLI option reaches the summary; eq. 1 (the default) on the same log labels the
    first flip; the rule labels, it does not change what the monitor says."""
    import subprocess
    import sys

    from cbefore.commands.replay import replay_log

    res = subprocess.run(
        [sys.executable, "-m", "cbefore", "replay", str(need(ACRO_2KHZ)), "--preset", "cinego",
         "--layout", "betaflight-quadx", "--json", "--label-rule", "recovering:1.5"],
        capture_output=True, text=True, check=True,
    )  # fmt: skip
    (b,) = json.loads(res.stdout)["logs"]
    assert b["label_rule"] == "recovering:1.5" and b["loc_label"] is None
    (lg,) = read_shared(ACRO_2KHZ)
    a = replay_log(lg, builtin_profile("cinego", layout="betaflight-quadx"))
    assert a["label_rule"] == "eq1" and a["loc_label"]["t_s"] == pytest.approx(3.44, abs=0.01)
    assert a["first_warning"]["t_s"] == pytest.approx(b["first_warning"]["t_s"])
    assert a["warnings"] == b["warnings"]


def test_calibrate_refuses_a_recovered_flight_as_loc() -> None:
    from cbefore.calibration import calibrate

    if not INDIFLIGHT_LOGS:
        pytest.skip("INDIflight logs not present")
    (throw,) = read_shared(INDIFLIGHT_LOGS[0])
    (nominal,) = read_shared(ACRO_2KHZ)
    with pytest.raises(LogReadError, match=r"no LOC label \(label rule recovering:1.5\)"):
        calibrate([nominal], [throw], preset="cinego", layout="betaflight-quadx", label_rule=RULE)
