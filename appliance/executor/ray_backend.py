"""The Ray back end: one actor per CPU of a Ray cluster, or of a local Ray instance.

``address``: "local" starts a private Ray instance on this machine (with
``num_cpus``, default every core); "auto" joins the cluster `ray start` set up
here; "ray://head:10001" (Ray Client) or "head:6379" joins a remote one. When
Ray is already initialised in this process, that instance is used. Needs the
optional extra: ``pip install -e ".[cluster]"``, on every node of a cluster
(its workers import the task's module).

Each actor (``num_cpus=1``, one BLAS thread) keeps the tasks it built between
rollouts; each gets one rollout at a time, and ``ray.wait`` hands results
back as they finish. A dead actor (RayActorError) or one past the rollout
timeout is killed, replaced and its rollout rerun once; the base class does
that bookkeeping for every back end. Ray's own scheduling, transport and
fault handling do the distribution: nothing here talks to another machine.
"""
from __future__ import annotations

import traceback
from dataclasses import dataclass
from typing import Any

from .base import DEFAULT_ROLLOUT_TIMEOUT_S, WorkerEvent, WorkerExecutor
from .errors import ExecutorError
from .spec import RolloutRequest, TaskCache, run_request

ONE_THREAD_ENV = {"OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}


class RolloutActor:
    """What runs inside each Ray actor (a plain class; ray.remote wraps it at start-up)."""

    def __init__(self) -> None:
        self.cache = TaskCache()

    def run(self, ticket: int, request: RolloutRequest):
        try:
            return ticket, "ok", run_request(self.cache, request)
        except Exception as exc:  # the task's own error goes back to the driver
            return ticket, "error", (f"{type(exc).__name__}: {exc}", traceback.format_exc())

    def pid(self) -> int:
        import os

        return os.getpid()


def _import_ray():
    try:
        import ray
    except ImportError:
        raise ExecutorError('the Ray back end needs Ray: pip install -e ".[cluster]"') from None
    return ray


@dataclass(eq=False)
class _Actor:
    number: int
    handle: Any
    ref: Any = None


class RayExecutor(WorkerExecutor):
    backend = "ray"

    def __init__(self, address: str = "local", workers: int | None = None, num_cpus: int | None = None,
                 rollout_timeout_s: float = DEFAULT_ROLLOUT_TIMEOUT_S) -> None:
        ray = _import_ray()
        self._ray = ray
        self._owns_ray = False
        if not ray.is_initialized():
            options: dict[str, Any] = {"include_dashboard": False, "log_to_driver": False,
                                       "configure_logging": False}
            if address == "local":
                options["num_cpus"] = num_cpus
            elif num_cpus is not None:
                raise ExecutorError("num_cpus is for a local Ray instance; a cluster has its own")
            try:
                ray.init(address=address, **options)
            except (ConnectionError, ValueError, RuntimeError) as exc:
                raise ExecutorError(f"cannot reach the Ray cluster at {address!r}: {exc}") from None
            self._owns_ray = True
        cpus = int(ray.cluster_resources().get("CPU", 1))
        if workers is None:
            workers = max(1, cpus)
        self._actor_class = ray.remote(num_cpus=1, runtime_env={"env_vars": ONE_THREAD_ENV})(RolloutActor)
        super().__init__(workers, rollout_timeout_s)
        self.address = address

    def _start_worker(self, number: int) -> _Actor:
        return _Actor(number, self._actor_class.remote())

    def _submit(self, worker: _Actor, ticket: int, request: RolloutRequest) -> None:
        worker.ref = worker.handle.run.remote(ticket, request)

    def _wait(self, running: dict[int, _Actor], timeout_s: float) -> list[WorkerEvent]:
        ray = self._ray
        by_ref = {w.ref: t for t, w in running.items()}
        ready, _ = ray.wait(list(by_ref), num_returns=1, timeout=timeout_s)
        if ready:  # take everything already finished, not just the first
            ready, _ = ray.wait(list(by_ref), num_returns=len(by_ref), timeout=0)
        events = []
        for ref in ready:
            ticket = by_ref[ref]
            try:
                _, kind, payload = ray.get(ref)
            except ray.exceptions.RayActorError as exc:
                events.append(WorkerEvent(ticket, "dead", f"the actor died: {str(exc).splitlines()[0]}"))
                continue
            except ray.exceptions.RayError as exc:  # e.g. the request or outcome could not be (un)pickled
                events.append(WorkerEvent(ticket, "error", (f"{type(exc).__name__}: {exc}", "")))
                continue
            events.append(WorkerEvent(ticket, kind, payload))
        return events

    def _kill(self, worker: _Actor) -> None:
        try:
            self._ray.kill(worker.handle, no_restart=True)
        except Exception:  # already gone, or the cluster is: nothing left to end
            pass

    def _name(self, worker: _Actor) -> str:
        return f"ray actor {worker.number}"

    def _close_workers(self) -> None:
        if self._owns_ray:
            self._ray.shutdown()

    def actor_pid(self, number_in_live: int = 0) -> int:
        """The process id of a live actor (for tests that kill one)."""
        return self._ray.get(self._live[number_in_live].handle.pid.remote())
