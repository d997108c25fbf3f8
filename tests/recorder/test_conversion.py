import numpy as np

from recorder.conversion import (
    quaternion_xyzw_to_rotation,
    rotation_to_quaternion_xyzw,
    wrench_from_fri_order,
)


def _rot_z(a):
    return np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1.0]])


def _rot_x(a):
    return np.array([[1.0, 0, 0], [0, np.cos(a), -np.sin(a)], [0, np.sin(a), np.cos(a)]])


def test_quaternions_of_known_rotations():
    R = np.stack((np.eye(3), _rot_z(np.pi / 2), _rot_x(np.pi), _rot_z(np.pi)))
    q = rotation_to_quaternion_xyzw(R)
    h = np.sqrt(0.5)
    np.testing.assert_allclose(q, [[0, 0, 0, 1], [0, 0, h, h], [1, 0, 0, 0], [0, 0, 1, 0]], atol=1e-15)


def test_quaternion_round_trip_over_all_branches():
    rng = np.random.default_rng(1)
    q = rng.normal(size=(2000, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    q[q[:, 3] < 0] *= -1
    back = rotation_to_quaternion_xyzw(quaternion_xyzw_to_rotation(q))
    np.testing.assert_allclose(back, q, atol=1e-12)


def test_fri_wrench_order_is_reversed_torques():
    np.testing.assert_array_equal(wrench_from_fri_order(np.array([[1, 2, 3, 6, 5, 4.0]])), [[1, 2, 3, 4, 5, 6]])
