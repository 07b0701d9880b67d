"""Parameter sweep: ranking objective and splits on hand-made rows, and a tiny real sweep on
local processes and on a real Dask LocalCluster (loopback only), which must agree."""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import pytest

from cbefore.cli import main
from cbefore.errors import ConfigError
from cbefore.evaluation.dataset import FlightSpec, find_flights
from cbefore.evaluation.sweep import (
    Grid,
    Objective,
    SweepRow,
    make_tasks,
    rank,
    split_specs,
    sweep,
)


def _row(name: str, tp: float, fp: float, early: float, lead: float | None) -> SweepRow:
    return SweepRow(
        signals=name, detrend=1, ac1=1, windows="", threshold=0.5, tp_rate=tp,
        sysid_fp_rate=fp, early_fp_rate=early, lead_median_s=lead,
    )  # fmt: skip


def test_rank_objective() -> None:
    rows = [
        _row("infeasible-best-tp", 1.0, 0.5, 0.0, 1.0),
        _row("ok-low-tp", 0.6, 0.0, 0.0, 2.0),
        _row("ok-high-tp-short", 0.9, 0.2, 0.0, 0.3),
        _row("ok-high-tp-long", 0.9, 0.1, 0.0, 0.8),
        _row("early", 1.0, 0.0, 0.2, 1.0),
    ]
    got = rank(rows, Objective(max_sysid_fp_rate=0.25, max_early_fp_rate=0.05))
    assert [r.signals for r in got] == [
        "ok-high-tp-long", "ok-high-tp-short", "ok-low-tp", "early", "infeasible-best-tp",
    ]  # fmt: skip
    assert [r.rank for r in got] == [1, 2, 3, 4, 5]
    assert [r.feasible for r in got] == [True, True, True, False, False]


def test_split_is_per_scenario_and_disjoint() -> None:
    specs = [FlightSpec(f"d/x_loc_{i:04d}.csv", seed=i, scenario="yaw-loc") for i in range(5)]
    specs += [FlightSpec(f"d/x_nominal_{i:04d}.csv", seed=i, scenario="nominal") for i in range(4)]
    cal, ev = split_specs(list(reversed(specs)), 0.5)
    assert [s.name for s in cal] == [
        "x_nominal_0000.csv", "x_nominal_0001.csv",
        "x_loc_0000.csv", "x_loc_0001.csv", "x_loc_0002.csv",
    ]  # fmt: skip
    assert {s.name for s in ev} == {
        "x_nominal_0002.csv",
        "x_nominal_0003.csv",
        "x_loc_0003.csv",
        "x_loc_0004.csv",
    }
    with pytest.raises(ConfigError):
        split_specs(specs, 1.0)


@pytest.fixture(scope="module")
def tiny(tmp_path_factory: pytest.TempPathFactory) -> Path:
    d = tmp_path_factory.mktemp("sweepdata")
    code = main(
        [
            "dataset",
            "-o",
            str(d),
            "--platform",
            "cinego",
            "--loc",
            "2",
            "--nominal",
            "2",
            "--seed-start",
            "500",
            "--format",
            "csv",
            "--no-progress",
        ]
    )
    assert code == 0
    return d


GRID = Grid(signals=(("u_p", "u_q"),), detrend=(10, 25), thresholds=(0.85, 0.95))


def test_sweep_processes_and_dask_agree(tiny: Path) -> None:
    specs = find_flights(tiny)
    cal, ev = split_specs(specs, 0.5)
    assert len(cal) == 2 and len(ev) == 2
    tasks = make_tasks(
        GRID, preset="cinego", layout="betaflight-quadx", calibration=cal, evaluation=ev
    )
    assert len(tasks) == 2
    local = sweep(tasks, jobs=1)
    assert len(local) == GRID.size == 4
    assert {(r.detrend, r.threshold) for r in local} == {(10, 0.85), (10, 0.95), (25, 0.85),
                                                        (25, 0.95)}  # fmt: skip
    assert all(r.n_loc == 1 and r.n_nominal == 1 for r in local)
    # lambda 0.95 can only remove warnings relative to 0.85 (same references)
    for dw in (10, 25):
        lo = next(r for r in local if r.detrend == dw and r.threshold == 0.85)
        hi = next(r for r in local if r.detrend == dw and r.threshold == 0.95)
        assert hi.tp + hi.early_fp <= lo.tp + lo.early_fp and hi.sysid_fp <= lo.sysid_fp

    from distributed import LocalCluster

    with warnings.catch_warnings():
        # distributed may warn about ports / resources when it starts; only here
        warnings.simplefilter("ignore", DeprecationWarning)
        warnings.simplefilter("ignore", ResourceWarning)
        warnings.simplefilter("ignore", UserWarning)
        cluster = LocalCluster(
            n_workers=2, processes=True, host="127.0.0.1", dashboard_address=None,
            threads_per_worker=1,
        )  # fmt: skip
        try:
            remote = sweep(tasks, scheduler=cluster.scheduler_address, jobs=2)
        finally:
            cluster.close()
    key = lambda r: (r.detrend, r.threshold)  # noqa: E731
    assert [r.as_dict() for r in sorted(remote, key=key)] == [
        r.as_dict() for r in sorted(local, key=key)
    ]


def test_sweep_cli(tiny: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "s.csv"
    best = tmp_path / "best.json"
    code = main(
        [
            "sweep",
            str(tiny),
            "--preset",
            "cinego",
            "--layout",
            "betaflight-quadx",
            "--signals",
            "u_p,u_q",
            "--lambda",
            "0.85,0.9",
            "--csv",
            str(out),
            "--json",
            "--write-best",
            str(best),
            "--no-progress",
        ]
    )
    assert code == 0
    doc = json.loads(capsys.readouterr().out)
    assert [r["rank"] for r in doc["rows"]] == [1, 2]
    assert len(out.read_text(encoding="utf-8").splitlines()) == 3
    from cbefore.profiles import load_profile

    p = load_profile(best)
    assert p.threshold == doc["rows"][0]["threshold"]
    assert "cinego_nominal_0500.csv" in p.provenance  # names its calibration flights
    # bad grids are usage errors with a message, not tracebacks
    assert main(["sweep", str(tiny), "--preset", "cinego", "--layout", "betaflight-quadx",
                 "--windows", "500:150"]) == 3  # fmt: skip
    assert main(["sweep", str(tiny), "--preset", "cinego", "--layout", "betaflight-quadx",
                 "--scheduler", "udp://x"]) == 3  # fmt: skip
    assert "Traceback" not in capsys.readouterr().err


def test_sweep_varies_the_indicator(tiny: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """``--indicator`` adds the indicator to the grid; AC1 windows apply to AC1 only."""
    grid = Grid(indicators=("ac1", "ar2:1.0:0.01"), ac1=(25, 50))
    assert grid.size == 3  # ac1 x {25, 50}, ar2 once
    specs = find_flights(tiny)
    cal, ev = split_specs(specs, 0.5)
    tasks = make_tasks(grid, preset="cinego", layout="betaflight-quadx", calibration=cal,
                       evaluation=ev)  # fmt: skip
    assert [(t.indicator, t.ac1) for t in tasks] == [
        ("ac1", 25),
        ("ac1", 50),
        ("ar2:1.0:0.01", None),
    ]
    code = main(["sweep", str(tiny), "--preset", "cinego", "--layout", "betaflight-quadx",
                 "--signals", "u_p,u_q", "--lambda", "0.9", "--indicator", "ac1",
                 "--indicator", "ar2:1.0:0.01", "--indicator", "ar2d:1.0:0.01", "--json",
                 "--no-progress"])  # fmt: skip
    assert code == 0
    rows = json.loads(capsys.readouterr().out)["rows"]
    assert sorted((r["indicator"], r["ac1"]) for r in rows) == [
        ("ac1", 50),
        ("ar2:1.0:0.01", 500),
        ("ar2d:1.0:0.01", 500),
    ]
    for bad in ("ar9", "ar2:x", "ar2:1:0.01:3", "ar2d:x"):
        assert main(["sweep", str(tiny), "--preset", "cinego", "--layout", "betaflight-quadx",
                     "--indicator", bad]) == 3  # fmt: skip
    assert "Traceback" not in capsys.readouterr().err
