"""`cbefore demo`, the README's main job, end to end as a real subprocess, and the flight plot."""

from __future__ import annotations

import subprocess
import sys

import numpy as np

import cbefore
from cbefore.plots import close, plot_monitor_run
from cbefore.profiles import load_profile
from cbefore.sim import simulate


def test_demo_runs_and_writes_plots_and_profile(tmp_path):
    out = tmp_path / "demo"
    r = subprocess.run(
        [sys.executable, "-m", "cbefore", "demo", "--calibration-flights", "2", "-o", str(out)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert r.returncode == 0, r.stderr
    text = r.stdout
    assert "unseen LOC flight" in text and "unseen nominal flight" in text
    assert "manoeuvre starts" in text and "LOC (|roll| or |pitch| > 90 deg)" in text
    for name in ("demo-yaw-loc.png", "demo-nominal.png"):
        png = out / name
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    p = load_profile(out / "profile.json")
    assert p.sample_rate_hz == 500.0 and p.layout.name == "betaflight-quadx"


def test_monitor_run_plot_content():
    f = simulate("yaw-loc", "cinego", 5)
    p = cbefore.Profile.from_preset(
        "cinego", layout="betaflight-quadx", nominal=cbefore.Reference.normal(0.4, 0.3)
    )
    res = cbefore.Monitor(p).run(f.rpm, f.armed)
    fig = plot_monitor_run(
        res,
        p,
        rpm=f.rpm,
        rpm_t=f.t_s,
        attitude=(f.t_s, f.roll_deg, f.pitch_deg),
        loc_time_s=f.loc_time_s,
        manoeuvre_start_s=f.manoeuvre_start_s,
    )
    try:
        axes = fig.axes
        assert len(axes) == 4
        # one line per ESC, one AC1 trace per signal (then the manoeuvre-start marker)
        assert [ln.get_label() for ln in axes[0].lines[:4]] == [f"ESC {j}" for j in (1, 2, 3, 4)]
        np.testing.assert_array_equal(axes[0].lines[2].get_ydata(), f.rpm[:, 2])
        assert [ln.get_label() for ln in axes[1].lines[:3]] == ["u_p", "u_q", "u_r"]
        ac1 = np.asarray(axes[1].lines[1].get_ydata(), dtype=float)
        np.testing.assert_array_equal(ac1, np.asarray(res.ews)[:, 1])
        # three window probabilities + the threshold line
        ys = [np.asarray(ln.get_ydata(), dtype=float) for ln in axes[2].lines]
        assert any(np.allclose(y, p.threshold) for y in ys)
        wp = np.asarray(res.window_probability)
        assert np.nanmax(np.concatenate([y[np.isfinite(y)] for y in ys[:3]])) == np.nanmax(wp)
        roll = np.asarray(axes[3].lines[0].get_ydata(), dtype=float)
        assert roll.max() > 90  # the LOC flight passes the eq. 1 limit
    finally:
        close(fig)
