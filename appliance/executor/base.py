"""The executor interface and the scheduling every worker-based back end shares.

``RolloutExecutor.results(requests)`` yields results as rollouts finish;
``map(requests)`` returns them in request order. A back end with workers
(processes, Ray actors) supplies five primitives (start a worker, submit one
request to it, wait for events, kill it, name it) and :class:`WorkerExecutor`
does the rest once for all of them: one rollout per idle worker at a time, a
deadline per rollout, a dead or hung worker reported and replaced and its
rollout rerun once on a fresh worker, a second loss ending the batch with
RolloutLost (an update never goes on without a rollout), a task's own error
ending it with RolloutFailed (not rerun: it would fail again), Ctrl-C closing
every worker. The rollout timeout counts the rollout itself: where a back end
reports that its worker has built the task, the worker's start-up and model
loading before that have a start-up allowance of their own.
"""
from __future__ import annotations

import itertools
import logging
import time
from abc import ABC, abstractmethod
from collections import deque
from dataclasses import dataclass, field
from typing import Any, Callable, Iterator, Sequence

from .errors import ExecutorError, RolloutFailed, RolloutLost
from .spec import RolloutRequest, RolloutResult

log = logging.getLogger(__name__)

DEFAULT_ROLLOUT_TIMEOUT_S = 300.0


@dataclass
class Incident:
    """A worker that died or hung: which rollout it had, and whether that rollout is rerun."""
    index: int
    worker: str
    reason: str  # "died" or "hung"
    detail: str
    rerun: bool

    def text(self) -> str:
        then = "rerunning it on a fresh worker" if self.rerun else "not rerun again: the batch stops"
        return f"{self.worker} {self.reason} during rollout {self.index} ({self.detail}); {then}"


@dataclass
class BatchProgress:
    """Where a batch is: rollouts done of total, elapsed seconds, the incidents so far."""
    done: int
    total: int
    elapsed_s: float
    incidents: list[Incident] = field(default_factory=list)

    @property
    def rollouts_per_s(self) -> float:
        return self.done / self.elapsed_s if self.elapsed_s > 0 else 0.0

    def text(self) -> str:
        return f"rollouts {self.done}/{self.total}, {self.rollouts_per_s:.2f} rollouts/s"


ProgressCallback = Callable[[BatchProgress], None]


class RolloutExecutor(ABC):
    """Runs batches of independent rollouts; results never depend on the back end."""

    #: "in-process", "processes" or "ray"
    backend: str = ""

    def __init__(self) -> None:
        self.incidents: list[Incident] = []

    @property
    @abstractmethod
    def workers(self) -> int:
        """How many rollouts run at once."""

    @abstractmethod
    def results(self, requests: Sequence[RolloutRequest],
                progress: ProgressCallback | None = None) -> Iterator[RolloutResult]:
        """Yield each request's result as it finishes (any order)."""

    def map(self, requests: Sequence[RolloutRequest], progress: ProgressCallback | None = None) -> list[RolloutResult]:
        """Every request's result, in the requests' order."""
        by_index = {r.index: r for r in self.results(requests, progress)}
        return [by_index[r.index] for r in requests]

    def close(self) -> None:
        """Stop the workers (an executor is closed once; closing twice is harmless)."""

    def __enter__(self) -> "RolloutExecutor":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def describe(self) -> str:
        return f"{self.backend}, {self.workers} worker{'s' if self.workers != 1 else ''}"


def _checked(requests: Sequence[RolloutRequest]) -> list[RolloutRequest]:
    batch = list(requests)
    indices = [r.index for r in batch]
    if len(set(indices)) != len(indices):
        raise ExecutorError("a batch's rollout indices must be unique")
    for r in batch:
        if not isinstance(r, RolloutRequest):
            raise ExecutorError(f"a batch holds RolloutRequest items, got {type(r).__name__}")
    return batch


@dataclass
class _Running:
    worker: Any
    request: RolloutRequest
    attempt: int
    deadline: float


@dataclass
class WorkerEvent:
    """What a back end's wait reports for a submitted ticket.

    kind: "started" (the task is built, the rollout runs; payload None), "ok" (payload:
    (outcome, seconds, cpu seconds)), "error" (payload: (message, traceback text)), "dead" (payload: a
    description of how the worker ended)."""
    ticket: int
    kind: str
    payload: Any


class WorkerExecutor(RolloutExecutor):
    """Scheduling, deadlines, reruns and progress over a back end's workers."""

    def __init__(self, workers: int, rollout_timeout_s: float = DEFAULT_ROLLOUT_TIMEOUT_S) -> None:
        super().__init__()
        if workers < 1:
            raise ExecutorError(f"an executor needs at least one worker, got {workers}")
        if not rollout_timeout_s > 0:
            raise ExecutorError(f"the rollout timeout must be positive, got {rollout_timeout_s}")
        self._n_workers = int(workers)
        self.rollout_timeout_s = float(rollout_timeout_s)
        self._tickets = itertools.count()
        self._numbers = itertools.count(1)
        self._idle: list[Any] = []
        self._live: list[Any] = []
        self._closed = False
        self._started = False

    # --- what a back end supplies ------------------------------------------------------
    @abstractmethod
    def _start_worker(self, number: int) -> Any:
        """Start worker ``number`` (1, 2, ...; a replacement gets the next number); its handle."""

    @abstractmethod
    def _submit(self, worker: Any, ticket: int, request: RolloutRequest) -> None:
        """Hand ``request`` to an idle worker."""

    @abstractmethod
    def _wait(self, running: dict[int, Any], timeout_s: float) -> list[WorkerEvent]:
        """Events of the running tickets (ticket -> worker) within ``timeout_s`` (may be none)."""

    @abstractmethod
    def _kill(self, worker: Any) -> None:
        """End a worker now (it may already be gone)."""

    @abstractmethod
    def _name(self, worker: Any) -> str:
        """How reports name the worker."""

    # --- the shared part ---------------------------------------------------------------
    def _first_deadline_s(self) -> float:
        """Seconds from handing a rollout over to its deadline. A back end whose workers say
        "started" once the task is built (a fresh worker imports and loads its model first)
        allows start-up time here and the rollout timeout from "started" on."""
        return self.rollout_timeout_s

    @property
    def workers(self) -> int:
        return self._n_workers

    def start(self) -> None:
        """Start the workers now (otherwise on the first batch)."""
        if self._closed:
            raise ExecutorError(f"this {self.backend} executor is closed")
        if not self._started:
            self._started = True
            for _ in range(self._n_workers):
                self._idle.append(self._spawn())

    def results(self, requests: Sequence[RolloutRequest],
                progress: ProgressCallback | None = None) -> Iterator[RolloutResult]:
        batch = _checked(requests)
        self.start()
        queue: deque[tuple[RolloutRequest, int]] = deque((r, 1) for r in batch)
        running: dict[int, _Running] = {}
        state = BatchProgress(0, len(batch), 0.0)
        began = time.monotonic()
        finished = False
        try:
            while queue or running:
                while queue and self._idle:
                    request, attempt = queue.popleft()
                    worker = self._idle.pop(0)
                    ticket = next(self._tickets)
                    self._submit(worker, ticket, request)
                    running[ticket] = _Running(worker, request, attempt, time.monotonic() + self._first_deadline_s())
                wait_s = max(0.0, min(r.deadline for r in running.values()) - time.monotonic())
                for event in self._wait({t: r.worker for t, r in running.items()}, wait_s):
                    if event.kind == "started":  # the task is built: the rollout's own time starts now
                        running[event.ticket].deadline = time.monotonic() + self.rollout_timeout_s
                        continue
                    job = running.pop(event.ticket)
                    if event.kind == "ok":
                        self._idle.append(job.worker)
                        outcome, seconds, cpu_seconds = event.payload
                        state.done += 1
                        state.elapsed_s = time.monotonic() - began
                        if progress is not None:
                            progress(state)
                        yield RolloutResult(job.request.index, outcome, self._name(job.worker), seconds, job.attempt,
                                            cpu_seconds)
                    elif event.kind == "error":
                        self._idle.append(job.worker)
                        message, trace = event.payload
                        raise RolloutFailed(f"rollout {job.request.index} failed in {self._name(job.worker)}: "
                                            f"{message}", job.request.index, trace)
                    else:
                        self._lost(job, "died", str(event.payload), queue, state, progress)
                now = time.monotonic()
                for ticket in [t for t, r in running.items() if r.deadline <= now]:
                    job = running.pop(ticket)
                    self._lost(job, "hung", f"no result within the {self.rollout_timeout_s:g} s rollout timeout",
                               queue, state, progress)
            finished = True
        except KeyboardInterrupt:
            self.close()
            raise
        finally:
            if not finished and not self._closed:
                # Abandoned mid-batch (an error, or the caller stopped iterating): the busy
                # workers' results would arrive in a later batch, so they are replaced.
                for job in running.values():
                    self._retire(job.worker)
                    self._idle.append(self._spawn())

    def _lost(self, job: _Running, reason: str, detail: str, queue: deque, state: BatchProgress,
              progress: ProgressCallback | None) -> None:
        name = self._name(job.worker)
        self._retire(job.worker)
        self._idle.append(self._spawn())
        incident = Incident(job.request.index, name, reason, detail, rerun=job.attempt == 1)
        self.incidents.append(incident)
        state.incidents.append(incident)
        log.warning("%s", incident.text())
        if progress is not None:
            progress(state)
        if job.attempt > 1:
            raise RolloutLost(f"rollout {job.request.index} was lost twice ({incident.text()}); "
                              "the batch stops rather than update without it", job.request.index)
        queue.appendleft((job.request, job.attempt + 1))

    def _spawn(self) -> Any:
        worker = self._start_worker(next(self._numbers))
        self._live.append(worker)
        return worker

    def _retire(self, worker: Any) -> None:
        self._kill(worker)
        if worker in self._live:
            self._live.remove(worker)

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        for worker in list(self._live):
            self._retire(worker)
        self._idle = []
        self._close_workers()

    def _close_workers(self) -> None:
        """After every worker has ended (a back end may do more: shut a Ray instance it started)."""
