"""Logs at rates other than the presets' 500 Hz, end to end through the CLI.

The 2 kHz acro log (Betaflight 4.5.1) and the 252 Hz 7-inch log (Betaflight 4.5.3, 3 logs)
through ``cbefore replay``, ``calibrate`` and ``evaluate``; ArduPilot DataFlash logs (ESC at
100 Hz and 50 Hz) through ``replay``. Faster telemetry is resampled down to the profile's
rate; slower telemetry is refused (exit 4) with a message that names the option that fits the
log (``--rate <measured>``) and, for DataFlash, the ArduPilot parameters behind the rate.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from cbefore import cli
from cbefore.profiles import load_profile
from shared_logs import ACRO_2KHZ, SEVEN_INCH_252HZ, SHARED_BIN, SITL_BIN_50HZ, need

PRESET = ["--preset", "cinego", "--layout", "betaflight-quadx"]


def run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    code = cli.main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def evaluate(
    capsys: pytest.CaptureFixture[str], tmp_path: Path, log: Path, profile: Path
) -> list[dict[str, Any]]:
    """``cbefore evaluate --json`` over a folder holding only ``log``; its flights."""
    data = tmp_path / "ds"
    data.mkdir()
    (data / log.name).symlink_to(log)
    code, out, err = run(capsys, "evaluate", str(data), "--profile", str(profile), "--json")
    assert code == 0, err
    flights: list[dict[str, Any]] = json.loads(out)["flights"]
    return flights


@pytest.fixture(scope="module")
def profile_252(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The cinego preset calibrated at 252 Hz on the 7-inch log's three logs."""
    out = tmp_path_factory.mktemp("p") / "p252.json"
    code = cli.main(
        ["calibrate", str(need(SEVEN_INCH_252HZ)), *PRESET, "--rate", "252", "-o", str(out)]
    )
    assert code == 0
    return out


def test_replay_2khz_is_resampled_to_the_profile_rate(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = run(capsys, "replay", str(need(ACRO_2KHZ)), *PRESET, "--json")
    assert code == 0
    (s,) = json.loads(out)["logs"]
    assert s["measured_rate_hz"] == pytest.approx(1988, abs=2)
    assert s["profile_rate_hz"] == 500 and s["resampler"]["too_slow"] == 0
    assert s["processed_samples"] == pytest.approx(500 * s["duration_s"], abs=5)
    # attitude estimated from the gyro: the acro flips are eq.-1 labels
    assert s["attitude_source"] == "estimated" and s["meta"]["attitude_source"] == "estimated"
    assert s["loc_label"]["t_s"] == pytest.approx(3.44, abs=0.01)
    code, out, _ = run(capsys, "replay", str(ACRO_2KHZ), *PRESET)
    assert "LOC label (|roll| or |pitch| > 90 deg, estimated attitude): 3.44 s" in out


def test_replay_252hz_needs_a_rate_scaled_profile(capsys: pytest.CaptureFixture[str]) -> None:
    code, _, err = run(capsys, "replay", str(need(SEVEN_INCH_252HZ)), *PRESET)
    assert code == cli.EXIT_TOO_SLOW
    assert "252.3 Hz is too slow" in err and "`--rate 252`" in err
    code, out, _ = run(capsys, "replay", str(SEVEN_INCH_252HZ), *PRESET, "--rate", "252", "--json")
    assert code == 0
    logs = json.loads(out)["logs"]
    assert [s["profile_rate_hz"] for s in logs] == [252, 252, 252]
    assert all(s["resampler"]["too_slow"] == 0 for s in logs)
    # log 2 is flown in acro mode (flightModeFlags 1) with two flips: estimated > 90 deg
    assert [s["loc_label"] is not None for s in logs] == [False, False, True]
    assert logs[2]["loc_label"]["t_s"] == pytest.approx(126.49, abs=0.05)


def test_calibrate_refuses_252hz_without_rate(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    out = tmp_path / "p.json"
    code, _, err = run(capsys, "calibrate", str(need(SEVEN_INCH_252HZ)), *PRESET, "-o", str(out))
    assert code == cli.EXIT_TOO_SLOW and "252.3 Hz is too slow" in err
    assert not out.exists()


def test_calibrate_too_slow_message_names_its_rate_option(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    code, _, err = run(
        capsys, "calibrate", str(need(SEVEN_INCH_252HZ)), *PRESET, "-o", str(tmp_path / "p.json")
    )
    assert code == cli.EXIT_TOO_SLOW and "--rate 252" in err


def test_calibrate_and_evaluate_at_252hz(
    capsys: pytest.CaptureFixture[str], profile_252: Path, tmp_path: Path
) -> None:
    assert load_profile(profile_252).sample_rate_hz == 252
    flights = evaluate(capsys, tmp_path, SEVEN_INCH_252HZ, profile_252)
    assert [f["rate_hz"] for f in flights] == pytest.approx([252.3] * 3, abs=0.1)
    # labels from the estimated attitude (eq. 1): log 2's flips make it a LOC flight
    assert {f["label_source"] for f in flights} == {"attitude (estimated)"}
    assert sorted(f["category"] for f in flights) == ["loc", "nominal", "nominal"]


def test_calibrate_and_evaluate_at_2khz(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    prof = tmp_path / "p2k.json"
    code, _, err = run(capsys, "calibrate", str(need(ACRO_2KHZ)), *PRESET, "-o", str(prof))
    assert code == 0, err
    assert load_profile(prof).sample_rate_hz == 500
    (flight,) = evaluate(capsys, tmp_path, ACRO_2KHZ, prof)
    assert flight["label_source"] == "attitude (estimated)"


# The shared SITL flights are Quad-Plus (`--model quad`); the test file made here is a Quad-X.
@pytest.mark.parametrize(
    ("path", "rate", "layout"),
    [(SHARED_BIN, 100, "ardupilot-quadplus"), (SITL_BIN_50HZ, 50, "ardupilot-quadx")],
)
def test_replay_dataflash_names_the_ardupilot_rate_parameters(
    capsys: pytest.CaptureFixture[str], path: Path, rate: int, layout: str
) -> None:
    args = ["replay", str(need(path)), "--preset", "cinego", "--layout", layout]
    code, _, err = run(capsys, *args)
    assert code == cli.EXIT_TOO_SLOW
    assert f"`--rate {rate}`" in err
    for param in ("SERVO_BLH_TRATE", "LOG_FILE_RATEMAX"):
        assert param in err
    code, out, err = run(capsys, *args, "--rate", str(rate), "--json")
    assert code == 0, err
    (s,) = json.loads(out)["logs"]
    assert s["format"] == "dataflash" and s["profile_rate_hz"] == rate
    assert s["attitude_source"] == "logged"
