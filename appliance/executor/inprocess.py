"""The in-process back end: every rollout in the calling process, one after the other.

Today's behaviour and the reference the other back ends must match bit for bit.
No timeout and no rerun (a rollout that hangs or crashes here takes the caller
with it); the task is built once per spec and kept, as in a worker.
"""
from __future__ import annotations

import time
import traceback
from typing import Iterator, Sequence

from .base import BatchProgress, ProgressCallback, RolloutExecutor, _checked
from .errors import ExecutorError, RolloutFailed
from .spec import RolloutRequest, RolloutResult, TaskCache, run_request


class InProcessExecutor(RolloutExecutor):
    backend = "in-process"

    def __init__(self) -> None:
        super().__init__()
        self._cache = TaskCache()

    @property
    def workers(self) -> int:
        return 1

    def results(self, requests: Sequence[RolloutRequest],
                progress: ProgressCallback | None = None) -> Iterator[RolloutResult]:
        batch = _checked(requests)
        state = BatchProgress(0, len(batch), 0.0)
        began = time.monotonic()
        for request in batch:
            try:
                outcome, seconds, cpu_seconds = run_request(self._cache, request)
            except ExecutorError:
                raise
            except Exception as exc:
                raise RolloutFailed(f"rollout {request.index} failed: {type(exc).__name__}: {exc}",
                                    request.index, traceback.format_exc()) from exc
            state.done += 1
            state.elapsed_s = time.monotonic() - began
            if progress is not None:
                progress(state)
            yield RolloutResult(request.index, outcome, "in-process", seconds, cpu_seconds=cpu_seconds)
