"""cbefore.mavlink_ids: values generated from the vendored MAVLink XML by cbefore-mavlink.

The expected numbers are typed from MAVLink's common.xml / ardupilotmega.xml (the published
message set), independently of the generator; every name is also checked against the module
pymavlink's generator makes from the full XML (the dialect of the live link).
"""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from cbefore import mavlink_ids as mav


def test_values_are_mavlinks() -> None:
    assert (mav.MAVLINK_MSG_ID_HEARTBEAT, mav.MAVLINK_MSG_ID_ATTITUDE) == (0, 30)
    assert mav.MAVLINK_MSG_ID_ESC_STATUS == 291
    assert mav.MAVLINK_MSG_ID_ESC_TELEMETRY_1_TO_4 == 11030
    assert mav.MAV_CMD_SET_MESSAGE_INTERVAL == 511
    assert (mav.MAV_COMP_ID_AUTOPILOT1, mav.MAV_COMP_ID_ONBOARD_COMPUTER) == (1, 191)
    assert (mav.MAV_AUTOPILOT_ARDUPILOTMEGA, mav.MAV_AUTOPILOT_PX4) == (3, 12)
    assert mav.MAV_AUTOPILOT_INVALID == 8 and mav.MAV_TYPE_ONBOARD_CONTROLLER == 18
    assert mav.MAV_MODE_FLAG_SAFETY_ARMED == 128
    assert (mav.MAV_STATE_BOOT, mav.MAV_STATE_STANDBY) == (1, 3)
    assert (mav.MAV_STATE_ACTIVE, mav.MAV_STATE_CRITICAL) == (4, 5)
    assert (mav.MAV_SEVERITY_CRITICAL, mav.MAV_SEVERITY_WARNING) == (2, 4)
    assert (mav.MAV_SEVERITY_NOTICE, mav.MAV_SEVERITY_INFO) == (5, 6)


def test_tables() -> None:
    # quad, hexa, octo, tri, dodeca, deca; generic multirotor: count unknown
    assert dict(mav.MULTIROTOR_MOTORS) == {2: 4, 13: 6, 14: 8, 15: 3, 29: 12, 35: 10, 43: None}
    # GCS, onboard controller, gimbal, ADS-B, camera ... gripper; never a vehicle
    assert {6, 18, 26, 27, 30, 41, 48} <= mav.NON_VEHICLE_TYPES
    assert not mav.NON_VEHICLE_TYPES & {0, 1, 2, 13, 35, 43}
    assert dict(mav.ESC_TELEMETRY_FIRST_INDEX) == {11030: 0, 11031: 4, 11032: 8}
    assert mav.message_name(291) == "ESC_STATUS" and mav.message_name(99999) == "#99999"
    assert mav.enum_name("MAV_RESULT", 3) == "UNSUPPORTED"
    assert mav.enum_name("MAV_TYPE", 13) == "HEXAROTOR" and mav.enum_name("MAV_TYPE", 999) is None


def test_unknown_name_is_an_attribute_error() -> None:
    with pytest.raises(AttributeError, match="MAV_NO_SUCH_THING"):
        _ = mav.MAV_NO_SUCH_THING  # type: ignore[attr-defined]


def test_every_value_equals_pymavlinks_generated_dialect() -> None:
    from cbefore.sources._dialect import load_dialect

    dialect = load_dialect()
    names = [n for n in mav.__annotations__ if n.isupper() and not n.startswith("_")]
    plain = [n for n in names if n not in ("MULTIROTOR_MOTORS", "NON_VEHICLE_TYPES")]
    plain.remove("ESC_TELEMETRY_FIRST_INDEX")
    assert len(plain) > 20
    for n in plain:
        assert getattr(mav, n) == getattr(dialect, n), n
    for enum in ("MAV_TYPE", "MAV_RESULT", "MAV_AUTOPILOT", "MAV_STATE", "MAV_SEVERITY"):
        for value, entry in dialect.enums[enum].items():
            if not entry.name.endswith("_ENUM_END"):
                assert mav.enum_name(enum, value) == entry.name.removeprefix(f"{enum}_")
    for m in (0, 30, 291, 11030, 11031, 11032):
        assert mav.message_name(m) == dialect.mavlink_map[m].msgname


def test_importing_changes_no_environment_and_loads_no_pymavlink() -> None:
    """Importing the CLI, the readers, the simulator writers and the daemon and reading the
    vocabulary set no MAVLINK20 and import no pymavlink; loading the dialect sets it, before
    mavutil is imported."""
    code = """
import os, sys
os.environ.pop("MAVLINK20", None)
import cbefore.cli, cbefore.mavlink_ids, cbefore.sources.mavlink, cbefore.sim.writers
import cbefore.daemon, cbefore.daemon.runner
cbefore.cli.build_parser()
from cbefore import mavlink_ids as mav
assert mav.MAV_CMD_SET_MESSAGE_INTERVAL == 511 and mav.MULTIROTOR_MOTORS[2] == 4
assert mav.enum_name("MAV_TYPE", 2) == "QUADROTOR"
assert "MAVLINK20" not in os.environ, "set at import"
assert not [m for m in sys.modules if m.startswith("pymavlink")], "pymavlink imported"
from cbefore.sources._dialect import load_dialect
load_dialect()
assert os.environ.get("MAVLINK20") == "1"
from pymavlink import mavutil
mavutil.set_dialect("cbefore")
assert mavutil.mavlink.WIRE_PROTOCOL_VERSION == "2.0", mavutil.mavlink.WIRE_PROTOCOL_VERSION
print("ok")
"""
    env = {k: v for k, v in os.environ.items() if k != "MAVLINK20"}
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=120
    )
    assert out.returncode == 0 and out.stdout.strip() == "ok", out.stderr[-2000:]


def test_link_dialect_has_the_full_dialects_definitions_of_its_messages() -> None:
    """The daemon's small link dialect decodes its messages as the full dialect does (same
    CRC_EXTRA, fields and wire order) and leaves every other one undecoded (UNKNOWN_<id>)."""
    from cbefore.sources._dialect import LINK_MESSAGES, load_dialect, load_link_dialect

    full, link = load_dialect(), load_link_dialect()
    assert len(link.mavlink_map) == len(LINK_MESSAGES)
    for name in LINK_MESSAGES:
        mid = getattr(full, f"MAVLINK_MSG_ID_{name}")
        a, b = full.mavlink_map[mid], link.mavlink_map[mid]
        assert (a.crc_extra, a.fieldnames, a.fieldtypes, a.orders) == (
            b.crc_extra,
            b.fieldnames,
            b.fieldtypes,
            b.orders,
        ), name
    sender = full.MAVLink(None, srcSystem=1, srcComponent=1)
    esc = sender.esc_status_encode(0, 123, [1000, 2000, 3000, 4000], [0.0] * 4, [0.0] * 4)
    other = sender.system_time_encode(5, 6)
    receiver = link.MAVLink(None)
    got = receiver.parse_buffer(bytes(esc.pack(sender)) + bytes(other.pack(sender)))
    assert [m.get_type() for m in got] == [
        "ESC_STATUS",
        f"UNKNOWN_{full.MAVLINK_MSG_ID_SYSTEM_TIME}",
    ]
    assert list(got[0].rpm) == [1000, 2000, 3000, 4000]
