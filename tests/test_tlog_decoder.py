"""The Rust tlog decoder (``cbefore._core.decode_tlog``) against pymavlink, message for message.

Every .tlog in ../shared/data/sitl and tlogs written here with pymavlink (MAVLink 1 frames,
signed frames, garbage and bad-CRC frames between records, a truncated last frame,
trimmed-zero payloads, ESC_TELEMETRY_5_TO_8 on an octocopter, unknown message ids, and the
simulator's own tlog) are decoded both ways and compared field by field, with timestamps and
counters; the readers' logs are compared with each other and with the reader as it was before
the Rust decoder (``tests/support/tlog_reference.py``); clean files are also compared with pymavlink's
own ``mavutil`` tlog reader (an independent frame walk).
"""

from __future__ import annotations

import struct
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import pytest

from cbefore import _core
from cbefore.cli import main as cli_main
from cbefore.errors import LogReadError
from cbefore.sources import RotorSpeedLog, read_log
from cbefore.sources._tlog_pymavlink import PymavlinkDecoded, walk_tlog
from cbefore.sources.mavlink import (
    KEPT_MESSAGES,
    TLOG_MESSAGES,
    EscAssembler,
    load_dialect,
    read_tlog,
)
from support import tlog_reference

SITL = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "sitl"
SITL_TLOGS = sorted(SITL.glob("*.tlog")) if SITL.is_dir() else []
_TS = struct.Struct(">Q")


# --------------------------------------------------------------------------- writing tlogs


class _Writer:
    """pymavlink frames with tlog timestamps, MAVLink 1/2, optionally signed."""

    def __init__(self, src_system: int = 1, signed: bool = False) -> None:
        self.mav = load_dialect().MAVLink(None, srcSystem=src_system, srcComponent=1)
        if signed:
            self.mav.signing.secret_key = bytes(range(32))
            self.mav.signing.link_id = 3
            self.mav.signing.timestamp = 123_456_789
            self.mav.signing.sign_outgoing = True
        self.out = bytearray()

    def add(self, msg: Any, t_s: float, v1: bool = False) -> bytes:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", DeprecationWarning)
            frame = msg.pack(self.mav, force_mavlink1=v1)
        self.mav.seq = (self.mav.seq + 1) % 256
        self.out += _TS.pack(round(t_s * 1e6)) + frame
        return frame


def _esc_flight(
    w: _Writer,
    n: int,
    *,
    v1_others: bool = False,
    zeros: bool = False,
    t0: float = 1_700_000_000.0,
    extra: Callable[[_Writer, int, float], None] | None = None,
) -> None:
    d = load_dialect()
    for i in range(n):
        t = t0 + i / 500
        tu = 5_000_000 + i * 2000
        if i % 500 == 0:
            hb = w.mav.heartbeat_encode(2, d.MAV_AUTOPILOT_PX4, 128 if i else 0, 0, 4)
            w.add(hb, t, v1=v1_others)
        idle = zeros and i % 7 < 3
        rpm = [0, 0, 0, 0] if idle else [9000 + (i * 37 + 101 * k) % 400 for k in range(4)]
        volt = [0.0] * 4 if idle else [15.2, 15.1, 0.0, 0.0]
        w.add(w.mav.esc_status_encode(0, tu, rpm, volt, [0.0] * 4), t)
        att = w.mav.attitude_encode(tu // 1000, 0.01 * (i % 50), -0.02, 0.5, 0.0, 0.0, 0.0)
        w.add(att, t + 1e-4, v1=v1_others)
        if extra is not None:
            extra(w, i, t)


def _octo_telemetry(w: _Writer, n: int) -> None:
    d = load_dialect()
    for i in range(n):
        t = 1_700_000_000.0 + i / 200
        if i % 200 == 0:
            w.add(w.mav.heartbeat_encode(14, d.MAV_AUTOPILOT_ARDUPILOTMEGA, 209, 5, 4), t)
        w.add(w.mav.attitude_encode(1000 + i * 5, 0.1, 0.2, 0.3, 0.0, 0.0, 0.0), t)
        z = [0, 0, 0, 0]
        rpm_a = [12000 + (i * 13 + k) % 300 for k in range(4)]
        rpm_b = [0, 0, 0, 0] if i % 11 == 0 else [11000 + (i * 7 + k) % 300 for k in range(4)]
        w.add(w.mav.esc_telemetry_1_to_4_encode([30] * 4, [1500] * 4, z, z, rpm_a, z), t + 2e-4)
        w.add(w.mav.esc_telemetry_5_to_8_encode(z, z, z, z, rpm_b, [i % 65536] * 4), t + 3e-4)
        if i % 20 == 0:  # the vertical state the reader keeps (zeros trimmed at i % 100 == 0)
            vz, alt_error = (0, 0.0) if i % 100 == 0 else (-150 + i % 300, -0.25 * (i % 9))
            gpi = (5 * i, -353_000_000, 1_490_000_000, 584_000 + i, 15_000 - i, 3, -4, vz, 9000)
            w.add(w.mav.global_position_int_encode(*gpi), t + 4e-4)
            nco = (1.5, -2.0, 90, -45, 12, alt_error, 0.0, 0.5)
            w.add(w.mav.nav_controller_output_encode(*nco), t + 5e-4, v1=i % 40 == 0)
        if i % 50 == 0:  # a message the reader does not decode
            w.add(w.mav.sys_status_encode(1, 1, 1, 500, 12000, 300, 80, 0, 0, 0, 0, 0, 0), t)


def _with_garbage(w: _Writer, i: int, t: float) -> None:
    rng = np.random.default_rng(i)
    if i % 97 == 5:
        w.out += rng.integers(0, 256, int(rng.integers(1, 60)), dtype=np.uint8).tobytes()
    if i % 131 == 7:
        w.out += b"\xfd\xfe\x00\xfd"  # start bytes without a plausible timestamp
    if i % 151 == 3:  # a frame of a decoded id with a flipped payload bit: bad CRC
        frame = bytearray(
            w.mav.esc_status_encode(0, 1, [1, 2, 3, 4], [0.0] * 4, [0.0] * 4).pack(w.mav)
        )
        frame[14] ^= 0x08
        w.out += _TS.pack(round(t * 1e6)) + bytes(frame)
    if i % 173 == 9:  # an unknown message id
        frame = bytearray(b"\xfd\x03\x00\x00\x00\x01\x01\x39\x30\x00\x01\x02\x03\x00\x00")
        w.out += _TS.pack(round(t * 1e6)) + bytes(frame)


def _generated(tmp: Path) -> dict[str, Path]:
    files: dict[str, bytes] = {}
    w = _Writer()
    _esc_flight(w, 2500)
    files["esc-status-quad"] = bytes(w.out)
    w = _Writer()
    _esc_flight(w, 2000, zeros=True)
    files["trimmed-zeros"] = bytes(w.out)
    w = _Writer()
    _esc_flight(w, 2000, v1_others=True)
    files["mavlink1-attitude-heartbeat"] = bytes(w.out)
    w = _Writer(signed=True)
    _esc_flight(w, 2000)
    files["signed"] = bytes(w.out)
    w = _Writer()
    _esc_flight(w, 3000, extra=_with_garbage)
    files["garbage-bad-crc-unknown-ids"] = bytes(w.out)
    files["truncated-last-frame"] = files["esc-status-quad"][:-7]
    files["truncated-in-timestamp"] = files["esc-status-quad"] + b"\x00\x01\x02"
    w = _Writer()
    _octo_telemetry(w, 1500)
    files["esc-telemetry-octo-5-to-8"] = bytes(w.out)
    paths = {}
    for name, data in files.items():
        p = tmp / f"{name}.tlog"
        p.write_bytes(data)
        paths[name] = p
    sim = tmp / "simulated.tlog"
    args = ["simulate", "--scenario", "nominal", "--seed", "3", "--duration", "6", "-o", str(sim)]
    assert cli_main(args) == 0
    paths["simulated"] = sim
    return paths


@pytest.fixture(scope="module")
def generated(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    return _generated(tmp_path_factory.mktemp("tlogs"))


GENERATED = [
    "esc-status-quad",
    "trimmed-zeros",
    "mavlink1-attitude-heartbeat",
    "signed",
    "garbage-bad-crc-unknown-ids",
    "truncated-last-frame",
    "truncated-in-timestamp",
    "esc-telemetry-octo-5-to-8",
    "simulated",
]
CLEAN = {
    "esc-status-quad",
    "trimmed-zeros",
    "mavlink1-attitude-heartbeat",
    "signed",
    "esc-telemetry-octo-5-to-8",
    "simulated",
}
FILES = [f"gen:{n}" for n in GENERATED] + [
    pytest.param(f"sitl:{p.name}", marks=pytest.mark.slow) for p in SITL_TLOGS
]


def _path(key: str, generated: dict[str, Path]) -> Path:
    kind, name = key.split(":", 1)
    return generated[name] if kind == "gen" else SITL / name


def _rust(path: Path) -> _core.TlogDecoded:
    return _core.decode_tlog(path.read_bytes(), TLOG_MESSAGES)


def _same(a: npt.NDArray[Any], b: npt.NDArray[Any]) -> bool:
    """Exact equality, floats bit for bit (NaN payloads included)."""
    if a.dtype != b.dtype or a.shape != b.shape:
        return False
    if a.dtype.kind == "f":
        a = a.view(np.uint32 if a.dtype == np.float32 else np.uint64)
        b = b.view(np.uint32 if b.dtype == np.float32 else np.uint64)
    return bool(np.array_equal(a, b))


def _assert_same_log(a: RotorSpeedLog, b: RotorSpeedLog) -> None:
    assert a.n_samples == b.n_samples
    assert _same(a.t_s, b.t_s) and _same(a.rpm, b.rpm)
    assert a.t_log_s is not None and b.t_log_s is not None and _same(a.t_log_s, b.t_log_s)
    assert (a.attitude is None) == (b.attitude is None)
    if a.attitude is not None and b.attitude is not None:
        for x, y in zip(a.attitude, b.attitude, strict=True):
            assert _same(x, y)
    assert (a.armed is None) == (b.armed is None)
    if a.armed is not None and b.armed is not None:
        assert _same(a.armed[0], b.armed[0]) and np.array_equal(a.armed[1], b.armed[1])
    strip = ("decoder",)
    assert {k: v for k, v in a.meta.items() if k not in strip} == {
        k: v for k, v in b.meta.items() if k not in strip
    }
    assert a.motor_order == b.motor_order and a.format == b.format


# --------------------------------------------------------------------------- layouts


def test_message_layouts_and_crc_extra_match_pymavlink() -> None:
    mod = load_dialect()
    infos = _core.tlog_messages()
    assert sorted(m["name"] for m in infos) == sorted(TLOG_MESSAGES)
    assert [m["id"] for m in infos] == sorted(m["id"] for m in infos)
    for m in infos:
        cls = mod.mavlink_map[m["id"]]
        assert cls.msgname == m["name"]
        assert cls.crc_extra == m["crc_extra"], m["name"]
        assert cls.unpacker.size == m["len"], m["name"]
        names = [f[0] for f in m["fields"]]
        assert names == list(cls.ordered_fieldnames), m["name"]
        by_name = dict(zip(cls.fieldnames, cls.fieldtypes, strict=True))
        lengths = dict(zip(cls.ordered_fieldnames, cls.array_lengths, strict=True))
        for fname, mav_type, length, _offset, _ext in m["fields"]:
            assert by_name[fname].replace("_mavlink_version", "") == mav_type
            assert max(lengths[fname], 1) == length


# --------------------------------------------------------------------------- decoding


@pytest.mark.parametrize("key", FILES)
def test_decoded_messages_and_logs_equal_pymavlink_and_the_old_reader(
    key: str, generated: dict[str, Path]
) -> None:
    path = _path(key, generated)
    rust = _rust(path)
    py = PymavlinkDecoded(path.read_bytes(), TLOG_MESSAGES)
    rc, pc = rust.counters(), py.counters()
    assert rc == pc
    n = path.stat().st_size
    accounted = rc["frame_bytes"] + rc["skipped_bytes"] + rc["truncated_bytes"]
    assert accounted + rc["trailing_bytes"] == n  # type: ignore[operator]
    assert rc["frames"] == rc["decoded"] + rc["bad_crc"] + rc["undecoded"]  # type: ignore[operator]
    for name in TLOG_MESSAGES:
        a, b = rust.columns(name), py.columns(name)
        assert list(a) == list(b), name
        for col in a:
            assert _same(a[col], b[col]), f"{name}.{col}"
    assert rc["decoded"] > 0
    del py
    # the reader: both decoders give the same log, and the same as the reader before them
    fast = read_tlog(path)[0]
    slow = read_tlog(path, decoder="pymavlink")[0]
    assert fast.meta["decoder"] == "rust" and slow.meta["decoder"] == "pymavlink"
    _assert_same_log(fast, slow)
    assert list(fast.messages) == list(slow.messages) == KEPT_MESSAGES
    for name, cols in fast.messages.items():
        assert list(cols) == list(slow.messages[name]), name
        for col, a in cols.items():
            assert _same(a, slow.messages[name][col]), f"{name}.{col}"
    _assert_same_log(fast, tlog_reference.read_tlog(path)[0])


def test_generated_files_exercise_what_they_are_named_for(generated: dict[str, Path]) -> None:
    def dec(name: str) -> _core.TlogDecoded:
        return _rust(generated[name])

    c = dec("garbage-bad-crc-unknown-ids").counters()
    assert c["skipped_bytes"] and c["bad_crc"] and c["undecoded"]
    assert dec("truncated-last-frame").counters()["truncated_frames"] == 1
    assert dec("truncated-in-timestamp").counters()["trailing_bytes"] == 3
    assert dec("signed").columns("ESC_STATUS")["signed"].all()
    v1 = dec("mavlink1-attitude-heartbeat")
    assert (v1.columns("ATTITUDE")["protocol"] == 1).all()
    assert (v1.columns("ESC_STATUS")["protocol"] == 2).all()
    tz = dec("trimmed-zeros").columns("ESC_STATUS")
    assert (tz["rpm"] == 0).all(axis=1).any() and (tz["rpm"] != 0).all(axis=1).any()
    stats: dict[str, int] = {}
    lengths = {
        f[1]
        for _, mid, f in walk_tlog(generated["trimmed-zeros"].read_bytes(), stats)
        if mid == 291
    }
    assert min(lengths) < 57 / 2  # MAVLink 2 trimmed the zero tail of ESC_STATUS payloads
    octo = dec("esc-telemetry-octo-5-to-8")
    assert octo.count("ESC_TELEMETRY_5_TO_8") == 1500
    assert octo.counters()["undecoded"] == 30  # the SYS_STATUS frames
    assert octo.count("GLOBAL_POSITION_INT") == octo.count("NAV_CONTROLLER_OUTPUT") == 75
    assert (octo.columns("GLOBAL_POSITION_INT")["vz"] < 0).any()
    assert set(octo.columns("NAV_CONTROLLER_OUTPUT")["protocol"].tolist()) == {1, 2}
    for path in SITL_TLOGS:  # the recorded autopilot streams GLOBAL_POSITION_INT
        assert _rust(path).count("GLOBAL_POSITION_INT") > 100, path.name


@pytest.mark.parametrize("name", sorted(CLEAN))
def test_clean_files_equal_mavutil_reader(name: str, generated: dict[str, Path]) -> None:
    _check_against_mavutil(generated[name])


@pytest.mark.skipif(not SITL_TLOGS, reason="shared SITL tlogs not present")
def test_sitl_tlog_equals_mavutil_reader() -> None:
    _check_against_mavutil(SITL / "ardupilot-copter-4.7dev-sitl-mistuned-crash.tlog")


def _check_against_mavutil(path: Path) -> None:
    from pymavlink import mavutil

    rust = _rust(path)
    want: dict[str, list[Any]] = {n: [] for n in TLOG_MESSAGES}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        conn = mavutil.mavlink_connection(str(path), dialect="cbefore")
        while (m := conn.recv_match(type=TLOG_MESSAGES)) is not None:
            want[m.get_type()].append(m)
        conn.close()
    for name, msgs in want.items():
        cols = rust.columns(name)
        assert cols["time_us"].size == len(msgs), name
        assert [round(m._timestamp * 1e6) for m in msgs] == cols["time_us"].tolist()
        assert [m.get_srcSystem() for m in msgs] == cols["sysid"].tolist()
        assert [m.get_seq() for m in msgs] == cols["seq"].tolist()
        for fname in msgs[0].ordered_fieldnames if msgs else []:
            got = cols[fname]
            exp = np.array([getattr(m, fname) for m in msgs], dtype=got.dtype)
            assert _same(got, exp.reshape(got.shape)), f"{name}.{fname}"


# --------------------------------------------------------------------------- the reader


def _errors(p: Path) -> list[str]:
    """The LogReadError text of both decoders and of the old reader."""
    out = []
    for decoder in ("rust", "pymavlink", "reference"):
        with pytest.raises(LogReadError) as e:
            if decoder == "reference":
                tlog_reference.read_tlog(p)
            else:
                read_tlog(p, decoder="rust" if decoder == "rust" else "pymavlink")
        out.append(str(e.value))
    return out


@pytest.mark.parametrize(
    "data",
    [
        b"\x00" * 3,
        bytes(np.random.default_rng(1).integers(0, 256, 5000, dtype=np.uint8)),
        _TS.pack(1) + b"\xfd\x09\x00",
    ],
    ids=["tiny", "random", "header-only"],
)
def test_bad_files_fail_alike(data: bytes, tmp_path: Path) -> None:
    p = tmp_path / "bad.tlog"
    p.write_bytes(data)
    errors = _errors(p)
    assert errors[0] == errors[1] == errors[2]


def test_no_esc_and_fixed_wing_fail_alike(tmp_path: Path) -> None:
    d = load_dialect()
    w = _Writer()
    for i in range(50):
        w.add(w.mav.attitude_encode(i, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0), 1.0 + i * 0.01)
    (tmp_path / "noesc.tlog").write_bytes(bytes(w.out))
    w = _Writer()
    _esc_flight(w, 600)
    w.out[:0] = _TS.pack(1_699_999_999_000_000) + w.mav.heartbeat_encode(
        1, d.MAV_AUTOPILOT_ARDUPILOTMEGA, 0, 0, 4
    ).pack(w.mav)
    for _ in range(5):
        w.add(w.mav.heartbeat_encode(1, d.MAV_AUTOPILOT_ARDUPILOTMEGA, 0, 0, 4), 1_700_000_001.0)
    (tmp_path / "plane.tlog").write_bytes(bytes(w.out))
    for name in ("noesc", "plane"):
        p = tmp_path / f"{name}.tlog"
        msgs = _errors(p)
        assert msgs[0] == msgs[1] == msgs[2], name


def test_read_log_decoder_option(generated: dict[str, Path], tmp_path: Path) -> None:
    p = generated["esc-status-quad"]
    assert read_log(p, decoder="pymavlink")[0].meta["decoder"] == "pymavlink"
    assert read_log(p)[0].meta["decoder"] == "rust"
    with pytest.raises(LogReadError, match="unknown tlog decoder"):
        read_log(p, decoder="fast")
    csv = tmp_path / "x.csv"
    csv.write_text("t_s,rpm_0\n0,1\n")
    with pytest.raises(LogReadError, match="tlogs only"):
        read_log(csv, decoder="rust")
    with pytest.raises(ValueError, match="decoder must be"):
        read_tlog(p, decoder="fast")  # type: ignore[arg-type]


def test_decode_tlog_rejects_unknown_message_names() -> None:
    with pytest.raises(ValueError, match="not decoded"):
        _core.decode_tlog(b"", ["GPS_RAW_INT"])
    assert _core.decode_tlog(b"").counters()["frames"] == 0


def test_esc_assembler_wrapper_keeps_the_daemon_interface() -> None:
    for bad in (0, 65, -1):
        with pytest.raises(ValueError, match=r"n_motors must be 1\.\.64"):
            EscAssembler(bad)
    old, new = tlog_reference.EscAssembler(), EscAssembler()
    mav = load_dialect().MAVLink(None)
    for i in range(40):
        m = mav.esc_status_encode(
            4 * (i % 2), 1000 + 1000 * (i // 2), [i, 2, 3, 4], [0.0] * 4, [0.0] * 4
        )
        a, b = old.feed(m, i * 0.001), new.feed(m, i * 0.001)
        assert (a is None) == (b is None)
        if a is not None and b is not None:
            assert a[0] == b[0] and np.array_equal(a[1], b[1])
    assert old.groups == new.groups == [0, 4]
    assert (old.emitted, old.incomplete) == (new.emitted, new.incomplete)
    assert new.usec_clock.resets + new.boot_clock.resets == new.clock_resets == 0
    assert _core.EscAssembler.default_max_clock_age_s() == new.max_clock_age_s == 0.05
