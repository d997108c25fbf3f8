"""Benchmark: polling the emulated ATI NETCANOEM board at 1 kHz across processes.

Starts `python -m sim.ati_device_cli` (socketcand on 127.0.0.1) in a subprocess and
polls it from this process through python-can's socketcand interface, one
request per 1 ms cycle, waiting for the reply at most until the cycle ends
(so the reply latency is measured, not quantised to the cycle). Then a short
back-to-back run gives the ceiling poll rate (the baseline).

    .venv/bin/python bench/bench_ft.py [--seconds 60] [--rate-hz 1000]
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from drivers.ati.bus import open_can_bus  # noqa: E402
from drivers.ati.netcanoem import NetCanOemSensor  # noqa: E402


def start_emulator() -> tuple[subprocess.Popen, int]:
    proc = subprocess.Popen([sys.executable, "-m", "sim.ati_device_cli", "--port", "0"], cwd=REPO,
                            stdout=subprocess.PIPE, text=True)
    line = proc.stdout.readline()
    if not line.startswith("READY socketcand"):
        proc.kill()
        raise SystemExit(f"emulator did not start: {line!r}")
    return proc, int(line.split()[2].rsplit(":", 1)[1])


def paced_run(sensor: NetCanOemSensor, seconds: float, rate_hz: float) -> dict:
    """The link-process pattern: each cycle collect() the reply to the previous
    cycle's request, then request(); the idle rest of the cycle is spent in
    wait() so replies are stamped on arrival (true latency)."""
    period = 1.0 / rate_hz
    cycles = int(seconds * rate_hz)
    latencies = np.full(cycles, np.nan)
    request_cost = np.empty(cycles)
    collect_cost = np.empty(cycles)
    received = 0
    missing_at_collect = 0
    start = time.monotonic()
    next_t = start
    for i in range(cycles):
        t0 = time.perf_counter()
        sample = sensor.collect()
        t1 = time.perf_counter()
        sensor.request()
        t2 = time.perf_counter()
        collect_cost[i], request_cost[i] = t1 - t0, t2 - t1
        if sample is not None:
            received += 1
            latencies[i] = sample.latency_s
        elif i > 0:
            missing_at_collect += 1
        next_t += period
        sensor.wait(max(next_t - time.monotonic(), 0.0))
        delay = next_t - time.monotonic()
        if delay > 0:
            time.sleep(delay)
    received += sensor.poll(0.05) is not None
    elapsed = time.monotonic() - start
    valid = latencies[np.isfinite(latencies)]
    return {
        "rate": received / elapsed, "cycles": cycles, "received": received, "missing_at_collect": missing_at_collect,
        "latency_us": valid * 1e6, "request_us": request_cost * 1e6, "collect_us": collect_cost * 1e6,
    }


def ceiling_run(sensor: NetCanOemSensor, seconds: float) -> float:
    count = 0
    start = time.monotonic()
    while time.monotonic() - start < seconds:
        sensor.read(0.1)
        count += 1
    return count / (time.monotonic() - start)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seconds", type=float, default=60.0)
    parser.add_argument("--rate-hz", type=float, default=1000.0)
    parser.add_argument("--ceiling-seconds", type=float, default=3.0)
    args = parser.parse_args()
    proc, port = start_emulator()
    try:
        bus = open_can_bus("socketcand", "can0", port=port)
        with NetCanOemSensor(bus) as sensor:
            sensor.connect()
            result = paced_run(sensor, args.seconds, args.rate_hz)
            stats = sensor.stats
            latency = result["latency_us"]
            print(f"BENCH ft_poll_rate {result['rate']:.1f} Hz")
            print(f"BENCH ft_lost_samples {stats.lost} count")
            print(f"BENCH ft_late_samples {stats.late} count")
            print(f"BENCH ft_cycles_without_sample {result['missing_at_collect']} count")
            print(f"BENCH ft_requests {stats.requests} count")
            print(f"BENCH ft_reply_latency_p50 {np.percentile(latency, 50):.0f} us")
            print(f"BENCH ft_reply_latency_p99 {np.percentile(latency, 99):.0f} us")
            print(f"BENCH ft_reply_latency_max {latency.max():.0f} us")
            print(f"BENCH ft_request_cost_p99 {np.percentile(result['request_us'], 99):.1f} us")
            print(f"BENCH ft_collect_cost_p99 {np.percentile(result['collect_us'], 99):.1f} us")
            ceiling = ceiling_run(sensor, args.ceiling_seconds)
            print(f"BENCH ft_poll_rate_ceiling {ceiling:.0f} Hz")
            print(f"BENCH ft_poll_rate_vs_ceiling {result['rate'] / ceiling:.3f} ratio")
    finally:
        proc.terminate()
        proc.wait(timeout=5)
    return 0


if __name__ == "__main__":
    sys.exit(main())
