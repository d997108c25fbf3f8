"""Benchmark of the transfer-trial tasks: rollouts per second on one core, headless.

For each task: whole rollouts (weights -> DMP at 1 kHz -> joint setpoints -> the link's check
against the LWR's axis limits -> MuJoCo under the position law, mujoco.rollout in C -> reward)
with the imitated weights plus exploration noise, in one process and thread; then the parts:
the DMP alone, the check (with the inverse kinematics), and the physics alone. The same-run
baseline is the bare arm model (scene_bare.xml: the arm and its planing tool, no ball, no
air) stepped in C for the same number of steps, which shows what the task's physics
(contacts, string, fluid) adds.

Every figure is the best of --repeats runs by this process's CPU time (the machine may be
shared); goal: ball-in-a-cup >= 10 rollouts/s of its swing (4 s since the swing keeps within the
LWR's axis speeds; the issue's goal was set for a 3 s one). The rollouts timed are ones that run:
noisy draws the LWR's limits refuse (no physics) are drawn again, and counted.

Run: .venv/bin/python bench/bench_tasks.py [--rollouts 20] [--repeats 3]
"""
from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import mujoco  # noqa: E402
import mujoco.rollout  # noqa: E402
import numpy as np  # noqa: E402

from appliance.trials.skill_tasks import (RolloutRequest, demonstration_dmp, joint_trajectory,  # noqa: E402
                                          joint_limits_refusal, physics, policy_path, run_batch)
from sim.tasks import ball_in_cup, basketball  # noqa: E402
from sim.tasks.scene import MODELS_DIR, SceneError  # noqa: E402

TASKS = {"ball-in-a-cup": (37.0, ball_in_cup.ROLLOUT_DURATION_S), "basketball": (180.0, basketball.ROLLOUT_DURATION_S)}


def _best(function, repeats: int) -> float:
    best = float("inf")
    for _ in range(repeats):
        start = time.process_time()
        function()
        best = min(best, time.process_time() - start)
    return best


def _bare_arm_seconds(steps: int, repeats: int) -> float:
    model = mujoco.MjModel.from_xml_path(str(MODELS_DIR / "scene_bare.xml"))
    data = mujoco.MjData(model)
    state = np.empty(mujoco.mj_stateSize(model, mujoco.mjtState.mjSTATE_FULLPHYSICS))
    mujoco.mj_getState(model, data, state, mujoco.mjtState.mjSTATE_FULLPHYSICS)
    control = np.zeros((1, steps, model.nu))
    return _best(lambda: mujoco.rollout.rollout(model, data, state[None], control, nstep=steps), repeats)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--rollouts", type=int, default=20)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    rng = np.random.default_rng(0)
    for task, (parameter, duration_s) in TASKS.items():
        w0 = demonstration_dmp(task).weights
        noise = 0.05 * np.std(w0)
        # rollouts that run: a draw beyond the LWR's axis limits is refused before any physics
        requests, draws = [], 0
        while len(requests) < args.rollouts:
            draws += 1
            request = RolloutRequest(task, w0 + rng.normal(0.0, noise, w0.shape), parameter, 1, len(requests))
            try:
                if joint_limits_refusal(joint_trajectory(request)) is None:
                    requests.append(request)
            except SceneError:                             # out of the arm's reach: refused too
                pass
        physics(task, 1)                                   # the scene is built once per process
        total = _best(lambda: run_batch(requests), args.repeats) / args.rollouts
        path = _best(lambda: [policy_path(task, r.weights) for r in requests], args.repeats) / args.rollouts
        check = _best(lambda: [joint_limits_refusal(joint_trajectory(r)) for r in requests], args.repeats) / args.rollouts
        steps = int(round(duration_s / 0.001))
        bare = _bare_arm_seconds(steps, args.repeats)
        print(f"BENCH tasks_{task}_rollouts_per_s {1.0 / total:.1f} rollouts/s")
        print(f"BENCH tasks_{task}_ms_per_rollout {total * 1e3:.1f} ms ({duration_s:.0f} s simulated at 1 kHz)")
        print(f"BENCH tasks_{task}_dmp_ms {path * 1e3:.2f} ms")
        print(f"BENCH tasks_{task}_limits_check_ms {(check - path) * 1e3:.2f} ms (the link's check of the joints; "
              f"{draws - len(requests)} of {draws} noisy draws refused by it)")
        print(f"BENCH tasks_{task}_physics_us_per_step {(total - check) / steps * 1e6:.1f} us")
        print(f"BENCH tasks_{task}_bare_arm_us_per_step {bare / steps * 1e6:.1f} us")
        print(f"BENCH tasks_{task}_vs_bare_arm {(total - check) / bare:.2f} x")


if __name__ == "__main__":
    main()
