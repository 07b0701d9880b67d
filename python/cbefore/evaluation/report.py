"""Tables of an evaluation: text (terminal), markdown, JSON, and the per-flight CSV."""

from __future__ import annotations

import csv
import json
import os
from collections import Counter
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from cbefore.evaluation.metrics import FlightOutcome, MethodSummary
from cbefore.evaluation.runner import Evaluation, FlightInfo

__all__ = [
    "TABLE_COLUMNS",
    "flights_overview",
    "table_markdown",
    "table_rows",
    "table_text",
    "to_json",
    "write_per_flight_csv",
]

#: Column headers of the table (paper Table 4 plus lead time, attitude and flyaway).
TABLE_COLUMNS: tuple[str, ...] = (
    "method",
    "TP",
    "FN",
    "TN",
    "SysID FP",
    "early FP",
    "instant",
    "forecast error mean (std), s",
    "lead time median / min, s",
    "attitude at 1st warning median / p75, deg",
    "flyaway detected (early)",
    "flyaway lead median / min, s",
    "oscillation advisory, flights nominal / LOC",
    "SysID FP excl. re-classified",
)


def _f(x: float | None, d: int = 3) -> str:
    return "–" if x is None else f"{x:.{d}f}"


def table_rows(summaries: Sequence[MethodSummary]) -> list[list[str]]:
    """Cells of the table, one list per method."""
    rows = []
    for s in summaries:
        err = f"{_f(s.error_mean_s)} ({_f(s.error_std_s)})" if s.error_mean_s is not None else "–"
        lead = (
            f"{_f(s.lead_median_s, 2)} / {_f(s.lead_min_s, 2)}"
            if s.lead_median_s is not None
            else "–"
        )
        att = (
            f"{_f(s.attitude_median_deg, 1)} / {_f(s.attitude_p75_deg, 1)}"
            if s.attitude_median_deg is not None
            else "–"
        )
        fly = f"{s.flyaway_detected}/{s.n_flyaway} ({s.flyaway_early})" if s.n_flyaway else "–"
        fly_lead = (
            f"{_f(s.flyaway_lead_median_s, 2)} / {_f(s.flyaway_lead_min_s, 2)}"
            if s.flyaway_lead_median_s is not None
            else "–"
        )
        rows.append(
            [
                s.method + (f" ({s.skipped} skipped)" if s.skipped else ""),
                f"{s.tp}/{s.n_loc}",
                str(s.fn),
                f"{s.tn}/{s.n_nominal}",
                str(s.sysid_fp),
                str(s.early_fp),
                str(s.instant),
                err,
                lead,
                att,
                fly,
                fly_lead,
                f"{s.oscillation_nominal} / {s.oscillation_loc}" if s.has_advisory else "–",
                str(s.sysid_fp_excl_reclassified),
            ]
        )
    return rows


def table_text(summaries: Sequence[MethodSummary]) -> str:
    """Aligned plain-text table."""
    rows = [list(TABLE_COLUMNS), *table_rows(summaries)]
    widths = [max(len(r[i]) for r in rows) for i in range(len(TABLE_COLUMNS))]
    lines = []
    for j, r in enumerate(rows):
        cells = [r[0].ljust(widths[0])] + [
            c.rjust(w) for c, w in zip(r[1:], widths[1:], strict=True)
        ]
        lines.append("  ".join(cells))
        if j == 0:
            lines.append("  ".join("-" * w for w in widths))
    return "\n".join(lines)


def table_markdown(summaries: Sequence[MethodSummary]) -> str:
    """GitHub markdown table."""
    rows = table_rows(summaries)
    out = ["| " + " | ".join(TABLE_COLUMNS) + " |", "|" + "---|" * len(TABLE_COLUMNS)]
    out += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(out)


def _ranges(seeds: list[int]) -> str:
    if not seeds:
        return ""
    seeds = sorted(set(seeds))
    parts = []
    a = b = seeds[0]
    for s in seeds[1:]:
        if s == b + 1:
            b = s
            continue
        parts.append(f"{a}-{b}" if b > a else f"{a}")
        a = b = s
    parts.append(f"{a}-{b}" if b > a else f"{a}")
    return ", ".join(parts)


def flights_overview(flights: Sequence[FlightInfo]) -> list[str]:
    """Lines saying which flights were evaluated (category, scenario, seed ranges)."""
    by: dict[tuple[str, str], list[FlightInfo]] = {}
    for f in flights:
        by.setdefault((f.category, f.scenario or "-"), []).append(f)
    lines = []
    for (cat, scen), fl in sorted(by.items()):
        seeds = [f.seed for f in fl if f.seed is not None]
        src = Counter(f.label_source for f in fl)
        srcs = ", ".join(f"{k or '?'} {v}" for k, v in sorted(src.items()))
        line = f"  {cat:<8} {scen:<9} {len(fl):>4} flight(s)"
        if seeds:
            line += f", seeds {_ranges(seeds)}"
        line += f"; labels: {srcs}"
        if len(fl) <= 6:
            line += f" ({', '.join(f.name for f in fl)})"
        lines.append(line)
    return lines


def to_json(ev: Evaluation) -> dict[str, Any]:
    """JSON document of an evaluation."""
    return {
        "methods": [s.as_dict() for s in ev.summaries()],
        "profiles": [
            {"label": label, "name": p.name, "provenance": p.provenance}
            for label, p in ev.config.profiles
        ],
        "flights": [f.__dict__ for f in ev.flights],
        "notes": ev.notes,
        "warnings": ev.warnings,
    }


def write_per_flight_csv(outcomes: Sequence[FlightOutcome], path: str | os.PathLike[str]) -> None:
    """Every (flight, method) row with the numbers behind the table."""
    rows = [o.row() for o in outcomes]
    fields = list(FlightOutcome.__dataclass_fields__)
    with Path(path).open("w", newline="", encoding="utf-8") as fh:
        w = csv.DictWriter(fh, fieldnames=fields)
        w.writeheader()
        for r in rows:
            w.writerow({k: ("" if v is None else v) for k, v in r.items()})


def dumps(ev: Evaluation) -> str:
    """Indented JSON text."""
    return json.dumps(to_json(ev), indent=2)
