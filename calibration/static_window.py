"""Is a window of cycle samples static, and at which orientation?

A tool-load pose is only usable while the arm holds still: a window of cycle samples
(``drivers.types.CYCLE_SAMPLE_DTYPE`` with F/T data) counts as static when no sample's
measured pose strays from the window's mean by more than the limits. The window's
orientation is the chordal mean of its rotations (scipy ``Rotation.mean``: the rotation
nearest to the arithmetic mean of the matrices).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from drivers.fri.codec import frames_to_rotations_positions


@dataclass(frozen=True)
class StaticWindow:
    """Consecutive cycle samples carrying F/T data, and how still the arm was.

    ``samples``: the CYCLE_SAMPLE_DTYPE records (all with ft_valid);
    ``R_base_sensor``: mean measured sensor orientation of the window;
    ``motion_deg`` / ``motion_m``: largest deviation of a sample's measured
    orientation / position from the window mean.
    """

    samples: np.ndarray
    R_base_sensor: NDArray[np.float64]
    motion_deg: float
    motion_m: float

    @property
    def wrenches(self) -> np.ndarray:
        """(n, 6) sensor-frame wrenches, N and N*m."""
        return self.samples["ft_wrench"]

    def rotations_base_sensor(self, R_msr_sensor: np.ndarray) -> np.ndarray:
        """(n, 3, 3) per-sample measured sensor orientations."""
        return frames_to_rotations_positions(self.samples["msr_cart_pos"])[0] @ R_msr_sensor

    def is_still(self, max_motion_deg: float, max_motion_m: float) -> bool:
        return self.motion_deg <= max_motion_deg and self.motion_m <= max_motion_m


def measure_window(samples: np.ndarray, R_msr_sensor: np.ndarray) -> StaticWindow:
    """The mean sensor orientation of ``samples`` and how far their measured poses wander
    (``R_msr_sensor``: the sensor in the frame msr_cart_pos reports)."""
    R_msr, positions = frames_to_rotations_positions(samples["msr_cart_pos"])
    rotations = Rotation.from_matrix(R_msr @ R_msr_sensor)
    mean = rotations.mean()
    motion_deg = float(np.degrees((mean.inv() * rotations).magnitude().max()))
    motion_m = float(np.linalg.norm(positions - positions.mean(axis=0), axis=1).max())
    return StaticWindow(samples=samples, R_base_sensor=mean.as_matrix(), motion_deg=motion_deg, motion_m=motion_m)
