"""Benchmark: the FRI link process against the emulated KRC at 1 kHz.

    .venv/bin/python bench/bench_link.py [--seconds 60] [--mode hold|monitor] [--rt-priority 80]

Starts the link in its own process (SCHED_FIFO where permitted), then
``python -m sim.emulator --remote 127.0.0.1:PORT --cycle-ms 1`` in real
time, lets it run for --seconds after the KRC reached CMD (hold mode), and
prints the link's own numbers:

    BENCH link_deadline_misses N count      answers later than the 1 ms cycle after arrival
    BENCH link_answer_latency_p50/p99/p999  us, kernel arrival stamp -> sendto returned
    BENCH link_cycles, link_dropped_datagrams, link_lost_measurements, link_rt_granted
    BENCH link_emulator_answer_rate, link_emulator_misses   as the emulated KRC graded us
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from drivers.fri.codec import FriState  # noqa: E402
from drivers.fri.link import LinkConfig  # noqa: E402
from drivers.fri.process import LinkProcess  # noqa: E402
from drivers.types import LinkMode  # noqa: E402


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=60.0)
    parser.add_argument("--mode", choices=("hold", "monitor"), default="hold")
    parser.add_argument("--rt-priority", type=int, default=80, help="0: do not ask for SCHED_FIFO")
    args = parser.parse_args()

    mode = LinkMode.HOLD if args.mode == "hold" else LinkMode.MONITOR
    config = LinkConfig(listen_port=0, initial_mode=mode, deadline_s=0.001)
    with LinkProcess(config, rt_priority=args.rt_priority or None) as proc:
        client = proc.client()
        port = proc.address[1]
        stats_file = Path(tempfile.mkdtemp()) / "emulator_stats.json"
        warmup_s = 5.0
        emulator = subprocess.Popen(
            [sys.executable, "-m", "sim.emulator", "--remote", f"127.0.0.1:{port}", "--cycle-ms", "1",
             "--control-port", "0", "--duration", str(args.seconds + warmup_s + 3.0), "--stats-json", str(stats_file)],
            cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
        )
        try:
            if mode == LinkMode.HOLD:
                st = client.wait_until(lambda s: s.fri_state == FriState.CMD, 30.0, "the emulated KRC to enter CMD")
            else:
                st = client.wait_until(lambda s: s.cycles > 100, 30.0, "the emulated KRC to stream")
            time.sleep(0.5)
            # measure the steady state only: the start-up (imports, CMD switch) is excluded
            client.reset_stats()
            start_cycles = client.status().cycles
            time.sleep(args.seconds)
            st = client.status()
        finally:
            emulator.wait(timeout=args.seconds + 30)
        emu_err = emulator.stderr.read() if emulator.stderr else ""

    s = st.stats
    lat = s["answer_latency_us"]
    print(f"BENCH link_cycles {st.cycles - start_cycles} count")
    print(f"BENCH link_deadline_misses {s['deadline_misses']} count")
    print(f"BENCH link_answer_latency_p50 {lat['p50']:.0f} us")
    print(f"BENCH link_answer_latency_p99 {lat['p99']:.0f} us")
    print(f"BENCH link_answer_latency_p999 {lat['p999']:.0f} us")
    print(f"BENCH link_answer_latency_max {lat['max']:.0f} us")
    print(f"BENCH link_dropped_datagrams {s['dropped_datagrams']} count")
    print(f"BENCH link_lost_measurements {s['lost_measurements']} count")
    print(f"BENCH link_rt_granted {int(st.rt_granted)} bool")
    try:
        emu = json.loads(stats_file.read_text())
        flat = json.dumps(emu)
        for key in ("answer_rate", "misses", "miss_counter", "real_time_factor"):
            value = _find(emu, key)
            if value is not None:
                print(f"BENCH link_emulator_{key} {value} {'ratio' if 'rate' in key or 'factor' in key else 'count'}")
        if not flat:
            raise ValueError
    except (OSError, ValueError):
        print(f"emulator statistics not available: {emu_err.strip()[-300:]}", file=sys.stderr)
    return 0


def _find(tree, key):
    """The first value stored under ``key`` anywhere in a JSON tree."""
    if isinstance(tree, dict):
        if key in tree and not isinstance(tree[key], (dict, list)):
            return tree[key]
        for value in tree.values():
            found = _find(value, key)
            if found is not None:
                return found
    elif isinstance(tree, list):
        for value in tree:
            found = _find(value, key)
            if found is not None:
                return found
    return None


if __name__ == "__main__":
    os.environ.setdefault("PYTHONUNBUFFERED", "1")
    sys.exit(main())
