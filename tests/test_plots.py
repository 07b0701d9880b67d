"""The evaluation figures: each is rendered and its content checked (axes, lines, data)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from matplotlib.collections import PathCollection

from cbefore import Monitor, Profile, Reference
from cbefore.cli import main
from cbefore.plots import (
    close,
    plot_detector_forecast,
    plot_ews_construction,
    plot_performance,
    plot_reference_distributions,
    reference_values,
)
from cbefore.profiles import builtin_profile, save_profile


def _lines(ax: object) -> list[object]:
    return list(ax.get_lines())  # type: ignore[attr-defined]


def test_ews_construction(tmp_path: Path) -> None:
    t = np.arange(0.0, 4.0, 0.002)
    raw = 100.0 * np.sin(t)
    det = raw - 1.0
    ac1 = np.clip(t / 4.0, -1, 1)
    png = tmp_path / "ews.png"
    fig = plot_ews_construction(
        raw_t=t, raw=raw, t=t, detrended=det, ac1=ac1, signal="u_q", detrend_window=25,
        ac1_window=50, loc_time_s=3.0, manoeuvre_start_s=1.0, path=png,
    )  # fmt: skip
    axes = fig.axes
    assert len(axes) == 3
    data = [ax.get_lines()[0].get_ydata() for ax in axes]
    assert np.array_equal(data[0], raw) and np.array_equal(data[1], det)
    assert np.array_equal(data[2], ac1)
    assert axes[2].get_ylim() == pytest.approx((-1.05, 1.05))
    # LOC shaded from 3 s in every panel (a polygon patch), manoeuvre line at 1 s
    for ax in axes:
        spans = [p for p in ax.patches if p.get_label() == "LOC"]
        assert len(spans) == 1
        span = spans[0]
        x0, x1 = span.get_x(), span.get_x() + span.get_width()  # type: ignore[attr-defined]
        assert x0 == pytest.approx(3.0) and x1 == pytest.approx(t[-1])
        assert any(np.allclose(ln.get_xdata(), [1.0, 1.0]) for ln in ax.get_lines()[1:])
    assert "MA 25" in axes[1].get_ylabel() and "50" in axes[2].get_ylabel()
    assert png.stat().st_size > 5000
    close(fig)


def _ar_rpm(n: int, phi_from: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    e = rng.normal(0.0, 20.0, (n, 4))
    x = np.zeros(4)
    for i in range(phi_from, n):
        x = 0.995 * x + e[i]
        e[i] = x
    return 8000.0 + e


def test_detector_forecast(tmp_path: Path) -> None:
    prof = Profile.from_preset(
        "cinego",
        layout="betaflight-quadx",
        nominal=Reference.normal(0.1, 0.15),
        signals=["u_p", "u_q"],
    )
    rpm = _ar_rpm(4000, 2500)
    res = Monitor(prof).run(rpm, np.ones(4000, dtype=bool))
    t = np.asarray(res.t)
    fig = plot_detector_forecast(res, prof, loc_time_s=7.5, manoeuvre_start_s=4.0,
                                 path=tmp_path / "d.png")  # fmt: skip
    axes = fig.axes
    assert len(axes) == len(prof.detector_windows) + 1 == 4
    wp = np.asarray(res.window_probability)
    for w, ax in enumerate(axes[:3]):
        prob = ax.get_lines()[0]
        assert np.array_equal(prob.get_ydata(), wp[:, w], equal_nan=True)
        assert ax.get_lines()[1].get_ydata()[0] == pytest.approx(prof.threshold)
    last = axes[-1]
    labels = [ln.get_label() for ln in last.get_lines()]
    assert "forecast dt_LOC" in labels and "actual time to LOC" in labels
    actual = next(ln for ln in last.get_lines() if ln.get_label() == "actual time to LOC")
    assert actual.get_ydata()[0] == pytest.approx(7.5 - t[0])
    assert np.min(actual.get_ydata()) >= 0.0
    dt = np.asarray(res.dt_loc_s)
    assert np.isfinite(dt).any(), "AR(1) at 0.995 must trigger the monitor"
    fc = next(ln for ln in last.get_lines() if ln.get_label() == "forecast dt_LOC")
    assert np.nanmax(fc.get_ydata()) <= (750 - 150) / 500 + 1e-9
    close(fig)


def test_performance(tmp_path: Path) -> None:
    pts = {
        "A": (np.array([0.5, 1.0, 0.2]), np.array([0.4, 0.6, 0.0])),
        "B": (np.array([0.3]), np.array([0.3])),
    }
    fig = plot_performance(pts, path=tmp_path / "p.png")
    ax_a, ax_b = fig.axes
    sc_a = [c for c in ax_a.collections if isinstance(c, PathCollection)]
    sc_b = [c for c in ax_b.collections if isinstance(c, PathCollection)]
    assert len(sc_a) == len(sc_b) == 2
    assert np.allclose(sc_a[0].get_offsets(), [[0.5, 0.4], [1.0, 0.6], [0.2, 0.0]])
    assert np.allclose(sc_b[0].get_offsets(), [[0.5, -0.1], [1.0, -0.4], [0.2, -0.2]])
    diag = ax_a.get_lines()[0]
    assert diag.get_xdata()[1] == pytest.approx(1.05)
    assert "n=3" in ax_a.get_legend().get_texts()[0].get_text()
    close(fig)


def test_reference_distributions(tmp_path: Path) -> None:
    assumed = builtin_profile("cinego", layout="betaflight-quadx")
    data = Profile.from_preset(
        "cinego",
        layout="betaflight-quadx",
        nominal=np.linspace(-0.2, 0.6, 400),
        loc=np.linspace(0.8, 1.0, 100),
    )
    fig = plot_reference_distributions([("assumed", assumed), ("data", data)], bins=40,
                                       path=tmp_path / "r.png")  # fmt: skip
    assert len(fig.axes) == 3  # u_p, u_q, u_r
    ax = fig.axes[0]
    lines = {ln.get_label(): ln for ln in ax.get_lines()}
    assert len(lines) == 4
    loc_u = lines["LOC uniform [assumed]"]
    x, y = np.asarray(loc_u.get_xdata()), np.asarray(loc_u.get_ydata())
    assert np.all(y[x < 0.9] == 0) and y[x > 0.9].min() > 0  # U[0.9, 1.0]
    assert y.sum() * (2.0 / 40) == pytest.approx(1.0)  # a density over the bins
    nom_d = lines["nominal empirical [data]"]
    xd, yd = np.asarray(nom_d.get_xdata()), np.asarray(nom_d.get_ydata())
    assert np.all(yd[(xd < -0.25) | (xd > 0.65)] == 0) and yd[(xd > 0) & (xd < 0.5)].min() > 0
    close(fig)
    assert reference_values(Reference.uniform(0.9, 1.0)).min() >= 0.9


def test_plot_cli(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # a flight CSV with a sidecar and a profile; every subcommand writes its PNG
    rpm = _ar_rpm(3000, 1800, seed=3)
    t = np.arange(3000) / 500.0
    log = tmp_path / "f.csv"
    with log.open("w", encoding="utf-8") as fh:
        fh.write("t_s,rpm_0,rpm_1,rpm_2,rpm_3\n")
        for i in range(3000):
            fh.write(f"{t[i]:.4f}," + ",".join(f"{v:.2f}" for v in rpm[i]) + "\n")
    (tmp_path / "f.csv.labels.json").write_text(
        '{"labels": {"loc_time_s": 5.5, "manoeuvre_start_s": 3.0}}', encoding="utf-8"
    )
    prof = tmp_path / "p.json"
    save_profile(builtin_profile("cinego", layout="betaflight-quadx"), prof)
    for kind in ("ews", "detectors"):
        out = tmp_path / f"{kind}.png"
        assert main(["plot", kind, str(log), "--profile", str(prof), "-o", str(out)]) == 0
        assert out.stat().st_size > 5000
    out = tmp_path / "refs.png"
    assert main(["plot", "references", "--profile", f"a={prof}", "-o", str(out)]) == 0
    per = tmp_path / "pf.csv"
    per.write_text(
        "flight,method,outcome,lead_time_s,first_dt_loc_s\n"
        "a,C-BeFore [x],TP,0.5,0.4\nb,C-BeFore [x],FN,,\n",
        encoding="utf-8",
    )
    out = tmp_path / "perf.png"
    assert main(["plot", "performance", str(per), "-o", str(out)]) == 0
    assert main(["plot", "performance", str(per), "--method", "nope", "-o", str(out)]) == 3
    assert main(["plot", "ews", str(log), "--profile", str(prof), "--log-index", "4",
                 "-o", str(out)]) == 3  # fmt: skip
    assert "Traceback" not in capsys.readouterr().err
