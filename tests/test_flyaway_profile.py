"""benches/flyaway_profile.py composes a mixed-indicator profile from calibrated components'
JSON. Checked here against the components themselves: each stacked signal's E_k in the composed
profile is, bit for bit, the E_k of the component profile it came from (the core's monitor run
on its own), its references are the component's, and eq. 7 stacks the four posteriors as a mean."""

from __future__ import annotations

import importlib.util
import json
import sys
from pathlib import Path
from types import ModuleType

import numpy as np
import pytest

from cbefore.calibration import ews_trace
from cbefore.cli import main
from cbefore.evaluation.dataset import LoadedFlight, find_flights, load_flight_file
from cbefore.stream import run_stream

BENCH = Path(__file__).resolve().parents[1] / "benches" / "flyaway_profile.py"


@pytest.fixture(scope="module")
def bench() -> ModuleType:
    spec = importlib.util.spec_from_file_location("cbefore_flyaway_profile_bench", BENCH)
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod  # dataclasses look their module up
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="module")
def flights(tmp_path_factory: pytest.TempPathFactory) -> list[LoadedFlight]:
    d = tmp_path_factory.mktemp("flyprof")
    args = ["dataset", "-o", str(d), "--platform", "cinego", "--loc", "0", "--nominal", "1",
            "--flyaway", "1", "--seed-start", "700", "--format", "csv", "--no-progress"]  # fmt: skip
    assert main(args) == 0
    return [fl for spec in find_flights(d) for fl in load_flight_file(spec)]


def test_composed_profile_is_its_components(bench: ModuleType, flights: list[LoadedFlight]) -> None:
    cands = {c.key: c for c in bench.candidates()}
    cand = cands["mix_l1w125m25_d50_l0.45"]
    cal = [fl for fl in flights if fl.category == "nominal"]
    parts = [bench.component_profile(c, "cinego", cal) for c in cand.components]
    mixed = bench.compose(parts, cand, "cinego")
    assert mixed.signals == parts[0].signals + parts[1].signals
    assert [i["lag"] for i in mixed.indicators] == [5, 5, 1, 1]
    assert mixed.detector_windows == [50, 150, 250] and mixed.threshold == 0.45
    refs = json.loads(mixed.to_json())["references"]
    assert (
        refs
        == json.loads(parts[0].to_json())["references"]
        + json.loads(parts[1].to_json())["references"]
    )
    fly = next(fl for fl in flights if fl.category == "flyaway")
    e_mixed = ews_trace(fly.log, mixed).ews
    e_parts = np.hstack([ews_trace(fly.log, p).ews for p in parts])
    np.testing.assert_array_equal(e_mixed, e_parts)
    # eq. 7: a window's probability is the mean of the four posteriors
    res = run_stream(fly.log, mixed)
    post = np.asarray(res.posterior)
    wp = np.asarray(res.window_probability)
    ok = np.isfinite(wp[:, -1])
    assert ok.any()
    np.testing.assert_allclose(wp[ok, -1], post.reshape(len(wp), 4, -1)[ok, :, -1].mean(axis=1))


def test_lag_one_component_keeps_one_sample_at_200_hz(
    bench: ModuleType, flights: list[LoadedFlight]
) -> None:
    cal = [fl for fl in flights if fl.category == "nominal"]
    prof = bench.component_profile(bench.L1["l1w125m25"], "cinego", cal, rate_hz=200.0)
    assert [i["lag"] for i in prof.indicators] == [1, 1]
    assert [i["window"] for i in prof.indicators] == [250, 250]  # 1.25 s
    assert [d for _, d, _ in prof.ews_specs] == [10, 10]  # MA 25 at 500 Hz = 50 ms
