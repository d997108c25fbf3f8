"""ArmPhysics' per-cycle shortcuts act exactly like the plain computation they replace.

The record fast path (command fields read from the record's bytes, cached
while unchanged), the lazily computed tcp Jacobian, the one-copy measurement
writer, the sole friction's body-force bookkeeping and the gravity torques
from the centre-of-mass Jacobian are each checked against an independent
computation or against the generic (mapping) path.
"""
from __future__ import annotations

import mujoco
import numpy as np
import pytest

from drivers.fri.codec import CMD_DTYPE, new_measurement
from sim.arm_physics import CART_IMP, JNT_IMP, POSITION, ArmPhysics, ArmPhysicsError
from drivers.fri.codec import matrix_to_frame

MEASURED = ("msr_jnt_pos", "msr_cart_pos", "msr_jnt_trq", "est_ext_jnt_trq", "est_ext_tcp_ft",
            "jacobian", "mass_matrix", "gravity")


@pytest.fixture(scope="module")
def arm() -> ArmPhysics:
    return ArmPhysics("planing")


@pytest.fixture(autouse=True)
def _fresh(arm):
    arm.reset()


def press_command(arm: ArmPhysics) -> np.ndarray:
    cmd = np.zeros((), CMD_DTYPE)
    cmd["cart_pos"] = matrix_to_frame(arm.tcp_pose())
    cmd["cart_stiffness"] = (4000, 4000, 0, 300, 300, 300)
    cmd["cart_damping"] = 0.7
    cmd["add_tcp_ft"] = (0, 0, -20.0, 0, 0, 0)
    return cmd


def plane_body_force(arm: ArmPhysics) -> np.ndarray:
    return arm.data.xfrc_applied[arm.model.body("hand_plane").id].copy()


def test_a_cartesian_record_whose_fields_change_acts_like_the_same_command_as_a_mapping():
    arms = {kind: ArmPhysics("planing") for kind in ("record", "mapping")}
    for kind, arm in arms.items():
        cmd = press_command(arm)
        home = arm.tcp_pose()
        for i in range(600):
            if i == 150:
                cmd["cart_stiffness"][0] = 2500.0  # gains change: the cached gains must follow
            if i == 300:
                cmd["cart_damping"] = 0.3
            if i >= 200:  # target moves every step
                target = home.copy()
                target[1, 3] += 1e-4 * (i - 200)
                cmd["cart_pos"] = matrix_to_frame(target)
            if i == 450:
                cmd["add_tcp_ft"][2] = -30.0
            step_cmd = cmd if kind == "record" else {name: np.array(cmd[name]) for name in CMD_DTYPE.names}
            arm.step(step_cmd, CART_IMP)
    np.testing.assert_array_equal(arms["record"].q_rad, arms["mapping"].q_rad)
    np.testing.assert_array_equal(arms["record"].sensor_wrench(), arms["mapping"].sensor_wrench())


def test_switching_modes_with_one_record_uses_each_modes_fields(arm):
    cmd = press_command(arm)
    cmd["jnt_pos"] = arm.q_rad
    cmd["jnt_stiffness"] = 800.0
    cmd["jnt_damping"] = 0.7
    reference = ArmPhysics("planing")
    for mode in (CART_IMP, JNT_IMP, CART_IMP, POSITION, CART_IMP):
        for _ in range(100):
            arm.step(cmd, mode)
            reference.step({name: np.array(cmd[name]) for name in CMD_DTYPE.names}, mode)
    np.testing.assert_array_equal(arm.q_rad, reference.q_rad)


def test_the_measured_jacobian_is_the_current_one_after_every_step(arm):
    cmd = press_command(arm)
    msr = new_measurement()
    jacp, jacr = np.zeros((3, 7)), np.zeros((3, 7))
    tcp = arm.model.site("tcp").id
    for i in range(60):
        cmd["cart_pos"][7] += 2e-4  # moving along base y
        arm.step(cmd, CART_IMP)
        if i % 3:
            continue
        arm.fill_measurement(msr)
        mujoco.mj_jacSite(arm.model, arm.data, jacp, jacr, tcp)
        jac = msr["jacobian"].reshape(6, 7)
        np.testing.assert_allclose(jac[:3], jacp, atol=1e-6)
        np.testing.assert_allclose(jac[3:], jacr[::-1], atol=1e-6)
        np.testing.assert_allclose(msr["msr_jnt_pos"], arm.q_rad, atol=1e-6)


def test_a_measurement_reads_the_same_in_the_fri_record_and_in_a_mapping(arm):
    cmd = press_command(arm)
    arm.apply_external_wrench("knob", [3.0, -2.0, 1.0])
    for _ in range(300):
        arm.step(cmd, CART_IMP)
    fri, mapping = new_measurement(), {}
    arm.fill_measurement(fri)
    arm.fill_measurement(mapping)
    for name in MEASURED:
        np.testing.assert_array_equal(fri[name], np.asarray(mapping[name], dtype=np.float32), err_msg=name)
    held = {name: np.array(value) for name, value in mapping.items()}
    arm.step(cmd, CART_IMP)
    arm.fill_measurement(fri)
    for name in MEASURED:  # the mapping got copies, not views of a buffer that moves on
        np.testing.assert_array_equal(mapping[name], held[name], err_msg=name)
    assert np.any(fri["msr_jnt_pos"] != np.float32(held["msr_jnt_pos"]))


def test_the_fri_record_keeps_the_fields_the_physics_does_not_own(arm):
    msr = new_measurement()
    msr["cmd_jnt_pos"] = 0.5
    msr["cmd_cart_pos_fri_offset"] = -0.25
    msr["temperature"] = 35.0
    arm.fill_measurement(msr)
    assert np.all(msr["cmd_jnt_pos"] == 0.5)
    assert np.all(msr["cmd_cart_pos_fri_offset"] == -0.25)
    assert np.all(msr["temperature"] == 35.0)


def test_gravity_is_the_bias_force_at_rest_and_ignores_velocity(arm):
    rng = np.random.default_rng(7)
    for _ in range(5):
        q = arm.home_q_rad() + rng.uniform(-0.5, 0.5, 7)
        arm.reset(q)  # at rest: qfrc_bias is gravity alone
        np.testing.assert_allclose(arm.gravity_torques_nm(), arm.data.qfrc_bias, atol=1e-9)
    arm.reset(arm.home_q_rad() + 0.2)
    arm.data.qvel[:] = 1.5  # moving fast: the bias now holds Coriolis terms, gravity does not
    mujoco.mj_forward(arm.model, arm.data)
    moving = arm.gravity_torques_nm()
    assert np.abs(arm.data.qfrc_bias - moving).max() > 0.05
    arm.reset(arm.home_q_rad() + 0.2)
    np.testing.assert_allclose(moving, arm.gravity_torques_nm(), atol=1e-9)


def sliding_with_friction(arm: ArmPhysics) -> np.ndarray:
    """Press with 20 N and slide along base y until the sole's Coulomb friction acts; returns the command."""
    cmd = press_command(arm)
    for _ in range(1000):
        arm.step(cmd, CART_IMP)
    for _ in range(200):
        cmd["cart_pos"][7] += 1e-4
        arm.step(cmd, CART_IMP)
    assert arm.contact_normal_force_n() > 15.0
    return cmd


def test_a_push_on_the_plane_during_sliding_adds_to_the_current_friction_only(arm):
    cmd = sliding_with_friction(arm)
    friction = plane_body_force(arm)[:3]  # no pushes: the plane's row is the sole friction alone
    assert np.linalg.norm(friction) > 3.0
    assert friction[2] == 0.0  # tangential to the board, whose normal is the base z axis
    push = np.array([0.0, 0.0, -5.0])
    arm.apply_external_wrench("tcp", push)  # the tcp is on the plane body, like the friction
    cmd["cart_pos"][7] += 1e-4
    arm.step(cmd, CART_IMP)
    row = plane_body_force(arm)[:3]
    assert row[2] == pytest.approx(-5.0, abs=1e-12)
    # One step later the friction has barely changed; last step's must not linger on top of it.
    np.testing.assert_allclose(row[:2], friction[:2], atol=0.05 * np.linalg.norm(friction))
    arm.clear_external_wrench()
    arm.step(cmd, CART_IMP)
    row = plane_body_force(arm)[:3]
    assert row[2] == 0.0  # the released push is gone
    assert np.linalg.norm(row[:2]) > 3.0  # the friction is not


def test_lifting_off_clears_the_sole_friction(arm):
    cmd = sliding_with_friction(arm)
    cmd["add_tcp_ft"][2] = 0.0
    cmd["cart_stiffness"][2] = 4000.0
    cmd["cart_pos"][11] += 0.03  # 3 cm above the board
    for _ in range(500):
        arm.step(cmd, CART_IMP)
    assert arm.contact_normal_force_n() == 0.0
    np.testing.assert_array_equal(plane_body_force(arm), 0.0)
    msr = new_measurement()
    arm.fill_measurement(msr)
    np.testing.assert_allclose(msr["est_ext_jnt_trq"], 0.0, atol=1e-9)


def test_a_push_acts_at_its_site_as_a_body_wrench_about_the_centre_of_mass(arm):
    knob = arm.model.site("knob").id
    body = arm.model.site_bodyid[knob]
    cmd = press_command(arm)
    cmd["cart_stiffness"] = 0.0  # gravity compensation: the push moves the arm
    for i in range(5):
        force, torque = np.array([2.0 * i, -3.0, 1.5]), np.array([0.0, 0.1 * i, 0.2])
        arm.apply_external_wrench("knob", force, torque)
        site, com = arm.data.site_xpos[knob].copy(), arm.data.xipos[body].copy()
        arm.step(cmd, CART_IMP)
        applied = arm.data.xfrc_applied[body]
        np.testing.assert_array_equal(applied[:3], force)
        np.testing.assert_allclose(applied[3:], torque + np.cross(site - com, force), atol=1e-12)
    arm.clear_external_wrench("knob")
    msr = new_measurement()
    arm.fill_measurement(msr)  # released before the next step: no push torques in the estimate
    assert arm.data.ncon == 0  # still in the air
    np.testing.assert_array_equal(msr["est_ext_jnt_trq"], 0.0)
    arm.step(cmd, CART_IMP)
    np.testing.assert_array_equal(arm.data.xfrc_applied[body], 0.0)


def test_a_non_finite_push_is_refused_and_changes_nothing(arm):
    arm.apply_external_wrench("knob", [1.0, 0.0, 0.0])
    with pytest.raises(ArmPhysicsError, match="must be finite"):
        arm.apply_external_wrench("knob", [np.nan, 0.0, 0.0])
    with pytest.raises(ArmPhysicsError, match="must be finite"):
        arm.apply_external_wrench("handle", [0.0, 0.0, 0.0], [0.0, np.inf, 0.0])
    with pytest.raises(ArmPhysicsError, match="3 values each"):
        arm.apply_external_wrench("handle", [0.0, 0.0])
    msr = new_measurement()
    arm.fill_measurement(msr)
    jacp, jacr = np.zeros((3, 7)), np.zeros((3, 7))
    mujoco.mj_jacSite(arm.model, arm.data, jacp, jacr, arm.model.site("knob").id)
    np.testing.assert_allclose(msr["est_ext_jnt_trq"], jacp.T @ [1.0, 0.0, 0.0], atol=1e-5)
