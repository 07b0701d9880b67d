"""One ArduCopter SITL flight with a gain-change recipe and the real daemon, for protection.

:func:`fly_recipe` starts the real SITL (:func:`support.sitl.ardupilot`), the real daemon
(``cbefore monitor``, optionally ``--protect ...``) on the autopilot's second link, flies a
take-off, a hover and position steps (nominal, so the daemon learns known-good values), then
sets the recipe's parameters from the ground station (:data:`RECIPES`: ``support.sitl.ARDUPILOT_RECIPES``
as ``../shared/sitl/fly.py``, and a benign retune) and keeps commanding position steps for ``watch_s`` of flight time.

Everything is timed on the autopilot's clock (ATTITUDE ``time_boot_ms``, :attr:`Gcs.tb`):
the change, loss of control (|roll| or |pitch| > 90 deg, paper eq. 1), a crash (LOC, or below
1 m while armed after the change), the daemon's first warning (its event log's ``t``, the
autopilot clock) and the PARAM_VALUE with which the autopilot reports a revert.
Used by tests/test_sitl_protect.py and benches/sitl_protect.py.
"""

from __future__ import annotations

import math
import signal
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from support import sitl
from support.harness import Daemon, read_event_log

__all__ = ["ALT", "IDLE_RPM", "RECIPES", "ProtectRun", "calibrate_profile", "fly_recipe"]

ALT = 10.0
MOVES = [(20.0, 0.0), (20.0, 20.0), (0.0, 0.0)]  # position steps (north, east), m
WATCH_MOVES = [(15.0, 0.0), (0.0, 15.0), (0.0, 0.0), (-15.0, 0.0)]
#: The SITL recipes, plus ``benign``: a small retune (rate P 0.135 -> 0.15, +11 %) that flies
#: fine, for counting protective actions after a change that was not the problem.
RECIPES: dict[str, list[tuple[str, float]]] = {
    **sitl.ARDUPILOT_RECIPES,
    "benign": [("ATC_RAT_RLL_P", 0.15), ("ATC_RAT_PIT_P", 0.15)],
}
#: ArduCopter never commands less than MOT_SPIN_MIN 0.15 in flight: 0.15 x SIM_VIB_MOT_MAX 250
#: x 60 rpm in SITL; the activity gate below it keeps the landing spool-down out.
IDLE_RPM = 0.15 * 250 * 60


def calibrate_profile(nominal_tlog: Path, out: Path) -> Path:
    """The 200 Hz {u_p, u_q} Quad-Plus profile of a nominal SITL tlog (as the SITL tests)."""
    from cbefore.cli import main

    argv = ["calibrate", str(nominal_tlog), "--preset", "cinego", "--layout"]
    argv += ["ardupilot-quadplus", "--rate", "200", "--signals", "u_p,u_q", "-o", str(out)]
    argv += ["--idle-rpm", str(IDLE_RPM)]
    if main(argv) != 0:
        raise RuntimeError("calibration failed")
    return out


@dataclass
class ProtectRun:
    """What one flight did (times on the autopilot's clock, s)."""

    recipe: str
    protect: str | None
    change_tb: float | None = None
    loc_tb: float | None = None
    crash: bool = False
    max_tilt_after: float = 0.0
    warning_tb: float | None = None  # the daemon's first forecast/LOC state after the change
    warnings_before_change: int = 0
    revert_tb: float | None = None  # the autopilot reported a recipe parameter set back
    #: ESC rows the ground station heard (autopilot clock, rpm): for offline replays
    esc: list[tuple[float | None, tuple[float, ...]]] = field(default_factory=list)
    #: (autopilot time, max(|roll|, |pitch|) in deg) of every ATTITUDE heard
    tilt: list[tuple[float, float]] = field(default_factory=list)
    #: (autopilot time, custom_mode) at every mode change the autopilot's HEARTBEAT reported
    modes: list[tuple[float | None, int]] = field(default_factory=list)
    events: list[dict[str, Any]] = field(default_factory=list)
    texts: list[tuple[float | None, int, str]] = field(default_factory=list)

    @property
    def protect_events(self) -> list[dict[str, Any]]:
        return [e for e in self.events if e["event"] == "protect" and e["what"] != "known_good"]

    @property
    def actions(self) -> list[dict[str, Any]]:
        return [e for e in self.protect_events if e["what"] in ("revert", "set_mode", "failed")]

    @property
    def outcomes(self) -> list[dict[str, Any]]:
        return [e for e in self.protect_events if e["what"] == "outcome"]

    def max_tilt_since(self, tb: float) -> float:
        """Largest tilt (deg) from autopilot time ``tb`` on (0 if nothing was heard then)."""
        return max((a for t, a in self.tilt if t >= tb), default=0.0)

    @property
    def lead_s(self) -> float | None:
        """LOC time minus the first warning (None without both)."""
        if self.loc_tb is None or self.warning_tb is None:
            return None
        return self.loc_tb - self.warning_tb

    @property
    def warn_delay_s(self) -> float | None:
        """First warning minus the gain change."""
        if self.change_tb is None or self.warning_tb is None:
            return None
        return self.warning_tb - self.change_tb


def fly_recipe(
    recipe: str,
    protect: str | None,
    profile: Path,
    tmp: Path,
    *,
    speedup: float = 4.0,
    instance: int | None = None,
    watch_s: float = 16.0,
    daemon_args: tuple[str, ...] = (),
    gcs_revert_after_s: float | None = None,
) -> ProtectRun:
    """Flies ``recipe`` once (module doc); ``protect`` is the ``--protect`` value or None.
    ``gcs_revert_after_s``: the ground station itself sets the recipe's parameters back this
    long (flight time) after the change, the oracle of how early a revert must come."""
    run = ProtectRun(recipe, protect)
    args = ["--profile", str(profile), *daemon_args]
    if protect is not None:
        args += ["--protect", protect]
    changes = RECIPES[recipe]
    names = {n for n, _ in changes}
    with sitl.ardupilot(
        tmp / f"{recipe}-{protect or 'off'}", speedup=speedup, instance=instance
    ) as s:
        gcs = s.gcs
        reported: list[tuple[float | None, str, float]] = []

        def hear(msg: Any) -> None:
            t = msg.get_type()
            if t == "STATUSTEXT" and msg.get_srcComponent() == 191:
                run.texts.append((gcs.tb, int(msg.severity), str(msg.text)))
            elif t == "PARAM_VALUE" and str(msg.param_id) in names:
                reported.append((gcs.tb, str(msg.param_id), float(msg.param_value)))

        gcs.on_message = hear
        d = Daemon(tmp, s.daemon_url, *args)
        try:
            d.wait_ready(30.0)
            before = {n: gcs.get_param(n) for n in names}
            sitl.ardupilot_takeoff(gcs, ALT)
            gcs.fly_for(6.0)
            for n, e in MOVES:
                gcs.goto_local(n, e, ALT)
                gcs.fly_for(6.0)
            gcs.fly_for(3.0)
            run.change_tb = gcs.tb
            for name, value in changes:
                gcs.set_param(name, value)
            if gcs_revert_after_s is not None:
                gcs.fly_for(max(0.0, run.change_tb + gcs_revert_after_s - (gcs.tb or 0.0)))
                for name, _ in changes:
                    gcs.set_param(name, before[name])

            def crashed() -> bool:
                low = gcs.alt is not None and gcs.alt < 1.0 and gcs.armed
                return gcs.loc_time(run.change_tb or 0.0) is not None or low

            k = 0
            while not gcs.fly_for(watch_s / len(WATCH_MOVES), crashed) and k < len(WATCH_MOVES):
                gcs.goto_local(*WATCH_MOVES[k], ALT)
                k += 1
            gcs.fly_for(1.0)
            assert run.change_tb is not None
            run.loc_tb = gcs.loc_time(run.change_tb)
            run.crash = bool(crashed())
            run.max_tilt_after = gcs.max_tilt_deg(run.change_tb)
            run.esc = list(gcs.esc_rpm)
            run.modes = list(gcs.modes)
            run.tilt = [(a.tb, max(abs(a.roll_deg), abs(a.pitch_deg))) for a in gcs.attitude]
        finally:
            d.stop(signal.SIGTERM)
        run.events = read_event_log(d)
    t0 = run.change_tb if run.change_tb is not None else math.inf
    states = [e for e in run.events if e["event"] == "state" and e["t"] is not None]
    warn = [e["t"] for e in states if e["state"] in ("forecast", "loc")]
    run.warnings_before_change = len([t for t in warn if t < t0])
    after = [t for t in warn if t >= t0]
    run.warning_tb = after[0] if after else None
    back = [tb for tb, n, v in reported if tb is not None and tb > t0 and v == before.get(n)]
    run.revert_tb = back[0] if back else None
    return run
