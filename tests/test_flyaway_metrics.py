"""Flyaway outcomes and lead at the first warning (cbefore.evaluation.flyaway), hand-computed."""

from __future__ import annotations

import pytest

from cbefore.evaluation import Warnings, classify, summarise, table_markdown, table_text
from cbefore.evaluation.flyaway import flyaway_leads, flyaway_outcome


def _fly(name: str, t: list[float], start: float | None = 5.0, label: float = 9.0) -> object:
    return classify(
        flight=name,
        method="m",
        category="flyaway",
        warnings=Warnings.of(t),
        flyaway_time_s=label,
        manoeuvre_start_s=start,
    )


def _rows() -> list:  # type: ignore[type-arg]
    return [
        _fly("A", [7.0, 6.0]),  # first warning 6.0 (unsorted input): lead 9 - 6 = 3
        _fly("B", [8.5]),  # lead 0.5
        _fly("C", [9.0]),  # at the label is not before it: missed
        _fly("D", [2.0, 6.0]),  # first warning before the onset: early, no lead
        _fly("E", []),  # missed
        _fly("F", [1.0], start=None, label=4.0),  # no onset label: every pre-label warning counts
    ]


def test_outcome_and_lead_per_flight() -> None:
    got = {o.flight: (o.outcome, o.lead_time_s) for o in _rows()}
    assert got == {
        "A": ("flyaway_detected", 3.0),
        "B": ("flyaway_detected", 0.5),
        "C": ("flyaway_missed", None),
        "D": ("flyaway_early", None),
        "E": ("flyaway_missed", None),
        "F": ("flyaway_detected", 3.0),
    }


def test_summary_leads_and_table_column() -> None:
    s = summarise(_rows(), "m")
    assert (s.n_flyaway, s.flyaway_detected, s.flyaway_early) == (6, 3, 1)
    # leads 3.0, 0.5, 3.0: median 3.0, min 0.5
    assert s.flyaway_lead_median_s == pytest.approx(3.0)
    assert s.flyaway_lead_min_s == pytest.approx(0.5)
    # LOC lead columns stay LOC-only
    assert s.lead_median_s is None and s.n_loc == 0
    assert "flyaway lead median / min, s" in table_text([s])
    md = table_markdown([s]).splitlines()
    assert md[2].endswith("| 3/6 (1) | 3.00 / 0.50 | – | 0 |")  # then the advisory columns


def test_no_detection_gives_no_lead() -> None:
    assert flyaway_leads([]) == (None, None)
    assert flyaway_outcome(None, 5.0, 9.0) == ("flyaway_missed", None)
    s = summarise([_fly("E", [])], "m")
    assert s.flyaway_lead_median_s is None
    assert table_markdown([s]).splitlines()[2].endswith("| 0/1 (0) | – | – | 0 |")


@pytest.mark.parametrize(
    ("loc", "flyaway", "want"),
    [
        (None, 12.0, "flyaway"),  # climbed away
        (8.0, None, "loc"),  # crashed before climbing away: LOC is the event to warn before
        (8.0, 12.0, "flyaway"),  # climbed away, then crashed
        (None, None, "nominal"),  # reached neither label
    ],
)
def test_flyaway_scenario_category_follows_its_labels(
    loc: float | None, flyaway: float | None, want: str
) -> None:
    from cbefore.evaluation.dataset import category_of
    from cbefore.labels import FlightLabels

    labels = FlightLabels(
        loc_time_s=loc,
        manoeuvre_start_s=5.0,
        scenario="flyaway",
        source="sidecar",
        flyaway_time_s=flyaway,
    )
    assert category_of(labels) == want
    # and the outcome is computed, not refused (evaluate raised ValueError on the crash case)
    out = classify(
        flight="x",
        method="m",
        category=want,
        warnings=Warnings.of([6.0]),
        loc_time_s=loc,
        flyaway_time_s=flyaway,
        manoeuvre_start_s=5.0,
    )
    assert out.outcome
