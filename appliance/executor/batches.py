"""Batches of the learning core through an executor: a PI2 / episodic-PI2 update, a CMA-ES
generation, an evaluation grid, a domain-randomisation batch.

The optimiser draws every noise vector itself (ask_batch / ask), so the weights a
batch runs do not depend on the back end; each rollout gets its own seed derived
from (seed, update, rollout index) and the costs are told back in index order,
so the same seeds give bit-identical weights after the update on any back end
and any number of workers.
"""
from __future__ import annotations

from typing import Callable, Sequence

import numpy as np

from .base import ProgressCallback, RolloutExecutor
from .errors import ExecutorError
from .spec import RolloutRequest, RolloutResult, TaskSpec, rollout_seeds

EVALUATION_STREAM = 1 << 20  # seeds of an update's noiseless evaluation rollout: a stream of its own


def pi2_costs(outcome) -> tuple[float, np.ndarray | None]:
    """(terminal cost, step costs) PI2 takes from an Outcome: its per-step costs when it has
    them (as ViaPointTask.evaluate), else its cost as the terminal cost."""
    if outcome.step_costs is not None:
        return 0.0, outcome.step_costs
    if outcome.cost is None:
        raise ExecutorError("the task's outcome has no cost: pass cost_of= to turn it into one")
    return float(outcome.cost), None


def run_batch_update(optimiser, executor: RolloutExecutor, task, task_parameter=None, seed: int = 0,
                     cost_of: Callable = pi2_costs, progress: ProgressCallback | None = None) -> float | None:
    """One update of a batch optimiser (PI2, EpisodicPI2: ask_batch / tell) with its
    exploration rollouts run by ``executor``; then its noiseless evaluation rollout, if it
    has one. Returns the evaluation cost (None without evaluation), like ``run_update``."""
    spec = TaskSpec.of(task)
    update = optimiser.update_index
    rollouts = optimiser.ask_batch()
    if rollouts and rollouts[0].kind == "exploration":
        seeds = rollout_seeds(seed, (update,), optimiser.n_rollouts)
        requests = [RolloutRequest(r.index, spec, r.weights, task_parameter, seeds[r.index]) for r in rollouts]
        for rollout, result in zip(rollouts, executor.map(requests, progress)):
            optimiser.tell(rollout, *cost_of(result.outcome))
    if optimiser.awaiting_evaluation:
        rollout = optimiser.ask()
        (evaluation_seed,) = rollout_seeds(seed, (update, EVALUATION_STREAM), 1)
        (result,) = executor.map([RolloutRequest(0, spec, rollout.weights, task_parameter, evaluation_seed)])
        optimiser.tell(rollout, cost_of(result.outcome)[0])
        return optimiser.history[-1]["evaluation_cost"]
    return None


def run_cma_generation(optimiser, executor: RolloutExecutor, task, task_parameter=None, seed: int = 0,
                       generation: int = 0, cost_of: Callable = lambda outcome: float(outcome.cost),
                       progress: ProgressCallback | None = None) -> np.ndarray:
    """One CMA-ES generation (CMABaseline: ask, tell costs) through ``executor``; its costs."""
    spec = TaskSpec.of(task)
    candidates = optimiser.ask()
    seeds = rollout_seeds(seed, (generation,), len(candidates))
    requests = [RolloutRequest(k, spec, w, task_parameter, seeds[k]) for k, w in enumerate(candidates)]
    costs = np.array([cost_of(result.outcome) for result in executor.map(requests, progress)], dtype=float)
    optimiser.tell(costs)
    return costs


def run_grid(executor: RolloutExecutor, task, weights: Sequence[np.ndarray], task_parameters: Sequence,
             replications: int = 1, seed: int = 0, progress: ProgressCallback | None = None
             ) -> list[list[RolloutResult]]:
    """An evaluation grid: ``weights[g]`` at ``task_parameters[g]``, ``replications`` rollouts
    each (seeds per point and replication), as one batch. results[g][r]."""
    if len(weights) != len(task_parameters):
        raise ExecutorError(f"{len(weights)} weight vectors for {len(task_parameters)} task parameters")
    if replications < 1:
        raise ExecutorError(f"replications must be at least 1, got {replications}")
    spec = TaskSpec.of(task)
    seeds = rollout_seeds(seed, (0,), len(weights) * replications)
    requests = [RolloutRequest(g * replications + r, spec, np.asarray(weights[g], dtype=float), task_parameters[g],
                               seeds[g * replications + r])
                for g in range(len(weights)) for r in range(replications)]
    flat = executor.map(requests, progress)
    return [flat[g * replications:(g + 1) * replications] for g in range(len(weights))]


def run_domain_randomisation(executor: RolloutExecutor, tasks: Sequence, weights: np.ndarray, task_parameter=None,
                             seed: int = 0, progress: ProgressCallback | None = None) -> list[RolloutResult]:
    """The same weights in every environment of ``tasks`` (one spec per environment, e.g. the
    air densities of the transfer trials) as one batch; results in ``tasks``' order."""
    specs = [TaskSpec.of(t) for t in tasks]
    seeds = rollout_seeds(seed, (0,), len(specs))
    w = np.asarray(weights, dtype=float)
    return executor.map([RolloutRequest(k, s, w, task_parameter, seeds[k]) for k, s in enumerate(specs)], progress)
