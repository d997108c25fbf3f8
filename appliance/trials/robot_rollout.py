"""A transfer trial's target rollout executed on the robot over FRI (the emulator or a KRC).

The rollout's DMP gives the task's joint trajectory at 1 kHz (sim/tasks: the cup's planar
inverse kinematics, or the basketball's three moved joints with the rest at home) over the
task's whole rollout, exactly as in-process (skill_tasks.joint_trajectory). The link streams it as it is,
in the KRC's joint position control (drivers/fri: the joint stream, FRI POSITION), the control
law the in-process tasks model; the thesis moves the joints too.

One rollout, through the checked-motion module (appliance/motion.py) like every other motion:

1. the whole trajectory is checked against the safety limits first (drivers/fri/joint_safety.py:
   joint ranges, axis speeds and accelerations, the workspace on the forward kinematics of the
   TCP, whose offset from the flange is measured at the start: the reported pose against the
   kinematics at the measured joints); a refusal is a failed rollout (reward 0) with the axis
   and the limit named in ``info["refused"]``, and nothing moves;
2. on a real robot the operator confirms before anything moves (``confirm``);
3. a checked joint move (minimum jerk) to the trajectory's first joints, then the arm settles;
   on the emulator its task ball is armed (control op ``task_begin``, sim/task_emulation.py: the ball placed on
   the arm as it stands, in the target environment's air);
4. the trajectory is streamed and watched every cycle (the link's checks: a stopped link or
   a latched force stop ends it, the robot holding: a failed rollout with ``info["aborted"]``);
5. the outcome: the emulator scores the ball's flight with the in-process tasks' reward and
   success (``task_end``), or the operator enters it (appliance/trials/operator_outcome.py).
"""
from __future__ import annotations

import time
from typing import Callable

import numpy as np

from appliance import motion
from appliance.errors import UserError
from appliance.motion import CheckedMotion, MotionError, MotionRefused
from appliance.trials.skill_tasks import RolloutRequest, RolloutResult, demonstration_dmp, joint_trajectory
from drivers.fri.joint_safety import check_joint_trajectory
from drivers.fri.lwr_kinematics import flange_to_tcp
from drivers.fri.safety import TrajectoryRejected
from drivers.fri.trajectory import from_joint_samples, joint_move_duration_s, joint_point_to_point
from sim.control import EmulatorControlError
from sim.tasks.scene import SceneError

PERIOD_S = 0.001
#: The move to a rollout's start keeps every axis within this share of its speed and acceleration limits.
START_MOVE_SHARE = 0.5
START_MOVE_MIN_S = 1.0
Confirm = Callable[[RolloutRequest, int, str], None]


def joint_points(q: np.ndarray) -> np.ndarray:
    """SETPOINT_DTYPE points of joint trajectory q (T, 7) rad at 1 kHz, for the joint stream."""
    return from_joint_samples(np.arange(len(q)) * PERIOD_S, q)


def limits_refusal(task: str, limits) -> str:
    """Why the safety limits refuse the task's demonstrated motion (its joint trajectory, the
    workspace on the flange), or ""."""
    request = RolloutRequest(task, demonstration_dmp(task).weights, 0.0, 1, 0)
    try:
        check_joint_trajectory(joint_points(joint_trajectory(request)), limits)
    except TrajectoryRejected as exc:
        return (f"the safety limits refuse the {task} demonstration ({exc}): target rollouts like it fail "
                "without moving; the LWR 4+'s own axis speeds are 110, 110, 128, 128, 204, 184, 184 deg/s "
                "(A1 A2 E1 A3 A4 A5 A6; [limits] max_joint_speed_deg_s in appliance.toml may only lower them)")
    return ""


class RobotRollouts:
    """Target rollouts on the robot of a started appliance ``app``.

    ``judge``: "emulator" (the emulator's task ball scores it; needs ``app.emulation``) or
    "operator" (``confirm(request, seq, phase)`` before it moves, ``ask`` for the outcome after).
    """

    def __init__(self, app, judge: str = "emulator", confirm: Confirm | None = None,
                 ask: Callable[[RolloutRequest, int, str], RolloutResult] | None = None,
                 say: Callable[[str], None] | None = None):
        if judge == "emulator" and getattr(app, "emulation", None) is None:
            raise UserError("target emulator needs the emulator: set robot.hardware = \"emulator\" "
                            "(a real robot's rollouts are judged by the operator: --target operator)")
        if judge == "operator" and ask is None:
            raise UserError("target operator needs a way to ask the operator for the outcome")
        self.app = app
        self.judge = judge
        self.confirm = confirm
        self.ask = ask
        self.say = say or (lambda message: None)
        self.mover = CheckedMotion(app, say=self.say)
        self.executed_s = 0.0  # wall time spent on rollouts (rollouts/s of the target)

    def __call__(self, request: RolloutRequest, seq: int, phase: str) -> RolloutResult:
        started = time.perf_counter()
        try:
            return self._run(request, seq, phase)
        finally:
            self.executed_s += time.perf_counter() - started

    def _run(self, request: RolloutRequest, seq: int, phase: str) -> RolloutResult:
        try:
            q = joint_trajectory(request)
        except SceneError as exc:
            return RolloutResult(0.0, False, {"refused": str(exc)})
        points = joint_points(q)
        limits = self.app.client.limits
        q_now, tcp = self._measured_joints_and_tcp()
        try:  # the whole rollout against the limits before the arm even goes to its start
            check_joint_trajectory(points, limits, flange_to_tcp=tcp)
        except TrajectoryRejected as exc:
            return RolloutResult(0.0, False, {"refused": f"motion refused: {exc}"})
        if self.judge == "operator" and self.confirm is not None:
            self.confirm(request, seq, phase)  # before anything moves: the move to the start, then the rollout
        try:
            self._move_to_joints(q_now, q[0], limits)
            self.mover.settle()
        except MotionError as exc:
            return RolloutResult(0.0, False, {"refused": str(exc)})
        control = self.app.emulation.control() if self.judge == "emulator" else None
        if control is not None:
            _ask_emulator(control, "task_begin", task=request.task,
                          parameter=np.atleast_1d(request.parameter).tolist(), environment=int(request.environment),
                          seed=int(request.seed), duration_s=len(points) * PERIOD_S)
        aborted = None
        try:
            end = motion.stream(self.app.client, points, what=f"target rollout {seq + 1}", joint=True)
            if not end.done:
                aborted = f"the rollout stopped early ({end.status.trajectory_state.name.lower()}); the robot holds"
        except MotionRefused as exc:  # e.g. the arm not at the start after all: nothing moved
            if control is not None:
                _ask_emulator(control, "task_end")
            return RolloutResult(0.0, False, {"refused": str(exc)})
        except MotionError as exc:
            aborted = str(exc)
        if control is None:
            result = self.ask(request, seq, phase)
        else:
            outcome = _ask_emulator(control, "task_end")
            result = RolloutResult(float(outcome["reward"]), bool(outcome["success"]),
                                   {**outcome["info"], "emulator_cycles": outcome["cycles"]})
        if aborted is not None:
            return RolloutResult(0.0, False, {**result.info, "aborted": aborted})
        return result

    def _measured_joints_and_tcp(self) -> tuple[np.ndarray, np.ndarray]:
        """The measured joints (7, rad) and the TCP in the flange frame (the KRC's reported pose
        against the kinematics at its joints)."""
        self.app.wait_connected()
        sample = self.app.recent_samples(0.05)
        if len(sample) == 0:
            raise UserError("no measurement from the robot: is the link up?")
        q = np.asarray(sample["msr_jnt_pos"][-1], dtype=float)
        return q, flange_to_tcp(q, sample["msr_cart_pos"][-1])

    def _move_to_joints(self, q_now: np.ndarray, q_goal: np.ndarray, limits) -> None:
        """A checked minimum-jerk joint move to ``q_goal``, every axis within START_MOVE_SHARE of its limits."""
        duration = max(START_MOVE_MIN_S, joint_move_duration_s(
            q_now, q_goal, START_MOVE_SHARE * limits.max_joint_speed_rad_s,
            START_MOVE_SHARE * np.deg2rad(limits.max_joint_acceleration_deg_s2)))
        end = motion.stream(self.app.client, joint_point_to_point(q_now, q_goal, duration, PERIOD_S),
                            what="the move to the rollout's start", joint=True)
        if not end.done:
            raise motion.MotionAborted(f"the move to the rollout's start stopped early "
                                       f"({end.status.trajectory_state.name.lower()}); the robot holds")


def _ask_emulator(control, op: str, **args) -> dict:
    try:
        return control.call(op, **args)
    except EmulatorControlError as exc:
        raise UserError(f"the emulator's task ball: {op} failed: {exc}") from None
