"""Python-side benchmark of the engine: Monitor.step per sample, Monitor.run on an (N, 4) array,
and the plain per-sample numpy/scipy chain (tests/support/plain_chain.py) on the same CineGo data.

    python benches/bench_python.py            # N = 20000 for cbefore, 1500 for the plain chain
    python benches/bench_python.py --quick    # N = 4000 / 1000

The plain chain is too slow for the full N: it runs on the first samples past the warm-up
(all windows full, the steady-state cost) and its cost is extrapolated per sample. cbefore is
timed on the full array; the warm-up share is small. Wall clock, best of `--repeat` runs.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))

import cbefore
from support.plain_chain import PlainConfig, PlainMonitor, loc_like_rpm


def best_of(repeat: int, fn) -> float:
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="small N, one repeat")
    ap.add_argument("--n", type=int, default=None, help="samples for cbefore")
    ap.add_argument("--n-plain", type=int, default=None, help="samples for the plain chain")
    ap.add_argument("--repeat", type=int, default=None)
    a = ap.parse_args()
    n = a.n or (4000 if a.quick else 20_000)
    n_plain = a.n_plain or (1000 if a.quick else 1500)
    repeat = a.repeat or (1 if a.quick else 3)

    profile = cbefore.Profile.from_preset(
        "cinego",
        layout="betaflight-quadx",
        nominal=cbefore.Reference.normal(0.45, 0.28),
        settle_time_s=0.0,
    )
    rpm = loc_like_rpm(n, seed=0, ramp_start=0.5)
    warm = profile.warmup_samples
    rows = [r.tolist() for r in rpm]

    def run_once():
        cbefore.Monitor(profile).run(rpm)

    def step_once():
        m = cbefore.Monitor(profile)
        step = m.step
        for r in rows:
            step(r)

    t_run = best_of(repeat, run_once) / n
    t_step = best_of(repeat, step_once) / n

    # plain chain: warm up untimed, then time n_plain steady-state samples
    pm = PlainMonitor(PlainConfig.from_profile_json(profile.to_json()))
    for r in rpm[:warm]:
        pm.step(r)
    seg = rpm[warm : warm + n_plain]
    t0 = time.perf_counter()
    for r in seg:
        pm.step(r)
    t_plain = (time.perf_counter() - t0) / len(seg)

    us = 1e6
    print(
        f"cbefore {cbefore.__version__}, CineGo preset (windows {profile.detector_windows}, "
        f"MA 25, AC1 50, K=3), betaflight-quadx, LOC-like synthetic rotor speeds"
    )
    print(
        f"cbefore: N = {n} samples (best of {repeat}); plain chain: {len(seg)} steady-state "
        f"samples after {warm} warm-up samples, extrapolated per sample"
    )
    print()
    print(f"{'path':<34}{'us/sample':>12}{'samples/s':>14}{'plain / path':>14}")
    print("-" * 74)
    for name, t in (
        ("Monitor.run (N, 4) array", t_run),
        ("Monitor.step per sample (Python)", t_step),
        ("plain numpy/scipy per sample", t_plain),
    ):
        print(f"{name:<34}{t * us:>12.3f}{1 / t:>14,.0f}{t_plain / t:>13.0f}x")
    print()
    print(
        f"ratio run/plain  = 1/{t_plain / t_run:.0f}  (speed-up {t_plain / t_run:.0f}x, target >= 500x)"
    )
    print(
        f"ratio step/plain = 1/{t_plain / t_step:.0f}  (speed-up {t_plain / t_step:.0f}x, target >= 500x)"
    )


if __name__ == "__main__":
    main()
