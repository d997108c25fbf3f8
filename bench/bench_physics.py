"""Benchmark of the emulated KRC's physics alone (headless, 1 kHz), and of its FRI cycle.

Runs the planing scene under the Cartesian impedance law (stiffness
(4000, 4000, 0) N/m and 300 Nm/rad, pressing with 20 N on the board) and
prints steps per second and the real-time factor, against bare mj_step on
the same model measured in the same run; then the same loop with
fill_measurement every cycle, as the emulator runs it. Then the cost of
one fill_measurement call and of one emulated KRC cycle (sim/krc.py
Krc.advance: physics step, measurement, record fields) in the same
pressing scenario, the KRC in CMD driven by a mirroring remote; and of a
teaching step (two hand pushes re-applied every step, as the demonstrator
does, zero stiffness, measurement every step).

The machine may be shared: every figure is the best of --repeats runs, and
the real-time factors are given by wall time and by this process's CPU time
(time.process_time, the figure to compare between runs on a loaded machine).
Per-call figures are CPU microseconds.

Run: .venv/bin/python bench/bench_physics.py [--seconds 10] [--repeats 3]
"""
from __future__ import annotations

import argparse
import math
import os
import time

import mujoco
import numpy as np

from drivers.fri.codec import (
    CMD_DTYPE,
    MSR_DTYPE,
    FLAGS_FOR_CONTROL,
    ControlMode,
    FriState,
    KrlStrategy,
    decode_measurement,
    encode,
    mirror_current_command,
    new_command,
    next_seq,
)
from sim.arm_physics import CART_IMP, ArmPhysics
from drivers.fri.codec import matrix_to_frame
from sim.krc import Krc, KrcConfig

PRESS_STIFFNESS = [4000.0, 4000.0, 0.0, 300.0, 300.0, 300.0]
PRESS_FORCE = [0.0, 0.0, -20.0, 0.0, 0.0, 0.0]
PRESS_SETTLE_STEPS = 1500


def _bare_steps_per_s(arm: ArmPhysics, steps: int) -> float:
    arm.reset()
    model, data = arm.model, arm.data
    start = time.perf_counter()
    for _ in range(steps):
        mujoco.mj_step(model, data)
    return steps / (time.perf_counter() - start)


def _press_command(arm: ArmPhysics) -> np.ndarray:
    cmd = np.zeros((), CMD_DTYPE)
    cmd["cart_pos"] = matrix_to_frame(arm.tcp_pose())
    cmd["cart_stiffness"] = PRESS_STIFFNESS
    cmd["cart_damping"] = 0.7
    cmd["add_tcp_ft"] = PRESS_FORCE
    return cmd


def _check_pressing(normal_force_n: float) -> None:
    if abs(normal_force_n - 20.0) > 2.0:
        raise SystemExit(f"benchmark scenario broke: normal force {normal_force_n:.2f} N")


def _controlled_steps_per_s(arm: ArmPhysics, steps: int, with_measurement: bool) -> tuple[float, float]:
    """(steps per wall-clock second, steps per CPU second of this process)."""
    arm.reset()
    cmd = _press_command(arm)
    msr = np.zeros((), MSR_DTYPE)
    start, start_cpu = time.perf_counter(), time.process_time()
    for _ in range(steps):
        arm.step(cmd, CART_IMP)
        if with_measurement:
            arm.fill_measurement(msr)
    elapsed, elapsed_cpu = time.perf_counter() - start, time.process_time() - start_cpu
    _check_pressing(arm.contact_normal_force_n())
    return steps / elapsed, steps / elapsed_cpu


def _teaching_step_us(arm: ArmPhysics, steps: int) -> float:
    """CPU microseconds of one teaching step: two hand pushes re-applied, step at zero stiffness, measurement."""
    arm.reset()
    cmd = _press_command(arm)
    cmd["cart_stiffness"] = 0.0
    cmd["add_tcp_ft"] = 0.0
    msr = np.zeros((), MSR_DTYPE)
    zero = np.zeros(3)
    start = time.process_time()
    for i in range(steps):
        arm.apply_external_wrench("knob", (0.0, 0.0, -10.0 - 5.0 * math.sin(i * 0.003)), zero)
        arm.apply_external_wrench("handle", (3.0 * math.cos(i * 0.005), 8.0, -15.0), zero)
        arm.step(cmd, CART_IMP)
        arm.fill_measurement(msr)
    return (time.process_time() - start) / steps * 1e6


def _fill_measurement_us(arm: ArmPhysics, calls: int) -> float:
    """CPU microseconds of one fill_measurement while pressing (the state does not change between calls)."""
    arm.reset()
    cmd = _press_command(arm)
    for _ in range(PRESS_SETTLE_STEPS):
        arm.step(cmd, CART_IMP)
    _check_pressing(arm.contact_normal_force_n())
    msr = np.zeros((), MSR_DTYPE)
    start = time.process_time()
    for _ in range(calls):
        arm.fill_measurement(msr)
    return (time.process_time() - start) / calls * 1e6


class _MirroringRemote:
    """The remote side of FRI in one process: answers every measurement, mirroring the current command."""

    def __init__(self, krc: Krc):
        self.krc = krc
        self.cmd = new_command()
        self.seq = 0
        self.now_s = 0.0
        self.press = False

    def answer(self, datagram: bytes) -> None:
        msr = decode_measurement(datagram)
        cmd = self.cmd
        self.seq = next_seq(self.seq)
        cmd["send_seq"] = self.seq
        cmd["refl_seq"] = msr["send_seq"]
        mirror_current_command(msr, cmd)
        cmd["cmd_flags"] = int(FLAGS_FOR_CONTROL[ControlMode(int(msr["control"]))])
        handshake = self.krc.handshake
        handshake.set_strategy(cmd, KrlStrategy.CART_IMP)
        handshake.request_start(cmd)
        if self.press:
            cmd["cart_stiffness"] = PRESS_STIFFNESS
            cmd["add_tcp_ft"] = PRESS_FORCE
        self.krc.on_datagram(encode(cmd), self.now_s + 100e-6)

    def cycle(self) -> bytes:
        krc = self.krc
        datagram = krc.advance(self.now_s)
        krc.on_sent(self.now_s)
        self.answer(datagram)
        self.now_s += krc.config.cycle_s
        return datagram


def _krc_advance_us(arm: ArmPhysics, cycles: int) -> float:
    """CPU microseconds of one Krc.advance (1 ms cycle) in CMD under Cartesian impedance, pressing."""
    arm.reset()
    krc = Krc(arm, KrcConfig(cycle_s=0.001))
    krc.fri_open()
    remote = _MirroringRemote(krc)
    for _ in range(200):  # MON -> CART_IMP -> CMD once the link quality is good
        remote.cycle()
    if krc.state != FriState.CMD or krc.control != ControlMode.CART_IMP:
        raise SystemExit(f"benchmark scenario broke: the KRC is in {krc.state!r} / {krc.control!r}")
    remote.press = True
    for _ in range(PRESS_SETTLE_STEPS):
        remote.cycle()
    _check_pressing(arm.contact_normal_force_n())
    spent = 0.0
    clock = time.process_time
    for _ in range(cycles):
        start = clock()
        datagram = krc.advance(remote.now_s)
        spent += clock() - start
        krc.on_sent(remote.now_s)
        remote.answer(datagram)
        remote.now_s += 0.001
    _check_pressing(arm.contact_normal_force_n())
    return spent / cycles * 1e6


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=10.0, help="simulated seconds per run")
    parser.add_argument("--repeats", type=int, default=3, help="runs per figure; the best is reported")
    args = parser.parse_args()
    arm = ArmPhysics("planing")
    steps = round(args.seconds / arm.dt_s)
    _controlled_steps_per_s(arm, 500, with_measurement=True)  # warm-up
    load_start = os.getloadavg()[0]
    bare = controlled = controlled_cpu = emulated = emulated_cpu = 0.0
    fill_us = advance_us = teaching_us = float("inf")
    for _ in range(max(args.repeats, 1)):
        bare = max(bare, _bare_steps_per_s(arm, steps))
        wall, cpu = _controlled_steps_per_s(arm, steps, with_measurement=False)
        controlled, controlled_cpu = max(controlled, wall), max(controlled_cpu, cpu)
        wall, cpu = _controlled_steps_per_s(arm, steps, with_measurement=True)
        emulated, emulated_cpu = max(emulated, wall), max(emulated_cpu, cpu)
        fill_us = min(fill_us, _fill_measurement_us(arm, steps // 4))
        advance_us = min(advance_us, _krc_advance_us(arm, steps // 2))
        teaching_us = min(teaching_us, _teaching_step_us(arm, steps // 4))
    print(f"# load average (1 min) {load_start:.2f} at the start, {os.getloadavg()[0]:.2f} at the end, "
          f"on {os.cpu_count()} cores")
    print(f"BENCH physics_mj_step_bare_steps_per_s {bare:.0f} steps/s")
    print(f"BENCH physics_steps_per_s {controlled:.0f} steps/s")
    print(f"BENCH physics_realtime_factor {controlled * arm.dt_s:.1f} x")
    print(f"BENCH physics_realtime_factor_cpu {controlled_cpu * arm.dt_s:.1f} x")
    print(f"BENCH physics_step_cpu_us {1e6 / controlled_cpu:.1f} us")
    print(f"BENCH physics_control_law_cost_ratio {bare / controlled:.2f} x_bare_step_time")
    print(f"BENCH physics_with_measurement_steps_per_s {emulated:.0f} steps/s")
    print(f"BENCH physics_with_measurement_realtime_factor {emulated * arm.dt_s:.1f} x")
    print(f"BENCH physics_with_measurement_realtime_factor_cpu {emulated_cpu * arm.dt_s:.1f} x")
    print(f"BENCH fill_measurement_us {fill_us:.1f} us")
    print(f"BENCH krc_advance_us {advance_us:.1f} us")
    print(f"BENCH krc_advance_realtime_factor_cpu {1000.0 / advance_us:.1f} x")
    print(f"BENCH physics_teaching_with_two_pushes_step_us {teaching_us:.1f} us")


if __name__ == "__main__":
    main()
