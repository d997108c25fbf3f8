"""Choosing a back end: ``[executor]`` in appliance.toml, overridden by --workers N / --ray ADDRESS.

backend "auto" (the default): a process pool over the free cores when more
than one is free and the batch has more than one rollout, in-process
otherwise. Free cores: the cores this process may run on less the 1-minute
load average (rounded down), at least one.
"""
from __future__ import annotations

from .base import DEFAULT_ROLLOUT_TIMEOUT_S, RolloutExecutor
from .cores import free_cores, usable_cores
from .errors import ExecutorError
from .inprocess import InProcessExecutor

BACKENDS = ("auto", "in-process", "processes", "ray")


def make_executor(settings=None, workers: int | None = None, ray_address: str | None = None,
                  batch_size: int | None = None) -> RolloutExecutor:
    """The executor for ``settings`` (an appliance.config.ExecutorConfig or None for the
    defaults), with the command line's ``workers`` (--workers N) and ``ray_address``
    (--ray ADDRESS) taking precedence. ``batch_size``: the largest batch it will get, if known
    (auto keeps a batch of one in-process and starts no more workers than rollouts)."""
    backend = getattr(settings, "backend", "auto")
    configured = int(getattr(settings, "workers", 0) or 0)
    timeout_s = float(getattr(settings, "rollout_timeout_s", DEFAULT_ROLLOUT_TIMEOUT_S))
    if backend not in BACKENDS:
        raise ExecutorError(f"executor backend must be one of {', '.join(BACKENDS)}, got {backend!r}")
    if workers is not None and workers < 1:
        raise ExecutorError(f"--workers must be at least 1, got {workers}")
    if ray_address is not None or (backend == "ray" and workers is None):
        from .ray_backend import RayExecutor

        address = ray_address if ray_address is not None else getattr(settings, "ray_address", "local")
        return RayExecutor(address or "local", workers=workers or configured or None, rollout_timeout_s=timeout_s)
    count = workers or configured
    if workers is None and backend == "in-process":
        return InProcessExecutor()
    if workers is None and backend == "auto":
        count = configured or free_cores()
    if workers is None and backend == "processes":
        count = configured or usable_cores()
    if batch_size is not None and workers is None:
        count = min(count, max(1, int(batch_size)))
    if count <= 1:
        return InProcessExecutor()
    from .processes import ProcessExecutor

    return ProcessExecutor(count, rollout_timeout_s=timeout_s)
