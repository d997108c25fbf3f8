"""Synthetic wrist data for the calibration tests: a known tool on a noisy Mini45."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from calibration.frames import make_transform
from calibration.tool_load import GRAVITY_BASE_MPS2


class SyntheticWrist:
    MASS_KG = 1.5
    COM_SENSOR_M = np.array([0.01, -0.02, 0.08])
    FORCE_BIAS_N = np.array([3.1, -2.4, 12.0])
    TORQUE_BIAS_NM = np.array([0.12, -0.05, 0.02])
    # Mini45 one-sample noise (HARDWARE.md section 3): N in Fx/Fy/Fz, N*m in torques.
    MINI45_NOISE_STD = np.array([0.02, 0.02, 0.05, 0.0005, 0.0005, 0.0005])
    T_FLANGE_SENSOR = make_transform(Rotation.from_euler("z", 30, degrees=True).as_matrix(), [0.0, 0.0, 0.0259])
    T_SENSOR_TOOL = make_transform(Rotation.from_euler("xz", [180, 90], degrees=True).as_matrix(), [0.02, 0.0, 0.15])

    def true_wrench(self, R_base_sensor: np.ndarray) -> np.ndarray:
        """Noise-free sensor reading (sensor frame) of the tool at rest."""
        weight = self.MASS_KG * (R_base_sensor.T @ np.asarray(GRAVITY_BASE_MPS2))
        return np.concatenate((self.FORCE_BIAS_N + weight, self.TORQUE_BIAS_NM + np.cross(self.COM_SENSOR_M, weight)))

    def noisy_samples(self, R_base_sensor: np.ndarray, count: int, rng: np.random.Generator) -> np.ndarray:
        """``count`` samples (count, 6) of the tool at rest with Mini45 noise."""
        return self.true_wrench(R_base_sensor) + rng.normal(0.0, self.MINI45_NOISE_STD, size=(count, 6))

    @staticmethod
    def random_rotations(count: int, rng: np.random.Generator) -> np.ndarray:
        return Rotation.random(count, random_state=rng).as_matrix()


@pytest.fixture
def wrist() -> SyntheticWrist:
    return SyntheticWrist()
