"""The emulator's skill-task ball (sim/task_emulation.py) against the in-process tasks (sim/tasks)."""
from types import SimpleNamespace

import numpy as np
import pytest

from appliance.trials.skill_tasks import RolloutRequest, demonstration_dmp, new_physics, simulate
from sim.task_emulation import TaskEmulation, TaskEmulationError


class _RecordedArm:
    """The emulator's arm as the ball sees it: joints and joint velocities (7,), replayed from a trace."""

    def __init__(self, q0):
        self.data = SimpleNamespace(qpos=np.array(q0, dtype=float), qvel=np.zeros(7))
        self.sim_time_s = 0.0


def _drive(emulation: TaskEmulation, arm: _RecordedArm, trace) -> None:
    """One cycle per step of the in-process rollout, the arm at its state after each step (the
    ball steps one cycle behind: T + 1 cycles record T steps)."""
    emulation.before_cycle()
    for k in range(len(trace.times)):
        arm.data.qpos[:] = trace.q[k]
        arm.data.qvel[:] = trace.qd[k]
        emulation.before_cycle()


def _retrace(task, parameter, environment):
    request = RolloutRequest(task, demonstration_dmp(task).weights, parameter, environment, seed=3)
    trace, score = simulate(request, new_physics(task, environment))
    arm = _RecordedArm(trace.setpoints[0])
    emulation = TaskEmulation(arm)
    emulation.begin(task, parameter, environment, seed=3, duration_s=len(trace.times) * 0.001)
    _drive(emulation, arm, trace)
    assert not emulation.active  # the duration recorded, then it stopped
    ball = emulation.ball_trajectory()
    result = emulation.end()
    assert result["task"] == task and result["environment"] == environment
    return trace, score, np.linalg.norm(ball - trace.ball_position, axis=1), result


def test_the_ball_in_the_cup_on_a_recorded_arm_motion_retraces_the_in_process_rollout():
    # The arm is copied in (its motion given: the acceleration that took it from one state to the
    # next imposed) instead of stepped with the ball: measured 0.004 mm at most over the 4 s swing.
    trace, score, error_m, result = _retrace("ball-in-a-cup", 37.0, 2)
    assert error_m.max() < 1e-4
    assert result["reward"] == pytest.approx(score.reward, abs=1e-4) and result["success"] == score.success
    assert result["info"]["crossing_distance_m"] == pytest.approx(score.info["crossing_distance_m"], abs=1e-4)


def test_the_thrown_ball_on_a_recorded_arm_motion_flies_as_in_process():
    # The thrown ball rides the holder through a stiff contact, where MuJoCo's iterative solver
    # (warm-started from a different history here) leaves a fraction of a millimetre while the arm
    # swings (measured 0.48 mm at 1.0 s), 1.6 mm at 1.2 s (the 70 cm holder's throw rides longer
    # than the earlier short one's: 0.22 mm at its release at 0.6 s), 12 mm at most over the
    # flight; the rim crossing 3.5 mm apart, the reward 0.009.
    trace, score, error_m, result = _retrace("basketball", 180.0, 1)
    assert error_m[:1000].max() < 1.5e-3 and error_m.max() < 15e-3
    assert result["info"]["crossing_x_m"] == pytest.approx(score.info["crossing_x_m"], abs=10e-3)
    assert result["reward"] == pytest.approx(score.reward, abs=0.03) and result["success"] == score.success


def test_a_drag_change_reaches_the_emulated_ball():
    task, parameter = "basketball", 180.0
    request = RolloutRequest(task, demonstration_dmp(task).weights, parameter, 1, seed=0)
    trace, _ = simulate(request, new_physics(task, 1))
    landing = []
    for environment in (1, 5):
        arm = _RecordedArm(trace.setpoints[0])
        emulation = TaskEmulation(arm)
        emulation.begin(task, parameter, environment, seed=0, duration_s=2.0)
        _drive(emulation, arm, trace)
        landing.append(emulation.end()["info"]["crossing_x_m"])
    assert landing[1] < landing[0] - 0.01  # thicker air, shorter throw


def test_bad_task_requests_are_refused_with_the_reason():
    emulation = TaskEmulation(_RecordedArm(np.zeros(7)))
    for args, message in ((("darts",), "unknown task"), (("ball-in-a-cup", 37.0, 9), "environment must be 1-5"),
                          (("ball-in-a-cup", 300.0), "string length"), (("basketball", 20.0), "basket at"),
                          (("ball-in-a-cup", 37.0, 1, 0, 99.0), "duration_s")):
        with pytest.raises(TaskEmulationError, match=message):
            emulation.begin(*args)
    with pytest.raises(TaskEmulationError, match="no task rollout"):
        emulation.end()


def test_the_emulators_task_scene_starts_the_arm_at_the_tasks_rest_pose_and_serves_the_task_ops():
    from sim.emulator import Emulator, EmulatorConfig
    from sim.emulator.config import EmulatorError
    from sim.emulator.control_ops import serve_control_request
    from sim.task_emulation import home_q

    config = EmulatorConfig(scene="ball-in-a-cup", task_environment=3, control_port=0, ft_port=None, balance=False)
    with Emulator(config) as emulator:
        assert np.allclose(emulator.physics.q_rad, home_q("ball-in-a-cup"))
        state = serve_control_request(emulator, {"op": "task_begin", "seed": 1, "duration_s": 0.05})
        assert (state["task"], state["environment"], state["parameter"]) == ("ball-in-a-cup", 3, [37.0])
        for _ in range(60):
            emulator.task.before_cycle()
        result = serve_control_request(emulator, {"op": "task_end"})
        assert result["cycles"] == 50 and result["reward"] == 0.0 and not result["success"]  # still hanging
        assert result["info"]["final_height_m"] < -0.3
    with pytest.raises(EmulatorError, match="task environment"):
        EmulatorConfig(scene="basketball", task_environment=6)
