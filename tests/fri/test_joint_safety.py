"""The joint-trajectory check (drivers/fri/joint_safety.py) on closed-form trajectories that hit
each limit, the joint limits' configuration, and the kinematics the check uses."""
import mujoco
import numpy as np
import pytest

from drivers.fri.joint_safety import check_joint_trajectory
from drivers.fri.lwr_kinematics import flange_poses, flange_to_tcp
from drivers.fri.safety import (LWR_JOINT_ACCELERATION_DEG_S2, LWR_JOINT_SPEED_DEG_S, SafetyLimits,
                                TrajectoryRejected, clamp_joints)
from drivers.fri.trajectory import from_joint_samples, joint_move_duration_s, joint_point_to_point
from sim.kinematics import JOINT_MAX_TORQUE_NM, dh_flange_pose

HOME = np.array([0.0, 0.5, 0.0, -1.2, 0.0, 0.9, 0.0])  # TCP well inside the default workspace box
LIMITS = SafetyLimits()
NAMES = ("A1", "A2", "E1", "A3", "A4", "A5", "A6")


def sine(joint: int, amplitude_rad: float, frequency_hz: float, duration_s: float = 1.0, q0=HOME):
    """q_j(t) = q0_j + A (1 - cos(w t)), w = 2 pi f: speed A w sin(w t), acceleration A w^2 cos(w t)."""
    t = np.arange(int(round(duration_s / 0.001)) + 1) * 0.001
    q = np.tile(q0, (len(t), 1))
    q[:, joint] += amplitude_rad * (1.0 - np.cos(2 * np.pi * frequency_hz * t))
    return from_joint_samples(t, q)


def test_a_slow_move_inside_every_limit_passes():
    check_joint_trajectory(joint_point_to_point(HOME, HOME + 0.2, 2.0), LIMITS, start_joints=HOME)


@pytest.mark.parametrize("joint", range(7))
def test_each_joint_s_speed_limit_is_named_at_the_first_point_beyond_it(joint):
    w = 2 * np.pi * 0.5
    limit = np.deg2rad(LWR_JOINT_SPEED_DEG_S[joint])
    ok = sine(joint, 0.95 * limit / w, 0.5, 0.5)  # up to 5 % under the speed, far under the acceleration
    check_joint_trajectory(ok, LIMITS)
    with pytest.raises(TrajectoryRejected) as caught:
        check_joint_trajectory(sine(joint, 1.05 * limit / w, 0.5, 0.5), LIMITS)
    assert caught.value.limit == f"max joint speed {NAMES[joint]}"
    assert f"limit {LWR_JOINT_SPEED_DEG_S[joint]:g} deg/s" in str(caught.value)
    # the speed passes the limit first where 1.05 sin(w t) = 1: t = asin(1 / 1.05) / w
    assert caught.value.index == pytest.approx(np.arcsin(1 / 1.05) / w / 0.001, abs=2)


@pytest.mark.parametrize("joint", range(7))
def test_each_joint_s_acceleration_limit_is_named(joint):
    # fast and small: at w = 2.5 a_max / v_max the peak speed A w is under half the speed limit
    w = 2.5 * LWR_JOINT_ACCELERATION_DEG_S2[joint] / LWR_JOINT_SPEED_DEG_S[joint]
    limit = np.deg2rad(LWR_JOINT_ACCELERATION_DEG_S2[joint])
    period = 2 * np.pi / w
    # 10 % either side: the central differences at 1 kHz see up to 5 % less of the wrist's fast sines
    check_joint_trajectory(sine(joint, 0.9 * limit / w**2, 1 / period, period), LIMITS)
    with pytest.raises(TrajectoryRejected) as caught:
        check_joint_trajectory(sine(joint, 1.1 * limit / w**2, 1 / period, period), LIMITS)
    assert caught.value.limit == f"max joint acceleration {NAMES[joint]}"
    assert LWR_JOINT_ACCELERATION_DEG_S2[joint] < caught.value.value <= 1.1 * LWR_JOINT_ACCELERATION_DEG_S2[joint]


@pytest.mark.parametrize("joint", range(7))
def test_each_joint_s_range_is_named_with_its_side(joint):
    limits = SafetyLimits(joint_min_deg=[-10.0] * 7, joint_max_deg=[10.0] * 7, workspace_min_m=(-1.5, -1.5, -1.5),
                          workspace_max_m=(1.5, 1.5, 1.5))
    q0 = np.zeros(7)
    check_joint_trajectory(joint_point_to_point(q0, np.where(np.arange(7) == joint, np.deg2rad(9.9), 0.0), 1.0), limits)
    for goal_deg, side in ((10.5, "max"), (-10.5, "min")):
        goal = np.where(np.arange(7) == joint, np.deg2rad(goal_deg), 0.0)
        with pytest.raises(TrajectoryRejected) as caught:
            check_joint_trajectory(joint_point_to_point(q0, goal, 1.0), limits)
        assert caught.value.limit == f"joint {NAMES[joint]} {side}"
        assert abs(caught.value.value) == pytest.approx(10.0, abs=0.01)


def test_the_start_offset_and_the_time_base_and_the_numbers_are_checked():
    points = joint_point_to_point(HOME, HOME + 0.1, 1.0)
    with pytest.raises(TrajectoryRejected, match="start offset of joint A3"):
        check_joint_trajectory(points, LIMITS, start_joints=HOME + np.array([0, 0, 0, 0.05, 0, 0, 0]))
    bad = points.copy()
    bad["jnt_pos"][10, 2] = np.nan
    with pytest.raises(TrajectoryRejected, match="finite jnt_pos"):
        check_joint_trajectory(bad, LIMITS)
    bad = points.copy()
    bad["t_s"][5] = bad["t_s"][4]
    with pytest.raises(TrajectoryRejected, match="increasing time"):
        check_joint_trajectory(bad, LIMITS)


def test_the_workspace_is_checked_on_the_forward_kinematics_of_the_tcp():
    # A2 tips the stretched arm over: the flange at 1.1005 m radius sinks below the table (z < 0)
    q0 = np.zeros(7)
    tip = joint_point_to_point(q0, np.array([0, 2.05, 0, 0, 0, 0, 0]), 3.0)
    z = flange_poses(tip["jnt_pos"])[:, 2, 3]
    first_below = int(np.flatnonzero(z < 0.0)[0])
    with pytest.raises(TrajectoryRejected) as caught:
        check_joint_trajectory(tip, LIMITS)
    assert caught.value.limit == "workspace z min (forward kinematics)" and caught.value.index == first_below
    # a TCP 0.5 m beyond the flange reaches out of the box at the home pose already
    tcp = np.eye(4)
    tcp[2, 3] = 0.5
    home = joint_point_to_point(HOME, HOME, 0.01)
    check_joint_trajectory(home, LIMITS)
    half = float(np.abs((flange_poses(HOME)[0] @ tcp)[:3, 3]).max()) - 0.05
    limits = SafetyLimits(workspace_min_m=(-half,) * 3, workspace_max_m=(half,) * 3)
    with pytest.raises(TrajectoryRejected, match="forward kinematics"):
        check_joint_trajectory(home, limits, flange_to_tcp=tcp)


def test_the_drivers_kinematics_agree_with_the_emulator_s_and_recover_the_tcp_offset():
    rng = np.random.default_rng(1)
    q = rng.uniform(-2, 2, (20, 7))
    assert np.allclose(flange_poses(q), [dh_flange_pose(qi) for qi in q], atol=1e-12)
    tcp = np.eye(4)
    tcp[:3, 3] = (0.01, -0.02, 0.15)
    reported = (flange_poses(q[0])[0] @ tcp)[:3, :].reshape(12)
    assert np.allclose(flange_to_tcp(q[0], reported), tcp, atol=1e-12)


def test_the_acceleration_ceilings_are_each_axis_s_torque_over_its_largest_inertia():
    from sim.tasks.scene import MODELS_DIR

    model = mujoco.MjModel.from_xml_path(str(MODELS_DIR / "lwr4plus.xml"))
    data = mujoco.MjData(model)
    rng = np.random.default_rng(0)
    worst = np.zeros(7)
    full = np.zeros((model.nv, model.nv))
    ranges = np.deg2rad([170, 120, 170, 120, 170, 120, 170])
    for q in [np.zeros(7)] + [rng.uniform(-1, 1, 7) * ranges for _ in range(400)]:
        data.qpos[:7] = q
        mujoco.mj_forward(model, data)
        mujoco.mj_fullM(model, data, full)
        worst = np.maximum(worst, np.diag(full)[:7])
    bound = np.rad2deg(JOINT_MAX_TORQUE_NM / worst)
    assert np.all(np.asarray(LWR_JOINT_ACCELERATION_DEG_S2) <= bound)
    assert np.all(np.asarray(LWR_JOINT_ACCELERATION_DEG_S2) >= 0.9 * bound)


def test_joint_limits_are_configurable_below_the_lwr_s_own_and_refused_beyond():
    assert SafetyLimits(max_joint_speed_deg_s=[50] * 7).max_joint_speed_deg_s == (50.0,) * 7
    with pytest.raises(ValueError, match="max_joint_speed_deg_s of A3 = 130 exceeds 128"):
        SafetyLimits(max_joint_speed_deg_s=[110, 110, 128, 130, 204, 184, 184])
    with pytest.raises(ValueError, match="joint_max_deg of A2 = 121 exceeds 120"):
        SafetyLimits(joint_max_deg=[170, 121, 170, 120, 170, 120, 170])
    with pytest.raises(ValueError, match="joint_min_deg of A1 = -171 is below -170"):
        SafetyLimits(joint_min_deg=[-171, -120, -170, -120, -170, -120, -170])
    with pytest.raises(ValueError, match="max_joint_acceleration_deg_s2 of A1 = 2300 exceeds 2200"):
        SafetyLimits(max_joint_acceleration_deg_s2=[2300, 2200, 5400, 5400, 53000, 20000, 36000])
    with pytest.raises(ValueError, match="7 numbers"):
        SafetyLimits(max_joint_speed_deg_s=[100] * 6)


def test_the_per_cycle_clamp_and_the_move_duration():
    q = np.deg2rad([171.0, 0, 0, -125.0, 0, 0, 0])
    assert clamp_joints(q, LIMITS.joint_range_rad)
    assert np.allclose(np.rad2deg(q), [170, 0, 0, -120, 0, 0, 0])
    assert not clamp_joints(q, LIMITS.joint_range_rad)
    goal = HOME + np.array([0, 0, 0, 1.0, 0, 0, 0])
    duration = joint_move_duration_s(HOME, goal, LIMITS.max_joint_speed_rad_s, np.deg2rad(LWR_JOINT_ACCELERATION_DEG_S2))
    assert duration == pytest.approx(1.875 * 1.0 / np.deg2rad(128.0))
    check_joint_trajectory(joint_point_to_point(HOME, goal, duration * 1.01), LIMITS)
