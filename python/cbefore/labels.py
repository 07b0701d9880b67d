"""Flight labels: when the dangerous manoeuvre starts and when LOC happens.

Sources, in order: a sidecar ``<log>.labels.json`` (written by ``cbefore simulate`` /
``cbefore dataset``; times in seconds on the reader's ``t_s`` clock, i.e. from the first
rotor-speed sample), then the log's attitude (paper eq. 1: first sample with |roll| or
|pitch| > 90 deg; source ``"attitude (estimated)"`` when the reader estimated it from gyro and
accelerometer, see :mod:`cbefore.sources.attitude`). A log with neither has no LOC label.

The **label rule** (:class:`LabelRule`, ``--label-rule`` of replay, calibrate and evaluate)
says which attitude excursions are LOC:

* ``eq1`` (default, the paper's): every excursion beyond 90 deg is LOC, at its first sample;
* ``recovering:S[:H]``: an excursion is *recovered*, and not LOC, when within ``S`` seconds
  of its first sample beyond 90 deg the attitude is back below 90 deg and stays below for
  ``H`` seconds (default :data:`RECOVERY_HOLD_S`); LOC is the first sample of the first
  excursion that is not recovered. A flip or roll of acro flight, or a thrown vehicle that
  the controller rights, is then nominal; a vehicle still tumbling or inverted when the log
  ends (no ``H`` seconds upright seen) stays LOC. The hold matters: a tumbling crash comes
  back below 90 deg for tenths of a second between turns.

A sidecar's LOC time is kept under ``recovering`` unless the log's attitude shows it inside a
recovered excursion; then the next unrecovered excursion (or none) is the label. A data-set
manifest's explicit labels are used as given (:mod:`cbefore.evaluation.dataset`).
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from cbefore.errors import ConfigError, LogReadError
from cbefore.sources.base import LOC_ANGLE_DEG, RotorSpeedLog

__all__ = [
    "EQ1",
    "LABEL_RULE_HELP",
    "RECOVERY_HOLD_S",
    "Excursion",
    "FlightLabels",
    "LabelRule",
    "excursions",
    "labels_for",
    "loc_time_by_rule",
    "parse_label_rule",
    "read_sidecar",
    "sidecar_path",
]

FloatArray = npt.NDArray[np.float64]
Attitude = tuple[FloatArray, FloatArray, FloatArray]

#: How long the attitude must stay below 90 deg after an excursion for it to count as
#: recovered, s. Tumbling crashes of the ArduPilot SITL set come back below 90 deg for at most
#: 0.35 s between turns before they first stay there for a second; the real acro and 7-inch
#: flips stay upright >= 1.5 s between flips (docs/evaluation.md, "Label rule").
RECOVERY_HOLD_S = 1.0


@dataclass(frozen=True)
class LabelRule:
    """Which attitude excursions beyond 90 deg are LOC (module doc)."""

    kind: str = "eq1"  # "eq1" | "recovering"
    recovery_s: float = 0.0
    hold_s: float = RECOVERY_HOLD_S

    @property
    def text(self) -> str:
        """The rule as the CLI option spells it."""
        if self.kind == "eq1":
            return "eq1"
        hold = "" if self.hold_s == RECOVERY_HOLD_S else f":{self.hold_s:g}"
        return f"recovering:{self.recovery_s:g}{hold}"


#: The paper's eq. 1.
EQ1 = LabelRule()

#: ``--label-rule`` help, the same in replay, calibrate and evaluate.
LABEL_RULE_HELP = (
    "which attitude excursions beyond 90 deg are LOC: eq1 (default, the paper's: every one) or "
    "recovering:S[:H] (one back below 90 deg within S s and staying there H s, default "
    f"{RECOVERY_HOLD_S:g}, is a recovered flip, not LOC)"
)


def parse_label_rule(text: str) -> LabelRule:
    """``eq1`` or ``recovering:S[:H]`` (seconds) -> :class:`LabelRule`; ConfigError else."""
    t = text.strip()
    if t == "eq1":
        return EQ1
    kind, _, rest = t.partition(":")
    parts = rest.split(":") if rest else []
    if kind != "recovering" or not 1 <= len(parts) <= 2:
        raise ConfigError(
            f"--label-rule {text!r}; allowed: eq1, recovering:SECONDS or recovering:SECONDS:HOLD"
        )
    try:
        vals = [float(v) for v in parts]
    except ValueError as e:
        raise ConfigError(f"--label-rule {text!r}: {e}") from None
    if not all(np.isfinite(v) and v > 0 for v in vals):
        raise ConfigError(f"--label-rule {text!r}: seconds must be finite and > 0")
    return LabelRule("recovering", vals[0], vals[1] if len(vals) == 2 else RECOVERY_HOLD_S)


@dataclass(frozen=True)
class Excursion:
    """One span of |roll| or |pitch| > 90 deg: first sample beyond, first sample of the
    ``hold_s`` upright stretch that recovers it (None: never recovered in the log)."""

    start_s: float
    recovered_at_s: float | None


def excursions(attitude: Attitude, hold_s: float = RECOVERY_HOLD_S) -> list[Excursion]:
    """The attitude's excursions beyond 90 deg, merged until the attitude stays below 90 deg
    for ``hold_s`` (so a tumble's brief upright passes do not end it)."""
    t, roll, pitch = attitude
    over = (np.abs(roll) > LOC_ANGLE_DEG) | (np.abs(pitch) > LOC_ANGLE_DEG)
    if not over.any():
        return []
    edges = np.diff(np.concatenate(([0], over.astype(np.int8), [0])))
    starts = np.flatnonzero(edges == 1)
    ends = np.flatnonzero(edges == -1)  # first sample below again (len(t) at the end)
    out: list[Excursion] = []
    k = 0
    while k < starts.size:
        start = float(t[starts[k]])
        recovered = None
        while k < starts.size:
            e = int(ends[k])
            if e >= t.size:
                k += 1
                break  # the log ends beyond 90 deg
            nxt = float(t[starts[k + 1]]) if k + 1 < starts.size else None
            upright_until = nxt if nxt is not None else float(t[-1])
            k += 1
            if upright_until - float(t[e]) >= hold_s:
                recovered = float(t[e])
                break
        out.append(Excursion(start, recovered))
    return out


def loc_time_by_rule(attitude: Attitude, rule: LabelRule) -> float | None:
    """The LOC label of ``attitude`` under ``rule``: the first excursion's start (eq. 1) or the
    first unrecovered one's."""
    exc = excursions(attitude, rule.hold_s if rule.kind == "recovering" else 0.0)
    for x in exc:
        if rule.kind == "eq1":
            return x.start_s
        if x.recovered_at_s is None or x.recovered_at_s - x.start_s > rule.recovery_s:
            return x.start_s
    return None


#: Largest sidecar read, bytes.
MAX_SIDECAR_BYTES = 1024 * 1024


@dataclass(frozen=True)
class FlightLabels:
    """Labels of one flight; times on the log's ``t_s`` clock, seconds."""

    loc_time_s: float | None
    manoeuvre_start_s: float | None
    scenario: str | None
    source: str  # "sidecar", "attitude", "attitude (estimated)" or "none"
    flyaway_time_s: float | None = None
    rule: str = "eq1"  # LabelRule.text

    @property
    def is_loc(self) -> bool:
        """True for a flight that reaches LOC (under its label rule)."""
        return self.loc_time_s is not None


def sidecar_path(log_path: str | os.PathLike[str]) -> Path:
    """``<log>.labels.json`` next to the log."""
    p = Path(log_path)
    return p.with_name(p.name + ".labels.json")


def _opt_float(d: dict[str, Any], key: str, path: Path) -> float | None:
    v = d.get(key)
    if v is None:
        return None
    if isinstance(v, bool) or not isinstance(v, int | float):
        raise LogReadError(path, f"label `{key}` must be a number or null, got {v!r}")
    return float(v)


def read_sidecar(log_path: str | os.PathLike[str]) -> dict[str, Any] | None:
    """The sidecar's ``labels`` object, or None when there is no sidecar."""
    p = sidecar_path(log_path)
    if not p.exists():
        return None
    try:
        if p.stat().st_size > MAX_SIDECAR_BYTES:
            raise LogReadError(p, "label sidecar is too large")
        doc = json.loads(p.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
        raise LogReadError(p, f"cannot read label sidecar: {e}") from e
    labels = doc.get("labels") if isinstance(doc, dict) else None
    if not isinstance(labels, dict):
        raise LogReadError(p, "label sidecar has no `labels` object")
    return labels


def _sidecar_loc(loc: float | None, attitude: Attitude | None, rule: LabelRule) -> float | None:
    """A sidecar's LOC time under ``rule`` (module doc)."""
    if loc is None or rule.kind == "eq1" or attitude is None:
        return loc
    eq1 = loc_time_by_rule(attitude, EQ1)
    if eq1 is None or eq1 > loc + 1e-9:
        return loc  # the attitude does not show this LOC: keep the sidecar's
    first = loc_time_by_rule(attitude, rule)
    return loc if first is not None and first <= loc + 1e-9 else first


def labels_for(log: RotorSpeedLog, rule: LabelRule = EQ1) -> FlightLabels:
    """Labels of ``log`` from its sidecar, else from its attitude under ``rule``."""
    side = read_sidecar(log.path)
    if side is not None:
        p = sidecar_path(log.path)
        scenario = side.get("scenario")
        return FlightLabels(
            loc_time_s=_sidecar_loc(_opt_float(side, "loc_time_s", p), log.attitude, rule),
            manoeuvre_start_s=_opt_float(side, "manoeuvre_start_s", p),
            scenario=str(scenario) if scenario is not None else None,
            source="sidecar",
            flyaway_time_s=_opt_float(side, "flyaway_time_s", p),
            rule=rule.text,
        )
    if log.attitude is not None:
        return FlightLabels(
            loc_time_s=loc_time_by_rule(log.attitude, rule),
            manoeuvre_start_s=None,
            scenario=None,
            source="attitude (estimated)" if log.attitude_source == "estimated" else "attitude",
            rule=rule.text,
        )
    return FlightLabels(
        loc_time_s=None, manoeuvre_start_s=None, scenario=None, source="none", rule=rule.text
    )
