"""Regenerates the reference result in docs/results/ (tables, plots, README with the commands).

    python benches/reference_result.py [--data /tmp/cbefore-reference] [--out docs/results]
                                       [--jobs 2] [--loc 50] [--nominal 12] [--flyaway 4]

1. Simulator, per platform (cinego, datacan75): an evaluation set (seeds 0..) and a disjoint
   calibration set (seeds 1000..); four profiles calibrated on the calibration set only: the
   paper's three signals {u_p,u_q,u_r} and {u_p,u_q}, each with the data-driven and the
   assumed LOC distribution; ``cbefore evaluate --baselines`` on the evaluation set.
2. Real Betaflight logs (../shared/data/real, nominal only): false alarms of the
   simulator-calibrated cinego profiles and of the built-in profile.
3. ArduPilot SITL tlogs (../shared/data/sitl, 200 Hz, Quad-Plus motor order): profiles at
   200 Hz calibrated on ``nominal-aggressive-1`` (assumed LOC), evaluated on the other logs
   (LOC from attitude, manoeuvre start = the first gain change, from the data README).

Every command is run through the ``cbefore`` CLI and written to ``OUT/README.md``. The
calibration flights' names are appended to each profile's provenance so that ``evaluate``
can check that no evaluation flight was used for calibration.
"""

from __future__ import annotations

import argparse
import json
import shlex
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
#: ``../shared/data`` beside the checkout, as in CI.
SHARED = (REPO.parent / "shared").resolve() / "data"
PRESET = {"cinego": "cinego", "datacan75": "datacan75"}
SIGNAL_SETS = {"3sig": "u_p,u_q,u_r", "2sig": "u_p,u_q"}

#: SITL gain-change times on the log's record clock (s from the first message), data README.
SITL_MANOEUVRE_LOG_S = {
    "ardupilot-copter-4.7dev-sitl-mistuned-crash.tlog": 66.6,
    "ardupilot-copter-4.7dev-sitl-rate-p-lowered-crash.tlog": 63.3,
    "ardupilot-copter-4.7dev-sitl-rate-ff-raised-crash.tlog": 63.3,
    "ardupilot-copter-4.7dev-sitl-rate-p-raised-oscillation-no-crash.tlog": 63.3,
    "ardupilot-copter-4.7dev-sitl-rate-d-raised-oscillation-no-crash.tlog": 63.3,
    # its first PARAM_VALUE echo of ATC_RAT_RLL_FF 8 (the data README gives no number)
    "ardupilot-copter-4.7dev-sitl-ff8-crash.tlog": 126.7,
}
#: The shared SITL flights are ArduCopter SITL's ``--model quad``: Quad-Plus (FRAME_TYPE 0).
SITL_LAYOUT = "ardupilot-quadplus"
SITL_CALIBRATION = "ardupilot-copter-4.7dev-sitl-nominal-aggressive-1.tlog"

COMMANDS: list[str] = []


def portable(text: str) -> str:
    """``text`` with this checkout's absolute paths written as the repository's relative ones
    (``docs/...``, ``../shared/...``), so the recorded commands and outputs read the same on
    any machine."""
    for root, shown in (
        (REPO.parent / "shared", "../shared"),
        (SHARED.parent, "../shared"),
        (REPO, "."),
    ):
        text = text.replace(f"{root}/", "" if shown == "." else f"{shown}/")
    return text


def sh(args: list[str], *, stdout: Path | None = None) -> str:
    """Runs a cbefore command, records it, returns stdout (and writes it to ``stdout``)."""
    shown = " ".join(shlex.quote(a) for a in args)
    COMMANDS.append(portable(shown) + (f" > {stdout.name}" if stdout else ""))
    return run_checked(args, shown, stdout)


def run_checked(args: list[str], shown: str, stdout: Path | None = None) -> str:
    """Runs one command with its time printed; exits on failure; returns (and writes) stdout."""
    print(f"$ {shown}", flush=True)
    t0 = time.perf_counter()
    res = subprocess.run(args, capture_output=True, text=True, check=False)
    if res.returncode != 0:
        sys.stderr.write(res.stdout + res.stderr)
        raise SystemExit(f"command failed ({res.returncode}): {shown}")
    print(f"  ({time.perf_counter() - t0:.1f} s)", flush=True)
    out = portable(res.stdout)
    if stdout is not None:
        stdout.write_text(out, encoding="utf-8")
    return out


def name_calibration_flights(profile: Path, files: list[Path]) -> None:
    """Appends the calibration flights' names to the profile's provenance."""
    from cbefore import Profile

    doc = json.loads(profile.read_text(encoding="utf-8"))
    doc["provenance"] += "; calibration flights: " + ", ".join(f.name for f in files)
    text = json.dumps(doc, indent=2)
    Profile.from_json(text)  # still valid
    profile.write_text(text + "\n", encoding="utf-8")


def simulator_part(data: Path, out: Path, args: argparse.Namespace) -> dict[str, list[Path]]:
    cb = "cbefore"
    profiles: dict[str, list[Path]] = {}
    for plat in ("cinego", "datacan75"):
        ev, cal = data / plat / "eval", data / plat / "cal"
        for d, loc, nom, fly, seed in (
            (ev, args.loc, args.nominal, args.flyaway, 0),
            (cal, args.cal, args.cal, 0, 1000),
        ):
            if not (d / "manifest.json").exists():
                sh([cb, "dataset", "-o", str(d), "--platform", plat, "--loc", str(loc),
                    "--nominal", str(nom), "--flyaway", str(fly), "--seed-start", str(seed),
                    "--format", "csv", "--jobs", str(args.jobs), "--no-progress"])  # fmt: skip
        noms = sorted(cal.glob(f"{plat}_nominal_*.csv"))
        locs = sorted(cal.glob(f"{plat}_loc_*.csv"))
        profiles[plat] = []
        for sk, sig in SIGNAL_SETS.items():
            for ref in ("data", "assumed"):
                p = data / plat / f"profile_{sk}_{ref}.json"
                cmd = [cb, "calibrate", *map(str, noms)]
                if ref == "data":
                    cmd += ["--loc", *map(str, locs)]
                cmd += ["--preset", PRESET[plat], "--layout", "betaflight-quadx",
                        "--signals", sig, "-o", str(p), "--name", f"{plat} {sk} {ref}-LOC"]  # fmt: skip
                sh(cmd)
                name_calibration_flights(p, noms + (locs if ref == "data" else []))
                profiles[plat].append(p)
        prof_args = []
        for p in profiles[plat]:
            label = p.stem.removeprefix("profile_").replace("_", " ")
            prof_args += ["--profile", f"{label}={p}"]
        sh([cb, "evaluate", str(ev), *prof_args, "--baselines", "--jobs", str(args.jobs),
            "--per-flight", str(out / f"{plat}_per_flight.csv"),
            "--markdown", str(out / f"{plat}_table.md"), "--no-progress"],
           stdout=out / f"{plat}_evaluate.txt")  # fmt: skip
        # figures: one LOC flight of the evaluation set
        flight = ev / f"{plat}_loc_0000.csv"
        p2 = data / plat / "profile_2sig_data.json"
        sh([cb, "plot", "ews", str(flight), "--profile", str(p2), "--signal", "u_q",
            "-o", str(out / f"{plat}_ews_u_q.png")])  # fmt: skip
        sh([cb, "plot", "detectors", str(flight), "--profile", str(p2),
            "-o", str(out / f"{plat}_detectors.png")])  # fmt: skip
        sh([cb, "plot", "performance", str(out / f"{plat}_per_flight.csv"),
            "-o", str(out / f"{plat}_performance.png")])  # fmt: skip
        sh([cb, "plot", "references", "--profile", f"data-driven={p2}",
            "--profile", f"assumed={data / plat / 'profile_2sig_assumed.json'}",
            "-o", str(out / f"{plat}_references.png")])  # fmt: skip
    return profiles


def real_part(data: Path, out: Path, profiles: dict[str, list[Path]], jobs: int) -> None:
    from cbefore.profiles import builtin_profile, save_profile

    bp = data / "builtin_cinego.json"
    save_profile(builtin_profile("cinego", layout="betaflight-quadx"), bp)
    prof_args = ["--profile", f"built-in cinego 3sig={bp}"]
    for p in profiles["cinego"]:
        label = "sim-calibrated cinego " + p.stem.removeprefix("profile_").replace("_", " ")
        prof_args += ["--profile", f"{label}={p}"]
    sh(["cbefore", "evaluate", str(SHARED / "real"), *prof_args, "--jobs", str(jobs),
        "--per-flight", str(out / "real_betaflight_per_flight.csv"),
        "--markdown", str(out / "real_betaflight_table.md"), "--no-progress"],
       stdout=out / "real_betaflight_evaluate.txt")  # fmt: skip


def sitl_part(data: Path, out: Path, jobs: int) -> None:
    from cbefore.sources import read_log

    sitl = SHARED / "sitl"
    flights = []
    for f in sorted(sitl.glob("*.tlog")):
        if f.name == SITL_CALIBRATION:
            continue
        log = read_log(f)[0]
        start_log = SITL_MANOEUVRE_LOG_S.get(f.name)
        start = None
        if start_log is not None and log.t_log_s is not None:
            start = round(float(np.interp(start_log, log.t_log_s, log.t_s)), 3)
        loc = log.loc_time_s()
        flights.append(
            {
                "file": f.name,  # relative to --data-root
                "labels": {
                    "scenario": "gain-change" if start_log is not None else "nominal",
                    "loc_time_s": None if loc is None else round(loc, 3),
                    "manoeuvre_start_s": start,
                    "flyaway_time_s": None,
                },
            }
        )
    manifest = out / "sitl_manifest.json"
    manifest.write_text(
        json.dumps(
            {
                "description": "ArduPilot SITL tlogs: LOC from attitude (eq. 1), manoeuvre "
                "start = first gain change (data README), both on the reader's t_s clock",
                "flights": flights,
            },
            indent=2,
        )
        + "\n",
        encoding="utf-8",
    )
    prof_args = []
    for sk, sig in SIGNAL_SETS.items():
        p = data / f"sitl_profile_{sk}_assumed.json"
        sh(["cbefore", "calibrate", str(sitl / SITL_CALIBRATION), "--preset", "cinego",
            "--layout", SITL_LAYOUT, "--rate", "200", "--signals", sig, "-o", str(p),
            "--name", f"sitl 200 Hz {sk} assumed-LOC"])  # fmt: skip
        name_calibration_flights(p, [sitl / SITL_CALIBRATION])
        prof_args += ["--profile", f"{sk} assumed={p}"]
    sh(["cbefore", "evaluate", str(manifest), "--data-root", str(sitl), *prof_args,
        "--baselines", "--jobs", str(jobs),
        "--per-flight", str(out / "sitl_per_flight.csv"),
        "--markdown", str(out / "sitl_table.md"), "--no-progress"],
       stdout=out / "sitl_evaluate.txt")  # fmt: skip


def _section(out: Path, stem: str, title: str) -> list[str]:
    table = out / f"{stem}_table.md"
    text = out / f"{stem}_evaluate.txt"
    if not table.exists():
        return []
    lines = [f"## {title}", ""]
    if text.exists():
        head = text.read_text(encoding="utf-8").split("\n\n")[0]
        lines += ["Flights and profiles (from `cbefore evaluate`):", "", "```", head, "```", ""]
    lines += [table.read_text(encoding="utf-8").strip(), ""]
    lines += [f"Per-flight rows: [{stem}_per_flight.csv]({stem}_per_flight.csv).", ""]
    return lines


#: Result pages made by other commands, linked from the README (those that exist).
OTHER_PAGES: tuple[tuple[str, str, str], ...] = (
    (
        "flyaway_profile.md",
        "simulated flyaways held out (20 per platform) with a profile calibrated on yaw-LOC "
        "and nominal flights only, next to the recommended profile",
        "python benches/flyaway_profile.py",
    ),
    (
        "sitl_flyaway.md",
        "ArduCopter SITL vibration flyaways (12 recorded flights, label: 3 m above the "
        "commanded altitude)",
        "python benches/sitl_flyaway.py",
    ),
    (
        "sitl_live.md",
        "the real daemon against ArduCopter and PX4 SITL: lead per crash recipe, false gaps",
        "python benches/sitl_live.py --runs 3 --px4-runs 3",
    ),
    (
        "sitl_protect.md",
        "--protect on ArduCopter SITL: crash yes/no per recipe without and with protection",
        "python benches/sitl_protect.py",
    ),
    (
        "oscillation_advisory.md",
        "the bounded-oscillation advisory on the SITL set: the times that decide it, and the "
        "evaluation per trigger time (chosen on these flights: not held out)",
        "python benches/oscillation_advisory.py",
    ),
)


def write_readme(out: Path, commands: list[str]) -> None:
    """docs/results/README.md: tables, notes (notes.md, written by hand) and the commands."""
    lines = [
        "# Reference result",
        "",
        "Generated by `python benches/reference_result.py` (definitions: "
        "[../evaluation.md](../evaluation.md)). Calibration and evaluation flights are "
        "disjoint: simulator evaluation seeds 0.., calibration seeds 1000..; the profiles' "
        "provenance names their calibration flights and `evaluate` checks none is evaluated.",
        "",
    ]
    notes = out / "notes.md"
    if notes.exists():
        lines += [notes.read_text(encoding="utf-8").strip(), ""]
    for stem, title in (
        ("cinego", "Simulator, cinego (5-inch, preset cinego)"),
        ("datacan75", "Simulator, datacan75 (75 mm whoop, preset datacan75)"),
        ("real_betaflight", "Real Betaflight logs (nominal only): false alarms"),
        ("sitl", f"ArduPilot SITL (200 Hz, {SITL_LAYOUT})"),
    ):
        lines += _section(out, stem, title)
    if (out / "recommend" / "README.md").exists():
        lines += [
            "## Recommended profile (issue 12)",
            "",
            "Chosen on calibration flights only and scored held out on both simulated "
            "platforms, cross-platform, the SITL set, the real Betaflight logs (leave-one-out) "
            "and the INDIflight throws, next to the paper's stack: "
            "[recommend/README.md](recommend/README.md) (`python benches/recommend.py`). "
            "The AR(2) parameter exploration on calibration flights: "
            "[ar2_explore.md](ar2_explore.md) (`python benches/ar2_explore.py`).",
            "",
        ]
    pages = [
        (page, text, cmd) for page, text, cmd in OTHER_PAGES if (out / page.split("#")[0]).exists()
    ]
    if pages:
        lines += ["## Other result pages", "", "| page | what | command |", "|---|---|---|"]
        lines += [f"| [{p}]({p}) | {t} | `{c}` |" for p, t, c in pages] + [""]
    figs = sorted(p.name for p in out.glob("*.png"))
    if figs:
        lines += ["## Figures", ""] + [f"![{f}]({f})" for f in figs] + [""]
    lines += ["## Commands (exactly as run)", "", "```", *commands, "```", ""]
    (out / "README.md").write_text("\n".join(lines), encoding="utf-8")


def main() -> int:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--data", type=Path, default=Path("/tmp/cbefore-reference"))
    ap.add_argument("--out", type=Path, default=REPO / "docs" / "results")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--loc", type=int, default=50)
    ap.add_argument("--nominal", type=int, default=12)
    ap.add_argument("--flyaway", type=int, default=4)
    ap.add_argument("--cal", type=int, default=10, help="calibration flights per scenario")
    ap.add_argument(
        "--only-sitl",
        action="store_true",
        help="re-run part 3 only (about a minute); the other parts' commands are kept from "
        "OUT/commands.txt and their tables from OUT",
    )
    args = ap.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    args.data.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    commands = COMMANDS
    if args.only_sitl:
        sitl_part(args.data, args.out, args.jobs)
        old = (args.out / "commands.txt").read_text(encoding="utf-8").splitlines()
        commands = [c for c in old if c and "sitl" not in c] + COMMANDS
    else:
        profiles = simulator_part(args.data, args.out, args)
        real_part(args.data, args.out, profiles, args.jobs)
        sitl_part(args.data, args.out, args.jobs)
    (args.out / "commands.txt").write_text("\n".join(commands) + "\n", encoding="utf-8")
    write_readme(args.out, commands)
    print(f"done in {time.perf_counter() - t0:.0f} s; commands in {args.out / 'commands.txt'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
