"""ArduCopter SITL vibration flights: record, label, score (issue 17).

    python benches/sitl_flyaway.py                 # all three steps
    python benches/sitl_flyaway.py record [--force] [--instances 5,6]
    python benches/sitl_flyaway.py label           # manifest + label sidecars from the tlogs
    python benches/sitl_flyaway.py score           # calibrate on SITL nominal, evaluate, table

``record`` flies every (recipe, seed) of ``benches/sitl_flyaway/record.py`` whose tlog is not in
``data/sitl-flyaway/`` yet, two at a time on the given SITL instances. ``label`` recomputes every
label from the tlogs (``labels.py``) and writes ``docs/results/sitl_flyaway_manifest.json`` and
``data/sitl-flyaway/<tlog>.labels.json``. ``score`` (``score.py``) calibrates the SITL profiles
on the shared SITL *nominal* log only (no flyaway data), evaluates the manifest and writes
``docs/results/sitl_flyaway.md``.
"""

from __future__ import annotations

import argparse
import json
import sys
import threading
from concurrent.futures import ThreadPoolExecutor
from dataclasses import asdict
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE / "sitl_flyaway"))

import labels as flabels  # noqa: E402
import record  # noqa: E402
import score  # noqa: E402

import flyaway_study  # noqa: E402  (benches/, the script's folder)

ROOT = HERE.parent
DATA = ROOT / "data" / "sitl-flyaway"
MANIFEST = ROOT / "docs" / "results" / "sitl_flyaway_manifest.json"
RECORDS = DATA / "recorder.json"
SEEDS = {1: "calibration", 2: "held-out"}


def flight_name(recipe: str, seed: int) -> str:
    return f"ardupilot-copter-4.7dev-sitl-{recipe}-seed{seed}"


def do_record(force: bool, instances: list[int], only: list[str] | None = None) -> None:
    DATA.mkdir(parents=True, exist_ok=True)
    done = json.loads(RECORDS.read_text()) if RECORDS.exists() else {}
    todo = [
        (r, s)
        for r in record.RECIPES
        for s in SEEDS
        if ((only is None or r in only) and force)
        or not (DATA / f"{flight_name(r, s)}.tlog").exists()
    ]

    lock = threading.Lock()

    def one(job: tuple[int, tuple[str, int]]) -> None:
        k, (r, s) = job
        rec = record.fly(
            record.RECIPES[r], s, instances[k % len(instances)], DATA, flight_name(r, s)
        )
        with lock:  # saved after every flight: an interrupted run keeps what it recorded
            done[rec.name] = asdict(rec)
            RECORDS.write_text(json.dumps(done, indent=1, sort_keys=True))

    # instance k serves jobs k, k+n, ...: never two flights on one instance at a time
    lanes = [
        [(k, j) for k, j in enumerate(todo) if k % len(instances) == i]
        for i in range(len(instances))
    ]
    with ThreadPoolExecutor(len(instances)) as pool:
        list(pool.map(lambda lane: [one(j) for j in lane], lanes))


def do_label() -> None:
    recs = json.loads(RECORDS.read_text())
    flights = []
    for name in sorted(recs):
        rec = recs[name]
        recipe = record.RECIPES[rec["recipe"]]
        tlog = DATA / f"{name}.tlog"
        lab = flabels.label_flight(tlog, set(recipe.onset), record.COMMANDED_ALT_M)
        scenario = "flyaway" if lab.flyaway_time_s is not None else "vibration"
        labels = {
            "scenario": scenario,
            "loc_time_s": None,
            "manoeuvre_start_s": _r(lab.onset_s),
            "flyaway_time_s": _r(lab.flyaway_time_s),
        }
        (DATA / f"{name}.tlog.labels.json").write_text(
            json.dumps({"labels": labels}, indent=1) + "\n"
        )
        outcome = (
            "flyaway (climb)"
            if lab.flyaway_time_s is not None
            else "altitude loss (sink), no flyaway"
            if lab.altitude_loss_time_s is not None
            else "no flyaway (altitude held within 3 m)"
        ) + (", then ground contact" if lab.ground_contact_s is not None else "")
        flights.append(
            {
                "file": tlog.name,
                "recipe": recipe.name,
                "recipe_note": recipe.note,
                "expected_flyaway": recipe.expect_flyaway,
                "seed": rec["seed"],
                "split": SEEDS[rec["seed"]],
                "parameters_before_takeoff": {
                    "SIM_VIB_MOT_MAX": 250.0,
                    **rec["wind"],
                    **recipe.pre,
                },
                "parameters_at_onset": {k: rec["params"][k] for k in recipe.onset},
                "parameters_acknowledged": rec["params_acked"],
                "commanded_alt_m": record.COMMANDED_ALT_M,
                "outcome": outcome,
                "altitude_loss_time_s": _r(lab.altitude_loss_time_s),
                "ground_contact_time_s": _r(lab.ground_contact_s),
                "max_above_commanded_m": _r(lab.max_above_commanded_m),
                "min_above_commanded_m": _r(lab.min_above_commanded_m),
                "size_bytes": tlog.stat().st_size,
                "labels": labels,
            }
        )
    doc = {
        "description": (
            "ArduCopter 4.7.0-dev SITL (../shared/sitl) hovering in GUIDED at the commanded "
            "altitude under injected accelerometer vibration (benches/sitl_flyaway.py). Files "
            "relative to data/sitl-flyaway (use --data-root data/sitl-flyaway); times on the "
            "reader's t_s clock. manoeuvre_start_s = vibration onset."
        ),
        "rule": flabels.RULE,
        "flights": flights,
    }
    MANIFEST.write_text(json.dumps(doc, indent=2) + "\n")
    print(f"wrote {MANIFEST} ({len(flights)} flights)")


def _r(x: float | None) -> float | None:
    return None if x is None or x != x else round(x, 3)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("step", nargs="?", default="all", choices=["all", "record", "label", "score"])
    ap.add_argument("--force", action="store_true", help="re-record existing tlogs")
    ap.add_argument("--instances", default="5,6", help="SITL -I numbers to use")
    ap.add_argument("--recipes", help="comma-separated recipes to record (default: all)")
    a = ap.parse_args(argv)
    if a.step in ("all", "record"):
        only = a.recipes.split(",") if a.recipes else None
        do_record(a.force, [int(i) for i in a.instances.split(",")], only)
    if a.step in ("all", "label"):
        do_label()
    if a.step in ("all", "score"):
        nominal = sorted(score.SHARED_SITL.glob("*nominal*.tlog"))
        study = flyaway_study.table(flyaway_study.study_sitl(MANIFEST, DATA, nominal))
        out = ROOT / "docs" / "results" / "sitl_flyaway.md"
        score.run(MANIFEST, DATA, out, flyaway_study.SITL_LAYOUT, study)
    return 0


if __name__ == "__main__":
    sys.exit(main())
