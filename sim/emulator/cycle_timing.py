"""What the emulator's cycle loop measures itself with, and the timer it asks Linux for."""
from __future__ import annotations

import sys

import numpy as np

TIMING_SAMPLES = 1 << 16


class TimingRing:
    """Preallocated ring of the last samples of one duration (seconds)."""

    def __init__(self) -> None:
        self.values = np.zeros(TIMING_SAMPLES)
        self.count = 0

    def add(self, value_s: float) -> None:
        self.values[self.count % TIMING_SAMPLES] = value_s
        self.count += 1

    def summary_us(self) -> dict:
        n = min(self.count, TIMING_SAMPLES)
        if n == 0:
            return {"samples": 0}
        us = self.values[:n] * 1e6
        p50, p99, p999 = np.percentile(us, [50, 99, 99.9])
        return {"samples": self.count, "p50_us": float(p50), "p99_us": float(p99), "p999_us": float(p999), "max_us": float(us.max())}


def tighten_timer_slack() -> bool:
    """Ask Linux for 1 us timer slack (default 50 us) so select() wakes on time."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        import ctypes

        pr_set_timerslack = 29
        return ctypes.CDLL(None).prctl(pr_set_timerslack, 1000, 0, 0, 0) == 0
    except (OSError, AttributeError):
        return False
