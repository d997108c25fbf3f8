"""Frame conventions and rigid transforms for the wrist (metres, newtons).

Frames, from the robot outwards:

- ``base``: the KRC's robot base frame (z up, normal to the table);
- ``flange``: the frame whose pose the KRC reports in ``msrCartPos``. The
  KRC reports its active tool frame ($TOOL); configure $TOOL as the flange
  (or put the KRC tool offset into ``flange_to_sensor``);
- ``sensor``: the F/T sensor's sensing frame (origin about 6.9 mm above the
  Mini45 mounting face); the driver's wrenches are expressed here;
- ``tool``: the working point of the tool (e.g. the plane's sole).

Notation: ``T_a_b`` is a 4x4 homogeneous matrix holding the pose of frame
``b`` in frame ``a``: ``p_a = T_a_b @ p_b``; ``R_a_b`` is its rotation.
Positions are in metres.

A wrench is a 6-vector ``[fx, fy, fz, tx, ty, tz]`` (N, N*m): a force and
the torque about the origin of the frame it is expressed in. Note the KRC's
``estExtTcpFT`` / ``addTcpFT`` order ``[Fx, Fy, Fz, Tz, Ty, Tx]`` and its
12-float frames: the FRI conventions live in :mod:`drivers.fri.codec`
(``wrench_from_tcp_ft``, ``frame_to_matrix``).

Quaternions are scalar-last ``[x, y, z, w]`` (scipy's and ROS' order).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from calibration.errors import FrameError

_ROTATION_TOLERANCE = 1e-4  # FRI frames are float32: about 1e-7 off orthonormal


def _as_rotation(rotation: ArrayLike, name: str) -> NDArray[np.float64]:
    R = np.asarray(rotation, dtype=float)
    if R.shape != (3, 3):
        raise FrameError(f"{name} must be a 3x3 rotation matrix, got shape {R.shape}")
    if not np.all(np.isfinite(R)):
        raise FrameError(f"{name} contains NaN or infinite values")
    if not np.allclose(R.T @ R, np.eye(3), atol=_ROTATION_TOLERANCE):
        raise FrameError(f"{name} is not orthonormal (R^T R != I)")
    if np.linalg.det(R) < 0.0:
        raise FrameError(f"{name} is a reflection (det < 0), not a rotation")
    return R


def skew(vector: ArrayLike) -> NDArray[np.float64]:
    """Cross-product matrix [v]x of a 3-vector: ``skew(v) @ w == v x w``."""
    x, y, z = np.asarray(vector, dtype=float).tolist()
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


def as_transform(transform: ArrayLike, name: str = "transform") -> NDArray[np.float64]:
    """Check a 4x4 rigid transform (rotation block, last row [0 0 0 1])."""
    T = np.asarray(transform, dtype=float)
    if T.shape != (4, 4):
        raise FrameError(f"{name} must be a 4x4 homogeneous matrix, got shape {T.shape}")
    _as_rotation(T[:3, :3], f"rotation of {name}")
    if not np.all(np.isfinite(T[:3, 3])):
        raise FrameError(f"translation of {name} contains NaN or infinite values")
    if not np.allclose(T[3], [0.0, 0.0, 0.0, 1.0]):
        raise FrameError(f"last row of {name} must be [0, 0, 0, 1], got {T[3].tolist()}")
    return T


def make_transform(rotation: ArrayLike, translation_m: ArrayLike) -> NDArray[np.float64]:
    """4x4 transform from a 3x3 rotation and a translation in metres."""
    R = _as_rotation(rotation, "rotation")
    p = np.asarray(translation_m, dtype=float)
    if p.shape != (3,):
        raise FrameError(f"translation must have 3 elements, got shape {p.shape}")
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = p
    return T


def invert_transform(transform: ArrayLike) -> NDArray[np.float64]:
    """Inverse of a rigid transform: ``T_b_a`` from ``T_a_b``."""
    T = as_transform(transform)
    R = T[:3, :3]
    inverse = np.eye(4)
    inverse[:3, :3] = R.T
    inverse[:3, 3] = -R.T @ T[:3, 3]
    return inverse


def _as_wrench(wrench: ArrayLike) -> NDArray[np.float64]:
    w = np.asarray(wrench, dtype=float)
    if w.shape != (6,):
        raise FrameError(f"a wrench has 6 elements [fx fy fz tx ty tz], got shape {w.shape}")
    return w


def rotate_wrench(wrench: ArrayLike, rotation_a_b: ArrayLike) -> NDArray[np.float64]:
    """Re-express a wrench given in frame b in the axes of frame a, same reference point."""
    w = _as_wrench(wrench)
    R = _as_rotation(rotation_a_b, "rotation_a_b")
    return np.concatenate((R @ w[:3], R @ w[3:]))


def transform_wrench(wrench_b: ArrayLike, T_a_b: ArrayLike) -> NDArray[np.float64]:
    """Move a wrench from frame b to frame a (the adjoint transpose).

    ``wrench_b`` is expressed in b's axes with its torque about b's origin;
    the result is the same physical load in a's axes with the torque about
    a's origin: ``f_a = R f_b``, ``t_a = R t_b + p x (R f_b)`` where
    ``(R, p)`` is the pose of b in a (``p`` the lever arm, metres).
    """
    w = _as_wrench(wrench_b)
    T = as_transform(T_a_b, "T_a_b")
    R, p = T[:3, :3], T[:3, 3]
    force_a = R @ w[:3]
    return np.concatenate((force_a, R @ w[3:] + np.cross(p, force_a)))


def sign_continuous(quaternions: ArrayLike) -> NDArray[np.float64]:
    """Quaternions (N, 4) with each one flipped to the hemisphere of its predecessor
    (q and -q are one rotation), so that a series can be interpolated or differentiated."""
    aligned = np.array(quaternions, dtype=np.float64)
    if len(aligned) > 1:
        flips = np.cumsum(np.einsum("ij,ij->i", aligned[1:], aligned[:-1]) < 0) % 2
        aligned[1:][flips == 1] *= -1.0
    return aligned


@dataclass(frozen=True)
class WristFrames:
    """The fixed part of the chain base -> flange -> sensor -> tool.

    ``T_flange_sensor``: pose of the sensing frame in the flange frame
    (adapter plate height plus the sensing-origin offset, metres).
    ``T_sensor_tool``: pose of the tool frame in the sensor frame.
    """

    T_flange_sensor: NDArray[np.float64]
    T_sensor_tool: NDArray[np.float64]

    def __post_init__(self) -> None:
        object.__setattr__(self, "T_flange_sensor", as_transform(self.T_flange_sensor, "T_flange_sensor").copy())
        object.__setattr__(self, "T_sensor_tool", as_transform(self.T_sensor_tool, "T_sensor_tool").copy())

    def base_sensor(self, T_base_flange: ArrayLike) -> NDArray[np.float64]:
        """Pose of the sensor in the base frame, from the measured flange pose."""
        return as_transform(T_base_flange, "T_base_flange") @ self.T_flange_sensor

    def base_tool(self, T_base_flange: ArrayLike) -> NDArray[np.float64]:
        """Pose of the tool in the base frame, from the measured flange pose."""
        return self.base_sensor(T_base_flange) @ self.T_sensor_tool

    def base_flange_for_sensor_rotation(self, R_base_sensor: ArrayLike) -> NDArray[np.float64]:
        """Flange rotation in base that gives a wanted sensor rotation in base."""
        R_bs = _as_rotation(R_base_sensor, "R_base_sensor")
        return R_bs @ self.T_flange_sensor[:3, :3].T
