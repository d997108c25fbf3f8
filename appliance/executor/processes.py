"""The local process-pool back end: one spawned worker process per core.

Why not concurrent.futures.ProcessPoolExecutor: it cannot end one hung task,
and a worker that dies breaks the whole pool without saying whose rollout it
ran. Here each worker is a ``multiprocessing`` spawn process with its own pipe,
so the parent knows which rollout each one has, kills just the one that hangs
and reruns just the rollout that was lost.

Each worker starts with one BLAS/OpenMP thread (runtime.lifecycle: two
workers on two cores must not each spin a thread pool), ignores SIGINT (a
terminal's Ctrl-C reaches the whole process group; the parent ends its
workers in order), ends when the parent dies (PR_SET_PDEATHSIG), and keeps
every task it built (its MuJoCo model loaded) between rollouts.
"""
from __future__ import annotations

import multiprocessing
import multiprocessing.connection
import pickle
import signal
import traceback
from dataclasses import dataclass, field
from typing import Any

from runtime.lifecycle import end_with_parent, single_threaded_children

from .base import DEFAULT_ROLLOUT_TIMEOUT_S, WorkerEvent, WorkerExecutor
from .cores import usable_cores
from .spec import RolloutRequest, TaskCache, run_request

KILL_WAIT_S = 2.0
#: A fresh worker imports numpy, scipy, MuJoCo and the task's module and builds the task
#: before its first rollout: seconds on a loaded machine, not counted in the rollout timeout.
STARTUP_ALLOWANCE_S = 120.0


def _worker_main(conn, number: int) -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    end_with_parent()
    cache = TaskCache()
    while True:
        try:
            message = conn.recv()
        except (EOFError, OSError):
            return
        if message is None:
            return
        ticket, request = message
        try:
            cache.get(request.task)  # import and build (load the model) before the clock starts
            conn.send((ticket, "started", None))
            reply = (ticket, "ok", run_request(cache, request))
        except Exception as exc:  # the task's own error goes back to the parent
            reply = (ticket, "error", (f"{type(exc).__name__}: {exc}", traceback.format_exc()))
        try:
            conn.send(reply)
        except (pickle.PicklingError, TypeError, AttributeError) as exc:
            conn.send((ticket, "error", (f"the rollout's outcome cannot be sent back: {exc}", "")))


@dataclass(eq=False)
class _Process:
    number: int
    process: Any
    conn: Any
    failed: str | None = field(default=None)


def _how_it_ended(worker: _Process) -> str:
    worker.process.join(KILL_WAIT_S)
    code = worker.process.exitcode
    if code is None:
        return "its pipe closed"
    if code < 0:
        try:
            return f"killed by {signal.Signals(-code).name}"
        except ValueError:
            return f"killed by signal {-code}"
    return f"exit status {code}"


class ProcessExecutor(WorkerExecutor):
    """``workers`` spawned processes (default: every core this process may use)."""

    backend = "processes"

    def __init__(self, workers: int | None = None, rollout_timeout_s: float = DEFAULT_ROLLOUT_TIMEOUT_S) -> None:
        super().__init__(usable_cores() if workers is None else workers, rollout_timeout_s)
        self._context = multiprocessing.get_context("spawn")

    def _first_deadline_s(self) -> float:
        return STARTUP_ALLOWANCE_S + self.rollout_timeout_s

    def _start_worker(self, number: int) -> _Process:
        parent_end, child_end = self._context.Pipe(duplex=True)
        with single_threaded_children():
            process = self._context.Process(target=_worker_main, args=(child_end, number),
                                            name=f"rollout-worker-{number}", daemon=True)
            process.start()
        child_end.close()
        return _Process(number, process, parent_end)

    def _submit(self, worker: _Process, ticket: int, request: RolloutRequest) -> None:
        try:
            worker.conn.send((ticket, request))
        except (BrokenPipeError, EOFError, OSError) as exc:
            worker.failed = f"could not take the rollout ({exc})"

    def _wait(self, running: dict[int, _Process], timeout_s: float) -> list[WorkerEvent]:
        events = [WorkerEvent(t, "dead", w.failed) for t, w in running.items() if w.failed]
        if events:
            return events
        by_conn = {w.conn: t for t, w in running.items()}
        by_sentinel = {w.process.sentinel: t for t, w in running.items()}
        ready = multiprocessing.connection.wait([*by_conn, *by_sentinel], timeout_s)
        answered: set[int] = set()
        for item in ready:
            ticket = by_conn.get(item)
            if ticket is not None and ticket not in answered:
                event = self._receive(ticket, running[ticket])
                if event.kind == "started" and item.poll():  # the result may follow at once
                    events.append(event)
                    event = self._receive(ticket, running[ticket])
                if event.kind != "started":
                    answered.add(ticket)
                events.append(event)
        for item in ready:
            ticket = by_sentinel.get(item)
            if ticket is not None and ticket not in answered:
                answered.add(ticket)
                worker = running[ticket]
                # It ended; a result it sent just before may still be in the pipe.
                event = self._receive(ticket, worker) if worker.conn.poll() else None
                if event is not None and event.kind == "started":
                    events.append(event)
                    event = self._receive(ticket, worker) if worker.conn.poll() else None
                events.append(event or WorkerEvent(ticket, "dead", _how_it_ended(worker)))
        return events

    @staticmethod
    def _receive(ticket: int, worker: _Process) -> WorkerEvent:
        try:
            sent_ticket, kind, payload = worker.conn.recv()
        except (EOFError, OSError):
            return WorkerEvent(ticket, "dead", _how_it_ended(worker))
        if sent_ticket != ticket:  # cannot happen: abandoned workers are replaced
            return WorkerEvent(ticket, "dead", f"answered ticket {sent_ticket} instead of {ticket}")
        return WorkerEvent(ticket, kind, payload)

    def _kill(self, worker: _Process) -> None:
        try:
            worker.conn.close()
        except OSError:
            pass
        if worker.process.is_alive():
            worker.process.terminate()
            worker.process.join(KILL_WAIT_S)
            if worker.process.is_alive():
                worker.process.kill()
                worker.process.join(KILL_WAIT_S)

    def _name(self, worker: _Process) -> str:
        return f"process {worker.number} (pid {worker.process.pid})"

    def worker_pids(self) -> list[int]:
        """The live workers' process ids (what a monitor or a test needs to find them)."""
        return [w.process.pid for w in self._live]
