"""Tests of ``cbefore replay`` (through the command module, and the real CLI when registered)."""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import cbefore
from cbefore import cli
from cbefore.commands import replay
from cbefore.errors import CbeforeError, InputError, TelemetryTooSlowError
from cbefore.profiles import builtin_profile, save_profile
from cbefore.sources import read_log
from cbefore.sources.csvlog import write_csv

DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"
BBL4 = DATA / "real" / "betaflight-4.5.1-btfl_004.bbl"
BBL3 = DATA / "real" / "betaflight-4.5.1-btfl_003.bbl"
ULG = DATA / "real" / "px4-sitl-hexa-sample_px4_events.ulg"
CRASH = DATA / "sitl" / "ardupilot-copter-4.7dev-sitl-mistuned-crash.tlog"
NOMINAL = DATA / "sitl" / "ardupilot-copter-4.7dev-sitl-nominal-aggressive-2.tlog"


def need(p: Path) -> Path:
    if not p.is_file():
        pytest.skip(f"shared test data {p} not present (expected next to the repository)")
    return p


def run_replay(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    """Like cli.main, with replay registered (maps expected errors to exit codes)."""
    p = argparse.ArgumentParser(prog="cbefore")
    sub = p.add_subparsers()
    replay.register(sub)
    args = p.parse_args(["replay", *argv])
    try:
        code = int(args.func(args))
    except TelemetryTooSlowError as e:
        print(f"cbefore: error: {e}", file=sys.stderr)
        code = cli.EXIT_TOO_SLOW
    except (CbeforeError, OSError) as e:
        print(f"cbefore: error: {e}", file=sys.stderr)
        code = cli.EXIT_BAD_INPUT
    out, err = capsys.readouterr()
    return code, out, err


def test_betaflight_replay_json_and_events(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    ev = tmp_path / "ev.jsonl"
    argv = [str(need(BBL4)), "--preset", "cinego", "--layout", "betaflight-quadx", "--json"]
    code, out, err = run_replay([*argv, "--events", str(ev)], capsys)
    assert code == 0, err
    doc = json.loads(out)
    assert doc["profile_rate_hz"] == 500.0 and doc["layout"] == "betaflight-quadx"
    assert [s["log_index"] for s in doc["logs"]] == [0, 1]
    s = doc["logs"][1]
    assert s["duration_s"] == pytest.approx(24.6, abs=0.1)
    assert s["measured_rate_hz"] == pytest.approx(1017, rel=0.01)
    assert s["processed_samples"] == pytest.approx(24.6 * 500, rel=0.01)
    # no attitude logged: estimated from gyro + accelerometer; a level flight, no LOC label
    assert s["attitude_source"] == "estimated" and s["loc_label"] is None
    assert s["resampler"]["accepted"] == s["rows"]
    assert s["resampler"]["gaps"] == 0 and s["degraded_s"] == 0.0
    lines = ev.read_text().splitlines()
    assert len(lines) == sum(d["state_changes"] for d in doc["logs"])
    evs = [json.loads(line) for line in lines]
    assert {e["state"] for e in evs} <= set(cbefore.STATE_NAMES)
    assert evs[0]["state"] == "inactive"
    assert all(cbefore.STATE_NAMES[e["state_code"]] == e["state"] for e in evs)
    assert set(evs[0]["posterior"]) == {"u_p/ma25/ac50", "u_q/ma25/ac50", "u_r/ma25/ac50"}


def test_betaflight_human_summary(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = run_replay(
        [str(need(BBL3)), "--preset", "cinego", "--layout", "betaflight-quadx"], capsys
    )
    assert code == 0
    assert "14.26 s" in out and "1017.3 Hz" in out and "first warning" in out
    assert "LOC label (|roll| or |pitch| > 90 deg, estimated attitude): none" in out
    assert "resampler:" in out


def test_ardupilot_crash_at_200hz(capsys: pytest.CaptureFixture[str]) -> None:
    argv = [str(need(CRASH)), "--preset", "cinego", "--rate", "200"]
    code, out, err = run_replay([*argv, "--layout", "ardupilot-quadplus", "--json"], capsys)
    assert code == 0, err
    s = json.loads(out)["logs"][0]
    assert s["profile_rate_hz"] == 200.0
    assert s["measured_rate_hz"] == pytest.approx(200, rel=0.01)
    assert s["loc_label"]["t_log_s"] == pytest.approx(68.04, abs=0.02)
    assert s["resampler"]["out_of_order"] == 0 and s["resampler"]["duplicates"] == 0
    assert s["first_warning"] is not None and s["first_loc_now"] is not None
    assert s["lead_time_s"] == pytest.approx(s["loc_label"]["t_s"] - s["first_warning"]["t_s"])
    assert s["time_source"].startswith("sender")


def test_ardupilot_at_preset_rate_is_too_slow(capsys: pytest.CaptureFixture[str]) -> None:
    code, _, err = run_replay(
        [str(need(NOMINAL)), "--preset", "cinego", "--layout", "ardupilot-quadplus"], capsys
    )
    assert code == 4
    assert "too slow" in err and "--rate 200" in err


def test_px4_4hz_ulog_refused(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, err = run_replay(
        [str(need(ULG)), "--preset", "cinego", "--layout", "px4-hexax"], capsys
    )
    assert code == 4 and out == ""
    assert "4.0 Hz is too slow" in err and "--rate 4" in err
    assert err.count("\n") == 1


def test_motor_count_mismatch(capsys: pytest.CaptureFixture[str]) -> None:
    code, _, err = run_replay(
        [str(need(BBL3)), "--preset", "cinego", "--layout", "px4-hexax"], capsys
    )
    assert code == 3
    assert "4 rotor speeds" in err and "6 motors" in err


def test_unreadable_input_exit_3(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    p = tmp_path / "x.tlog"
    p.write_bytes(b"\x01" * 100)
    code, _, err = run_replay([str(p), "--preset", "cinego", "--layout", "px4-quadx"], capsys)
    assert code == 3 and str(p) in err and "Traceback" not in err


def test_log_index_selection(capsys: pytest.CaptureFixture[str]) -> None:
    argv = [str(need(BBL4)), "--preset", "cinego", "--layout", "betaflight-quadx"]
    code, out, _ = run_replay([*argv, "--json", "--log-index", "1"], capsys)
    assert code == 0 and [s["log_index"] for s in json.loads(out)["logs"]] == [1]
    code, _, err = run_replay([*argv, "--log-index", "5"], capsys)
    assert code == 3 and "no log 5" in err


def _csv(tmp_path: Path, n: int = 6000, **mods: Any) -> Path:
    t = np.arange(n) / 1000.0
    rng = np.random.default_rng(0)
    rpm = 12_000 + rng.normal(0, 150, (n, 4))
    if "rpm" in mods:
        rpm = mods["rpm"](rpm)
    if "t" in mods:
        t = mods["t"](t)
    p = tmp_path / "s.csv"
    write_csv(p, t, rpm, armed=np.ones(n, dtype=bool), meta={"layout": "betaflight-quadx"})
    return p


def _summary(p: Path, capsys: pytest.CaptureFixture[str]) -> dict[str, Any]:
    code, out, err = run_replay(
        [str(p), "--preset", "cinego", "--layout", "betaflight-quadx", "--json"], capsys
    )
    assert code == 0, err
    s: dict[str, Any] = json.loads(out)["logs"][0]
    return s


def test_nan_and_negative_rpm_degraded(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    def bad(r: np.ndarray[Any, Any]) -> np.ndarray[Any, Any]:
        r[100:150, 1] = np.nan
        r[300:310, 2] = -50
        return r

    s = _summary(_csv(tmp_path, rpm=bad), capsys)
    assert s["degraded"] is True
    assert any("50 rows with NaN" in i for i in s["issues"])
    assert any("10 rows with negative RPM" in i for i in s["issues"])
    assert s["resampler"]["accepted"] == 6000 - 60


def test_stuck_motor_degraded(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    def stuck(r: np.ndarray[Any, Any]) -> np.ndarray[Any, Any]:
        r[1000:3000, 3] = 11_111
        return r

    s = _summary(_csv(tmp_path, rpm=stuck), capsys)
    assert s["degraded"] and any("motor 3 stuck at 11111" in i for i in s["issues"])


def test_time_backwards_and_gap(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    def warp(t: np.ndarray[Any, Any]) -> np.ndarray[Any, Any]:
        t[2000:] -= 0.3  # goes back 0.3 s
        t[4000:] += 60.0  # a one-minute hole
        return t

    s = _summary(_csv(tmp_path, t=warp), capsys)
    assert s["degraded"]
    assert s["resampler"]["out_of_order"] > 0 and s["resampler"]["gaps"] == 1
    assert any("backwards" in i for i in s["issues"])
    assert any("gaps" in i for i in s["issues"])


def test_clean_run_not_degraded(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    s = _summary(_csv(tmp_path), capsys)
    assert s["degraded"] is False and s["issues"] == []


def test_all_rows_invalid(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    p = _csv(tmp_path, n=100, rpm=lambda r: r * np.nan)
    code, _, err = run_replay(
        [str(p), "--preset", "cinego", "--layout", "betaflight-quadx"], capsys
    )
    assert code == 3 and "no row has valid rotor speeds" in err


def test_replay_log_api_raises_documented_types(tmp_path: Path) -> None:
    lg = read_log(_csv(tmp_path, n=50))[0]
    with pytest.raises(InputError):
        replay.replay_log(lg, builtin_profile("cinego", layout="px4-hexax"))


def test_usage_errors(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    p = str(_csv(tmp_path, n=50))
    code, _, err = run_replay([p, "--preset", "cinego"], capsys)
    assert code == 3 and "--layout is required" in err
    code, _, err = run_replay([p, "--layout", "px4-quadx"], capsys)
    assert code == 3 and "--preset NAME or --profile FILE" in err
    code, _, err = run_replay(
        [p, "--preset", "cinego", "--layout", "px4-quadx", "--rate", "x"], capsys
    )
    assert code == 3 and "--rate" in err


def test_profile_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    prof = tmp_path / "p.json"
    save_profile(builtin_profile("cinego", layout="betaflight-quadx"), prof)
    code, out, err = run_replay([str(need(BBL3)), "--profile", str(prof), "--json"], capsys)
    assert code == 0, err
    assert json.loads(out)["layout"] == "betaflight-quadx"


def test_real_cli_subprocess() -> None:
    if "replay" not in cli.COMMANDS:
        pytest.skip("`replay` is not yet registered in cbefore.cli.COMMANDS")
    base = [sys.executable, "-m", "cbefore", "replay"]
    r = subprocess.run(
        [*base, str(need(ULG)), "--preset", "cinego", "--layout", "px4-hexax"],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert r.returncode == 4 and "too slow" in r.stderr and "Traceback" not in r.stderr
    r = subprocess.run(
        [*base, str(need(BBL3)), "--preset", "cinego", "--layout", "betaflight-quadx", "--json"],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["logs"][0]["duration_s"] == pytest.approx(14.26, abs=0.05)
