"""The bounded-oscillation advisory's parameters, measured on the ArduPilot SITL set.

    python benches/oscillation_advisory.py [--profiles /tmp/cbefore-reference]
                                           [--out docs/results/oscillation_advisory.md]

For each flight of ``docs/results/sitl_manifest.json`` (the SITL profiles of
``benches/reference_result.py --only-sitl``, calibrated on ``nominal-aggressive-1`` only), it
reports the times that decide the rule (docs/algorithm.md section 14): when the rotor-speed
amplitude ``A`` first reaches ``amplitude_on`` in flight, when the tilt first exceeds 60 deg,
the LOC label and the first LOC warning without the advisory. Then, for a grid of
``trigger_s``, the whole SITL evaluation (``cbefore.evaluation.evaluate``, the command's code)
with that value: TP and lead (LOC flights), SysID FP counted both ways (every LOC warning, and
without those re-classified as an advisory), and the flights with an advisory.

These flights are the only recorded bounded oscillations, so the default ``trigger_s`` was
chosen on them: it is not a held-out result (the live SITL ``p1filt`` recipe is the check that
was not used to choose it).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from cbefore._core import Profile
from cbefore.evaluation import EvalConfig, evaluate
from cbefore.evaluation.dataset import find_flights, load_flight_file
from cbefore.stream import run_stream

REPO = Path(__file__).resolve().parents[1]
MANIFEST = REPO / "docs" / "results" / "sitl_manifest.json"
DATA_ROOT = Path(__file__).resolve().parents[2] / "shared/data/sitl"  # ../shared, as in CI
TRIGGERS_S = (0.5, 1.0, 1.25, 1.5, 2.0, 2.5, 3.0)
TILT_LIMIT_DEG = 60.0


def with_oscillation(profile: Profile, **overrides: float | bool) -> Profile:
    """``profile`` with its advisory parameters changed (the profile JSON's ``oscillation``)."""
    doc = json.loads(profile.to_json())
    osc = dict(doc["config"].get("oscillation", {}))
    if not osc:
        # the defaults, spelled out from the core's own (a profile leaves them out)
        osc = dict(
            enabled=True,
            window_s=1.0,
            amplitude_on=0.5,
            amplitude_off=0.3,
            trigger_s=1.5,
            release_s=0.5,
            max_tilt_deg=60.0,
        )
    osc.update(overrides)
    doc["config"]["oscillation"] = osc
    return Profile.from_json(json.dumps(doc))


def first_time(t: np.ndarray, cond: np.ndarray) -> float | None:
    """The first ``t`` where ``cond`` holds (None: never)."""
    i = np.flatnonzero(cond)
    return float(t[i[0]]) if i.size else None


def _fmt(x: float | None) -> str:
    return "–" if x is None else f"{x:.2f}"


def timing_rows(profile: Profile) -> list[str]:
    """One markdown row per flight: the times that decide the rule."""
    off = with_oscillation(profile, enabled=False)
    rows = []
    for spec in find_flights(MANIFEST, data_root=DATA_ROOT):
        for fl in load_flight_file(spec):
            res = run_stream(fl.log, off)
            flying = np.isin(res.state, [2, 3, 4])  # nominal, forecast, loc: windows running
            t = res.t
            a_on = first_time(t, flying & (res.oscillation_amplitude >= 0.5))
            assert fl.log.attitude is not None
            at, roll, pitch = fl.log.attitude
            tilt = np.maximum(np.abs(roll), np.abs(pitch))
            t60 = first_time(np.asarray(at), tilt > TILT_LIMIT_DEG)
            warn = first_time(t, np.isfinite(res.dt_loc_s))
            loc = fl.labels.loc_time_s
            gap = None if a_on is None or t60 is None else t60 - a_on
            span = "–"
            if a_on is not None:
                run = flying & (res.oscillation_amplitude >= 0.5)
                span = f"{np.count_nonzero(run) / off.sample_rate_hz:.1f}"
            rows.append(
                f"| {fl.name.removeprefix('ardupilot-copter-4.7dev-sitl-')} | {_fmt(a_on)} | "
                f"{span} | {_fmt(t60)} | {_fmt(gap)} | {_fmt(loc)} | {_fmt(warn)} |"
            )
    return rows


def grid_rows(profiles: dict[str, Profile], jobs: int) -> list[str]:
    """One markdown row per (profile, trigger_s): the SITL evaluation with that trigger."""
    rows = []
    for label, prof in profiles.items():
        for trig in (None, *TRIGGERS_S):
            p = with_oscillation(prof, enabled=False) if trig is None else prof
            if trig is not None:
                p = with_oscillation(prof, trigger_s=trig)
            cfg = EvalConfig(profiles=((label, p),))
            ev = evaluate(find_flights(MANIFEST, data_root=DATA_ROOT), cfg, jobs=jobs)
            s = ev.summaries()[0]
            lead = "–" if s.lead_min_s is None else f"{s.lead_median_s:.2f} / {s.lead_min_s:.2f}"
            name = "advisory off" if trig is None else f"trigger_s {trig:g}"
            rows.append(
                f"| {label} | {name} | {s.tp}/{s.n_loc} | {lead} | {s.sysid_fp} | "
                f"{s.sysid_fp_excl_reclassified} | {s.oscillation_nominal} / "
                f"{s.oscillation_loc} |"
            )
    return rows


def main() -> int:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--profiles", type=Path, default=Path("/tmp/cbefore-reference"))
    ap.add_argument(
        "--out", type=Path, default=REPO / "docs" / "results" / "oscillation_advisory.md"
    )
    ap.add_argument("--jobs", type=int, default=2)
    args = ap.parse_args()
    profiles = {
        k: Profile.from_json((args.profiles / f"sitl_profile_{k}_assumed.json").read_text())
        for k in ("2sig", "3sig")
    }
    lines = [
        "# Bounded-oscillation advisory on the ArduPilot SITL set",
        "",
        "Made by `python benches/oscillation_advisory.py` (module doc: what it measures). "
        "Rule and parameters: docs/algorithm.md section 14. Times in s on each log's `t_s` "
        "clock. These are the flights `trigger_s` was chosen on: not held out.",
        "",
        "## What decides the rule (2sig profile, advisory off)",
        "",
        "`A >= 0.5` first: the rotor-speed amplitude relative to the collective reaches 0.5 "
        "while the windows run; its duration: the time with `A >= 0.5` in all. Tilt > 60: the "
        "first attitude sample beyond 60 deg. First LOC warning: without the advisory.",
        "",
        "| flight | `A >= 0.5` first | `A >= 0.5` for, s | tilt > 60 deg first | "
        "tilt > 60 minus `A >= 0.5` | LOC label | first LOC warning |",
        "|---|---|---|---|---|---|---|",
        *timing_rows(profiles["2sig"]),
        "",
        "## The SITL evaluation per `trigger_s` (other parameters at their defaults)",
        "",
        "SysID FP counts every LOC warning on a nominal flight, also one that later turned "
        "into the advisory; the next column leaves out flights whose every LOC warning did.",
        "",
        "| profile | advisory | TP | lead median / min, s | SysID FP | "
        "SysID FP excl. re-classified | advisory flights nominal / LOC |",
        "|---|---|---|---|---|---|---|",
        *grid_rows(profiles, args.jobs),
        "",
    ]
    args.out.write_text("\n".join(lines), encoding="utf-8")
    print(args.out.read_text(encoding="utf-8"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
