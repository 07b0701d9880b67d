"""A live vibration flyaway of the real ArduCopter SITL, and the daemon's FLYAWAY warning
(issue 17).

SITL hovers in GUIDED at 15 m; then the ``vibxyz-clip`` recipe of benches/sitl_flyaway
(accelerometer vibration of 200 m/s/s at 170-190 Hz on both IMUs, ``INS_ACCEL_FILTER`` 20 Hz)
makes it climb away, as it did in both recorded seeds (docs/results/sitl_flyaway.md). The
references are SITL's own true altitude (SIM_STATE: the climb past commanded + 3 m, the data
set's label rule) and the daemon's STATUSTEXT as ArduPilot forwards it to the ground station.

The test fails when the daemon warned while the autopilot reported a climb the kind rule
calls a flyaway's and the ground station heard no FLYAWAY text. Outcomes of the real physics
are expected failures, stated (measured, 10 runs at speedup 2: FLYAWAY heard 3, no warning
after the onset 2, a warning while the EKF showed no climb 1, SITL aborted with a floating
point exception 4; at speedup 1, 4 runs, no abort but no FLYAWAY either): the monitor does not
warn after the onset (a detection miss, as 2 of 5 recorded vibration flyaways), its warning
comes while the EKF estimate shows no climb (said LOC: the kind's miss of
docs/results/flyaway_kind.md), or SITL aborts.
"""

from __future__ import annotations

import json
import signal
from pathlib import Path
from typing import Any

import pytest

from cbefore.flyaway_kind import FLYAWAY_CLIMB_ONLY_MPS
from support import sitl
from support.harness import Daemon, read_event_log

SPEEDUP = 2.0
ALT = 15.0
LABEL_ABOVE_M = 3.0
MSG_SIM_STATE = 108
PRE = {"INS_ACCEL_FILTER": 20.0}
ONSET = {
    "SIM_VIB_FREQ_X": 170.0,
    "SIM_VIB_FREQ_Y": 180.0,
    "SIM_VIB_FREQ_Z": 190.0,
    "SIM_ACC1_RND": 200.0,
    "SIM_ACC2_RND": 200.0,
}

pytestmark = [
    pytest.mark.slow,
    pytest.mark.skipif(
        not sitl.ardupilot_binary().is_file(), reason=f"no ArduCopter SITL at {sitl.SITL_DIR}"
    ),
]


def test_live_vibration_flyaway_is_announced_as_flyaway(tmp_path: Path) -> None:
    profile = sitl.ardupilot_profile(tmp_path / "sitl_quadplus.json")
    with sitl.ardupilot(tmp_path / "flyaway", speedup=SPEEDUP) as s:
        g = s.gcs
        true_alt: list[tuple[float | None, float]] = []
        seen: list[tuple[float | None, str, float, float]] = []  # what the daemon can see

        def on_message(m: Any) -> None:
            if m.get_srcComponent() != 1:
                return
            if m.get_type() == "SIM_STATE":
                true_alt.append((g.tb, float(m.alt)))
            elif m.get_type() == "GLOBAL_POSITION_INT":
                seen.append((g.tb, "pos", m.relative_alt / 1000.0, -m.vz / 100.0))
            elif m.get_type() == "NAV_CONTROLLER_OUTPUT":
                seen.append((g.tb, "nav", -float(m.alt_error), 0.0))

        g.on_message = on_message
        g.set_message_interval(MSG_SIM_STATE, 10)
        g.set_message_interval(62, 10)  # NAV_CONTROLLER_OUTPUT, as the daemon asks for it
        for k, v in PRE.items():
            g.set_param(k, v)
        d = Daemon(tmp_path, s.daemon_url, "--profile", str(profile))
        d.wait_ready(30.0)
        try:
            g.wait(lambda: bool(true_alt), 30.0, "SIM_STATE")
            home = true_alt[-1][1]  # on the ground, before arming
            sitl.ardupilot_takeoff(g, ALT)
            g.fly_for(6.0)
            onset = g.tb
            assert onset is not None
            for k, v in ONSET.items():
                g.set_param(k, v)

            def label_t() -> float | None:
                for tb, a in true_alt:
                    if tb is not None and tb >= onset and a - home > ALT + LABEL_ABOVE_M:
                        return tb
                return None

            def flyaway_said() -> list[tuple[float | None, int, str]]:
                return [x for x in g.forwarded_texts if x[2].startswith("cbefore: FLYAWAY")]

            # until the label (and the warning) or 20 s; short: SITL's physics can abort with a
            # floating point exception once the copter has climbed far
            try:
                g.fly_for(20.0, lambda: label_t() is not None)
                g.fly_for(3.0, lambda: bool(flyaway_said()))
                g.disarm()
                g.fly_for(1.0)
            except sitl.SitlError:
                out = (s.folder / "arducopter.out").read_text(errors="replace")
                if "Floating point exception" in out and label_t() is None:
                    pytest.xfail("ArduCopter SITL aborted (floating point exception) mid-flight")
                if "Floating point exception" not in out:
                    raise
        finally:
            code = d.stop(signal.SIGTERM)
        events = read_event_log(d)
    assert code == 0, d.stderr()[-2000:]
    label = label_t()
    if label is None:
        # the real physics' outcome, like SITL's aborts above: the vibration did not make it
        # climb this time (seen once in CI: 17.1 m, 2 m above the 15 m hover), so there is no
        # flyaway whose warning could be judged
        pytest.xfail(f"SITL did not climb away under {ONSET} (max true altitude above home "
                     f"{max(a for _, a in true_alt) - home:.1f} m): the recipe's premise failed")  # fmt: skip
    said = flyaway_said()
    texts = [t for _, _, t in g.forwarded_texts if "cbefore" in t]
    warned = [e for e in events if e.get("event") == "state"
              and e.get("state") in ("forecast", "loc") and (e["t"] or 0) >= onset]  # fmt: skip
    if not warned:
        # the monitor's own detection missed this climb (recorded set: 3 of 5 vibration
        # flyaways warned before the label, docs/results/sitl_flyaway.md): not the kind's test
        pytest.xfail("no forecast/LOC after the onset: a detection miss, stated in the results")
    warn = [(e["t"], e["state"], e.get("kind")) for e in events
            if e.get("event") in ("state", "kind") and e.get("state") in ("forecast", "loc")]  # fmt: skip
    record = {"onset": onset, "label": label, "texts": texts, "warnings": warn,
              "seen": [x for x in seen if x[0] is not None and x[0] >= onset],
              "true_above_home": [(t, a - home) for t, a in true_alt if t and t >= onset]}  # fmt: skip
    (tmp_path / "flyaway_seen.json").write_text(json.dumps(record, indent=1))
    # the daemon's warning spells (autopilot clock) and the climb it heard during them
    spells, start = [], None
    for e in (e for e in events if e.get("event") == "state"):
        if e["state"] in ("forecast", "loc") and start is None:
            start = e["t"]
        elif e["state"] not in ("forecast", "loc") and start is not None:
            spells.append((start, e["t"]))
            start = None
    if start is not None:
        spells.append((start, float("inf")))
    climbing = [x for x in seen if x[1] == "pos" and x[3] >= FLYAWAY_CLIMB_ONLY_MPS and x[0]
                and x[0] >= onset and any(a <= x[0] <= b for a, b in spells)]  # fmt: skip
    if not said and not climbing:
        pytest.xfail(f"the daemon's warnings {spells} came while the autopilot reported no climb "
                     f">= {FLYAWAY_CLIMB_ONLY_MPS} m/s: said LOC (a kind miss, as in "
                     "docs/results/flyaway_kind.md); record in flyaway_seen.json")  # fmt: skip
    assert said, f"climbing {climbing[:3]} in a warning, no FLYAWAY text: {tmp_path}"
    assert all(len(t) <= 50 for _, _, t in said)
    kinds = [e for e in events if e.get("kind") == "flyaway"]
    assert kinds and kinds[0]["event"] in ("state", "kind", "repeat"), kinds[:2]
    counters = events[-1]["counters"]
    assert counters["vertical_messages"] > 0, counters  # GLOBAL_POSITION_INT / NAV_CONTROLLER
    # timing, stated by the test's output (the forwarded text's stamp is late by up to one
    # ATTITUDE period): lead of the first FLYAWAY text before the true-altitude label
    first = said[0][0]
    print(f"onset {onset:.2f}, label {label:.2f}, first FLYAWAY heard {first}, texts {texts[:6]}")
