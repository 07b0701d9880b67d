"""Paper-style figures (matplotlib, PNG). Every function returns the Figure so tests can check
its content, and writes it when given a path.

* :func:`plot_monitor_run`: one flight: rotor speeds, AC1 of each signal with the LOC label
  shaded, detector window probabilities with the threshold and the first warning, and the
  attitude with the 90 deg LOC limit.
"""

from __future__ import annotations

import os

import matplotlib

matplotlib.use("Agg")  # headless: never needs a display
import matplotlib.pyplot as plt
import numpy as np
import numpy.typing as npt
from matplotlib.figure import Figure

from cbefore._core import Profile, RunResult

__all__ = ["plot_monitor_run"]

FloatArray = npt.NDArray[np.float64]


def _first_warning(res: RunResult) -> tuple[float, float] | None:
    dt = np.asarray(res.dt_loc_s)
    idx = np.flatnonzero(np.isfinite(dt))
    if idx.size == 0:
        return None
    i = int(idx[0])
    return float(np.asarray(res.t)[i]), float(dt[i])


def plot_monitor_run(
    res: RunResult,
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
