"""Benchmark of the emulated KRC: send jitter in real time, lockstep throughput.

    .venv/bin/python bench/bench_emulator.py [--seconds 10] [--full-path-only]

The emulator runs in its own process (as under `appliance serve`). Two remotes:
a minimal FRI remote in this process that answers every measurement at once,
mirroring the current command; and the full path the appliance uses: the
real link process (drivers/fri/process.py) in lockstep, holding the arm in
Cartesian impedance and polling the emulated F/T sensor over socketcand
every cycle. The full path is timed by the wall clock and by the CPU time of
the emulator and link processes (utime + stime from /proc): on a shared host
the wall-clock factor says more about the other load than about the code;
``emulator_lockstep_full_path_cpu_realtime_factor`` (simulated seconds per
CPU second of both processes together, i.e. on one core) does not. The
``emulator_lockstep_held_full_path_*`` lines are the same path with the link
holding the clock, as in an appliance session (this process grants the cycles;
its CPU counts too).
Prints ``BENCH <name> <value> <unit>`` lines.
"""
from __future__ import annotations

import argparse
import os
import socket
import time
from time import perf_counter

from drivers.fri.codec import (
    FLAGS_FOR_CONTROL,
    ControlMode,
    decode_measurement,
    encode,
    mirror_current_command,
    new_command,
    next_seq,
)
from sim.arm_physics import ArmPhysics
from sim.control import EmulatorControl
from sim.emulator import EmulatorConfig, EmulatorProcess
from sim.krc import Krc


def answer_for(sock: socket.socket, seconds: float) -> int:
    cmd = new_command()
    seq = 0
    n = 0
    end = perf_counter() + seconds
    while perf_counter() < end:
        try:
            data, addr = sock.recvfrom(4096)
        except socket.timeout:
            continue
        msr = decode_measurement(data)
        seq = next_seq(seq)
        cmd["send_seq"] = seq
        cmd["refl_seq"] = msr["send_seq"]
        mirror_current_command(msr, cmd)
        cmd["cmd_flags"] = int(FLAGS_FOR_CONTROL[ControlMode(int(msr["control"]))])
        sock.sendto(encode(cmd), addr)
        n += 1
    return n


START_S = 120.0


def run_emulator(lockstep: bool, seconds: float) -> tuple[dict, dict, int]:
    """Stats snapshots before and after ``seconds`` of answering, and the cycles answered."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.settimeout(0.2)
    config = EmulatorConfig(remote=sock.getsockname(), control_port=0, lockstep=lockstep)
    emu = EmulatorProcess(config).start()
    try:
        with EmulatorControl(port=emu.control_address[1]) as control:
            answer_for(sock, 0.5)  # warm-up: imports, caches, quality window
            before = control.stats()
            answered = answer_for(sock, seconds)
            after = control.stats()
    finally:
        emu.stop()
        sock.close()
    return before, after, answered


def process_cpu_s(pid: int) -> float:
    """utime + stime (s) of a process, from /proc (Linux)."""
    with open(f"/proc/{pid}/stat") as f:
        fields = f.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


#: held clock: cycles per grant, as in an appliance session's waits for a trajectory's end
HELD_GRANT_CYCLES = 500


def full_path(seconds: float, held: bool = False) -> dict:
    """The lockstep emulator against the real link process with the F/T sensor: cycles, wall and CPU seconds.
    ``held``: the link holds the clock (an appliance session: this process grants the cycles, in
    grants of HELD_GRANT_CYCLES; its own CPU time is counted too), else it answers every measurement."""
    from appliance.service import free_udp_port
    from drivers.ati.connect import FtConnection
    from drivers.fri.link import LinkConfig
    from drivers.fri.process import LinkProcess
    from drivers.types import LinkMode

    port = free_udp_port()
    # Generous start timeouts: on a loaded host importing MuJoCo alone can take tens of seconds.
    emu = EmulatorProcess(EmulatorConfig(remote=("127.0.0.1", port), control_port=0, lockstep=True)).start(START_S)
    try:
        ft = FtConnection(protocol="netcanoem", interface="socketcand", channel="can0", host="127.0.0.1",
                          port=emu.ft_address[1], calibration="SI-580-20")
        link = LinkProcess(LinkConfig(listen_port=port, lockstep=True, ft=ft, hold_clock=held),
                           rt_priority=None).start(START_S)
        try:
            client = link.client()
            client.set_mode(LinkMode.HOLD)
            client.wait_commanding(60.0)
            if held:
                client.run_cycles(1000)  # warm-up
            else:
                time.sleep(1.0)  # warm-up
            cycles0, wall0 = client.status().cycles, perf_counter()
            cpu0 = process_cpu_s(emu._process.pid), process_cpu_s(link.pid), process_cpu_s(os.getpid())
            if held:
                while perf_counter() - wall0 < seconds:
                    client.run_cycles(HELD_GRANT_CYCLES)
            else:
                time.sleep(seconds)
            cycles1, wall1 = client.status().cycles, perf_counter()
            cpu1 = process_cpu_s(emu._process.pid), process_cpu_s(link.pid), process_cpu_s(os.getpid())
            ft_missing = client.status().stats["ft_missing"]
        finally:
            link.stop()
    finally:
        emu.stop()
    cycles = cycles1 - cycles0
    return {"cycles": cycles, "wall_s": wall1 - wall0, "emulator_cpu_s": cpu1[0] - cpu0[0],
            "link_cpu_s": cpu1[1] - cpu0[1], "client_cpu_s": cpu1[2] - cpu0[2], "ft_missing": ft_missing}


def print_full_path(seconds: float, held: bool = False) -> float:
    """Print the full path's BENCH lines; returns its CPU real-time factor."""
    r = full_path(seconds, held)
    name = "emulator_lockstep_held_full_path" if held else "emulator_lockstep_full_path"
    n, sim_s = r["cycles"], r["cycles"] * 0.001
    cpu = r["emulator_cpu_s"] + r["link_cpu_s"] + (r["client_cpu_s"] if held else 0.0)
    print(f"BENCH {name}_realtime_factor {sim_s / r['wall_s']:.2f} x")
    print(f"BENCH {name}_cpu_realtime_factor {sim_s / cpu:.2f} x")
    print(f"BENCH {name}_emulator_cpu_per_cycle {r['emulator_cpu_s'] / n * 1e6:.1f} us")
    print(f"BENCH {name}_link_cpu_per_cycle {r['link_cpu_s'] / n * 1e6:.1f} us")
    if held:
        print(f"BENCH {name}_client_cpu_per_cycle {r['client_cpu_s'] / n * 1e6:.1f} us")
    print(f"BENCH {name}_ft_missing {r['ft_missing']} samples")
    load1, _, _ = os.getloadavg()
    print(f"BENCH {name}_host_load_1min {load1:.2f} processes")
    return sim_s / cpu


def physics_alone(seconds: float) -> float:
    """KRC cycles (physics step + measurement fill + grading) per wall second, no sockets."""
    krc = Krc(ArmPhysics(scene="planing"))
    krc.fri_open()
    n = 0
    t0 = perf_counter()
    while perf_counter() - t0 < seconds:
        krc.advance(perf_counter())
        n += 1
    return n / (perf_counter() - t0)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=10.0, help="length of each timed run")
    parser.add_argument("--full-path-only", action="store_true", help="only the lockstep run with the link process")
    args = parser.parse_args()
    if args.full_path_only:
        print_full_path(args.seconds)
        print_full_path(args.seconds, held=True)
        return

    before, rt, _ = run_emulator(lockstep=False, seconds=args.seconds)
    jitter = rt["send_jitter"]  # the last 65536 cycles, warm-up included
    print(f"BENCH emulator_send_jitter_p50 {jitter['p50_us']:.1f} us")
    print(f"BENCH emulator_send_jitter_p99 {jitter['p99_us']:.1f} us")
    print(f"BENCH emulator_send_jitter_p999 {jitter['p999_us']:.1f} us")
    print(f"BENCH emulator_send_jitter_max {jitter['max_us']:.1f} us")
    print(f"BENCH emulator_overruns {rt['overruns'] - before['overruns']} cycles")
    print(f"BENCH emulator_step_time_p50 {rt['step_time']['p50_us']:.1f} us")
    print(f"BENCH emulator_step_time_p99 {rt['step_time']['p99_us']:.1f} us")
    print(f"BENCH emulator_realtime_misses {rt['link']['miss_counter'] - before['link']['miss_counter']} cycles")
    print(f"BENCH emulator_realtime_rate {(rt['cycles'] - before['cycles']) / args.seconds:.1f} cycles/s")

    time.sleep(0.2)
    before, ls, answered = run_emulator(lockstep=True, seconds=args.seconds)
    cycles = ls["cycles"] - before["cycles"]
    print(f"BENCH emulator_lockstep_cycles_per_s {cycles / args.seconds:.1f} cycles/s")
    print(f"BENCH emulator_lockstep_realtime_factor {cycles * 0.001 / args.seconds:.2f} x")
    print(f"BENCH emulator_lockstep_timeouts {ls['lockstep_timeouts'] - before['lockstep_timeouts']} cycles")

    free_cpu_factor = print_full_path(args.seconds)
    held_cpu_factor = print_full_path(args.seconds, held=True)

    rate = physics_alone(min(args.seconds, 5.0))
    krc_factor = rate / 1000.0  # 1 ms simulated per cycle
    print(f"BENCH emulator_krc_cycle_realtime_factor {krc_factor:.2f} x")
    # Same run, same load: how much of the KRC cycle's own speed the whole path keeps (1 = no overhead).
    print(f"BENCH emulator_lockstep_full_path_cpu_vs_krc_cycle {free_cpu_factor / krc_factor:.2f} ratio")
    print(f"BENCH emulator_lockstep_held_full_path_cpu_vs_krc_cycle {held_cpu_factor / krc_factor:.2f} ratio")


if __name__ == "__main__":
    main()
