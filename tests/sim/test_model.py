"""The MJCF models: they load, match the DH kinematics and give sane gravity torques."""
from __future__ import annotations

import mujoco
import numpy as np
import pytest

from drivers.fri.codec import frame_to_matrix, matrix_to_frame
from sim.arm_scene import MODELS_DIR, SCENES
from sim.kinematics import (
    DH_ALPHA_RAD,
    DH_D_M,
    JOINT_LIMITS_RAD,
    KinematicsError,
    dh_flange_pose,
    dh_transform,
)

GAZ_2016_LINK_MASSES_KG = [4.19, 4.30, 3.66, 2.38, 1.70, 0.40, 0.65]
LINKS = [f"link{i}" for i in range(1, 8)]
G = 9.81


@pytest.fixture(scope="module")
def model() -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_path(str(MODELS_DIR / SCENES["planing"]))


@pytest.mark.parametrize("scene", sorted(SCENES))
def test_scene_loads_with_seven_limited_joints_and_tool(scene):
    m = mujoco.MjModel.from_xml_path(str(MODELS_DIR / SCENES[scene]))
    assert m.nq == m.nv == 7
    assert np.all(m.jnt_limited == 1)
    np.testing.assert_allclose(m.jnt_range[:, 1], JOINT_LIMITS_RAD, atol=1e-9)
    np.testing.assert_allclose(m.jnt_range[:, 0], -JOINT_LIMITS_RAD, atol=1e-9)
    for name in ("tcp", "ft_site", "knob", "handle", "flange"):
        assert mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, name) >= 0, name
    assert m.key("home").id >= 0
    has_board = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "board") >= 0
    assert has_board == (scene == "planing")


def test_link_masses_are_gaz_2016_and_inertias_physical(model):
    masses = [model.body_mass[model.body(name).id] for name in LINKS]
    np.testing.assert_allclose(masses, GAZ_2016_LINK_MASSES_KG)
    for body in range(1, model.nbody):
        principal = model.body_inertia[body]
        assert np.all(principal > 0), model.body(body).name
        a, b, c = principal
        assert a + b >= c and b + c >= a and a + c >= b, model.body(body).name


def test_plane_mass_and_board_size(model):
    plane = model.body_subtreemass[model.body("hand_plane").id]
    assert 1.2 <= plane <= 2.0  # a No. 4 smoothing plane
    board = model.geom("board")
    np.testing.assert_allclose(2 * model.geom_size[board.id], [0.26, 0.58, 0.03])


def test_mjcf_flange_matches_closed_form_dh_product(model):
    data = mujoco.MjData(model)
    flange = model.site("flange").id
    rng = np.random.default_rng(7)
    for _ in range(8):
        q = rng.uniform(-JOINT_LIMITS_RAD, JOINT_LIMITS_RAD)
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        expected = dh_flange_pose(q)
        np.testing.assert_allclose(data.site_xpos[flange], expected[:3, 3], atol=1e-6)
        np.testing.assert_allclose(data.site_xmat[flange].reshape(3, 3), expected[:3, :3], atol=1e-9)


def test_stretched_up_flange_height_is_sum_of_link_lengths():
    pose = dh_flange_pose(np.zeros(7))
    np.testing.assert_allclose(pose[:3, 3], [0.0, 0.0, 1.1785], atol=1e-12)
    np.testing.assert_allclose(pose[:3, :3], np.eye(3), atol=1e-12)


def _gravity_torques_from_dh(model: mujoco.MjModel, q: np.ndarray) -> np.ndarray:
    """Holding torques from the DH chain: tau_j = -z_j . sum_i (c_i - o_j) x m_i g."""
    frames = [np.eye(4)]
    for qi, di, ai in zip(q, DH_D_M, DH_ALPHA_RAD):
        frames.append(frames[-1] @ dh_transform(qi, di, ai))
    # Body of link i (1-based) is DH frame i-1 rotated by q_i: same origin and z.
    data = mujoco.MjData(model)
    data.qpos[:] = q
    mujoco.mj_kinematics(model, data)
    weight = np.array([0.0, 0.0, -G])
    tau = np.zeros(7)
    for j in range(7):
        origin, axis = frames[j][:3, 3], frames[j][:3, 2]
        for body in range(model.nbody):
            if not _is_below(model, body, j):
                continue
            moment = np.cross(data.xipos[body] - origin, model.body_mass[body] * weight)
            tau[j] -= axis @ moment
    return tau


def _is_below(model: mujoco.MjModel, body: int, joint: int) -> bool:
    """True if ``body`` moves with ``joint`` (is in the subtree of the joint's body)."""
    joint_body = model.jnt_bodyid[joint]
    while body > 0:
        if body == joint_body:
            return True
        body = model.body_parentid[body]
    return False


@pytest.mark.parametrize(
    "q",
    [
        np.zeros(7),
        np.array([0.0, np.pi / 2, 0.0, 0.0, 0.0, 0.0, 0.0]),
        np.array([0.3, -0.875278, 0.2, 1.593935, -0.4, -0.67238, 0.5]),
        np.array([-1.0, 0.7, 1.2, -1.1, 0.9, 1.3, -2.0]),
    ],
)
def test_gravity_torques_match_closed_form_and_mujoco_bias(model, q):
    data = mujoco.MjData(model)
    data.qpos[:] = q
    data.qvel[:] = 0.0
    mujoco.mj_forward(model, data)
    expected = _gravity_torques_from_dh(model, q)
    np.testing.assert_allclose(data.qfrc_bias, expected, atol=1e-9)


def test_gravity_at_stretched_up_pose_vanishes_and_horizontal_arm_is_total_moment(model):
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    np.testing.assert_allclose(data.qfrc_bias, 0.0, atol=1e-9)

    # Arm horizontal (A2 = 90 deg, A2's axis is the base -y axis): A2 holds
    # every mass below it on its horizontal lever arm along x.
    data.qpos[:] = [0.0, np.pi / 2, 0.0, 0.0, 0.0, 0.0, 0.0]
    mujoco.mj_forward(model, data)
    np.testing.assert_allclose(data.xaxis[1], [0.0, -1.0, 0.0], atol=1e-12)
    shoulder = data.xanchor[1]
    moving = [b for b in range(model.nbody) if _is_below(model, b, 1)]
    lever_x = np.array([data.xipos[b][0] - shoulder[0] for b in moving])
    assert np.all(lever_x < 0)  # positive A2 leans the arm backwards (-x)
    moment = sum(model.body_mass[b] * G * -dx for b, dx in zip(moving, lever_x))
    assert 55.0 < moment < 80.0  # 15.4 kg (links 2-7 and tool) at a mean lever of 0.44 m
    # Holding a backward-leaning arm takes a torque that turns it forward: about
    # -y that is negative.
    assert data.qfrc_bias[1] == pytest.approx(-moment, rel=1e-12)


def test_fri_frame_round_trip_and_shape_errors():
    pose = dh_flange_pose(np.array([0.1, -0.4, 0.3, 1.2, -0.2, 0.5, 0.9]))
    frame = matrix_to_frame(pose)
    np.testing.assert_array_equal(frame[[3, 7, 11]], pose[:3, 3])  # [R|p] row-major
    np.testing.assert_array_equal(frame_to_matrix(frame), pose)
    with pytest.raises(ValueError, match="12 values"):
        frame_to_matrix(np.zeros(9))
    with pytest.raises(KinematicsError, match=r"shape \(7,\)"):
        dh_flange_pose(np.zeros(6))
