"""ArmPhysics: the emulated KRC's control laws, measurements, pushes and F/T sensor."""
from __future__ import annotations

import types

import mujoco
import numpy as np
import pytest

from sim.arm_physics import CART_IMP, JNT_IMP, POSITION, ArmPhysics, ArmPhysicsError
from drivers.fri.codec import CMD_DTYPE, MSR_DTYPE
from drivers.fri.codec import matrix_to_frame

G_WORLD = np.array([0.0, 0.0, -9.81])
HOME_Q = np.array([0.0, -0.875278, 0.0, 1.593935, 0.0, -0.67238, 0.0])

# The fields ArmPhysics reads, as float32 like the FRI command datagram.


@pytest.fixture(scope="module")
def arm() -> ArmPhysics:
    return ArmPhysics("planing")


@pytest.fixture(autouse=True)
def _fresh(arm):
    arm.reset()


def cart_command(pose: np.ndarray, stiffness=(4000, 4000, 4000, 300, 300, 300), force=(0, 0, 0, 0, 0, 0)):
    cmd = np.zeros((), CMD_DTYPE)
    cmd["cart_pos"] = matrix_to_frame(pose)
    cmd["cart_stiffness"] = stiffness
    cmd["cart_damping"] = 0.7
    cmd["add_tcp_ft"] = force
    return cmd


def joint_command(q, stiffness=500.0, damping=0.7):
    cmd = np.zeros((), CMD_DTYPE)
    cmd["jnt_pos"] = q
    cmd["jnt_stiffness"] = stiffness
    cmd["jnt_damping"] = damping
    return cmd


def run(arm: ArmPhysics, cmd, mode: int, seconds: float) -> None:
    for _ in range(round(seconds / arm.dt_s)):
        arm.step(cmd, mode)


def board_top_z(arm: ArmPhysics) -> float:
    board = arm.model.geom("board").id
    return float(arm.data.geom_xpos[board][2] + arm.model.geom_size[board][2])


def test_home_puts_the_sole_5_cm_above_the_board_and_parallel_to_it(arm):
    np.testing.assert_allclose(arm.q_rad, HOME_Q)
    pose = arm.tcp_pose()
    assert pose[2, 3] - board_top_z(arm) == pytest.approx(0.05, abs=1e-4)
    np.testing.assert_allclose(pose[:3, 2], [0, 0, 1], atol=1e-5)  # task z: from the board into the plane
    board = arm.model.geom("board").id
    centre = arm.data.geom_xpos[board]
    half = arm.model.geom_size[board]
    assert np.all(np.abs(pose[:2, 3] - centre[:2]) < half[:2])
    assert arm.sim_time_s == 0.0
    assert np.all(arm.qd_rad_s == 0.0)


def test_joint_position_mode_tracks_a_target():
    arm = ArmPhysics("bare")  # free space: this target would put the plane into the board
    target = HOME_Q + np.array([0.1, -0.1, 0.15, 0.1, -0.2, 0.2, 0.3])
    cmd = joint_command(target)
    run(arm, cmd, POSITION, 1.0)
    np.testing.assert_allclose(arm.q_rad, target, atol=2e-4)
    assert np.abs(arm.qd_rad_s).max() < 1e-3
    assert arm.sim_time_s == pytest.approx(1.0)


def test_joint_impedance_deflects_by_added_torque_over_stiffness(arm):
    cmd = joint_command(HOME_Q, stiffness=400.0)
    cmd["add_jnt_trq"] = [0, 0, 0, 0, 0, 4.0, 0]
    run(arm, cmd, JNT_IMP, 1.5)
    deflection = arm.q_rad - HOME_Q
    # frictionloss 0.05 Nm on 400 Nm/rad bounds the static error by 1.25e-4 rad
    assert deflection[5] == pytest.approx(4.0 / 400.0, abs=2e-4)
    np.testing.assert_allclose(np.delete(deflection, 5), 0.0, atol=2e-4)


def test_cartesian_impedance_holds_the_pose_within_1_mm(arm):
    home = arm.tcp_pose()
    cmd = cart_command(home)
    worst = 0.0
    for _ in range(2000):
        arm.step(cmd, CART_IMP)
        worst = max(worst, np.linalg.norm(arm.tcp_pose()[:3, 3] - home[:3, 3]))
    assert worst < 1e-3
    np.testing.assert_allclose(arm.tcp_pose()[:3, :3], home[:3, :3], atol=1e-3)


def test_cartesian_impedance_reaches_a_new_pose(arm):
    target = arm.tcp_pose()
    target[:3, 3] += [0.03, -0.05, 0.04]
    rz = np.array([[np.cos(0.2), -np.sin(0.2), 0], [np.sin(0.2), np.cos(0.2), 0], [0, 0, 1]])
    target[:3, :3] = rz
    run(arm, cart_command(target), CART_IMP, 1.5)
    np.testing.assert_allclose(arm.tcp_pose()[:3, 3], target[:3, 3], atol=1e-3)
    np.testing.assert_allclose(arm.tcp_pose()[:3, :3], rz, atol=2e-3)


def test_cartesian_stiffness_is_force_over_displacement(arm):
    home = arm.tcp_pose()
    # A push in base x at the tcp; at home the task frame is the base frame.
    arm.apply_external_wrench("tcp", [20.0, 0.0, 0.0])
    run(arm, cart_command(home, stiffness=(4000, 2000, 4000, 300, 300, 300)), CART_IMP, 1.5)
    shift = arm.tcp_pose()[:3, 3] - home[:3, 3]
    assert shift[0] == pytest.approx(20.0 / 4000.0, rel=0.05)
    assert abs(shift[1]) < 2e-4 and abs(shift[2]) < 2e-4


def test_pressing_with_20_n_along_task_minus_z_gives_20_n_on_the_board(arm):
    home = arm.tcp_pose()
    cmd = cart_command(home, stiffness=(4000, 4000, 0, 300, 300, 300), force=(0, 0, -20.0, 0, 0, 0))
    assert arm.contact_normal_force_n() == 0.0
    run(arm, cmd, CART_IMP, 2.0)
    forces = []
    for _ in range(500):
        arm.step(cmd, CART_IMP)
        forces.append(arm.contact_normal_force_n())
    assert np.mean(forces) == pytest.approx(20.0, rel=0.10)
    assert np.ptp(forces) < 2.0
    assert arm.tcp_pose()[2, 3] == pytest.approx(board_top_z(arm), abs=2e-3)  # sole on the board
    msr = np.zeros((), MSR_DTYPE)
    arm.fill_measurement(msr)
    # The board pushes the robot back: +Fz in the task frame.
    assert msr["est_ext_tcp_ft"][2] == pytest.approx(20.0, rel=0.10)


def test_teach_mode_push_moves_the_arm_and_it_stays_after_release(arm):
    home = arm.tcp_pose()
    cmd = cart_command(home, stiffness=(0, 0, 0, 0, 0, 0))
    run(arm, cmd, CART_IMP, 0.2)
    assert np.linalg.norm(arm.tcp_pose()[:3, 3] - home[:3, 3]) < 1e-3  # gravity compensated
    arm.apply_external_wrench("handle", [0.0, 15.0, 0.0])
    run(arm, cmd, CART_IMP, 0.5)
    arm.clear_external_wrench()
    run(arm, cmd, CART_IMP, 0.5)
    released = arm.tcp_pose()[:3, 3]
    assert np.linalg.norm(released - home[:3, 3]) > 0.02
    run(arm, cmd, CART_IMP, 1.0)
    assert np.linalg.norm(arm.tcp_pose()[:3, 3] - released) < 3e-3


def test_pushes_at_two_sites_add_and_clear_one_by_one(arm):
    cmd = cart_command(arm.tcp_pose())
    arm.apply_external_wrench("knob", [0.0, 0.0, -10.0])
    arm.apply_external_wrench("handle", [0.0, 0.0, -10.0])
    arm.step(cmd, CART_IMP)
    both = np.zeros((), MSR_DTYPE)
    arm.fill_measurement(both)
    arm.clear_external_wrench("knob")
    arm.step(cmd, CART_IMP)
    one = np.zeros((), MSR_DTYPE)
    arm.fill_measurement(one)
    assert both["est_ext_tcp_ft"][2] == pytest.approx(-20.0, abs=0.05)
    assert one["est_ext_tcp_ft"][2] == pytest.approx(-10.0, abs=0.05)


def test_external_joint_torques_are_jacobian_transpose_of_the_push(arm):
    force, torque = np.array([5.0, -8.0, 12.0]), np.array([0.3, 0.0, -0.2])
    arm.apply_external_wrench("knob", force, torque)
    site = arm.model.site("knob").id
    jacp, jacr = np.zeros((3, 7)), np.zeros((3, 7))
    mujoco.mj_jacSite(arm.model, arm.data, jacp, jacr, site)
    msr = np.zeros((), MSR_DTYPE)
    arm.fill_measurement(msr)
    np.testing.assert_allclose(msr["est_ext_jnt_trq"], jacp.T @ force + jacr.T @ torque, atol=1e-4)


def test_measurement_fields(arm):
    q = HOME_Q + np.array([0.1, 0.1, -0.1, 0.1, 0.1, 0.1, 0.1])  # plane in the air
    arm.reset(q)
    assert arm.data.ncon == 0
    msr = np.zeros((), MSR_DTYPE)
    arm.fill_measurement(msr)
    np.testing.assert_allclose(msr["msr_jnt_pos"], q, atol=1e-6)
    np.testing.assert_allclose(msr["msr_cart_pos"], matrix_to_frame(arm.forward_kinematics(q)), atol=1e-6)
    jacp, jacr = np.zeros((3, 7)), np.zeros((3, 7))
    mujoco.mj_jacSite(arm.model, arm.data, jacp, jacr, arm.model.site("tcp").id)
    jac = msr["jacobian"].reshape(6, 7)
    np.testing.assert_allclose(jac[:3], jacp, atol=1e-6)
    np.testing.assert_allclose(jac[3:], jacr[::-1], atol=1e-6)  # rows RZ, RY, RX
    mass = msr["mass_matrix"].reshape(7, 7)
    np.testing.assert_allclose(mass, mass.T, atol=1e-6)
    assert np.linalg.eigvalsh(mass.astype(float)).min() > 0.04  # armature 0.05 on each joint
    # At rest the bias force is gravity alone, and reset holds the arm with it.
    np.testing.assert_allclose(msr["gravity"], arm.data.qfrc_bias, atol=1e-5)
    np.testing.assert_allclose(msr["msr_jnt_trq"], arm.data.qfrc_bias, atol=1e-5)
    np.testing.assert_allclose(msr["est_ext_jnt_trq"], 0.0, atol=1e-9)


def test_sensor_reads_the_tool_weight_in_the_sensor_frame_at_rest(arm):
    mass, com = arm.tool_mass_kg(), arm.tool_com_sensor_m()
    assert 1.4 < mass < 1.7
    assert 0.05 < np.linalg.norm(com) < 0.1  # below the sensor, inside the plane
    tilted = HOME_Q + np.array([0.3, 0.2, -0.4, 0.3, 0.6, -0.5, 0.9])
    for q in (HOME_Q, tilted):
        arm.reset(q)
        run(arm, joint_command(q), POSITION, 0.5)
        weight = mass * arm.sensor_rotation().T @ G_WORLD
        wrench = arm.sensor_wrench()
        np.testing.assert_allclose(wrench[:3], weight, atol=5e-3)
        np.testing.assert_allclose(wrench[3:], np.cross(com, weight), atol=5e-4)


def test_sensor_sees_the_board_but_not_a_push_on_the_handle(arm):
    home = arm.tcp_pose()
    at_rest = arm.sensor_wrench()
    mass, com = arm.tool_mass_kg(), arm.tool_com_sensor_m()
    arm.apply_external_wrench("handle", [0.0, 0.0, -30.0])
    run(arm, cart_command(home), CART_IMP, 0.5)
    assert np.linalg.norm(arm.tcp_pose()[:3, 3] - home[:3, 3]) > 2e-3  # the push did move the arm
    weight = mass * arm.sensor_rotation().T @ G_WORLD  # the arm tilted a little
    np.testing.assert_allclose(arm.sensor_wrench()[:3], weight, atol=5e-3)
    np.testing.assert_allclose(arm.sensor_wrench()[3:], np.cross(com, weight), atol=5e-4)
    arm.clear_external_wrench()
    arm.reset()
    cmd = cart_command(home, stiffness=(4000, 4000, 0, 300, 300, 300), force=(0, 0, -20.0, 0, 0, 0))
    run(arm, cmd, CART_IMP, 2.0)
    # The board's push up on the sole reaches the sensor through the plane.
    change_world = arm.sensor_rotation() @ (arm.sensor_wrench()[:3] - at_rest[:3])
    assert change_world[2] == pytest.approx(arm.contact_normal_force_n(), abs=0.3)
    assert change_world[2] == pytest.approx(20.0, rel=0.1)


def test_sensor_frame_is_fixed_in_the_flange(arm):
    first = arm.sensor_in_flange()
    arm.reset(HOME_Q + 0.3)
    np.testing.assert_allclose(arm.sensor_in_flange(), first, atol=1e-9)
    np.testing.assert_allclose(first[:3, 3], [0, 0, 0.0208], atol=1e-9)  # plate 12 mm + 8.8 mm into the sensor
    np.testing.assert_allclose(first[:3, :3], np.eye(3), atol=1e-9)


def test_forward_and_inverse_kinematics_leave_the_live_state_alone(arm):
    q = HOME_Q + np.array([0.2, 0.1, -0.1, -0.2, 0.3, 0.1, -0.4])
    pose = arm.forward_kinematics(q)
    np.testing.assert_allclose(arm.tcp_pose(), arm.forward_kinematics(HOME_Q), atol=1e-12)
    solved = arm.inverse_kinematics(pose, q_start_rad=HOME_Q)
    np.testing.assert_allclose(arm.forward_kinematics(solved), pose, atol=1e-5)
    np.testing.assert_allclose(arm.q_rad, HOME_Q)


@pytest.mark.parametrize("kind", ["record", "mapping", "attributes"])
def test_commands_as_record_mapping_or_attributes_act_alike(kind):
    arm = ArmPhysics("bare")
    record = joint_command(HOME_Q + 0.05)
    fields = {name: np.array(record[name]) for name in CMD_DTYPE.names}
    cmd = {"record": record, "mapping": fields, "attributes": types.SimpleNamespace(**fields)}[kind]
    run(arm, cmd, JNT_IMP, 0.3)
    reference = ArmPhysics("bare")
    run(reference, record, JNT_IMP, 0.3)
    np.testing.assert_array_equal(arm.q_rad, reference.q_rad)


def test_bad_inputs_raise_clear_errors(arm):
    cmd = cart_command(arm.tcp_pose())
    with pytest.raises(ArmPhysicsError, match="unknown control mode"):
        arm.step(cmd, 7)
    with pytest.raises(ArmPhysicsError, match="jnt_pos"):
        arm.step({"jnt_pos": np.zeros(6)}, POSITION)
    with pytest.raises(ArmPhysicsError, match="no field 'add_jnt_trq'"):
        arm.step({"jnt_pos": np.zeros(7)}, JNT_IMP)
    bad = cart_command(arm.tcp_pose())
    bad["add_tcp_ft"][0] = np.nan
    with pytest.raises(ArmPhysicsError, match="non-finite"):
        arm.step(bad, CART_IMP)
    assert arm.sim_time_s == 0.0  # a rejected command does not advance time
    with pytest.raises(ArmPhysicsError, match="unknown site"):
        arm.apply_external_wrench("elbow", [1, 0, 0])
    with pytest.raises(ArmPhysicsError, match="A2 at 130.0 deg"):
        arm.reset(np.deg2rad([0, 130, 0, 0, 0, 0, 0]))
    with pytest.raises(ArmPhysicsError, match="unknown scene"):
        ArmPhysics("kitchen")


def test_stiffness_beyond_the_krc_range_is_clamped_and_stays_stable(arm):
    home = arm.tcp_pose()
    cmd = cart_command(home, stiffness=(1e7, 1e7, 1e7, 1e5, 1e5, 1e5))
    cmd["cart_damping"] = 5.0
    arm.apply_external_wrench("tcp", [25.0, 0.0, 0.0])
    run(arm, cmd, CART_IMP, 1.0)
    # Clamped to 5000 N/m: 25 N shifts the tcp by 5 mm, not by 2.5 um.
    assert arm.tcp_pose()[0, 3] - home[0, 3] == pytest.approx(25.0 / 5000.0, rel=0.05)
    assert np.abs(arm.qd_rad_s).max() < 1e-3


def test_a_blown_up_state_raises_instead_of_jumping_silently(arm):
    arm.data.qvel[:] = 1e12  # as if a previous step had exploded
    with pytest.raises(ArmPhysicsError, match="unstable"):
        arm.step(joint_command(HOME_Q), POSITION)
    arm.reset()
    run(arm, joint_command(HOME_Q), POSITION, 0.01)  # usable again after reset
    np.testing.assert_allclose(arm.q_rad, HOME_Q, atol=1e-6)


def test_scene_without_the_tool_is_rejected_by_name(tmp_path):
    chain = "".join(f'<body pos="0 0 0.1"><joint name="j{i}"/><geom size="0.02"/>' for i in range(7))
    scene = tmp_path / "arm_only.xml"
    scene.write_text(
        f'<mujoco><option cone="elliptic"/><worldbody>{chain}{"</body>" * 7}</worldbody></mujoco>'
    )
    with pytest.raises(ArmPhysicsError, match="lacks the site 'tcp'"):
        ArmPhysics(str(scene))
    broken = tmp_path / "broken.xml"
    broken.write_text("<mujoco><worldbody><bod")
    with pytest.raises(ArmPhysicsError, match="cannot load scene"):
        ArmPhysics(str(broken))


@pytest.mark.parametrize("press_n", [20.0, 250.0])
def test_a_planing_stroke_keeps_the_normal_force_steady_and_feels_coulomb_friction(arm, press_n):
    home = arm.tcp_pose()
    cmd = cart_command(home, stiffness=(4000, 4000, 0, 300, 300, 300), force=(0, 0, -press_n, 0, 0, 0))
    run(arm, cmd, CART_IMP, 1.0)
    at_rest_sensor = arm.sensor_wrench()
    forces, sensor_y = [], []
    target = home.copy()
    for i in range(1500):  # 0.1 m/s along the board (base +y)
        target[1, 3] = home[1, 3] + 1e-4 * i
        cmd["cart_pos"] = matrix_to_frame(target)
        arm.step(cmd, CART_IMP)
        if i >= 300:
            forces.append(arm.contact_normal_force_n())
            sensor_y.append((arm.sensor_rotation() @ (arm.sensor_wrench()[:3] - at_rest_sensor[:3]))[1])
    assert np.mean(forces) == pytest.approx(press_n, rel=0.05)
    assert np.ptp(forces) < 0.02 * press_n  # no hopping of the sole
    # The board drags the sole back (-y) with mu N, mu = 0.3 in the scene.
    assert np.mean(sensor_y) == pytest.approx(-0.3 * np.mean(forces), rel=0.05)
