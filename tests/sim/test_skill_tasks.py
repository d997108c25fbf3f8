"""The ball-in-a-cup and basketball tasks: reward and success on hand-built ball trajectories,
the string constraint, drag, determinism, the arm's tracking and the scripted demonstrations."""
from __future__ import annotations

import numpy as np
import pytest

from appliance.trials.skill_tasks import RolloutRequest, SkillTask, demonstration_dmp, run_batch, simulate
from sim.kinematics import dh_flange_pose
from sim.tasks import ball_in_cup, basketball
from sim.tasks.scene import SceneError

DT = ball_in_cup.TIMESTEP_S


def _cup_frame(n):
    rim = np.tile([0.0, 0.4, 0.865], (n, 1))
    axis = np.tile([0.0, 0.0, 1.0], (n, 1))
    return rim, axis


def test_reward_at_the_downward_rim_crossing_is_exp_minus_alpha_d_squared():
    # ball rises 10 cm above the rim plane and comes down 3 cm off the rim centre
    n = 1000
    t = np.arange(n) * DT
    rim, axis = _cup_frame(n)
    height = 0.10 * np.sin(np.pi * t / 0.8)            # above the rim for 0 < t < 0.8 s, then below
    offset = 0.03
    ball = rim + np.column_stack([np.full(n, offset), np.zeros(n), height])
    result = ball_in_cup.score(ball, rim, axis)
    assert result.reward == pytest.approx(np.exp(-100 * offset ** 2), rel=1e-9)
    assert result.info["crossing_time_s"] == pytest.approx(0.8, abs=2 * DT)
    assert not result.success                           # it ends 10 cm below the rim, outside the cup


def test_reward_is_zero_when_the_ball_never_rises_above_the_rim():
    n = 500
    rim, axis = _cup_frame(n)
    ball = rim + np.column_stack([np.zeros(n), np.zeros(n), -0.3 + 0.29 * np.sin(np.linspace(0, np.pi, n))])
    result = ball_in_cup.score(ball, rim, axis)
    assert result.reward == 0.0 and not result.success
    assert result.info["max_height_above_rim_m"] == pytest.approx(-0.01, abs=1e-4)


def test_success_needs_the_ball_resting_inside_the_cup():
    n = 1000
    rim, axis = _cup_frame(n)
    height = np.where(np.arange(n) < 400, 0.05, -0.06)  # drops in at 0.4 s, then sits 6 cm below the rim
    inside = rim + np.column_stack([np.full(n, 0.01), np.zeros(n), height])
    result = ball_in_cup.score(inside, rim, axis)
    assert result.success and result.reward == pytest.approx(np.exp(-100 * 0.01 ** 2))
    beside = rim + np.column_stack([np.full(n, 0.06), np.zeros(n), height])   # 6 cm off axis: outside the wall
    assert not ball_in_cup.score(beside, rim, axis).success


def test_basketball_reward_and_success_at_the_rim_plane():
    n = 1500
    t = np.arange(n) * DT
    rim = np.array([1.8, 0.0, 0.0])
    # a parabola through (1.8 + miss, 0, 0) going down
    for miss, through in ((0.05, True), (0.12, False), (-0.4, False)):
        x = 0.2 + (1.6 + miss) * t / 1.0
        z = 1.0 + 3.9 * t - 4.9 * t ** 2                # crosses z = 0 downward at t = 1.0 s
        result = basketball.score(np.column_stack([x, np.zeros(n), z]), rim)
        assert result.info["crossing_time_s"] == pytest.approx(1.0, abs=2 * DT)
        assert result.info["crossing_distance_m"] == pytest.approx(abs(miss), abs=3e-3)
        assert result.reward == pytest.approx(np.exp(-10 * miss ** 2), rel=0.02)
        assert result.success is through
    never_down = np.column_stack([np.full(n, 0.2), np.zeros(n), np.full(n, 1.0)])
    assert basketball.score(never_down, rim).reward == 0.0


def test_cup_inverse_kinematics_agrees_with_the_dh_model():
    yz = np.array([ball_in_cup.HOME_CUP_YZ_M, [0.3, 0.7], [0.55, 0.8]])
    for point, q in zip(yz, ball_in_cup.cup_joint_angles(yz)):
        pose = dh_flange_pose(q)
        np.testing.assert_allclose(pose[:3, 3], [0.0, point[0], point[1]], atol=1e-9)
        np.testing.assert_allclose(pose[:3, 2], [0.0, 0.0, 1.0], atol=1e-9)   # cup upright
    with pytest.raises(SceneError, match="out of the arm's reach"):
        ball_in_cup.cup_joint_angles(np.array([[1.2, 0.75]]))


def test_the_arm_holds_still_and_the_ball_hangs_on_the_string():
    scene = ball_in_cup.BallInCupPhysics(1)
    trace = scene.simulate(np.tile(ball_in_cup.HOME_CUP_YZ_M, (10, 1)), 0.37)
    assert np.abs(trace.q - trace.setpoints).max() < 1e-4          # gravity compensated, PD holds
    drop = trace.rim_position[-1] - trace.ball_position[-1]
    assert drop[2] == pytest.approx(0.37 + ball_in_cup.CUP_RIM_Z_M - ball_in_cup.CUP_BOTTOM_Z_M, abs=2e-3)


@pytest.mark.parametrize("length_cm", [29, 37, 43])
def test_the_string_never_stretches_more_than_one_percent_and_goes_slack(length_cm):
    # the imitated swing at three lengths, and a violent jerk of the cup
    trace, _ = simulate(RolloutRequest("ball-in-a-cup", demonstration_dmp("ball-in-a-cup").weights,
                                       float(length_cm), 1, 0))
    ratio = trace.string_length / trace.string_rest_length_m
    assert ratio.max() < 1.01
    t = np.arange(0, 1.0, DT)
    jerk = np.column_stack([0.40 + 0.0 * t, 0.75 - 0.12 * np.clip((t - 0.5) / 0.05, 0, 1)])   # drop 12 cm in 50 ms
    jerk[:, 1] += 0.12 * np.clip((t - 0.7) / 0.05, 0, 1)                                     # and snap back up
    jerked = ball_in_cup.BallInCupPhysics(1).simulate(jerk, length_cm / 100.0)
    jerk_ratio = jerked.string_length / jerked.string_rest_length_m
    assert jerk_ratio.max() < 1.01
    assert jerk_ratio.min() < 0.9            # slack while the cup drops faster than the ball falls


def test_a_thrown_ball_lands_measurably_shorter_in_dense_air():
    w = demonstration_dmp("basketball").weights
    landing = {env: simulate(RolloutRequest("basketball", w, 180.0, env, 0))[1].info["crossing_x_m"] for env in (1, 5)}
    assert landing[1] - landing[5] > 0.10        # 7.0 vs 1.2 kg/m^3: > 10 cm shorter (measured ~30 cm)
    no_air = basketball.BasketballPhysics(density_kg_m3=0.0)
    vacuum = no_air.score(no_air.simulate(_throw_path(), 1.8)).info["crossing_x_m"]
    assert vacuum > landing[1]                   # even ordinary air shortens the throw


def _throw_path():
    from appliance.trials.skill_tasks import policy_path
    return policy_path("basketball", demonstration_dmp("basketball").weights)


def test_rollouts_are_deterministic_given_weights_parameter_environment_and_seed():
    w = demonstration_dmp("ball-in-a-cup").weights
    request = RolloutRequest("ball-in-a-cup", w, 36.0, 2, 7)
    first, _ = simulate(request)
    second, _ = simulate(request)
    np.testing.assert_array_equal(first.ball_position, second.ball_position)
    np.testing.assert_array_equal(first.q, second.q)
    other_seed, _ = simulate(RolloutRequest("ball-in-a-cup", w, 36.0, 2, 8))
    assert not np.array_equal(other_seed.ball_position, first.ball_position)   # the seed draws the ball's jitter
    batch = run_batch([RolloutRequest("basketball", demonstration_dmp("basketball").weights, 150.0, 3, 1), request])
    assert batch[1] == run_batch([request])[0]       # a batch's results do not depend on its order


def test_imitated_demonstrations_need_policy_search_at_the_thesis_start_parameters():
    swing = SkillTask("ball-in-a-cup", 1).rollout(demonstration_dmp("ball-in-a-cup").weights, 37.0)
    assert swing.info["max_height_above_rim_m"] > 0.02 and 0.0 < swing.reward < 0.9 and not swing.success
    throw = SkillTask("basketball", 1).rollout(demonstration_dmp("basketball").weights, 180.0)
    assert 0.05 < throw.reward < 0.9 and not throw.success


def test_a_motion_out_of_reach_is_refused_not_run():
    w = demonstration_dmp("ball-in-a-cup").weights * 0.0
    w[0, 5] = 5e4                                 # a huge y excursion
    result = run_batch([RolloutRequest("ball-in-a-cup", w, 37.0, 1, 0)])[0]
    assert result.reward == 0.0 and not result.success and "reach" in result.info["refused"]


def test_a_rollout_replays_to_an_mcap_file_foxglove_and_ros2_readers_decode(tmp_path):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    from appliance.trials.rollout_replay import BALL_POSE, JOINT_STATES, TOOL_POSE, write_rollout_mcap

    request = RolloutRequest("ball-in-a-cup", demonstration_dmp("ball-in-a-cup").weights, 37.0, 1, 3)
    path = write_rollout_mcap(tmp_path / "rollout.mcap", request, start_time_ns=1_700_000_000_000_000_000)
    trace, result = simulate(request)
    with open(path, "rb") as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        metadata = {m.name: m.metadata for m in reader.iter_metadata()}
        balls, joints, tools = [], [], 0
        for _, channel, _, message in reader.iter_decoded_messages():
            if channel.topic == BALL_POSE:
                balls.append([message.pose.position.x, message.pose.position.y, message.pose.position.z])
            elif channel.topic == JOINT_STATES:
                joints.append(list(message.position))
            elif channel.topic == TOOL_POSE:
                tools += 1
    np.testing.assert_array_equal(np.array(balls), trace.ball_position)
    np.testing.assert_array_equal(np.array(joints), trace.q)
    assert tools == len(trace.times) == 4000
    assert metadata["rollout"]["task"] == "ball-in-a-cup" and metadata["rollout"]["seed"] == "3"
    assert float(metadata["rollout"]["reward"]) == result.reward


def test_the_basket_height_is_the_second_task_parameter():
    w = demonstration_dmp("basketball").weights
    level = simulate(RolloutRequest("basketball", w, 180.0, 1, 0))[1].info
    raised = simulate(RolloutRequest("basketball", w, (180.0, 30.0), 1, 0))[1].info
    assert raised["crossing_time_s"] < level["crossing_time_s"]        # a higher rim plane is crossed earlier
    assert raised["crossing_x_m"] < level["crossing_x_m"]
    assert simulate(RolloutRequest("basketball", w, (180.0, 0.0), 1, 0))[1].info == level


def test_a_rollout_runs_the_same_in_a_worker_process_of_the_rollout_executor():
    import pickle

    from appliance.executor import RolloutRequest as ExecutorRequest
    from appliance.executor import TaskSpec
    from appliance.executor.processes import ProcessExecutor

    requests = [RolloutRequest("ball-in-a-cup", demonstration_dmp("ball-in-a-cup").weights, 36.0, 3, 11),
                RolloutRequest("basketball", demonstration_dmp("basketball").weights, 200.0, 4, 12, 2.5)]
    assert pickle.loads(pickle.dumps(requests[1])).density_kg_m3 == 2.5   # the trials' requests travel too
    specs = {task: TaskSpec("appliance.trials.skill_tasks:SkillTask", {"task": task, "environment": env})
             for task, env in (("ball-in-a-cup", 3), ("basketball", 4))}
    batch = [ExecutorRequest(0, specs["ball-in-a-cup"], requests[0].weights, 36.0, 11),
             ExecutorRequest(1, specs["basketball"], requests[1].weights, 200.0, 12)]
    executor = ProcessExecutor(1)
    try:
        remote = [r.outcome for r in executor.map(batch)]
    finally:
        executor.close()
    local = [SkillTask("ball-in-a-cup", 3).rollout(requests[0].weights, 36.0, seed=11),
             SkillTask("basketball", 4).rollout(requests[1].weights, 200.0, seed=12)]
    assert [(o.reward, o.success, o.info) for o in remote] == [(o.reward, o.success, o.info) for o in local]
    assert local[0].reward == run_batch([requests[0]])[0].reward       # the executor's seed is the rollout's


#: The demonstrations keep every axis within this share of the LWR's speed and acceleration limits.
DEMONSTRATION_MARGIN = 0.9


def _peak_speeds_deg_s(q: np.ndarray) -> np.ndarray:
    return np.abs(np.diff(np.rad2deg(q), axis=0)).max(axis=0) / DT


@pytest.mark.parametrize("task, parameter", [("ball-in-a-cup", 37.0), ("basketball", 180.0)])
def test_the_demonstrations_pass_the_links_own_check_with_a_margin(task, parameter):
    # the same check (drivers/fri/joint_safety.py) a target rollout passes before it moves on the robot
    import dataclasses

    from appliance.trials.skill_tasks import LWR_LIMITS, joint_trajectory, joint_limits_refusal
    from drivers.fri.safety import LWR_JOINT_NAMES

    q = joint_trajectory(RolloutRequest(task, demonstration_dmp(task).weights, parameter, 1, 0))
    margin = dataclasses.replace(
        LWR_LIMITS, max_joint_speed_deg_s=tuple(DEMONSTRATION_MARGIN * v for v in LWR_LIMITS.max_joint_speed_deg_s),
        max_joint_acceleration_deg_s2=tuple(DEMONSTRATION_MARGIN * v for v in LWR_LIMITS.max_joint_acceleration_deg_s2))
    assert joint_limits_refusal(q, margin) is None
    assert joint_limits_refusal(q) is None
    speeds = _peak_speeds_deg_s(q)
    print(task, "peak axis speeds:", ", ".join(f"{n} {v:.0f}/{limit:g}" for n, v, limit in
                                             zip(LWR_JOINT_NAMES, speeds, LWR_LIMITS.max_joint_speed_deg_s) if v > 0))
    assert np.all(speeds <= DEMONSTRATION_MARGIN * np.asarray(LWR_LIMITS.max_joint_speed_deg_s))


@pytest.mark.parametrize("task, seed", [("ball-in-a-cup", 1), ("basketball", 1)])
def test_the_power_optimised_initial_policy_succeeds_and_passes_the_links_check(task, seed):
    from appliance.learning.incremental import power_search
    from appliance.trials.skill_tasks import definition, joint_trajectory, joint_limits_refusal
    from appliance.trials.trial_runner import initial_exploration

    d, dmp = definition(task), demonstration_dmp(task)
    result = power_search(SkillTask(task, 1, seed=seed), d.start_parameter, dmp.weights.reshape(-1),
                          initial_exploration(task), 40, weights_shape=dmp.weights.shape, seed=seed)
    assert result.success
    weights = np.asarray(result.weights).reshape(dmp.weights.shape)
    q = joint_trajectory(RolloutRequest(task, weights, d.start_parameter, 1, 0))
    assert joint_limits_refusal(q) is None
    print(task, f"initial policy after {result.rollouts} rollouts, peak speed / limit:",
          np.round(_peak_speeds_deg_s(q) / _lwr_speeds(), 2))


def _lwr_speeds() -> np.ndarray:
    from appliance.trials.skill_tasks import LWR_LIMITS
    return np.asarray(LWR_LIMITS.max_joint_speed_deg_s)


def test_a_rollout_beyond_the_lwrs_axis_limits_is_refused_in_process_as_on_the_robot():
    from appliance.trials.skill_tasks import joint_trajectory, joint_limits_refusal

    request = RolloutRequest("ball-in-a-cup", demonstration_dmp("ball-in-a-cup").weights * 1.6, 37.0, 1, 0)
    result = run_batch([request])[0]
    assert result.reward == 0.0 and not result.success
    assert result.info["refused"].startswith("motion refused: trajectory rejected: ")
    assert "limit" in result.info["refused"] and "deg" in result.info["refused"]
    assert result.info["refused"] == joint_limits_refusal(joint_trajectory(request))   # the robot's words
    fast_throw = demonstration_dmp("basketball").weights * 2.0
    refused = run_batch([RolloutRequest("basketball", fast_throw, 180.0, 1, 0)])[0].info["refused"]
    assert "max joint speed A2" in refused and "limit 110 deg/s" in refused


def test_the_trial_command_warns_only_when_the_configured_limits_refuse_the_demonstration():
    import dataclasses

    from appliance.trials.robot_rollout import limits_refusal
    from appliance.trials.skill_tasks import LWR_LIMITS

    assert limits_refusal("ball-in-a-cup", LWR_LIMITS) == "" and limits_refusal("basketball", LWR_LIMITS) == ""
    slower = dataclasses.replace(LWR_LIMITS, max_joint_speed_deg_s=(110.0, 60.0, 128.0, 128.0, 204.0, 184.0, 184.0))
    warning = limits_refusal("basketball", slower)
    assert "refuse the basketball demonstration" in warning and "max joint speed A2" in warning
