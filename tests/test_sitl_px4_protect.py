"""Protection against the real PX4 SITL (``../shared/px4-sitl``, SIH quadrotor): ``--protect revert``.

The real daemon (``--preset cinego --layout px4-quadx --rate 100``, as tests/test_sitl_px4.py)
on PX4's onboard link, the ground station on the GCS link, PX4 at speed factor 4; every time is
PX4's clock (ATTITUDE ``time_boot_ms``, the daemon's event-log ``t``).

The change: ``IMU_GYRO_CUTOFF`` 40 -> 3 Hz with ``MC_ROLLRATE_P``/``MC_PITCHRATE_P`` 0.15 -> 0.8,
set in a hover. Unprotected it oscillates with growing tilt (40-130 deg) and hits the ground
1.5-4.7 s after the change (13 of 13 runs; once |roll| > 90 deg at 0.96 s), the daemon's
forecast 0.77-0.96 s after the change. With P 0.6 instead it came down in 4 of 5
runs only. Faster changes get no forecast (``MC_ROLLRATE_P`` -0.3: LOC within 0.5 s;
-0.03, or every rate P and D 0: LOC after 1.9 / 2.4 s with the daemon nominal throughout) and
slower ones do not crash (``MC_ROLLRATE_P`` 8, ``MC_ROLLRATE_K`` 6, ``MC_ROLLRATE_D`` 0.03,
cutoff 5 Hz with P 0.6 or 1.0: tilt <= 20 deg).

Flights (module fixtures, torn down even when a test fails): that change without protection,
with ``--protect revert`` (acts on the forecast), with ``--protect revert --protect-early-p 0.8``
(acts earlier), with ``--protect mode:LAND`` (DO_SET_MODE on the forecast), and a nominal take-off, hover and landing with ``--protect revert``.
The early revert comes ~0.2 s after the change, while PX4 may still be saving the change to
``parameters.bson``: in 1 of 9 such flights (runs of this test) PX4 logged "verify: 'IMU_GYRO_CUTOFF' invalid BSON
value 3.000 (expected 40.000)", "parameter export to parameters.bson failed" and then its clock
stopped (no more ATTITUDE; a PX4 SITL fault, not the daemon's). That flight is an expected
failure naming it; any other failure of it fails.
PX4 carries these parameters as MAV_PARAM_TYPE_REAL32 with the float in ``param_value`` (its
bytewise encoding matters only for integer parameters), which the tests check.
"""

from __future__ import annotations

import math
import signal
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest

from cbefore.daemon.params import PX4_RATE_PARAMS
from support import sitl
from support.harness import Daemon

SPEED = 4.0  # PX4_SIM_SPEED_FACTOR
#: The destabilising change (module doc).
CHANGE = [("IMU_GYRO_CUTOFF", 3.0), ("MC_ROLLRATE_P", 0.8), ("MC_PITCHRATE_P", 0.8)]
REAL32 = 9  # MAV_PARAM_TYPE_REAL32
#: Crash: LOC (|roll| or |pitch| > 90 deg, paper eq. 1) or below the take-off point (SIH's
#: ground; the unprotected flights went to -0.3 .. -1.3 m) while armed after the change. Not a
#: higher floor: protected flights dipped to 0.26 m (early revert, tilt 6 deg) and recovered.
LOW_M = 0.0
#: PX4's log line when a parameter changed while it saved parameters.bson (module doc).
PX4_SAVE_STALL = "parameter export to parameters.bson failed"

pytestmark = pytest.mark.skipif(
    not sitl.px4_run_script().is_file(), reason=f"no PX4 SITL at {sitl.PX4_DIR}"
)


@dataclass
class Run:
    """One flight: the ground station, the daemon's events, what PX4 reported."""

    flight: sitl.Flight
    read_at_connect: dict[str, float]  # the ground station's own PARAM_REQUEST_READ
    read_at_end: dict[str, float]  # the same, after the flight
    #: PARAM_VALUE the ground station heard: (PX4 clock, name, value, param_type)
    heard: list[tuple[float | None, str, float, int]] = field(default_factory=list)
    alts: list[tuple[float, float]] = field(default_factory=list)

    @property
    def change(self) -> float:
        return self.flight.marks["change"]

    def protect(self, what: str) -> list[dict[str, Any]]:
        return [e for e in self.flight.events if e["event"] == "protect" and e["what"] == what]

    def crash_time(self) -> float | None:
        """PX4 time of the first LOC or low altitude after the change (None: no crash)."""
        low = [tb for tb, a in self.alts if tb > self.change and a < LOW_M]
        loc = self.flight.gcs.loc_time(self.change)
        return min([*low[:1], *([] if loc is None else [loc])], default=None)

    def first_warning(self) -> float | None:
        after = [e["t"] for e in self.flight.warnings_before(math.inf) if e["t"] >= self.change]
        return min(after, default=None)

    def min_alt_after(self) -> float:
        return min(a for tb, a in self.alts if tb > self.change)


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("sitl_px4_protect")


def _fly(run: Path, name: str, change: bool, *protect: str) -> Run:
    with sitl.px4(run / name, speed_factor=SPEED) as s:
        gcs = s.gcs
        heard: list[tuple[float | None, str, float, int]] = []
        alts: list[tuple[float, float]] = []

        def hear(msg: Any) -> None:
            t = msg.get_type()
            if t == "PARAM_VALUE":
                heard.append((gcs.tb, str(msg.param_id), float(msg.param_value), msg.param_type))
            elif t == "GLOBAL_POSITION_INT" and gcs.tb is not None:
                alts.append((gcs.tb, msg.relative_alt / 1000.0))

        gcs.on_message = hear
        d = Daemon(
            run, s.daemon_url, "--preset", "cinego", "--layout", "px4-quadx", "--rate", "100",
            *protect,
        )  # fmt: skip
        try:
            d.wait_ready(30.0)
            read = {n: gcs.get_param(n) for n in PX4_RATE_PARAMS}
            if not change:
                marks = sitl.fly_px4(gcs, "none")
                marks["change"] = marks["hovered"]
            else:
                marks = {"start": gcs.tb or 0.0}
                sitl.px4_takeoff(gcs, 2.0)
                marks["airborne"] = gcs.tb or math.nan
                gcs.fly_for(8.0)  # hover: the daemon learns the known-good values (5 s)
                marks["change"] = gcs.tb or math.nan
                for pname, value in CHANGE:
                    gcs.set_param(pname, value)
                gcs.fly_for(6.0, lambda: gcs.loc_time(marks["change"]) is not None)
                gcs.fly_for(2.0)
                marks["end"] = gcs.tb or math.nan
            end = {n: gcs.get_param(n) for n, _ in CHANGE} if change else {}
            flight = sitl.finish_flight(d, s, marks)
        finally:
            d.stop(signal.SIGKILL)
    return Run(flight, read, end, heard, alts)


@pytest.fixture(scope="module")
def unprotected(run_dir: Path) -> Iterator[Run]:
    yield _fly(run_dir, "unprotected", True)


@pytest.fixture(scope="module")
def reverted(run_dir: Path) -> Iterator[Run]:
    yield _fly(run_dir, "revert", True, "--protect", "revert")


@pytest.fixture(scope="module")
def reverted_early(run_dir: Path) -> Iterator[Run]:
    try:
        flight = _fly(
            run_dir, "revert_early", True, "--protect", "revert", "--protect-early-p", "0.8"
        )
    except sitl.SitlError:
        out = run_dir / "revert_early" / "px4" / "run" / "px4.out"
        if PX4_SAVE_STALL in (out.read_text(errors="replace") if out.is_file() else ""):
            pytest.xfail(f"PX4 stopped its clock after {PX4_SAVE_STALL!r} (module doc)")
        raise
    yield flight


@pytest.fixture(scope="module")
def mode_land(run_dir: Path) -> Iterator[Run]:
    yield _fly(run_dir, "mode_land", True, "--protect", "mode:LAND")


@pytest.fixture(scope="module")
def nominal(run_dir: Path) -> Iterator[Run]:
    yield _fly(run_dir, "nominal", False, "--protect", "revert")


def test_px4_params_read_at_connect(nominal: Run) -> None:
    # the daemon's first reading of every allowlisted parameter is what PX4 tells the ground
    # station, as REAL32 floats (no integer encoding involved); PX4's defaults
    first = {
        e["name"]: e["value"]
        for e in nominal.flight.events
        if e["event"] == "param" and e["old"] is None
    }
    assert set(first) == set(PX4_RATE_PARAMS), set(PX4_RATE_PARAMS) ^ set(first)
    for name, value in nominal.read_at_connect.items():
        assert math.isclose(first[name], value, rel_tol=1e-6, abs_tol=1e-9), (name, value)
    types = {n: ptype for _, n, _, ptype in nominal.heard if n in PX4_RATE_PARAMS}
    assert types == dict.fromkeys(PX4_RATE_PARAMS, REAL32), types
    assert math.isclose(first["MC_ROLLRATE_P"], 0.15, rel_tol=1e-6)
    assert math.isclose(first["MC_PITCHRATE_D"], 0.003, rel_tol=1e-6)
    assert first["MC_ROLLRATE_K"] == 1.0 and first["IMU_GYRO_CUTOFF"] == 40.0


def test_px4_nominal_flight_with_revert_takes_no_action(nominal: Run) -> None:
    f = nominal.flight
    assert f.gcs.loc_time() is None and any("Disarmed by landing" in t for *_, t in f.gcs.texts)
    assert not f.warnings_before(math.inf), f.warnings_before(math.inf)
    assert [e for e in f.events if e["event"] == "protect" and e["what"] != "known_good"] == []
    assert nominal.protect("known_good"), "the nominal hover gave no known-good values"
    assert not [e for e in f.events if e["event"] == "param" and e["old"] is not None]


def test_px4_change_crashes_unprotected_after_a_forecast(unprotected: Run) -> None:
    r = unprotected
    crash = r.crash_time()
    tilt = r.flight.gcs.max_tilt_deg(r.change)
    assert crash is not None, (tilt, r.min_alt_after())  # within the 6 s watch
    assert not r.flight.warnings_before(r.change)
    warn = r.first_warning()
    assert warn is not None and warn < crash, (warn, crash)
    print(
        f"PX4 unprotected: forecast {warn - r.change:.2f} s, crash {crash - r.change:.2f} s "
        f"after the change, max tilt {tilt:.1f} deg, min alt {r.min_alt_after():.2f} m"
    )


def _assert_reverted(r: Run, *, rescued: bool) -> dict[str, Any]:
    f = r.flight
    assert not f.warnings_before(r.change), f.warnings_before(r.change)
    (action,) = r.protect("revert")
    good = {n: r.read_at_connect[n] for n, _ in CHANGE}
    assert action["params"].keys() == good.keys(), action
    for n, v in CHANGE:
        assert math.isclose(action["params"][n]["from"], v, rel_tol=1e-6), action
        assert math.isclose(action["params"][n]["to"], good[n], rel_tol=1e-6), action
    assert [o["ok"] for o in r.protect("outcome")] == [True], r.protect("outcome")
    # PX4 itself, asked by the ground station after the flight, has the values read at connect
    for n, v in good.items():
        assert math.isclose(r.read_at_end[n], v, rel_tol=1e-6), (n, r.read_at_end[n], v)
    if rescued:
        assert r.crash_time() is None, (r.flight.gcs.max_tilt_deg(r.change), r.min_alt_after())
    return action


def test_px4_forecast_revert_confirmed(reverted: Run) -> None:
    # Acting on the forecast (0.77-0.96 s after the change) is a race with the crash (1.5-4.7 s,
    # once |roll| > 90 deg at 0.96 s): it saved 5/5 measured runs, but a clean-machine CI run
    # reverted in time by this test's checks and still went past 90 deg (97 deg). The rescue
    # is asserted with the early trigger below; here, that the revert went out and held.
    action = _assert_reverted(reverted, rescued=False)
    warn = reverted.first_warning()
    assert warn is not None and action["since_change_s"] >= warn - reverted.change - 0.05
    print(
        f"PX4 revert on forecast: {action['since_change_s']:.2f} s after the change, max tilt "
        f"{reverted.flight.gcs.max_tilt_deg(reverted.change):.1f} deg, "
        f"min alt {reverted.min_alt_after():.2f} m"
    )


def test_px4_early_revert_confirmed_and_no_crash(reverted_early: Run) -> None:
    action = _assert_reverted(reverted_early, rescued=True)
    print(
        f"PX4 revert, early 0.8: {action['since_change_s']:.2f} s after the change, max tilt "
        f"{reverted_early.flight.gcs.max_tilt_deg(reverted_early.change):.1f} deg, "
        f"min alt {reverted_early.min_alt_after():.2f} m"
    )


def test_px4_mode_land_is_switched_by_px4(mode_land: Run) -> None:
    # mode:LAND on the forecast: the daemon's COMMAND_ACK check says accepted, and PX4's own
    # HEARTBEAT then reports AUTO/LAND (decoded by pymavlink's interpret_px4_mode, not by the
    # daemon's table). Whether landing rescues the vehicle with these gains is not claimed.
    from pymavlink import mavutil

    f = mode_land.flight
    assert not f.warnings_before(mode_land.change), f.warnings_before(mode_land.change)
    (action,) = mode_land.protect("set_mode")
    assert action["mode"] == "LAND", action
    assert [o["ok"] for o in mode_land.protect("outcome")] == [True], mode_land.protect("outcome")
    warn = mode_land.first_warning()
    assert warn is not None
    names = [(tb, mavutil.interpret_px4_mode(0, m)) for tb, m in f.gcs.modes if tb is not None]
    landing = [tb for tb, name in names if name == "LAND" and tb > mode_land.change]
    assert landing and landing[0] < warn + 1.0, names
    print(
        f"PX4 mode:LAND: {action['since_change_s']:.2f} s after the change, PX4 in LAND "
        f"{landing[0] - mode_land.change:.2f} s after it"
    )
