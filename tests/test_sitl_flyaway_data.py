"""The recorded ArduCopter SITL vibration flights (data/sitl-flyaway) agree with their manifest:
every label recomputed here from the tlog with pymavlink (SIM_STATE true altitude), the
sidecars the evaluation reads equal the manifest, and the reader sees a 200 Hz quad."""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import numpy as np
import pytest

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil

from cbefore.evaluation.dataset import find_flights, load_flight_file
from cbefore.sources import read_log

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "data" / "sitl-flyaway"
MANIFEST = ROOT / "docs" / "results" / "sitl_flyaway_manifest.json"

pytestmark = pytest.mark.skipif(not MANIFEST.is_file(), reason="no SITL flyaway manifest")


def _doc() -> dict[str, Any]:
    return json.loads(MANIFEST.read_text())


def _recompute(path: Path, onset_params: set[str], commanded: float) -> dict[str, Any]:
    """The manifest's rule, from scratch: times as tlog receive seconds from the first frame;
    ``echo``: the autopilot's last PARAM_VALUE echo of each parameter after arming."""
    m = mavutil.mavlink_connection(str(path), dialect="ardupilotmega")
    t0 = None
    sim: list[tuple[float, float]] = []
    home = armed = onset = disarmed = None
    echo: dict[str, float] = {}
    while (msg := m.recv_match()) is not None:
        t = msg._timestamp
        t0 = t if t0 is None else t0
        if (msg.get_srcSystem(), msg.get_srcComponent()) != (1, 1):
            continue
        kind = msg.get_type()
        if kind == "SIM_STATE":
            sim.append((t - t0, msg.alt))
        elif kind == "HEARTBEAT" and msg.autopilot != mavutil.mavlink.MAV_AUTOPILOT_INVALID:
            is_armed = bool(msg.base_mode & mavutil.mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
            if armed is None and is_armed:
                armed, home = t - t0, sim[-1][1]
            elif armed is not None and disarmed is None and not is_armed:
                disarmed = t - t0
        elif kind == "STATUSTEXT" and armed is not None and msg.text.startswith("Disarming"):
            disarmed = t - t0 if disarmed is None else disarmed
        elif kind == "PARAM_VALUE" and armed is not None:
            echo[msg.param_id] = msg.param_value  # last echo: a Vector3 echoes all 3 axes
            if onset is None and msg.param_id in onset_params:
                onset = t - t0
    m.close()
    assert home is not None and onset is not None
    fly = loss = None
    for t, alt in sim:
        if t < onset or (disarmed is not None and t >= disarmed):
            continue
        above = alt - home
        if above < 0.5:  # ground contact ends the labelling
            break
        if fly is None and above > commanded + 3.0:
            fly = t
        if loss is None and above < commanded - 3.0:
            loss = t
    return {"onset": onset, "flyaway": fly, "loss": loss, "echo": echo}


def test_manifest_covers_the_folder_and_sizes() -> None:
    doc = _doc()
    files = sorted(f["file"] for f in doc["flights"])
    assert files == sorted(p.name for p in DATA.glob("*.tlog"))
    total = sum((DATA / f).stat().st_size for f in files)
    assert total <= 10.5e6, f"data set is {total / 1e6:.1f} MB"
    for f in doc["flights"]:
        assert (DATA / f["file"]).stat().st_size == f["size_bytes"]
        assert {1: "calibration", 2: "held-out"}[f["seed"]] == f["split"]
    outcomes = [f["labels"]["flyaway_time_s"] is not None for f in doc["flights"]]
    assert any(outcomes) and not all(outcomes), "flyaways and controls both present"


@pytest.mark.parametrize(
    "entry", _doc()["flights"] if MANIFEST.is_file() else [], ids=lambda e: e["file"]
)
def test_labels_recomputed_from_the_tlog(entry: dict[str, Any]) -> None:
    path = DATA / entry["file"]
    got = _recompute(path, set(entry["parameters_at_onset"]), entry["commanded_alt_m"])
    log = read_log(str(path))[0]
    assert log.t_log_s is not None
    assert log.rpm.shape[1] == 4
    rate = 1.0 / float(np.median(np.diff(log.t_s)))
    assert 190.0 < rate < 210.0, rate

    def ts(r: float | None) -> float | None:
        return None if r is None else float(np.interp(r, log.t_log_s, log.t_s))

    # the autopilot accepted every onset parameter with the manifest's value
    for name, value in entry["parameters_at_onset"].items():
        assert got["echo"][name] == pytest.approx(value, rel=1e-6), name
    lab = entry["labels"]
    for key, want in [
        ("manoeuvre_start_s", ts(got["onset"])),
        ("flyaway_time_s", ts(got["flyaway"])),
    ]:
        if want is None:
            assert lab[key] is None, key
        else:
            assert lab[key] == pytest.approx(want, abs=2e-3), key
    loss = ts(got["loss"])
    assert (entry["altitude_loss_time_s"] is None) == (loss is None)
    assert lab["scenario"] == ("flyaway" if got["flyaway"] is not None else "vibration")
    side = json.loads((DATA / (entry["file"] + ".labels.json")).read_text())["labels"]
    assert side == lab


def test_evaluation_reads_the_labels() -> None:
    specs = find_flights(MANIFEST, data_root=DATA)
    by = {s.name: s for s in specs}
    for entry in _doc()["flights"][:2]:
        fl = load_flight_file(by[entry["file"]])[0]
        want = "flyaway" if entry["labels"]["flyaway_time_s"] is not None else "nominal"
        assert fl.category == want
        assert fl.labels.manoeuvre_start_s == entry["labels"]["manoeuvre_start_s"]
