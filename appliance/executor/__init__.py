"""Rollout executor: every batch of independent simulated rollouts, on one core, all cores or a Ray cluster.

A batch is a list of :class:`RolloutRequest` (index, task spec, weights, task
parameter, seed); an executor runs them and hands back :class:`RolloutResult`
(index, the task's Outcome, worker, seconds, attempt):

    with make_executor(config.executor, workers=args.workers, ray_address=args.ray) as executor:
        results = executor.map(requests, progress=lambda p: print(p.text()))   # request order
        for result in executor.results(requests): ...                          # as they finish

Back ends (``[executor] backend`` in appliance.toml, or --workers N / --ray ADDRESS):

* ``in-process`` (InProcessExecutor): one after the other in the caller; the
  reference, and what a batch of one or a one-core machine gets;
* ``processes`` (ProcessExecutor): spawned worker processes, one BLAS thread
  each; the ``auto`` default when more than one core is free;
* ``ray`` (RayExecutor): actors on a Ray cluster (``address``: "local" for a
  private instance, "auto", "ray://head:10001"); needs ``pip install -e
  ".[cluster]"`` on every node.

Guarantees, whatever the back end and the number of workers:

* Same inputs, same results: the optimiser draws all exploration noise
  (ask_batch), each rollout gets its own seed derived from (seed, update,
  index) by :func:`rollout_seeds`, and costs are told in index order
  (:func:`run_batch_update`), so the weights after an update are
  bit-identical (tests/executor).
* No lost rollout: a worker that dies, or runs past ``rollout_timeout_s``, is
  reported (``executor.incidents``, the progress callback, a log warning),
  replaced, and its rollout rerun once on a fresh worker; lost a second time,
  the batch raises RolloutLost. A task that raises ends the batch with
  RolloutFailed carrying the worker's traceback (not rerun: it would raise
  again). Ctrl-C ends every worker.
* Progress: BatchProgress (done / total, rollouts/s, incidents) after every
  finished rollout.

Writing a task for it (e.g. sim/tasks' ball-in-a-cup, basketball):

* the Task protocol of appliance.learning.tasks: ``rollout(weights,
  task_parameter) -> Outcome``; a stochastic task takes a ``seed`` keyword too
  and must be a pure function of (weights, task_parameter, seed): reset the
  simulation (mj_resetData, fresh or snapshotted state) at every rollout, as a
  worker runs many rollouts of many batches in any order;
* reached through a picklable :class:`TaskSpec`: ``TaskSpec("sim.tasks.cup:
  BallInACup", {"environment": 3})`` names a factory and plain-data keyword
  arguments; a worker builds the task once (loads its MuJoCo model) and keeps
  it for every later rollout of the same spec. ``TaskSpec.of(task)`` sends a
  small picklable task object instead (PolynomialSkillTask);
* a domain-randomisation batch gives each request its own spec (one per
  environment): :func:`run_domain_randomisation`. An evaluation grid:
  :func:`run_grid`. A CMA-ES generation: :func:`run_cma_generation`.
* the Outcome (and its info) must be picklable: numbers, strings, arrays.

PoWER as the trials use it updates after every rollout: its rollouts depend
on each other and stay sequential. The supervised planing session is
sequential too (appliance/trials/planing_session.py says why); its simulated
stroke runs as a batch task in appliance/trials/simulated_planing.py.
"""
from .base import BatchProgress, Incident, ProgressCallback, RolloutExecutor, WorkerExecutor
from .batches import (pi2_costs, run_batch_update, run_cma_generation, run_domain_randomisation,
                      run_grid)
from .choose import BACKENDS, make_executor
from .cores import free_cores, usable_cores
from .errors import ExecutorError, RolloutFailed, RolloutLost
from .inprocess import InProcessExecutor
from .spec import RolloutRequest, RolloutResult, TaskSpec, requests_for, rollout_seeds

__all__ = [
    "BACKENDS", "BatchProgress", "ExecutorError", "InProcessExecutor", "Incident", "ProgressCallback",
    "RolloutExecutor", "RolloutFailed", "RolloutLost", "RolloutRequest", "RolloutResult", "TaskSpec",
    "WorkerExecutor", "free_cores", "make_executor", "pi2_costs", "requests_for", "rollout_seeds",
    "run_batch_update", "run_cma_generation", "run_domain_randomisation", "run_grid", "usable_cores",
]


def __getattr__(name: str):
    # The worker back ends load on first use (Ray is an optional extra).
    if name == "ProcessExecutor":
        from .processes import ProcessExecutor
        return ProcessExecutor
    if name == "RayExecutor":
        from .ray_backend import RayExecutor
        return RayExecutor
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
