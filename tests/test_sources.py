"""Tests of the flight-log readers (cbefore.sources) on real files and on bad input."""

from __future__ import annotations

import io
import math
import struct
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from cbefore.errors import LogReadError
from cbefore.sources import RotorSpeedLog, read_log
from cbefore.sources.csvlog import write_csv
from cbefore.sources.mavlink import EscAssembler, TlogWriter, load_dialect

DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"
REAL = DATA / "real"
SITL = DATA / "sitl"
BBL3 = REAL / "betaflight-4.5.1-btfl_003.bbl"
BBL4 = REAL / "betaflight-4.5.1-btfl_004.bbl"
ULG = REAL / "px4-sitl-hexa-sample_px4_events.ulg"
CRASH = SITL / "ardupilot-copter-4.7dev-sitl-mistuned-crash.tlog"


def need(p: Path) -> Path:
    if not p.is_file():
        pytest.skip(f"shared test data {p} not present (expected next to the repository)")
    return p


# --------------------------------------------------------------------------- real files


def test_betaflight_003() -> None:
    logs = read_log(need(BBL3))
    assert len(logs) == 1
    lg = logs[0]
    assert lg.format == "blackbox" and lg.motor_order == "betaflight" and lg.index == 0
    assert lg.rpm.shape[1] == 4
    assert lg.meta["motor_poles"] == 14
    assert lg.duration_s == pytest.approx(14.3, abs=0.1)
    assert lg.measured_rate_hz == pytest.approx(1017, rel=0.01)
    # no attitude logged: estimated from gyro + accelerometer, a level flight (no LOC label)
    assert lg.attitude_source == "estimated" and lg.loc_time_s() is None
    # eRPM/100 * 100 / 7: flying speeds are thousands of RPM, well below 40k
    assert 10_000 < lg.rpm.max() < 40_000
    assert lg.armed is not None and lg.armed[1].any()


def test_betaflight_004_two_logs() -> None:
    logs = read_log(need(BBL4))
    assert [lg.index for lg in logs] == [0, 1]
    assert logs[0].duration_s == pytest.approx(3.5, abs=0.1)
    assert logs[1].duration_s == pytest.approx(24.6, abs=0.1)
    for lg in logs:
        assert lg.measured_rate_hz == pytest.approx(1017, rel=0.01)
        assert np.all(np.diff(lg.t_s) > 0)


def test_px4_ulog_hexa() -> None:
    lg = read_log(need(ULG))[0]
    assert lg.format == "ulog" and lg.motor_order == "px4"
    assert lg.rpm.shape[1] == 6
    assert lg.measured_rate_hz == pytest.approx(4.0, rel=0.05)
    assert lg.duration_s == pytest.approx(31, abs=0.5)
    assert lg.attitude is not None and lg.loc_time_s() is None
    assert lg.armed is not None and lg.armed[1].any() and not lg.armed[1].all()


def test_ardupilot_sitl_crash_tlog() -> None:
    lg = read_log(need(CRASH))[0]
    assert lg.format == "tlog" and lg.motor_order == "ardupilot"
    assert lg.meta["vehicle_type"] == "QUADROTOR"
    assert lg.meta["rpm_message"] == "ESC_TELEMETRY"
    assert lg.rpm.shape[1] == 4
    assert lg.measured_rate_hz == pytest.approx(200, rel=0.01)
    # first ESC message ~4.96 s after the log's first message; log runs 75 s
    assert lg.t_log_s is not None
    assert lg.t_log_s[0] == pytest.approx(4.96, abs=0.05)
    assert lg.t_log_s[-1] == pytest.approx(80.1, abs=0.3)
    assert np.all(np.diff(lg.t_s) > 0), "the sender clock must be monotone"
    loc = lg.loc_time_s()
    assert loc is not None
    assert lg.to_log_time(loc) == pytest.approx(68.04, abs=0.02)
    assert lg.to_log_time(loc) - lg.t_log_s[0] == pytest.approx(63.08, abs=0.02)
    assert lg.armed is not None and lg.armed[1].any()


@pytest.mark.parametrize(
    ("name", "loc"),
    [
        ("rate-p-lowered-crash", 90.14),
        ("rate-ff-raised-crash", 84.91),
        ("nominal-aggressive-1", None),
        ("rate-p-raised-oscillation-no-crash", None),
    ],
)
def test_ardupilot_sitl_loc_labels(name: str, loc: float | None) -> None:
    lg = read_log(need(SITL / f"ardupilot-copter-4.7dev-sitl-{name}.tlog"))[0]
    t = lg.loc_time_s()
    if loc is None:
        assert t is None
    else:
        assert t is not None and lg.to_log_time(t) == pytest.approx(loc, abs=0.02)


# --------------------------------------------------------------------------- tlog writing


def _hb(w: TlogWriter, t: float, mav_type: int = 2, armed: bool = True) -> None:
    d = load_dialect()
    w.send(w.mav.heartbeat_encode(mav_type, d.MAV_AUTOPILOT_PX4, 128 if armed else 0, 0, 4), t)


def write_esc_status_tlog(
    path: Path,
    n: int = 2000,
    rate: float = 500.0,
    n_esc: int = 4,
    mav_type: int = 2,
    rpm_fn: Any = None,
    time_usec_fn: Any = None,
) -> None:
    with path.open("wb") as fh:
        w = TlogWriter(fh)
        _hb(w, 0.0, mav_type)
        for i in range(n):
            t = 0.01 + i / rate
            if i % 500 == 0:
                _hb(w, t, mav_type)
            tu = time_usec_fn(i) if time_usec_fn else int(1_000_000 + i * 1e6 / rate)
            vec = rpm_fn(i) if rpm_fn else [10_000 + 10 * k + (i % 7) for k in range(n_esc)]
            for g in range(0, n_esc, 4):
                part = [*vec[g : g + 4], 0, 0, 0, 0][:4]
                w.send(w.mav.esc_status_encode(g, tu, part, [0.0] * 4, [0.0] * 4), t + 1e-5 * g)
            w.send(w.mav.attitude_encode(tu // 1000, 0.1, -0.2, 0.0, 0.0, 0.0, 0.0), t + 5e-5)


def test_esc_status_roundtrip_quad(tmp_path: Path) -> None:
    p = tmp_path / "q.tlog"
    write_esc_status_tlog(p)
    lg = read_log(p)[0]
    assert lg.rpm.shape == (2000, 4)
    assert lg.meta["rpm_message"] == "ESC_STATUS" and lg.motor_order == "px4"
    assert lg.measured_rate_hz == pytest.approx(500, rel=1e-6)
    assert lg.rpm[0].tolist() == [10_000, 10_010, 10_020, 10_030]
    assert lg.attitude is not None
    assert lg.attitude[1][0] == pytest.approx(math.degrees(0.1), rel=1e-6)


def test_esc_status_hexa_assembles_two_messages_and_trims(tmp_path: Path) -> None:
    p = tmp_path / "h.tlog"
    write_esc_status_tlog(p, n_esc=6, mav_type=13)
    lg = read_log(p)[0]
    assert lg.rpm.shape == (2000, 6)
    assert lg.rpm[5, 4:].tolist() == [10_040 + 5, 10_050 + 5]
    assert lg.meta["vehicle_type"] == "HEXAROTOR"


def test_zero_rpm_decodes_despite_mavlink2_trimming(tmp_path: Path) -> None:
    p = tmp_path / "z.tlog"
    write_esc_status_tlog(p, n=100, rpm_fn=lambda i: [0, 0, 0, 0] if i < 50 else [0, 0, 0, 7])
    lg = read_log(p)[0]
    assert lg.rpm.shape == (100, 4)
    assert not lg.rpm[:50].any() and lg.rpm[60].tolist() == [0, 0, 0, 7]


def test_time_usec_reset_keeps_clock_monotone(tmp_path: Path) -> None:
    p = tmp_path / "r.tlog"
    write_esc_status_tlog(
        p, n=1000, time_usec_fn=lambda i: int(5e6 + i * 2000) if i < 500 else int((i - 500) * 2000)
    )
    lg = read_log(p)[0]
    assert np.all(np.diff(lg.t_s) > 0)
    assert lg.meta["clock_resets"] >= 1
    assert lg.measured_rate_hz == pytest.approx(500, rel=1e-3)


def test_time_usec_absent_uses_receive_time(tmp_path: Path) -> None:
    p = tmp_path / "a.tlog"
    write_esc_status_tlog(p, n=200, time_usec_fn=lambda i: 0)
    lg = read_log(p)[0]
    assert lg.meta["receive_time_rows"] == 200
    assert lg.measured_rate_hz == pytest.approx(500, rel=1e-3)


def test_esc_assembler_live_learning() -> None:
    mav = load_dialect().MAVLink(None)
    asm = EscAssembler()
    out = []
    for i in range(5):
        for g in (0, 4):
            m = mav.esc_status_encode(
                g, 1000 * (i + 1), [g + 1, g + 2, g + 3, g + 4], [0.0] * 4, [0.0] * 4
            )
            r = asm.feed(m, 0.001 * i)
            if r is not None:
                out.append(r)
    assert asm.groups == [0, 4]
    assert len(out) == 4  # the first cycle is used to learn the groups
    assert out[0][1].tolist() == [1, 2, 3, 4, 5, 6, 7, 8]


# --------------------------------------------------------------------------- bad input


def test_missing_file(tmp_path: Path) -> None:
    with pytest.raises(LogReadError, match="no such file"):
        read_log(tmp_path / "nope.tlog")


@pytest.mark.parametrize("ext", [".tlog", ".ulg", ".bbl", ".csv"])
def test_empty_file(tmp_path: Path, ext: str) -> None:
    p = tmp_path / f"empty{ext}"
    p.write_bytes(b"")
    with pytest.raises(LogReadError, match="empty file") as e:
        read_log(p)
    assert str(p) in str(e.value)


@pytest.mark.parametrize("ext", [".tlog", ".ulg", ".bbl", ".csv", ".bin"])
def test_random_bytes(tmp_path: Path, ext: str) -> None:
    p = tmp_path / f"random{ext}"
    p.write_bytes(np.random.default_rng(1).bytes(20_000))
    with pytest.raises(LogReadError) as e:
        read_log(p)
    assert str(p) in str(e.value) and "\n" not in str(e.value)


def test_truncated_tlog_reads_what_is_there(tmp_path: Path) -> None:
    p = tmp_path / "t.tlog"
    write_esc_status_tlog(p, n=1000)
    data = p.read_bytes()
    p.write_bytes(data[: len(data) // 2 + 5])
    lg = read_log(p)[0]
    assert 400 < lg.n_samples < 600
    assert lg.meta["truncated_frames"] == 1


def test_truncated_tlog_header_only(tmp_path: Path) -> None:
    p = tmp_path / "t.tlog"
    write_esc_status_tlog(p, n=10)
    p.write_bytes(p.read_bytes()[:20])
    with pytest.raises(LogReadError):
        read_log(p)


def test_truncated_ulog(tmp_path: Path) -> None:
    p = tmp_path / "t.ulg"
    p.write_bytes(need(ULG).read_bytes()[:3000])
    with pytest.raises(LogReadError) as e:
        read_log(p)
    assert str(p) in str(e.value)


def test_truncated_blackbox(tmp_path: Path) -> None:
    p = tmp_path / "t.bbl"
    p.write_bytes(need(BBL3).read_bytes()[:60_000])
    try:
        logs = read_log(p)
    except LogReadError as e:
        assert str(p) in str(e)
    else:  # orangebox reads the complete frames
        assert logs[0].duration_s < 14.0


def test_tlog_without_esc_messages(tmp_path: Path) -> None:
    p = tmp_path / "noesc.tlog"
    with p.open("wb") as fh:
        w = TlogWriter(fh)
        for i in range(50):
            _hb(w, i * 0.1)
            w.send(w.mav.attitude_encode(i * 100, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0), i * 0.1)
    with pytest.raises(LogReadError, match="no ESC_STATUS or ESC_TELEMETRY"):
        read_log(p)


def test_tlog_of_fixed_wing_refused(tmp_path: Path) -> None:
    p = tmp_path / "plane.tlog"
    write_esc_status_tlog(p, n=100, mav_type=1)
    with pytest.raises(LogReadError, match=r"FIXED_WING.*not a multirotor"):
        read_log(p)


def test_tlog_with_garbage_in_the_middle(tmp_path: Path) -> None:
    p = tmp_path / "g.tlog"
    write_esc_status_tlog(p, n=1000)
    data = p.read_bytes()
    mid = len(data) // 2
    p.write_bytes(data[:mid] + b"\x00\xfd" * 37 + data[mid:])
    lg = read_log(p)[0]
    assert lg.n_samples >= 995
    assert lg.meta["skipped_bytes"] > 0


def test_csv_roundtrip_and_meta(tmp_path: Path) -> None:
    p = tmp_path / "s.csv"
    t = np.arange(100) / 500
    write_csv(
        p,
        t,
        np.full((100, 4), 9000.0),
        roll_deg=t * 0,
        pitch_deg=t * 1000,
        armed=t > 0.05,
        meta={"layout": "betaflight-quadx"},
    )
    lg = read_log(p)[0]
    assert lg.motor_order == "betaflight" and lg.meta["layout"] == "betaflight-quadx"
    assert lg.measured_rate_hz == pytest.approx(500)
    loc = lg.loc_time_s()
    assert loc is not None and loc == pytest.approx(t[np.argmax(t * 1000 > 90)])


@pytest.mark.parametrize(
    ("text", "problem"),
    [
        ("t,rpm_0\n0,1\n", "header must start with `t_s`"),
        ("t_s,rpm_0,rpm_2\n0,1,2\n", "consecutive"),
        ("t_s,rpm_0,rmp_1\n0,1,2\n", "unknown or repeated"),
        ("t_s,rpm_0\n", "no data rows"),
        ("t_s,rpm_0\n0,abc\n", "bad data row"),
        ("t_s,rpm_0\n0,1,2\n", "rows have 3 fields"),
        ("t_s,rpm_0,roll_deg\n0,1,2\n", "come together"),
        ("t_s,rpm_0\nnan,1\n", "non-finite timestamps"),
    ],
)
def test_csv_bad(tmp_path: Path, text: str, problem: str) -> None:
    p = tmp_path / "bad.csv"
    p.write_text(text)
    with pytest.raises(LogReadError, match=problem) as e:
        read_log(p)
    assert str(p) in str(e.value)


def test_unknown_format(tmp_path: Path) -> None:
    p = tmp_path / "x.txt"
    p.write_text("hello")
    with pytest.raises(LogReadError, match="unknown log format"):
        read_log(p)
    with pytest.raises(LogReadError, match="unknown format"):
        read_log(p, fmt="px4-csv")


def test_rotor_speed_log_is_frozen() -> None:
    lg = RotorSpeedLog("x", "csv", 0, np.zeros(2), np.zeros((2, 4)), "unknown")
    with pytest.raises(AttributeError):
        lg.index = 1  # type: ignore[misc]


def test_tlog_magic_detected_without_extension(tmp_path: Path) -> None:
    p = tmp_path / "noext"
    write_esc_status_tlog(p, n=50)
    assert read_log(p)[0].format == "tlog"


def test_pymavlink_struct_layout_unchanged() -> None:
    # ESC_STATUS must have PX4's CRC_EXTRA (10) or PX4 streams would not decode
    d = load_dialect()
    assert d.MAVLink_esc_status_message.crc_extra == 10
    assert d.MAVLINK_MSG_ID_ESC_STATUS == 291
    buf = io.BytesIO()
    TlogWriter(buf).send(
        TlogWriter(io.BytesIO()).mav.esc_status_encode(4, 1, [1, -2, 3, 0], [0.0] * 4, [0.0] * 4),
        1.0,
    )
    assert struct.unpack(">Q", buf.getvalue()[:8])[0] == 1_000_000
