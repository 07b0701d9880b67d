"""Benchmark: tlog reading speed of cbefore's reader vs pymavlink's own ``recv_match`` loop.

Writes an ESC_STATUS tlog (default 10 minutes at 500 Hz, quad, plus ATTITUDE at 500 Hz and
HEARTBEAT at 1 Hz) with pymavlink, then times in the same run:

(a) ``mavutil.mavlink_connection(path, dialect="cbefore")`` + bare ``recv_match()`` loop;
(b) the same with ``recv_match(type=[...])`` for the messages the reader needs;
(c) ``cbefore.sources.read_log(path)`` (Rust decoder ``cbefore-mavlink``; best of ``--repeat``);
(c') ``read_log(path, decoder="pymavlink")`` (Python walk + pymavlink ``MAVLink.decode``);
(d) replay: ``cbefore.stream.run_stream`` over the result (cinego preset).

``--process FILE`` instead times whole processes, in pairs, ``--repeat`` times each (median
wall time and peak RSS from ``/usr/bin/time``): ``cbefore replay FILE --preset cinego --layout
ardupilot-quadx --rate 200 --json`` against a bare pymavlink loop over the same file
(``mavutil.mavlink_connection(FILE, dialect="ardupilotmega")`` + ``recv_match()`` until None,
nothing of cbefore imported), ``cbefore replay --help`` (start-up: imports and parser) and a
process that only runs ``read_log(FILE)``.

Usage: ``python benches/bench_replay.py [--minutes 10] [--rate 500] [--repeat 5]``,
``python benches/bench_replay.py --process FILE [--repeat 5]``.
"""

from __future__ import annotations

import argparse
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
import warnings
from pathlib import Path

from cbefore.profiles import builtin_profile
from cbefore.sources import read_log
from cbefore.sources.mavlink import TlogWriter, load_dialect
from cbefore.stream import run_stream


def write(path: Path, minutes: float, rate: float) -> int:
    n = int(minutes * 60 * rate)
    d = load_dialect()
    msgs = 0
    with path.open("wb") as fh:
        w = TlogWriter(fh)
        for i in range(n):
            t = i / rate
            tu = int(t * 1e6) + 1
            if i % int(rate) == 0:
                w.send(w.mav.heartbeat_encode(2, d.MAV_AUTOPILOT_PX4, 128, 0, 4), t)
                msgs += 1
            rpm = [9000 + (i * 37 + 101 * k) % 400 for k in range(4)]
            w.send(w.mav.esc_status_encode(0, tu, rpm, [0.0] * 4, [0.0] * 4), t)
            w.send(w.mav.attitude_encode(tu // 1000, 0.01, 0.02, 0.0, 0.0, 0.0, 0.0), t + 1e-4)
            msgs += 2
    return msgs


def bare_loop(path: Path, types: list[str] | None) -> tuple[int, float]:
    from pymavlink import mavutil

    t0 = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        conn = mavutil.mavlink_connection(str(path), dialect="cbefore")
        n = 0
        while True:
            m = conn.recv_match(type=types) if types else conn.recv_match()
            if m is None:
                break
            n += 1
        conn.close()
    return n, time.perf_counter() - t0


BARE_LOOP = """
import sys, warnings
from pymavlink import mavutil
warnings.simplefilter("ignore")
conn = mavutil.mavlink_connection(sys.argv[1], dialect="ardupilotmega")
n = 0
while conn.recv_match() is not None:
    n += 1
print(n, "messages")
"""


READ_ONLY = """
import sys
from cbefore.sources import read_log
print(read_log(sys.argv[1])[0].n_samples, "rows")
"""


def timed(cmd: list[str]) -> tuple[float, float, float]:
    """Wall time (s), CPU time (user + system, s) and peak RSS (MiB) of one process."""
    with tempfile.NamedTemporaryFile("r", suffix=".time") as tf:
        subprocess.run(
            ["/usr/bin/time", "-f", "%e %U %S %M", "-o", tf.name, *cmd],
            check=True,
            stdout=subprocess.DEVNULL,
            env={**os.environ, "MAVLINK20": "1"},
        )
        wall, user, system, rss_kb = tf.read().split()[-4:]
    return float(wall), float(user) + float(system), float(rss_kb) / 1024


def processes(path: Path, repeat: int) -> None:
    cli = shutil.which("cbefore") or "cbefore"
    runs = {
        "cbefore replay": [
            cli,
            "replay",
            str(path),
            "--preset",
            "cinego",
            "--layout",
            "ardupilot-quadx",
            "--rate",
            "200",
            "--json",
        ],
        "bare pymavlink loop": [sys.executable, "-c", BARE_LOOP, str(path)],
        "cbefore replay --help": [cli, "replay", "--help"],
        "read_log only": [sys.executable, "-c", READ_ONLY, str(path)],
    }
    res: dict[str, list[tuple[float, float, float]]] = {k: [] for k in runs}
    for _ in range(repeat):  # interleaved: load changes hit every process alike
        for name, cmd in runs.items():
            res[name].append(timed(cmd))
    med = {
        k: (
            statistics.median(w for w, _, _ in v),
            statistics.median(c for _, c, _ in v),
            max(r for _, _, r in v),
        )
        for k, v in res.items()
    }
    print(f"{path.name}, {repeat} interleaved runs each (median wall, median CPU, peak RSS):")
    for name, (wall, cpu, rss) in med.items():
        print(f"  {name:<24} {wall:6.2f} s wall  {cpu:6.2f} s CPU  {rss:6.0f} MiB")
    for i, what in ((0, "wall"), (1, "CPU")):
        ratio = med["cbefore replay"][i] / med["bare pymavlink loop"][i]
        print(f"  cbefore replay / bare loop: {ratio:.2f} of its {what} time (target <= 0.25)")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--minutes", type=float, default=10.0)
    ap.add_argument("--rate", type=float, default=500.0)
    ap.add_argument("--repeat", type=int, default=5, help="runs of the fast paths (best/median)")
    ap.add_argument("--process", type=Path, metavar="FILE", help="time whole processes on FILE")
    args = ap.parse_args()
    if args.process is not None:
        processes(args.process, args.repeat)
        return
    load_dialect()
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "bench.tlog"
        t0 = time.perf_counter()
        total = write(path, args.minutes, args.rate)
        print(
            f"wrote {path.stat().st_size / 1e6:.1f} MB, {total} messages "
            f"({args.minutes:g} min @ {args.rate:g} Hz) in {time.perf_counter() - t0:.1f} s"
        )
        n_a, s_a = bare_loop(path, None)
        print(f"(a) pymavlink recv_match() loop:        {n_a / s_a:>10,.0f} msg/s  ({s_a:.2f} s)")
        n_b, s_b = bare_loop(path, ["ESC_STATUS", "ATTITUDE", "HEARTBEAT"])
        print(f"(b) pymavlink recv_match(type=[...]):   {n_b / s_b:>10,.0f} msg/s  ({s_b:.2f} s)")
        runs = []
        for _ in range(args.repeat):
            t0 = time.perf_counter()
            lg = read_log(path)[0]
            runs.append(time.perf_counter() - t0)
        s_c = statistics.median(runs)
        print(
            f"(c) cbefore read_log (Rust decoder):    {total / s_c:>10,.0f} msg/s  ({s_c:.3f} s "
            f"median of {len(runs)}, first {runs[0]:.3f} s, {lg.n_samples} rows)  -> "
            f"{s_a / s_c:.1f}x faster than (a) (target >= 30x)"
        )
        t0 = time.perf_counter()
        lg_py = read_log(path, decoder="pymavlink")[0]
        s_p = time.perf_counter() - t0
        assert lg_py.n_samples == lg.n_samples
        print(
            f"(c') read_log(decoder='pymavlink'):     {total / s_p:>10,.0f} msg/s  ({s_p:.2f} s)"
            f"  -> {s_a / s_p:.1f}x (a)"
        )
        prof = builtin_profile("cinego", layout="px4-quadx")
        t0 = time.perf_counter()
        res = run_stream(lg, prof)
        s_d = time.perf_counter() - t0
        print(
            f"(d) run_stream (chunked push_many):     {lg.n_samples / s_d:>10,.0f} rows/s  "
            f"({s_d:.2f} s, {len(res)} samples)"
        )


if __name__ == "__main__":
    main()
