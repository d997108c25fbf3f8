"""Side-by-side policy-search study on the via-point task (PI2, episodic PI2, PoWER, CMA-ES).

Every method gets the same budget: `n_updates` updates of `n_rollouts` exploration rollouts
(PoWER updates after every rollout, so it gets n_updates * n_rollouts of them), the same
structured noise of peak variance `gamma` (CMA: sigma0 = sqrt(gamma)) and the same seeds.
The curve of a run is the noiseless cost (and via-point distance) of the mean after each
update-sized block of rollouts.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from .cma_baseline import CMABaseline
from .errors import LearningError
from .exploration import Exploration, structured_precision
from .pi2 import PI2, EpisodicPI2
from .power import PoWER
from .tasks import ViaPointTask

METHODS = ("pi2", "episodic_pi2", "power", "cma")


@dataclass(frozen=True)
class StudyResult:
    """costs, via_distances_m: (n_seeds, n_updates + 1) curves, column 0 the initial policy."""
    method: str
    costs: np.ndarray
    via_distances_m: np.ndarray

    def updates_to_reach(self, distance_m: float) -> np.ndarray:
        """Per seed, the first update after which the via distance is below distance_m
        (n_updates + 1 where never)."""
        below = self.via_distances_m < distance_m
        return np.where(below.any(axis=1), below.argmax(axis=1), below.shape[1])


def run_via_point_study(method: str, seeds: Sequence[int], n_updates: int = 30,
                        n_rollouts: int = 10, gamma: float = 100.0,
                        task: ViaPointTask | None = None) -> StudyResult:
    """Run one method over several seeds on the via-point task."""
    if method not in METHODS:
        raise LearningError(f"method must be one of {METHODS}, got {method!r}")
    task = task or ViaPointTask()
    start = task.dmp.weights
    n_dims, n_kernels = start.shape
    costs = np.empty((len(seeds), n_updates + 1))
    distances = np.empty_like(costs)
    for row, seed in enumerate(seeds):
        exploration = Exploration.structured(n_dims, n_kernels, range(n_dims), gamma, seed=seed)
        means = [start]
        if method == "pi2":
            optimiser = PI2(task.dmp, task.dt_s, exploration, n_rollouts=n_rollouts,
                            control_precision=structured_precision(n_kernels))
            for _ in range(n_updates):
                optimiser.run_update(task.evaluate)
                means.append(optimiser.weights)
        elif method == "episodic_pi2":
            optimiser = EpisodicPI2(start, exploration, n_rollouts=n_rollouts)
            for _ in range(n_updates):
                optimiser.run_update(task.evaluate)
                means.append(optimiser.weights)
        elif method == "power":
            optimiser = PoWER(start, exploration, n_best=n_rollouts)
            for _ in range(n_updates):
                for _ in range(n_rollouts):
                    rollout = optimiser.ask()
                    optimiser.tell(rollout, task.rollout(rollout.weights).reward)
                means.append(optimiser.weights)
        else:
            optimiser = CMABaseline(start, range(n_dims), float(np.sqrt(gamma)),
                                    popsize=n_rollouts, seed=seed)
            for _ in range(n_updates):
                candidates = optimiser.ask()
                optimiser.tell(task.cost(candidates))
                means.append(optimiser.weights)
        stacked = np.stack(means)
        costs[row] = task.cost(stacked)
        distances[row] = task.via_distance(stacked)
    return StudyResult(method, costs, distances)
