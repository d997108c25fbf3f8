"""Benchmark of a transfer trial's emulated target: rollouts per second on the emulator over FRI.

The appliance (its link in its own process) and the lockstep emulator (its own process, scene
ball-in-a-cup: the bare arm with the task's ball, sim/task_emulation.py), the appliance holding
the clock as `appliance trial transfer --target emulator` does. Each rollout: the checks, the
joint move back to the swing's start, the 4 s swing's joints streamed over FRI in joint position
control, the ball scored by the emulator (appliance/trials/robot_rollout.py). The swing is the
imitated demonstration itself (every axis within the LWR 4+'s speeds). Also printed: how far
the emulated ball ends from the in-process task's on the same joint motion. Same-run baselines: the same rollout in-process (MuJoCo in C), and the
emulator's own step cost of the task ball per FRI cycle (the ball's scene stepped once with the
arm's state copied in).

Run: .venv/bin/python bench/bench_emulated_target.py [--rollouts 3]
"""
from __future__ import annotations

import argparse
import dataclasses
import os
import tempfile
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from appliance.config import Config  # noqa: E402
from appliance.service import Appliance  # noqa: E402
from appliance.trials.robot_rollout import RobotRollouts, joint_trajectory  # noqa: E402
from appliance.trials.skill_tasks import RolloutRequest, demonstration_dmp, run_rollout  # noqa: E402
from sim.task_emulation import TaskEmulation  # noqa: E402

TASK = "ball-in-a-cup"
LIMITS = dict(link_loss_timeout_s=1.0, watchdog_timeout_s=0.5)


def _request(seed: int) -> RolloutRequest:
    return RolloutRequest(TASK, demonstration_dmp(TASK).weights, 37.0, 1, seed)


def _ball_step_us(cycles: int = 3000) -> float:
    class Arm:
        def __init__(self, q):
            self.data = type("Data", (), {"qpos": np.array(q), "qvel": np.zeros(7)})()
            self.sim_time_s = 0.0

    q = joint_trajectory(_request(0))
    arm = Arm(q[0])
    emulation = TaskEmulation(arm)
    emulation.begin(TASK, 37.0, 1, 0, duration_s=cycles * 0.001)
    start = time.process_time()
    for k in range(cycles):
        arm.data.qpos[:] = q[min(k, len(q) - 1)]
        emulation.before_cycle()
    return (time.process_time() - start) / cycles * 1e6


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--rollouts", type=int, default=3)
    args = parser.parse_args()
    print(f"BENCH emulated_target_ball_step_us {_ball_step_us():.1f} us")
    start = time.process_time()
    for seed in range(args.rollouts):
        run_rollout(_request(seed))
    in_process = args.rollouts / (time.process_time() - start)
    print(f"BENCH emulated_target_in_process_rollouts_per_s {in_process:.2f} rollouts/s")
    config = Config()
    config.robot.listen_port = 0
    config.emulator.control_port = 0
    config.emulator.scene = TASK
    config.limits = dataclasses.replace(config.limits, **LIMITS)
    with tempfile.TemporaryDirectory() as data_dir, \
            Appliance(config, data_dir, lockstep=True, hold_clock=True) as app:
        app.set_mode("hold")
        app.wait_connected(30.0)
        rollouts = RobotRollouts(app, "emulator")
        rollouts(_request(100), 0, "warm-up")   # the first move to the swing's start
        start = time.perf_counter()
        gaps = []
        for seed in range(args.rollouts):
            result = rollouts(_request(seed), seed + 1, "bench")
            assert "refused" not in result.info and "aborted" not in result.info, result.info
            gaps.append(result.info)
        rate = args.rollouts / (time.perf_counter() - start)
    print(f"BENCH emulated_target_rollouts_per_s {rate:.3f} rollouts/s")
    gap = max(max(abs(info[k] - ref.info[k]) for k in ("final_height_m", "final_radial_m", "max_height_above_rim_m"))
              for info, ref in zip(gaps, (run_rollout(_request(seed)) for seed in range(args.rollouts))))
    print(f"BENCH emulated_target_ball_gap_mm {1000 * gap:.3f} mm")
    print(f"BENCH emulated_target_vs_in_process {rate / in_process:.4f} ratio")


if __name__ == "__main__":
    main()
