"""Benchmark of the emulated KRC's physics alone (headless, 1 kHz).

Runs the planing scene under the Cartesian impedance law (stiffness
(4000, 4000, 0) N/m and 300 Nm/rad, pressing with 20 N on the board) and
prints steps per second and the real-time factor, against bare mj_step on
the same model measured in the same run; then the same loop with
fill_measurement every cycle, as the emulator runs it. Each figure is the
best of --repeats runs (the machine is shared; the best run is the one
least disturbed by other processes).

Run: .venv/bin/python bench/bench_physics.py [--seconds 10] [--repeats 3]
"""
from __future__ import annotations

import argparse
import os
import time

import mujoco
import numpy as np

from sim.arm_physics import CART_IMP, ArmPhysics
from sim.kinematics import frame12_from_pose

COMMAND_DTYPE = np.dtype(
    [
        ("cart_pos", "<f4", (12,)),
        ("add_tcp_ft", "<f4", (6,)),
        ("cart_stiffness", "<f4", (6,)),
        ("cart_damping", "<f4", (6,)),
    ]
)
MEASUREMENT_DTYPE = np.dtype(
    [
        ("msr_jnt_pos", "<f4", (7,)),
        ("msr_cart_pos", "<f4", (12,)),
        ("msr_jnt_trq", "<f4", (7,)),
        ("est_ext_jnt_trq", "<f4", (7,)),
        ("est_ext_tcp_ft", "<f4", (6,)),
        ("jacobian", "<f4", (42,)),
        ("mass_matrix", "<f4", (49,)),
        ("gravity", "<f4", (7,)),
    ]
)


def _bare_steps_per_s(arm: ArmPhysics, steps: int) -> float:
    arm.reset()
    model, data = arm.model, arm.data
    start = time.perf_counter()
    for _ in range(steps):
        mujoco.mj_step(model, data)
    return steps / (time.perf_counter() - start)


def _controlled_steps_per_s(arm: ArmPhysics, steps: int, with_measurement: bool) -> tuple[float, float]:
    """(steps per wall-clock second, steps per CPU second of this process)."""
    arm.reset()
    cmd = np.zeros((), COMMAND_DTYPE)
    cmd["cart_pos"] = frame12_from_pose(arm.tcp_pose())
    cmd["cart_stiffness"] = [4000, 4000, 0, 300, 300, 300]
    cmd["cart_damping"] = 0.7
    cmd["add_tcp_ft"] = [0, 0, -20.0, 0, 0, 0]
    msr = np.zeros((), MEASUREMENT_DTYPE)
    start, start_cpu = time.perf_counter(), time.process_time()
    for _ in range(steps):
        arm.step(cmd, CART_IMP)
        if with_measurement:
            arm.fill_measurement(msr)
    elapsed, elapsed_cpu = time.perf_counter() - start, time.process_time() - start_cpu
    if abs(arm.contact_normal_force_n() - 20.0) > 2.0:
        raise SystemExit(f"benchmark scenario broke: normal force {arm.contact_normal_force_n():.2f} N")
    return steps / elapsed, steps / elapsed_cpu


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=10.0, help="simulated seconds per run")
    parser.add_argument("--repeats", type=int, default=3, help="runs per figure; the best is reported")
    args = parser.parse_args()
    arm = ArmPhysics("planing")
    steps = round(args.seconds / arm.dt_s)
    _controlled_steps_per_s(arm, 500, with_measurement=True)  # warm-up
    bare = controlled = controlled_cpu = emulated = 0.0
    for _ in range(max(args.repeats, 1)):
        bare = max(bare, _bare_steps_per_s(arm, steps))
        wall, cpu = _controlled_steps_per_s(arm, steps, with_measurement=False)
        controlled, controlled_cpu = max(controlled, wall), max(controlled_cpu, cpu)
        emulated = max(emulated, _controlled_steps_per_s(arm, steps, with_measurement=True)[0])
    print(f"# load average at the end: {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores")
    print(f"BENCH physics_mj_step_bare_steps_per_s {bare:.0f} steps/s")
    print(f"BENCH physics_steps_per_s {controlled:.0f} steps/s")
    print(f"BENCH physics_realtime_factor {controlled * arm.dt_s:.1f} x")
    # CPU time of this process alone: what the physics costs when the machine is shared.
    print(f"BENCH physics_realtime_factor_cpu {controlled_cpu * arm.dt_s:.1f} x")
    print(f"BENCH physics_control_law_cost_ratio {bare / controlled:.2f} x_bare_step_time")
    print(f"BENCH physics_with_measurement_steps_per_s {emulated:.0f} steps/s")
    print(f"BENCH physics_with_measurement_realtime_factor {emulated * arm.dt_s:.1f} x")
    print(f"BENCH physics_fill_measurement_us {(1.0 / emulated - 1.0 / controlled) * 1e6:.1f} us")

if __name__ == "__main__":
    main()
