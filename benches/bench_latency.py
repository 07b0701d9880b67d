"""Receipt-to-alert latency and CPU use of ``cbefore monitor`` at 500 Hz ESC telemetry.

Runs the real daemon (``python -m cbefore monitor`` subprocess) against the fake autopilot of
``tests/support/fake_autopilot.py`` streaming simulated yaw-LOC flights in real time (PX4 style:
ESC_STATUS at 500 Hz + ATTITUDE 50 Hz over UDP on loopback), and reports:

* end to end (state changes caused by a packet; degraded comes from the gap timer): fake autopilot sends the ESC_STATUS packet that triggers a state change ->
  the daemon's STATUSTEXT arrives back at the fake autopilot (both monotonic, same host);
* in the daemon: receipt of that packet -> STATUSTEXT written to the socket (event log
  ``recv_mono`` / ``sent_mono``);
* per packet: receipt -> monitor result and outputs done, every ESC packet (daemon histogram);
* CPU: daemon process CPU time (utime + stime from /proc) / wall time while streaming;
* RSS of the daemon at start and end of the stream.

Usage: ``python benches/bench_latency.py [--flights 4] [--json]``. Target: p99 <= 2 ms.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from cbefore.profiles import save_profile
from cbefore.sim import simulate

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))
from support.fake_autopilot import FakeAutopilot, free_udp_port
from support.flights import calibrated_profile

CLK_TCK = os.sysconf("SC_CLK_TCK")


def cpu_s(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / CLK_TCK


def rss_mb(pid: int) -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    return float("nan")


def pct(xs: list[float], q: float) -> float | None:
    return float(np.percentile(xs, q)) if xs else None


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--flights", type=int, default=4, help="yaw-LOC flights streamed (~8 s each)")
    ap.add_argument("--json", action="store_true", help="print the result as JSON")
    args = ap.parse_args()
    tmp = Path(tempfile.mkdtemp(prefix="cbefore-bench-"))
    prof_path = tmp / "profile.json"
    save_profile(calibrated_profile(), prof_path)
    flights = [simulate("yaw-loc", "cinego", s) for s in range(args.flights)]
    port = free_udp_port()
    events = tmp / "events.jsonl"
    cmd = [sys.executable, "-m", "cbefore", "monitor", "--connect", f"udpin:127.0.0.1:{port}"]
    cmd += ["--profile", str(prof_path), "--events", str(events)]
    err = (tmp / "stderr.txt").open("wb")
    proc = subprocess.Popen(cmd, stderr=err, stdout=subprocess.DEVNULL, stdin=subprocess.DEVNULL)
    fake = FakeAutopilot(flights, target=("127.0.0.1", port), speed=1.0, record_sends=True)
    fake.start()
    try:
        while fake.stream_start_mono is None:
            time.sleep(0.005)
        t0, c0, r0 = time.monotonic(), cpu_s(proc.pid), rss_mb(proc.pid)
        while not fake.finished_stream.wait(0.1):
            pass
        t1, c1, r1 = time.monotonic(), cpu_s(proc.pid), rss_mb(proc.pid)
        time.sleep(0.3)
    finally:
        fake.stop()
        proc.send_signal(signal.SIGTERM)
        proc.wait(10)
        err.close()
    lines = [json.loads(x) for x in events.read_text().splitlines()]
    # state changes caused by a received packet (degraded comes from the gap timer, by design
    # max_gap_s after the last packet, so it has no receipt-to-alert latency)
    alerts = [
        e for e in lines if e["event"] == "state" and e.get("alert") and e["state"] != "degraded"
    ]
    texts = [r for r in fake.messages("STATUSTEXT")]
    e2e: list[float] = []
    e2e_warn: list[float] = []
    daemon: list[float] = []
    j = 0
    for ev in alerts:
        if ev.get("sent_mono") is not None and ev.get("recv_mono") is not None:
            daemon.append((ev["sent_mono"] - ev["recv_mono"]) * 1e3)
        while j < len(texts) and str(texts[j].msg.text) != ev["alert"]:
            j += 1
        if j >= len(texts):
            break
        sent = fake.sent_esc_mono.get(int(ev["esc_time_us"] or -1))
        if sent is not None and ev["prev"] not in ("waiting",):
            lat = (texts[j].mono - sent) * 1e3
            e2e.append(lat)
            if ev["state"] in ("forecast", "loc"):
                e2e_warn.append(lat)
        j += 1
    summary = lines[-1]
    pl = summary["processing_latency_us"]
    out: dict[str, Any] = {
        "esc_rate_hz": summary["measured_rate_hz"],
        "packets": summary["counters"]["esc_messages"],
        "stream_s": t1 - t0,
        "alerts_matched": len(e2e),
        "warn_alerts_matched": len(e2e_warn),
        "e2e_alert_ms_p50": pct(e2e, 50),
        "e2e_alert_ms_p99": pct(e2e, 99),
        "e2e_alert_ms_max": max(e2e) if e2e else None,
        "e2e_warning_ms_max": max(e2e_warn) if e2e_warn else None,
        "daemon_recv_to_send_ms_p50": pct(daemon, 50),
        "daemon_recv_to_send_ms_p99": pct(daemon, 99),
        "per_packet_us_p50": pl["p50"],
        "per_packet_us_p99": pl["p99"],
        "per_packet_us_max": pl["max"],
        "cpu_percent": 100.0 * (c1 - c0) / (t1 - t0),
        "rss_mb_start": r0,
        "rss_mb_end": r1,
    }
    if args.json:
        print(json.dumps(out, indent=1))
        return
    print(
        f"cbefore monitor latency at {out['esc_rate_hz']:.0f} Hz ESC_STATUS ({args.flights} flights, "
        f"{out['packets']} packets, {out['stream_s']:.1f} s)"
    )
    print(
        f"  end to end, packet sent -> STATUSTEXT back: p50 {out['e2e_alert_ms_p50']:.3f} ms, "
        f"p99 {out['e2e_alert_ms_p99']:.3f} ms, max {out['e2e_alert_ms_max']:.3f} ms "
        f"(n={len(e2e)}; forecast/LOC max {out['e2e_warning_ms_max']:.3f} ms, n={len(e2e_warn)})"
    )
    print(
        f"  in the daemon, receipt -> STATUSTEXT sent: p50 {out['daemon_recv_to_send_ms_p50']:.3f} ms, "
        f"p99 {out['daemon_recv_to_send_ms_p99']:.3f} ms"
    )
    print(
        f"  every packet, receipt -> processed: p50 {pl['p50']:.0f} us, p99 {pl['p99']:.0f} us, "
        f"max {pl['max']} us"
    )
    print(f"  CPU {out['cpu_percent']:.1f} % of one core; RSS {r0:.1f} -> {r1:.1f} MB")


if __name__ == "__main__":
    main()
