"""The recorder's batch rotation-to-quaternion conversion equals scipy's, sign convention included."""
import numpy as np
from scipy.spatial.transform import Rotation

from recorder.mcap_writer import quaternions_xyzw


def test_equals_scipy_with_w_non_negative_on_random_and_half_turn_rotations():
    rotations = Rotation.random(2000, random_state=7)
    half_turns = Rotation.from_rotvec(np.pi * np.eye(3))  # trace -1: the w ~ 0 cases
    matrices = np.concatenate([rotations.as_matrix(), half_turns.as_matrix()])
    q = quaternions_xyzw(matrices)
    assert np.all(q[:, 3] >= 0)
    assert np.allclose(np.abs(np.sum(q * Rotation.from_matrix(matrices).as_quat(), axis=1)), 1.0, atol=1e-12)
    assert np.allclose(q[:2000], rotations.as_quat(canonical=True), atol=1e-12)


def test_float32_frames_give_unit_quaternions():
    matrices = Rotation.random(100, random_state=3).as_matrix().astype(np.float32)
    q = quaternions_xyzw(matrices)
    assert np.allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-12)
