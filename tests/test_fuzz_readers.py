"""Fuzzing the flight-log readers with hypothesis: mutated real, SITL and simulated logs.

Property (docs/readers.md "Errors"): ``read_log`` raises only ``LogReadError`` for bad input,
and whatever it returns is well formed: one ``RotorSpeedLog`` per log, numbered in order,
``t_s`` 1-D float and finite, ``rpm`` ``(N, M)`` with ``N == len(t_s) >= 1`` and ``M >= 1``,
``t_log_s`` / ``attitude`` / ``armed`` aligned with their own time arrays, and the helpers
(``measured_rate_hz``, ``loc_time_s``, ``armed_at``, ``to_log_time``) working on it. Time is not
promised to be monotonic (a log's clock may step back; the resampler drops those rows), nor
RPM to be finite (NaN rows are dropped before the monitor), so neither is asserted.

Mutations: truncate, flip bits, overwrite bytes, insert garbage, delete a range, splice a range
of the same file elsewhere, duplicate a range; sometimes a misleading extension or an explicit
(wrong) ``fmt=``. Sources are small prefixes of the shared files (fast; the prefix is itself a
truncation): Betaflight and INDIflight blackbox, PX4 ULog, ArduPilot tlogs and a DataFlash
``.bin`` (tests/data), plus tlog and CSV files written by the simulator.

About 40 s by default; ``CBEFORE_FUZZ_EXAMPLES=5000`` runs that many examples per test.
"""

from __future__ import annotations

import gc
import math
import os
import random
import tempfile
import warnings
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from cbefore.errors import LogReadError
from cbefore.sim import simulate
from cbefore.sim.writers import write_flight
from cbefore.sources import FORMATS, RotorSpeedLog, read_log

DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"
REAL = DATA / "real"
SITL = DATA / "sitl"
TEST_DATA = Path(__file__).resolve().parent / "data"

#: (file, prefix bytes): prefixes keep each example fast (the blackbox reader takes ~3 s on a
#: whole 0.5 MB file); ULog needs its definitions section, about 100 kB in the sample; the
#: DataFlash log's FMT/PARM preamble is ~90 kB, its first ESC message comes after it.
SHARED = [
    (REAL / "betaflight-4.5.1-btfl_003.bbl", 24_000),
    (REAL / "indiflight" / "indiflight-5.0.0-throw-LOG00267.bfl", 40_000),
    (TEST_DATA / "ardupilot-copter-sitl-x-hover-esc50hz.bin", 110_000),
    (REAL / "px4-sitl-hexa-sample_px4_events.ulg", 110_000),
    (SITL / "ardupilot-copter-4.7dev-sitl-mistuned-crash.tlog", 60_000),
    (SITL / "ardupilot-copter-4.7dev-sitl-rate-p-raised-oscillation-no-crash.tlog", 40_000),
]

EXAMPLES = int(os.environ.get("CBEFORE_FUZZ_EXAMPLES", "0"))


def examples(default: int) -> int:
    return EXAMPLES if EXAMPLES > 0 else default


def fuzz_settings(default: int) -> settings:
    return settings(
        max_examples=examples(default),
        deadline=None,
        suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
        derandomize=EXAMPLES == 0,  # the short CI run is reproducible
    )


@pytest.fixture(scope="module")
def sources() -> dict[str, tuple[str, bytes]]:
    """name -> (extension, bytes) of every source file present."""
    out: dict[str, tuple[str, bytes]] = {}
    for path, n in SHARED:
        if path.is_file():
            with path.open("rb") as fh:
                out[path.name] = (path.suffix, fh.read(n))
    with tempfile.TemporaryDirectory() as d:
        flights = [
            simulate("nominal", "cinego", seed=3, duration_s=1.0),
            simulate("yaw-loc", "cinego", seed=5, duration_s=1.0, drop_prob=0.1),
        ]
        for i, fl in enumerate(flights):
            for ext in (".tlog", ".csv"):
                p = Path(d) / f"sim{i}{ext}"
                write_flight(fl, p, labels=False)
                out[p.name] = (ext, p.read_bytes())
    return out


@st.composite
def mutations(draw: st.DrawFn, n: int) -> list[tuple[str, int, int, bytes]]:
    """1-4 edits of a file of n bytes: (kind, position, length, payload)."""
    kinds = st.sampled_from(["truncate", "flip", "set", "insert", "delete", "splice", "dup"])
    pos = st.integers(0, max(n - 1, 0))
    edits = []
    for _ in range(draw(st.integers(1, 4))):
        kind = draw(kinds)
        payload = draw(st.binary(min_size=1, max_size=64)) if kind in ("set", "insert") else b""
        edits.append((kind, draw(pos), draw(st.integers(1, 4096)), payload))
    return edits


def apply(data: bytes, edits: list[tuple[str, int, int, bytes]]) -> bytes:
    b = bytearray(data)
    for kind, pos, length, payload in edits:
        pos = min(pos, len(b))
        if kind == "truncate":
            del b[pos:]
        elif kind == "flip" and b:
            i = pos % len(b)
            b[i] ^= 1 << (length % 8)
        elif kind == "set":
            b[pos : pos + len(payload)] = payload
        elif kind == "insert":
            b[pos:pos] = payload
        elif kind == "delete":
            del b[pos : pos + length]
        elif kind == "splice" and b:
            src = (pos * 7919 + length) % len(b)
            b[pos:pos] = b[src : src + length]
        elif kind == "dup":
            b[pos:pos] = b[pos : pos + length]
    return bytes(b)


def check_log(lg: RotorSpeedLog, index: int) -> None:
    """A returned log is well formed (see the module docstring)."""
    assert isinstance(lg, RotorSpeedLog)
    assert lg.index == index
    assert lg.format in FORMATS
    assert isinstance(lg.meta, dict)
    t, rpm = lg.t_s, lg.rpm
    assert isinstance(t, np.ndarray) and isinstance(rpm, np.ndarray)
    assert t.ndim == 1 and t.dtype.kind == "f"
    assert rpm.ndim == 2 and rpm.dtype.kind == "f"
    assert rpm.shape[0] == t.shape[0] >= 1
    assert rpm.shape[1] >= 1
    assert np.all(np.isfinite(t)), "non-finite timestamps returned"
    if lg.t_log_s is not None:
        assert lg.t_log_s.shape == t.shape
    if lg.attitude is not None:
        at, roll, pitch = lg.attitude
        assert at.ndim == 1 and at.shape == roll.shape == pitch.shape
    if lg.armed is not None:
        at, av = lg.armed
        assert at.shape == av.shape and av.dtype == np.bool_
    assert lg.n_samples == t.shape[0] and lg.n_motors == rpm.shape[1]
    rate = lg.measured_rate_hz
    assert rate >= 0.0 and not math.isnan(rate)
    assert not math.isnan(lg.duration_s)
    lg.loc_time_s()
    armed = lg.armed_at(t)
    assert armed is None or armed.shape == t.shape
    lg.to_log_time(float(t[0]))


def read_mutant(data: bytes, ext: str, fmt: str | None) -> list[RotorSpeedLog] | None:
    """Writes ``data`` to a temporary file and reads it; None when LogReadError (allowed)."""
    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / f"mutant{ext}"
        p.write_bytes(data)
        try:
            logs = read_log(p, fmt)
        except LogReadError as e:
            assert str(p) in str(e) or e.path == "-"
            logs = None
        # Anything else escaping (IndexError, struct.error, ValueError, ...) fails the test.
        gc.collect()  # an unclosed file warns now (ResourceWarning is an error under pytest)
        if logs is None:
            return None
    assert isinstance(logs, list)
    for i, lg in enumerate(logs):
        check_log(lg, i)
    return logs


EXTS = st.sampled_from([None, None, None, ".tlog", ".csv", ".bbl", ".ulg", ".bin"])
FMTS = st.sampled_from([None, None, None, None, "tlog", "ulog", "blackbox", "csv", "dataflash"])


@pytest.mark.parametrize("kind", ["shared", "simulated"])
@fuzz_settings(default=100)
@given(data=st.data())
def test_mutated_logs_raise_only_log_read_error(
    sources: dict[str, tuple[str, bytes]], kind: str, data: st.DataObject
) -> None:
    names = sorted(n for n in sources if n.startswith("sim") == (kind == "simulated"))
    if not names:
        pytest.skip("shared test data not present")
    name = data.draw(st.sampled_from(names), label="source")
    ext, raw = sources[name]
    edits = data.draw(mutations(len(raw)), label="edits")
    ext = data.draw(EXTS, label="ext") or ext
    fmt = data.draw(FMTS, label="fmt")
    read_mutant(apply(raw, edits), ext, fmt)


@fuzz_settings(default=60)
@given(
    head=st.sampled_from(
        [b"", b"ULog\x01\x12\x35", b"H Product:Blackbox", b"\0" * 8 + b"\xfd", b"\xa3\x95\x80"]
    ),
    body=st.binary(max_size=2048),
    ext=st.sampled_from([".tlog", ".ulg", ".bbl", ".csv", ".bin", ""]),
)
def test_random_bytes_behind_magic(head: bytes, body: bytes, ext: str) -> None:
    read_mutant(head + body, ext, None)


CSV_HEAD = "# layout: betaflight-quadx\nt_s,rpm_0,rpm_1,rpm_2,rpm_3,roll_deg,pitch_deg,armed\n"
CELLS = st.sampled_from(
    ["0", "1", "-1", "nan", "inf", "-inf", "", "1e308", "1e-320", "x", "true", "0.002", " ", '"']
)


@fuzz_settings(default=80)
@given(
    rows=st.lists(st.lists(CELLS, min_size=0, max_size=9), min_size=0, max_size=12),
    header=st.sampled_from([CSV_HEAD, "t_s,rpm_0\n", "t_s,rpm_0,rpm_0\n", "", "# only: meta\n"]),
)
def test_csv_cells(rows: list[list[str]], header: str) -> None:
    text = header + "".join(",".join(r) + "\n" for r in rows)
    read_mutant(text.encode(), ".csv", None)


def test_unmutated_sources_read(sources: dict[str, tuple[str, bytes]]) -> None:
    """The sources themselves: the simulated files and the prefixes read."""
    for name, (ext, raw) in sources.items():
        logs = read_mutant(raw, ext, None)
        if name.startswith(("sim", "indiflight")) or ext in (".tlog", ".ulg", ".bin"):
            assert logs, f"{name}: expected rows"


def test_truncated_blackbox_keeps_complete_frames() -> None:
    src = REAL / "betaflight-4.5.1-btfl_003.bbl"
    if not src.is_file():
        pytest.skip("shared test data not present")
    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "cut.bbl"
        p.write_bytes(src.read_bytes()[:250_000])
        logs = read_log(p)
    assert logs and logs[0].n_samples > 1000


def test_corrupt_ulog_closes_its_file() -> None:
    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "bad.ulg"
        # Header + garbage: pyulog raises OSError (seek to a negative offset) mid-parse.
        p.write_bytes(b"ULog\x01\x12\x35" + random.Random(1).randbytes(500))
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", ResourceWarning)
            with pytest.raises(LogReadError):
                read_log(p)
            gc.collect()
        leaks = [w for w in caught if issubclass(w.category, ResourceWarning)]
    assert not leaks, [str(w.message) for w in leaks]
