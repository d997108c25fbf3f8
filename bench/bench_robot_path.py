"""Benchmark of the robot path: the FRI link process against the emulator
process at 1 kHz in real time, F/T sensor polled in the link cycle.

    .venv/bin/python bench/bench_robot_path.py [--seconds 60] [--mode hold|monitor]
                                               [--rt-priority 80] [--physics-seconds 5]

The emulator (emulated KRC in MuJoCo + emulated ATI NETCANOEM over
socketcand) and the link (SCHED_FIFO where permitted) run in processes of
their own, as under `appliance serve`. After the KRC reached CMD (hold) and
a short settling time, the statistics are zeroed and --seconds of steady
state are measured:

    BENCH link_deadline_misses            answers later than the 1 ms cycle after arrival
    BENCH link_answer_latency_p50/p99/p999_us   kernel arrival stamp -> sendto returned
    BENCH ft_samples_per_s, ft_missing_cycles   F/T samples that reached the cycle samples
    BENCH emulator_send_jitter_p99_us     measurement send time - its tick
    BENCH emulator_physics_realtime_factor  ArmPhysics under the Cartesian impedance
                                          law, headless (no sockets), simulated s per wall s
    BENCH host_timer_late_over_1ms        the baseline: a trivial 1 kHz SCHED_FIFO timer loop
                                          run beside the link in the same window (one priority
                                          below it) counts its wake-ups more than 1 ms late;
                                          what it sees, no link can avoid on this host
    BENCH host_steal_ms                   CPU time the hypervisor took from this VM meanwhile

plus link cycles, dropped datagrams, lost measurements, whether SCHED_FIFO
was granted and the quality the emulated KRC graded. The machine load
(os.getloadavg) is printed beside the numbers: on a shared machine it
explains most of the tail.
"""
from __future__ import annotations

import argparse
import multiprocessing
import os
import socket
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from drivers.ati.connect import FtConnection  # noqa: E402
from drivers.fri.codec import FriState, new_measurement  # noqa: E402
from drivers.fri.link import LinkConfig  # noqa: E402
from drivers.fri.process import LinkProcess  # noqa: E402
from drivers.types import LinkMode  # noqa: E402
from sim.arm_physics import CART_IMP, ArmPhysics  # noqa: E402
from sim.control import EmulatorControl  # noqa: E402
from sim.emulator import EmulatorConfig, EmulatorProcess  # noqa: E402
from drivers.fri.codec import matrix_to_frame  # noqa: E402

SETTLE_S = 1.0
PRESS_STIFFNESS = (4000.0, 4000.0, 0.0, 300.0, 300.0, 300.0)
PRESS_FT = (0.0, 0.0, -20.0, 0.0, 0.0, 0.0)


def _load_note(when: str) -> str:
    one, five, _ = os.getloadavg()
    return f"# load average {when}: {one:.2f} (1 min), {five:.2f} (5 min) on {os.cpu_count()} cores"


def _free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def _timer_baseline(seconds: float, rt_priority: int | None, out) -> None:
    """Wake every 1 ms for ``seconds`` (SCHED_FIFO where permitted); send back the lateness of each wake-up (s)."""
    if rt_priority:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(rt_priority))
        except OSError:
            pass
    period = 0.001
    count = int(seconds / period)
    late = np.empty(count)
    tick = time.monotonic() + period
    for i in range(count):
        delay = tick - time.monotonic()
        if delay > 0:
            time.sleep(delay)
        late[i] = time.monotonic() - tick
        tick += period
    out.send(late)


def _steal_ticks() -> int:
    """The host's steal time so far (USER_HZ ticks, /proc/stat), 0 where not reported."""
    try:
        with open("/proc/stat") as f:
            fields = f.readline().split()
        return int(fields[8]) if len(fields) > 8 else 0
    except (OSError, ValueError):
        return 0


def run_link_against_emulator(seconds: float, mode: LinkMode, rt_priority: int | None) -> dict:
    """Steady-state numbers of ``seconds`` at 1 kHz real time."""
    port = _free_udp_port()
    emulator = EmulatorProcess(
        EmulatorConfig(remote=("127.0.0.1", port), cycle_ms=1.0, control_port=0, ft_port=0)
    ).start(timeout_s=60.0)
    try:
        host, ft_port = emulator.ft_address
        ft = FtConnection(protocol="netcanoem", interface="socketcand", channel="can0", host=host, port=ft_port)
        config = LinkConfig(listen_port=port, initial_mode=mode, deadline_s=0.001, ft=ft)
        link = LinkProcess(config, rt_priority=rt_priority).start(timeout_s=60.0)
        try:
            with EmulatorControl(port=emulator.control_address[1]) as control:
                client = link.client()
                if mode == LinkMode.HOLD:
                    client.wait_until(lambda s: s.fri_state == FriState.CMD, 30.0, "the emulated KRC to enter CMD")
                else:
                    client.wait_until(lambda s: s.cycles > 100, 30.0, "the emulated KRC to stream")
                time.sleep(SETTLE_S)
                reader = client.samples()
                client.reset_stats()
                emu_before = control.stats()
                start = client.status()
                steal_before = _steal_ticks()
                receive, send = multiprocessing.get_context("spawn").Pipe(duplex=False)
                baseline = multiprocessing.get_context("spawn").Process(
                    target=_timer_baseline, args=(seconds, rt_priority - 1 if rt_priority else None, send), daemon=True)
                baseline.start()
                t0 = time.monotonic()
                ft_valid = cycles_seen = 0
                quality = np.zeros(4, dtype=np.int64)
                while time.monotonic() - t0 < seconds:
                    time.sleep(0.2)
                    chunk = reader.read()  # drained as we go: the ring holds 65 s
                    ft_valid += int(np.count_nonzero(chunk["ft_valid"]))
                    cycles_seen += len(chunk)
                    quality += np.bincount(chunk["quality"], minlength=4)[:4]
                elapsed = time.monotonic() - t0
                end = client.status()
                steal_ticks = _steal_ticks() - steal_before
                baseline_late = receive.recv() if receive.poll(30.0) else np.zeros(0)
                baseline.join(5.0)
                emu_after = control.stats()
                lost_samples = reader.lost
        finally:
            link.stop()
    finally:
        emulator.stop()
    return {
        "elapsed_s": elapsed,
        "start": start,
        "end": end,
        "ft_valid": ft_valid,
        "cycles_seen": cycles_seen,
        "lost_samples": lost_samples,
        "sample_quality": quality,
        "emu_before": emu_before,
        "emu_after": emu_after,
        "baseline_late_s": baseline_late,
        "steal_ms": steal_ticks * 1000.0 / os.sysconf("SC_CLK_TCK"),
    }


def physics_realtime_factor(seconds: float) -> float:
    """Simulated seconds per wall second of ArmPhysics stepping under the
    Cartesian impedance law (pressing 20 N on the board, z free), plus the
    measurement fill the emulator does every cycle; no sockets."""
    arm = ArmPhysics("planing")
    cmd = np.zeros((), [("cart_pos", "<f4", (12,)), ("add_tcp_ft", "<f4", (6,)),
                        ("cart_stiffness", "<f4", (6,)), ("cart_damping", "<f4", (6,))])
    cmd["cart_pos"] = matrix_to_frame(arm.tcp_pose())
    cmd["cart_stiffness"] = PRESS_STIFFNESS
    cmd["cart_damping"] = 0.7
    cmd["add_tcp_ft"] = PRESS_FT
    msr = new_measurement()
    for _ in range(200):  # warm-up
        arm.step(cmd, CART_IMP)
    steps = 0
    t0 = time.perf_counter()
    while (elapsed := time.perf_counter() - t0) < seconds:
        for _ in range(100):
            arm.step(cmd, CART_IMP)
            arm.fill_measurement(msr)
        steps += 100
    return steps * arm.dt_s / elapsed


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=60.0, help="measured steady state (default 60)")
    parser.add_argument("--mode", choices=("hold", "monitor"), default="hold")
    parser.add_argument("--rt-priority", type=int, default=80, help="SCHED_FIFO priority of the link; 0: do not ask")
    parser.add_argument("--physics-seconds", type=float, default=5.0, help="length of the headless physics run")
    args = parser.parse_args()
    if not args.seconds > 0 or not args.physics_seconds > 0:
        parser.error("--seconds and --physics-seconds must be positive")

    print(_load_note("at the start"), flush=True)
    mode = LinkMode.HOLD if args.mode == "hold" else LinkMode.MONITOR
    r = run_link_against_emulator(args.seconds, mode, args.rt_priority or None)
    s, end = r["end"].stats, r["end"]
    lat = s["answer_latency_us"]
    cycles = s["cycles"]
    print(_load_note("after the link run"))
    print(f"BENCH link_cycles {cycles} count")
    print(f"BENCH link_cycle_rate {cycles / r['elapsed_s']:.1f} cycles/s")
    print(f"BENCH link_deadline_misses {s['deadline_misses']} count")
    print(f"BENCH link_answer_latency_p50_us {lat['p50']:.0f} us")
    print(f"BENCH link_answer_latency_p99_us {lat['p99']:.0f} us")
    print(f"BENCH link_answer_latency_p999_us {lat['p999']:.0f} us")
    print(f"BENCH link_answer_latency_max_us {lat['max']:.0f} us")
    print(f"BENCH link_dropped_datagrams {s['dropped_datagrams']} count")
    print(f"BENCH link_lost_measurements {s['lost_measurements']} count")
    print(f"BENCH link_rt_granted {int(end.rt_granted)} bool")
    print(f"BENCH ft_connected {int(end.ft_connected)} bool")
    print(f"BENCH ft_samples_per_s {r['ft_valid'] / r['elapsed_s']:.1f} samples/s")
    print(f"BENCH ft_sample_fraction {r['ft_valid'] / max(r['cycles_seen'], 1):.4f} ratio")
    print(f"BENCH ft_missing_cycles {s['ft_missing']} count")
    print(f"BENCH ft_errors {s['ft_errors']} count")
    if r["lost_samples"]:
        print(f"# warning: the benchmark's sample reader lost {r['lost_samples']} samples", file=sys.stderr)
    q = r["sample_quality"]
    print(f"BENCH krc_quality_perfect_fraction {q[3] / max(q.sum(), 1):.4f} ratio")
    print(f"BENCH krc_quality_below_ok_cycles {int(q[0] + q[1])} count")
    before, after = r["emu_before"], r["emu_after"]
    jitter = after["send_jitter"]  # the last 65536 ticks
    print(f"BENCH emulator_send_jitter_p99_us {jitter['p99_us']:.1f} us")
    print(f"BENCH emulator_send_jitter_p999_us {jitter['p999_us']:.1f} us")
    print(f"BENCH emulator_overruns {after['overruns'] - before['overruns']} cycles")
    print(f"BENCH emulator_graded_misses {after['link']['miss_counter'] - before['link']['miss_counter']} count")

    late = r["baseline_late_s"]
    if late.size:
        print(f"BENCH host_timer_late_over_1ms {int(np.count_nonzero(late > 0.001))} count "
              f"(link misses {s['deadline_misses']} in the same window)")
        print(f"BENCH host_timer_late_p999_us {np.percentile(late, 99.9) * 1e6:.0f} us")
        print(f"BENCH host_timer_late_max_us {late.max() * 1e6:.0f} us")
    print(f"BENCH host_steal_ms {r['steal_ms']:.0f} ms")

    factor = physics_realtime_factor(args.physics_seconds)
    print(_load_note("after the physics run"))
    print(f"BENCH emulator_physics_realtime_factor {factor:.1f} x")
    return 0


if __name__ == "__main__":
    os.environ.setdefault("PYTHONUNBUFFERED", "1")
    sys.exit(main())
