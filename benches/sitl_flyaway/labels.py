"""Labels of a recorded SITL vibration flight, from its tlog alone.

Rule (stated in the manifest): the simulator's true altitude (``SIM_STATE.alt``, m AMSL) minus
the true altitude at arming (the last ``SIM_STATE`` before the first armed ``HEARTBEAT``) is
compared with the commanded altitude (``COMMANDED_ALT_M`` above home, constant after take-off).
``flyaway_time_s`` = the first ``SIM_STATE`` after the vibration onset with true altitude
> commanded + 3 m; ``altitude_loss_time_s`` (reported, not a flyaway) = the first one with true
altitude < commanded - 3 m; both only while armed (until the first ``Disarming motors``
STATUSTEXT or disarmed HEARTBEAT: the recorder force-disarms at the end, and the copter then falls) and before the first ground contact after the onset (true altitude
< 0.5 m above home; a copter bouncing back up after a crash has not flown away). ``onset`` = the first ``PARAM_VALUE`` echo of a recipe onset
parameter after arming. Times are tlog receive times mapped onto the reader's ``t_s`` clock
through the reader's own (``t_log_s``, ``t_s``) rows (as the reader maps HEARTBEAT arming).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil

from cbefore.sources import read_log

LABEL_MARGIN_M = 3.0
#: True altitude above home below which the copter is on the ground (a crash, after the onset).
GROUND_M = 0.5
RULE = (
    "flyaway_time_s: first SIM_STATE after the vibration onset with (SIM_STATE.alt - SIM_STATE.alt "
    "at arming) > commanded altitude + 3 m, while armed and before any ground contact (< 0.5 m); "
    "SIM_STATE (10 Hz, so up to 0.1 s late) receive time mapped onto the reader's t_s clock"
)


@dataclass(frozen=True)
class TrueAltitude:
    """The tlog's SIM_STATE altitudes above the arming altitude, on the tlog receive clock."""

    recv_s: np.ndarray  # seconds from the tlog's first message
    above_home_m: np.ndarray
    home_amsl_m: float
    armed_recv_s: float
    onset_recv_s: float | None
    disarmed_recv_s: float  # first "Disarming" STATUSTEXT or disarmed HEARTBEAT after arming


def true_altitude(path: str | os.PathLike[str], onset_params: set[str]) -> TrueAltitude:
    """Walks the tlog with pymavlink: SIM_STATE altitudes, arming and the onset echo."""
    m = mavutil.mavlink_connection(str(path), dialect="ardupilotmega")
    first: float | None = None
    recv: list[float] = []
    alt: list[float] = []
    armed_at: float | None = None
    home: float | None = None
    onset: float | None = None
    disarmed: float | None = None
    while (msg := m.recv_match()) is not None:
        t = float(msg._timestamp)
        first = t if first is None else first
        if msg.get_srcSystem() != 1 or msg.get_srcComponent() != 1:
            continue
        kind = msg.get_type()
        if kind == "SIM_STATE":
            recv.append(t - first)
            alt.append(float(msg.alt))
        elif kind == "HEARTBEAT" and msg.type != mavutil.mavlink.MAV_TYPE_GCS:
            if armed_at is None and msg.base_mode & 128:
                armed_at = t - first
                home = alt[-1] if alt else None
            elif armed_at is not None and disarmed is None and not msg.base_mode & 128:
                disarmed = t - first
        elif (
            kind == "STATUSTEXT"
            and armed_at is not None
            and disarmed is None
            and msg.text.startswith("Disarming")
        ):
            disarmed = t - first  # sent at once; the 1 Hz HEARTBEAT may say it a second later
        elif (
            kind == "PARAM_VALUE"
            and armed_at is not None
            and onset is None
            and msg.param_id in onset_params
        ):
            onset = t - first
    m.close()
    if armed_at is None or home is None:
        raise ValueError(f"{path}: no SIM_STATE before arming, or never armed")
    end = disarmed if disarmed is not None else (recv[-1] if recv else armed_at)
    return TrueAltitude(np.asarray(recv), np.asarray(alt) - home, home, armed_at, onset, end)


@dataclass(frozen=True)
class FlightLabelsSitl:
    """Labels on the reader's ``t_s`` clock (None: never)."""

    onset_s: float | None
    flyaway_time_s: float | None
    altitude_loss_time_s: float | None
    max_above_commanded_m: float
    min_above_commanded_m: float
    ground_contact_s: float | None = None


def label_flight(
    path: str | os.PathLike[str], onset_params: set[str], commanded_alt_m: float
) -> FlightLabelsSitl:
    """The labels of one tlog (module doc)."""
    ta = true_altitude(path, onset_params)
    log = read_log(str(Path(path)))[0]
    assert log.t_log_s is not None, "the tlog reader records receive times"

    def to_ts(r: float) -> float:
        return float(np.interp(r, log.t_log_s, log.t_s))

    if ta.onset_recv_s is None:
        return FlightLabelsSitl(None, None, None, float("nan"), float("nan"), None)
    armed = (ta.recv_s >= ta.onset_recv_s) & (ta.recv_s < ta.disarmed_recv_s)
    hit = np.flatnonzero(armed & (ta.above_home_m < GROUND_M))
    ground = float(ta.recv_s[hit[0]]) if hit.size else None
    after = armed & (ta.recv_s < (ground if ground is not None else np.inf))
    rel = ta.above_home_m[after] - commanded_alt_m
    r = ta.recv_s[after]
    up = np.flatnonzero(rel > LABEL_MARGIN_M)
    down = np.flatnonzero(rel < -LABEL_MARGIN_M)
    return FlightLabelsSitl(
        onset_s=to_ts(ta.onset_recv_s),
        flyaway_time_s=to_ts(r[up[0]]) if up.size else None,
        altitude_loss_time_s=to_ts(r[down[0]]) if down.size else None,
        max_above_commanded_m=float(rel.max()) if rel.size else float("nan"),
        min_above_commanded_m=float(rel.min()) if rel.size else float("nan"),
        ground_contact_s=to_ts(ground) if ground is not None else None,
    )
