"""The check of a joint-position trajectory before it moves (the link's joint stream).

Every point of a SETPOINT_DTYPE trajectory streamed in joint position control
carries its joints (``jnt_pos``, 7, rad, FRI order A1 A2 E1 A3 A4 A5 A6);
``check_joint_trajectory`` refuses it, naming the joint, the point and the limit,
unless the joints stay in the configured ranges, no joint moves faster or
accelerates harder than its limit (SafetyLimits' joint fields, degrees), the
first point is within max_start_offset_rad of the measured joints, and the TCP
the forward kinematics puts at every point stays in the Cartesian workspace box.
The per-cycle side (the step bound, the range clamp) is in drivers/fri/setpoint.py.
"""
from __future__ import annotations

import numpy as np

from drivers.fri.lwr_kinematics import flange_poses
from drivers.fri.safety import LWR_JOINT_NAMES, SafetyLimits, TrajectoryRejected, checked_timing


def _first_joint_beyond(values: np.ndarray, bound: np.ndarray) -> tuple[int, int] | None:
    """(point, joint) of the first value beyond its joint's bound, or None."""
    bad = np.argwhere(values > bound)
    return (int(bad[0, 0]), int(bad[0, 1])) if bad.size else None


def check_joint_trajectory(points: np.ndarray, limits: SafetyLimits, start_joints=None,
                           flange_to_tcp: np.ndarray | None = None) -> None:
    """Raise TrajectoryRejected unless ``points`` (SETPOINT_DTYPE, their ``jnt_pos``) are within
    ``limits`` (module docstring). ``start_joints``: the measured joints (7, rad);
    ``flange_to_tcp``: the TCP in the flange frame (4x4; identity: the flange)."""
    points = np.atleast_1d(points)
    n = len(points)
    t = checked_timing(points, ("jnt_pos",))
    q = points["jnt_pos"].astype(float)
    q_deg = np.rad2deg(q)
    lo, hi = np.asarray(limits.joint_min_deg), np.asarray(limits.joint_max_deg)
    for values, bound, side in ((-q_deg, -lo, "min"), (q_deg, hi, "max")):
        hit = _first_joint_beyond(values, bound)
        if hit is not None:
            i, j = hit
            raise TrajectoryRejected(f"joint {LWR_JOINT_NAMES[j]} {side}", i, float(q_deg[i, j]),
                                     f"{(lo if side == 'min' else hi)[j]:g} deg")
    if start_joints is not None:
        offset = np.abs(q[0] - np.asarray(start_joints, dtype=float))
        j = int(np.argmax(offset))
        if offset[j] > limits.max_start_offset_rad:
            raise TrajectoryRejected(f"start offset of joint {LWR_JOINT_NAMES[j]}", 0, float(offset[j]),
                                     f"{limits.max_start_offset_rad} rad")
    if n > 1:
        dt = np.diff(t)
        vel = np.diff(q_deg, axis=0) / dt[:, None]
        hit = _first_joint_beyond(np.abs(vel), np.asarray(limits.max_joint_speed_deg_s))
        if hit is not None:
            i, j = hit
            raise TrajectoryRejected(f"max joint speed {LWR_JOINT_NAMES[j]}", i + 1, float(abs(vel[i, j])),
                                     f"{limits.max_joint_speed_deg_s[j]:g} deg/s")
        if n > 2:
            # central differences of the piecewise-constant velocities
            acc = np.diff(vel, axis=0) / np.diff(0.5 * (t[1:] + t[:-1]))[:, None]
            hit = _first_joint_beyond(np.abs(acc), np.asarray(limits.max_joint_acceleration_deg_s2))
            if hit is not None:
                i, j = hit
                raise TrajectoryRejected(f"max joint acceleration {LWR_JOINT_NAMES[j]}", i + 1, float(abs(acc[i, j])),
                                         f"{limits.max_joint_acceleration_deg_s2[j]:g} deg/s^2")
    poses = flange_poses(q)
    if flange_to_tcp is not None:
        poses = poses @ np.asarray(flange_to_tcp, dtype=float)
    pos = poses[:, :3, 3]
    wlo, whi = np.asarray(limits.workspace_min_m), np.asarray(limits.workspace_max_m)
    for axis, name in enumerate("xyz"):
        for bad, side, bound in ((pos[:, axis] < wlo[axis], "min", wlo[axis]), (pos[:, axis] > whi[axis], "max", whi[axis])):
            k = np.flatnonzero(bad)
            if k.size:
                raise TrajectoryRejected(f"workspace {name} {side} (forward kinematics)", int(k[0]),
                                         float(pos[k[0], axis]), f"{bound} m")
