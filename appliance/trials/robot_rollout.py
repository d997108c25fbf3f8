"""A transfer trial's target rollout executed on the robot over FRI (the emulator or a KRC).

The rollout's DMP gives the task's joint trajectory at 1 kHz (sim/tasks: the cup's planar
inverse kinematics, or the basketball's three moved joints with the rest at home), held at
its last point up to the task's rollout duration as in-process. The link commands Cartesian
impedance (drivers/fri: the KRC follows the commanded TCP pose; it has no joint-trajectory
stream), so the joint trajectory becomes the TCP poses of the LWR 4+'s forward kinematics
(sim/models/lwr4plus.xml, the flange), carried to the KRC's TCP frame by the flange-to-TCP
offset measured at the start (the reported pose against the kinematics at the measured
joints), streamed at the KRC's full stiffness (5000 N/m, 300 Nm/rad).

One rollout, through the checked-motion module (appliance/motion.py) like every other motion:

1. the whole trajectory is checked against the safety limits first (speed, acceleration,
   workspace, ...); a refusal is a failed rollout (reward 0) with the limit named in
   ``info["refused"]``, and nothing moves;
2. on a real robot the operator confirms before anything moves (``confirm``);
3. a checked move to the trajectory's first pose, then the arm settles; on the emulator its
   task ball is armed (control op ``task_begin``, sim/task_emulation.py: the ball placed on
   the arm as it stands, in the target environment's air);
4. the trajectory is streamed and watched every cycle (the link's checks: a stopped link or
   a latched force stop ends it, the robot holding: a failed rollout with ``info["aborted"]``);
5. the outcome: the emulator scores the ball's flight with the in-process tasks' reward and
   success (``task_end``), or the operator enters it (appliance/trials/operator_outcome.py).
"""
from __future__ import annotations

import time
from functools import lru_cache
from typing import Callable

import mujoco
import numpy as np

from appliance import motion
from appliance.errors import UserError
from appliance.motion import CheckedMotion, MotionError, MotionRefused
from appliance.trials.skill_tasks import RolloutRequest, RolloutResult, demonstration_dmp, policy_path
from drivers.fri.codec import frame_to_matrix
from drivers.fri.safety import (LWR_MAX_ROTATIONAL_STIFFNESS_NM_RAD, LWR_MAX_TRANSLATIONAL_STIFFNESS_N_M,
                                TrajectoryRejected, check_trajectory)
from drivers.fri.trajectory import from_samples
from sim.control import EmulatorControlError
from sim.tasks import ball_in_cup, basketball
from sim.tasks.scene import MODELS_DIR, SceneError

PERIOD_S = 0.001
STIFFNESS = (LWR_MAX_TRANSLATIONAL_STIFFNESS_N_M,) * 3 + (LWR_MAX_ROTATIONAL_STIFFNESS_NM_RAD,) * 3
DAMPING = (0.7,) * 6
Confirm = Callable[[RolloutRequest, int, str], None]


def joint_trajectory(request: RolloutRequest) -> np.ndarray:
    """The rollout's joint setpoints (T, 7) rad at 1 kHz, as the in-process task tracks them."""
    path = policy_path(request.task, request.weights)
    if request.task == ball_in_cup.TASK_NAME:
        n = int(round(ball_in_cup.ROLLOUT_DURATION_S / PERIOD_S))
        path = np.vstack([path, np.repeat(path[-1:], max(0, n - len(path)), axis=0)])[:n]
        return ball_in_cup.cup_joint_angles(path)
    n = int(round(basketball.ROLLOUT_DURATION_S / PERIOD_S))
    q = np.repeat(basketball.HOME_Q_RAD[None, :], len(path), axis=0)
    q[:, list(basketball.MOVED_JOINTS)] = path
    return np.vstack([q, np.repeat(q[-1:], max(0, n - len(q)), axis=0)])[:n]


@lru_cache(maxsize=1)
def _arm_model() -> tuple[mujoco.MjModel, int]:
    model = mujoco.MjModel.from_xml_path(str(MODELS_DIR / "lwr4plus.xml"))
    return model, model.site("flange").id


def flange_poses(q: np.ndarray) -> np.ndarray:
    """Forward kinematics of the LWR 4+: the flange's pose (T, 4, 4) in the base frame, metres."""
    model, site = _arm_model()
    data = mujoco.MjData(model)
    q = np.atleast_2d(q)
    poses = np.tile(np.eye(4), (len(q), 1, 1))
    for i, qi in enumerate(q):
        data.qpos[:7] = qi
        mujoco.mj_kinematics(model, data)
        poses[i, :3, :3] = data.site_xmat[site].reshape(3, 3)
        poses[i, :3, 3] = data.site_xpos[site]
    return poses


def tcp_trajectory(q: np.ndarray, flange_to_tcp: np.ndarray) -> np.ndarray:
    """SETPOINT_DTYPE points of the TCP poses of joint trajectory q (T, 7) at full stiffness."""
    poses = flange_poses(q) @ flange_to_tcp
    t = np.arange(len(q)) * PERIOD_S
    return from_samples(t, poses[:, :3, :3], poses[:, :3, 3], np.zeros((len(q), 6)), STIFFNESS, DAMPING)


def limits_refusal(task: str, limits) -> str:
    """Why the safety limits refuse the task's demonstrated motion (its flange trajectory), or ""."""
    request = RolloutRequest(task, demonstration_dmp(task).weights, 0.0, 1, 0)
    try:
        check_trajectory(tcp_trajectory(joint_trajectory(request), np.eye(4)), limits)
    except TrajectoryRejected as exc:
        return (f"the safety limits refuse the {task} demonstration ({exc}): target rollouts like it fail "
                "without moving; the LWR's own ceilings are max_speed_m_s = 2, max_acceleration_m_s2 = 20 "
                "([limits] in appliance.toml)")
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
        points = tcp_trajectory(q, self._flange_to_tcp())
        try:  # the whole rollout against the limits before the arm even goes to its start
            check_trajectory(points, self.app.client.limits)
        except TrajectoryRejected as exc:
            return RolloutResult(0.0, False, {"refused": f"motion refused: {exc}"})
        if self.judge == "operator" and self.confirm is not None:
            self.confirm(request, seq, phase)  # before anything moves: the move to the start, then the rollout
        try:
            self.mover.move_to(frame_to_matrix(points["cart_pos"][0]), "the rollout's start")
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
            end = motion.stream(self.app.client, points, what=f"target rollout {seq + 1}")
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

    def _flange_to_tcp(self) -> np.ndarray:
        """The TCP in the flange frame: the KRC's reported pose against the kinematics at its joints."""
        self.app.wait_connected()
        sample = self.app.recent_samples(0.05)
        if len(sample) == 0:
            raise UserError("no measurement from the robot: is the link up?")
        q = np.asarray(sample["msr_jnt_pos"][-1], dtype=float)
        T_tcp = frame_to_matrix(sample["msr_cart_pos"][-1])
        return np.linalg.inv(flange_poses(q)[0]) @ T_tcp


def _ask_emulator(control, op: str, **args) -> dict:
    try:
        return control.call(op, **args)
    except EmulatorControlError as exc:
        raise UserError(f"the emulator's task ball: {op} failed: {exc}") from None
