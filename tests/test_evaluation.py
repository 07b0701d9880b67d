"""Evaluation harness: Table 4 metrics against hand-computed tables, baselines on crafted
inputs, data-set loading, and ``cbefore evaluate`` end to end on crafted logs whose outcomes
are known by construction."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest

import cbefore
from cbefore.cli import main
from cbefore.errors import ConfigError
from cbefore.evaluation import (
    Warnings,
    ac1_prior,
    attitude_at,
    attitude_warnings,
    cascade_warnings,
    classify,
    find_flights,
    load_flight_file,
    summarise,
)
from cbefore.evaluation.baselines import onsets, persistent_onsets
from cbefore.evaluation.report import table_markdown, table_text
from cbefore.profiles import builtin_profile, save_profile

# attitude: roll = 5 deg per second, pitch 0 -> max(|roll|, |pitch|) at t = 5 t
T_ATT = np.arange(0.0, 12.0, 0.01)
ATT = (T_ATT, 5.0 * T_ATT, np.zeros_like(T_ATT))


def _loc(name: str, t: list[float], dt: list[float] | None = None, **kw: Any) -> Any:
    kw.setdefault("manoeuvre_start_s", 5.0)
    return classify(
        flight=name,
        method="m",
        category="loc",
        warnings=Warnings.of(t, dt),
        loc_time_s=10.0,
        attitude=ATT,
        **kw,
    )


def _table() -> list[Any]:
    return [
        _loc("A", [7.0, 9.0], [2.5, 0.5]),  # TP: predicted 9.5, error -0.5, lead 3, att 35
        _loc("B", [8.0], [0.0]),  # TP, instant: error -2, lead 2, att 40
        _loc("C", []),  # FN
        _loc("D", [4.0, 8.0], [1.0, 1.0]),  # early FP
        _loc("E", [10.5], [0.2]),  # FN: only after LOC
        _loc("F", [10.0], [0.0]),  # FN: at the label is not before it
        classify(flight="G", method="m", category="nominal", warnings=Warnings.of([])),
        classify(flight="H", method="m", category="nominal", warnings=Warnings.of([3.0])),
        classify(
            flight="I",
            method="m",
            category="flyaway",
            warnings=Warnings.of([6.0]),
            flyaway_time_s=9.0,
            manoeuvre_start_s=5.0,
        ),
        classify(
            flight="J",
            method="m",
            category="flyaway",
            warnings=Warnings.of([9.5]),
            flyaway_time_s=9.0,
            manoeuvre_start_s=5.0,
        ),
        classify(
            flight="K",
            method="m",
            category="flyaway",
            warnings=Warnings.of([2.0]),
            flyaway_time_s=9.0,
            manoeuvre_start_s=5.0,
        ),
        classify(flight="X", method="other", category="nominal", warnings=Warnings.of([1.0])),
    ]


def test_outcomes_per_flight() -> None:
    got = {o.flight: o.outcome for o in _table()}
    assert got == {
        "A": "TP", "B": "TP", "C": "FN", "D": "early_FP", "E": "FN", "F": "FN",
        "G": "TN", "H": "SysID_FP", "I": "flyaway_detected", "J": "flyaway_missed",
        "K": "flyaway_early", "X": "SysID_FP",
    }  # fmt: skip
    a = _table()[0]
    assert a.first_warning_s == 7.0 and a.first_dt_loc_s == 2.5
    assert a.predicted_loc_s == 9.5 and a.forecast_error_s == -0.5 and a.lead_time_s == 3.0
    assert a.attitude_at_warning_deg == pytest.approx(35.0)
    assert a.n_warnings == 2 and not a.instant
    assert _table()[1].instant


def test_summary_matches_hand_computed_table() -> None:
    s = summarise(_table(), "m")
    assert (s.n_loc, s.tp, s.fn, s.early_fp) == (6, 2, 3, 1)
    assert (s.n_nominal, s.tn, s.sysid_fp) == (2, 1, 1)
    assert (s.n_flyaway, s.flyaway_detected, s.flyaway_early) == (3, 1, 1)
    assert s.instant == 1
    assert s.error_mean_s == pytest.approx(-1.25)
    assert s.error_std_s == pytest.approx(math.sqrt(((0.75) ** 2 + (0.75) ** 2) / 1))
    assert s.lead_median_s == pytest.approx(2.5) and s.lead_min_s == pytest.approx(2.0)
    assert s.attitude_median_deg == pytest.approx(37.5)
    assert s.attitude_p75_deg == pytest.approx(38.75)
    other = summarise(_table(), "other")
    assert (other.n_nominal, other.sysid_fp, other.n_loc) == (1, 1, 0)
    assert other.error_mean_s is None
    text = table_text([s, other])
    assert "2/6" in text and "1/2" in text and "-1.250 (1.061)" in text and "2.50 / 2.00" in text
    md = table_markdown([s])
    assert md.splitlines()[2].startswith("| m | 2/6 | 3 | 1/2 | 1 | 1 | 1 | -1.250 (1.061)")


def test_manoeuvre_start_rule() -> None:
    # no manoeuvre label: every pre-LOC warning is a TP (no early FP possible)
    o = _loc("D", [4.0], [1.0], manoeuvre_start_s=None)
    assert o.outcome == "TP" and o.manoeuvre_start_source == "none"
    # default lead 3 s: manoeuvre start = 7 s, the warning at 4 s is early
    o = _loc("D", [4.0], [1.0], manoeuvre_start_s=None, default_lead_s=3.0)
    assert o.outcome == "early_FP" and o.manoeuvre_start_s == 7.0
    assert o.manoeuvre_start_source == "default-lead"
    # a label wins over the default lead
    o = _loc("D", [6.0], [1.0], manoeuvre_start_s=5.0, default_lead_s=3.0)
    assert o.outcome == "TP"


def test_classify_rejects_missing_labels() -> None:
    with pytest.raises(ValueError, match="loc_time_s"):
        classify(flight="a", method="m", category="loc", warnings=Warnings.of([]))
    with pytest.raises(ValueError, match="category"):
        classify(flight="a", method="m", category="crash", warnings=Warnings.of([]))


def test_attitude_at() -> None:
    assert attitude_at(ATT, 3.0) == pytest.approx(15.0)
    assert math.isnan(attitude_at(ATT, -1.0))
    assert math.isnan(attitude_at(None, 1.0))


def test_onsets_and_persistence() -> None:
    c = np.array([1, 1, 0, 0, 1, 0, 1, 1, 1], dtype=bool)
    assert onsets(c).tolist() == [0, 4, 6]
    t = np.round(np.arange(0.0, 1.0, 0.01), 10)
    cond = ((t >= 0.2) & (t < 0.36)) | ((t >= 0.5) & (t < 0.56)) | (t >= 0.85)
    # held 0.1 s: first episode at 0.30; second too short; third (to the end) at 0.95
    assert persistent_onsets(t, cond, 0.1).tolist() == pytest.approx([0.30, 0.95])


def test_attitude_baseline() -> None:
    t = np.arange(0.0, 3.0, 0.01)
    roll = np.where((t >= 1.0) & (t < 1.05), 70.0, 0.0)  # 0.05 s spike: not held
    pitch = np.where(t >= 2.0, -80.0, 0.0)  # held from 2.0 s
    w = attitude_warnings((t, roll, pitch), limit_deg=60.0, trigger_s=0.1)
    assert w is not None
    assert w.t_onset.tolist() == pytest.approx([2.1])
    assert w.dt_onset.tolist() == [0.0]
    assert attitude_warnings(None) is None


def test_ac1_prior_stacks_the_cores_prior_of_one_window() -> None:
    nan = math.nan
    # (N=3, K=2, d=2): the mean over the signals; NaN where one has no prior (row 0, window 0)
    prior = np.array(
        [
            [[0.2, 0.4], [nan, 0.6]],
            [[0.8, 0.9], [0.6, 0.7]],
            [[0.0, 1.0], [0.0, 0.5]],
        ]
    )
    res = SimpleNamespace(prior=prior)
    assert ac1_prior(res).tolist() == pytest.approx([0.5, 0.8, 0.75])
    small = ac1_prior(res, 0)
    assert math.isnan(small[0]) and small[1:].tolist() == pytest.approx([0.7, 0.0])


def test_ac1_prior_is_the_median_of_non_negative_ews_over_the_window() -> None:
    """The core's prior against numpy: the median of the non-negative E_k of the last D rows
    (0 when none), where the detector has an output."""
    prof = builtin_profile("cinego", layout="betaflight-quadx", settle_time_s=0.0)
    rng = np.random.default_rng(3)
    rpm = 12_000 + np.cumsum(rng.normal(0, 30, (3000, 4)), axis=0)
    res = cbefore.Monitor(prof).run(rpm)
    d = prof.detector_windows[-1]
    e = np.asarray(res.ews)
    prior = ac1_prior(res)
    defined = np.flatnonzero(np.isfinite(prior))
    assert defined.size > 1000
    for i in defined[::97]:
        meds = []
        for k in range(e.shape[1]):
            w = e[i - d + 1 : i + 1, k]
            w = w[np.isfinite(w) & (w >= 0)]
            meds.append(float(np.median(w)) if w.size else 0.0)
        assert prior[i] == pytest.approx(np.mean(meds), abs=1e-12)


def test_cascade_warnings_rising_edges_of_issued_forecasts() -> None:
    nan = math.nan
    res = SimpleNamespace(
        t=np.arange(8) * 0.5,
        dt_loc_s=np.array([nan, 0.6, 0.4, nan, nan, 0.0, 0.0, nan]),
    )
    w = cascade_warnings(res)  # type: ignore[arg-type]
    assert w.t_onset.tolist() == [0.5, 2.5]
    assert w.dt_onset.tolist() == [0.6, 0.0]


# ----------------------------------------------------------------------------- data sets


def _write_csv(path: Path, t: np.ndarray, rpm: np.ndarray, roll: np.ndarray) -> None:
    with path.open("w", encoding="utf-8") as fh:
        fh.write("t_s,rpm_0,rpm_1,rpm_2,rpm_3,roll_deg,pitch_deg,armed\n")
        for i in range(t.size):
            r = rpm[i]
            fh.write(f"{t[i]:.4f},{r[0]:.3f},{r[1]:.3f},{r[2]:.3f},{r[3]:.3f},{roll[i]:.2f},0,1\n")


def _sidecar(path: Path, **labels: Any) -> None:
    Path(str(path) + ".labels.json").write_text(json.dumps({"labels": labels}), encoding="utf-8")


def _flight(seed: int, phi_after: float | None, t_switch: float, dur: float) -> np.ndarray:
    """Rotor speeds: 8000 RPM + white noise; AR(1) with coefficient ``phi_after`` on every
    motor after ``t_switch`` (critical slowing down by construction)."""
    rng = np.random.default_rng(seed)
    n = int(dur * 500)
    t = np.arange(n) / 500.0
    noise = rng.normal(0.0, 20.0, (n, 4))
    if phi_after is not None:
        x = np.zeros(4)
        for i in range(n):
            if t[i] >= t_switch:
                x = phi_after * x + noise[i]
                noise[i] = x
    return 8000.0 + noise


@pytest.fixture(scope="module")
def crafted(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """Three flights with outcomes known by construction, and a profile calibrated on white
    noise (assumed LOC U[0.9, 1])."""
    d = tmp_path_factory.mktemp("crafted")
    n_t = lambda dur: np.arange(int(dur * 500)) / 500.0  # noqa: E731
    # LOC flight: manoeuvre at 4 s, AC1 -> 1 from 5 s, attitude crosses 60 deg at 8.5 s
    t = n_t(10.0)
    roll = np.where(t >= 8.5, 95.0, 10.0)
    _write_csv(d / "x_loc_0001.csv", t, _flight(1, 0.995, 5.0, 10.0), roll)
    _sidecar(d / "x_loc_0001.csv", scenario="yaw-loc", loc_time_s=9.0, manoeuvre_start_s=4.0)
    # nominal flight: white noise all along, tilt 20 deg -> TN for every method
    t = n_t(10.0)
    _write_csv(d / "x_nominal_0001.csv", t, _flight(2, None, 0.0, 10.0), np.full(t.size, 20.0))
    _sidecar(d / "x_nominal_0001.csv", scenario="nominal", loc_time_s=None)
    # nominal flight with a 70 deg bank for 0.5 s at 6 s: attitude baseline SysID FP
    roll = np.where((t >= 6.0) & (t < 6.5), 70.0, 5.0)
    _write_csv(d / "x_nominal_0002.csv", t, _flight(3, None, 0.0, 10.0), roll)
    _sidecar(d / "x_nominal_0002.csv", scenario="nominal", loc_time_s=None)
    # a profile: nominal reference from a white-noise flight (ews of it), assumed LOC
    from cbefore.calibration import calibrate
    from cbefore.sources import read_log

    _write_csv(d.parent / "cal_nominal.csv", t, _flight(9, None, 0.0, 10.0), np.zeros(t.size))
    cal = calibrate(
        read_log(d.parent / "cal_nominal.csv"),
        preset="cinego",
        layout="betaflight-quadx",
        signals=["u_p", "u_q"],
        name="crafted",
    )
    prof = d.parent / "crafted.json"
    save_profile(cal.profile, prof)
    return {"dir": d, "profile": prof}


def test_find_flights_folder_and_manifest(crafted: dict[str, Path], tmp_path: Path) -> None:
    specs = find_flights(crafted["dir"])
    assert [s.name for s in specs] == ["x_loc_0001.csv", "x_nominal_0001.csv", "x_nominal_0002.csv"]
    fl = load_flight_file(specs[0])
    assert len(fl) == 1 and fl[0].category == "loc" and fl[0].labels.loc_time_s == 9.0
    # a manifest's labels override the sidecar
    man = tmp_path / "manifest.json"
    man.write_text(
        json.dumps(
            {
                "flights": [
                    {
                        "file": str(crafted["dir"] / "x_nominal_0001.csv"),
                        "labels": {"scenario": "flyaway", "flyaway_time_s": 5.0},
                    }
                ]
            }
        ),
        encoding="utf-8",
    )
    # an absolute path outside the manifest's folder is refused unless under --data-root
    with pytest.raises(ConfigError, match="outside"):
        find_flights(man)
    (spec,) = find_flights(man, data_root=crafted["dir"])
    (f,) = load_flight_file(spec)
    assert f.category == "flyaway" and f.labels.source == "manifest"


def test_manifest_files_stay_inside_the_folder_given(
    crafted: dict[str, Path], tmp_path: Path
) -> None:
    d = tmp_path
    inside = d / "sub"
    inside.mkdir()
    for name in ("x_nominal_0001.csv", "x_nominal_0002.csv"):
        (d / name).write_bytes((crafted["dir"] / name).read_bytes())
    (inside / "ok.csv").write_bytes((d / "x_nominal_0001.csv").read_bytes())
    (inside / "escape.csv").symlink_to(d / "x_nominal_0002.csv")

    def manifest(*files: str) -> Path:
        m = inside / "manifest.json"
        m.write_text(json.dumps({"flights": [{"file": f} for f in files]}), encoding="utf-8")
        return m

    (spec,) = find_flights(manifest("ok.csv"))
    assert spec.path == str((inside / "ok.csv").resolve())
    for bad in (
        "../x_nominal_0001.csv",
        str(d / "x_nominal_0001.csv"),
        "escape.csv",
        "/etc/passwd",
    ):
        with pytest.raises(ConfigError, match="outside"):
            find_flights(manifest(bad))
    # the user widens the root explicitly
    (spec,) = find_flights(manifest("x_nominal_0001.csv"), data_root=d)
    assert Path(spec.path) == (d / "x_nominal_0001.csv").resolve()
    with pytest.raises(ConfigError, match="not a folder"):
        find_flights(manifest("ok.csv"), data_root=d / "nope")


@pytest.mark.parametrize(
    "doc, match",
    [
        ("not json", "cannot read manifest"),
        ('{"flights": 3}', "no `flights` list"),
        ('{"flights": [{"nofile": 1}]}', "needs a `file`"),
        ('{"flights": [{"file": "a.csv", "labels": {"loc_time_s": "x"}}]}', "must be a number"),
    ],
)
def test_bad_manifest(tmp_path: Path, doc: str, match: str) -> None:
    p = tmp_path / "manifest.json"
    p.write_text(doc, encoding="utf-8")
    with pytest.raises(ConfigError, match=match):
        find_flights(p)


def test_missing_dataset(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="does not exist"):
        find_flights(tmp_path / "nope")
    with pytest.raises(ConfigError, match="no flight logs"):
        find_flights(tmp_path)


def test_evaluate_cli_end_to_end(
    crafted: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "pf.csv"
    md = tmp_path / "t.md"
    code = main(
        [
            "evaluate",
            str(crafted["dir"]),
            "--profile",
            f"crafted={crafted['profile']}",
            "--baselines",
            "--per-flight",
            str(out),
            "--markdown",
            str(md),
            "--json",
            "--no-progress",
        ]
    )
    assert code == 0
    doc = json.loads(capsys.readouterr().out)
    rows = {m["method"]: m for m in doc["methods"]}
    assert list(rows) == [
        "C-BeFore [crafted]",
        "single window D=750 [crafted]",
        "AC1 prior D=750 [crafted]",
        "attitude > 60 deg for 0.1 s",
    ]
    # by construction: the LOC flight's AC1 goes to 1 from 5 s (after the 4 s manoeuvre)
    cb = rows["C-BeFore [crafted]"]
    assert (cb["n_loc"], cb["tp"], cb["fn"], cb["early_fp"]) == (1, 1, 0, 0)
    assert (cb["n_nominal"], cb["tn"], cb["sysid_fp"]) == (2, 2, 0)
    # attitude baseline: > 60 deg from 8.5 s, held 0.1 s -> 8.6 s; lead 0.4 s; the 70 deg
    # bank of nominal 2 is a SysID FP
    att = rows["attitude > 60 deg for 0.1 s"]
    assert (att["tp"], att["fn"], att["tn"], att["sysid_fp"], att["instant"]) == (1, 0, 1, 1, 1)
    assert att["lead_median_s"] == pytest.approx(0.4, abs=0.003)
    assert att["attitude_median_deg"] == pytest.approx(95.0)
    with out.open(encoding="utf-8") as fh:
        per = list(csv.DictReader(fh))
    assert len(per) == 3 * 4
    loc_cb = next(
        r for r in per if r["flight"] == "x_loc_0001.csv" and r["method"].startswith("C-")
    )
    first = float(loc_cb["first_warning_s"])
    assert 5.0 < first < 9.0
    assert float(loc_cb["lead_time_s"]) == pytest.approx(9.0 - first)
    err = float(loc_cb["first_warning_s"]) + float(loc_cb["first_dt_loc_s"]) - 9.0
    assert float(loc_cb["forecast_error_s"]) == pytest.approx(err)
    assert md.read_text(encoding="utf-8").startswith("| method | TP |")


def test_evaluate_text_output_and_provenance_warning(
    crafted: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # a profile whose provenance names an evaluation flight -> warning on stderr
    doc = json.loads(crafted["profile"].read_text(encoding="utf-8"))
    doc["provenance"] += "; calibration flights: x_nominal_0001.csv"
    bad = tmp_path / "leaky.json"
    bad.write_text(json.dumps(doc), encoding="utf-8")
    code = main(["evaluate", str(crafted["dir"]), "--profile", str(bad), "--no-progress"])
    cap = capsys.readouterr()
    assert code == 0
    assert "x_nominal_0001.csv" in cap.err and "warning" in cap.err
    assert "TP" in cap.out and "SysID FP" in cap.out and "loc      yaw-loc" in cap.out


def test_evaluate_parallel_equals_serial(crafted: dict[str, Path]) -> None:
    from cbefore.evaluation import EvalConfig, evaluate
    from cbefore.profiles import load_profile

    cfg = EvalConfig(profiles=(("p", load_profile(crafted["profile"])),), baselines=True)
    a = evaluate(crafted["dir"], cfg, jobs=1)
    b = evaluate(crafted["dir"], cfg, jobs=2)
    assert [o.row() for o in a.outcomes] == [o.row() for o in b.outcomes]


def test_evaluate_bad_input_exit_codes(
    crafted: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["evaluate", str(tmp_path / "missing"), "--profile", str(crafted["profile"])]) == 3
    (tmp_path / "p.json").write_text("{", encoding="utf-8")
    assert main(["evaluate", str(crafted["dir"]), "--profile", str(tmp_path / "p.json")]) == 3
    err = capsys.readouterr().err
    assert "Traceback" not in err and "cbefore: error" in err


def test_unreadable_and_wrong_layout_flights_are_skipped(
    crafted: dict[str, Path], tmp_path: Path
) -> None:
    from cbefore.evaluation import EvalConfig, evaluate

    d = tmp_path / "mixed"
    d.mkdir()
    (d / "broken.csv").write_text("t_s,rpm_0\nx,1\n", encoding="utf-8")
    hexa = builtin_profile("cinego", layout="betaflight-quadx")
    (d / "six.csv").write_text(
        "t_s,rpm_0,rpm_1,rpm_2,rpm_3,rpm_4,rpm_5\n"
        + "".join(f"{i / 500:.4f},1,2,3,4,5,6\n" for i in range(50)),
        encoding="utf-8",
    )
    ev = evaluate(d, EvalConfig(profiles=(("b", hexa),)))
    assert any("broken.csv" in n for n in ev.notes)
    assert any("six.csv" in n for n in ev.notes)
    s = ev.summaries()[0]
    assert s.skipped == 1 and s.n_loc == s.n_nominal == 0
