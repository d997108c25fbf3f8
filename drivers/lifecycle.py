"""Child processes that end with their parent.

The link and emulator processes are multiprocessing children of the
appliance. If the appliance is killed (kill -9 cannot be caught), its
``daemon`` children would run on, holding the FRI port; Linux's
PR_SET_PDEATHSIG has the kernel send them SIGTERM instead.
"""
from __future__ import annotations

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
