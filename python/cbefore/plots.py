"""Paper-style figures (matplotlib, PNG). Every function returns the Figure so tests can check
its content, and writes it when given a path.

* :func:`plot_monitor_run`: one flight: rotor speeds, AC1 of each signal with the LOC label
  shaded, detector window probabilities with the threshold and the first warning, and the
  attitude with the 90 deg LOC limit.
* :func:`plot_ews_construction`: raw rotor-speed difference, detrended, AC1 (one signal).
* :func:`plot_detector_forecast`: probability per detector window and the forecast validation.
* :func:`plot_performance`: dt_LOC vs actual time to LOC and forecast errors over an evaluation.
* :func:`plot_reference_distributions`: nominal and LOC references (assumed vs data-driven).
"""

from __future__ import annotations

import os

import matplotlib

matplotlib.use("Agg")  # headless: never needs a display
import matplotlib.pyplot as plt
import numpy as np
import numpy.typing as npt
from matplotlib.figure import Figure

from cbefore._core import Profile
from cbefore.stream import MonitorColumns

__all__ = [
    "close",
    "plot_detector_forecast",
    "plot_ews_construction",
    "plot_monitor_run",
    "plot_performance",
    "plot_reference_distributions",
    "reference_values",
]

FloatArray = npt.NDArray[np.float64]


def _first_warning(res: MonitorColumns) -> tuple[float, float] | None:
    dt = np.asarray(res.dt_loc_s)
    idx = np.flatnonzero(np.isfinite(dt))
    if idx.size == 0:
        return None
    i = int(idx[0])
    return float(np.asarray(res.t)[i]), float(dt[i])


def plot_monitor_run(
    res: MonitorColumns,
    profile: Profile,
    *,
    rpm: FloatArray,
    rpm_t: FloatArray,
    attitude: tuple[FloatArray, FloatArray, FloatArray] | None = None,
    loc_time_s: float | None = None,
    manoeuvre_start_s: float | None = None,
    title: str = "",
    path: str | os.PathLike[str] | None = None,
) -> Figure:
    """Four stacked panels of one monitored flight (see module doc)."""
    t = np.asarray(res.t)
    n_panels = 4 if attitude is not None else 3
    fig, axes = plt.subplots(n_panels, 1, figsize=(10, 2.4 * n_panels), sharex=True)
    ax_rpm, ax_ews, ax_p = axes[0], axes[1], axes[2]
    for j in range(rpm.shape[1]):
        ax_rpm.plot(rpm_t, rpm[:, j], lw=0.6, label=f"ESC {j + 1}")
    ax_rpm.set_ylabel("rotor speed")
    ax_rpm.legend(loc="upper left", ncol=rpm.shape[1], fontsize=7)
    ews = np.asarray(res.ews)
    for k, label in enumerate(profile.signals):
        ax_ews.plot(t, ews[:, k], lw=0.7, label=label.split("/")[0])
    ax_ews.set_ylabel("AC1 $E_k$")
    ax_ews.set_ylim(-1.05, 1.05)
    ax_ews.legend(loc="lower left", ncol=len(profile.signals), fontsize=7)
    wp = np.asarray(res.window_probability)
    for w, d in enumerate(profile.detector_windows):
        ax_p.plot(t, wp[:, w], lw=0.8, label=f"D={d}")
    ax_p.axhline(
        profile.threshold, color="k", ls="--", lw=0.8, label=f"$\\lambda$={profile.threshold}"
    )
    ax_p.set_ylabel("$P(L|E)$")
    ax_p.set_ylim(-0.02, 1.02)
    first = _first_warning(res)
    if first is not None:
        tw, dt = first
        ax_p.axvline(tw, color="tab:red", lw=1.0)
        ax_p.annotate(
            f"warning: LOC in {dt:.2f} s",
            (tw, 0.5),
            xytext=(4, 0),
            textcoords="offset points",
            color="tab:red",
            fontsize=8,
        )
        ax_p.axvspan(tw, tw + dt, color="tab:red", alpha=0.12)
    ax_p.legend(loc="upper left", ncol=len(profile.detector_windows) + 1, fontsize=7)
    if attitude is not None:
        ax_att = axes[3]
        at, roll, pitch = attitude
        ax_att.plot(at, np.abs(roll), lw=0.7, label="|roll|")
        ax_att.plot(at, np.abs(pitch), lw=0.7, label="|pitch|")
        ax_att.axhline(90.0, color="k", ls="--", lw=0.8)
        ax_att.set_ylabel("attitude, deg")
        ax_att.set_ylim(0, 185)
        ax_att.legend(loc="upper left", fontsize=7)
    for ax in axes:
        if loc_time_s is not None:
            ax.axvspan(loc_time_s, t[-1] if t.size else loc_time_s, color="0.6", alpha=0.35)
        if manoeuvre_start_s is not None:
            ax.axvline(manoeuvre_start_s, color="0.3", ls=":", lw=0.9)
    axes[-1].set_xlabel("time, s")
    fig.suptitle(title or profile.name, fontsize=10)
    fig.tight_layout()
    if path is not None:
        fig.savefig(path, dpi=110)
    return fig


def close(fig: Figure) -> None:
    """Closes a figure (pyplot keeps figures alive otherwise)."""
    plt.close(fig)


# ---------------------------------------------------------------------------------------------
# Evaluation figures (cbefore plot ...). Each returns the Figure; tests check its content.
# ---------------------------------------------------------------------------------------------


def _shade(ax: object, loc_time_s: float | None, t_end: float, start: float | None) -> None:
    from matplotlib.axes import Axes

    assert isinstance(ax, Axes)
    if loc_time_s is not None:
        ax.axvspan(loc_time_s, max(t_end, loc_time_s), color="0.6", alpha=0.35, label="LOC")
    if start is not None:
        ax.axvline(start, color="0.3", ls=":", lw=0.9)


def plot_ews_construction(
    *,
    raw_t: FloatArray,
    raw: FloatArray,
    t: FloatArray,
    detrended: FloatArray,
    ac1: FloatArray,
    signal: str = "u_q",
    detrend_window: int | None = None,
    ac1_window: int | None = None,
    loc_time_s: float | None = None,
    manoeuvre_start_s: float | None = None,
    title: str = "",
    path: str | os.PathLike[str] | None = None,
    indicator: str = "AC1",
) -> Figure:
    """How an early-warning signal is built (paper Fig. 3 style), three panels: the raw
    rotor-speed difference, its moving-average residual, and its indicator E_k (``indicator``
    names it: lag-1 autocorrelation by default; ``ac1`` holds its values, ``ac1_window`` its
    window whatever the kind); the LOC label shaded, the manoeuvre start dotted."""
    fig, axes = plt.subplots(3, 1, figsize=(10, 6.6), sharex=True)
    t_end = float(max(raw_t[-1] if raw_t.size else 0.0, t[-1] if t.size else 0.0))
    axes[0].plot(raw_t, raw, lw=0.6, color="tab:blue")
    axes[0].set_ylabel(f"{signal} (raw)")
    axes[1].plot(t, detrended, lw=0.6, color="tab:green")
    ma = f" (MA {detrend_window})" if detrend_window else ""
    axes[1].set_ylabel(f"{signal} detrended{ma}")
    axes[2].plot(t, ac1, lw=0.8, color="tab:purple")
    axes[2].set_ylim(-1.05, 1.05)
    ac = f" (window {ac1_window})" if ac1_window else ""
    axes[2].set_ylabel(f"{indicator} $E_k${ac}")
    for ax in axes:
        _shade(ax, loc_time_s, t_end, manoeuvre_start_s)
    axes[-1].set_xlabel("time, s")
    fig.suptitle(title or f"early-warning signal of {signal}", fontsize=10)
    fig.tight_layout()
    if path is not None:
        fig.savefig(path, dpi=110)
    return fig


def plot_detector_forecast(
    res: MonitorColumns,
    profile: Profile,
    *,
    loc_time_s: float | None = None,
    manoeuvre_start_s: float | None = None,
    title: str = "",
    path: str | os.PathLike[str] | None = None,
) -> Figure:
    """Detector probability of each window (one panel per window, with lambda and that
    window's new detections), and a last panel validating the forecast: the issued dt_LOC
    against the actual time to the LOC label."""
    t = np.asarray(res.t)
    wp = np.asarray(res.window_probability)
    nd = np.asarray(res.new_detection)
    windows = profile.detector_windows
    n = len(windows) + 1
    fig, axes = plt.subplots(n, 1, figsize=(10, 1.9 * n + 0.6), sharex=True)
    t_end = float(t[-1]) if t.size else 0.0
    for w, d in enumerate(windows):
        ax = axes[w]
        ax.plot(t, wp[:, w], lw=0.8, color=f"C{w}", label=f"D={d}")
        ax.axhline(profile.threshold, color="k", ls="--", lw=0.8)
        hits = np.flatnonzero(nd[:, w]) if nd.ndim == 2 and nd.shape[0] else np.empty(0, int)
        if hits.size:
            ax.plot(t[hits], wp[hits, w], "v", ms=4, color="tab:red", label="new detection")
        ax.set_ylim(-0.02, 1.02)
        ax.set_ylabel(f"P(L|E), D={d}", fontsize=8)
        ax.legend(loc="upper left", fontsize=7)
        _shade(ax, loc_time_s, t_end, manoeuvre_start_s)
    ax = axes[-1]
    dt = np.asarray(res.dt_loc_s)
    ax.plot(t, dt, lw=1.0, color="tab:red", label="forecast dt_LOC")
    if loc_time_s is not None:
        before = t <= loc_time_s
        ax.plot(
            t[before],
            loc_time_s - t[before],
            lw=0.8,
            ls="--",
            color="k",
            label="actual time to LOC",
        )
    first = _first_warning(res)
    if first is not None:
        tw, d0 = first
        for a in axes:
            a.axvline(tw, color="tab:red", lw=0.8)
        ax.annotate(
            f"first warning {tw:.2f} s: LOC at {tw + d0:.2f} s"
            + (f" (label {loc_time_s:.2f} s)" if loc_time_s is not None else ""),
            (tw, 0.0),
            xytext=(4, 4),
            textcoords="offset points",
            fontsize=8,
            color="tab:red",
        )
    ax.set_ylabel("time to LOC, s", fontsize=8)
    top = (profile.detector_windows[-1] - profile.detector_windows[0]) / profile.sample_rate_hz
    ax.set_ylim(-0.05, max(top, 0.1) * 1.2)
    ax.legend(loc="upper left", fontsize=7)
    _shade(ax, loc_time_s, t_end, manoeuvre_start_s)
    axes[-1].set_xlabel("time, s")
    fig.suptitle(title or f"detector windows of {profile.name}", fontsize=10)
    fig.tight_layout()
    if path is not None:
        fig.savefig(path, dpi=110)
    return fig


def plot_performance(
    points: dict[str, tuple[FloatArray, FloatArray]],
    *,
    title: str = "",
    path: str | os.PathLike[str] | None = None,
) -> Figure:
    """Forecast performance over true positives, per method: ``points[method] = (lead, dt)``
    where lead = actual time from the first warning to LOC and dt = the dt_LOC issued.
    Left: dt_LOC against the actual time to LOC (diagonal = perfect forecast). Right: the
    forecast error dt - lead against the lead time."""
    fig, (ax_a, ax_b) = plt.subplots(1, 2, figsize=(11, 4.4))
    top = 0.1
    for k, (method, (lead, dt)) in enumerate(points.items()):
        lead_a = np.asarray(lead, dtype=np.float64)
        dt_a = np.asarray(dt, dtype=np.float64)
        ax_a.scatter(lead_a, dt_a, s=14, color=f"C{k}", label=f"{method} (n={lead_a.size})")
        ax_b.scatter(lead_a, dt_a - lead_a, s=14, color=f"C{k}")
        if lead_a.size:
            top = max(top, float(np.max(lead_a)), float(np.max(dt_a)))
    ax_a.plot([0, top * 1.05], [0, top * 1.05], color="k", lw=0.8, ls="--")
    ax_a.set_xlabel("actual time from first warning to LOC, s")
    ax_a.set_ylabel("forecast dt_LOC, s")
    ax_a.legend(loc="upper left", fontsize=7)
    ax_b.axhline(0.0, color="k", lw=0.8, ls="--")
    ax_b.set_xlabel("actual time from first warning to LOC, s")
    ax_b.set_ylabel("forecast error (predicted - labelled LOC), s")
    fig.suptitle(title or "forecast performance (true positives)", fontsize=10)
    fig.tight_layout()
    if path is not None:
        fig.savefig(path, dpi=110)
    return fig


def reference_values(ref: object, n: int = 4000) -> FloatArray:
    """Samples representing a reference: its atoms, or its quantiles on a uniform grid for an
    analytic (uniform, normal) reference."""
    from cbefore._core import Reference

    assert isinstance(ref, Reference)
    atoms = ref.atoms
    if atoms is not None:
        return np.asarray(atoms, dtype=np.float64)
    u = (np.arange(n) + 0.5) / n
    return np.asarray([ref.quantile(float(x)) for x in u], dtype=np.float64)


def plot_reference_distributions(
    profiles: list[tuple[str, Profile]],
    *,
    bins: int = 50,
    title: str = "",
    path: str | os.PathLike[str] | None = None,
) -> Figure:
    """Nominal and LOC reference distributions (density on [-1, 1]) of each signal, one panel
    per signal, one nominal and one LOC line per profile: assumed vs data-driven."""
    signals: list[str] = []
    for _, p in profiles:
        for s in p.signals:
            if s not in signals:
                signals.append(s)
    fig, axes = plt.subplots(1, len(signals), figsize=(4.2 * len(signals), 3.8), squeeze=False)
    edges = np.linspace(-1.0, 1.0, bins + 1)
    centres = 0.5 * (edges[1:] + edges[:-1])
    for j, sig in enumerate(signals):
        ax = axes[0, j]
        for k, (label, p) in enumerate(profiles):
            if sig not in p.signals:
                continue
            loc, nom = p.references[p.signals.index(sig)]  # (loc, nominal) per signal
            for ref, ls, what in ((nom, "-", "nominal"), (loc, "--", "LOC")):
                v = np.clip(reference_values(ref), -1.0, 1.0)
                dens, _ = np.histogram(v, bins=edges, density=True)
                ax.plot(
                    centres,
                    dens,
                    ls=ls,
                    lw=1.0,
                    color=f"C{k}",
                    label=f"{what} {ref.kind} [{label}]",
                )
        ax.set_xlim(-1.0, 1.0)
        ax.set_xlabel(f"AC1 {sig}")
        ax.set_ylabel("density")
        ax.legend(loc="upper left", fontsize=6)
    fig.suptitle(title or "reference distributions: nominal (solid) and LOC (dashed)", fontsize=10)
    fig.tight_layout()
    if path is not None:
        fig.savefig(path, dpi=110)
    return fig
