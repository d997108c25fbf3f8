"""Velocities and accelerations of a demonstration by Savitzky-Golay differentiation.

A cubic is fitted to every window of `window` samples (`scipy.signal.savgol_filter`,
polyorder 3) and differentiated at the window's centre. The first and last window // 2
samples use the fit of the first / last whole window, evaluated where they are
(mode "interp": no padding of the signal), so the edges are as smooth as the interior.
This is the edge handling of the hand-written filter it replaced; the two agree to rounding
on the interior and the edges alike (measured on noisy sines: 1e-14 relative for windows of
5-11 samples, 1e-10 for 201, where scipy's centred fit is the better conditioned one), so DMP
fits are unchanged.
"""
from __future__ import annotations

import numpy as np
import scipy.signal

from .errors import LearningError

POLYORDER = 3
MIN_WINDOW = POLYORDER + 2  # the smallest odd window a cubic fit over-determines
DEFAULT_WINDOW_FRACTION = 0.01  # default window: ~1 % of the samples, at least MIN_WINDOW


def resolve_window(n_samples: int, requested: int | None) -> int:
    """The odd window (samples) to differentiate `n_samples` with: the default for None, 0 for
    plain central differences (requested 0 or 1), else `requested` rounded up to odd and
    capped at the samples there are."""
    if requested is None:
        window = max(MIN_WINDOW, int(round(DEFAULT_WINDOW_FRACTION * n_samples)))
    else:
        window = int(requested)
        if window < 0:
            raise LearningError(f"derivative_window must be >= 0, got {window}")
        if window <= 1:
            return 0
    window += 1 - window % 2
    window = min(window, n_samples if n_samples % 2 else n_samples - 1)
    if window < MIN_WINDOW:
        raise LearningError(f"a Savitzky-Golay window of {window} samples cannot fit a cubic "
                            f"(needs at least {MIN_WINDOW} samples; 0 means central differences)")
    return window


def savgol_first_second(samples: np.ndarray, window: int, dt_s: float) -> tuple[np.ndarray, np.ndarray]:
    """First and second derivatives (per s, per s^2) of `samples` (T, ...) along axis 0."""
    first = scipy.signal.savgol_filter(samples, window, POLYORDER, deriv=1, delta=dt_s, axis=0, mode="interp")
    second = scipy.signal.savgol_filter(samples, window, POLYORDER, deriv=2, delta=dt_s, axis=0, mode="interp")
    return first, second


def savgol_first(samples: np.ndarray, window: int, dt_s: float) -> np.ndarray:
    """First derivative (per s) of `samples` (T, ...) along axis 0."""
    return scipy.signal.savgol_filter(samples, window, POLYORDER, deriv=1, delta=dt_s, axis=0, mode="interp")
