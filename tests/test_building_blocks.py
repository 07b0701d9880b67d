"""Building blocks of the engine vs independent references (scipy, pandas, eq. 2 by hand)."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp
from scipy import integrate
from scipy import stats as sps

import cbefore
from support.plain_chain import LAYOUTS, Ref, eq2_betaflight, layout_matrix

RNG = np.random.default_rng(20260101)


# ----------------------------------------------------------------------------- Wasserstein


def _adversarial_pairs():
    r = np.random.default_rng(7)
    yield r.normal(size=50), r.normal(0.3, 2.0, size=80)
    yield np.array([0.5]), np.array([0.5])  # identical single values
    yield np.array([0.5]), np.array([-2.0])  # single values
    yield np.repeat([0.1, 0.9], [30, 3]), np.repeat([0.1, 0.5, 0.9], [1, 10, 5])  # ties
    yield r.integers(0, 3, 40).astype(float), r.integers(0, 3, 7).astype(float)  # duplicates
    yield r.normal(size=3), r.normal(size=20_000)  # very different sizes
    yield r.normal(1e6, 1.0, 200), r.normal(1e6 + 0.5, 1.0, 300)  # large offset
    yield np.array([-1e9, 1e9]), np.array([0.0])  # huge spread
    yield np.full(17, 0.3), np.full(5, 0.3)  # all equal -> 0
    yield np.array([5e-324, 0.0]), np.array([0.0])  # subnormal


@pytest.mark.parametrize("pair", list(_adversarial_pairs()), ids=lambda p: f"n{len(p[0])}")
def test_wasserstein_matches_scipy(pair):
    u, v = pair
    want = sps.wasserstein_distance(u, v)
    got = cbefore.wasserstein_distance(u, v)
    scale = max(1.0, float(np.max(np.abs(np.r_[u, v]))))
    assert got == pytest.approx(want, rel=1e-12, abs=1e-12 * scale)
    # symmetric
    assert cbefore.wasserstein_distance(v, u) == pytest.approx(got, rel=1e-12, abs=1e-12 * scale)


def test_wasserstein_random_many():
    for _ in range(200):
        n, m = RNG.integers(1, 60, 2)
        u = np.round(RNG.normal(size=n), RNG.integers(0, 4))  # rounding creates ties
        v = np.round(RNG.normal(0.2, 1.5, size=m), RNG.integers(0, 4))
        assert cbefore.wasserstein_distance(u, v) == pytest.approx(
            sps.wasserstein_distance(u, v), rel=1e-12, abs=1e-14
        )


def test_wasserstein_nan_inf_and_empty():
    one = np.array([1.0, 2.0])
    # scipy propagates NaN for NaN input; we agree.
    assert math.isnan(sps.wasserstein_distance([np.nan, 1.0], one))
    assert math.isnan(cbefore.wasserstein_distance(np.array([np.nan, 1.0]), one))
    # scipy returns inf for an infinite sample; ours returns NaN ("holds NaN/inf" in its doc):
    # a documented difference, pinned here.
    assert sps.wasserstein_distance([np.inf], one) == np.inf
    assert math.isnan(cbefore.wasserstein_distance(np.array([np.inf]), one))
    # scipy raises ValueError on an empty sample; ours returns NaN.
    with pytest.raises(ValueError):
        sps.wasserstein_distance([], one)
    assert math.isnan(cbefore.wasserstein_distance(np.array([]), one))
    assert math.isnan(cbefore.wasserstein_distance(one, np.array([])))


def test_empirical_reference_distance_matches_scipy():
    for _ in range(100):
        ref = np.round(RNG.normal(0.3, 0.3, RNG.integers(1, 300)), RNG.integers(1, 4))
        w = np.round(RNG.uniform(-1, 1, RNG.integers(1, 200)), RNG.integers(1, 4))
        r = cbefore.Reference.empirical(ref)
        assert r.kind == "empirical"
        assert r.distance(w) == pytest.approx(sps.wasserstein_distance(w, ref), abs=1e-12)
    for u, v in _adversarial_pairs():
        scale = max(1.0, float(np.max(np.abs(np.r_[u, v]))))
        got = cbefore.Reference.empirical(v).distance(u)
        assert got == pytest.approx(sps.wasserstein_distance(u, v), rel=1e-11, abs=1e-12 * scale)


def test_reference_distance_ignores_non_finite_values():
    ref = np.array([0.1, 0.4, 0.8])
    r = cbefore.Reference.empirical(ref)
    w = np.array([0.2, np.nan, 0.9, np.inf, -np.inf])
    # NaN and +-inf are left out (inf too, although the docstring only names NaN).
    assert r.distance(w) == pytest.approx(sps.wasserstein_distance([0.2, 0.9], ref), abs=1e-15)
    assert math.isnan(r.distance(np.array([np.nan, np.inf])))
    assert math.isnan(r.distance(np.array([], dtype=float)))


def _quad_w1(w: np.ndarray, cdf, lo: float, hi: float, kinks=()) -> float:
    """int |F_w - F_ref| by adaptive quadrature, split at the window's jumps, the reference's
    kinks and the points where |F_w - F_ref| changes sign."""
    w = np.sort(w)
    pts = np.unique(np.r_[lo, w, hi, list(kinks)])
    fw = lambda x: np.searchsorted(w, x, side="right") / w.size  # noqa: E731
    total = 0.0
    for a, b in itertools.pairwise(pts):
        val, _ = integrate.quad(lambda x: abs(fw(x) - cdf(x)), a, b, epsabs=1e-13, limit=200)
        total += val
    return total


@pytest.mark.parametrize(
    "window",
    [
        np.array([0.95]),
        np.array([0.0, 1.0]),
        np.array([0.92, 0.92, 0.97, 0.5, 1.3]),
        np.array([-0.4, 0.1, 0.93, 0.99]),
        RNG.uniform(0.7, 1.1, 40),
    ],
)
def test_uniform_reference_exact_vs_quad(window):
    lo, hi = 0.9, 1.0
    r = cbefore.Reference.uniform(lo, hi)
    cdf = lambda x: min(1.0, max(0.0, (x - lo) / (hi - lo)))  # noqa: E731
    a = min(lo, window.min()) - 1.0
    b = max(hi, window.max()) + 1.0
    crossings = lo + (hi - lo) * np.arange(1, window.size) / window.size
    want = _quad_w1(window, cdf, a, b, kinks=[lo, hi, *crossings])
    assert r.distance(window) == pytest.approx(want, abs=1e-10)
    # the plain chain's closed form is the same integral
    assert Ref.uniform(lo, hi).w1(window) == pytest.approx(want, abs=1e-10)


@pytest.mark.parametrize(
    "window",
    [
        np.array([0.4]),
        np.array([0.1, 0.35, 0.5, 0.52, 0.9, 0.95]),
        np.array([-3.0, 3.0, 3.0]),
        RNG.normal(0.2, 0.5, 60),
    ],
)
@pytest.mark.parametrize(("mu", "sigma"), [(0.4, 0.15), (0.0, 1.0), (0.45, 0.28)])
def test_normal_reference_exact_vs_quad(window, mu, sigma):
    r = cbefore.Reference.normal(mu, sigma)
    cdf = lambda x: sps.norm.cdf(x, mu, sigma)  # noqa: E731
    a = min(mu - 12 * sigma, window.min() - 1)
    b = max(mu + 12 * sigma, window.max() + 1)
    crossings = sps.norm.ppf(np.arange(1, window.size) / window.size, mu, sigma)
    want = _quad_w1(window, cdf, a, b, kinks=crossings)
    assert r.distance(window) == pytest.approx(want, abs=1e-10)
    assert Ref.normal(mu, sigma).w1(window) == pytest.approx(want, abs=1e-9)


def _with_nan(values: np.ndarray, every: int) -> np.ndarray:
    out = values.astype(float)
    out[::every] = np.nan
    return out


@pytest.mark.parametrize(
    ("window", "mu", "sigma"),
    [
        # a detector window holding NaN (fewer finite values than its length: the table-free
        # W1, in CDF form), near the reference, so it crosses the reference's quantiles often
        (_with_nan(RNG.normal(0.45, 0.29, 250), 4), 0.45, 0.286),
        # shifted: long runs of ranks on one side of their bands, few crossings
        (_with_nan(RNG.normal(0.9, 0.05, 180), 3), 0.27, 0.359),
        # far tails of the reference on both sides, and ties
        (np.r_[np.full(9, 0.3), RNG.normal(0.3, 2.0, 40), np.nan, 7.5, -6.0], 0.3, 0.4),
    ],
    ids=["near", "shifted", "tails"],
)
def test_normal_reference_partial_window_vs_quad(window, mu, sigma):
    r = cbefore.Reference.normal(mu, sigma)
    finite = window[np.isfinite(window)]
    cdf = lambda x: sps.norm.cdf(x, mu, sigma)  # noqa: E731
    a = min(mu - 12 * sigma, finite.min() - 1)
    b = max(mu + 12 * sigma, finite.max() + 1)
    crossings = sps.norm.ppf(np.arange(1, finite.size) / finite.size, mu, sigma)
    want = _quad_w1(finite, cdf, a, b, kinks=crossings)
    assert r.distance(window) == pytest.approx(want, abs=1e-10)


def test_reference_means_and_quantiles():
    assert cbefore.Reference.uniform(0.9, 1.0).mean == pytest.approx(0.95, abs=1e-15)
    assert cbefore.Reference.normal(0.4, 0.2).mean == pytest.approx(0.4, abs=1e-15)
    r = cbefore.Reference.normal(0.4, 0.2)
    for u in (0.01, 0.3, 0.5, 0.9):
        assert r.quantile(u) == pytest.approx(sps.norm.ppf(u, 0.4, 0.2), abs=1e-12)
    s = np.array([3.0, 1.0, 2.0, 2.0])
    e = cbefore.Reference.empirical(s)
    assert e.atoms == [1.0, 2.0, 2.0, 3.0]
    assert e.mean == pytest.approx(2.0)
    # left-continuous quantile: Q(u) = x_(ceil(u m))
    assert [e.quantile(u) for u in (0.0, 0.25, 0.26, 0.5, 0.75, 0.76, 1.0)] == [
        1.0,
        1.0,
        2.0,
        2.0,
        2.0,
        3.0,
        3.0,
    ]


@pytest.mark.parametrize("k", [1, 7, 50, 400])
def test_compressed_reference_within_compression_w1(k):
    samples = RNG.normal(0.35, 0.25, 5000)
    full = cbefore.Reference.empirical(samples)
    comp = cbefore.Reference.empirical(samples, max_atoms=k)
    assert len(comp.atoms) == k
    # compression_w1 is the exact W1 between the samples and the atoms
    assert comp.compression_w1 == pytest.approx(
        sps.wasserstein_distance(samples, np.asarray(comp.atoms)), abs=1e-12
    )
    assert full.compression_w1 == 0.0
    for _ in range(30):
        w = RNG.uniform(-1, 1, RNG.integers(1, 300))
        d_full = sps.wasserstein_distance(w, samples)
        assert full.distance(w) == pytest.approx(d_full, abs=1e-12)
        assert abs(comp.distance(w) - d_full) <= comp.compression_w1 + 1e-12
    # not compressed when max_atoms >= number of samples
    assert cbefore.Reference.empirical(samples[:10], max_atoms=10).compression_w1 == 0.0


# ----------------------------------------------------------------------------- detrend / AC1


def pandas_detrend(x: np.ndarray, w: int) -> np.ndarray:
    return x - pd.Series(x).rolling(w).mean().to_numpy()


def pandas_ac1(x: np.ndarray, w: int) -> np.ndarray:
    return pd.Series(x).rolling(w).apply(lambda v: pd.Series(v).autocorr(1), raw=False).to_numpy()


@pytest.mark.parametrize("w", [1, 2, 5, 25, 101])
def test_rolling_detrend_matches_pandas(w):
    x = 20_000 + np.cumsum(RNG.normal(0, 30, 3000)) + RNG.normal(0, 5, 3000)
    got = cbefore.rolling_detrend(x, w)
    want = pandas_detrend(x, w)
    assert np.array_equal(np.isnan(got), np.isnan(want))
    assert np.isnan(got[: w - 1]).all()
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-8)  # |x| ~ 2e4: ~1e-12 relative


def test_rolling_detrend_non_finite_windows():
    x = RNG.normal(size=60)
    x[20] = np.nan
    x[40] = np.inf
    w = 5
    got = cbefore.rolling_detrend(x, w)
    # pandas' rolling mean skips NaN only with min_periods; with the default it is NaN while a
    # NaN is inside the window. inf makes pandas' mean inf/NaN: our rule is NaN.
    for i in range(len(x)):
        win = x[max(0, i - w + 1) : i + 1]
        if i < w - 1 or not np.isfinite(win).all():
            assert math.isnan(got[i]), i
        else:
            assert got[i] == pytest.approx(x[i] - win.mean(), abs=1e-12)


@pytest.mark.parametrize("spike", [1e17, 1e300])
def test_rolling_detrend_recovers_after_huge_spike(spike):
    x = np.array([1.0, 2, 3, spike, 4, 5, 6, 7, 8, 9, 10, 11])
    got = cbefore.rolling_detrend(x, 5)
    want = pandas_detrend(x, 5)  # [.., 2, 2, 2, 2] once the spike has left
    np.testing.assert_allclose(got[8:], want[8:], rtol=1e-12)


@pytest.mark.parametrize("w", [3, 4, 10, 50])
def test_rolling_ac1_matches_pandas(w):
    x = RNG.normal(size=800)
    x = np.convolve(x, [1.0, 0.6, 0.3], mode="same")
    x[300] = np.nan
    x[500] = np.inf
    got = cbefore.rolling_ac1(x, w)
    xp = x.copy()
    xp[~np.isfinite(xp)] = np.nan  # pandas' rolling.apply sees inf as a value; our rule: NaN
    want = pandas_ac1(xp, w)
    assert np.isnan(got[: w - 1]).all()
    assert np.array_equal(np.isnan(got), np.isnan(want)), np.flatnonzero(
        np.isnan(got) != np.isnan(want)
    )
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-9)
    f = got[np.isfinite(got)]
    assert f.min() >= -1 and f.max() <= 1


def test_rolling_ac1_hand_computed():
    # v = [1, 2, 4, 3]: a=[1,2,4], b=[2,4,3], cov = 1, saa = 42/9, sbb = 2
    got = cbefore.rolling_ac1(np.array([1.0, 2.0, 4.0, 3.0]), 4)
    assert np.isnan(got[:3]).all()
    assert got[3] == pytest.approx(1.0 / math.sqrt(84.0 / 9.0), abs=1e-14)


def test_rolling_ac1_constant_signal_is_nan():
    # A stuck signal from the start is NaN everywhere. (pandas is no reference here: for
    # [0.37] * 4 its centred values are rounding noise and autocorr returns a number.)
    for v in (0.1, 0.37, 0.0, -2.5e4):
        assert np.isnan(cbefore.rolling_ac1(np.full(200, v), 5)).all()
        assert np.isnan(cbefore.rolling_ac1(np.full(200, v), 50)).all()


@pytest.mark.parametrize("seed", [1, 3, 5])
def test_rolling_ac1_stuck_after_motion_is_nan(seed):
    rng = np.random.default_rng(seed)
    w = 50
    x = np.r_[rng.normal(size=60), np.zeros(60 + w)]
    got = cbefore.rolling_ac1(x, w)[60 + w - 1 :]  # windows lying entirely in the stuck part
    assert np.isnan(got).all(), got[np.isfinite(got)][:5]


def test_ews_of_stuck_rotor_speeds_is_nan():
    rng = np.random.default_rng(1)
    rpm = 20_000 + rng.normal(0, 50, (300, 4))
    rpm[100:] = rpm[100]  # telemetry freezes at sample 100
    e = cbefore.ews(rpm, layout="betaflight-quadx", detrend_window=25, ac1_window=50)
    tail = e[100 + 25 + 50 :]
    assert np.isnan(tail).all(), tail[np.isfinite(tail)][:5]


@pytest.mark.parametrize(("dw", "aw"), [(25, 50), (10, 50), (8, 25), (1, 3)])
def test_ews_matches_pandas_on_eq2(dw, aw):
    rpm = 20_000 + RNG.normal(0, 40, (700, 4)) + np.cumsum(RNG.normal(0, 3, (700, 4)), 0)
    got = cbefore.ews(rpm, layout="betaflight-quadx", detrend_window=dw, ac1_window=aw)
    assert got.shape == (700, 3)
    u = eq2_betaflight(rpm)
    for k in range(3):
        want = pandas_ac1(pandas_detrend(u[:, k], dw), aw)
        if dw == 1:  # x - mean(x) over one sample is 0: AC1 undefined everywhere
            assert np.isnan(got[:, k]).all()
            continue
        assert np.array_equal(np.isnan(got[:, k]), np.isnan(want))
        np.testing.assert_allclose(got[:, k], want, rtol=0, atol=1e-9)


# ----------------------------------------------------------------------------- layouts


def test_betaflight_eq2_by_hand():
    w = np.array([[1.0, 10.0, 100.0, 1000.0], [20_000.0, 20_100.0, 19_900.0, 20_050.0]])
    got = cbefore.rotor_speed_differences(w, "betaflight-quadx")
    assert got.tolist()[0] == [
        (100 + 1000) - (1 + 10),
        (10 + 1000) - (1 + 100),
        (1 + 1000) - (10 + 100),
    ]
    np.testing.assert_array_equal(got, eq2_betaflight(w))
    rpm = RNG.uniform(1e3, 3e4, (500, 4))
    np.testing.assert_allclose(
        cbefore.rotor_speed_differences(rpm, "betaflight-quadx"), eq2_betaflight(rpm), atol=1e-9
    )


@pytest.mark.parametrize("name", ["px4-quadx", "ardupilot-quadx"])
def test_px4_ardupilot_are_a_permutation(name):
    # Betaflight 1=RR 2=FR 3=RL 4=FL ; PX4/ArduPilot 1=FR 2=RL 3=FL 4=RR
    rpm_bf = RNG.integers(1000, 30_000, (200, 4)).astype(float)  # exact sums in any order
    rr, fr, rl, fl = rpm_bf.T
    rpm_px4 = np.stack([fr, rl, fl, rr], axis=1)
    np.testing.assert_array_equal(
        cbefore.rotor_speed_differences(rpm_px4, name),
        cbefore.rotor_speed_differences(rpm_bf, "betaflight-quadx"),
    )
    # feeding PX4 order into the Betaflight formula gives something else
    assert not np.allclose(
        cbefore.rotor_speed_differences(rpm_px4, "betaflight-quadx"), eq2_betaflight(rpm_bf)
    )


def test_ardupilot_quadplus_layout():
    # ArduCopter SITL's --model quad is ArduPilot's Quad-Plus: 1 right CCW, 2 left CCW,
    # 3 front CW, 4 rear CW (AP_MotorsMatrix, MOTOR_FRAME_TYPE_PLUS)
    assert "ardupilot-quadplus" in cbefore.BUILTIN_LAYOUTS
    rpm = RNG.integers(1000, 30_000, (300, 4)).astype(float)
    right, left, front, rear = rpm.T
    want = np.stack([left - right, front - rear, (front + rear) - (right + left)], axis=1)
    got = cbefore.rotor_speed_differences(rpm, "ardupilot-quadplus")
    np.testing.assert_array_equal(got, want)
    np.testing.assert_array_equal(got, rpm @ layout_matrix(LAYOUTS["ardupilot-quadplus"]))
    # the Quad-X formula on Quad-Plus order is a different signal
    assert not np.allclose(cbefore.rotor_speed_differences(rpm, "ardupilot-quadx"), want)


def test_generic_hexa_layout():
    motors = [
        (0.0, 1.0, "cw"),
        (0.0, -1.0, "ccw"),
        (0.87, -0.5, "cw"),
        (-0.87, 0.5, "ccw"),
        (0.87, 0.5, "ccw"),
        (-0.87, -0.5, "cw"),
    ]
    lay = cbefore.MotorLayout("hexa", motors)
    assert lay.motor_count == 6 and lay.name == "hexa"
    assert lay.motors == [(x, y, s) for x, y, s in motors]
    rpm = RNG.uniform(1e3, 3e4, (100, 6))
    want = rpm @ layout_matrix(motors)
    np.testing.assert_allclose(cbefore.rotor_speed_differences(rpm, lay), want, atol=1e-9)
    # hover: all equal -> zero differences; right motor alone: u_p=-1, u_q=0, u_r=+1
    np.testing.assert_array_equal(cbefore.rotor_speed_differences(np.full((1, 6), 7.0), lay), 0)
    e = np.zeros((1, 6))
    e[0, 0] = 1.0
    assert cbefore.rotor_speed_differences(e, lay).tolist() == [[-1.0, 0.0, 1.0]]
    # the built-in hexa agrees with its documented geometry
    np.testing.assert_allclose(
        cbefore.rotor_speed_differences(rpm, "px4-hexax"),
        cbefore.rotor_speed_differences(rpm, lay),
        atol=1e-9,
    )
    with pytest.raises(cbefore.InputError):
        cbefore.rotor_speed_differences(np.ones((3, 4)), lay)


def test_rotor_speed_differences_non_finite_propagates():
    rpm = np.array([[1.0, np.nan, 3.0, 4.0], [np.inf, 1.0, 1.0, 1.0]])
    got = cbefore.rotor_speed_differences(rpm, "betaflight-quadx")
    assert np.isnan(got[0]).all()
    assert not np.isfinite(got[1]).any()


# ----------------------------------------------------------------------------- properties

finite_or_not = st.floats(allow_nan=True, allow_infinity=True, allow_subnormal=True, width=64)


@settings(max_examples=50, deadline=None)
@given(
    x=hnp.arrays(np.float64, st.integers(0, 120), elements=finite_or_not),
    w=st.integers(3, 20),
)
def test_ac1_bounded_on_any_input(x, w):
    a = cbefore.rolling_ac1(x, w)
    assert a.shape == x.shape
    f = a[~np.isnan(a)]
    assert np.all((f >= -1) & (f <= 1))
    assert np.isnan(a[: w - 1]).all()
    d = cbefore.rolling_detrend(x, min(w, 5))
    assert d.shape == x.shape


@settings(max_examples=50, deadline=None)
@given(
    u=hnp.arrays(np.float64, st.integers(1, 40), elements=st.floats(-1e6, 1e6)),
    v=hnp.arrays(np.float64, st.integers(1, 40), elements=st.floats(-1e6, 1e6)),
)
def test_wasserstein_property_vs_scipy(u, v):
    want = sps.wasserstein_distance(u, v)
    got = cbefore.wasserstein_distance(u, v)
    assert got >= 0
    assert got == pytest.approx(want, rel=1e-9, abs=1e-6)


@settings(max_examples=50, deadline=None)
@given(
    w=hnp.arrays(np.float64, st.integers(1, 30), elements=st.floats(-2, 2)),
    lo=st.floats(-1, 1),
    span=st.floats(0.01, 1),
)
def test_uniform_distance_property(w, lo, span):
    # exact closed form of the plain chain (itself checked against quad above)
    got = cbefore.Reference.uniform(lo, lo + span).distance(w)
    assert got == pytest.approx(Ref.uniform(lo, lo + span).w1(w), abs=1e-12)


def test_empirical_reference_from_strided_samples():
    x = np.arange(20.0)
    assert cbefore.Reference.empirical(x[::2]).atoms == x[::2].tolist()
