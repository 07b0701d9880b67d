"""Flyaway flights in an evaluation: outcome and lead time at the first warning (issue 17).

A flyaway flight (category ``flyaway``, label ``flyaway_time_s``: the climb rule of the data
set, e.g. 3 m above the hover or commanded altitude) has no LOC. Its outcome:

* **flyaway_early**: the first warning starts before the manoeuvre start (the resonance or
  vibration onset), so it says nothing about the flyaway;
* **flyaway_detected**: else, the first warning starts strictly before ``flyaway_time_s``; its
  **lead** is ``flyaway_time_s - t_first_warning`` (> 0);
* **flyaway_missed**: no warning before the label.

Kept apart from Table 4 (:mod:`cbefore.evaluation.metrics`): the paper reports flyaways as
"detected" counts; the lead says how much time a remedy (land, cut the gains) would have had.

The **kind** of each monitor row's first warning (:mod:`cbefore.flyaway_kind`, what the daemon
would say: FLYAWAY or LOC) is counted by :func:`kind_confusion` against the flight's category:
how often a flyaway's warning says FLYAWAY, and a LOC flight's (or a false alarm's) does.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Protocol

import numpy as np

__all__ = ["flyaway_leads", "flyaway_outcome", "kind_confusion"]


def flyaway_outcome(
    first_warning_s: float | None, manoeuvre_start_s: float | None, flyaway_time_s: float
) -> tuple[str, float | None]:
    """``(outcome, lead_s)`` of one flyaway flight (module doc); lead is None unless detected."""
    if first_warning_s is None:
        return "flyaway_missed", None
    if manoeuvre_start_s is not None and first_warning_s < manoeuvre_start_s:
        return "flyaway_early", None
    if first_warning_s < flyaway_time_s:
        return "flyaway_detected", flyaway_time_s - first_warning_s
    return "flyaway_missed", None


class _Row(Protocol):
    @property
    def outcome(self) -> str: ...
    @property
    def lead_time_s(self) -> float | None: ...


class _KindRow(Protocol):
    @property
    def method(self) -> str: ...
    @property
    def category(self) -> str: ...
    @property
    def outcome(self) -> str: ...
    @property
    def warning_kind(self) -> str | None: ...


#: Outcomes whose first warning came before the event: its kind is the one that was said.
_WARNED_IN_TIME = {"TP": "loc", "flyaway_detected": "flyaway", "SysID_FP": "nominal"}


def kind_confusion(rows: Iterable[_KindRow]) -> list[str]:
    """One line per method with a kind: of the flights whose first warning came before the
    event (yaw-LOC TP, flyaway detected) or was a false alarm (SysID FP), how many said
    FLYAWAY. A flyaway that said LOC, and a LOC that said FLYAWAY, are the misclassified."""
    counts: dict[str, dict[str, list[int]]] = {}
    for r in rows:
        cat = _WARNED_IN_TIME.get(r.outcome)
        if r.warning_kind is None or cat is None:
            continue
        c = counts.setdefault(r.method, {}).setdefault(cat, [0, 0])
        c[0] += r.warning_kind == "flyaway"
        c[1] += 1
    out = []
    for method, by in counts.items():
        parts = [
            f"{name} {by[cat][0]}/{by[cat][1]}"
            for cat, name in (
                ("flyaway", "flyaways warned in time"),
                ("loc", "LOC warned in time"),
                ("nominal", "false alarms"),
            )
            if cat in by
        ]
        out.append(f"warning kind [{method}]: said FLYAWAY on " + ", ".join(parts))
    return out


def flyaway_leads(rows: Iterable[_Row]) -> tuple[float | None, float | None]:
    """``(median, min)`` lead over the ``flyaway_detected`` rows, seconds; ``(None, None)``
    without any."""
    leads = [
        r.lead_time_s for r in rows if r.outcome == "flyaway_detected" and r.lead_time_s is not None
    ]
    if not leads:
        return None, None
    return float(np.median(leads)), float(np.min(leads))
