"""Scores the SITL vibration set: profiles calibrated on SITL *nominal* flight only (the same
``cbefore calibrate`` command as docs/results for the SITL rows, no flyaway data: the paper's
transfer claim), ``cbefore evaluate`` on the manifest, and ``docs/results/sitl_flyaway.md`` with
one row per (flight, method): detected before the label, and the lead.
"""

from __future__ import annotations

import csv
import json
import shlex
import sys
import tempfile
from pathlib import Path
from typing import Any

from reference_result import portable, run_checked  # benches/: the same runner

SHARED_SITL = Path(__file__).resolve().parents[3] / "shared" / "data" / "sitl"
NOMINAL = SHARED_SITL / "ardupilot-copter-4.7dev-sitl-nominal-aggressive-1.tlog"
PROFILES = {"default 3sig": "u_p,u_q,u_r", "2sig": "u_p,u_q"}


def _run(cmd: list[str], out: Path | None = None) -> str:
    return run_checked(cmd, shlex.join(cmd), out)


def _cli() -> list[str]:
    return [sys.executable, "-m", "cbefore"]


def run(manifest: Path, data: Path, out_md: Path, layout: str, study: str = "") -> None:
    """Calibrates, evaluates and writes ``out_md``; ``layout``: the SITL frame's motor layout."""
    results = out_md.parent
    tmp = Path(tempfile.mkdtemp(prefix="sitl-flyaway-score-"))
    commands: list[str] = []
    prof_args: list[str] = []
    for label, sigs in PROFILES.items():
        p = tmp / f"sitl_{label.replace(' ', '_')}.json"
        cmd = [
            *_cli(),
            "calibrate",
            str(NOMINAL),
            "--preset",
            "cinego",
            "--layout",
            layout,
            "--rate",
            "200",
            "--signals",
            sigs,
            "-o",
            str(p),
            "--name",
            f"sitl 200 Hz {label} assumed-LOC",
        ]
        _run(cmd)
        commands.append(portable(shlex.join(cmd[2:]).replace(str(tmp), "$TMP")))
        prof_args += ["--profile", f"{label}={p}"]
    per_flight = results / "sitl_flyaway_per_flight.csv"
    cmd = [
        *_cli(),
        "evaluate",
        str(manifest),
        "--data-root",
        str(data),
        *prof_args,
        "--baselines",
        "--jobs",
        "2",
        "--per-flight",
        str(per_flight),
        "--no-progress",
    ]
    text = _run(cmd, results / "sitl_flyaway_evaluate.txt")
    commands.append(portable(shlex.join(cmd[2:]).replace(str(tmp), "$TMP")))
    doc = json.loads(manifest.read_text())
    with per_flight.open(encoding="utf-8") as fh:
        rows = list(csv.DictReader(fh))
    out_md.write_text(render(doc, rows, text, commands, layout, study), encoding="utf-8")
    print(f"wrote {out_md}")


def _num(x: str) -> float | None:
    return float(x) if x not in ("", None) else None


def _f(x: float | None, d: int = 2) -> str:
    return "–" if x is None else f"{x:.{d}f}"


#: How to read the tables (qualitative; every number is in the generated tables).
FINDINGS = [
    "How to read this:",
    "",
    "* **Real flight code does fly away under vibration.** Accelerometer vibration of ~20 g",
    "  on both IMUs (`vibz-clip`, `vibxyz-clip`: SIM_ACC1/2_RND 200 m/s/s at",
    "  170-190 Hz) makes ArduCopter climb away within a few seconds of the onset in 3 of 4",
    "  flights; the fourth (`vibz-clip` seed 2) loses altitude instead, trips the EKF failsafe",
    "  (LAND), tilts and hits the ground. The accelerometer z bias of ArduPilot's own",
    "  vibration-failsafe test (`biasz`) climbs away in both seeds.",
    "* **Negative results, stated:** `vibxyz-alias` (965-1020 Hz vibration, 60 m/s/s, INS",
    "  filters opened to 80 Hz) does not fly away: the copter sinks 3-4 m below the commanded",
    "  altitude. The `*-sub` recipes (10-20 m/s/s) hold altitude within 3 m: they are the",
    "  vibration controls.",
    "* **C-BeFore warns before the climb on the vibration flyaways, not on the bias ones.** The",
    "  three vibration flyaways are warned before the label with both profiles; leads are short",
    "  (the copter is 3 m up about a second after the onset in two of them). The bias flyaways",
    "  leave u_p and u_q unremarkable (ESC telemetry is the controller's output; only the",
    "  collective moves) and are missed by every method. The 3-signal profile raises no",
    "  warning on the four controls; the 2-signal one does warn on some (summary table).",
    "* **The collective is no remedy here.** The mean rotor speed moves on every flyaway,",
    "  including the bias ones, but as much on the controls (table below): vibration raises",
    "  collective activity whether or not the copter climbs.",
]


def _kind(f: dict[str, Any]) -> str:
    """``flyaway``, ``altitude loss`` or ``control`` (the manifest's outcome)."""
    if f["labels"]["flyaway_time_s"] is not None:
        return "flyaway"
    return "altitude loss" if f["altitude_loss_time_s"] is not None else "control"


def summary_rows(doc: dict[str, Any], rows: list[dict[str, str]]) -> list[str]:
    """One line per method: flyaways detected before the label and leads, misses by name,
    controls with a warning, altitude-loss flights warned before the 3 m loss."""
    flights = {f["file"]: f for f in doc["flights"]}
    out = [
        "| method | flyaways detected before label | leads, s | missed | controls with a "
        "warning (false alarms) | altitude-loss flights warned before the 3 m loss |",
        "|---|---|---|---|---|---|",
    ]
    for m in dict.fromkeys(r["method"] for r in rows):
        mine = [(r, flights[r["flight"]]) for r in rows if r["method"] == m]
        fly = [(r, f) for r, f in mine if _kind(f) == "flyaway"]
        det = [(r, f) for r, f in fly if r["outcome"] == "flyaway_detected"]
        leads = ", ".join(_f(_num(r["lead_time_s"])) for r, _ in det) or "–"
        missed = ", ".join(f"{f['recipe']} s{f['seed']}" for r, f in fly if (r, f) not in det)
        ctrl = [(r, f) for r, f in mine if _kind(f) == "control"]
        fa = sum(int(r["n_warnings"] or 0) > 0 for r, _ in ctrl)
        loss = [(r, f) for r, f in mine if _kind(f) == "altitude loss"]
        warned = sum(
            (w := _num(r["first_warning_s"])) is not None and w < f["altitude_loss_time_s"]
            for r, f in loss
        )
        out.append(
            f"| {m} | {len(det)}/{len(fly)} | {leads} | {missed or '–'} | {fa}/{len(ctrl)} "
            f"| {warned}/{len(loss)} |"
        )
    return out


def render(
    doc: dict[str, Any],
    rows: list[dict[str, str]],
    text: str,
    commands: list[str],
    layout: str,
    study: str = "",
) -> str:
    flights = {f["file"]: f for f in doc["flights"]}
    lines = [
        "# ArduCopter SITL vibration flyaways (issue 17)",
        "",
        "Generated by `python benches/sitl_flyaway.py score` from the tlogs in `data/sitl-flyaway/`",
        "(recorded by `python benches/sitl_flyaway.py record`; manifest with recipes, parameters,",
        "seeds and labels: [sitl_flyaway_manifest.json](sitl_flyaway_manifest.json); every row",
        "(flight, method): [sitl_flyaway_per_flight.csv](sitl_flyaway_per_flight.csv)). Profiles",
        "are calibrated on the shared SITL nominal flight only, no flyaway data (the transfer",
        "claim). Seed 1 is the calibration split, seed 2 held out; nothing here was tuned on",
        "either, so both are reported.",
        "",
        f"Label rule: {doc['rule']}.",
        "",
        "## Recipes and what the copter did",
        "",
        "| flight | recipe | split | set at the onset | outcome | onset, s | flyaway label, s "
        "| max / min vs commanded, m |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for f in doc["flights"]:
        lab = f["labels"]
        onset = ", ".join(f"{k} {v:g}" for k, v in f["parameters_at_onset"].items())
        pre = ", ".join(f"{k} {v:g}" for k, v in f["parameters_before_takeoff"].items())
        lines.append(
            f"| {f['file'].removesuffix('.tlog')} | {f['recipe']} | {f['split']} | {onset} "
            f"| {f['outcome']} | {_f(lab['manoeuvre_start_s'])} | {_f(lab['flyaway_time_s'])} "
            f"| {_f(f['max_above_commanded_m'], 1)} / {_f(f['min_above_commanded_m'], 1)} |"
        )
    lines += [
        "",
        f"Before take-off (all flights): {pre.split(', SIM_WIND')[0]}, wind from the seed "
        "(SIM_WIND_SPD/DIR in the manifest), the recipe's INS filters.",
        "",
        "## Summary per method",
        "",
        *summary_rows(doc, rows),
        "",
        *FINDINGS,
        "",
        "## Per flight (C-BeFore rows; baselines in the CSV)",
        "",
    ]
    for m in [m for m in dict.fromkeys(r["method"] for r in rows) if m.startswith("C-BeFore")]:
        lines += [
            f"### {m}",
            "",
            "| flight | kind | outcome | first warning, s | onset -> warning, s "
            "| lead before label, s |",
            "|---|---|---|---|---|---|",
        ]
        for r in (r for r in rows if r["method"] == m):
            f = flights[r["flight"]]
            first = _num(r["first_warning_s"])
            start = _num(r["manoeuvre_start_s"])
            after = None if first is None or start is None else first - start
            lines.append(
                f"| {r['flight'].removesuffix('.tlog')} | {_kind(f)} | {r['outcome']} "
                f"| {_f(first)} | {_f(after)} | {_f(_num(r['lead_time_s']))} |"
            )
        lines.append("")
    if study:
        lines += [
            "## What moves on these flights (`python benches/flyaway_study.py --sitl`)",
            "",
            study.strip(),
            "",
        ]
    lines += [
        "## evaluate's table",
        "",
        "evaluate counts the altitude-loss flights as nominal (they have no flyaway label), so",
        "its TN / SysID FP columns mix them with the controls; the summary above separates them.",
        "",
        "```",
        text.rstrip(),
        "```",
        "",
        "## Commands",
        "",
        "```",
        *commands,
        "```",
        "",
    ]
    return "\n".join(lines)
