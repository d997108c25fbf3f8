"""Tare: average a window of static wrench samples into a bias (N, N*m)."""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import ArrayLike, NDArray

from calibration.errors import CalibrationError
from calibration.tool_load import ToolLoad


@dataclass(frozen=True)
class WindowAverage:
    """Mean and sample standard deviation (ddof=1) of a window of wrenches.

    ``mean`` and ``std`` are ``[fx fy fz tx ty tz]`` in N and N*m; ``count`` is
    the number of samples. ``std_of_mean`` (= std / sqrt(count)) is the
    uncertainty of ``mean`` for uncorrelated noise.
    """

    mean: NDArray[np.float64]
    std: NDArray[np.float64]
    count: int

    @property
    def std_of_mean(self) -> NDArray[np.float64]:
        return self.std / np.sqrt(self.count)


def average_window(samples: ArrayLike, min_samples: int = 2) -> WindowAverage:
    """Average an (N, 6) window of wrench samples; refuse windows too short or not finite."""
    w = np.asarray(samples, dtype=float)
    if w.ndim != 2 or w.shape[1] != 6:
        raise CalibrationError(f"a window of wrenches must have shape (N, 6), got {w.shape}")
    if w.shape[0] < max(min_samples, 2):
        raise CalibrationError(
            f"a window needs at least {max(min_samples, 2)} samples to average, got {w.shape[0]}"
        )
    if not np.all(np.isfinite(w)):
        raise CalibrationError("the window contains NaN or infinite wrench samples")
    return WindowAverage(mean=w.mean(axis=0), std=w.std(axis=0, ddof=1), count=w.shape[0])


def retare_tool_load(load: ToolLoad, window_mean: ArrayLike, R_base_sensor: ArrayLike) -> ToolLoad:
    """Keep the identified mass and centre of mass, take new biases from a static window.

    Offsets drift with temperature: tare right before each session with the
    tool free at a known orientation. ``window_mean`` is the mean wrench
    (N, N*m, sensor frame) of that window, ``R_base_sensor`` its orientation.
    """
    w = np.asarray(window_mean, dtype=float)
    if w.shape != (6,) or not np.all(np.isfinite(w)):
        raise CalibrationError(f"the window mean must be 6 finite values [fx .. tz], got shape {w.shape}")
    bias = w - load.weight_wrench(R_base_sensor)
    return replace(load, force_bias_n=bias[:3], torque_bias_nm=bias[3:])
