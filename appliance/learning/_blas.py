"""Run small-matrix loops on one BLAS thread.

Optimisers that call LAPACK on (40, 40) matrices hundreds of times are 10-30x slower with
OpenBLAS' thread pool on a loaded 2-core machine than on one thread (measured: EB fit 10 s
against 0.35 s). OpenBLAS >= 0.3.27 has a per-calling-thread setting,
openblas_set_num_threads_local, which this context manager applies to every OpenBLAS copy
loaded in the process (numpy and scipy ship their own) and restores afterwards.

threadpoolctl finds the loaded copies. Its own limit (`threadpool_limits`) is not used: for
OpenBLAS built with pthreads it sets the process-wide pool, only from the first thread that
asks, and silently does nothing in any other thread, while the service fits in whichever
thread runs the session and other threads keep using BLAS. Where a copy lacks the
thread-local symbol, nothing is changed for it.
"""
from __future__ import annotations

import ctypes
import itertools
from contextlib import contextmanager
from functools import lru_cache
from typing import Iterator

from threadpoolctl import ThreadpoolController

# The symbol's spellings in the builds threadpoolctl knows (scipy-openblas prefixes, ILP64 suffixes).
_PREFIXES = ("", "scipy_")
_SUFFIXES = ("", "64_", "_64")


@lru_cache(maxsize=1)
def _local_thread_setters() -> tuple:
    setters = []
    for library in ThreadpoolController().select(internal_api="openblas").lib_controllers:
        for prefix, suffix in itertools.product(_PREFIXES, _SUFFIXES):
            setter = getattr(library.dynlib, f"{prefix}openblas_set_num_threads_local{suffix}", None)
            if setter is not None:
                setter.argtypes = [ctypes.c_int]
                setter.restype = ctypes.c_int
                setters.append(setter)
                break
    return tuple(setters)


@contextmanager
def single_blas_thread() -> Iterator[None]:
    """Within the block, BLAS/LAPACK calls from this thread use one thread."""
    import numpy  # noqa: F401  (make sure numpy's and scipy's OpenBLAS are loaded before looking)
    import scipy.linalg  # noqa: F401
    setters = _local_thread_setters()
    previous = [setter(1) for setter in setters]
    try:
        yield
    finally:
        for setter, value in zip(setters, previous):
            setter(value)
