"""Short soak (20 min of flight at 200 Hz, < 60 s): flat memory and no drift.

The full run is ``python benches/soak.py`` (2 h at 500 Hz); see docs/reliability.md.
"""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path
from types import ModuleType

import pytest

import cbefore

BENCH = Path(__file__).resolve().parents[1] / "benches" / "soak.py"


def load_soak() -> ModuleType:
    spec = importlib.util.spec_from_file_location("cbefore_soak_bench", BENCH)
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod  # dataclasses need the module registered
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="module")
def soak() -> ModuleType:
    if not Path("/proc/self/status").is_file():
        pytest.skip("needs /proc/self/status (Linux) for RSS")
    return load_soak()


def test_twenty_minutes_flat_memory_no_drift(soak: ModuleType) -> None:
    r = soak.run_soak(hours=1 / 3, rate_hz=200.0, pool=2, flight_s=20.0, push_minutes=1.0)
    assert r.flight_s_simulated >= 20 * 60
    # Flat memory: the core's buffers are fixed; allow allocator noise, not a leak
    # (a leak of one float per row would be ~2 MB here, one result row ~50 MB).
    assert r.rss_growth_after_warmup_kb < 3 * 1024, r.rss_samples
    assert r.rss_max_kb - r.rss_warm_kb < 8 * 1024, r.rss_samples
    # No drift: after hours of history, the same flight after a gap gives bit-identical outputs.
    assert r.drift_identical, r.drift_first_difference
    assert r.drift_compared > 1000 and r.drift_warning_samples > 0
    # Nothing queued or dropped: on-grid input passes one to one, flights end in gaps.
    s = r.stats
    assert s["emitted"] == s["accepted"] and s["too_slow"] == 0 and s["out_of_order"] == 0
    assert s["gaps"] >= 20 * 60 / 30
    assert r.states["forecast"] + r.states["loc"] == r.warnings_issued > 0


def test_drift_check_is_sensitive(soak: ModuleType) -> None:
    """Negative control: without the dummy gap row the fresh gate activates one sample
    earlier, and the comparison must see it (so a pass above means something)."""
    (t, rpm), (t2, rpm2) = soak.make_pool(2, 5.0, 200.0)
    p = soak.make_profile(200.0)
    long = cbefore.StreamMonitor(p)
    long.push_many(t2, rpm2)
    a = long.push_many(t + t2[-1] + 1.0, rpm)
    b = cbefore.StreamMonitor(p).push_many(t + t2[-1] + 1.0, rpm)
    assert soak.first_difference(a, b, skip=1) is not None
    fresh = cbefore.StreamMonitor(p)
    fresh.push(float(t2[-1] - 1.0), rpm[0], None)
    c = fresh.push_many(t + t2[-1] + 1.0, rpm)
    assert soak.first_difference(a, c, skip=1) is None
