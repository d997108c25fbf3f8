"""What travels to a worker: a picklable task recipe, the rollout requests, their results.

A worker never receives a live task (a MuJoCo model, an open file): it receives
a :class:`TaskSpec`, builds the task from it once and keeps it (keyed by the
spec's digest) for every later rollout of the same spec. The same code runs
the rollout in every back end (:func:`run_request`), so an outcome cannot
depend on where it ran.
"""
from __future__ import annotations

import hashlib
import importlib
import inspect
import pickle
from collections import OrderedDict
from dataclasses import dataclass, field
from typing import Any, Sequence

import numpy as np

from .errors import ExecutorError

#: Built tasks a worker keeps (least recently used beyond this are dropped):
#: enough for a domain-randomisation batch over the thesis' five environments.
TASK_CACHE_SIZE = 8


@dataclass(frozen=True)
class TaskSpec:
    """A recipe for a Task: ``factory`` ("package.module:callable") called with ``kwargs``.

    The callable returns an object with ``rollout(weights, task_parameter[, seed=...]) ->
    Outcome`` (appliance.learning.tasks). ``kwargs`` must be picklable plain data (numbers,
    strings, lists, dicts, numpy arrays). A worker imports the module, so on a Ray cluster
    every node needs this project installed. ``TaskSpec.of(task)`` wraps a task object that
    is itself picklable (e.g. PolynomialSkillTask) instead.
    """
    factory: str
    kwargs: dict = field(default_factory=dict)
    pickled: bytes | None = None  # a pickled task object (TaskSpec.of); factory is then its class name
    key: str = field(default="", compare=False)

    def __post_init__(self) -> None:
        if self.pickled is None and (not isinstance(self.factory, str) or ":" not in self.factory):
            raise ExecutorError(f"a task spec's factory must read 'package.module:callable', got {self.factory!r}")
        try:
            payload = self.pickled if self.pickled is not None else pickle.dumps((self.factory, self.kwargs), protocol=5)
        except (pickle.PicklingError, TypeError, AttributeError) as exc:
            raise ExecutorError(f"the task spec {self.factory} is not picklable: {exc}") from None
        object.__setattr__(self, "key", hashlib.sha1(payload).hexdigest())

    @classmethod
    def of(cls, task) -> "TaskSpec":
        """A spec carrying a picklable task object (pickled once here)."""
        if isinstance(task, TaskSpec):
            return task
        try:
            payload = pickle.dumps(task, protocol=5)
        except (pickle.PicklingError, TypeError, AttributeError) as exc:
            raise ExecutorError(f"{type(task).__name__} cannot be sent to a worker ({exc}): give a TaskSpec "
                                "that builds it there instead") from None
        return cls(factory=f"{type(task).__module__}:{type(task).__qualname__}", pickled=payload)

    def build(self):
        """The task (in the worker)."""
        if self.pickled is not None:
            return pickle.loads(self.pickled)
        module_name, _, name = self.factory.partition(":")
        try:
            target = importlib.import_module(module_name)
            for part in name.split("."):
                target = getattr(target, part)
        except (ImportError, AttributeError) as exc:
            raise ExecutorError(f"task factory {self.factory} not found: {exc}") from None
        return target(**self.kwargs)


@dataclass(frozen=True)
class RolloutRequest:
    """One rollout to run: ``task`` with ``weights`` at ``task_parameter``.

    index: its place in the batch (results come back in index order); seed: the rollout's
    own seed, derived by the caller (``rollout_seeds``), passed to a task whose rollout takes
    ``seed``; None for a deterministic task."""
    index: int
    task: TaskSpec
    weights: np.ndarray
    task_parameter: Any = None
    seed: int | None = None


@dataclass(frozen=True)
class RolloutResult:
    """A finished rollout: the task's Outcome, and where and how long it ran.

    worker: the back end's name for the worker ("in-process", "process 2", "ray actor 1");
    seconds: the rollout's own run time in the worker (task building excluded); attempt: 1,
    or 2 when it was rerun after its first worker died or hung; cpu_seconds: the CPU time the
    worker's thread spent in the rollout (below ``seconds`` when other processes share the cores)."""
    index: int
    outcome: Any
    worker: str
    seconds: float
    attempt: int = 1
    cpu_seconds: float = 0.0


def rollout_seeds(seed: int, stream: Sequence[int] | int, count: int) -> list[int]:
    """``count`` per-rollout seeds derived from (``seed``, ``stream``), e.g. stream (update,)
    or (round, phase): independent of how the batch is split over workers, different per
    rollout (never one seed shared), the same on every run."""
    path = [int(stream)] if isinstance(stream, (int, np.integer)) else [int(s) for s in stream]
    children = np.random.SeedSequence([int(seed), *path]).spawn(int(count))
    return [int(child.generate_state(1, dtype=np.uint64)[0] >> np.uint64(1)) for child in children]


def requests_for(task: TaskSpec, weights: Sequence[np.ndarray] | np.ndarray, task_parameter=None,
                 seeds: Sequence[int] | None = None) -> list[RolloutRequest]:
    """Requests for a batch of weights (K, ...) on one task at one task parameter."""
    spec = TaskSpec.of(task)
    batch = [np.asarray(w, dtype=float) for w in weights]
    if seeds is not None and len(seeds) != len(batch):
        raise ExecutorError(f"{len(batch)} rollouts need {len(batch)} seeds, got {len(seeds)}")
    return [RolloutRequest(k, spec, w, task_parameter, None if seeds is None else int(seeds[k]))
            for k, w in enumerate(batch)]


class TaskCache:
    """The tasks one worker has built, by spec digest (kept loaded between rollouts)."""

    def __init__(self, size: int = TASK_CACHE_SIZE) -> None:
        self.size = size
        self._tasks: OrderedDict[str, tuple[Any, bool]] = OrderedDict()
        self.builds = 0

    def get(self, spec: TaskSpec) -> tuple[Any, bool]:
        """(task, whether its rollout takes a seed)."""
        entry = self._tasks.get(spec.key)
        if entry is None:
            task = spec.build()
            rollout = getattr(task, "rollout", None)
            if not callable(rollout):
                raise ExecutorError(f"{spec.factory} built {type(task).__name__}, which has no rollout method")
            try:
                takes_seed = "seed" in inspect.signature(rollout).parameters
            except (TypeError, ValueError):
                takes_seed = False
            entry = (task, takes_seed)
            self._tasks[spec.key] = entry
            self.builds += 1
            while len(self._tasks) > self.size:
                self._tasks.popitem(last=False)
        else:
            self._tasks.move_to_end(spec.key)
        return entry


def run_request(cache: TaskCache, request: RolloutRequest) -> tuple[Any, float, float]:
    """Run one request with the worker's cached task: (outcome, seconds of the rollout itself,
    CPU seconds of this thread in it)."""
    import time

    task, takes_seed = cache.get(request.task)
    started = time.perf_counter()
    cpu = time.thread_time()
    if takes_seed:
        outcome = task.rollout(request.weights, request.task_parameter, seed=request.seed)
    else:
        outcome = task.rollout(request.weights, request.task_parameter)
    return outcome, time.perf_counter() - started, time.thread_time() - cpu
