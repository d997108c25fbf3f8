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

The floor of this design: ``emulator_transport_floor_*`` is the full path's
exchange alone, between two Python processes doing no other work (per cycle a
measurement datagram out, the CAN poll and its two-frame reply over TCP in the
socketcand text, the answer datagram back; the sizes and bytes of the real
ones), and ``emulator_mj_step_alone_per_cycle`` MuJoCo's step of the planing
scene alone. ``emulator_full_path_floor_cpu_realtime_factor`` is one core's
real-time factor of the two together: what the full path would reach if the
emulator's and the link's Python cost nothing.
Prints ``BENCH <name> <value> <unit>`` lines.
"""
from __future__ import annotations

import argparse
import multiprocessing
import os
import select
import socket
import time
from time import perf_counter

import can
import mujoco
from can.interfaces.socketcand.socketcand import convert_can_message_to_ascii_message

from drivers.ati import netcanoem_codec
from drivers.fri.codec import (
    CMD_SIZE,
    FLAGS_FOR_CONTROL,
    MSR_SIZE,
    ControlMode,
    decode_measurement,
    encode,
    mirror_current_command,
    new_command,
    next_seq,
)
from sim.arm_physics import ArmPhysics
from sim.ati_device import EmulatedNetCanOem
from sim.control import EmulatorControl
from sim.emulator import EmulatorConfig, EmulatorProcess
from sim.krc import Krc
from sim.socketcand_server import encode_frame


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


#: cycles of the bare exchange timed by transport_floor
FLOOR_CYCLES = 20000


def _ft_poll_and_reply() -> tuple[bytes, bytes]:
    """The socketcand text of a NETCANOEM gauge poll as python-can sends it, and of the board's reply."""
    poll = can.Message(arbitration_id=netcanoem_codec.frame_id(0x20, netcanoem_codec.OP_READ_GAUGES),
                       data=b"", is_extended_id=False)
    board = EmulatedNetCanOem(None, lambda: (0.0,) * 6)
    reply = b"".join(encode_frame(frame) for frame in board.handle(poll))
    return convert_can_message_to_ascii_message(poll).encode("ascii"), reply


def _floor_remote(conn, poll: bytes, cycles: int) -> None:
    """transport_floor's link half: each measurement answered after one F/T poll and its reply."""
    fri = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    fri.bind(("127.0.0.1", 0))
    conn.send(fri.getsockname()[1])
    bus = socket.create_connection(("127.0.0.1", conn.recv()))
    bus.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
    answer = bytes(CMD_SIZE)
    for _ in range(cycles):
        _, krc = fri.recvfrom(4096)
        bus.sendall(poll)
        select.select([bus], [], [], 5.0)
        bus.recv(1024)
        fri.sendto(answer, krc)


def transport_floor(cycles: int = FLOOR_CYCLES) -> dict:
    """The full path's exchange alone, between this process (the emulator's half) and a spawned
    one (the link's), neither doing any other work: wall and CPU seconds of ``cycles`` cycles."""
    poll, reply = _ft_poll_and_reply()
    ctx = multiprocessing.get_context("spawn")
    conn, child_conn = ctx.Pipe()
    listener = socket.create_server(("127.0.0.1", 0))
    remote = ctx.Process(target=_floor_remote, args=(child_conn, poll, cycles), daemon=True)
    remote.start()
    fri = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    fri.bind(("127.0.0.1", 0))
    try:
        link_address = ("127.0.0.1", conn.recv())
        conn.send(listener.getsockname()[1])
        bus, _ = listener.accept()
        bus.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        measurement = bytes(MSR_SIZE)
        wall0, cpu0 = perf_counter(), (process_cpu_s(os.getpid()), process_cpu_s(remote.pid))
        for _ in range(cycles):
            fri.sendto(measurement, link_address)
            select.select([bus], [], [], 5.0)
            bus.recv(1024)
            bus.sendall(reply)
            select.select([fri], [], [], 5.0)
            fri.recvfrom(4096)
        wall1, cpu1 = perf_counter(), (process_cpu_s(os.getpid()), process_cpu_s(remote.pid))
        remote.join(5.0)
    finally:
        if remote.is_alive():
            remote.terminate()
        fri.close()
        listener.close()
    return {"cycles": cycles, "wall_s": wall1 - wall0, "cpu_s": (cpu1[0] - cpu0[0]) + (cpu1[1] - cpu0[1])}


def mj_step_alone_s(steps: int = 20000) -> float:
    """CPU seconds of one MuJoCo step of the planing scene (the arm at rest), nothing else."""
    physics = ArmPhysics(scene="planing", timestep_s=0.001)
    model, data = physics.model, physics.data
    t0 = time.process_time()
    for _ in range(steps):
        mujoco.mj_step(model, data)
    return (time.process_time() - t0) / steps


def print_floor(held_cpu_factor: float) -> None:
    """Print the design's floor (the exchange and the MuJoCo step alone) and the held full path against it."""
    r = transport_floor()
    step_s = mj_step_alone_s()
    n = r["cycles"]
    floor_cpu_s = r["cpu_s"] / n + step_s
    print(f"BENCH emulator_transport_floor_realtime_factor {n * 0.001 / r['wall_s']:.2f} x")
    print(f"BENCH emulator_transport_floor_cpu_per_cycle {r['cpu_s'] / n * 1e6:.1f} us")
    print(f"BENCH emulator_mj_step_alone_per_cycle {step_s * 1e6:.1f} us")
    print(f"BENCH emulator_full_path_floor_cpu_realtime_factor {0.001 / floor_cpu_s:.2f} x")
    # how far the held full path is from what no Python work at all would give (1 = at the floor)
    print(f"BENCH emulator_lockstep_held_full_path_cpu_vs_floor {held_cpu_factor * floor_cpu_s / 0.001:.2f} ratio")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=10.0, help="length of each timed run")
    parser.add_argument("--full-path-only", action="store_true", help="only the lockstep run with the link process")
    args = parser.parse_args()
    if args.full_path_only:
        print_full_path(args.seconds)
        print_floor(print_full_path(args.seconds, held=True))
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
    print_floor(held_cpu_factor)


if __name__ == "__main__":
    main()
