"""Small input checks shared by the learning modules (raise LearningError with a clear message)."""
from __future__ import annotations

import numpy as np

from .errors import LearningError


def as_finite_array(value, name: str, ndim: int | None = None) -> np.ndarray:
    """Return `value` as a float array, checking it is finite and (optionally) of `ndim` dimensions."""
    array = np.asarray(value, dtype=float)
    if ndim is not None and array.ndim != ndim:
        raise LearningError(f"{name} must be {ndim}-dimensional, got shape {array.shape}")
    if not np.all(np.isfinite(array)):
        raise LearningError(f"{name} contains NaN or infinite values")
    return array
