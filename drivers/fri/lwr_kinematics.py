"""Forward kinematics of the KUKA LWR 4+ for the link's joint-trajectory check.

Standard Denavit-Hartenberg parameters (HARDWARE.md section 3: every a = 0,
T_i = Rz(q_i) Tz(d_i) Rx(alpha_i)), vectorised over a trajectory. The
emulator's model is built from the same table (sim/kinematics.py, which the
drivers may not import); tests/fri/test_joint_safety.py checks that both agree.
Metres and radians.
"""
from __future__ import annotations

import numpy as np

DH_D_M = np.array([0.3105, 0.0, 0.400, 0.0, 0.390, 0.0, 0.078])
DH_ALPHA_RAD = np.array([np.pi / 2, -np.pi / 2, -np.pi / 2, np.pi / 2, np.pi / 2, -np.pi / 2, 0.0])


def flange_poses(q_rad: np.ndarray) -> np.ndarray:
    """The flange frames (T, 4, 4) in the base frame for joint angles q (T, 7) rad."""
    q = np.atleast_2d(np.asarray(q_rad, dtype=float))
    n = len(q)
    poses = np.tile(np.eye(4), (n, 1, 1))
    step = np.zeros((n, 4, 4))
    step[:, 3, 3] = 1.0
    for j in range(7):
        cq, sq = np.cos(q[:, j]), np.sin(q[:, j])
        ca, sa = np.cos(DH_ALPHA_RAD[j]), np.sin(DH_ALPHA_RAD[j])
        step[:, 0, 0], step[:, 0, 1], step[:, 0, 2] = cq, -sq * ca, sq * sa
        step[:, 1, 0], step[:, 1, 1], step[:, 1, 2] = sq, cq * ca, -cq * sa
        step[:, 2, 1], step[:, 2, 2], step[:, 2, 3] = sa, ca, DH_D_M[j]
        poses = poses @ step
    return poses


def flange_to_tcp(msr_jnt_pos, msr_cart_pos) -> np.ndarray:
    """The TCP in the flange frame (4x4): the KRC's reported TCP pose (12 floats, FRI [R|p])
    against the kinematics at the reported joints."""
    tcp = np.eye(4)
    tcp[:3, :] = np.asarray(msr_cart_pos, dtype=float).reshape(3, 4)
    return np.linalg.inv(flange_poses(msr_jnt_pos)[0]) @ tcp
