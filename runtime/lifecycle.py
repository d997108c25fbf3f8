"""Child processes that end with their parent, and start without thread pools.

The link and emulator processes are multiprocessing children of the
appliance. If the appliance is killed (kill -9 cannot be caught), its
``daemon`` children would run on, holding the FRI port; Linux's
PR_SET_PDEATHSIG has the kernel send them SIGTERM instead.
"""
from __future__ import annotations

import contextlib
import ctypes
import os
import signal
import sys

_PR_SET_PDEATHSIG = 1


def end_with_parent() -> bool:
    """Ask for SIGTERM when the parent dies; False where not supported."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        if libc.prctl(_PR_SET_PDEATHSIG, signal.SIGTERM, 0, 0, 0) != 0:
            return False
    except (OSError, AttributeError):
        return False
    # The parent may have died before the request took effect.
    if os.getppid() == 1:
        os.kill(os.getpid(), signal.SIGTERM)
    return True


_THREAD_POOL_VARIABLES = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")


@contextlib.contextmanager
def single_threaded_children():
    """Processes started inside this block load numpy with one BLAS/OpenMP thread.

    A 1 kHz process needs no math thread pool, and OpenBLAS's workers spin
    after every call on the cores the cycle needs (measured: the link's
    deadline misses fell to the host's own timer baseline without them).
    Settings the user made are kept; the parent's environment is restored.
    """
    saved = {name: os.environ.get(name) for name in _THREAD_POOL_VARIABLES}
    for name, value in saved.items():
        if value is None:
            os.environ[name] = "1"
    try:
        yield
    finally:
        for name, value in saved.items():
            if value is None:
                os.environ.pop(name, None)
