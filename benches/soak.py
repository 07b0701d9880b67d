"""Soak: hours of simulated flight through one ``StreamMonitor``, watching memory, CPU and drift.

    python benches/soak.py                      # 2 h of flight at 500 Hz (cinego), ~6 min
    python benches/soak.py --hours 3 --json     # machine-readable summary
    python benches/soak.py --hours 0.33 --rate 200 --pool 2 --flight-s 20   # what the test runs

Phases:
1. ``push_many``: simulated flights (a pool of ``--pool`` flights of ``--flight-s`` seconds,
   cycled) back to back, each after a ``--gap-s`` landing gap, fed in chunks of ``--chunk`` rows.
   RSS (``/proc/self/status`` VmRSS) and CPU time are sampled after every chunk.
2. ``push``: ``--push-minutes`` more minutes of flight one row at a time (the daemon's path).
3. Drift: the long-running stream and a fresh one are both fed the same final flight after a
   gap. A gap restarts the resampler's grid, the windows and the gate, so from the first
   sample after the restart both must produce bit-identical outputs (everything but the
   ``sample`` counter). The fresh monitor is first given one dummy row ``gap + 1 s`` before the
   flight, so that it too enters the flight through a gap (without it the fresh gate would count
   the flight's first row towards settling and activate one sample earlier: the windows would
   then differ by one sample for good, and the compensated running sums by rounding).

"Flat memory" is the RSS growth from the end of warm-up (the first 10 % of the stream) to the
end; the core's buffers are fixed at construction (a ring of 8192 input times, the windows), so
growth means a leak in the core, the bindings or the result arrays.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

import cbefore
from cbefore.sim import simulate


def rss_kb() -> int:
    """Resident set size of this process, kB (Linux /proc)."""
    with open("/proc/self/status") as fh:
        for line in fh:
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    raise RuntimeError("no VmRSS in /proc/self/status")


@dataclass
class SoakResult:
    """What a soak run measured."""

    rate_hz: float
    flight_s_simulated: float
    rows: int
    rows_push: int
    wall_s: float
    cpu_s: float
    rows_per_cpu_s: float
    realtime_factor: float
    rss_start_kb: int
    rss_warm_kb: int
    rss_end_kb: int
    rss_max_kb: int
    rss_growth_after_warmup_kb: int
    rss_samples: list[tuple[float, int]] = field(default_factory=list)
    drift_compared: int = 0
    drift_identical: bool = False
    drift_first_difference: str | None = None
    drift_warning_samples: int = 0
    stats: dict[str, int] = field(default_factory=dict)
    states: dict[str, int] = field(default_factory=dict)
    warnings_issued: int = 0


def make_profile(rate_hz: float) -> cbefore.Profile:
    """cinego, Betaflight Quad-X, an assumed nominal reference; windows rescaled to the rate.

    The threshold is lowered to 0.6 (preset 0.88, which never fires on these simulated crashes
    with an assumed reference) so that the cascade's forecast and LOC paths run in the soak too:
    the soak measures resources and determinism, not detection quality.
    """
    return cbefore.Profile.from_preset(
        "cinego",
        layout="betaflight-quadx",
        nominal=cbefore.Reference.normal(0.4, 0.2),
        rate_hz=None if rate_hz == 500.0 else rate_hz,
        threshold=0.6,
    )


def make_pool(n: int, flight_s: float, rate_hz: float) -> list[tuple[np.ndarray, np.ndarray]]:
    """n simulated flights (nominal and yaw-LOC alternating), (t_s, rpm) each."""
    pool = []
    for i in range(n):
        scenario = "nominal" if i % 2 == 0 else "yaw-loc"
        fl = simulate(scenario, "cinego", seed=100 + i, rate_hz=rate_hz, duration_s=flight_s)
        pool.append((np.asarray(fl.t_s, dtype=np.float64), np.asarray(fl.rpm, dtype=np.float64)))
    return pool


STATES = ["inactive", "warming_up", "nominal", "forecast", "loc", "degraded"]


def first_difference(a: cbefore.RunResult, b: cbefore.RunResult, skip: int) -> str | None:
    """None when every output array but ``sample`` is bit-identical from row ``skip``."""
    da, db = a.to_dict(), b.to_dict()
    for key in da:
        if key == "sample":
            continue
        x, y = np.asarray(da[key])[skip:], np.asarray(db[key])[skip:]
        if x.shape != y.shape:
            return f"{key}: shapes {x.shape} vs {y.shape}"
        # floats bit for bit (NaN payloads too)
        same = x.view(np.uint64) == y.view(np.uint64) if x.dtype.kind == "f" else x == y
        if not np.all(same):
            idx = np.argwhere(~same)[0]
            return f"{key}[{tuple(int(i) for i in idx)}]: {x[tuple(idx)]!r} vs {y[tuple(idx)]!r}"
    return None


def run_soak(
    hours: float = 2.0,
    rate_hz: float = 500.0,
    chunk: int = 20_000,
    pool: int = 4,
    flight_s: float = 60.0,
    gap_s: float = 1.0,
    push_minutes: float = 2.0,
    progress: bool = False,
) -> SoakResult:
    """Runs the three phases; see the module docstring."""
    rss0 = rss_kb()
    flights = make_pool(pool, flight_s, rate_hz)
    profile = make_profile(rate_hz)
    stream = cbefore.StreamMonitor(profile)
    target_rows = int(hours * 3600.0 * rate_hz)
    warm_rows = target_rows // 10
    samples: list[tuple[float, int]] = []
    states = np.zeros(len(STATES), dtype=np.int64)
    warnings = 0
    t_offset = 0.0
    rows = 0
    rss_warm = None
    wall0, cpu0 = time.perf_counter(), time.process_time()
    k = 0
    # Phase 1: push_many, flights back to back.
    while rows < target_rows:
        t, rpm = flights[k % len(flights)]
        k += 1
        t_abs = t + t_offset
        for i in range(0, len(t_abs), chunk):
            res = stream.push_many(t_abs[i : i + chunk], rpm[i : i + chunk])
            st = np.asarray(res.state)
            states += np.bincount(st, minlength=len(STATES))[: len(STATES)]
            warnings += int(np.count_nonzero((st == 3) | (st == 4)))
            rows += min(chunk, len(t_abs) - i)
            samples.append((rows / rate_hz / 3600.0, rss_kb()))
            if rss_warm is None and rows >= warm_rows:
                rss_warm = samples[-1][1]
        t_offset = float(t_abs[-1]) + gap_s
        if progress:
            print(
                f"\r{rows / rate_hz / 3600.0:6.3f} h  RSS {samples[-1][1] / 1024:7.1f} MB", end=""
            )
    # Phase 2: per-row push.
    rows_push = 0
    target_push = int(push_minutes * 60.0 * rate_hz)
    while rows_push < target_push:
        t, rpm = flights[k % len(flights)]
        k += 1
        n = min(len(t), target_push - rows_push)
        for i in range(n):
            outs, _ = stream.push(float(t[i] + t_offset), rpm[i], None)
            for o in outs:
                states[o.state_code] += 1
                warnings += int(o.warning)
        rows_push += n
        t_offset = float(t[n - 1] + t_offset) + gap_s
        samples.append(((rows + rows_push) / rate_hz / 3600.0, rss_kb()))
    wall = time.perf_counter() - wall0
    cpu = time.process_time() - cpu0
    if progress:
        print()
    rss_end = rss_kb()  # before phase 3, whose result arrays hold a whole flight
    # Phase 3: drift against a fresh monitor on the same final flight (a yaw-LOC crash when
    # the pool has one, so that warnings are compared too).
    t, rpm = flights[1 % len(flights)]
    t_abs = t + t_offset
    long_out = stream.push_many(t_abs, rpm)
    fresh = cbefore.StreamMonitor(profile)
    fresh.push(float(t_abs[0] - gap_s - 1.0), rpm[0], None)
    fresh_out = fresh.push_many(t_abs, rpm)
    # Row 0 is computed before the gap's restart (from each stream's own history): skip it.
    diff = first_difference(long_out, fresh_out, skip=1)
    drift_states = np.asarray(long_out.state)[1:]
    rss_warm = rss_warm if rss_warm is not None else samples[0][1]
    total_rows = rows + rows_push
    return SoakResult(
        rate_hz=rate_hz,
        flight_s_simulated=total_rows / rate_hz,
        rows=rows,
        rows_push=rows_push,
        wall_s=wall,
        cpu_s=cpu,
        rows_per_cpu_s=total_rows / cpu if cpu > 0 else math.inf,
        realtime_factor=(total_rows / rate_hz) / wall if wall > 0 else math.inf,
        rss_start_kb=rss0,
        rss_warm_kb=rss_warm,
        rss_end_kb=rss_end,
        rss_max_kb=max(s for _, s in samples),
        rss_growth_after_warmup_kb=rss_end - rss_warm,
        rss_samples=samples[:: max(1, len(samples) // 50)],
        drift_compared=int(len(long_out) - 1),
        drift_identical=diff is None,
        drift_first_difference=diff,
        drift_warning_samples=int(np.count_nonzero((drift_states == 3) | (drift_states == 4))),
        stats=dict(stream.stats),
        states={name: int(n) for name, n in zip(STATES, states, strict=True)},
        warnings_issued=warnings,
    )


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--hours", type=float, default=2.0, help="flight hours in phase 1")
    ap.add_argument("--rate", type=float, default=500.0, help="telemetry and monitor rate, Hz")
    ap.add_argument("--chunk", type=int, default=20_000, help="rows per push_many call")
    ap.add_argument("--pool", type=int, default=4, help="distinct simulated flights, cycled")
    ap.add_argument("--flight-s", type=float, default=60.0, help="length of each flight, s")
    ap.add_argument("--gap-s", type=float, default=1.0, help="landing gap between flights, s")
    ap.add_argument("--push-minutes", type=float, default=2.0, help="phase 2 (per-row push)")
    ap.add_argument("--json", action="store_true", help="print the result as JSON")
    a = ap.parse_args(argv)
    r = run_soak(
        hours=a.hours,
        rate_hz=a.rate,
        chunk=a.chunk,
        pool=a.pool,
        flight_s=a.flight_s,
        gap_s=a.gap_s,
        push_minutes=a.push_minutes,
        progress=not a.json and sys.stderr.isatty(),
    )
    if a.json:
        d: dict[str, Any] = asdict(r)
        print(json.dumps(d, indent=1))
    else:
        print(
            f"simulated {r.flight_s_simulated / 3600:.2f} h at {r.rate_hz:g} Hz "
            f"({r.rows:,} rows push_many + {r.rows_push:,} rows push)\n"
            f"wall {r.wall_s:.1f} s, CPU {r.cpu_s:.1f} s, {r.rows_per_cpu_s:,.0f} rows/CPU-s, "
            f"{r.realtime_factor:.1f}x real time\n"
            f"RSS start {r.rss_start_kb / 1024:.1f} MB, after warm-up {r.rss_warm_kb / 1024:.1f} MB, "
            f"end {r.rss_end_kb / 1024:.1f} MB, max {r.rss_max_kb / 1024:.1f} MB, growth after "
            f"warm-up {r.rss_growth_after_warmup_kb / 1024:+.2f} MB\n"
            f"drift: {r.drift_compared:,} samples compared with a fresh monitor, "
            f"{'bit-identical' if r.drift_identical else 'DIFFERENT: ' + str(r.drift_first_difference)}"
            f" ({r.drift_warning_samples} warning samples among them)\n"
            f"states {r.states}, stats {r.stats}"
        )
    ok = r.drift_identical
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
