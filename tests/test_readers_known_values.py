"""Every shared flight log reads, with one rotor-speed value pinned per file.

The pinned values were read independently of cbefore (orangebox frames with eRPM * 100 /
(poles / 2) or omegaUnfiltered * 60 / 2 pi, pyulog ``esc_status``, pymavlink's
``ESC_TELEMETRY_1_TO_4`` and ``DFReader`` ``ESC`` messages), at a row where the motors spin.
A file added to ../shared/data without a row here fails ``test_every_shared_file_is_pinned``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from shared_logs import DATA, HERE, read_shared

# file (relative to ../shared/data, or tests/data), log, row, t_s of the row or None, rpm,
# attitude source, armed flag present
PINNED: list[tuple[str, int, int, float | None, list[float], str, bool]] = [
    ("real/betaflight-4.5.1-acro-2khz-sample-short.bfl", 0, 3000, 1.510071,
     [5742.8571, 3557.1429, 5600.0, 4457.1429], "estimated", True),
    ("real/betaflight-4.5.1-btfl_003.bbl", 0, 3000, 2.95044,
     [6271.4286, 6242.8571, 6600.0, 6228.5714], "estimated", True),
    ("real/betaflight-4.5.1-btfl_004.bbl", 0, 3000, 2.950548,
     [4700.0, 6228.5714, 5814.2857, 4885.7143], "estimated", True),
    ("real/betaflight-4.5.3-7inch-252hz-btfl_005.bbl", 0, 3000, 11.888406,
     [8471.4286, 10128.5714, 8085.7143, 9485.7143], "estimated", True),
    ("real/indiflight/indiflight-5.0.0-throw-LOG00230.bfl", 0, 6000, 11.901473,
     [18869.4101, 21180.3398, 19566.5087, 20282.7059], "logged", True),
    ("real/indiflight/indiflight-5.0.0-throw-LOG00267.bfl", 0, 3000, 5.94872,
     [18936.2551, 20168.1144, 18936.2551, 20912.9595], "logged", True),
    ("real/indiflight/indiflight-5.0.0-throw-LOG00340.bfl", 0, 3000, 5.95081,
     [17981.3255, 19232.2833, 17981.3255, 19604.7059], "logged", True),
    ("real/px4-sitl-hexa-sample_px4_events.ulg", 0, 80, 19.756,
     [3126.0, 3162.0, 3149.0, 3156.0, 0.0, 0.0], "logged", True),
    ("sitl/ardupilot-copter-4.7dev-sitl-ff8-crash.tlog", 0, 10000, None,
     [7893] * 4, "logged", True),
    ("sitl/ardupilot-copter-4.7dev-sitl-mistuned-crash.tlog", 0, 10000, None,
     [8793, 8775, 8793, 8793], "logged", True),
    ("sitl/ardupilot-copter-4.7dev-sitl-nominal-aggressive-1.tlog", 0, 10000, None,
     [7893] * 4, "logged", True),
    ("sitl/ardupilot-copter-4.7dev-sitl-nominal-aggressive-2.tlog", 0, 10000, None,
     [7893] * 4, "logged", True),
    ("sitl/ardupilot-copter-4.7dev-sitl-rate-d-raised-oscillation-no-crash.tlog", 0, 10000,
     None, [8587] * 4, "logged", True),
    ("sitl/ardupilot-copter-4.7dev-sitl-rate-ff-raised-crash.tlog", 0, 10000, None,
     [8587] * 4, "logged", True),
    ("sitl/ardupilot-copter-4.7dev-sitl-rate-p-lowered-crash.tlog", 0, 10000, None,
     [8587] * 4, "logged", True),
    ("sitl/ardupilot-copter-4.7dev-sitl-rate-p-raised-oscillation-no-crash.tlog", 0, 10000,
     None, [8587] * 4, "logged", True),
    # DataFlash t_s is the boot clock: TimeUS 68469268 / 32519487 of the ESC messages
    ("sitl/ardupilot-copter-4.7dev-sitl-ff8-crash-dataflash.bin", 0, 6000, 68.469268,
     [8268.75] * 4, "logged", True),
    ("tests/data/ardupilot-copter-sitl-x-hover-esc50hz.bin", 0, 1000, 32.519487,
     [8175.0, 8193.75, 8193.75, 8193.75], "logged", True),
]  # fmt: skip


def _path(rel: str) -> Path:
    return HERE / Path(rel).name if rel.startswith("tests/") else DATA / rel


@pytest.mark.parametrize(
    ("rel", "log", "row", "t", "rpm", "source", "armed"), PINNED, ids=[r[0] for r in PINNED]
)
def test_pinned_value(
    rel: str, log: int, row: int, t: float | None, rpm: list[float], source: str, armed: bool
) -> None:
    lg = read_shared(_path(rel))[log]
    assert lg.rpm[row] == pytest.approx(rpm, abs=1e-3)
    if t is not None:
        assert lg.t_s[row] == pytest.approx(t, abs=1e-6)
    assert lg.attitude_source == source
    assert lg.attitude is not None and lg.attitude[0].size > 0
    assert (lg.armed is not None and bool(lg.armed[1].any())) is armed


def test_every_shared_file_is_pinned() -> None:
    if not DATA.is_dir():
        pytest.skip("shared test data not present")
    files = sorted(
        str(p.relative_to(DATA)) for p in DATA.rglob("*") if p.is_file() and p.suffix != ".md"
    )
    assert files, "no shared flight logs found"
    pinned = {rel for rel, *_ in PINNED}
    assert sorted(set(files) - pinned) == []


def test_every_log_of_every_file_has_rotor_speed_attitude_and_arming() -> None:
    if not DATA.is_dir():
        pytest.skip("shared test data not present")
    for rel, *_ in PINNED:
        for lg in read_shared(_path(rel)):
            assert lg.n_samples > 100 and np.isfinite(lg.rpm).any(), (rel, lg.index)
            assert lg.attitude_source in ("logged", "estimated"), (rel, lg.index)
            assert lg.armed is not None, (rel, lg.index)
