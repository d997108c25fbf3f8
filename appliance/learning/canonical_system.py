"""The canonical system every DMP of a skill shares (LEARNING.md 1).

    tau dz/dt = -alpha_z z,   z(0) = 1,   tau = movement duration (s),

so the phase is known in closed form, z(t) = exp(-alpha_z t / tau), and decays from 1 to
`final_phase` at t = tau.
"""
from __future__ import annotations

import numpy as np

from .errors import LearningError

DEFAULT_FINAL_PHASE = 0.01


def canonical_alpha(final_phase: float = DEFAULT_FINAL_PHASE) -> float:
    """alpha_z such that the phase has decayed to `final_phase` at t = tau (0.01 -> ln 100)."""
    if not 0.0 < final_phase < 1.0:
        raise LearningError(f"final_phase must be in (0, 1), got {final_phase}")
    return float(np.log(1.0 / final_phase))


def phase(times_s: np.ndarray, duration_s: float, alpha_z: float) -> np.ndarray:
    """Closed-form canonical system z(t) = exp(-alpha_z t / tau) at `times_s` (s)."""
    return np.exp(-alpha_z * np.asarray(times_s, dtype=float) / duration_s)
