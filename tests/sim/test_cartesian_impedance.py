"""The emulator's fast Cartesian impedance law equals eq. 3.14 written out plainly.

``cartesian_impedance_torques`` (sim/cartesian_impedance.py) computes the
thesis's law fresh from MuJoCo's state; ArmPhysics steps the optimised
CartesianImpedance. Each step's drive torques (MjData.qfrc_applied, the law's
torques clamped to the joint limits) must equal the reference computed from
the state before that step, on the steps where the fast law refreshes its
configuration-dependent terms (every SLOW_TERMS_EVERY_STEPS steps); between
refreshes those terms lag by at most that many milliseconds, and the torques
stay within 1 % of their size.
"""
from __future__ import annotations

import mujoco
import numpy as np
import pytest

from drivers.fri.codec import CMD_DTYPE, matrix_to_frame
from sim.arm_physics import CART_IMP, ArmPhysics
from sim.cartesian_impedance import SLOW_TERMS_EVERY_STEPS, cartesian_impedance_torques
from sim.kinematics import JOINT_MAX_TORQUE_NM

MIN_DAMPING_RATE, JOINT_DAMPING_RATE = 20.0, 5.0  # ArmPhysics' defaults


@pytest.fixture(scope="module")
def arm() -> ArmPhysics:
    return ArmPhysics("planing", min_damping_rate_per_s=MIN_DAMPING_RATE, joint_damping_rate_per_s=JOINT_DAMPING_RATE)


def _rot_z(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _command(pose, stiffness, damping, force):
    cmd = np.zeros((), CMD_DTYPE)  # float32 fields, as the FRI datagram carries them
    cmd["cart_pos"] = matrix_to_frame(pose)
    cmd["cart_stiffness"] = stiffness
    cmd["cart_damping"] = damping
    cmd["add_tcp_ft"] = force
    return cmd


def _reference(arm: ArmPhysics, cmd) -> np.ndarray:
    tau = cartesian_impedance_torques(arm.model, arm.data, arm.model.site("tcp").id,
                                      cmd["cart_pos"], cmd["cart_stiffness"], cmd["cart_damping"], cmd["add_tcp_ft"],
                                      MIN_DAMPING_RATE, JOINT_DAMPING_RATE)
    return np.clip(tau, -JOINT_MAX_TORQUE_NM, JOINT_MAX_TORQUE_NM)


CASES = {
    # pose offset (m), yaw offset (rad), stiffness [x y z A B C], damping, add_tcp_ft [Fx Fy Fz Tz Ty Tx]
    "planing press": ((0.02, -0.01, -0.005), 0.05, (4000, 4000, 0, 300, 300, 300), 0.7, (0, 0, -20, 0, 0, 0)),
    "teaching (zero stiffness)": ((0.0, 0.0, 0.0), 0.0, (0, 0, 0, 0, 0, 0), 0.7, (0, 0, 0, 0, 0, 0)),
    "gains beyond the KRC's ranges": ((-0.03, 0.02, 0.01), -0.1, (9000, 100, 6000, 500, 20, 400), 1.5,
                                      (5, -3, 2, 0.4, -0.2, 0.1)),
    "soft and underdamped": ((0.01, 0.03, -0.02), 0.2, (300, 800, 1500, 20, 40, 60), 0.2, (1, 2, -8, 0, 0.3, 0)),
}


@pytest.mark.parametrize("offset,yaw,stiffness,damping,force", CASES.values(), ids=CASES.keys())
def test_drive_torques_equal_the_plain_equation_while_the_arm_moves(arm, offset, yaw, stiffness, damping, force):
    arm.reset()
    home = arm.tcp_pose()
    pose = home.copy()
    pose[:3, 3] += offset
    pose[:3, :3] = _rot_z(yaw) @ home[:3, :3]
    cmd = _command(pose, stiffness, damping, force)
    arm.apply_external_wrench("handle", (6.0, -4.0, 5.0))  # a hand on the arm: it moves even without a spring
    lagged = []
    for step in range(3 * SLOW_TERMS_EVERY_STEPS + 1):
        expected = _reference(arm, cmd)
        arm.step(cmd, CART_IMP)
        applied = arm.data.qfrc_applied
        if step % SLOW_TERMS_EVERY_STEPS == 0:
            np.testing.assert_allclose(applied, expected, rtol=1e-9, atol=1e-9)
        else:
            lagged.append(np.abs(applied - expected).max() / max(np.abs(expected).max(), 1e-9))
    assert np.linalg.norm(arm.qd_rad_s) > 1e-3  # the arm moved: damping and Coriolis terms are in play
    assert max(lagged) < 0.01


def test_a_changed_gain_takes_effect_on_the_next_step(arm):
    arm.reset()
    pose = arm.tcp_pose()
    pose[:3, 3] += (0.02, 0.0, 0.0)
    cmd = _command(pose, (4000, 4000, 4000, 300, 300, 300), 0.7, (0, 0, 0, 0, 0, 0))
    for _ in range(SLOW_TERMS_EVERY_STEPS):
        arm.step(cmd, CART_IMP)
    # the next step refreshes; change every field the law reads, as one new datagram would
    pose[:3, 3] += (0.0, 0.01, 0.0)
    cmd = _command(pose, (1000, 2000, 3000, 100, 150, 200), 0.4, (3, 0, -10, 0, 0.2, 0))
    expected = _reference(arm, cmd)
    arm.step(cmd, CART_IMP)
    np.testing.assert_allclose(arm.data.qfrc_applied, expected, rtol=1e-9, atol=1e-9)


def test_the_reference_is_the_closed_form_at_rest_on_target(arm):
    # at rest on the target the spring and damper vanish: J^T F_des plus the bias (gravity) torques
    arm.reset()
    pose = arm.tcp_pose()
    force = np.array([0.0, 0.0, -20.0, 0.0, 0.0, 0.0])  # FRI order
    tau = cartesian_impedance_torques(arm.model, arm.data, arm.model.site("tcp").id, matrix_to_frame(pose),
                                      [4000, 4000, 0, 300, 300, 300], [0.7] * 6, force,
                                      MIN_DAMPING_RATE, JOINT_DAMPING_RATE)
    jac = np.zeros((6, 7))
    mujoco.mj_jacSite(arm.model, arm.data, jac[:3], jac[3:], arm.model.site("tcp").id)
    f_world = pose[:3, :3] @ np.array([0.0, 0.0, -20.0])  # task-frame force in the base frame
    np.testing.assert_allclose(tau, jac[:3].T @ f_world + arm.data.qfrc_bias, atol=1e-6)
