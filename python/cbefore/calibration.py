"""Calibration: reference distributions of the early-warning signals from flights.

* Nominal reference ``N_Ek``: every finite ``E_k`` value of the nominal flights while the
  monitor is active (the activity gate excludes idle, spin-up and landing; the AC1 warm-up is
  NaN and so excluded too).
* LOC reference ``L_Ek``: data-driven from the ``E_k`` values at the labelled LOC moments of LOC
  flights: the values over the span of the LOC-sensitive (largest) detector window ending at
  the LOC label, i.e. what that detector sees when LOC happens; or, without LOC flights, the
  indicator's assumed LOC reference (the paper's uniform [0.9, 1.0], ``ASSUMED_LOC_RANGE``, for
  AC1; for the AR(2) modulus the damping margin of docs/algorithm.md section 13).
* Refusal: a profile whose nominal reference lies too much inside its LOC reference cannot
  tell nominal flight from LOC; the core's rule (``Profile.check_separation``) refuses it with
  ReferencesOverlapError naming the signal and the measured overlap.

``E_k`` is computed by the one streaming path (:func:`cbefore.stream.run_stream`: the core's
input cleaning, resampler, too-slow rule and monitor), so a profile calibrated here matches what
``replay``, ``evaluate`` and the daemon compute. A flight the core refuses as too slow for the
profile's rate raises TelemetryTooSlowError naming ``rate_hz``.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import numpy.typing as npt

from cbefore._core import (
    ASSUMED_LOC_RANGE,
    DEFAULT_MAX_ATOMS,
    MAX_NOMINAL_IN_LOC,
    STATE_CODES,
    Profile,
    Reference,
)
from cbefore.errors import (
    ConfigError,
    LogReadError,
    ReferencesOverlapError,
    TelemetryTooSlowError,
)
from cbefore.labels import EQ1, LabelRule, labels_for
from cbefore.profiles import builtin_profile
from cbefore.sources.base import RotorSpeedLog
from cbefore.stream import run_stream

__all__ = [
    "OVERLAP_HINT",
    "Calibration",
    "EwsTrace",
    "SignalSummary",
    "calibrate",
    "ews_trace",
    "overlap_hint",
]

FloatArray = npt.NDArray[np.float64]
_INACTIVE = STATE_CODES["inactive"]
#: How reports and provenance name the paper's assumed LOC reference (of AC1).
ASSUMED_LOC_TEXT = f"U[{ASSUMED_LOC_RANGE[0]}, {ASSUMED_LOC_RANGE[1]}]"


def overlap_hint(*, indicator: str, rate: str, windows: str, signals: str, loc: str) -> str:
    """The way out of a refused profile, naming the caller's own options."""
    return (
        "this telemetry does not show the indicator's critical slowing down apart from "
        "nominal flight (e.g. low-pass-filtered rotor speeds make lag-1 AC1 near 1 always); "
        f"try {indicator}, a lower {rate} (a lag longer in time), other {windows}, "
        f"other {signals}, or {loc} for a data-driven LOC reference"
    )


#: :func:`overlap_hint` in :func:`calibrate`'s keywords.
OVERLAP_HINT = overlap_hint(
    indicator="indicator='ar2' (ar2_window_s, ar2_lag_s)",
    rate="rate_hz",
    windows="detrend_window / ac1_window",
    signals="signals",
    loc="LOC flights",
)


def _reference_text(ref: Reference) -> str:
    """``U[lo, hi]`` of a uniform reference (the assumed ones), else its kind."""
    if ref.kind == "uniform":
        return f"U[{round(ref.quantile(0.0), 4)}, {round(ref.quantile(1.0), 4)}]"
    return ref.kind


@dataclass(frozen=True)
class EwsTrace:
    """``E_k`` of one log on the monitor's uniform grid."""

    t_s: FloatArray
    ews: FloatArray  # (N, K)
    state: npt.NDArray[np.uint8]

    @property
    def active(self) -> npt.NDArray[np.bool_]:
        """Rows where the activity gate let the monitor run."""
        return np.asarray(self.state != _INACTIVE)


def ews_trace(log: RotorSpeedLog, profile: Profile, *, method: str = "linear") -> EwsTrace:
    """Runs ``log`` through the one streaming path of ``profile`` and returns its ``E_k``.

    Raises TelemetryTooSlowError when the core refuses the log as too slow for the profile.
    """
    try:
        res = run_stream(log, profile, method=method)
    except TelemetryTooSlowError as e:
        raise e.with_hint(
            f"calibrate at this rate (rate_hz={e.suggested_rate_hz} rescales the preset's "
            "windows; slow telemetry is never upsampled)"
        ) from None
    return EwsTrace(t_s=res.t, ews=res.ews, state=res.state)


@dataclass(frozen=True)
class SignalSummary:
    """Report line of one signal."""

    label: str
    nominal_n: int
    nominal_median: float
    nominal_q25: float
    nominal_q75: float
    nominal_p95: float
    loc_n: int  # 0: assumed LOC distribution
    loc_median: float | None
    loc_text: str = ""  # how the LOC reference was made
    #: The core's overlap measure: fraction of the nominal reference at or above the LOC
    #: reference's lower quartile (``Profile.separation``).
    nominal_in_loc: float = 0.0


@dataclass
class Calibration:
    """Result of :func:`calibrate`."""

    profile: Profile
    summaries: list[SignalSummary]
    nominal_flights: list[str]
    loc_flights: list[str]
    skipped: list[str] = field(default_factory=list)

    def report(self) -> str:
        """Human-readable report."""
        p = self.profile
        lines = [
            f"profile {p.name!r}: {p.sample_rate_hz:g} Hz, layout {p.layout.name}, "
            f"windows {p.detector_windows}, threshold {p.threshold}",
            f"nominal flights: {len(self.nominal_flights)}; LOC flights: {len(self.loc_flights)}"
            + (f"; skipped: {len(self.skipped)}" if self.skipped else ""),
            f"{'signal':<20} {'nominal n':>9} {'median':>7} {'IQR':>13} {'p95':>6} "
            f"{'in LOC':>6}   LOC reference",
        ]
        for s in self.summaries:
            lines.append(
                f"{s.label:<20} {s.nominal_n:>9} {s.nominal_median:>7.2f} "
                f"[{s.nominal_q25:>5.2f}, {s.nominal_q75:>5.2f}] {s.nominal_p95:>6.2f} "
                f"{100 * s.nominal_in_loc:>5.1f}%   {s.loc_text}"
            )
        lines.append(
            f"in LOC: nominal mass at or above the LOC reference's lower quartile "
            f"(refused above {100 * MAX_NOMINAL_IN_LOC:g}%)"
        )
        far = [
            s.label
            for s in self.summaries
            if "/ac" in s.label and abs(s.nominal_median - 0.5) > 0.25
        ]
        lines.append(
            "note: the paper advises EWS whose nominal distribution is centred near 0.5 "
            "(promotes tipping-point sensitivity)"
            + (
                f"; far from it: {', '.join(far)} (try another detrend window)"
                if far
                else "; all signals are within 0.25 of it"
            )
        )
        lines.extend(f"skipped: {why}" for why in self.skipped)
        return "\n".join(lines)


def _flight_name(log: RotorSpeedLog) -> str:
    """File name (plus ``#index`` for a file's later logs), as provenance records it."""
    base = Path(log.path).name if not log.path.startswith("sim:") else log.path
    return base if log.index == 0 else f"{base}#{log.index}"


def _finite_rows(e: FloatArray) -> FloatArray:
    return e[np.isfinite(e)]


def calibrate(
    nominal: Sequence[RotorSpeedLog],
    loc: Sequence[RotorSpeedLog] = (),
    *,
    preset: str,
    layout: str,
    rate_hz: float | None = None,
    signals: Sequence[str] | None = None,
    detrend_window: int | None = None,
    ac1_window: int | None = None,
    detector_windows: Sequence[int] | None = None,
    threshold: float | None = None,
    indicator: str | None = None,
    ar2_window_s: float | None = None,
    ar2_lag_s: float | None = None,
    ar2_trend: str | None = None,
    ar2_min_rms_fraction: float | None = None,
    forecast_horizons_s: Sequence[float] | None = None,
    refuse_overlap: bool = True,
    idle_speed: float | None = None,
    settle_time_s: float | None = None,
    max_atoms: int = DEFAULT_MAX_ATOMS,
    loc_window_s: float | None = None,
    method: str = "linear",
    name: str | None = None,
    loc_times_s: Sequence[float | None] | None = None,
    progress: Callable[[str], None] | None = None,
    label_rule: LabelRule = EQ1,
) -> Calibration:
    """Builds a profile whose references come from ``nominal`` (and ``loc``) flights.

    ``loc_window_s`` (default: the largest detector window's duration) is how far before the
    LOC label the data-driven LOC reference reaches. ``detrend_window``, ``ac1_window``,
    ``detector_windows`` and ``threshold`` override the preset (samples at the profile's rate);
    ``indicator`` (``ac1``, the presets', or ``ar2``) with the ``ar2_*`` parameters (seconds)
    chooses every signal's indicator; ``forecast_horizons_s`` (one per detector window, the
    last 0) replaces the paper's forecast horizons. With ``refuse_overlap`` (the default) a
    profile whose nominal and LOC references overlap beyond the core's rule raises
    ReferencesOverlapError (signal, measured fraction, limit, and the way out).
    The profile's provenance names every flight used, so an evaluation can check that none of
    its flights was seen in calibration. ``loc_times_s`` gives the LOC label of each ``loc``
    flight when the caller has them (e.g. from a data-set manifest); otherwise each flight's
    sidecar or attitude is read (:func:`cbefore.labels.labels_for` under ``label_rule``), and a
    ``loc`` flight without a LOC label but with a flyaway label (``flyaway_time_s``) uses that
    one (provenance marks it "(flyaway label)"). A ``nominal`` flight with a flyaway label is
    refused (LogReadError): its climb is not nominal flight.
    """
    if loc_times_s is not None and len(loc_times_s) != len(loc):
        raise ConfigError(f"{len(loc_times_s)} LOC times for {len(loc)} LOC flights")
    overrides: dict[str, object] = {
        "detrend_window": detrend_window,
        "ac1_window": ac1_window,
        "detector_windows": list(detector_windows) if detector_windows is not None else None,
        "threshold": threshold,
        "indicator": indicator,
        "ar2_window_s": ar2_window_s,
        "ar2_lag_s": ar2_lag_s,
        "ar2_trend": ar2_trend,
        "ar2_min_rms_fraction": ar2_min_rms_fraction,
        "forecast_horizons_s": (
            list(forecast_horizons_s) if forecast_horizons_s is not None else None
        ),
    }
    if not nominal:
        raise ConfigError("calibration needs at least one nominal flight")
    base = builtin_profile(
        preset, layout=layout, rate_hz=rate_hz, idle_speed=idle_speed, settle_time_s=settle_time_s
    )
    sig_list = list(signals) if signals else [s for s, _, _ in base.ews_specs]
    # A profile with the final EWS settings; its references are placeholders (E_k does not
    # depend on them).
    shaped = Profile.from_preset(
        preset,
        layout=layout,
        nominal=Reference.uniform(-1.0, 1.0),
        rate_hz=rate_hz,
        signals=sig_list,
        idle_speed=idle_speed,
        settle_time_s=settle_time_s,
        **overrides,  # type: ignore[arg-type]
    )
    labels_k = [s for s, _, _ in shaped.ews_specs]
    rate = shaped.sample_rate_hz
    span = loc_window_s if loc_window_s is not None else shaped.detector_windows[-1] / rate
    if not span > 0:
        raise ConfigError(f"loc_window_s = {span}; allowed: > 0 s")

    nom_vals: list[list[FloatArray]] = [[] for _ in labels_k]
    used_nom: list[str] = []
    skipped: list[str] = []
    for log in nominal:
        name_i = _flight_name(log)
        if labels_for(log, label_rule).flyaway_time_s is not None:
            raise LogReadError(
                log.path,
                "given as a nominal flight but has a flyaway label: a flyaway is no nominal "
                "flight (give it as a LOC flight for a data-driven reference, or leave it out)",
            )
        if progress:
            progress(f"nominal {name_i}")
        tr = ews_trace(log, shaped, method=method)
        act = tr.active
        for k in range(len(labels_k)):
            nom_vals[k].append(_finite_rows(tr.ews[act, k]))
        used_nom.append(name_i)
    loc_vals: list[list[FloatArray]] = [[] for _ in labels_k]
    used_loc: list[str] = []
    for i, log in enumerate(loc):
        name_i = _flight_name(log)
        if loc_times_s is not None:
            t_loc = loc_times_s[i]
        else:
            # a flyaway flight (no LOC, a flyaway label) ends its critical transition at the
            # flyaway label, as a LOC flight at its LOC label (issue 17)
            lab = labels_for(log, label_rule)
            t_loc = lab.loc_time_s if lab.loc_time_s is not None else lab.flyaway_time_s
            if lab.loc_time_s is None and t_loc is not None:
                name_i += " (flyaway label)"
        if t_loc is None:
            raise LogReadError(
                log.path,
                f"given as a LOC flight but has no LOC label (label rule {label_rule.text}) "
                "and no flyaway label",
            )
        if progress:
            progress(f"LOC {name_i}")
        tr = ews_trace(log, shaped, method=method)
        sel = tr.active & (tr.t_s <= t_loc) & (tr.t_s > t_loc - span)
        got = [_finite_rows(tr.ews[sel, k]) for k in range(len(labels_k))]
        if min(g.size for g in got) == 0:
            skipped.append(f"{name_i}: no E_k values before its LOC label (too short to warm up)")
            continue
        for k in range(len(labels_k)):
            loc_vals[k].append(got[k])
        used_loc.append(name_i)
    nom_cat = [np.concatenate(v) if v else np.empty(0) for v in nom_vals]
    for lab_k, v in zip(labels_k, nom_cat, strict=True):
        if v.size < 10:
            raise ConfigError(
                f"nominal flights gave only {v.size} finite E_k values for {lab_k}; "
                "need longer active flight (check the layout and activity gate)"
            )
    loc_cat = [np.concatenate(v) for v in loc_vals] if used_loc else None
    assumed_text = ", ".join(sorted({_reference_text(loc_ref) for loc_ref, _ in shaped.references}))
    provenance = (
        f"calibrated on {len(used_nom)} nominal flight(s) "
        f"({sum(v.size for v in nom_cat)} E_k values)"
        + (
            f" and {len(used_loc)} LOC flight(s) (last {span:g} s before the label)"
            if used_loc
            else f"; LOC reference assumed {assumed_text}"
        )
        + "; nominal flights: "
        + ", ".join(used_nom)
        + ("; LOC flights: " + ", ".join(used_loc) if used_loc else "")
    )
    profile = Profile.from_preset(
        preset,
        layout=layout,
        nominal={s: v for s, v in zip(labels_k, nom_cat, strict=True)},
        loc=({s: v for s, v in zip(labels_k, loc_cat, strict=True)} if loc_cat else None),
        rate_hz=rate_hz,
        signals=sig_list,
        idle_speed=idle_speed,
        settle_time_s=settle_time_s,
        max_atoms=max_atoms,
        **overrides,  # type: ignore[arg-type]
        name=name or f"{preset} calibrated ({'data-driven' if loc_cat else 'assumed'} LOC)",
        provenance=provenance,
    )
    separation = profile.separation()
    if refuse_overlap:
        try:
            profile.check_separation()
        except ReferencesOverlapError as e:
            raise e.with_hint(OVERLAP_HINT) from None
    summaries = []
    for k in range(len(labels_k)):
        v = nom_cat[k]
        q25, med, q75, p95 = np.percentile(v, [25, 50, 75, 95])
        lv = loc_cat[k] if loc_cat else None
        summaries.append(
            SignalSummary(
                label=profile.signals[k],
                nominal_n=int(v.size),
                nominal_median=float(med),
                nominal_q25=float(q25),
                nominal_q75=float(q75),
                nominal_p95=float(p95),
                loc_n=int(lv.size) if lv is not None else 0,
                loc_median=float(np.median(lv)) if lv is not None else None,
                loc_text=(
                    f"data-driven, n={lv.size}, median {np.median(lv):.2f}"
                    if lv is not None
                    else f"assumed {_reference_text(profile.references[k][0])}"
                ),
                nominal_in_loc=separation[k][2],
            )
        )
    return Calibration(
        profile=profile,
        summaries=summaries,
        nominal_flights=used_nom,
        loc_flights=used_loc,
        skipped=skipped,
    )
