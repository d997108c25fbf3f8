"""Real-time scheduling for the link process: SCHED_FIFO and CPU affinity where permitted.

The link asks for them, records whether it got them (the status block's
rt_granted, cpu_affinity_mask), and runs anyway, with a warning on stderr
at start (outside the cycle), when it did not.
"""
from __future__ import annotations

import os


def cpu_mask(cpus) -> int:
    """The affinity bit mask (bit i: CPU i) of the CPU numbers ``cpus``."""
    return sum(1 << c for c in cpus)


def ask_realtime(priority: int | None, cpus) -> tuple[bool, str]:
    """Apply CPU affinity and SCHED_FIFO where permitted; (granted, warning)."""
    warnings = []
    if cpus:
        try:
            os.sched_setaffinity(0, set(cpus))
        except (OSError, ValueError) as exc:
            warnings.append(f"CPU affinity {sorted(cpus)} refused ({exc})")
    granted = False
    if priority:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
            granted = True
        except (OSError, AttributeError) as exc:
            warnings.append(f"SCHED_FIFO priority {priority} refused ({exc}); running with normal scheduling")
    return granted, "; ".join(warnings)
