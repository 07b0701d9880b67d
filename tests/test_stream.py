"""The one streaming path (:func:`cbefore.stream.run_stream`) and the paths built on it.

* Replay, calibrate, evaluate and sweep agree sample for sample on one log with every input
  quirk the core handles (unusable rows, a gap, a rate drop, a row out of order), and that
  log's outputs equal an independent run: the same rows without the unusable ones, pushed one
  at a time through ``StreamMonitor.push``.
* ``push_many`` reports the core's input events (too_slow once, not again after a gap).
* Chunking is bit-identical; the verdict refuses slow and unusable logs with typed errors.
* The state-change record has one schema (replay's file; the daemon adopts the builder).
"""

from __future__ import annotations

import dataclasses
import io
import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import cbefore
from cbefore._core import REASON_NAMES, STATE_CODES, STATE_NAMES
from cbefore.calibration import calibrate, ews_trace
from cbefore.commands import replay
from cbefore.errors import InputError, TelemetryTooSlowError
from cbefore.evaluation import EvalConfig, cascade_warnings, evaluate_file, summarise
from cbefore.evaluation.baselines import ac1_prior_warnings
from cbefore.evaluation.dataset import FlightSpec
from cbefore.evaluation.sweep import SweepTask, build_profile, run_task
from cbefore.events import SCHEMA_KEYS, StateEventBuilder
from cbefore.sim import simulate
from cbefore.sim.flight import Flight
from cbefore.sim.writers import write_flight
from cbefore.sources import read_log
from cbefore.stream import run_stream

LAYOUT = "betaflight-quadx"
SIGNALS = ("u_p", "u_q")


def _rows(f: Flight, keep: np.ndarray[Any, Any]) -> Flight:
    """The flight with only the rows ``keep`` (every per-sample array)."""
    return dataclasses.replace(
        f,
        t_s=f.t_s[keep],
        rpm=f.rpm[keep],
        roll_deg=f.roll_deg[keep],
        pitch_deg=f.pitch_deg[keep],
        yaw_deg=f.yaw_deg[keep],
        armed=f.armed[keep],
    )


def quirky(f: Flight) -> tuple[Flight, np.ndarray[Any, Any]]:
    """The flight with a rate drop (0.3-0.7 s at a third of the rate), unusable rows (NaN at
    1.0 s, negative at 1.04 s), a 0.1 s gap at 1.2 s and one row out of order at 2 s, all
    before the manoeuvre; also the mask of the rows a clean stream would use."""
    n = f.t_s.size
    idx = np.arange(n)
    keep = ~((idx >= 150) & (idx < 350) & (idx % 3 != 0)) & ~((idx >= 600) & (idx < 650))
    g = _rows(f, keep)
    g.rpm[500:506, 1] = np.nan
    g.rpm[520:524, 2] = -50.0
    j = int(np.searchsorted(g.t_s, 2.0))
    g.t_s[j] = g.t_s[j - 10]  # out of order: dropped by the resampler
    usable = np.all(np.isfinite(g.rpm), axis=1) & np.all(g.rpm >= 0, axis=1)
    return g, usable


@pytest.fixture(scope="module")
def data(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    d = tmp_path_factory.mktemp("paths")
    cal = [
        write_flight(simulate(sc, "cinego", s), d / f"cal_{sc}_{s}.csv")
        for sc in ("nominal", "yaw-loc")
        for s in (1000, 1001)
    ]
    loc, usable = quirky(simulate("yaw-loc", "cinego", 5))
    path = write_flight(loc, d / "quirky_loc_0005.csv")
    task = SweepTask(
        preset="cinego",
        layout=LAYOUT,
        rate_hz=None,
        signals=SIGNALS,
        detrend=None,
        ac1=None,
        windows=None,
        thresholds=(None,),
        calibration=tuple(FlightSpec(str(p)) for p in cal),
        evaluation=(FlightSpec(str(path)),),
    )
    return {"task": task, "cal": cal, "path": path, "usable": usable}


def _expand(records: list[dict[str, Any]], t: np.ndarray[Any, Any], key: str) -> list[Any]:
    """Per sample at times ``t``: the value of the last record at or before it."""
    times = np.array([r["t"] for r in records])
    at = np.searchsorted(times, t, side="right") - 1
    assert (at >= 0).all()
    return [records[i][key] for i in at]


def test_replay_calibrate_evaluate_and_sweep_agree_sample_for_sample(
    data: dict[str, Any],
) -> None:
    task: SweepTask = data["task"]
    log = read_log(data["path"])[0]
    # sweep's profile is calibrate's, bit for bit
    prof = build_profile(task)
    logs = [read_log(p)[0] for p in data["cal"]]
    nominal = [lg for lg in logs if lg.loc_time_s() is None]
    locs = [lg for lg in logs if lg.loc_time_s() is not None]
    direct = calibrate(nominal, locs, preset="cinego", layout=LAYOUT, signals=list(SIGNALS))
    atoms = lambda p: [(lo.atoms, no.atoms) for lo, no in p.references]  # noqa: E731
    assert atoms(direct.profile) == atoms(prof)
    ref = run_stream(log, prof)
    assert ref.stats["non_finite_rows"] == 6 and ref.stats["negative_rows"] == 4
    assert ref.stats["gaps"] >= 1 and ref.stats["too_slow"] > 0
    assert ref.stats["out_of_order"] == 1
    assert ref.event_counts()["too_slow"] == 1 and ref.event_counts()["rate_ok"] == 1
    warn = cascade_warnings(ref)
    assert warn.t_onset.size >= 1 and warn.t_onset[0] < log.loc_time_s()

    # independent: the usable rows only, one push at a time (no push_many, no cleaning needed)
    sm = cbefore.StreamMonitor(prof)
    armed = log.armed_at(log.t_s)
    one: list[Any] = []
    for i in np.flatnonzero(data["usable"]):
        out, _ = sm.push(float(log.t_s[i]), log.rpm[i].tolist(), bool(armed[i]))
        one.extend(out)
    assert len(one) == len(ref)
    np.testing.assert_array_equal([r.t for r in one], ref.t)
    np.testing.assert_array_equal([r.state_code for r in one], ref.state)
    np.testing.assert_array_equal([r.reason_code for r in one], ref.reason)
    np.testing.assert_array_equal([r.ews for r in one], ref.ews)
    np.testing.assert_array_equal([r.prior for r in one], ref.prior)

    # replay: its event file, expanded to every sample, is the reference's state and reason
    buf = io.StringIO()
    summary = replay.replay_log(log, prof, events_out=buf)
    records = [json.loads(line) for line in buf.getvalue().splitlines()]
    assert summary["processed_samples"] == len(ref)
    assert _expand(records, ref.t, "state") == [STATE_NAMES[s] for s in ref.state]
    assert _expand(records, ref.t, "reason") == [REASON_NAMES[r] for r in ref.reason]
    assert summary["first_warning"]["t_s"] == warn.t_onset[0]
    assert summary["warnings"] == warn.t_onset.size

    # calibrate: the E_k it takes its references from
    tr = ews_trace(log, prof)
    np.testing.assert_array_equal(tr.t_s, ref.t)
    np.testing.assert_array_equal(tr.ews, ref.ews)
    np.testing.assert_array_equal(tr.state, ref.state)
    # (a LOC flight as "nominal": its references overlap, which is not what is tested here)
    own = calibrate(
        [log], preset="cinego", layout=LAYOUT, signals=list(SIGNALS), max_atoms=0,
        refuse_overlap=False,
    )  # fmt: skip
    for k, (_, nom) in enumerate(own.profile.references):
        e = ref.ews[ref.monitored, k]
        np.testing.assert_array_equal(np.asarray(nom.atoms), np.sort(e[np.isfinite(e)]))

    # evaluate: the cascade's and the AC1-prior baseline's warnings
    cfg = EvalConfig(profiles=(("p", prof),), baselines=True)
    res = evaluate_file(FlightSpec(str(data["path"])), cfg)
    by = {o.method: o for o in res.outcomes}
    c = by["C-BeFore [p]"]
    assert (c.first_warning_s, c.n_warnings) == (warn.t_onset[0], warn.t_onset.size)
    prior = ac1_prior_warnings(ref, prof)
    a = by[f"AC1 prior D={prof.detector_windows[-1]} [p]"]
    assert a.n_warnings == prior.t_onset.size
    assert a.first_warning_s == (prior.t_onset[0] if prior.t_onset.size else None)

    # sweep: the same outcome as evaluate for its one grid point
    (row,) = run_task(task)
    s = summarise(res.outcomes, "C-BeFore [p]")
    assert (row.n_loc, row.tp, row.fn, row.early_fp) == (s.n_loc, s.tp, s.fn, s.early_fp)
    assert row.lead_median_s == s.lead_median_s


def test_push_many_announces_too_slow_once_across_a_gap() -> None:
    """200 Hz telemetry into a 500 Hz profile with a 0.2 s hole: one too_slow event. (The
    binding's own derivation reported too_slow, gap, too_slow.)"""
    prof = cbefore.profiles.builtin_profile("cinego", layout=LAYOUT)
    t = np.arange(1200) / 200.0
    keep = (t < 3.0) | (t >= 3.2)
    rng = np.random.default_rng(1)
    rpm = 12_000 + rng.normal(0, 100, (keep.sum(), 4))
    sm = cbefore.StreamMonitor(prof)
    res = sm.push_many(t[keep], rpm)
    assert [kind for _, kind in res.events] == ["too_slow"]
    assert sm.stats["gaps"] == 1 and sm.health == "too_slow"
    assert sm.status == ("degraded", "too_slow")
    v = sm.verdict()
    assert v.kind == "too_slow" and v.rate_hz == pytest.approx(200.0, rel=1e-6)


def test_chunking_is_bit_identical(data: dict[str, Any]) -> None:
    log = read_log(data["path"])[0]
    prof = cbefore.profiles.builtin_profile("cinego", layout=LAYOUT)
    one = run_stream(log, prof, chunk_rows=10**9)
    calls: list[int] = []
    many = run_stream(log, prof, chunk_rows=97, progress=calls.append)
    assert sum(calls) == log.n_samples and len(calls) == math.ceil(log.n_samples / 97)
    assert one.events == many.events and dict(one.stats) == dict(many.stats)
    for f in dataclasses.fields(one):
        if isinstance(getattr(one, f.name), np.ndarray):
            np.testing.assert_array_equal(getattr(one, f.name), getattr(many, f.name))


def test_verdict_refuses_slow_and_unusable_logs() -> None:
    log = simulate("nominal", "cinego", 3).to_log()
    prof = cbefore.profiles.builtin_profile("cinego", layout=LAYOUT)
    slow = dataclasses.replace(log, t_s=log.t_s[::4], rpm=log.rpm[::4])  # 125 Hz
    with pytest.raises(TelemetryTooSlowError) as e:
        run_stream(slow, prof)
    assert e.value.measured_hz == pytest.approx(125.0, rel=0.01)
    assert e.value.required_hz == pytest.approx(450.0)
    assert "125.0 Hz is too slow" in str(e.value)
    bad = dataclasses.replace(log, rpm=log.rpm * np.nan)
    with pytest.raises(InputError, match="no row has valid rotor speeds"):
        run_stream(bad, prof)
    hexa = cbefore.profiles.builtin_profile("cinego", layout="px4-hexax")
    with pytest.raises(InputError, match="6 motors"):
        run_stream(log, hexa)


def test_state_event_records_have_one_schema() -> None:
    prof = cbefore.profiles.builtin_profile("cinego", layout=LAYOUT)
    b = StateEventBuilder(prof)
    m = cbefore.Monitor(prof)
    r = m.step([12_000.0, 12_100.0, 11_900.0, 12_050.0], True)
    live = b.from_step(r, prev=None, health="ok", extra={"mono": 1.5})
    assert list(live)[: len(SCHEMA_KEYS)] == list(SCHEMA_KEYS) and live["mono"] == 1.5
    assert live["state"] == "inactive" and live["reason"] == "settling"
    assert live["reason_code"] == cbefore.REASON_CODES["settling"]
    assert live["window_probability"] == {"150": None, "500": None, "750": None}
    assert set(live["posterior"]) == set(prof.signals)
    overlay = b.from_step(r, prev="nominal", health="gap", state="degraded", reason="gap")
    assert (overlay["state_code"], overlay["reason"]) == (STATE_CODES["degraded"], "gap")
    own = b.record(
        t=2.0, state="degraded", reason="link_lost", prev="nominal", dt_loc_s=math.nan,
        window_probability=[0.1, math.inf, 0.3], posterior=[[0.1, 0.2, 0.3]] * 3,
        ews=[0.5, math.nan, 0.2], health="ok",
    )  # fmt: skip
    assert own["reason_code"] is None and own["dt_loc"] is None
    assert own["window_probability"]["500"] is None and own["ews"]["u_q/ma25/ac50"] is None
    json.dumps(own, allow_nan=False)
    with pytest.raises(ValueError, match="schema key"):
        b.record(**{**_args(own), "extra": {"state": "x"}})
    with pytest.raises(ValueError, match="detector windows"):
        b.record(**{**_args(own), "window_probability": [0.1]})


def _args(rec: dict[str, Any]) -> dict[str, Any]:
    return {
        "t": rec["t"],
        "state": rec["state"],
        "reason": rec["reason"],
        "prev": rec["prev"],
        "dt_loc_s": rec["dt_loc"],
        "window_probability": list(rec["window_probability"].values()),
        "posterior": [list(p.values()) for p in rec["posterior"].values()],
        "ews": list(rec["ews"].values()),
        "health": rec["health"],
    }


def test_replay_counts_warning_episodes(tmp_path: Path, data: dict[str, Any]) -> None:
    """Issue 13 item 6: a log with two warning episodes says 2 (np.diff of the boolean flag
    counted starts and ends: 4)."""
    prof = build_profile(data["task"])
    f = simulate("nominal", "cinego", 1)  # two false alarms with this profile
    path = write_flight(f, tmp_path / "two.csv")
    log = read_log(path)[0]
    ref = run_stream(log, prof)
    flag = ref.warning.tolist()
    starts = sum(1 for i, w in enumerate(flag) if w and (i == 0 or not flag[i - 1]))
    assert starts == 2
    assert int(np.sum(np.diff(ref.warning, prepend=False) > 0)) == 4  # the old count
    s = replay.replay_log(log, prof)
    assert s["warnings"] == 2
    text = replay.format_summary(str(path), prof, [s])
    assert "(2 warning episodes)" in text
