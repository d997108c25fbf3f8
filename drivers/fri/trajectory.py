"""Building setpoint trajectories (SETPOINT_DTYPE) for the link's execute mode.

``point_to_point`` moves the TCP from one frame to another along a straight
line with a minimum-jerk time law, the rotation along the geodesic (slerp);
``from_samples`` wraps arbitrary per-cycle poses and forces (a DMP rollout);
``from_joint_samples`` and ``joint_point_to_point`` build joint-position
trajectories (the link's joint stream, checked by drivers/fri/joint_safety.py).
Frames are FRI 12-float [R|p] rows or 4x4 matrices, metres; forces are
task-frame [Fx, Fy, Fz, Tz, Ty, Tx] (N, Nm). Every result still goes through
``LinkClient.execute``, which checks it against the safety limits.
"""
from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from drivers.fri.codec import frame_to_matrix, frames_to_rotations_positions
from drivers.fri.lwr_kinematics import flange_poses
from drivers.fri.motion import DEFAULT_DAMPING, DEFAULT_HOLD_STIFFNESS
from drivers.types import SETPOINT_DTYPE


def minimum_jerk(s: np.ndarray) -> np.ndarray:
    """The minimum-jerk time law 10 s^3 - 15 s^4 + 6 s^5 on s in [0, 1]."""
    return s**3 * (10.0 + s * (-15.0 + 6.0 * s))


def point_to_point(
    start,
    goal,
    duration_s: float,
    dt_s: float = 0.001,
    stiffness=DEFAULT_HOLD_STIFFNESS,
    damping=DEFAULT_DAMPING,
    tcp_ft=(0.0,) * 6,
) -> np.ndarray:
    """A rest-to-rest move from ``start`` to ``goal`` in ``duration_s`` seconds."""
    if not duration_s > 0 or not dt_s > 0:
        raise ValueError("duration_s and dt_s must be positive")
    a, b = frame_to_matrix(start), frame_to_matrix(goal)
    n = int(round(duration_s / dt_s)) + 1
    s = minimum_jerk(np.linspace(0.0, 1.0, n))
    pos = a[:3, 3] + s[:, None] * (b[:3, 3] - a[:3, 3])
    slerp = Slerp([0.0, 1.0], Rotation.from_matrix(np.stack([a[:3, :3], b[:3, :3]])))
    rot = slerp(s).as_matrix()
    return from_samples(np.arange(n) * dt_s, rot, pos, np.tile(np.asarray(tcp_ft, float), (n, 1)), stiffness, damping)


def from_samples(t_s, rotations, positions_m, tcp_ft, stiffness=DEFAULT_HOLD_STIFFNESS, damping=DEFAULT_DAMPING) -> np.ndarray:
    """Points from per-sample times (s), rotations (n,3,3), positions (n,3) m and
    task-frame wrenches (n,6); stiffness/damping per point (n,6) or one row."""
    t_s = np.asarray(t_s, dtype=float)
    n = len(t_s)
    frames = np.concatenate([np.asarray(rotations, float).reshape(n, 3, 3), np.asarray(positions_m, float).reshape(n, 3, 1)], axis=2)
    points = np.zeros(n, SETPOINT_DTYPE)
    points["index"] = np.arange(n)
    points["count"] = n
    points["t_s"] = t_s - t_s[0]
    points["cart_pos"] = frames.reshape(n, 12)
    points["tcp_ft"] = np.broadcast_to(np.asarray(tcp_ft, float), (n, 6))
    points["cart_stiffness"] = np.broadcast_to(np.asarray(stiffness, float), (n, 6))
    points["cart_damping"] = np.broadcast_to(np.asarray(damping, float), (n, 6))
    return points


def path_length_m(points: np.ndarray) -> float:
    """Length of the TCP path (m)."""
    pos = frames_to_rotations_positions(points["cart_pos"])[1]
    return float(np.linalg.norm(np.diff(pos, axis=0), axis=1).sum())


def peak_force_n(points: np.ndarray) -> float:
    """Largest commanded force norm (N)."""
    return float(np.linalg.norm(points["tcp_ft"][:, :3], axis=1).max(initial=0.0))


def from_joint_samples(t_s, q_rad) -> np.ndarray:
    """Points of a joint-position trajectory: per-sample times (s) and joints (n, 7) rad. Their
    cart_pos is the flange's pose by the forward kinematics (for plots; the link commands the joints)."""
    t_s = np.asarray(t_s, dtype=float)
    q = np.asarray(q_rad, dtype=float).reshape(len(t_s), 7)
    points = np.zeros(len(t_s), SETPOINT_DTYPE)
    points["index"] = np.arange(len(t_s))
    points["count"] = len(t_s)
    points["t_s"] = t_s - t_s[0]
    points["jnt_pos"] = q
    points["cart_pos"] = flange_poses(q)[:, :3, :].reshape(len(t_s), 12)
    return points


def joint_point_to_point(q_start, q_goal, duration_s: float, dt_s: float = 0.001) -> np.ndarray:
    """A rest-to-rest joint move (minimum jerk, every joint alike) in ``duration_s`` seconds."""
    if not duration_s > 0 or not dt_s > 0:
        raise ValueError("duration_s and dt_s must be positive")
    a, b = np.asarray(q_start, dtype=float), np.asarray(q_goal, dtype=float)
    n = int(round(duration_s / dt_s)) + 1
    s = minimum_jerk(np.linspace(0.0, 1.0, n))
    return from_joint_samples(np.arange(n) * dt_s, a + s[:, None] * (b - a))


def joint_move_duration_s(q_start, q_goal, speed_rad_s, acceleration_rad_s2) -> float:
    """The shortest minimum-jerk duration (s) that keeps every joint within its speed and
    acceleration (per-joint arrays): peaks 1.875 d / T and 5.774 d / T^2."""
    d = np.abs(np.asarray(q_goal, dtype=float) - np.asarray(q_start, dtype=float))
    speed = 1.875 * d / np.asarray(speed_rad_s, dtype=float)
    accel = np.sqrt(5.774 * d / np.asarray(acceleration_rad_s2, dtype=float))
    return float(max(speed.max(), accel.max()))
