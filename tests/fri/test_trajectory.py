"""Trajectory building against closed forms, and the safety check it must pass."""
import numpy as np
from scipy.spatial.transform import Rotation

from drivers.fri.safety import SafetyLimits, check_trajectory
from drivers.fri.trajectory import minimum_jerk, path_length_m, peak_force_n, point_to_point


def _frame(pos, rotvec=(0, 0, 0)):
    m = np.eye(4)
    m[:3, :3] = Rotation.from_rotvec(rotvec).as_matrix()
    m[:3, 3] = pos
    return m


def test_minimum_jerk_is_rest_to_rest():
    s = np.linspace(0, 1, 1001)
    y = minimum_jerk(s)
    assert y[0] == 0 and y[-1] == 1
    v = np.gradient(y, s)
    assert abs(v[0]) < 1e-3 and abs(v[-1]) < 1e-3
    assert abs(v[500] - 1.875) < 1e-3  # peak speed of the min-jerk law: 15/8


def test_point_to_point_straight_line_and_geodesic_rotation():
    a = _frame((0.5, 0.0, 0.4))
    b = _frame((0.6, 0.1, 0.4), (0, 0, 0.3))
    pts = point_to_point(a, b, duration_s=1.0)
    assert len(pts) == 1001 and pts["t_s"][-1] == 1.0
    assert abs(path_length_m(pts) - np.hypot(0.1, 0.1)) < 1e-9
    mid = pts["cart_pos"][500].reshape(3, 4)
    np.testing.assert_allclose(mid[:, 3], [0.55, 0.05, 0.4], atol=1e-12)
    angle = Rotation.from_matrix(mid[:, :3]).as_rotvec()
    np.testing.assert_allclose(angle, [0, 0, 0.15], atol=1e-9)
    # peak speed 15/8 * distance / duration
    pos = pts["cart_pos"].reshape(-1, 3, 4)[:, :, 3]
    speed = np.linalg.norm(np.diff(pos, axis=0), axis=1) / 0.001
    assert abs(speed.max() - 1.875 * np.hypot(0.1, 0.1)) < 1e-3
    check_trajectory(pts, SafetyLimits(), start_frame=a[:3, :].reshape(12))


def test_force_profile_and_peak():
    pts = point_to_point(_frame((0.5, 0, 0.4)), _frame((0.5, 0, 0.4)), 0.1, tcp_ft=(0, 0, -20, 0, 0, 0))
    assert peak_force_n(pts) == 20.0
