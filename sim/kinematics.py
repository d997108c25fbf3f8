"""Closed-form kinematics of the KUKA LWR 4+.

Standard Denavit-Hartenberg parameters (HARDWARE.md section 3): every a = 0,
T_i = Rz(q_i) Tz(d_i) Rx(alpha_i). Lengths in metres, angles in radians.
The MJCF model sim/models/lwr4plus.xml is built from the same table; the
tests check that both agree.

FRI orderings (converted by drivers.fri.codec: frame_to_matrix, FRI_TO_XYZ): Cartesian
frames are 3x4 [R|p] row-major (12 values); task wrenches are [Fx, Fy, Fz, Tz, Ty, Tx];
Cartesian stiffness is [x, y, z, A(Rz), B(Ry), C(Rx)]; Jacobian rows are [X, Y, Z, RZ, RY, RX].
"""
from __future__ import annotations

import numpy as np

DH_D_M = np.array([0.3105, 0.0, 0.400, 0.0, 0.390, 0.0, 0.078])
DH_ALPHA_RAD = np.array([np.pi / 2, -np.pi / 2, -np.pi / 2, np.pi / 2, np.pi / 2, -np.pi / 2, 0.0])
JOINT_COUNT = 7

#: Joint ranges (HARDWARE.md section 3 table), radians.
JOINT_LIMITS_RAD = np.deg2rad(np.array([170.0, 120.0, 170.0, 120.0, 170.0, 120.0, 170.0]))
#: Maximum joint torques (same table), newton-metres.
JOINT_MAX_TORQUE_NM = np.array([176.0, 176.0, 100.0, 100.0, 100.0, 38.0, 38.0])


class KinematicsError(ValueError):
    """Joint angles or a frame of the wrong shape."""


def dh_transform(q_rad: float, d_m: float, alpha_rad: float) -> np.ndarray:
    """Homogeneous 4x4 Rz(q) Tz(d) Rx(alpha) (standard DH with a = 0)."""
    cq, sq = np.cos(q_rad), np.sin(q_rad)
    ca, sa = np.cos(alpha_rad), np.sin(alpha_rad)
    return np.array(
        [
            [cq, -sq * ca, sq * sa, 0.0],
            [sq, cq * ca, -cq * sa, 0.0],
            [0.0, sa, ca, d_m],
            [0.0, 0.0, 0.0, 1.0],
        ]
    )


def dh_flange_pose(q_rad) -> np.ndarray:
    """Flange frame in the base frame (4x4) for joint angles q (7, rad)."""
    q = np.asarray(q_rad, dtype=float)
    if q.shape != (JOINT_COUNT,):
        raise KinematicsError(f"q_rad must have shape (7,), got {q.shape}")
    pose = np.eye(4)
    for qi, di, ai in zip(q, DH_D_M, DH_ALPHA_RAD):
        pose = pose @ dh_transform(qi, di, ai)
    return pose
