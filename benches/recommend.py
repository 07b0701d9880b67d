"""Chooses the recommended profile by measurement and scores it held out (issue 12 items 2, 3).

    python benches/recommend.py [--data /tmp/cbefore-study] [--out docs/results/recommend]
                                [--jobs 1] [--parts sim,sitl,real,indiflight]

One command, every number from a ``cbefore`` command it runs (listed in ``OUT/commands.txt``):

1. **Simulated flights**, per platform (cinego, datacan75): ``cal`` (seeds 1000..) builds every
   profile's references; ``select`` (seeds 2000.., ``--select-nominal`` nominal flights, 80 by
   default: 20 could not resolve a 10 % false-alarm rate) scores the candidates; ``eval``
   (seeds 0..) is held out and used for nothing but the final rows. Stacks: the paper's
   (u_p, u_q, u_r, lag-1 AC1, the preset's windows and lambda, unchanged), the current
   two-signal AC1 (u_p, u_q), the AR(2) modulus profile first recommended (``MODULUS``, kept as
   a row) and the candidate grids (``CANDIDATE_GRID`` AC1, ``AR2_GRID`` with the AR(2) root
   modulus and damping); each is ``cbefore sweep SELECT --calibration CAL`` (calibrated on
   ``cal`` only, scored on ``select``).
2. **Selection rule** (calibration flights only; written to ``OUT/selection.md``): over both
   platforms' ``select`` scores, a candidate is feasible when the one-sided 95 % upper
   (Clopper-Pearson) bound of its SysID FP rate is <= 10 % (e.g. at most 2 of 75) and early FP
   <= 2 % on each platform; among the feasible (else the least infeasible: smallest summed excess) the
   highest worse-platform TP rate wins, then the longer worse-platform median lead, then the
   smaller worse-platform |mean forecast error|.
3. **Held out**: ``cbefore evaluate`` of the paper's, the current and the recommended profiles
   on each platform's ``eval``, and cross-platform (a profile calibrated on one platform on the
   other's ``eval``, unchanged).
4. **Forecast horizons** (item 3): each small window's horizon is the paper's
   ``(D_d - D_i)/rate`` minus the mean forecast error of the ``select`` TPs (fewer than
   ``MIN_HORIZON_FLIGHTS``: the paper's), clipped at 0, the largest window 0; set as the
   profile's ``forecast_horizons_s`` (schema v2) and measured held out with ``cbefore evaluate``.
5. **ArduPilot SITL** (``docs/results/sitl_manifest.json``): every stack at 200 Hz calibrated on
   nominal-aggressive-1 (assumed LOC), scored on the other six logs.
6. **Real Betaflight logs** (nominal, label rule ``recovering:1.5``): leave-one-out over the
   >= 500 Hz files (003, 004, acro 2 kHz) at 500 Hz; the 252 Hz 7-inch log with profiles at 252 Hz
   calibrated on the three >= 500 Hz files.
7. **INDIflight throws**: profiles calibrated on the three real Betaflight files, applied
   unchanged; a warning counts from 3 s after the throw's recovery (label rule).
"""

from __future__ import annotations

import argparse
import csv
import json
import re
import shlex
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from reference_result import SHARED, portable, run_checked  # benches/: the same runner

REPO = Path(__file__).resolve().parents[1]
PLATFORMS = ("cinego", "datacan75")
LAYOUT = "betaflight-quadx"
LABEL_RULE = "recovering:1.5"
MIN_HORIZON_FLIGHTS = 3
MAX_SYSID_FP, MAX_EARLY_FP = 0.10, 0.02
REAL_FILES = (
    "betaflight-4.5.1-btfl_003.bbl",
    "betaflight-4.5.1-btfl_004.bbl",
    "betaflight-4.5.1-acro-2khz-sample-short.bfl",
)
REAL_252 = "betaflight-4.5.3-7inch-252hz-btfl_005.bbl"
SITL_CALIBRATION = "ardupilot-copter-4.7dev-sitl-nominal-aggressive-1.tlog"
#: Seconds after a throw's recovery from which a warning counts (issue 12 "Done when").
THROW_GRACE_S = 3.0


@dataclass(frozen=True)
class Stack:
    """A profile shape; sample counts at 500 Hz (None: the preset's value), rescaled to other
    rates keeping durations."""

    key: str
    label: str
    signals: str
    detrend: int | None = None
    ac1: int | None = None
    windows: tuple[int, int, int] | None = None
    lam: float | None = None
    indicator: str | None = None  # None: the preset's AC1; "ar2:WINDOW_S:LAG_S"
    loc_ref: str = "data"  # LOC reference on the simulator: data-driven or assumed

    def sweep_args(self, rate: float = 500.0) -> list[str]:
        def sc(n: int) -> int:
            return max(2, round(n * rate / 500.0))

        out = ["--signals", self.signals]
        if self.loc_ref != "data":
            out += ["--loc-reference", self.loc_ref]
        if self.indicator is not None:
            out += ["--indicator", self.indicator]
        if self.detrend is not None:
            out += ["--detrend", str(sc(self.detrend))]
        if self.ac1 is not None and not (self.indicator or "").startswith("ar2"):
            out += ["--ac1", str(sc(self.ac1))]
        if self.windows is not None:
            out += ["--windows", ":".join(str(sc(w)) for w in self.windows)]
        if self.lam is not None:
            out += ["--lambda", f"{self.lam:g}"]
        return out


PAPER = Stack("paper", "paper u_p,u_q,u_r AC1", "u_p,u_q,u_r")
CURRENT = Stack("2sig", "current u_p,u_q AC1", "u_p,u_q")
#: The profile this bench recommended from a 20-nominal ``select`` split (AR(2) root modulus),
#: kept as a row: its held-out SysID FP (7/24 on cinego) is what issue 12's nuisance work fixes.
MODULUS = Stack("mod", "AR(2) modulus u_p,u_q ar2:1.5:0.01 MA 50 D 50:150:250 lambda 0.88 "
                "assumed-LOC", "u_p,u_q", 50, None, (50, 150, 250), 0.88, "ar2:1.5:0.01",
                "assumed")  # fmt: skip
#: The AC1 candidate grid (windows in samples at 500 Hz; detrend and AC1 window, lambda).
CANDIDATE_GRID = {
    "detrend": (25, 50),
    "ac1": (50, 100),
    "windows": ((150, 500, 750), (250, 750, 1000), (500, 1000, 1500)),
    "lambda": (0.88, 0.92, 0.95, 0.97),
}

#: The AR(2) candidate grid (``cbefore sweep --indicator ar2:WINDOW_S:LAG_S``), from the
#: calibration-only exploration (docs/results/ar2_explore.md): detrend >= 50 ms (a 20 ms
#: moving average removes the ~6 Hz LOC oscillation), window 1.25-1.5 s, lag 6-14 ms.
#: A smoke sweep on cinego select showed the data-driven LOC reference of the AR(2) modulus
#: full of zeros (the indicator is 0 for much of the span before LOC) and the detector windows
#: of AC1 too long for an indicator that is already a 1.25 s window; so the AR(2) candidates use
#: the assumed AR(2) LOC reference and shorter detector windows. ``ar2d``: the same fit's
#: damping 1 - zeta (docs/algorithm.md section 15: the modulus's false alarms on big tilt
#: steps are well-damped 1-3 Hz modes that sit near the unit circle at a 10 ms lag).
AR2_GRID = {
    "indicator": (
        "ar2:1.25:0.01",
        "ar2:1.5:0.01",
        "ar2d:0.75:0.01",
        "ar2d:1.0:0.01",
        "ar2d:1.5:0.01",
    ),
    "detrend": (25, 50),
    "windows": ((50, 150, 250), (100, 250, 500)),
    "lambda": (0.8, 0.88, 0.92),
}

COMMANDS: list[str] = []


def sweep_has_indicator() -> bool:
    """True when this build's ``cbefore sweep`` takes ``--indicator`` (profile schema v2)."""
    res = subprocess.run(["cbefore", "sweep", "--help"], capture_output=True, text=True)
    return "--indicator" in res.stdout


#: Commands already run with this exact text (``--cache``): command -> stdout. The files a
#: command writes are named in its text, so an unchanged command whose files still exist is
#: not run again (the data sets are deterministic in their seeds).
CACHE: dict[str, str] = {}
CACHE_FILE: Path | None = None


def _outputs(args: list[str]) -> list[Path]:
    opts = ("--csv", "--write-best", "--per-flight", "--markdown", "-o")
    return [Path(args[i + 1]) for i, a in enumerate(args[:-1]) if a in opts]


def _cache_key(shown: str) -> str:
    """The command without ``--jobs N`` (results are the same for any number of workers),
    plus a digest of every JSON file it reads (profiles, manifests, a data set folder's
    ``manifest.json``): a profile rewritten or a data set regenerated at the same path must not
    reuse the old result."""
    import hashlib

    digests = []
    toks = shlex.split(shown)
    for i, tok in enumerate(toks):
        if i and toks[i - 1] in ("--write-best", "--csv", "--per-flight", "--markdown", "-o"):
            continue  # an output
        path = Path(tok.partition("=")[2] or tok)
        if path.is_dir() and (path / "manifest.json").is_file():
            path = path / "manifest.json"
        if path.suffix == ".json" and path.is_file():
            digests.append(hashlib.sha1(path.read_bytes()).hexdigest()[:12])
    return re.sub(r" --jobs \d+", "", shown) + (" #" + ",".join(digests) if digests else "")


def sh(args: list[str], *, stdout: Path | None = None) -> str:
    """Runs a command, records it, returns stdout (and writes it to ``stdout``)."""
    shown = " ".join(shlex.quote(a) for a in args)
    COMMANDS.append(portable(shown) + (f" > {stdout.name}" if stdout else ""))
    key = _cache_key(shown)  # before the command rewrites any of its outputs
    if key in CACHE and all(p.exists() for p in _outputs(args)):
        print(f"$ {shown}  (cached)", flush=True)
        if stdout is not None:
            stdout.write_text(CACHE[key], encoding="utf-8")
        return CACHE[key]
    out = run_checked(args, shown, stdout)
    if CACHE_FILE is not None:
        CACHE[key] = out
        CACHE_FILE.write_text(json.dumps(CACHE), encoding="utf-8")
    return out


def ensure_set(d: Path, plat: str, loc: int, nom: int, fly: int, seed: int, jobs: int) -> None:
    man = d / "manifest.json"
    if man.exists():
        counts = json.loads(man.read_text())["counts"]
        if counts == {"yaw-loc": loc, "nominal": nom, "flyaway": fly}:
            return
    sh(["cbefore", "dataset", "-o", str(d), "--platform", plat, "--loc", str(loc),
        "--nominal", str(nom), "--flyaway", str(fly), "--seed-start", str(seed),
        "--format", "csv", "--jobs", str(jobs), "--no-progress"])  # fmt: skip


def sweep(dataset: Path, cal: Path, preset: str, args: list[str], out_csv: Path,
          jobs: int, *, write: Path | None = None, extra: list[str] | None = None,
          layout: str = LAYOUT) -> list[dict]:  # fmt: skip
    cmd = ["cbefore", "sweep", str(dataset), "--calibration", str(cal), "--preset", preset,
           "--layout", layout, *args, "--max-sysid-fp-rate", str(MAX_SYSID_FP),
           "--max-early-fp-rate", str(MAX_EARLY_FP), "--jobs", str(jobs), "--no-progress",
           "--csv", str(out_csv), *(extra or [])]  # fmt: skip
    if write is not None:
        cmd += ["--write-best", str(write)]
    sh(cmd)
    with out_csv.open(encoding="utf-8") as fh:
        return list(csv.DictReader(fh))


def evaluate(dataset: Path, profiles: dict[str, Path], out: Path, stem: str, jobs: int,
             extra: list[str] | None = None) -> dict:  # fmt: skip
    cmd = ["cbefore", "evaluate", str(dataset)]
    for label, p in profiles.items():
        cmd += ["--profile", f"{label}={p}"]
    cmd += [*(extra or []), "--jobs", str(jobs), "--per-flight", str(out / f"{stem}_per_flight.csv"),
            "--markdown", str(out / f"{stem}_table.md"), "--json", "--no-progress"]  # fmt: skip
    doc = json.loads(sh(cmd, stdout=out / f"{stem}.json"))
    return doc


def _f(r: dict, k: str) -> float:
    return float(r[k]) if r.get(k) not in (None, "") else float("nan")


#: Confidence of the upper bound on a candidate's SysID FP rate that must meet MAX_SYSID_FP.
#: The point estimate alone picked a candidate at the limit (1 of 19) whose held-out rate was
#: 7 of 24: a false-alarm rate measured on a few dozen flights needs a margin.
FP_CONFIDENCE = 0.95


def fp_upper_bound(k: int, n: int) -> float:
    """One-sided ``FP_CONFIDENCE`` Clopper-Pearson upper bound of a rate seen k times in n."""
    from scipy.stats import beta

    return 1.0 if k >= n else float(beta.ppf(FP_CONFIDENCE, k + 1, n - k))


def select(rows_by_plat: dict[str, list[dict]]) -> tuple[tuple[str, ...], list[str]]:
    """The selection rule (module doc) over the candidates' select-split rows."""
    keyf = ("signals", "indicator", "detrend", "ac1", "windows", "threshold", "loc_reference")
    by_key: dict[tuple[str, ...], dict[str, dict]] = {}
    for plat, rows in rows_by_plat.items():
        for r in rows:
            r.setdefault("indicator", "ac1")
            if r["indicator"].startswith("ar2"):
                r["ac1"] = "-"
            by_key.setdefault(tuple(r[k] for k in keyf), {})[plat] = r
    scored = []
    for key, per in by_key.items():
        if len(per) != len(rows_by_plat):
            continue
        excess = sum(
            max(0.0, fp_upper_bound(int(r["sysid_fp"]), int(r["n_nominal"])) - MAX_SYSID_FP)
            + max(0.0, _f(r, "early_fp_rate") - MAX_EARLY_FP)
            for r in per.values()
        )
        tp = min(_f(r, "tp_rate") for r in per.values())
        lead = min(_f(r, "lead_median_s") for r in per.values())
        err = max(abs(_f(r, "error_mean_s")) for r in per.values())
        scored.append(((excess > 1e-12, excess, -tp, -lead, err), key, per))
    scored.sort(key=lambda s: s[0])
    lines = [
        "| rank | signals | indicator | MA | AC1 | windows | lambda | LOC ref | "
        + " | ".join(f"{p} TP, SysID FP, early FP, lead, err" for p in rows_by_plat)
        + " | feasible |",
        "|---|---|---|---|---|---|---|---|" + "---|" * len(rows_by_plat) + "---|",
    ]
    for i, (k, key, per) in enumerate(scored[:15]):
        cells = [
            f"{r['tp']}/{r['n_loc']}, {r['sysid_fp']}/{r['n_nominal']}, {r['early_fp']}, "
            f"{_f(r, 'lead_median_s'):.2f}, {_f(r, 'error_mean_s'):.2f}"
            for r in per.values()
        ]
        lines.append(
            f"| {i + 1} | " + " | ".join(key) + " | " + " | ".join(cells)
            + f" | {'yes' if not k[0] else 'no'} |"
        )  # fmt: skip
    return scored[0][1], lines


def stack_from_key(key: tuple[str, ...]) -> Stack:
    sig, ind, dw, aw, win, lam, lref = key
    w = tuple(int(x) for x in win.split(":"))
    assert len(w) == 3
    if ind.startswith("ar2"):
        return Stack("rec", f"recommended {sig} {ind} MA {dw} D {win} lambda {lam} {lref}-LOC",
                     sig, int(dw), None, (w[0], w[1], w[2]), float(lam), ind, lref)  # fmt: skip
    return Stack("rec", f"recommended {sig} AC1 {aw} MA {dw} D {win} lambda {lam}", sig,
                 int(dw), int(aw), (w[0], w[1], w[2]), float(lam))  # fmt: skip


def calibrated_horizons(
    select_csv: Path, method: str, windows: list[int], rate: float
) -> tuple[list[float], float | None, int]:
    """The horizon rule (module doc): the paper's ``(D_d - D_i)/rate`` minus the mean forecast
    error of the ``select`` TPs (clipped at 0; the largest window stays 0, "LOC now"); the
    paper's horizons when fewer than MIN_HORIZON_FLIGHTS TPs. Returns (horizons, bias, n)."""
    errs = []
    with select_csv.open(encoding="utf-8") as fh:
        for r in csv.DictReader(fh):
            if r["method"] == method and r["outcome"] == "TP":
                errs.append(float(r["forecast_error_s"]))
    paper = [(windows[-1] - w) / rate for w in windows]
    if len(errs) < MIN_HORIZON_FLIGHTS:
        return paper, None, len(errs)
    bias = sum(errs) / len(errs)
    return [max(0.0, h - bias) for h in paper[:-1]] + [0.0], bias, len(errs)


def with_horizons(src: Path, dst: Path, horizons: list[float], note: str) -> Path:
    """``src`` with ``config.forecast_horizons_s`` set (profile schema v2), validated."""
    from cbefore import Profile

    doc = json.loads(src.read_text(encoding="utf-8"))
    doc["config"]["forecast_horizons_s"] = [round(h, 4) for h in horizons]
    doc["name"] += " + calibrated horizons"
    doc["provenance"] += "; " + note
    text = json.dumps(doc, indent=2)
    Profile.from_json(text)
    dst.write_text(text + "\n", encoding="utf-8")
    COMMANDS.append(
        f"python: {dst.name} = {src.name} with forecast_horizons_s {doc['config']['forecast_horizons_s']}"
    )
    return dst


def profile_stacks(
    data: Path, out: Path, args: argparse.Namespace
) -> tuple[dict[str, dict[str, Path]], Stack]:
    """Sim sets, every stack calibrated on ``cal`` and scored on ``select``; the selection."""
    for plat in PLATFORMS:
        ensure_set(data / plat / "eval", plat, args.loc, args.nominal, args.flyaway, 0, args.jobs)
        ensure_set(data / plat / "cal", plat, args.cal, args.cal, 0, 1000, args.jobs)
        ensure_set(data / plat / "select", plat, args.cal, args.select_nominal, 0, 2000,
                   args.jobs)  # fmt: skip
    grid = {k: v[:1] for k, v in CANDIDATE_GRID.items()} if args.quick else CANDIDATE_GRID
    grid_args = ["--signals", "u_p,u_q"]
    grid_args += ["--detrend", ",".join(map(str, grid["detrend"]))]
    grid_args += ["--ac1", ",".join(map(str, grid["ac1"]))]
    for w in grid["windows"]:
        grid_args += ["--windows", ":".join(map(str, w))]
    grid_args += ["--lambda", ",".join(f"{x:g}" for x in grid["lambda"])]
    ar2 = AR2_GRID if not args.quick else {k: v[:1] for k, v in AR2_GRID.items()}
    ar2_args = ["--signals", "u_p,u_q", "--loc-reference", "assumed"]
    for ind in ar2["indicator"]:
        ar2_args += ["--indicator", ind]
    ar2_args += ["--detrend", ",".join(map(str, ar2["detrend"]))]
    for w in ar2["windows"]:
        ar2_args += ["--windows", ":".join(map(str, w))]
    ar2_args += ["--lambda", ",".join(f"{x:g}" for x in ar2["lambda"])]
    with_ar2 = sweep_has_indicator()
    rows: dict[str, list[dict]] = {}
    for plat in PLATFORMS:
        d = data / plat
        rows[plat] = sweep(d / "select", d / "cal", plat, grid_args,
                           out / f"select_{plat}_candidates.csv", args.jobs)  # fmt: skip
        for r in rows[plat]:
            r["loc_reference"] = "data"
        if with_ar2:
            ar2_rows = sweep(d / "select", d / "cal", plat, ar2_args,
                             out / f"select_{plat}_candidates_ar2.csv", args.jobs)  # fmt: skip
            rows[plat] += [{**r, "loc_reference": "assumed"} for r in ar2_rows]
    best_key, table = select(rows)
    rec = stack_from_key(best_key)
    (out / "selection.md").write_text(
        "# Selection on calibration flights only\n\n"
        "Rows: `cbefore sweep PLATFORM/select --calibration PLATFORM/cal` (calibrated on seeds "
        "1000.., scored on seeds 2000..; the held-out seeds 0.. are not read). Rule "
        "(benches/recommend.py): feasible = the one-sided 95 % Clopper-Pearson upper bound of "
        "the SysID FP rate <= 10 % (at most 2 of 75 or 77 nominal flights) and early FP <= 2 % "
        "on both platforms; then the highest worse-platform TP rate, the longer worse-platform median "
        "lead, the smaller worse-platform |mean forecast error|; without a feasible candidate, "
        "the smallest summed excess first.\n\n"
        + (
            ""
            if with_ar2
            else "AR(2) candidates: not in this build (`cbefore sweep` has no "
            "`--indicator`); AC1 candidates only.\n\n"
        )
        + "\n".join(table)
        + "\n\n"
        f"Selected: **{rec.label}**.\n",
        encoding="utf-8",
    )
    profiles: dict[str, dict[str, Path]] = {}
    for plat in PLATFORMS:
        d = data / plat
        profiles[plat] = {}
        for st in stacks_with(rec):
            p = d / f"profile_{st.key}.json"
            sweep(d / "select", d / "cal", plat, st.sweep_args(),
                  out / f"select_{plat}_{st.key}.csv", args.jobs, write=p)  # fmt: skip
            profiles[plat][st.key] = p
    return profiles, rec


def stacks_with(rec: Stack) -> tuple[Stack, ...]:
    """The rows of every table: the paper's, the current AC1, the first AR(2) modulus pick
    (unless it is the selection again) and the selected profile."""
    same = rec.sweep_args() == MODULUS.sweep_args()
    return (PAPER, CURRENT, rec) if same else (PAPER, CURRENT, MODULUS, rec)


def _label(st: Stack, plat: str | None = None) -> str:
    return st.label + (f" [cal {plat}]" if plat else "")


def sim_part(data: Path, out: Path, profiles: dict[str, dict[str, Path]], rec: Stack,
             jobs: int) -> dict[str, dict]:  # fmt: skip
    docs: dict[str, dict] = {}
    stacks = stacks_with(rec)
    for plat in PLATFORMS:
        other = next(p for p in PLATFORMS if p != plat)
        profs = {_label(st): profiles[plat][st.key] for st in stacks}
        docs[f"{plat}"] = evaluate(data / plat / "eval", profs, out, f"heldout_{plat}", jobs)
        cross = {_label(st, other): profiles[other][st.key] for st in stacks}
        docs[f"{plat}_cross"] = evaluate(
            data / plat / "eval", cross, out, f"cross_{other}_on_{plat}", jobs
        )
        # forecast horizons from the select split (calibration data) of the recommended profile
        evaluate(data / plat / "select", {"rec": profiles[plat]["rec"]}, out,
                 f"select_{plat}_rec_eval", jobs)  # fmt: skip
    return docs


def forecast_part(
    data: Path, out: Path, profiles: dict[str, dict[str, Path]], rec: Stack, sim: dict, jobs: int
) -> list[str]:
    """Item 3: the held-out bias of dt_LOC with the paper's horizons, and with horizons
    calibrated on the select split (measured: the horizon also moves when forecasts expire)."""
    from cbefore import PROFILE_VERSION
    from cbefore.profiles import load_profile

    lines = [
        "| profile (calibrated on) | scored on | paper horizons: TP, error mean (std) s, "
        "median lead s | select bias s (n) | calibrated horizons s | calibrated: TP, error "
        "mean (std) s, median lead s |",
        "|---|---|---|---|---|---|",
    ]

    def trio(m: dict) -> str:
        if m["error_mean_s"] is None:
            return f"{m['tp']}/{m['n_loc']}, -"
        return (
            f"{m['tp']}/{m['n_loc']}, {m['error_mean_s']:+.3f} ({m['error_std_s']:.3f}), "
            f"{m['lead_median_s']:.2f}"
        )

    for cal_plat in PLATFORMS:
        src = profiles[cal_plat]["rec"]
        prof = load_profile(src)
        h, bias, n = calibrated_horizons(
            out / f"select_{cal_plat}_rec_eval_per_flight.csv", "C-BeFore [rec]",
            list(prof.detector_windows), prof.sample_rate_hz,
        )  # fmt: skip
        hp = None
        if PROFILE_VERSION >= 2 and bias is not None:
            hp = with_horizons(src, data / cal_plat / "profile_rec_h.json", h,
                               f"horizons: paper's minus the select-split bias {bias:+.3f} s")  # fmt: skip
        for plat in PLATFORMS:
            key = plat if plat == cal_plat else f"{plat}_cross"
            (m0,) = _methods(sim[key], "recommended")
            cell = "- (profile schema v1: no forecast_horizons_s)" if hp is None else "-"
            if hp is not None:
                doc = evaluate(data / plat / "eval", {"rec + horizons": hp}, out,
                               f"horizons_{cal_plat}_on_{plat}", jobs)  # fmt: skip
                cell = trio(doc["methods"][0])
            b = "-" if bias is None else f"{bias:+.3f} ({n})"
            hs = ", ".join(f"{x:.3f}" for x in h)
            lines.append(f"| rec ({cal_plat}) | {plat} eval | {trio(m0)} | {b} | {hs} | {cell} |")
    return lines


def sitl_part(data: Path, out: Path, rec: Stack, jobs: int) -> dict:
    sitl = SHARED / "sitl"
    manifest = REPO / "docs" / "results" / "sitl_manifest.json"
    profs: dict[str, Path] = {}
    for st in stacks_with(rec):
        p = data / f"sitl_profile_{st.key}.json"
        sweep(manifest, sitl / SITL_CALIBRATION, "cinego", st.sweep_args(200.0),
              out / f"sitl_select_{st.key}.csv", jobs, write=p, layout="ardupilot-quadx",
              extra=["--rate", "200", "--loc-reference", "assumed", "--data-root", str(sitl)])  # fmt: skip
        profs[_label(st)] = p
    return evaluate(manifest, profs, out, "sitl", jobs, ["--data-root", str(sitl)])


def _real_manifest(path: Path, files: list[str]) -> Path:
    """A manifest of real nominal logs (labels given: the data README says they are nominal;
    the same as the recovering label rule gives)."""
    nominal = {"scenario": "nominal", "loc_time_s": None, "manoeuvre_start_s": None,
               "flyaway_time_s": None}  # fmt: skip
    doc = {"flights": [{"file": f, "labels": nominal} for f in files]}
    path.write_text(json.dumps(doc, indent=2) + "\n", encoding="utf-8")
    return path


def real_part(data: Path, out: Path, rec: Stack, jobs: int) -> dict[str, dict]:
    real = SHARED / "real"
    docs: dict[str, dict] = {}
    root = ["--data-root", str(real), "--loc-reference", "assumed"]
    for held in REAL_FILES:
        others = [f for f in REAL_FILES if f != held]
        man = _real_manifest(data / f"real_loo_{held}.json", others)
        profs: dict[str, Path] = {}
        for st in stacks_with(rec):
            p = data / f"real_loo_{held}_{st.key}.json"
            sweep(real / held, man, "cinego", st.sweep_args(), out / f"real_loo_select_{st.key}.csv",
                  jobs, write=p, extra=root)  # fmt: skip
            profs[_label(st)] = p
        docs[held] = evaluate(real / held, profs, out, f"real_loo_{held}", jobs,
                              ["--label-rule", LABEL_RULE])  # fmt: skip
    man = _real_manifest(data / "real_all.json", list(REAL_FILES))
    profs = {}
    for st in stacks_with(rec):
        p = data / f"real_252_{st.key}.json"
        sweep(real / REAL_252, man, "cinego", st.sweep_args(252.0),
              out / f"real_252_select_{st.key}.csv", jobs, write=p,
              extra=[*root, "--rate", "252"])  # fmt: skip
        profs[_label(st)] = p
    docs[REAL_252] = evaluate(real / REAL_252, profs, out, "real_252", jobs,
                              ["--label-rule", LABEL_RULE])  # fmt: skip
    return docs


def indiflight_part(
    data: Path, out: Path, rec: Stack, jobs: int
) -> tuple[list[str], dict[str, list[int]]]:
    """Profiles calibrated on the real Betaflight logs, applied unchanged to the throws."""
    import numpy as np

    from cbefore.labels import excursions, parse_label_rule
    from cbefore.profiles import load_profile
    from cbefore.sources import read_log
    from cbefore.stream import onsets, run_stream

    real, indi = SHARED / "real", SHARED / "real" / "indiflight"
    man = _real_manifest(data / "real_all.json", list(REAL_FILES))
    profs: dict[str, Path] = {}
    for st in stacks_with(rec):
        p = data / f"indiflight_{st.key}.json"
        sweep(indi, man, "cinego", st.sweep_args(), out / f"indiflight_select_{st.key}.csv", jobs,
              write=p, extra=["--data-root", str(real), "--loc-reference", "assumed"])  # fmt: skip
        profs[_label(st)] = p
    evaluate(indi, profs, out, "indiflight", jobs, ["--label-rule", LABEL_RULE])
    rule = parse_label_rule(LABEL_RULE)
    lines = [
        "| throw log | recovered at s | from s | "
        + " | ".join(f"{k}: warnings after (first at s)" for k in profs)
        + " |",
        "|---|---|---|" + "---|" * len(profs),
    ]
    COMMANDS.append(
        "python: run_stream(throw, profile); warning onsets at or after recovery + "
        f"{THROW_GRACE_S:g} s, or a warning still on then (benches/recommend.py indiflight_part)"
    )
    counts: dict[str, list[int]] = {k: [] for k in profs}
    for f in sorted(indi.glob("*.bfl")):
        (log,) = read_log(f)
        assert log.attitude is not None
        exc = excursions(log.attitude, rule.hold_s)
        rec_at = max(x.recovered_at_s or float("inf") for x in exc) if exc else 0.0
        t0 = rec_at + THROW_GRACE_S
        cells = []
        for k, p in profs.items():
            res = run_stream(log, load_profile(p))
            w = np.asarray(res.warning)
            on = res.t[onsets(w)]
            late = on[on >= t0]
            i0 = int(np.searchsorted(res.t, t0))
            still = bool(i0 < w.size and w[i0])
            n = late.size + int(still)
            counts[k].append(n)
            first = (f"{t0:.2f}" if still else f"{late[0]:.2f}") if n else "-"
            cells.append(f"{n} ({first})")
        lines.append(f"| {f.name} | {rec_at:.2f} | {t0:.2f} | " + " | ".join(cells) + " |")
    return lines, counts


def _row(name: str, m: dict) -> str:
    def f(x: float | None, d: int = 2) -> str:
        return "-" if x is None else f"{x:.{d}f}"

    err = "-" if m["error_mean_s"] is None else f"{m['error_mean_s']:+.2f} ({f(m['error_std_s'])})"
    fly = f"{m['flyaway_detected']}/{m['n_flyaway']}" if m["n_flyaway"] else "-"
    return (
        f"| {name} | {m['method'].removeprefix('C-BeFore [').removesuffix(']')} | "
        f"{m['tp']}/{m['n_loc']} | {m['early_fp']}/{m['n_loc']} | {m['sysid_fp']}/{m['n_nominal']} "
        f"| {err} | {f(m['lead_median_s'])} | {fly} | {m['skipped'] or ''} |"
    )


HEAD = [
    "| data (held out) | profile | TP | early FP | SysID FP | forecast error mean (std) s "
    "| median lead s | flyaway detected | skipped |",
    "|---|---|---|---|---|---|---|---|---|",
]


def _methods(doc: dict, prefix: str) -> list[dict]:
    return [m for m in doc["methods"] if m["method"].startswith(f"C-BeFore [{prefix}")]


def _rate(n: int, d: int) -> float:
    return n / d if d else float("nan")


def done_when(parts: dict, indi_rows: dict[str, list[int]]) -> list[str]:
    """The issue's "Done when" lines, per stack: the numbers and met / NOT met."""
    stacks = (
        ("paper", "paper"),
        ("current", "current 2-signal AC1"),
        ("AR(2) modulus", "first AR(2) modulus pick"),
        ("recommended", "recommended"),
    )
    lines = ["| criterion | " + " | ".join(n for _, n in stacks) + " |",
             "|---|" + "---|" * len(stacks)]  # fmt: skip

    def cell(ok: bool, text: str) -> str:
        return f"{'met' if ok else '**NOT met**'}: {text}"

    crit: list[tuple[str, list[str]]] = []
    if "sim" in parts:
        for key, what in (("", "held out, same platform"), ("_cross", "cross-platform")):
            row = []
            for prefix, _ in stacks:
                ms = [m for plat in PLATFORMS for m in _methods(parts["sim"][plat + key], prefix)]
                if not ms:
                    row.append("-")
                    continue
                tp = min(_rate(m["tp"], m["n_loc"]) for m in ms)
                efp = max(_rate(m["early_fp"], m["n_loc"]) for m in ms)
                sfp = max(_rate(m["sysid_fp"], m["n_nominal"]) for m in ms)
                errs = [m["error_mean_s"] for m in ms]
                stds = [m["error_std_s"] for m in ms]
                leads = [m["lead_median_s"] for m in ms]
                if key:
                    ok = tp >= 0.90 and sfp <= 0.10
                    txt = f"TP >= {100 * tp:.0f} %, SysID FP <= {100 * sfp:.0f} %"
                else:
                    ok = (
                        tp >= 0.98 and efp <= 0.02 and sfp <= 0.10
                        and all(e is not None and abs(e) <= 0.1 for e in errs)
                        and all(x is not None and x <= 0.25 for x in stds)
                        and all(x is not None and x >= 0.5 for x in leads)
                    )  # fmt: skip
                    fe = ", ".join("-" if e is None else f"{e:+.2f}" for e in errs)
                    fs = ", ".join("-" if x is None else f"{x:.2f}" for x in stds)
                    fl = ", ".join("-" if x is None else f"{x:.2f}" for x in leads)
                    txt = (
                        f"TP >= {100 * tp:.0f} %, early FP <= {100 * efp:.0f} %, SysID FP <= "
                        f"{100 * sfp:.0f} %, error {fe} s (std {fs}), lead {fl} s"
                    )
                row.append(cell(ok, txt))
            crit.append((f"sim {what} (cinego, datacan75)", row))
    if "real" in parts:
        for name, files in (("real >= 500 Hz, leave-one-out: no warning", REAL_FILES),
                            ("real 252 Hz, profile at 252 Hz: no warning", (REAL_252,))):  # fmt: skip
            row = []
            for prefix, _ in stacks:
                n = sum(m["sysid_fp"] for f in files for m in _methods(parts["real"][f], prefix))
                d = sum(m["n_nominal"] for f in files for m in _methods(parts["real"][f], prefix))
                row.append(cell(n == 0, f"{n}/{d} logs warned"))
            crit.append((name, row))
    if indi_rows:
        row = []
        for prefix, _ in stacks:
            ns = next((v for k, v in indi_rows.items() if k.startswith(prefix)), None)
            row.append(
                "-" if ns is None else cell(sum(ns) == 0, f"{sum(ns)} warnings in {len(ns)} throws")
            )
        crit.append(("INDIflight: no warning from 3 s after recovery", row))
    if "sitl" in parts:
        row = []
        for prefix, _ in stacks:
            (m,) = _methods(parts["sitl"], prefix)
            ok = m["tp"] == m["n_loc"] > 0 and m["sysid_fp"] == 0
            row.append(
                cell(
                    ok,
                    f"{m['tp']}/{m['n_loc']} crashes warned, {m['sysid_fp']}/{m['n_nominal']} no-crash logs warned",
                )
            )
        crit.append(("SITL: every crash warned, no warning on the no-crash logs", row))
    lines += [f"| {name} | " + " | ".join(r) + " |" for name, r in crit]
    return lines


def write_report(out: Path, parts: dict, args: argparse.Namespace) -> None:
    lines = [
        "# Recommended profile: chosen on calibration flights, scored held out (issue 12)",
        "",
        "Generated by `python benches/recommend.py` (every command below). Simulated sets per "
        f"platform: `cal` seeds 1000.. ({args.cal} LOC + {args.cal} nominal) builds references, "
        f"`select` seeds 2000.. ({args.cal} LOC + {args.select_nominal} nominal) scores "
        "candidates, "
        f"`eval` seeds 0.. ({args.loc} LOC + {args.nominal} nominal + {args.flyaway} flyaway) "
        "is held out. A nominal-scenario flight that the simulator flew past 90 deg is a LOC "
        "flight (eq. 1). Real logs use the label rule "
        f"`{LABEL_RULE}` (docs/evaluation.md: flips and throws are not LOC).",
        "",
    ]
    sel = out / "selection.md"
    if sel.exists():
        lines += ["## " + sel.read_text(encoding="utf-8").removeprefix("# "), ""]
    if "sim" in parts:
        lines += ["## Held out: simulated flights, same platform and cross-platform", "", *HEAD]
        for key, doc in parts["sim"].items():
            plat = key.removesuffix("_cross")
            name = f"{plat} eval" + (
                " (profile from the other platform)" if key.endswith("_cross") else ""
            )
            lines += [_row(name, m) for m in doc["methods"]]
        lines += [""]
    if "forecast" in parts:
        lines += ["## Forecast timing (item 3)", "",
                  "Horizon rule: each small window's horizon is the paper's (D_d - D_i)/rate "
                  "minus the mean forecast error of the `select` TPs (the calibration split; "
                  f"at least {MIN_HORIZON_FLIGHTS} TPs, else the paper's), clipped at 0; the "
                  "largest window stays 0 (LOC now). Both columns are measured held out "
                  "(`cbefore evaluate`; a horizon also changes when a forecast expires).", "",
                  *parts["forecast"], ""]  # fmt: skip
    if "sitl" in parts:
        lines += ["## ArduPilot SITL (200 Hz, calibrated on nominal-aggressive-1, assumed LOC)",
                  "", *HEAD, *(_row("SITL set", m) for m in parts["sitl"]["methods"]), ""]  # fmt: skip
    if "real" in parts:
        lines += ["## Real Betaflight logs (nominal; leave-one-out; 252 Hz with 252 Hz profiles "
                  "calibrated on the three >= 500 Hz files)", "", *HEAD]  # fmt: skip
        for f, doc in parts["real"].items():
            lines += [_row(f, m) for m in doc["methods"]]
        lines += [""]
    if "indiflight" in parts:
        lines += ["## INDIflight throws (profiles calibrated on the three real Betaflight files)",
                  "", *parts["indiflight"][0], ""]  # fmt: skip
    notes = out / "notes.md"  # findings, written by hand from the tables below
    lines[4:4] = [
        "## Done when (issue 12), per stack",
        "",
        *done_when(parts, parts["indiflight"][1] if "indiflight" in parts else {}),
        "",
        *([notes.read_text(encoding="utf-8").strip(), ""] if notes.exists() else []),
    ]
    lines += ["## Commands (exactly as run)", "", "```", *COMMANDS, "```", ""]
    (out / "README.md").write_text("\n".join(lines), encoding="utf-8")


def main() -> int:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--data", type=Path, default=Path("/tmp/cbefore-study"))
    ap.add_argument("--out", type=Path, default=REPO / "docs" / "results" / "recommend")
    ap.add_argument("--jobs", type=int, default=1)
    ap.add_argument("--loc", type=int, default=50)
    ap.add_argument("--nominal", type=int, default=24)
    ap.add_argument("--flyaway", type=int, default=4)
    ap.add_argument("--cal", type=int, default=10, help="cal LOC and nominal flights, select LOC")
    ap.add_argument(
        "--select-nominal",
        type=int,
        default=80,
        help="nominal flights of the select split (seeds 2000..; 20 cannot resolve 10 %%)",
    )
    ap.add_argument("--parts", default="sim,sitl,real,indiflight")
    ap.add_argument("--quick", action="store_true", help="one candidate only (a smoke run)")
    ap.add_argument(
        "--cache",
        action="store_true",
        help="do not rerun a command whose exact text ran before (DATA/commands-cache.json) "
        "and whose output files exist",
    )
    args = ap.parse_args()
    global CACHE_FILE
    if args.cache:
        CACHE_FILE = args.data / "commands-cache.json"
        if CACHE_FILE.exists():
            CACHE.update(json.loads(CACHE_FILE.read_text(encoding="utf-8")))
    args.out.mkdir(parents=True, exist_ok=True)
    args.data.mkdir(parents=True, exist_ok=True)
    want = set(args.parts.split(","))
    t0 = time.perf_counter()
    profiles, rec = profile_stacks(args.data, args.out, args)
    parts: dict = {}
    if "sim" in want:
        parts["sim"] = sim_part(args.data, args.out, profiles, rec, args.jobs)
        parts["forecast"] = forecast_part(
            args.data, args.out, profiles, rec, parts["sim"], args.jobs
        )
    if "sitl" in want:
        parts["sitl"] = sitl_part(args.data, args.out, rec, args.jobs)
    if "real" in want:
        parts["real"] = real_part(args.data, args.out, rec, args.jobs)
    if "indiflight" in want:
        parts["indiflight"] = indiflight_part(args.data, args.out, rec, args.jobs)
    (args.out / "commands.txt").write_text("\n".join(COMMANDS) + "\n", encoding="utf-8")
    write_report(args.out, parts, args)
    print(f"done in {time.perf_counter() - t0:.0f} s; report {args.out / 'README.md'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
