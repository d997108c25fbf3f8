"""Run small-matrix loops on one BLAS thread.

Optimisers that call LAPACK on (40, 40) matrices hundreds of times are 10-30x slower with
OpenBLAS' thread pool on a loaded 2-core machine than on one thread (measured: EB fit 10 s
against 0.35 s). OpenBLAS >= 0.3.27 has a per-calling-thread setting,
openblas_set_num_threads_local, which this context manager applies to every OpenBLAS copy
loaded in the process (numpy and scipy ship their own) and restores afterwards. Where the
symbol is missing it does nothing.
"""
from __future__ import annotations

import ctypes
from contextlib import contextmanager
from functools import lru_cache
from typing import Iterator


@lru_cache(maxsize=1)
def _local_thread_setters() -> tuple:
    setters = []
    try:
        with open("/proc/self/maps", encoding="ascii", errors="replace") as maps:
            paths = {line.split()[-1] for line in maps if "openblas" in line and "/" in line}
    except OSError:
        return ()
    for path in sorted(paths):
        try:
            setter = ctypes.CDLL(path).openblas_set_num_threads_local
        except (OSError, AttributeError):
            continue
        setter.argtypes = [ctypes.c_int]
        setter.restype = ctypes.c_int
        setters.append(setter)
    return tuple(setters)


@contextmanager
def single_blas_thread() -> Iterator[None]:
    """Within the block, BLAS/LAPACK calls from this thread use one thread."""
    import numpy  # noqa: F401  (make sure numpy's OpenBLAS is loaded before scanning)
    import scipy.linalg  # noqa: F401
    setters = _local_thread_setters()
    previous = [setter(1) for setter in setters]
    try:
        yield
    finally:
        for setter, value in zip(setters, previous):
            setter(value)
