"""A profile that catches the simulator's flyaways without flyaway data (issue 17, first Done-when).

    python benches/flyaway_profile.py [--data /tmp/cbefore-study] [--work /tmp/flyprof]
                                      [--out docs/results/flyaway_profile.md]

Where the idea comes from, stated plainly: ``benches/flyaway_study.py`` (docs/algorithm.md
section 12) looked at the flyaways of the *calibration* seeds 1000-1009 and found that the
AR(2) root modulus of u_p / u_q at a lag of ONE sample (2 ms at 500 Hz) crosses its nominal
99.9th percentile before every one of them, while AC1 and AR(2) at 10 ms do not. So the
candidate family below (every candidate holds a lag-1-sample AR(2) pair) was chosen from
calibration-seed flyaways; no flyaway flight is used to calibrate or select anything here.

Per platform (cinego, datacan75), with the study's data sets (``cbefore dataset``, csv):

* ``cal`` (seeds 1000.., yaw-LOC + nominal, no flyaway): every candidate's references
  (nominal: every finite E_k while the gate is open, :func:`cbefore.calibration.calibrate`;
  LOC: the assumed AR(2) reference, ``Indicator::assumed_loc_range``);
* ``select`` (seeds 2000.., yaw-LOC + nominal, no flyaway): the selection (rule below);
* held out: ``eval`` (seeds 0.., 50 yaw-LOC, 24 nominal, 4 flyaways) plus ``fly`` (flyaway
  seeds 4..19, made here with ``cbefore dataset --flyaway 16 --seed-start 4``), disjoint from
  the seeds 1000-1009 the flyaway study looked at.

A candidate is one or more *components* (a signal pair with one indicator and detrend), stacked
into one profile (eq. 7: the mean of the per-signal posteriors); a mixed profile is composed
from the calibrated components' profile JSON (config signals and references concatenated, one
set of detector windows and one lambda), validated by the core on load.

Selection rule (the one of benches/recommend.py, on ``select`` only): feasible = SysID FP <= 10 %
and early FP <= 2 % on both platforms; among the feasible (else the smallest summed excess) the
highest worse-platform TP rate, then the longer worse-platform median lead, then the smaller
worse-platform |mean forecast error|.

Output: per candidate and platform, held out: yaw-LOC TP, early FP, SysID FP, flyaways detected
before the label / n (median lead), forecast error; the cross-platform rows (calibrated on one
platform, applied unchanged to the other); printed and written as markdown. The profiles are
written next to it (``docs/results/flyaway_profile/``) so ``cbefore evaluate`` reproduces a row.
"""

from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from cbefore import Profile
from cbefore.calibration import calibrate
from cbefore.errors import CbeforeError
from cbefore.evaluation.baselines import cascade_warnings
from cbefore.evaluation.dataset import FlightSpec, LoadedFlight, find_flights, load_flight_file
from cbefore.evaluation.metrics import FlightOutcome, MethodSummary, classify, summarise
from cbefore.stream import run_stream

REPO = Path(__file__).resolve().parents[1]
PLATFORMS = ("cinego", "datacan75")
LAYOUT = "betaflight-quadx"
MAX_SYSID_FP, MAX_EARLY_FP = 0.10, 0.02
FLY_SEED_START, FLY_N = 4, 16


@dataclass(frozen=True)
class Component:
    """A signal pair with one indicator (AR(2) window and lag in seconds) and detrend (samples
    at 500 Hz)."""

    key: str
    window_s: float
    lag_s: float
    detrend: int
    signals: tuple[str, ...] = ("u_p", "u_q")


@dataclass(frozen=True)
class Candidate:
    key: str
    components: tuple[Component, ...]
    windows: tuple[int, int, int]
    lam: float

    @property
    def label(self) -> str:
        parts = [f"{'+'.join(c.signals)} ar2:{c.window_s:g}:{c.lag_s:g} MA {c.detrend}"
                 for c in self.components]  # fmt: skip
        return " & ".join(parts) + f", D {':'.join(map(str, self.windows))}, lambda {self.lam:g}"


#: issue 12's recommendation in the study branch (u_p,u_q AR(2) 1.5 s at 10 ms, MA 50): the
#: yaw-LOC component, and the reference row that does not see the flyaways.
A10 = Component("a10", 1.5, 0.01, 50)
#: One sample at 500 Hz (at another rate a lag-1 component keeps one sample).
L1_LAG_S = 0.002
#: Lag-1-sample components (the flyaway study's indicator), windows 0.5 and 1.25 s.
L1 = {
    "l1w125m25": Component("l1w125m25", 1.25, L1_LAG_S, 25),
    "l1w05m25": Component("l1w05m25", 0.5, L1_LAG_S, 25),
    "l1w125m50": Component("l1w125m50", 1.25, L1_LAG_S, 50),
}
WINDOWS = ((50, 150, 250), (100, 250, 500))


#: Key of the reference row (issue 12's AR(2) profile without a lag-1 component): scored, shown,
#: never selected (it is not of the candidate family).
REF = "ref10"


def candidates() -> list[Candidate]:
    """The reference row, the lag-1 pairs alone, and the mixed four-signal stacks. With eq. 7's
    mean over four posteriors, one pair alone at posterior ~1 gives ~0.5, so the mixed
    profiles' lambda is at or below 0.5 (either pair can warn)."""
    out = [Candidate(REF, (A10,), WINDOWS[0], 0.88)]
    for c in L1.values():
        out.append(Candidate(c.key, (c,), WINDOWS[0], 0.88))
    for c in L1.values():
        for win in WINDOWS:
            for lam in (0.4, 0.45, 0.5):
                out.append(Candidate(f"mix_{c.key}_d{win[0]}_l{lam:g}", (A10, c), win, lam))
    return out


def load(folder: Path) -> list[LoadedFlight]:
    out: list[LoadedFlight] = []
    for spec in find_flights(folder):
        out.extend(load_flight_file(spec))
    return out


def component_profile(
    c: Component, preset: str, cal: Sequence[LoadedFlight], *, layout: str = LAYOUT,
    rate_hz: float | None = None,
) -> Profile:  # fmt: skip
    """Nominal reference from ``cal``'s nominal flights, the assumed AR(2) LOC reference. At
    another rate the detrend keeps its duration and a lag-1 component keeps one sample."""
    nominal = [fl.log for fl in cal if fl.category == "nominal"]
    scale = (rate_hz or 500.0) / 500.0
    lag_s = c.lag_s if c.lag_s != L1_LAG_S or rate_hz is None else 1.0 / rate_hz
    return calibrate(
        nominal,
        preset=preset,
        layout=layout,
        rate_hz=rate_hz,
        signals=list(c.signals),
        detrend_window=max(2, round(c.detrend * scale)),
        indicator="ar2",
        ar2_window_s=c.window_s,
        ar2_lag_s=lag_s,
        refuse_overlap=True,
        name=f"{preset} {c.key}",
    ).profile


def compose(parts: Sequence[Profile], cand: Candidate, plat: str, scale: float = 1.0) -> Profile:
    """One profile stacking every component's signals (config and references concatenated);
    detector windows ``cand.windows`` (samples at 500 Hz) times ``scale``."""
    docs = [json.loads(p.to_json()) for p in parts]
    out = docs[0]
    for d in docs[1:]:
        out["config"]["signals"] += d["config"]["signals"]
        out["references"] += d["references"]
    out["config"]["detector_windows"] = [max(2, round(w * scale)) for w in cand.windows]
    out["config"]["threshold"] = cand.lam
    out["name"] = f"flyaway_profile {plat} {cand.key}"
    out["provenance"] = " | ".join(d["provenance"] for d in docs)
    return Profile.from_json(json.dumps(out))


def score(
    prof: Profile, flights: Sequence[LoadedFlight]
) -> tuple[MethodSummary, list[FlightOutcome]]:
    outs: list[FlightOutcome] = []
    for fl in flights:
        try:
            res = run_stream(fl.log, prof)
        except CbeforeError as e:
            outs.append(FlightOutcome(fl.name, "m", fl.category, "skipped", note=str(e)))
            continue
        lab = fl.labels
        # A flyaway-scenario flight that crashes before it climbs 3 m has no flyaway label;
        # its event is the crash (LOC label), so "before the label" means before that.
        target = lab.flyaway_time_s
        if fl.category == "flyaway" and target is None:
            target = lab.loc_time_s
        outs.append(classify(flight=fl.name, method="m", category=fl.category,
                             warnings=cascade_warnings(res), loc_time_s=lab.loc_time_s,
                             manoeuvre_start_s=lab.manoeuvre_start_s,
                             flyaway_time_s=target))  # fmt: skip
    return summarise(outs, "m"), outs


def rates(s: MethodSummary) -> tuple[float, float, float]:
    tp = s.tp / s.n_loc if s.n_loc else 0.0
    return tp, s.sysid_fp / max(s.n_nominal, 1), s.early_fp / max(s.n_loc, 1)


def select_key(per_plat: Sequence[MethodSummary]) -> tuple[float, ...]:
    excess = 0.0
    for s in per_plat:
        _, sys_fp, early = rates(s)
        excess += max(0.0, sys_fp - MAX_SYSID_FP) + max(0.0, early - MAX_EARLY_FP)
    tp = min(rates(s)[0] for s in per_plat)
    lead = min((s.lead_median_s if s.lead_median_s is not None else -math.inf) for s in per_plat)
    err = max((abs(s.error_mean_s) if s.error_mean_s is not None else math.inf) for s in per_plat)
    return (0.0 if excess <= 1e-12 else 1.0, excess, -tp, -lead, err)


def ensure_fly(work: Path, plat: str) -> Path:
    d = work / f"{plat}_fly"
    if not (d / "manifest.json").exists():
        subprocess.run(["cbefore", "dataset", "-o", str(d), "--platform", plat, "--loc", "0",
                        "--nominal", "0", "--flyaway", str(FLY_N), "--seed-start",
                        str(FLY_SEED_START), "--format", "csv", "--jobs", "1",
                        "--no-progress"], check=True)  # fmt: skip
    return d


def notes(best: Candidate, rows: dict[tuple[str, str], list[FlightOutcome]],
          sets: dict[str, dict[str, list[LoadedFlight]]]) -> list[str]:  # fmt: skip
    """Findings; the facts that the tables do not show directly are computed here."""

    def warned(key: str, plat: str) -> tuple[set[str], set[str]]:
        rr = rows[(key, plat)]
        return ({r.flight for r in rr if r.outcome == "SysID_FP"},
                {r.flight for r in rr if r.outcome == "TP"})  # fmt: skip

    same = [warned(REF, p) == warned(best.key, p) for p in PLATFORMS]
    crash_only = {p: sum(fl.category == "flyaway" and fl.labels.flyaway_time_s is None
                         for fl in sets[p]["held"]) for p in PLATFORMS}  # fmt: skip
    return [
        "* **The lag-1 pair sees the flyaways and nothing else.** Alone it warns on no yaw-LOC "
        "and no nominal flight and before every held-out flyaway; the 10 ms pair alone (issue "
        "12's AR(2) profile) misses every flyaway. Stacked at about half the lambda, either "
        "pair can warn: the yaw-LOC and nominal outcomes of the selected profile are "
        + (
            "the same flights as the reference's on both platforms (same TPs, same SysID FPs)"
            if all(same)
            else "NOT the same flights as the reference's on "
            + ", ".join(p for p, ok in zip(PLATFORMS, same, strict=True) if not ok)
        )
        + ", and the flyaways are added. At lambda 0.5 the stack needs both pairs together "
        "and misses nearly everything.",
        "* **Selection cannot tell the lag-1 variants apart**: on `select` (yaw-LOC and "
        "nominal only) the lag-1 posteriors stay near 0, so the window (0.5 / 1.25 s) and "
        "detrend (MA 25 / 50) of that pair give identical rows; the tie goes to the first "
        "listed (1.25 s, the flyaway study's window). Held out they differ only in the "
        "flyaway lead, by about 0.1 s.",
        "* **Not met: issue 12's SysID FP on CineGo.** 7/24 held-out CineGo nominal flights "
        "warn, with and without the lag-1 pair: they come from the 10 ms pair, whose `select` "
        "score (1/19) did not predict it. The flyaway part should carry over to whichever yaw-LOC "
        "pair issue 12 ends up recommending (the lag-1 pair alone carries the flyaways; "
        "with the lag-1 posteriors near 0, the yaw pair warns where it would alone at twice "
        "the lambda, 0.90 for 0.45); re-run with that one (`A10`) to check.",
        "* **Flyaway-scenario flights that crash before climbing 3 m** (no flyaway label: "
        + ", ".join(f"{p} {crash_only[p]}" for p in PLATFORMS)
        + " of 20) count with their crash (LOC label) as the event to warn before; the other "
        "flyaways with their flyaway label. `cbefore evaluate` raises on such a flight "
        "(`classify`: a flyaway flight needs flyaway_time_s), hence this bench scores with "
        "the same functions directly.",
        "* n is small (20 flyaways, 24 nominal, 50 yaw-LOC per platform, one simulator): "
        "20/20 bounds the held-out miss rate only loosely (one-sided 95 % upper bound ~14 %).",
        "* **Reproduce a row with the CLI** (the eval part; the 16 extra flyaways are "
        "`cbefore dataset -o DIR --platform P --loc 0 --nominal 0 --flyaway 16 --seed-start "
        "4 --format csv`): `cbefore evaluate /tmp/cbefore-study/cinego/eval --profile "
        f"selected=docs/results/flyaway_profile/cinego_{best.key}.json --profile "
        "ref=docs/results/flyaway_profile/cinego_ref10.json` (TP, SysID FP and the 4 eval "
        "flyaways as above).",
    ]


def _f(x: float | None, d: int = 2) -> str:
    return "–" if x is None else f"{x:.{d}f}"


def row_cells(s: MethodSummary) -> list[str]:
    """TP, early FP, SysID FP, flyaways before the label / n (median lead), forecast error."""
    err = "–" if s.error_mean_s is None else f"{s.error_mean_s:+.2f} ({_f(s.error_std_s)})"
    fly = f"{s.flyaway_detected}/{s.n_flyaway}"
    if s.flyaway_lead_median_s is not None:
        fly += f" ({_f(s.flyaway_lead_median_s)} s)"
    if s.flyaway_early:
        fly += f", {s.flyaway_early} early"
    return [f"{s.tp}/{s.n_loc}", str(s.early_fp), f"{s.sysid_fp}/{s.n_nominal}", fly, err,
            _f(s.lead_median_s)]  # fmt: skip


def goals_met(per: Sequence[MethodSummary]) -> str:
    """issue 17's flyaway goal and issue 12's false-alarm goals, on every platform given."""
    miss = []
    for s in per:
        tp, sys_fp, early = rates(s)
        if tp < 0.98:
            miss.append("TP")
        if early > MAX_EARLY_FP:
            miss.append("early FP")
        if sys_fp > MAX_SYSID_FP:
            miss.append("SysID FP")
        if s.n_flyaway and s.flyaway_detected / s.n_flyaway < 0.9:
            miss.append("flyaway")
    return "yes" if not miss else "no: " + ", ".join(sorted(set(miss)))


HEAD = ("| candidate | platform | yaw-LOC TP | early FP | SysID FP | flyaways before label (median "
        "lead) | forecast error mean (std), s | LOC lead median, s |\n|---|---|---|---|---|---|---|---|")  # fmt: skip


SITL_NOMINAL = (
    Path(__file__).resolve().parents[2]
    / "shared/data/sitl"
    / "ardupilot-copter-4.7dev-sitl-nominal-aggressive-1.tlog"
)  # ../shared beside the checkout
SITL_MANIFEST = REPO / "docs/results/sitl_flyaway_manifest.json"
SITL_DATA = REPO / "data/sitl-flyaway"
SITL_LAYOUT, SITL_RATE = "ardupilot-quadplus", 200.0


def sitl_rows(cands: Sequence[Candidate]) -> list[str]:
    """The recorded ArduCopter SITL vibration set at 200 Hz (as benches/sitl_flyaway.py score:
    CineGo preset, calibrated on the shared SITL nominal-aggressive-1 flight only), one line
    per (flight, candidate): the first warning and whether it came before the flyaway label."""
    cal = load_flight_file(FlightSpec(path=str(SITL_NOMINAL)))
    flights = [fl for spec in find_flights(SITL_MANIFEST, SITL_DATA)
               for fl in load_flight_file(spec)]  # fmt: skip
    doc = json.loads(SITL_MANIFEST.read_text(encoding="utf-8"))
    meta = {Path(f["file"]).name: f for f in doc["flights"]}
    lines = ["| flight | outcome (manifest) | onset, s | flyaway label, s | "
             + " | ".join(f"{c.label}: first warning before; after the onset, s" for c in cands)
             + " |",
             "|---|---|---|---|" + "---|" * len(cands)]  # fmt: skip
    warns: dict[str, list[list[float]]] = {}
    for c in cands:
        parts = [component_profile(k, "cinego", cal, layout=SITL_LAYOUT, rate_hz=SITL_RATE)
                 for k in c.components]  # fmt: skip
        prof = compose(parts, c, "sitl", SITL_RATE / 500.0)
        print(f"sitl {c.key}: {prof.signals} windows {prof.detector_windows}", flush=True)
        for fl in flights:
            w = cascade_warnings(run_stream(fl.log, prof))
            warns.setdefault(fl.name, []).append(sorted(float(t) for t in w.t_onset))
    # per candidate: flyaways warned in [onset, label), flights warned before the onset, other
    # flights warned after the onset
    summary = {c.key: [0, 0, 0] for c in cands}
    n_fly = 0
    for fl in flights:
        m = meta[Path(fl.name).name]
        fly_t, onset = fl.labels.flyaway_time_s, fl.labels.manoeuvre_start_s
        assert onset is not None
        n_fly += fly_t is not None
        cells = []
        for c, ts in zip(cands, warns[fl.name], strict=True):
            pre = [t for t in ts if t < onset]
            post = [t for t in ts if t >= onset]
            cell = f"{pre[0]:.2f}" if pre else "–"
            summary[c.key][1] += bool(pre)
            if post and fly_t is not None and post[0] < fly_t:
                summary[c.key][0] += 1
                cell += f"; {post[0]:.2f} ({fly_t - post[0]:.2f} s before)"
            elif post:
                summary[c.key][2] += fly_t is None
                cell += f"; {post[0]:.2f}"
            else:
                cell += "; –"
            cells.append(cell)
        lines.append(f"| {Path(fl.name).stem} | {m['outcome']} | {onset:.2f} "
                     f"| {_f(fly_t)} | " + " | ".join(cells) + " |")  # fmt: skip
    n_other = len(flights) - n_fly
    lines += ["", "| candidate | flyaways: a warning in [onset, label) | flights with a warning "
              "before the onset (vibration-free flight: false alarms) | non-flyaway flights with "
              "a warning after the onset |", "|---|---|---|---|"]  # fmt: skip
    for c in cands:
        det, pre_n, other = summary[c.key]
        lines.append(f"| {c.label} | {det}/{n_fly} | {pre_n}/{len(flights)} | {other}/{n_other} |")
    return lines


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", type=Path, default=Path("/tmp/cbefore-study"))
    ap.add_argument("--work", type=Path, default=Path("/tmp/flyprof"))
    ap.add_argument("--out", type=Path, default=REPO / "docs/results/flyaway_profile.md")
    ap.add_argument("--only", default="", help="comma-separated candidate keys (debug)")
    ap.add_argument("--no-sitl", action="store_true", help="skip the SITL vibration set")
    args = ap.parse_args(argv)
    args.work.mkdir(parents=True, exist_ok=True)
    prof_dir = args.out.with_suffix("")
    prof_dir.mkdir(parents=True, exist_ok=True)
    cands = candidates()
    if args.only:
        cands = [c for c in cands if c.key in args.only.split(",") or c.key == REF]
    sets: dict[str, dict[str, list[LoadedFlight]]] = {}
    for plat in PLATFORMS:
        sets[plat] = {
            "cal": load(args.data / plat / "cal"),
            "select": load(args.data / plat / "select"),
            "held": load(args.data / plat / "eval") + load(ensure_fly(args.work, plat)),
        }
        assert not any(fl.category == "flyaway" for k in ("cal", "select")
                       for fl in sets[plat][k]), "flyaway flight in a calibration split"  # fmt: skip
        print(plat, {k: len(v) for k, v in sets[plat].items()}, flush=True)
    comps: dict[tuple[str, str], Profile] = {}
    profiles: dict[tuple[str, str], Profile] = {}
    select: dict[str, list[MethodSummary]] = {}
    for cand in cands:
        per = []
        for plat in PLATFORMS:
            parts = []
            for c in cand.components:
                if (plat, c.key) not in comps:
                    comps[(plat, c.key)] = component_profile(c, plat, sets[plat]["cal"])
                parts.append(comps[(plat, c.key)])
            profiles[(plat, cand.key)] = compose(parts, cand, plat)
            per.append(score(profiles[(plat, cand.key)], sets[plat]["select"])[0])
        select[cand.key] = per
        print(f"select {cand.key}: " + " | ".join(" ".join(row_cells(s)) for s in per), flush=True)
    family = [c for c in cands if c.key != REF]
    ranked = sorted(family, key=lambda c: select_key(select[c.key]))
    best = ranked[0]
    print(f"selected: {best.key} ({best.label})", flush=True)
    held: dict[tuple[str, str, str], MethodSummary] = {}
    rows: dict[tuple[str, str], list[FlightOutcome]] = {}
    for cand in cands:
        for plat in PLATFORMS:
            summ, rows[(cand.key, plat)] = score(profiles[(plat, cand.key)], sets[plat]["held"])
            held[(cand.key, plat, plat)] = summ
    for key in (REF, best.key):
        for src, dst in (PLATFORMS, PLATFORMS[::-1]):
            held[(key, src, dst)] = score(profiles[(src, key)], sets[dst]["held"])[0]
    for plat in PLATFORMS:
        for key in (REF, best.key):
            path = prof_dir / f"{plat}_{key}.json"
            path.write_text(profiles[(plat, key)].to_json() + "\n", encoding="utf-8")
    by_key = {c.key: c for c in cands}
    sitl = [] if args.no_sitl else sitl_rows([by_key[REF], best])
    md = render(cands, best, select, held, sets, sitl, notes(best, rows, sets))
    args.out.write_text(md, encoding="utf-8")
    print(md)
    return 0


def render(cands: Sequence[Candidate], best: Candidate, select: dict[str, list[MethodSummary]],
           held: dict[tuple[str, str, str], MethodSummary],
           sets: dict[str, dict[str, list[LoadedFlight]]], sitl: Sequence[str],
           how: Sequence[str]) -> str:  # fmt: skip
    n = {p: {k: len(v) for k, v in sets[p].items()} for p in PLATFORMS}
    lines = [
        "# Flyaways without flyaway data: a profile with a lag-1-sample AR(2) pair (issue 17)",
        "",
        "Generated by `python benches/flyaway_profile.py` (do not edit by hand).",
        "",
        "The candidate family comes from a **calibration-seed flyaway study** "
        "(`benches/flyaway_study.py`, seeds 1000-1009, docs/algorithm.md section 12): the AR(2) "
        "root modulus of u_p/u_q at a lag of one sample (2 ms at 500 Hz) rises before every "
        "flyaway there. Every profile below is calibrated on yaw-LOC and nominal flights only "
        "(`cal`, seeds 1000..; nominal reference from its nominal flights, assumed AR(2) LOC "
        "reference) and selected on yaw-LOC and nominal flights only (`select`, seeds 2000..). "
        "No flyaway flight is read before the held-out rows.",
        "",
        "Flights per platform: "
        + "; ".join(
            f"{p}: cal {n[p]['cal']}, select {n[p]['select']}, held out {n[p]['held']} "
            f"(eval seeds 0..: 50 yaw-LOC, 24 nominal, 4 flyaways; plus flyaway seeds "
            f"{FLY_SEED_START}..{FLY_SEED_START + FLY_N - 1})"
            for p in PLATFORMS
        ),
        "",
        "Stacking is eq. 7's mean of the per-signal posteriors, so in a four-signal profile one "
        "pair alone at posterior ~1 gives ~0.5: the mixed profiles use lambda <= 0.5.",
        "",
        "## Selection (select split: yaw-LOC + nominal only)",
        "",
        "| candidate | cinego TP, SysID FP, early FP, lead, err | datacan75 same |",
        "|---|---|---|",
    ]
    for c in cands:
        cells = []
        for s in select[c.key]:
            cells.append(f"{s.tp}/{s.n_loc}, {s.sysid_fp}/{s.n_nominal}, {s.early_fp}, "
                         f"{_f(s.lead_median_s)}, {_f(s.error_mean_s)}")  # fmt: skip
        mark = " (reference, not selectable)" if c.key == REF else ""
        mark += " **selected**" if c.key == best.key else ""
        lines.append(f"| {c.label}{mark} | {cells[0]} | {cells[1]} |")
    lines += ["", f"Selected by the rule: **{best.label}**.", "", "## Held out", "", HEAD]
    for c in cands:
        for plat in PLATFORMS:
            s = held[(c.key, plat, plat)]
            lines.append(f"| {c.label} | {plat} | " + " | ".join(row_cells(s)) + " |")
    lines += ["", "## Cross-platform (calibrated on one platform, applied unchanged)", "", HEAD]
    for key in (REF, best.key):
        lab = next(c.label for c in cands if c.key == key)
        for src, dst in (PLATFORMS, PLATFORMS[::-1]):
            s = held[(key, src, dst)]
            lines.append(f"| {lab} [cal {src}] | {dst} | " + " | ".join(row_cells(s)) + " |")
    lines += ["", "## Goals (held out, both platforms)", "",
              "| candidate | flyaway >= 90 % and TP >= 98 %, early FP <= 2 %, SysID FP <= 10 % |",
              "|---|---|"]  # fmt: skip
    for key in (REF, best.key):
        lab = next(c.label for c in cands if c.key == key)
        lines.append(f"| {lab} | {goals_met([held[(key, p, p)] for p in PLATFORMS])} |")
    lines += ["", "## How to read this", "", *how]
    if sitl:
        lines += ["", "## ArduCopter SITL vibration set (200 Hz)", "",
                  "The recorded flights of `data/sitl-flyaway/` "
                  "(docs/results/sitl_flyaway_manifest.json, labels there; seeds 1 and 2 both "
                  "shown, nothing was tuned on them), the two profiles above rebuilt at 200 Hz "
                  "with the CineGo preset and layout ardupilot-quadplus, calibrated on the shared "
                  "SITL nominal-aggressive-1 flight only (as `benches/sitl_flyaway.py score`). "
                  "Windows keep their durations; the lag-1 component keeps one sample (5 ms at "
                  "200 Hz, resolving up to 100 Hz; the vibration is 165-1020 Hz, so what it sees "
                  "is aliased or the controller's response).", "", *sitl, "",
                  "A negative result on this set: at 200 Hz, calibrated on the one aggressive "
                  "SITL nominal flight, both AR(2) profiles warn before the vibration onset on "
                  "(nearly) every recording, so a warning after the onset carries little; the "
                  "lag-1 pair adds warnings in [onset, label) on some flyaways and on some "
                  "non-flyaway flights alike (table). The AC1 profiles of "
                  "docs/results/sitl_flyaway.md remain the SITL flyaway rows."]  # fmt: skip
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    sys.exit(main())
