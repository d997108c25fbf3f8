"""Vectorised conversions from cycle records to message fields (metres, newtons).

Tool-load compensation is calibration's
(:class:`calibration.gravity_compensation.GravityCompensator`).

Everything here works on whole batches (leading axis N) so the recorder
converts a drain of the ring in a few numpy calls.
"""
from __future__ import annotations

import numpy as np

FRI_TCP_FT_ORDER = np.array([0, 1, 2, 5, 4, 3])  # [Fx Fy Fz Tz Ty Tx] <-> [fx fy fz tx ty tz]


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
