"""Profiles: config validation naming the field, JSON round trip, malformed documents, state."""

from __future__ import annotations

import json
import math
import pickle
import struct

import numpy as np
import pytest

import cbefore

NOM = cbefore.Reference.normal(0.3, 0.2)


def preset(**kw):
    args = dict(layout="betaflight-quadx", nominal=NOM)
    args.update(kw)
    return cbefore.Profile.from_preset("cinego", **args)


@pytest.mark.parametrize(
    ("kw", "field"),
    [
        (dict(threshold=1.5), "threshold"),
        (dict(threshold=-0.1), "threshold"),
        (dict(threshold=float("nan")), "threshold"),
        (dict(detector_windows=[500, 150, 750]), "detector_windows"),
        (dict(detector_windows=[5, 5]), "detector_windows"),
        (dict(detector_windows=[0, 4]), "detector_windows"),
        (dict(detector_windows=[4]), "detector_windows"),
        (dict(ac1_window=2), r"signals\[0\]\.indicator\.window"),
        (dict(indicator="ar2", ac1_window=30), "ac1_window"),
        (dict(ar2_lag_s=0.01), "ar2"),
        (dict(indicator="ar3"), "ar3"),
        (dict(indicator="ar2", ar2_window_s=0.01), "ar2.window"),
        (dict(indicator="ar2", ar2_lag_s=-1.0), "ar2.lag_s"),
        (dict(indicator="ar2", ar2_trend="linear"), "linear"),
        (dict(indicator="ar2", ar2_min_rms_fraction=2.0), "min_rms_fraction"),
        (dict(forecast_horizons_s=[0.5, 0.2]), "forecast_horizons_s"),
        (dict(forecast_horizons_s=[0.5, 0.2, 0.1]), "forecast_horizons_s"),
        (dict(signals=["u_p", "u_z"]), "u_t"),
        (dict(detrend_window=0), "detrend_window"),
        (dict(min_valid_fraction=0.0), "min_valid_fraction"),
        (dict(min_valid_fraction=1.5), "min_valid_fraction"),
        (dict(idle_speed=-1.0), "idle_speed"),
        (dict(idle_speed=float("inf")), "idle_speed"),
        (dict(settle_time_s=61.0), "settle_time_s"),
        (dict(rate_hz=0.5), "sample_rate_hz"),
        (dict(layout="quad"), "quad"),
    ],
)
def test_invalid_config_names_the_field(kw, field):
    with pytest.raises(cbefore.ConfigError, match=field):
        preset(**kw)


def test_invalid_references():
    with pytest.raises(cbefore.ConfigError, match="unknown preset"):
        cbefore.Profile.from_preset("xx", layout="betaflight-quadx", nominal=NOM)
    with pytest.raises(cbefore.ConfigError, match="u_x"):
        preset(nominal={"u_x": NOM})
    with pytest.raises(cbefore.ConfigError, match="u_q"):
        preset(nominal={"u_p": NOM})
    with pytest.raises(cbefore.ConfigError):
        preset(nominal=np.array([np.nan]))
    for bad in (lambda: cbefore.Reference.uniform(1, 1), lambda: cbefore.Reference.normal(0, 0)):
        with pytest.raises(cbefore.ConfigError):
            bad()
    with pytest.raises(cbefore.ConfigError):
        cbefore.Reference.empirical(np.array([]))


def test_preset_values_match_table3():
    for name, (ma, ac, win, lam) in {
        "cinego": (25, 50, [150, 500, 750], 0.88),
        "datacan75": (10, 50, [200, 500, 750], 0.89),
        "damselfly": (8, 25, [150, 500, 750], 0.88),
    }.items():
        p = cbefore.Profile.from_preset(name, layout="px4-quadx", nominal=NOM)
        assert p.detector_windows == win and p.threshold == lam
        assert p.ews_specs == [(s, ma, ac) for s in ("u_p", "u_q", "u_r")]
        assert p.sample_rate_hz == 500.0
    p = preset(rate_hz=200.0)
    assert p.detector_windows == [60, 200, 300] and p.ews_specs[0] == ("u_p", 10, 20)


def test_json_round_trip_bit_exact():
    rng = np.random.default_rng(0)
    p = preset(
        nominal={"u_p": rng.normal(0.3, 0.2, 5000), "u_q": NOM, "u_r": rng.uniform(-1, 1, 7)},
        loc=cbefore.Reference.normal(0.95, 0.0123456789),
        threshold=0.1 + 0.2,  # 0.30000000000000004
        max_atoms=333,
        name='vehicle \u00e9 "7"',
        provenance="line1\nline2",
    )
    text = p.to_json()
    q = cbefore.Profile.from_json(text)
    assert q == p
    assert q.to_json() == text
    assert q.threshold == 0.1 + 0.2
    for (l1, n1), (l2, n2) in zip(p.references, q.references, strict=True):
        assert l1.kind == l2.kind and n1.kind == n2.kind
        if n1.atoms is not None:
            a, b = np.asarray(n1.atoms), np.asarray(n2.atoms)
            assert np.array_equal(a.view(np.uint64), b.view(np.uint64))
            assert struct.pack("<d", n1.compression_w1) == struct.pack("<d", n2.compression_w1)
    assert pickle.loads(pickle.dumps(p)) == p
    assert q != preset()
    # the floats in the document parse back to the same doubles with Python's json
    doc = json.loads(text)
    atoms = doc["references"][0]["nominal"]["atoms"]
    assert np.array_equal(np.asarray(atoms), np.asarray(p.references[0][1].atoms))


def _doc():
    return json.loads(preset().to_json())


def _mutations():
    d = _doc()
    d["version"] = 3
    yield "unknown version", json.dumps(d), "version"
    d = _doc()
    d["config"]["signals"][1]["indicator"]["lag"] = 5
    yield "unknown indicator field", json.dumps(d), "lag"
    d = _doc()
    d["config"]["signals"][1]["indicator"]["kind"] = "ar3"
    yield "unknown indicator kind", json.dumps(d), "ar3"
    d = _doc()
    d["config"]["signals"][1]["ac1_window"] = 50
    yield "version-1 field in version 2", json.dumps(d), "ac1_window"
    d = _doc()
    del d["version"]
    yield "missing version", json.dumps(d), "version"
    d = _doc()
    d["format"] = "something-else"
    yield "wrong format", json.dumps(d), "format"
    d = _doc()
    d["extra"] = 1
    yield "unknown top field", json.dumps(d), "extra"
    d = _doc()
    d["config"]["gate"]["wobble"] = 1
    yield "unknown nested field", json.dumps(d), "wobble"
    d = _doc()
    d["config"]["threshold"] = 2.0
    yield "invalid config", json.dumps(d), "threshold"
    d = _doc()
    d["references"] = d["references"][:2]
    yield "missing reference", json.dumps(d), "reference"
    d = _doc()
    d["references"][0]["signal"] = "u_q/ma25/ac50"
    yield "mislabelled reference", json.dumps(d), "u_q"
    d = _doc()
    d["references"][0]["nominal"] = {"kind": "normal", "mu": 0.3, "sigma": -1.0}
    yield "bad reference", json.dumps(d), "sigma"
    d = _doc()
    d["layout"]["motors"] = d["layout"]["motors"][:1]
    yield "bad layout", json.dumps(d), "motors"
    yield "malformed", preset().to_json()[:-3], ""
    yield "empty", "", ""
    yield "array", "[]", ""
    yield "not json", "cbefore", ""
    yield "oversize", " " * (32 * 1024 * 1024 + 1), "bytes"


@pytest.mark.parametrize(("what", "text", "word"), list(_mutations()), ids=lambda v: str(v)[:20])
def test_bad_profile_documents(what, text, word):
    try:
        cbefore.Profile.from_json(text)
    except cbefore.ProfileError as e:
        assert word in str(e), (what, str(e))
        return
    except cbefore.ConfigError as e:
        # validation errors of the contents map to ConfigError (a CbeforeError too)
        assert word in str(e), (what, str(e))
        return
    pytest.fail(f"{what}: accepted")


def test_corrupt_state_raises_state_error():
    p = preset(detector_windows=[4, 8], detrend_window=2, ac1_window=3, settle_time_s=0.0)
    m = cbefore.Monitor(p)
    m.run(20_000 + np.random.default_rng(0).normal(0, 30, (40, 4)))
    good = m.state_bytes()
    _ctor, (pjson, state) = m.__reduce__()
    assert state == good
    for bad in (b"", b"garbage", good[: len(good) // 2]):
        with pytest.raises(cbefore.StateError):
            cbefore.Monitor.from_state(pjson, bad)
    # a state of a monitor with other windows does not fit
    other = cbefore.Monitor(preset(detector_windows=[4, 9], detrend_window=2, ac1_window=3))
    with pytest.raises(cbefore.StateError):
        other.restore_state(good)
    # a pickle whose state was tampered with
    blob = pickle.dumps(m)
    i = blob.find(good)
    assert i > 0
    tampered = blob[:i] + bytes(len(good)) + blob[i + len(good) :]
    with pytest.raises(cbefore.StateError):
        pickle.loads(tampered)
    # random byte flips: a StateError or a usable monitor, never another exception
    rng = np.random.default_rng(1)
    for _ in range(300):
        b = bytearray(good)
        for j in rng.integers(0, len(b), 2):
            b[j] = int(rng.integers(0, 256))
        m2 = cbefore.Monitor(p)
        try:
            m2.restore_state(bytes(b))
        except cbefore.StateError:
            continue
        res = m2.run(20_000 + rng.normal(0, 30, (20, 4)))
        v = res.posterior[~np.isnan(res.posterior)]
        assert ((v >= 0) & (v <= 1)).all()
    # the failed restores left the monitor unchanged
    m3 = cbefore.Monitor(p)
    m3.restore_state(good)
    with pytest.raises(cbefore.StateError):
        m3.restore_state(b"garbage")
    assert m3.state_bytes() == good


def test_profile_accessors():
    p = preset(idle_speed=1500.0, settle_time_s=0.5, use_armed_flag=False)
    assert p.gate == (1500.0, 0.5, False)
    assert p.layout.name == "betaflight-quadx" and p.layout.motor_count == 4
    assert p.signals == ["u_p/ma25/ac50", "u_q/ma25/ac50", "u_r/ma25/ac50"]
    assert all(loc.kind == "uniform" for loc, _ in p.references)  # paper's assumed LOC
    assert cbefore.Monitor(p).profile == p


def test_state_with_trailing_bytes_is_rejected():
    p = preset(detector_windows=[4, 8], detrend_window=2, ac1_window=3, settle_time_s=0.0)
    m = cbefore.Monitor(p)
    with pytest.raises(cbefore.StateError):
        m.restore_state(m.state_bytes() + b"\x00\x00\x00")


# ----------------------------------------------------------------------------- version 2


#: A version-1 profile document as the project wrote it before indicators (hand-written: AC1
#: windows as ``ac1_window`` per signal).
V1_DOC = {
    "format": "cbefore-profile",
    "version": 1,
    "name": "old",
    "provenance": "hand-written version 1",
    "config": {
        "sample_rate_hz": 500.0,
        "signals": [
            {"signal": "u_p", "detrend_window": 25, "ac1_window": 50},
            {"signal": "u_q", "detrend_window": 10, "ac1_window": 40},
        ],
        "detector_windows": [150, 500, 750],
        "threshold": 0.88,
        "min_valid_fraction": 0.5,
        "gate": {"idle_speed": 0.0, "settle_time_s": 1.0, "use_armed_flag": True},
    },
    "layout": {
        "name": "betaflight-quadx",
        "motors": [
            {"x": -1.0, "y": 1.0, "spin": "cw"},
            {"x": 1.0, "y": 1.0, "spin": "ccw"},
            {"x": -1.0, "y": -1.0, "spin": "ccw"},
            {"x": 1.0, "y": -1.0, "spin": "cw"},
        ],
    },
    "references": [
        {
            "signal": "u_p/ma25/ac50",
            "loc": {"kind": "uniform", "lo": 0.9, "hi": 1.0},
            "nominal": {"kind": "normal", "mu": 0.3, "sigma": 0.2},
        },
        {
            "signal": "u_q/ma10/ac40",
            "loc": {"kind": "uniform", "lo": 0.9, "hi": 1.0},
            "nominal": {"kind": "normal", "mu": 0.1 + 0.2, "sigma": 0.2},
        },
    ],
}


def test_version_1_reads_as_ac1_and_writes_version_2():
    p = cbefore.Profile.from_json(json.dumps(V1_DOC))
    assert p.signals == ["u_p/ma25/ac50", "u_q/ma10/ac40"]
    assert p.indicators == [{"kind": "ac1", "window": 50}, {"kind": "ac1", "window": 40}]
    assert p.ews_specs == [("u_p", 25, 50), ("u_q", 10, 40)]
    assert p.references[1][1].mean == 0.1 + 0.2  # floats survive the upgrade exactly
    doc = json.loads(p.to_json())
    assert doc["version"] == cbefore.PROFILE_VERSION == 2
    assert doc["config"]["signals"][1] == {
        "signal": "u_q",
        "detrend_window": 10,
        "indicator": {"kind": "ac1", "window": 40},
    }
    assert "forecast_horizons_s" not in doc["config"]
    assert cbefore.Profile.from_json(p.to_json()) == p
    # Same monitor output as the equivalent version-2 profile built from the preset.
    rpm = 20_000 + np.random.default_rng(3).normal(0, 30, (1200, 4))
    same = cbefore.Profile.from_preset(
        "cinego", layout="betaflight-quadx", nominal=NOM, signals=["u_p"]
    )
    a = cbefore.Monitor(p).run(rpm)
    b = cbefore.Monitor(same).run(rpm)
    assert np.array_equal(a.ews[:, 0], b.ews[:, 0], equal_nan=True)
    # Unknown fields are still rejected in version 1, and version-2 fields too.
    for path, key in (
        (("config", "signals", 0), "extra"),
        (("config",), "forecast_horizons_s"),
        (("config", "signals", 0), "indicator"),
        ((), "surprise"),
    ):
        d = json.loads(json.dumps(V1_DOC))
        node = d
        for k in path:
            node = node[k]
        node[key] = {"kind": "ac1", "window": 5} if key == "indicator" else [0.1, 0.0, 0.0]
        with pytest.raises(cbefore.ProfileError, match=key):
            cbefore.Profile.from_json(json.dumps(d))
    d = json.loads(json.dumps(V1_DOC))
    del d["config"]["signals"][0]["ac1_window"]
    with pytest.raises(cbefore.ProfileError, match="ac1_window"):
        cbefore.Profile.from_json(json.dumps(d))


def test_presets_stay_the_papers():
    for name in cbefore.PRESETS:
        p = cbefore.Profile.from_preset(name, layout="px4-quadx", nominal=NOM)
        assert [i["kind"] for i in p.indicators] == ["ac1"] * 3
        assert [s for s, _, _ in p.ews_specs] == ["u_p", "u_q", "u_r"]
        d = p.detector_windows
        assert p.forecast_horizons_s == [(d[-1] - w) / 500.0 for w in d]
        for loc, _ in p.references:
            assert (loc.kind, loc.quantile(0.0), loc.quantile(1.0)) == ("uniform", 0.9, 1.0)


def test_ar2_indicator_profile():
    p = preset(rate_hz=200.0, indicator="ar2", signals=["u_p", "u_t"], ar2_trend="none")
    # 1.25 s and 10 ms at 200 Hz
    assert (
        p.indicators
        == [
            {
                "kind": "ar2_modulus",
                "window": 250,
                "lag": 2,
                "trend": "none",
                "min_rms_fraction": 0.0,
            }
        ]
        * 2
    )
    assert p.signals == ["u_p/ma10/ar250l2n", "u_t/ma10/ar250l2n"]
    assert p.ews_specs == [("u_p", 10, 250), ("u_t", 10, 250)]
    # Assumed LOC: U[exp(-2 pi zeta f tau), 1], zeta 0.1, f 10 Hz, tau 10 ms.
    lo = math.exp(-2 * math.pi * cbefore.AR2_LOC_DAMPING_RATIO * cbefore.AR2_LOC_MODE_HZ * 0.01)
    assert lo == pytest.approx(0.93911, abs=1e-5)
    for loc, _ in p.references:
        assert loc.kind == "uniform"
        assert loc.quantile(0.0) == pytest.approx(lo, rel=1e-15) and loc.quantile(1.0) == 1.0
    q = preset(indicator="ar2", ar2_window_s=1.0, ar2_lag_s=0.012, ar2_min_rms_fraction=0.001)
    assert q.indicators[0] == {
        "kind": "ar2_modulus", "window": 500, "lag": 6, "trend": "constant",
        "min_rms_fraction": 0.001,
    }  # fmt: skip
    assert q.signals[0] == "u_p/ma25/ar500l6f0.001"
    assert cbefore.Profile.from_json(q.to_json()) == q
    # warm-up covers the AR(2) window
    assert q.warmup_samples >= 25 + 500 - 2


def test_forecast_horizons():
    p = preset(forecast_horizons_s=[0.6, 0.25, 0.0])
    assert p.forecast_horizons_s == [0.6, 0.25, 0.0]
    assert json.loads(p.to_json())["config"]["forecast_horizons_s"] == [0.6, 0.25, 0.0]
    assert preset(rate_hz=200.0).forecast_horizons_s == [1.2, 0.5, 0.0]


def test_separation_measures_nominal_mass_in_the_loc_range():
    # nominal N(0.97, 0.02) against U[0.9, 1]: P(X >= 0.925) = Phi(2.25), scipy's value
    from scipy.stats import norm

    p = preset(nominal=cbefore.Reference.normal(0.97, 0.02), signals=["u_q"])
    ((label, q, frac, med),) = p.separation()
    assert (label, q, med) == ("u_q/ma25/ac50", pytest.approx(0.925), pytest.approx(0.97))
    assert frac == pytest.approx(norm.sf(0.925, 0.97, 0.02), abs=1e-6)
    assert frac > cbefore.MAX_NOMINAL_IN_LOC
    with pytest.raises(cbefore.ReferencesOverlapError, match="u_q/ma25/ac50") as e:
        p.check_separation()
    assert isinstance(e.value, cbefore.ConfigError)
    assert e.value.signal == "u_q/ma25/ac50" and e.value.nominal_in_loc == frac
    assert e.value.limit == cbefore.MAX_NOMINAL_IN_LOC
    ok = preset(signals=["u_q"])  # N(0.3, 0.2): P(X >= 0.925) = 0.0009
    assert ok.check_separation()[0][2] == pytest.approx(norm.sf(0.925, 0.3, 0.2), abs=1e-6)
