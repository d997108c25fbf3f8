"""Tasks for the executor's tests, importable by spawned workers and Ray actors (module
tests.executor.helper_tasks). Each is a pure function of (weights, seed) except for the fault
it injects, which a marker file in ``marker_dir`` makes happen on the first attempt only."""
import os
import time
from pathlib import Path

import numpy as np

from appliance.learning.tasks import Outcome


def _value(weights, seed) -> float:
    w = np.asarray(weights, dtype=float).reshape(-1)
    noise = np.random.default_rng(seed).standard_normal(w.size)
    return float(np.sum((w - 0.3) ** 2) + 0.01 * noise @ w)


class FaultyTask:
    """fault: None, "hang_once" (sleeps until killed, first attempt only), "kill_me_once" (writes its
    pid to marker_dir/pid and sleeps, for the test to kill), "exit_always" (the process exits),
    "raise" (ValueError). The fault hits the rollout whose first weight equals ``target``."""

    def __init__(self, fault=None, marker_dir=None, target=None, sleep_s: float = 0.0):
        self.fault = fault
        self.marker_dir = None if marker_dir is None else Path(marker_dir)
        self.target = target
        self.sleep_s = sleep_s

    def rollout(self, weights, task_parameter=None, seed=None) -> Outcome:
        w = np.asarray(weights, dtype=float).reshape(-1)
        if self.sleep_s:
            time.sleep(self.sleep_s)
        if self.fault is not None and self.target is not None and w[0] == self.target:
            marker = self.marker_dir / "attempted"
            if self.fault == "raise":
                raise ValueError("the task refuses these weights")
            if self.fault == "exit_always":
                os._exit(3)
            if not marker.exists():
                marker.write_text("1")
                if self.fault == "kill_me_once":
                    (self.marker_dir / "pid").write_text(str(os.getpid()))
                time.sleep(120)
        cost = _value(w, seed)
        return Outcome(reward=float(np.exp(-cost)), success=cost < 0.1, cost=cost, info={"pid": os.getpid()})


def faulty_spec(**kwargs):
    from appliance.executor import TaskSpec

    return TaskSpec("tests.executor.helper_tasks:FaultyTask",
                    {k: str(v) if k == "marker_dir" else v for k, v in kwargs.items()})
