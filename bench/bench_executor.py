"""Rollouts per second of a simulated task on each executor back end, side by side in one run.

The same batch (N exploration rollouts of the task's initial weights plus noise,
per-rollout seeds) runs in-process (the baseline, one core), on a process pool
of 1 and 2 workers, and on a local Ray instance with 2 CPUs (2 actors). Every
back end first runs a warm-up batch (one rollout per worker) so that worker
start-up and model loading are not counted: a study keeps its workers. Prints
the rate of each, the speed-up over in-process and per worker (goal: >= 1.8x
with 2 workers on a 2-core machine), whether every back end returned
bit-identical outcomes, and the per-rollout overhead of the process pool and
of Ray (a rollout that does nothing, one worker, one rollout at a time, minus
the same in-process). The 1-minute load average before and after is printed:
on a shared machine other work takes cores from the pool.

    .venv/bin/python bench/bench_executor.py [--task planing-mujoco|planing-cutting|ball-in-a-cup|basketball|
                                                     MODULE:FACTORY ...] [--kwargs JSON] [--rollouts 16] [--no-ray]

Default: the planing stroke (MuJoCo) and ball-in-a-cup, one after the other.

ball-in-a-cup and basketball are the transfer trials' tasks (appliance.trials.skill_tasks,
environment 1, 37 cm / 180 cm) from their imitated weights plus 2 % noise (no motion out of
reach: a refused rollout costs nothing and would inflate the rate; the count is printed).

A MODULE:FACTORY task (e.g. ball-in-a-cup from sim/tasks) is built from --kwargs and
run with --weights-shape zeros plus noise.
"""
from __future__ import annotations

import argparse
import json
import os
import time

import numpy as np

from appliance.executor import InProcessExecutor, RolloutRequest, TaskSpec, rollout_seeds
from appliance.executor.processes import ProcessExecutor

NULL_TASK = TaskSpec("appliance.learning.tasks:PolynomialSkillTask", {"coefficients": [[0.0]]})


SKILL_TASKS = {"ball-in-a-cup": 37.0, "basketball": 180.0}


def _task(args) -> tuple[TaskSpec, np.ndarray, float | None, float]:
    """(spec, weights, task parameter, relative noise scale) of the benchmarked task."""
    if args.task in ("planing-mujoco", "planing-cutting"):
        from appliance.trials.simulated_planing import planing_task_spec

        return (*planing_task_spec(args.board, args.task.split("-")[1], seed=0), None, 0.2)
    if args.task in SKILL_TASKS:
        from appliance.trials.skill_tasks import demonstration_dmp

        spec = TaskSpec("appliance.trials.skill_tasks:SkillTask", {"task": args.task, "environment": 1})
        return spec, demonstration_dmp(args.task).weights, SKILL_TASKS[args.task], 0.02
    shape = tuple(json.loads(args.weights_shape))
    return TaskSpec(args.task, json.loads(args.kwargs)), np.zeros(shape), None, 0.2


def _requests(spec: TaskSpec, weights: np.ndarray, count: int, scale: float, stream: int,
              parameter: float | None = None) -> list[RolloutRequest]:
    rng = np.random.default_rng([7, stream])
    noise_scale = scale * (np.abs(weights) + 1e-3)
    seeds = rollout_seeds(3, stream, count)
    return [RolloutRequest(k, spec, weights + noise_scale * rng.standard_normal(weights.shape), parameter, seeds[k])
            for k in range(count)]


def _timed(executor, requests) -> tuple[float, float, list]:
    """(rollouts/s, wall seconds, results)."""
    started = time.perf_counter()
    results = executor.map(requests)
    wall = time.perf_counter() - started
    return len(requests) / wall, wall, results


def _overhead_ms(executor, count: int) -> float:
    """Per-rollout time of a do-nothing rollout through ``executor`` one at a time, minus in-process."""
    requests = [RolloutRequest(0, NULL_TASK, np.zeros(1), 0.0)]
    executor.map(requests)  # the worker builds the task
    baseline = InProcessExecutor()
    baseline.map(requests)
    lap = time.perf_counter()
    for _ in range(count):
        baseline.map(requests)
    local = (time.perf_counter() - lap) / count
    lap = time.perf_counter()
    for _ in range(count):
        executor.map(requests)
    return ((time.perf_counter() - lap) / count - local) * 1e3


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--task", nargs="+", default=["planing-mujoco", "ball-in-a-cup"],
                        help="one or more tasks, each benchmarked on every back end in turn")
    parser.add_argument("--board", default="A")
    parser.add_argument("--kwargs", default="{}", help="JSON keyword arguments of a MODULE:FACTORY task")
    parser.add_argument("--weights-shape", default="[1, 14]", help="JSON shape of a MODULE:FACTORY task's weights")
    parser.add_argument("--rollouts", type=int, default=None, help="rollouts per back end (default 16; 200 cutting)")
    parser.add_argument("--no-ray", action="store_true", help="skip the Ray back end")
    args = parser.parse_args()
    for index, task in enumerate(args.task):
        _bench_task(argparse.Namespace(**{**vars(args), "task": task}), overheads=index == 0)


def _bench_task(args, overheads: bool) -> None:
    count = args.rollouts or (200 if args.task == "planing-cutting" else 16)
    name = args.task.replace("-", "_").replace(":", "_").replace(".", "_")
    spec, weights, parameter, scale = _task(args)
    start_load = os.getloadavg()[0]
    print(f"BENCH executor_loadavg_start {start_load:.2f} load ({os.cpu_count()} cores)")
    backends = [("inprocess", InProcessExecutor, 1), ("processes1", lambda: ProcessExecutor(1), 1),
                ("processes2", lambda: ProcessExecutor(2), 2)]
    if not args.no_ray:
        def ray2():
            from appliance.executor.ray_backend import RayExecutor
            return RayExecutor("local", num_cpus=2)
        backends.append(("ray2", ray2, 2))
    rates, outcomes, overhead_ms, shares = {}, {}, {}, {}
    for label, make, workers in backends:
        executor = make()
        try:
            executor.map(_requests(spec, weights, workers, scale, 99, parameter))  # warm-up: start, import, load
            rates[label], wall, results = _timed(executor, _requests(spec, weights, count, scale, 1, parameter))
            shares[label] = sum(r.cpu_seconds for r in results) / (wall * workers)
            outcomes[label] = [(r.outcome.cost, r.outcome.reward) for r in results]
            if overheads and label in ("processes1", "ray2"):
                overhead_ms[label] = _overhead_ms(executor, 200 if label == "processes1" else 100)
        finally:
            executor.close()
        print(f"BENCH executor_{name}_{label}_rollouts_per_s {rates[label]:.2f} rollouts/s ({workers} worker"
              f"{'s' if workers > 1 else ''}, {count} rollouts)", flush=True)
        # CPU time the workers got in their rollouts per wall second and worker: 1.0 on free cores
        print(f"BENCH executor_{name}_{label}_cpu_share_per_worker {shares[label]:.2f} of a core", flush=True)
    base = rates["inprocess"]
    for label, _, workers in backends[1:]:
        speedup = rates[label] / base
        print(f"BENCH executor_{name}_{label}_speedup {speedup:.2f} x (vs in-process, same run)")
        print(f"BENCH executor_{name}_{label}_speedup_per_worker {speedup / workers:.2f} x")
        # the speed-up had each worker had a core to itself as the baseline had its share
        print(f"BENCH executor_{name}_{label}_speedup_per_cpu_share "
              f"{speedup * shares['inprocess'] / shares[label]:.2f} x (load-normalised)")
    if args.task in SKILL_TASKS:
        refused = sum("refused" in (r.outcome.info or {}) for r in results)
        print(f"BENCH executor_{name}_refused_rollouts {refused} of {count}")
    identical = all(outcomes[label] == outcomes["inprocess"] for label in outcomes)
    print(f"BENCH executor_{name}_outcomes_identical_across_backends {int(identical)} bool")
    if "processes1" in overhead_ms:
        print(f"BENCH executor_processes_overhead_per_rollout {overhead_ms['processes1']:.3f} ms")
    if "ray2" in overhead_ms:
        print(f"BENCH executor_ray_overhead_per_rollout {overhead_ms['ray2']:.3f} ms")
    end_load = os.getloadavg()[0]
    print(f"BENCH executor_loadavg_end {end_load:.2f} load")
    if max(start_load, end_load) > 0.5:
        print(f"note: the 1-minute load average was {start_load:.1f} -> {end_load:.1f} on {os.cpu_count()} cores: "
              "other processes took CPU time from the workers, so the speed-ups above understate the back ends")


if __name__ == "__main__":
    main()
