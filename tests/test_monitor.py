"""The monitor end to end vs the plain per-sample chain, gate, cascade, determinism, bad input.

Driving the cascade with exact, hand-picked window probabilities is impractical through the
public API (the probabilities are posteriors of AC1 windows), so the cascade is tested (a) by
a hand-scripted sequence on the plain chain's cascade (validating the reference), (b) by
replaying the engine's own window probabilities through that reference cascade, and (c) end to
end against the plain chain on inputs that make it fire forecasts and LOC-now.
"""

from __future__ import annotations

import copy
import json
import math
import pickle

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

import cbefore
from support.plain_chain import (
    STATE_CODES,
    PlainCascade,
    loc_like_rpm,
    posterior,
    run_plain,
)

FIELDS = (
    "sample",
    "state",
    "detrended",
    "ews",
    "posterior",
    "window_probability",
    "new_detection",
    "active",
    "dt_loc_s",
    "loc_now",
)

NOM = cbefore.Reference.normal(0.3, 0.2)


def small_profile(**kw) -> cbefore.Profile:
    args = dict(
        layout="betaflight-quadx",
        nominal=NOM,
        detector_windows=[40, 80, 120],
        detrend_window=10,
        ac1_window=20,
        settle_time_s=0.0,
        idle_speed=0.0,
    )
    args.update(kw)
    return cbefore.Profile.from_preset("cinego", **args)


def assert_matches_plain(res, plain, atol=1e-9):
    assert len(res) == len(plain["sample"])
    for f in FIELDS:
        got = np.asarray(getattr(res, f))
        want = plain[f]
        assert got.shape == want.shape, f
        if want.dtype.kind == "f":
            bad = np.isnan(got) != np.isnan(want)
            assert not bad.any(), (f, np.argwhere(bad)[:5])
            np.testing.assert_allclose(got, want, rtol=0, atol=atol, err_msg=f)
        else:
            bad = got != want
            assert not bad.any(), (f, np.argwhere(bad)[:5])


def results_equal(a, b) -> None:
    for f in (*FIELDS, "t"):
        x, y = np.asarray(getattr(a, f)), np.asarray(getattr(b, f))
        assert x.dtype == y.dtype and x.shape == y.shape, f
        if x.dtype.kind == "f":
            assert np.array_equal(x.view(np.uint64), y.view(np.uint64)), f  # bit for bit
        else:
            assert np.array_equal(x, y), f
    assert a.events == b.events


# ----------------------------------------------------------------------------- vs plain chain


def test_plain_chain_random_input_empirical_references():
    rng = np.random.default_rng(11)
    nominal = {
        "u_p": rng.normal(0.2, 0.2, 300),
        "u_q": rng.uniform(-0.2, 0.8, 50),
        "u_r": cbefore.Reference.normal(0.1, 0.3),
    }
    loc = {"u_p": rng.uniform(0.85, 1.0, 40), "u_q": cbefore.Reference.normal(0.95, 0.03)}
    p = small_profile(nominal=nominal, loc=loc, max_atoms=0, threshold=0.6)  # 0: keep all
    rpm = 20_000 + rng.normal(0, 40, (900, 4))
    res = cbefore.Monitor(p).run(rpm)
    assert_matches_plain(res, run_plain(p.to_json(), rpm))


def test_plain_chain_loc_like_input_fires_cascade():
    p = small_profile(threshold=0.8)
    rpm = loc_like_rpm(2400, seed=1, ramp_start=0.2)
    res = cbefore.Monitor(p).run(rpm)
    counts = np.bincount(res.state, minlength=6)
    # the input really drives the cascade: forecasts and LOC-now are issued
    assert counts[STATE_CODES["forecast"]] > 0 and counts[STATE_CODES["loc"]] > 0
    assert res.new_detection[:, :-1].any() and np.nanmax(res.dt_loc_s) > 0
    assert_matches_plain(res, run_plain(p.to_json(), rpm))


def test_plain_chain_cinego_preset():
    p = cbefore.Profile.from_preset(
        "cinego",
        layout="betaflight-quadx",
        nominal=cbefore.Reference.normal(0.45, 0.28),
        settle_time_s=0.0,
        threshold=0.75,
    )
    rpm = loc_like_rpm(1100, seed=3, ramp_start=0.0)
    res = cbefore.Monitor(p).run(rpm)
    # first E_k at index W + W_AC - 2 = 73; window 750 reports once 750 values were seen and
    # ceil(0.5 * 750) = 375 are finite -> warming up for 749 samples.
    assert (res.state == STATE_CODES["warming_up"]).sum() == 749
    assert_matches_plain(res, run_plain(p.to_json(), rpm))


def test_warmup_length():
    p = cbefore.Profile.from_preset(
        "cinego", layout="betaflight-quadx", nominal=NOM, settle_time_s=0.0, min_valid_fraction=1.0
    )
    res = cbefore.Monitor(p).run(loc_like_rpm(900, seed=3))
    # all 750 values finite: first report at index 73 + 749 = 822
    n_warm = int((res.state == STATE_CODES["warming_up"]).sum())
    assert n_warm == 822 and np.isfinite(res.window_probability[822]).all()
    # Profile.warmup_samples is the number of warming-up samples (index of the first report)
    assert p.warmup_samples == n_warm
    # with the default min_valid_fraction 0.5 the detectors report once the 750-window is full
    q = cbefore.Profile.from_preset(
        "cinego", layout="betaflight-quadx", nominal=NOM, settle_time_s=0.0
    )
    res = cbefore.Monitor(q).run(loc_like_rpm(900, seed=3))
    assert q.warmup_samples == int((res.state == STATE_CODES["warming_up"]).sum()) == 749


def test_plain_chain_with_bad_samples_and_armed_flag():
    """NaN/inf bursts (detectors lose their outputs -> degraded, cascade not stepped),
    negative and huge speeds, disarm/re-arm (windows restart)."""
    p = small_profile(threshold=0.8, min_valid_fraction=0.9)
    rpm = loc_like_rpm(2000, seed=5, ramp_start=0.2)
    rpm[300, 1] = np.nan
    rpm[500:520, 2] = np.inf
    rpm[900:1000] = np.nan  # longer than 10% of every window: all outputs lost
    rpm[1200] = -rpm[1200]
    rpm[1300, 0] = 2e5  # glitch (1e17 and up lose the running sums: see test_building_blocks)
    armed = np.ones(len(rpm), dtype=bool)
    armed[1500:1510] = False
    res = cbefore.Monitor(p).run(rpm, armed=armed)
    counts = np.bincount(res.state, minlength=6)
    assert counts[STATE_CODES["degraded"]] > 0 and counts[STATE_CODES["inactive"]] == 10
    assert_matches_plain(res, run_plain(p.to_json(), rpm, armed))


def test_plain_chain_hexa_layout():
    motors = [
        (0.0, 1.0, "cw"),
        (0.0, -1.0, "ccw"),
        (0.87, -0.5, "cw"),
        (-0.87, 0.5, "ccw"),
        (0.87, 0.5, "ccw"),
        (-0.87, -0.5, "cw"),
    ]
    p = small_profile(layout=cbefore.MotorLayout("hexa", motors), threshold=0.7)
    rng = np.random.default_rng(2)
    rpm = np.hstack([loc_like_rpm(900, seed=8), 20_000 + rng.normal(0, 30, (900, 2))])
    res = cbefore.Monitor(p).run(rpm)
    assert_matches_plain(res, run_plain(p.to_json(), rpm))


# ----------------------------------------------------------------------------- gate


def gate_profile(**kw):
    return small_profile(detector_windows=[4, 8], detrend_window=2, ac1_window=3, **kw)


def test_gate_settle_time_and_idle_speed():
    # 0.01 s at 500 Hz = 5 samples of settling; idle 1000 (mean |speed|)
    p = gate_profile(settle_time_s=0.01, idle_speed=1000.0)
    m = cbefore.Monitor(p)
    assert m.step([500.0] * 4).state == "inactive"
    for _ in range(5):
        assert m.step([2000.0] * 4).state == "inactive"
    assert m.step([2000.0, 2001.0, 1999.0, 2000.5]).state == "warming_up"
    assert m.step([np.nan] * 4).state == "warming_up"  # a bad frame keeps the gate
    assert m.step([999.0] * 4).state == "inactive"  # drops at once
    assert m.step([-3000.0, 3000.0, -3000.0, 3000.0]).state == "inactive"  # settling again
    # mean |speed| exactly at idle counts as flying
    m2 = cbefore.Monitor(gate_profile(settle_time_s=0.0, idle_speed=1000.0))
    assert m2.step([1000.0] * 4).state == "warming_up"
    assert m2.step([0.0, 0.0, 0.0, 4000.0]).state == "warming_up"
    assert m2.step([0.0, 0.0, 0.0, 3999.0]).state == "inactive"


def test_gate_armed_flag():
    m = cbefore.Monitor(gate_profile(settle_time_s=0.0))
    assert m.step([1.0] * 4, armed=False).state == "inactive"
    assert m.step([1.0] * 4, armed=None).state == "warming_up"
    assert m.step([1.0] * 4, armed=False).state == "inactive"
    m = cbefore.Monitor(gate_profile(settle_time_s=0.0, use_armed_flag=False))
    assert m.step([1.0] * 4, armed=False).state == "warming_up"


def test_gate_plain_chain_random_schedule():
    p = small_profile(settle_time_s=0.02, idle_speed=15_000.0, threshold=0.8)
    rpm = loc_like_rpm(1600, seed=9, ramp_start=0.1)
    rpm[200:230] = 5000.0  # idle
    rpm[700:705] = 14_000.0
    armed = np.ones(len(rpm), dtype=bool)
    armed[1000:1003] = False
    res = cbefore.Monitor(p).run(rpm, armed=armed)
    assert_matches_plain(res, run_plain(p.to_json(), rpm, armed))


def test_reactivation_restarts_every_window():
    """After the gate drops and comes back, the output equals a fresh monitor fed from the
    re-activation sample on (sample counter aside)."""
    p = small_profile(threshold=0.8)
    rpm = loc_like_rpm(1500, seed=4, ramp_start=0.1)
    armed = np.ones(len(rpm), dtype=bool)
    armed[700] = False
    a = cbefore.Monitor(p).run(rpm, armed=armed)
    b = cbefore.Monitor(p).run(rpm[701:])
    for f in FIELDS[1:]:
        np.testing.assert_array_equal(np.asarray(getattr(a, f))[701:], getattr(b, f), err_msg=f)
    np.testing.assert_array_equal(a.sample[701:], b.sample + 701)
    # restart() does the same (and settles again with the gate)
    m = cbefore.Monitor(p)
    m.run(rpm[:701])
    m.restart()
    c = m.run(rpm[701:])
    np.testing.assert_array_equal(c.posterior, b.posterior)


# ----------------------------------------------------------------------------- detector/cascade


@pytest.mark.parametrize(
    ("prior", "wl", "wn", "want"),
    [
        (0.8, 0.1, 0.3, 0.6 / 0.65),  # Phi_L = 0.75
        (0.5, 0.1, 0.3, 0.75),  # even prior -> Phi_L
        (0.3, 0.0, 0.0, 0.3),  # both distances 0 -> Phi = 0.5 -> prior
        (0.0, 0.5, 0.0, 0.0),  # prior 0, Phi_N = 1
        (1.0, 0.5, 0.0, 0.0),  # prior 1, Phi_L = 0: 0/0 -> 0
        (1.0, 0.0, 0.5, 1.0),
        (0.0, 0.0, 0.5, 0.0),  # 0 / (0 + 1 * 0) -> 0
        (0.9, 0.2, 0.2, 0.9),
        (0.25, 0.3, 0.1, (0.25 * 0.25) / (0.25 * 0.25 + 0.75 * 0.75)),
    ],
)
def test_posterior_table(prior, wl, wn, want):
    assert posterior(prior, wl, wn) == pytest.approx(want, abs=1e-15)


def test_negative_ac1_gives_prior_zero_and_posterior_zero():
    # anti-correlated noise: every E_k < 0 -> prior 0 -> posterior exactly 0 (eq. 3)
    rng = np.random.default_rng(3)
    n = 600
    rpm = np.empty((n, 4))
    s = np.zeros(4)
    for j in range(n):
        s = -0.9 * s + rng.normal(0, 30, 4)
        rpm[j] = 20_000 + s
    res = cbefore.Monitor(small_profile()).run(rpm)
    assert np.nanmax(res.ews[200:]) < 0
    ready = np.isfinite(res.window_probability).all(axis=1)
    assert ready.sum() > 100
    assert (res.posterior[ready] == 0.0).all()
    assert (res.state[ready] == STATE_CODES["nominal"]).all()


def test_plain_cascade_scripted_sequence():
    """Hand-computed: windows [2, 5, 8], lambda 0.5 (reference cascade, cascade.rs readings)."""
    c = PlainCascade([2, 5, 8], 0.5)
    lo, hi = 0.1, 0.9
    steps = [
        (0, [hi, lo, lo], None),  # D=2 detects: G0 = 0 + 6 = 6; 1 of 2 active: no majority
        (1, [hi, lo, lo], None),  # active: no new detection
        (2, [lo, hi, lo], 26 / 9),  # D=5: G1 = 5, alpha0 = min(2/3, 1); (1*2/3*4 + 2*3)/3
        (3, [lo, lo, lo], 2.0),  # (1*2/3*3 + 2*2)/3
        (4, [lo, lo, None], (2 / 3 * 2 + 2) / 3),
        (5, [lo, lo, lo], (2 / 3) / 3),  # G1 = 5 reached, not passed
        (6, [lo, lo, lo], None),  # G1 expired; 1 of 2 active
        (7, [hi, lo, lo], None),  # G0 expired at 7 -> new detection, G0 = 13
        (8, [lo, lo, hi], 0.0),  # largest window: LOC now
    ]
    for i, probs, want in steps:
        _new, active, dt, loc_now = c.step(i, probs)
        if want is None:
            assert dt is None, i
        else:
            assert dt == pytest.approx(want, abs=1e-12), i
        assert loc_now == (i == 8)
    assert active == [True, False, False]


def test_engine_cascade_replays_its_window_probabilities():
    """The engine's cascade outputs equal the reference cascade fed with the engine's own
    aggregates (isolates the cascade from the detectors)."""
    p = small_profile(threshold=0.75)
    rpm = loc_like_rpm(3000, seed=21, ramp_start=0.1)
    res = cbefore.Monitor(p).run(rpm)
    c = PlainCascade(p.detector_windows, p.threshold)
    ready = False
    fired = 0
    for i in range(len(rpm)):
        wp = res.window_probability[i]
        aggs = [None if np.isnan(v) else float(v) for v in wp]
        ready |= all(a is not None for a in aggs)
        if not ready or all(a is None for a in aggs):
            assert not res.new_detection[i].any() and np.isnan(res.dt_loc_s[i])
            continue
        new, active, dt, loc_now = c.step(int(res.sample[i]), aggs)
        fired += any(new)
        assert list(res.new_detection[i]) == new, i
        assert list(res.active[i]) == active, i
        assert bool(res.loc_now[i]) == loc_now, i
        if dt is None:
            assert np.isnan(res.dt_loc_s[i]), i
        else:
            assert res.dt_loc_s[i] == pytest.approx(dt / p.sample_rate_hz, abs=1e-12), i
    assert fired > 5
    # eq. 8/9 bound the forecast by the largest gap to D_d
    w = p.detector_windows
    dt = res.dt_loc_s[np.isfinite(res.dt_loc_s)]
    assert dt.min() >= 0 and dt.max() <= (w[-1] - w[0]) / p.sample_rate_hz
    assert (res.dt_loc_s[res.loc_now] == 0).all()
    assert not res.active[:, -1].any()


# ----------------------------------------------------------------------------- determinism


@pytest.fixture(scope="module")
def loc_data():
    return small_profile(threshold=0.8), loc_like_rpm(1500, seed=7, ramp_start=0.1)


def test_step_equals_run_bit_for_bit(loc_data):
    p, rpm = loc_data
    res = cbefore.Monitor(p).run(rpm)
    m = cbefore.Monitor(p)
    for i, row in enumerate(rpm):
        s = m.step(row.tolist())
        assert s.sample == res.sample[i] and s.state_code == res.state[i]
        assert s.state == cbefore.STATE_NAMES[res.state[i]]
        assert s.t == res.t[i] == i / p.sample_rate_hz
        for f in ("detrended", "ews", "window_probability", "new_detection", "active"):
            assert np.array_equal(np.asarray(getattr(s, f)), getattr(res, f)[i], equal_nan=True)
        assert np.array_equal(np.asarray(s.posterior), res.posterior[i], equal_nan=True)
        assert s.loc_now == res.loc_now[i]
        assert s.warning == (s.dt_loc_s is not None)
        if s.dt_loc_s is None:
            assert np.isnan(res.dt_loc_s[i])
        else:
            assert s.dt_loc_s == res.dt_loc_s[i]


def test_chunks_and_fresh_monitors_identical(loc_data):
    p, rpm = loc_data
    once = cbefore.Monitor(p).run(rpm)
    results_equal(once, cbefore.Monitor(p).run(rpm))
    m = cbefore.Monitor(p)
    parts = [m.run(rpm[a:b]) for a, b in [(0, 1), (1, 333), (333, 333), (333, 1000), (1000, 1500)]]
    for f in FIELDS:
        cat = np.concatenate([np.asarray(getattr(r, f)) for r in parts])
        assert np.array_equal(cat, np.asarray(getattr(once, f)), equal_nan=True), f
    # reset gives a fresh monitor
    m.reset()
    results_equal(m.run(rpm), once)


@pytest.mark.parametrize("how", ["pickle", "copy", "deepcopy", "state_bytes"])
def test_fork_mid_stream(loc_data, how):
    p, rpm = loc_data
    once = cbefore.Monitor(p).run(rpm)
    m = cbefore.Monitor(p)
    m.run(rpm[:777])
    if how == "pickle":
        m2 = pickle.loads(pickle.dumps(m))
    elif how == "copy":
        m2 = copy.copy(m)
    elif how == "deepcopy":
        m2 = copy.deepcopy(m)
    else:
        m2 = cbefore.Monitor(p)
        m2.restore_state(m.state_bytes())
    assert m2.state_bytes() == m.state_bytes()
    a = m.run(rpm[777:])
    b = m2.run(rpm[777:])
    results_equal(a, b)
    np.testing.assert_array_equal(a.posterior, once.posterior[777:])


def test_non_contiguous_inputs(loc_data):
    p, rpm = loc_data
    once = cbefore.Monitor(p).run(rpm)
    fortran = np.asfortranarray(rpm)
    assert not fortran.flags.c_contiguous
    results_equal(cbefore.Monitor(p).run(fortran), once)
    wide = np.zeros((len(rpm) * 2, 8))
    wide[::2, 1::2] = rpm
    strided = wide[::2, 1::2]
    assert not strided.flags.c_contiguous
    results_equal(cbefore.Monitor(p).run(strided), once)
    rev = rpm[::-1].copy()[::-1]  # negative strides
    results_equal(cbefore.Monitor(p).run(rev), once)
    u = cbefore.rotor_speed_differences(strided, "betaflight-quadx")
    np.testing.assert_array_equal(u, cbefore.rotor_speed_differences(rpm, "betaflight-quadx"))
    np.testing.assert_array_equal(
        cbefore.rolling_ac1(wide[::2, 1], 20), cbefore.rolling_ac1(rpm[:, 0].copy(), 20)
    )


def test_stream_monitor_push_many_chunks_and_push():
    p = small_profile(threshold=0.8)
    rpm = loc_like_rpm(1200, seed=2, ramp_start=0.1)
    rng = np.random.default_rng(0)
    t = np.cumsum(rng.uniform(0.8, 1.2, len(rpm)) / 500.0)  # jittered 500 Hz telemetry
    t[600:] += 0.2  # a gap
    t[100] = t[99]  # duplicate
    once = cbefore.StreamMonitor(p).push_many(t, rpm)
    assert len(once) > 1000 and ("gap" in [e for _, e in once.events])
    s = cbefore.StreamMonitor(p)
    parts = [s.push_many(t[a:b], rpm[a:b]) for a, b in [(0, 5), (5, 601), (601, 1200)]]
    for f in (*FIELDS, "t"):
        cat = np.concatenate([np.asarray(getattr(r, f)) for r in parts])
        assert np.array_equal(cat, np.asarray(getattr(once, f)), equal_nan=True), f
    assert [e for r in parts for e in r.events] == once.events
    s2 = cbefore.StreamMonitor(p)
    steps, outcomes = [], []
    for ti, row in zip(t, rpm, strict=True):
        out, outcome = s2.push(float(ti), row.tolist())
        steps.extend(out)
        outcomes.append(outcome)
    assert "duplicate" in outcomes and "gap" in outcomes
    assert len(steps) == len(once)
    for i, s_ in enumerate(steps):
        assert s_.t == once.t[i] and s_.sample == once.sample[i]
        assert np.array_equal(np.asarray(s_.posterior), once.posterior[i], equal_nan=True)
        assert s_.state_code == once.state[i]
    assert s2.stats == s.stats
    assert s2.stats["duplicates"] == 1 and s2.stats["gaps"] == 1


# ----------------------------------------------------------------------------- properties

any_float = st.floats(allow_nan=True, allow_infinity=True, allow_subnormal=True, width=64)
rpm_arrays = hnp.arrays(
    np.float64,
    st.tuples(st.integers(0, 60), st.just(4)),
    elements=st.one_of(any_float, st.floats(19_000, 21_000)),
)


@settings(max_examples=50, deadline=None)
@given(rpm=rpm_arrays)
def test_outputs_bounded_and_streaming_equals_batch(rpm):
    p = gate_profile(settle_time_s=0.0)
    res = cbefore.Monitor(p).run(rpm)
    assert len(res) == len(rpm)
    for f in ("posterior", "window_probability"):
        v = np.asarray(getattr(res, f))
        v = v[~np.isnan(v)]
        assert ((v >= 0) & (v <= 1)).all()
    e = res.ews[~np.isnan(res.ews)]
    assert ((e >= -1) & (e <= 1)).all()
    d = res.dt_loc_s[~np.isnan(res.dt_loc_s)]
    assert (d >= 0).all()
    assert set(np.unique(res.state)) <= set(range(6))
    m = cbefore.Monitor(p)
    for i, row in enumerate(rpm):
        s = m.step(row.tolist())
        assert np.array_equal(np.asarray(s.posterior), res.posterior[i], equal_nan=True)
        assert s.state_code == res.state[i]


# ----------------------------------------------------------------------------- bad input


def test_bad_input():
    p = gate_profile(settle_time_s=0.0)
    m = cbefore.Monitor(p)
    empty = m.run(np.zeros((0, 4)))
    assert len(empty) == 0 and empty.posterior.shape == (0, 3, 2)
    with pytest.raises(cbefore.InputError, match="4 motors"):
        m.step([1.0, 2.0, 3.0])
    with pytest.raises(cbefore.InputError):
        m.run(np.ones((5, 6)))
    with pytest.raises(cbefore.InputError):
        m.run(np.ones((0, 3)))
    with pytest.raises(cbefore.InputError):
        m.run(np.ones((5, 4)), armed=np.ones(4, dtype=bool))
    # the failed calls changed nothing
    results_equal(m.run(np.ones((3, 4))), cbefore.Monitor(p).run(np.ones((3, 4))))
    # constant (stuck) speeds from the start: AC1 undefined, never a made-up number
    st_ = cbefore.Monitor(p).run(np.tile([20_000.3, 20_100.7, 19_900.1, 20_050.9], (100, 1)))
    assert np.isnan(st_.ews).all() and (st_.state == STATE_CODES["warming_up"]).all()
    s = cbefore.StreamMonitor(p)
    with pytest.raises(cbefore.InputError):
        s.push(float("nan"), [1.0] * 4)
    with pytest.raises(cbefore.InputError):
        s.push(0.0, [1.0] * 5)
    with pytest.raises(cbefore.InputError):
        s.push_many(np.zeros(3), np.ones((4, 4)))
    with pytest.raises(cbefore.InputError):
        s.tick(float("inf"))
    assert len(s.push_many(np.zeros(0), np.zeros((0, 4)))) == 0


WRONG_ARRAYS = {
    "int64": np.ones((5, 4), dtype=np.int64),
    "float32": np.ones((5, 4), dtype=np.float32),
    "1d": np.ones(4),
    "3d": np.ones((2, 2, 4)),
    "list": [[1.0, 2.0, 3.0, 4.0]],
}


@pytest.mark.parametrize("name", list(WRONG_ARRAYS))
def test_wrong_dtype_or_ndim_is_a_cbefore_error(name):
    m = cbefore.Monitor(gate_profile(settle_time_s=0.0))
    try:
        res = m.run(WRONG_ARRAYS[name])
    except cbefore.CbeforeError:
        return
    # accepted (converted): then it must equal the float64 result
    want = cbefore.Monitor(gate_profile(settle_time_s=0.0)).run(
        np.asarray(WRONG_ARRAYS[name], dtype=float).reshape(-1, 4)
    )
    np.testing.assert_array_equal(res.posterior, want.posterior)


def test_samples_seen_counts_every_step():
    m = cbefore.Monitor(gate_profile(settle_time_s=1.0))
    assert m.samples_seen == 0
    m.step([1.0] * 4)  # settling: inactive
    assert m.samples_seen == 1


def test_state_and_reason_codes_come_from_the_core():
    # pinned: the daemon sends the state code as HEARTBEAT custom_mode
    assert cbefore.STATE_NAMES == ("inactive", "warming_up", "nominal", "forecast", "loc",
                                   "degraded", "oscillation")  # fmt: skip
    assert all(cbefore.STATE_CODES[n] == i for i, n in enumerate(cbefore.STATE_NAMES))
    assert all(cbefore.REASON_CODES[n] == i for i, n in enumerate(cbefore.REASON_NAMES))
    assert set(cbefore._core.REASON_DESCRIPTIONS) == set(cbefore.REASON_NAMES)
    assert cbefore.REASON_NAMES[:1] == ("none",) and "flat_signal" in cbefore.REASON_NAMES
    assert cbefore._core.ASSUMED_LOC_RANGE == (0.9, 1.0)
    assert cbefore._core.DEFAULT_MAX_ATOMS == 1000


def test_reasons_and_prior_in_step_and_run_outputs():
    prof = small_profile()
    rng = np.random.default_rng(5)
    noisy = 12_000 + rng.normal(0, 100, (400, 4))
    flat = np.repeat(12_000 + 18.0 * rng.integers(0, 3, (300, 1)), 4, axis=1)  # equal motors
    rpm = np.vstack([noisy, flat])
    res = cbefore.Monitor(prof).run(rpm)
    m = cbefore.Monitor(prof)
    for i, row in enumerate(rpm):
        s = m.step(row.tolist())
        assert (s.reason_code, s.reason) == (res.reason[i], cbefore.REASON_NAMES[res.reason[i]])
        np.testing.assert_array_equal(s.prior, res.prior[i])
    names = np.asarray(cbefore.REASON_NAMES)[res.reason]
    states = np.asarray(cbefore.STATE_NAMES)[res.state]
    assert (names[states == "nominal"] == "none").all() and (states[:400] == "nominal").any()
    degraded = set(names[states == "degraded"])
    assert degraded == {"flat_signal"}, degraded  # not a gap, not a lost detector
    assert res.prior.shape == res.posterior.shape
    assert (np.isnan(res.prior) == np.isnan(res.posterior)).all()


def test_stream_drops_unusable_rows_and_reports_status():
    prof = small_profile()
    sm = cbefore.StreamMonitor(prof)
    assert sm.status == ("inactive", "no_data") and sm.health == "no_data"
    t = 0.0
    for k in range(300):
        t = k / 500.0
        row = [12_000.0 + (k * 37 % 200), 12_100.0, 11_900.0 + (k * 11 % 90), 12_050.0]
        if k % 50 == 7:
            row[1] = float("nan")
        if k % 50 == 9:
            row[2] = -1.0
        out, outcome = sm.push(t, row, True)
        assert (outcome == "invalid") == (k % 50 in (7, 9))
        assert outcome != "invalid" or out == []
    st = sm.stats
    assert (st["non_finite_rows"], st["negative_rows"], st["accepted"]) == (6, 6, 288)
    assert sm.status[0] in cbefore.STATE_NAMES and sm.verdict().kind == "usable"
    assert sm.tick(t + 0.2) and sm.events == ["gap"] and sm.status == ("degraded", "gap")
    # resampler keywords default to the core's values
    explicit = cbefore.StreamMonitor(prof, **cbefore._core.RESAMPLER_DEFAULTS)
    rpm = 12_000 + np.random.default_rng(2).normal(0, 50, (500, 4))
    a = cbefore.StreamMonitor(prof).push_many(np.arange(500) / 333.0, rpm)
    b = explicit.push_many(np.arange(500) / 333.0, rpm)
    assert a.events == b.events and [k for _, k in a.events] == ["too_slow"]
    np.testing.assert_array_equal(a.state, b.state)


# ----------------------------------------------------------------------------- indicators


def _oscillating_rpm(n: int, seed: int) -> np.ndarray:
    """Rotor speeds with a 7 Hz mode whose damping goes to zero (a Hopf-type LOC), a slow
    symmetric (collective) wobble, and noise, (n, 4) at 500 Hz."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) / 500.0
    amp = 20.0 + 300.0 * np.clip((t - 1.0) / (t[-1] - 1.0), 0, 1) ** 2
    mode = amp * np.sin(2 * np.pi * 7.0 * t)
    rpm = 18_000 + 150 * np.sin(2 * np.pi * 0.8 * t)[:, None] + rng.normal(0, 25, (n, 4))
    rpm += np.outer(mode, [-1.0, -1.0, 1.0, 1.0])  # u_p in Betaflight Quad-X order
    return rpm


def test_ar2_and_collective_signals_equal_the_standalone_chain():
    """Each signal's E_k in the monitor is the building blocks' chain (rotor-speed differences
    or numpy's mean rotor speed -> detrend -> rolling AC1 / AR(2) modulus), and an AR(2) window
    of it agrees with statsmodels' AutoReg."""
    from statsmodels.tsa.ar_model import AutoReg

    p = small_profile(indicator="ar2", signals=["u_p", "u_t"], ar2_window_s=0.5, ac1_window=None)
    mixed = json.loads(p.to_json())
    mixed["config"]["signals"].append(
        {"signal": "u_t", "detrend_window": 10, "indicator": {"kind": "ac1", "window": 20}}
    )
    mixed["references"].append({**mixed["references"][1], "signal": "u_t/ma10/ac20"})
    p = cbefore.Profile.from_json(json.dumps(mixed))
    assert p.signals == ["u_p/ma10/ar250l5", "u_t/ma10/ar250l5", "u_t/ma10/ac20"]
    rpm = _oscillating_rpm(3000, seed=4)
    res = cbefore.Monitor(p).run(rpm)
    x = np.column_stack(
        [cbefore.rotor_speed_differences(rpm, "betaflight-quadx")[:, 0], rpm.mean(axis=1)]
    )
    det = np.column_stack([cbefore.rolling_detrend(x[:, k], 10) for k in range(2)])
    level = np.abs(rpm).mean(axis=1)
    for k in range(2):
        ar2 = cbefore.rolling_ar2(det[:, k], level, window=250, lag=5)
        np.testing.assert_allclose(res.detrended[:, k], det[:, k], rtol=0, atol=1e-9)
        np.testing.assert_allclose(res.ews[:, k], ar2.indicator, rtol=0, atol=1e-12)
    np.testing.assert_allclose(res.ews[:, 2], cbefore.rolling_ac1(det[:, 1], 20), atol=1e-12)
    i = 2900
    a1, a2 = AutoReg(det[i - 249 : i + 1, 0], lags=[5, 10], trend="c").fit().params[1:]
    assert a1 * a1 + 4 * a2 < 0  # the 7 Hz mode: a complex pair
    assert res.ews[i, 0] == pytest.approx(min(1.0, math.sqrt(-a2)), abs=1e-9)
    # the growing mode moves u_p's indicator from 0 (real roots: noise) towards the unit
    # circle; the symmetric-only collective carries no such mode
    assert np.median(res.ews[300:1500, 0]) == 0 and res.ews[i, 0] > 0.8 > res.ews[i, 1]
    # step == run, bit for bit, and the warm-up covers the AR(2) window
    m = cbefore.Monitor(p)
    for row, e in zip(rpm[:700], res.ews[:700], strict=True):
        s = m.step(row.tolist())
        assert np.array_equal(np.asarray(s.ews).view(np.uint64), e.view(np.uint64))
    assert p.warmup_samples >= 10 + 250 - 2


def test_ar2_damping_profile_runs_the_same_fit_as_a_damping_ratio():
    """``indicator="ar2d"``: each signal's E_k is 1 - zeta of the rolling AR(2) fit
    (``rolling_ar2(...).damping``), zeta from the roots of statsmodels' AutoReg fit; the assumed
    LOC reference is U[0.9, 1]; step == run bit for bit."""
    from statsmodels.tsa.ar_model import AutoReg

    p = small_profile(indicator="ar2d", signals=["u_p", "u_q"], ar2_window_s=0.5, ac1_window=None)
    assert [i["kind"] for i in p.indicators] == ["ar2_damping"] * 2
    assert p.signals == ["u_p/ma10/ad250l5", "u_q/ma10/ad250l5"]
    loc = json.loads(p.to_json())["references"][0]["loc"]
    assert (loc["lo"], loc["hi"]) == (pytest.approx(0.9, abs=1e-15), 1.0)
    rpm = _oscillating_rpm(3000, seed=4)
    res = cbefore.Monitor(p).run(rpm)
    diffs = cbefore.rotor_speed_differences(rpm, "betaflight-quadx")
    for k in range(2):
        det = cbefore.rolling_detrend(diffs[:, k], 10)
        ar2 = cbefore.rolling_ar2(det, window=250, lag=5)
        np.testing.assert_allclose(res.ews[:, k], ar2.damping, rtol=0, atol=1e-12)
    det = cbefore.rolling_detrend(diffs[:, 0], 10)
    i = 2900
    a1, a2 = AutoReg(det[i - 249 : i + 1], lags=[5, 10], trend="c").fit().params[1:]
    root = np.roots([1.0, -a1, -a2])[0]
    s_tau = np.log(root)
    assert res.ews[i, 0] == pytest.approx(1.0 + s_tau.real / abs(s_tau), abs=1e-7)
    # the 7 Hz mode grows out of the noise: its damping indicator rises with it
    assert res.ews[i, 0] > 0.6 > np.median(res.ews[300:1500, 0])
    m = cbefore.Monitor(p)
    for row, e in zip(rpm[:700], res.ews[:700], strict=True):
        got = m.step(row.tolist())
        assert np.array_equal(np.asarray(got.ews).view(np.uint64), e.view(np.uint64))


def test_forecast_horizons_set_the_time_to_loc():
    """A calibrated horizon replaces (D_d - D_w) / rate: with only the smallest window
    detecting, dt_LOC counts down from its horizon."""
    kw = dict(threshold=0.8, detector_windows=[40, 80, 120])
    paper = small_profile(**kw)
    mine = small_profile(**kw, forecast_horizons_s=[0.05, 0.02, 0.0])
    rpm = loc_like_rpm(1500, seed=7, ramp_start=0.1)
    a, b = cbefore.Monitor(paper).run(rpm), cbefore.Monitor(mine).run(rpm)
    assert np.array_equal(a.window_probability, b.window_probability, equal_nan=True)
    first = np.flatnonzero(a.new_detection[:, 0])[0]
    assert not a.new_detection[first, 1:].any()
    hp, hm = paper.forecast_horizons_s, mine.forecast_horizons_s
    assert hp[0] == (120 - 40) / 500.0 and hm[0] == 0.05
    # every sample with a forecast: dt is within the horizons of its configuration
    for res, h in ((a, hp), (b, hm)):
        dt = res.dt_loc_s[np.isfinite(res.dt_loc_s)]
        assert dt.size > 0 and dt.max() <= max(h) + 1e-12
    assert np.nanmax(b.dt_loc_s) < np.nanmax(a.dt_loc_s)
