"""Profiles: config validation naming the field, JSON round trip, malformed documents, state."""

from __future__ import annotations

import json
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
        (dict(ac1_window=2), "ac1_window"),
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
    d["version"] = 2
    yield "unknown version", json.dumps(d), "version"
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
