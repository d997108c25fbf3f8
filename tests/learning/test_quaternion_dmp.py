import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from appliance.learning import LearningError
from appliance.learning.quaternion_dmp import (QuaternionDMP, fit_per_component_quaternion_dmp,
                                               fit_quaternion_dmp, quaternion_exp,
                                               quaternion_log, quaternion_multiply)

from .demos import minimum_jerk


def orientation_demo():
    t = np.linspace(0.0, 2.0, 1001)
    s = minimum_jerk(t / 2.0)
    rotvec = np.column_stack([0.8 * s, 0.5 * np.sin(np.pi * s), -0.6 * s ** 2])
    return t, Rotation.from_rotvec(rotvec).as_quat()


def angle_deg(q_a, q_b):
    return np.degrees(np.linalg.norm((Rotation.from_quat(q_a) * Rotation.from_quat(q_b).inv()).as_rotvec(), axis=-1))


def test_log_exp_and_product_agree_with_scipy():
    rotvec = np.array([[0.3, -0.2, 0.9], [0.0, 0.0, 0.0]])
    q = quaternion_exp(rotvec / 2)
    assert np.allclose(q, Rotation.from_rotvec(rotvec).as_quat())
    assert np.allclose(2 * quaternion_log(q), rotvec)
    a, b = Rotation.from_rotvec([0.1, 0.2, 0.3]), Rotation.from_rotvec([-0.4, 0.0, 0.5])
    assert np.allclose(quaternion_multiply(a.as_quat(), b.as_quat()), (a * b).as_quat())


def test_quaternion_dmp_reproduces_demo_stays_unit_and_reaches_goal():
    t, q = orientation_demo()
    dmp = fit_quaternion_dmp(t, q, 50)
    _, rolled, omega = dmp.rollout(t[1] - t[0])
    assert np.max(np.abs(np.linalg.norm(rolled, axis=1) - 1.0)) < 1e-12
    assert np.max(angle_deg(rolled, q)) < 0.5
    _, long, omega = dmp.rollout(t[1] - t[0], n_steps=3 * len(t))
    assert angle_deg(long[-1], q[-1]) < 0.01
    assert np.linalg.norm(omega[-1]) < 1e-3
    goal = Rotation.from_rotvec([0.2, 0.3, -1.0]).as_quat()
    _, moved, _ = dmp.rollout(t[1] - t[0], goal=goal, n_steps=3 * len(t))
    assert angle_deg(moved[-1], goal) < 0.01
    assert np.max(np.abs(np.linalg.norm(moved, axis=1) - 1.0)) < 1e-12


def test_quaternion_dmp_handles_sign_flips_in_the_demo():
    t, q = orientation_demo()
    flipped = q.copy()
    flipped[500:] *= -1
    dmp = fit_quaternion_dmp(t, flipped, 30)
    _, rolled, _ = dmp.rollout(t[1] - t[0])
    assert np.max(angle_deg(rolled, q)) < 1.0
    assert QuaternionDMP.from_dict(dmp.to_dict()).rollout(0.01)[1] == pytest.approx(dmp.rollout(0.01)[1])


def test_per_component_encoding_is_normalised():
    t, q = orientation_demo()
    dmp = fit_per_component_quaternion_dmp(t, q, 50)
    _, rolled = dmp.rollout(t[1] - t[0])
    assert np.allclose(np.linalg.norm(rolled, axis=1), 1.0)
    assert np.max(angle_deg(rolled, q)) < 0.5


def test_non_unit_quaternions_are_rejected():
    t, q = orientation_demo()
    with pytest.raises(LearningError, match="unit norm"):
        fit_quaternion_dmp(t, 2 * q, 10)
