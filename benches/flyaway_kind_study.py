"""What tells a flyaway warning from a loss-of-control warning, at warning time (issue 17).

    python benches/flyaway_kind_study.py [--sim-only | --sitl-only]

For every warning of the monitor (the first warning of each flight, and every warning sample
until the event), what the daemon could know then:

* the vehicle's altitude above its commanded altitude and its climb rate, as ArduPilot and PX4
  send them over MAVLink (``NAV_CONTROLLER_OUTPUT.alt_error``, ``GLOBAL_POSITION_INT``): on the
  simulator the flight's own altitude and the pilot's hover altitude sampled at 10 Hz (the
  GLOBAL_POSITION_INT rate of the SITL tlogs); on the SITL tlogs their GLOBAL_POSITION_INT
  and the recorder's commanded altitude (the manifest's ``commanded_alt_m``: the tlogs do not
  carry NAV_CONTROLLER_OUTPUT);
* which of the profile's signal pairs carries the warning (the flyaway profile's lag-1-sample
  AR(2) pair against its 10 ms pair): each pair's mean posterior at the window that fired.

Simulator: the flyaway profile of docs/results/flyaway_profile.md (calibrated on yaw-LOC and
nominal flights only), calibration seeds 1000.. (to choose a rule) and held-out seeds 0..
(flyaway 0-19, yaw-LOC 0-49, nominal 0-23). SITL: the vibration set of data/sitl-flyaway and
the shared SITL LOC crashes, with the 3-signal C-BeFore profile of docs/results/sitl_flyaway.md.
Prints markdown tables (docs/results/flyaway_kind.md quotes them).
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from cbefore import Profile
from cbefore.calibration import calibrate
from cbefore.evaluation.baselines import cascade_warnings
from cbefore.evaluation.dataset import FlightSpec, find_flights, load_flight_file
from cbefore.flyaway_kind import (
    KindRule,
    VerticalTrack,
    recent_tilt,
    tlog_vertical_track,
    vertical_says_flyaway,
    warning_kind,
)
from cbefore.sim.flight import Flight, simulate
from cbefore.stream import run_stream

REPO = Path(__file__).resolve().parents[1]
PROFILES = REPO / "docs/results/flyaway_profile"
SITL = Path(__file__).resolve().parents[2] / "shared/data/sitl"  # ../shared, as in CI
SITL_NOMINAL = SITL / "ardupilot-copter-4.7dev-sitl-nominal-aggressive-1.tlog"
SITL_LOC = sorted(p for p in SITL.glob("*crash.tlog"))  # the LOC crashes and no-crash flights
SITL_MANIFEST = REPO / "docs/results/sitl_flyaway_manifest.json"
SITL_DATA = REPO / "data/sitl-flyaway"
POS_HZ = 10.0  # GLOBAL_POSITION_INT rate of the SITL tlogs


@dataclass
class Row:
    flight: str
    kind: str  # flyaway / yaw-LOC / nominal / control / altitude loss / LOC crash
    split: str
    t_warn: float | None  # first warning at or after the onset
    event_s: float | None  # flyaway label or LOC label
    above_m: float | None  # above the commanded altitude at the first warning
    climb_mps: float | None
    share: float | None  # oscillation signals' share of the fired window's posterior
    by_signals: bool = False  # at the first warning: the share says flyaway
    by_vertical: bool = False  # at the first warning: the vertical state says flyaway
    said: str | None = None  # warning_kind at the first warning
    said_any: str | None = None  # "flyaway" if any warning row before the event says so


def sample_track(f: Flight) -> VerticalTrack:
    """The flight's altitude as a 10 Hz position message carries it, the tilt as the
    ATTITUDE stream (every telemetry row)."""
    t = f.t_s
    ts = np.arange(t[0], t[-1], 1.0 / POS_HZ)
    a = np.interp(ts, t, f.altitude_m)
    climb = np.gradient(a, ts) if len(ts) > 1 else np.zeros_like(a)
    tilt = recent_tilt(t, np.maximum(np.abs(f.roll_deg), np.abs(f.pitch_deg)), ts)
    return VerticalTrack(ts, a - float(f.params["hover_alt_m"]), climb, tilt)


def score_flight(name, kind, split, log, prof, event_s, onset, track):  # type: ignore[no-untyped-def]
    res = run_stream(log, prof)
    rule = KindRule(prof)
    w = cascade_warnings(res)
    t = np.asarray(res.t)
    post = np.asarray(res.posterior)
    wp = np.asarray(res.window_probability)
    warn = np.isfinite(np.asarray(res.dt_loc_s))
    after = [float(x) for x in w.t_onset if onset is None or x >= onset]
    if not after:
        return Row(name, kind, split, None, event_s, None, None, None)
    tw = after[0]
    i = int(np.searchsorted(t, tw))
    v = track.at(tw)
    share = rule.share(post[i].tolist(), wp[i].tolist())
    said = warning_kind(share, v)
    end = event_s if event_s is not None else t[-1] + 1
    idx = np.flatnonzero(warn & (t >= tw) & (t < end))
    any_fly = any(
        rule.kind(post[j].tolist(), wp[j].tolist(), track.at(float(t[j]))) == "flyaway" for j in idx
    )
    return Row(name, kind, split, tw, event_s, None if v is None else v.above_target_m,
               None if v is None else v.climb_mps, share,
               warning_kind(share, None) == "flyaway", vertical_says_flyaway(v), said,
               "flyaway" if any_fly else said)  # fmt: skip


def sim_rows(plat: str) -> list[Row]:
    prof = Profile.from_json((PROFILES / f"{plat}_mix_l1w125m25_d50_l0.45.json").read_text())
    rows: list[Row] = []
    plan = [("flyaway", "cal", range(1000, 1010)), ("yaw-loc", "cal", range(1000, 1010)),
            ("flyaway", "held-out", range(20)), ("yaw-loc", "held-out", range(50)),
            ("nominal", "held-out", range(24))]  # fmt: skip
    for scen, split, seeds in plan:
        for s in seeds:
            f = simulate(scen, plat, s)
            ev = f.flyaway_time_s if scen == "flyaway" else f.loc_time_s
            if scen == "flyaway" and ev is None:
                ev = f.loc_time_s  # crashed before climbing 3 m: the crash is its event
            track = sample_track(f)
            kind = {"yaw-loc": "yaw-LOC"}.get(scen, scen)
            rows.append(score_flight(f"{plat}_{scen}_{s}", kind, split, f.to_log(), prof, ev,
                                     f.manoeuvre_start_s, track))  # fmt: skip
    return rows


def sitl_rows() -> list[Row]:
    cal = load_flight_file(FlightSpec(path=str(SITL_NOMINAL)))
    prof = calibrate([fl.log for fl in cal], preset="cinego", layout="ardupilot-quadplus",
                     rate_hz=200, signals=["u_p", "u_q", "u_r"], name="sitl 3sig").profile  # fmt: skip
    doc = json.loads(SITL_MANIFEST.read_text(encoding="utf-8"))
    meta = {Path(f["file"]).name: f for f in doc["flights"]}
    rows: list[Row] = []
    for spec in find_flights(SITL_MANIFEST, SITL_DATA):
        for fl in load_flight_file(spec):
            m = meta[Path(fl.name).name]
            lab = fl.labels
            kind = ("flyaway" if lab.flyaway_time_s is not None else
                    "altitude loss" if "loss" in m["outcome"] else "control")  # fmt: skip
            track = tlog_vertical_track(fl.log, m["commanded_alt_m"])
            rows.append(score_flight(Path(fl.name).stem, kind, m["split"], fl.log, prof,
                                     lab.flyaway_time_s, lab.manoeuvre_start_s, track))  # fmt: skip
    for p in SITL_LOC:
        for fl in load_flight_file(FlightSpec(path=str(p))):
            track = tlog_vertical_track(fl.log, None)
            lab = fl.labels
            kind = "LOC crash" if lab.loc_time_s is not None else "oscillation, no crash"
            rows.append(score_flight(p.stem, kind, "shared", fl.log, prof, lab.loc_time_s,
                                     lab.manoeuvre_start_s, track))  # fmt: skip
    return rows


def _f(x: float | None, d: int = 2) -> str:
    return "–" if x is None else f"{x:.{d}f}"


def group_stats(rows: Sequence[Row]) -> None:
    """Per (kind, split): median and range of each quantity at the first warning."""
    print("| true kind | split | warned | oscillation share median [min, max] | above "
          "commanded, m, median [min, max] | climb, m/s, median [min, max] |")  # fmt: skip
    print("|---|---|---|---|---|---|")

    def rng(xs: list[float | None]) -> str:
        v = [x for x in xs if x is not None and np.isfinite(x)]
        return f"{np.median(v):.2f} [{min(v):.2f}, {max(v):.2f}]" if v else "–"

    for kind, split in sorted({(r.kind, r.split) for r in rows}):
        w = [r for r in rows if (r.kind, r.split) == (kind, split) and r.t_warn is not None]
        n = sum((r.kind, r.split) == (kind, split) for r in rows)
        print(
            f"| {kind} | {split} | {len(w)}/{n} | {rng([r.share for r in w])} | "
            f"{rng([r.above_m for r in w])} | {rng([r.climb_mps for r in w])} |"
        )


def table(rows: Sequence[Row]) -> None:
    print("| flight | kind | split | first warning, s | event, s | above commanded, m | climb, "
          "m/s | oscillation share | said at 1st warning | said before the event |")  # fmt: skip
    print("|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r.flight} | {r.kind} | {r.split} | {_f(r.t_warn)} | {_f(r.event_s)} | "
              f"{_f(r.above_m)} | {_f(r.climb_mps)} | {_f(r.share)} | {r.said or '–'} | "
              f"{r.said_any or '–'} |")  # fmt: skip


def confusion(rows: Sequence[Row], title: str) -> None:
    print(
        f"\n{title}: warned flights (first warning at/after the onset and before the event) "
        "by what the rule said at the first warning / at any warning sample before the event"
    )
    print("| true kind | split | warned | said flyaway (1st) | said LOC (1st) | of which by "
          "signals / by vertical state | said flyaway (any warning row before the event) | "
          "not warned |")  # fmt: skip
    print("|---|---|---|---|---|---|---|---|")
    keys = sorted({(r.kind, r.split) for r in rows})
    for kind, split in keys:
        rs = [r for r in rows if r.kind == kind and r.split == split]
        w = [r for r in rs if r.t_warn is not None and (r.event_s is None or r.t_warn < r.event_s)]
        fly1 = sum(r.said == "flyaway" for r in w)
        anyf = sum(r.said_any == "flyaway" for r in w)
        sig = sum(r.by_signals for r in w)
        ver = sum(r.by_vertical for r in w)
        print(
            f"| {kind} | {split} | {len(w)}/{len(rs)} | {fly1} | {len(w) - fly1} | "
            f"{sig} / {ver} | {anyf} | {len(rs) - len(w)} |"
        )


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sim-only", action="store_true")
    ap.add_argument("--sitl-only", action="store_true")
    ap.add_argument("--platforms", default="cinego,datacan75")
    a = ap.parse_args(argv)
    print("# Flyaway or LOC: the kind of a warning (issue 17)\n")
    print(
        "Generated by `python benches/flyaway_kind_study.py` (do not edit by hand); the rule "
        "is `cbefore.flyaway_kind` (docs/algorithm.md section 12). Simulator: the flyaway "
        "profile of docs/results/flyaway_profile.md, vertical state from the flight's own "
        "altitude and attitude at 10 Hz. SITL: the 3-signal C-BeFore profile calibrated on "
        "the SITL nominal flight, vertical state from the tlogs' GLOBAL_POSITION_INT (the "
        "autopilot's EKF estimate) with the recorder's commanded altitude."
    )
    if not a.sitl_only:
        for plat in a.platforms.split(","):
            rows = sim_rows(plat)
            print(f"\n## Simulator, {plat}\n")
            group_stats(rows)
            confusion(rows, f"{plat}")
            wrong = [r for r in rows if r.said_any is not None
                     and (r.said_any == "flyaway") != (r.kind == "flyaway")]  # fmt: skip
            if wrong:
                print("\nMisclassified (some warning row before the event says the other kind):\n")
                table(wrong)
    if not a.sim_only:
        rows = sitl_rows()
        print("\n## ArduCopter SITL\n")
        table(rows)
        confusion(rows, "SITL")
    return 0


if __name__ == "__main__":
    sys.exit(main())
