"""Vectorised conversions from cycle records to message fields (metres, newtons).

Everything here works on whole batches (leading axis N) so the recorder
converts a drain of the ring in a few numpy calls.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

FRI_TCP_FT_ORDER = np.array([0, 1, 2, 5, 4, 3])  # [Fx Fy Fz Tz Ty Tx] <-> [fx fy fz tx ty tz]
STANDARD_GRAVITY_M_S2 = 9.80665


def fri_frames_to_rotation_translation(frames: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """FRI 3x4 row-major frames (N, 12) to rotations (N, 3, 3) and translations (N, 3) in metres."""
    m = np.asarray(frames, dtype=np.float64).reshape(-1, 3, 4)
    return m[:, :, :3], m[:, :, 3]


def rotation_to_quaternion_xyzw(rotations: np.ndarray) -> np.ndarray:
    """Rotation matrices (N, 3, 3) to unit quaternions (N, 4) in ROS order x, y, z, w, with w >= 0.

    Shepperd's method: per row the largest of (trace, R00, R11, R22) picks the
    numerically safe formula, so no branch divides by a small number. All four
    formulas are evaluated for every row (cheaper than masking small batches).
    """
    R = np.asarray(rotations, dtype=np.float64)
    r00, r11, r22 = R[:, 0, 0], R[:, 1, 1], R[:, 2, 2]
    d21, d02, d10 = R[:, 2, 1] - R[:, 1, 2], R[:, 0, 2] - R[:, 2, 0], R[:, 1, 0] - R[:, 0, 1]
    s01, s02, s12 = R[:, 0, 1] + R[:, 1, 0], R[:, 0, 2] + R[:, 2, 0], R[:, 1, 2] + R[:, 2, 1]
    diag = np.stack((r00 + r11 + r22, r00 - r11 - r22, -r00 + r11 - r22, -r00 - r11 + r22))  # (4, N)
    pick = np.argmax(diag, axis=0)
    s = 2.0 * np.sqrt(np.maximum(1.0 + diag[pick, np.arange(len(pick))], 1e-300))
    # Candidate numerators (x, y, z, w) for each of the four cases; the picked case divides by s.
    num = np.stack(
        (
            np.stack((d21, d02, d10, 0.25 * s * s)),
            np.stack((0.25 * s * s, s01, s02, d21)),
            np.stack((s01, 0.25 * s * s, s12, d02)),
            np.stack((s02, s12, 0.25 * s * s, d10)),
        )
    )  # (case, component, N)
    q = num[pick, :, np.arange(len(pick))] / s[:, None]
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    q[q[:, 3] < 0] *= -1.0
    return q


def quaternion_xyzw_to_rotation(q: np.ndarray) -> np.ndarray:
    """Unit quaternions (N, 4) x, y, z, w to rotation matrices (N, 3, 3)."""
    q = np.asarray(q, dtype=np.float64)
    x, y, z, w = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
    return np.stack(
        (
            np.stack((1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)), axis=1),
            np.stack((2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)), axis=1),
            np.stack((2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)), axis=1),
        ),
        axis=1,
    )


def wrench_from_fri_order(tcp_ft: np.ndarray) -> np.ndarray:
    """KRC task-frame wrenches (N, 6) [Fx Fy Fz Tz Ty Tx] to [fx fy fz tx ty tz]."""
    return np.asarray(tcp_ft, dtype=np.float64)[:, FRI_TCP_FT_ORDER]


class WrenchCompensator(Protocol):
    """Turns tared sensor-frame F/T wrenches into load-compensated ones.

    ``compensate(wrench_sensor (N, 6), R_base_flange (N, 3, 3))`` returns
    ``(compensated_in_sensor (N, 6), compensated_in_base (N, 6))``; the base-frame
    wrench has base axes with the torque still about the sensor origin.
    """

    def compensate(self, wrench_sensor: np.ndarray, R_base_flange: np.ndarray) -> tuple[np.ndarray, np.ndarray]: ...

    def describe(self) -> dict: ...


@dataclass
class ToolLoadCompensator:
    """Removes the static weight of the tool below the sensor (mass kg, centre of mass m in sensor frame).

    The link's ``ft_wrench`` carries the sensor's bias (removed with
    ``bias``, the host tare) and the tool's weight, which turns with the
    wrist; this subtracts both. ``calibration/`` identifies the parameters; a
    zero mass only re-expresses the wrench in base axes. ``R_flange_sensor``
    is the sensor's rotation in the frame of the measured pose given to
    ``compensate`` (the TCP frame of msr_cart_pos).
    """

    mass_kg: float = 0.0
    com_sensor_m: np.ndarray = field(default_factory=lambda: np.zeros(3))
    R_flange_sensor: np.ndarray = field(default_factory=lambda: np.eye(3))
    gravity_base_m_s2: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, -STANDARD_GRAVITY_M_S2]))
    calibration_file: str = ""
    bias: np.ndarray = field(default_factory=lambda: np.zeros(6))  # sensor frame, N / Nm

    def compensate(self, wrench_sensor: np.ndarray, R_base_flange: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        w = np.asarray(wrench_sensor, dtype=np.float64) - np.asarray(self.bias, dtype=np.float64)
        R_base_sensor = np.asarray(R_base_flange) @ np.asarray(self.R_flange_sensor)
        # Tool weight in sensor axes: R_sensor_base @ (m g), i.e. R_base_sensor^T applied per row.
        weight_base = self.mass_kg * np.asarray(self.gravity_base_m_s2, dtype=np.float64)
        weight_sensor = np.einsum("nji,j->ni", R_base_sensor, weight_base)
        gravity_torque = np.cross(np.asarray(self.com_sensor_m, dtype=np.float64), weight_sensor)
        comp_sensor = w - np.concatenate((weight_sensor, gravity_torque), axis=1)
        comp_base = np.concatenate(
            (
                np.einsum("nij,nj->ni", R_base_sensor, comp_sensor[:, :3]),
                np.einsum("nij,nj->ni", R_base_sensor, comp_sensor[:, 3:]),
            ),
            axis=1,
        )
        return comp_sensor, comp_base

    def describe(self) -> dict:
        return {
            "kind": "tool_load",
            "mass_kg": float(self.mass_kg),
            "com_sensor_m": np.asarray(self.com_sensor_m, dtype=float).tolist(),
            "R_flange_sensor": np.asarray(self.R_flange_sensor, dtype=float).tolist(),
            "gravity_base_m_s2": np.asarray(self.gravity_base_m_s2, dtype=float).tolist(),
            "calibration_file": self.calibration_file,
            "bias": np.asarray(self.bias, dtype=float).tolist(),
        }
