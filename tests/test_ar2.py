"""rolling_ar2 (the core's incremental AR(2) fit at lags L, 2L) against statsmodels AutoReg
and numpy lstsq on random and simulated rotor-speed data, plus its states by hand.

Tolerance: coefficients within 1e-9 x (1 + |a1| + |a2|) of the reference; the intercept within
1e-9 x (1 + |a1| + |a2|) x max|window| (it carries the offset). The core solves the normal
equations from running sums of offset-shifted values, the references solve a QR / SVD of the
stacked design matrix; both are well inside this on every window tested.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from statsmodels.tsa.ar_model import AutoReg

import cbefore
from cbefore.errors import ConfigError, InputError
from cbefore.sim import simulate

RTOL = 1e-9
STATUS = {name: code for code, name in enumerate(cbefore.AR2_STATUS_NAMES)}
TRENDS = {"constant": "c", "none": "n"}


def _design(w: np.ndarray, lag: int, trend: str) -> tuple[np.ndarray, np.ndarray]:
    """Stacked regression v[t] = c + a1 v[t-L] + a2 v[t-2L] over one window."""
    n = len(w)
    cols = [w[lag : n - lag], w[: n - 2 * lag]]
    if trend == "constant":
        cols.insert(0, np.ones(n - 2 * lag))
    return np.column_stack(cols), w[2 * lag :]


def _lstsq(w: np.ndarray, lag: int, trend: str) -> tuple[float, float, float]:
    """(c, a1, a2) by numpy lstsq (SVD); with an intercept the columns are centred first, the
    same least-squares solution, so a large offset does not cost the reference its digits."""
    x, y = _design(w, lag, trend)
    if trend == "constant":
        xm, ym = x[:, 1:].mean(axis=0), y.mean()
        (a1, a2), *_ = np.linalg.lstsq(x[:, 1:] - xm, y - ym, rcond=None)
        return float(ym - a1 * xm[0] - a2 * xm[1]), float(a1), float(a2)
    (a1, a2), *_ = np.linalg.lstsq(x, y, rcond=None)
    return 0.0, float(a1), float(a2)


def _autoreg(w: np.ndarray, lag: int, trend: str) -> tuple[float, float, float]:
    p = AutoReg(w, lags=[lag, 2 * lag], trend=TRENDS[trend]).fit().params
    return (float(p[0]), float(p[1]), float(p[2])) if trend == "constant" else (0.0, *map(float, p))


def _check_fit(
    res: cbefore.Ar2Result, i: int, want: tuple[float, float, float], w: np.ndarray, lag: int
) -> None:
    c, a1, a2 = want
    scale = 1.0 + abs(a1) + abs(a2)
    assert res.a1[i] == pytest.approx(a1, rel=0, abs=RTOL * scale), i
    assert res.a2[i] == pytest.approx(a2, rel=0, abs=RTOL * scale), i
    c_tol = RTOL * scale * max(1.0, float(np.max(np.abs(w))))
    assert res.intercept[i] == pytest.approx(c, rel=0, abs=c_tol), i
    # Roots of z^2 - a1 z - a2 (numpy): modulus of the complex pair, or 0 when real.
    roots = np.roots([1.0, -a1, -a2])
    if a1 * a1 + 4 * a2 < -1e-6 * scale:
        assert res.modulus[i] == pytest.approx(abs(roots[0]), abs=1e-7), i
        theta = abs(np.angle(roots[0]))
        assert res.frequency[i] == pytest.approx(theta / (2 * math.pi * lag), abs=1e-7), i
        # Damping ratio of the continuous mode: s tau = log(root) = ln r + i theta.
        s_tau = np.log(roots[0])
        zeta = -s_tau.real / abs(s_tau)
        if res.status[i] == STATUS["oscillatory"]:
            assert res.damping[i] == pytest.approx(min(max(1 - zeta, 0.0), 1.0), abs=1e-6), i
    elif a1 * a1 + 4 * a2 > 1e-6 * scale:
        assert res.modulus[i] == 0.0 and math.isnan(res.frequency[i]), i
        assert res.damping[i] == res.indicator[i], i
    assert res.rms[i] == pytest.approx(np.std(w), rel=1e-9), i


def _cases() -> list[tuple[str, np.ndarray]]:
    rng = np.random.default_rng(20260612)
    white = rng.normal(size=3000)
    # An AR(2) mode at 8 Hz (500 Hz sampling) with damping, plus noise, around 20 000.
    x = np.zeros(3000)
    e = rng.normal(size=3000)
    for t in range(2, 3000):
        x[t] = 1.94 * x[t - 1] - 0.96 * x[t - 2] + e[t]
    return [("white", white), ("mode", x), ("mode+20000", 20_000.0 + x)]


@pytest.mark.parametrize("trend", ["constant", "none"])
@pytest.mark.parametrize(("name", "data"), _cases(), ids=lambda c: c if isinstance(c, str) else "")
@pytest.mark.parametrize(("window", "lag"), [(625, 5), (60, 1), (200, 7)])
def test_matches_statsmodels_autoreg(name, data, trend, window, lag):
    res = cbefore.rolling_ar2(data, window=window, lag=lag, trend=trend)
    assert len(res) == len(data)
    picks = np.random.default_rng(window + lag).choice(np.arange(window - 1, len(data)), 25)
    for i in sorted(picks):
        w = data[i + 1 - window : i + 1]
        want = _autoreg(w, lag, trend)
        _check_fit(res, i, want, w, lag)
        # numpy lstsq agrees with AutoReg (the two references with each other).
        got_np = _lstsq(w, lag, trend)
        scale = 1.0 + abs(want[1]) + abs(want[2])
        assert np.allclose(got_np[1:], want[1:], rtol=0, atol=1e-8 * scale)


@pytest.fixture(scope="module")
def flights() -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Simulated CineGo rotor speeds: (rotor speeds (N, 4), roll difference u_p)."""
    out = {}
    for scenario in ("nominal", "yaw-loc"):
        f = simulate(scenario, "cinego", seed=11)
        diffs = cbefore.rotor_speed_differences(f.rpm, "betaflight-quadx")
        out[scenario] = (f.rpm, diffs[:, 0])
    return out


@pytest.mark.parametrize("scenario", ["nominal", "yaw-loc"])
@pytest.mark.parametrize("trend", ["constant", "none"])
def test_matches_lstsq_on_simulated_rotor_speeds(flights, scenario, trend):
    rpm, u_p = flights[scenario]
    levels = np.mean(np.abs(rpm), axis=1)
    window, lag = 625, 5
    series = {
        "detrended u_p": cbefore.rolling_detrend(u_p, 25),
        "raw motor 1 (~16 000 rpm offset)": rpm[:, 0],
    }
    for label, v in series.items():
        res = cbefore.rolling_ar2(v, levels, window=window, lag=lag, trend=trend)
        first = int(np.argmax(np.isfinite(v))) + window - 1
        assert np.all(res.status[:first] != STATUS["oscillatory"]), label
        checked = 0
        for i in range(first, len(v), 97):
            w = v[i + 1 - window : i + 1]
            if res.status[i] == STATUS["flat"]:
                continue
            _check_fit(res, i, _lstsq(w, lag, trend), w, lag)
            checked += 1
        assert checked > 20, label


def test_damped_sinusoid_modulus_and_frequency_at_two_rates():
    # x(t) = exp(-t / tau) cos(2 pi 8 t): the same signal sampled at 500 and 250 Hz with the
    # window and lag fixed in seconds (1.2 s, 12 ms... rounded to whole samples) gives the
    # modulus exp(-lag_s / tau) per lag and 8 Hz at both rates.
    tau, f_hz = 0.8, 8.0
    for rate, lag in [(500.0, 6), (250.0, 3)]:
        t = np.arange(int(3 * rate)) / rate
        x = np.exp(-t / tau) * np.cos(2 * math.pi * f_hz * t)
        window = int(1.2 * rate)
        for trend in TRENDS:
            res = cbefore.rolling_ar2(x, window=window, lag=lag, trend=trend)
            i = len(x) - 1
            assert res.status[i] == STATUS["oscillatory"]
            assert res.modulus[i] == pytest.approx(math.exp(-lag / rate / tau), abs=1e-9)
            assert res.frequency[i] * rate == pytest.approx(f_hz, abs=1e-6)
            assert res.indicator[i] == res.modulus[i]
            # 1 - zeta, zeta = 1 / (tau w_n) with w_n = sqrt((1/tau)^2 + (2 pi f)^2).
            wn = math.hypot(1.0 / tau, 2 * math.pi * f_hz)
            assert res.damping[i] == pytest.approx(1.0 - 1.0 / (tau * wn), abs=1e-9)


def test_states_by_hand():
    rng = np.random.default_rng(4)
    v = rng.normal(size=400)
    v[150] = np.nan
    v[300:] = 2.5  # stuck telemetry
    levels = np.full(400, 1000.0)
    window, lag = 50, 2
    res = cbefore.rolling_ar2(v, levels, window=window, lag=lag, min_rms_fraction=1e-4)
    st = res.status
    assert np.all(st[: window - 1] == STATUS["warming_up"])
    assert np.all(np.isnan(res.indicator[: window - 1]))
    # The NaN is in the windows ending at 150..199.
    assert np.all(st[150:200] == STATUS["not_finite"])
    assert np.all(np.isnan(res.indicator[150:200]) & np.isnan(res.rms[150:200]))
    assert st[149] != STATUS["not_finite"] and st[200] != STATUS["not_finite"]
    # Stuck from 300: flat once one column (N - 2L = 46 rows) is all 2.5, i.e. from 345 on.
    assert np.all(st[345:] == STATUS["flat"]) and np.all(st[300:345] != STATUS["flat"])
    assert np.all(res.indicator[345:] == 0.0) and res.rms[-1] == 0.0
    # Elsewhere a fit: E is the clamped modulus of a complex pair, 0 for real roots.
    live = (st == STATUS["real_roots"]) | (st == STATUS["oscillatory"])
    assert live.sum() == 400 - (window - 1) - 50 - (400 - 345)
    e_rule = np.where(st == STATUS["oscillatory"], np.clip(res.modulus, 0, 1), 0.0)
    assert np.array_equal(res.indicator[live], e_rule[live])


def test_low_amplitude_floor_uses_the_level_mean():
    rng = np.random.default_rng(9)
    v = rng.normal(scale=2.0, size=2000)
    levels = np.where(np.arange(2000) < 1000, 16_000.0, 1_000.0)
    res = cbefore.rolling_ar2(v, levels, window=300, lag=3, min_rms_fraction=5e-4)
    floor = 5e-4 * np.array(
        [np.mean(levels[i - 299 : i + 1]) if i >= 299 else np.nan for i in range(2000)]
    )
    defined = res.status >= STATUS["low_amplitude"]
    low = res.rms < floor
    assert np.array_equal(res.status[defined] == STATUS["low_amplitude"], low[defined])
    assert low[defined].any() and (~low[defined]).any()
    assert np.all(res.indicator[res.status == STATUS["low_amplitude"]] == 0.0)
    # The fit itself is still reported for a low-amplitude window.
    assert np.all(np.isfinite(res.a1[res.status == STATUS["low_amplitude"]]))


def test_to_dict_and_status_names():
    res = cbefore.rolling_ar2(np.sin(np.arange(100) * 0.4), window=30, lag=1)
    d = res.to_dict()
    assert list(d) == [
        "a1",
        "a2",
        "intercept",
        "modulus",
        "frequency",
        "rms",
        "status",
        "indicator",
        "damping",
    ]
    assert d["status"].dtype == np.uint8 and d["a1"].dtype == np.float64
    assert cbefore.AR2_STATUS_NAMES == [
        "warming_up",
        "not_finite",
        "flat",
        "low_amplitude",
        "real_roots",
        "oscillatory",
    ]
    # Deterministic: the same input twice gives the same bits.
    again = cbefore.rolling_ar2(np.sin(np.arange(100) * 0.4), window=30, lag=1).to_dict()
    for k, col in d.items():
        assert col.tobytes() == again[k].tobytes(), k


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"window": 8, "lag": 2}, "ar2.window"),  # needs 2L + 5 = 9 with an intercept
        ({"window": 7, "lag": 2, "trend": "none"}, "ar2.window"),
        ({"window": 50, "lag": 0}, "ar2.lag"),
        ({"window": 50, "lag": 2, "trend": "linear"}, "trend"),
        ({"window": 50, "lag": 2, "min_rms_fraction": math.nan}, "min_rms_fraction"),
        ({"window": 50, "lag": 2, "min_rms_fraction": 1e-3}, "levels"),
    ],
)
def test_config_errors(kwargs, match):
    with pytest.raises(ConfigError, match=match):
        cbefore.rolling_ar2(np.zeros(100), **kwargs)


def test_input_errors():
    with pytest.raises(InputError, match="levels"):
        cbefore.rolling_ar2(np.zeros(100), np.zeros(99), window=50, lag=2)
    with pytest.raises(InputError, match="1-D"):
        cbefore.rolling_ar2(np.zeros((100, 2)), window=50, lag=2)
    # A window of exactly 2L + 5 is the smallest accepted; a NaN level is fine when unused.
    res = cbefore.rolling_ar2(np.arange(20.0) ** 2, np.full(20, np.nan), window=9, lag=2)
    assert len(res) == 20
