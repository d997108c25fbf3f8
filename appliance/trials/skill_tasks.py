"""The two transfer-trial tasks as the learning core's `Task`: DMP weights -> MuJoCo rollout
-> Outcome (appliance/learning/tasks.py), and the one function every batch of independent
rollouts goes through (`run_batch`).

Ball-in-a-cup: DMPs along the cup's y and z, 20 kernels each (N_w = 40), fitted to the
scripted swing (sim/tasks/demonstrations.py) as a kinesthetic demonstration would be;
task parameter: string length in cm. Basketball: DMPs of joints A2, E1, A5, 20 kernels each
(N_w = 60), fitted to the scripted throw; task parameter: basket distance in cm, or
(distance, rim height) in cm for the 2-D case.

Every rollout's joint trajectory is checked first against the LWR 4+'s own axis ranges, speeds
and accelerations by the link's check (drivers/fri/joint_safety.py), the check a target rollout
passes on the robot: the simulated arm moves only as the real one may (`run_rollout`).

A rollout is a pure function of (task, weights, task parameter, environment, seed): the
seed draws the ball's initial millimetre jitter (sim/tasks). `RolloutRequest` is a small
picklable record of exactly that, so a batch can run in another process (issue 16's
executor takes `run_batch`'s place without changing anything else); each process builds
its MuJoCo scenes once (`physics`).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache
from typing import Callable, Sequence

import numpy as np

from appliance.errors import UserError
from appliance.learning import DMP, Outcome, fit_dmp
from drivers.fri.joint_safety import check_joint_trajectory
from drivers.fri.safety import SafetyLimits, TrajectoryRejected
from drivers.types import SETPOINT_DTYPE
from sim.tasks import ball_in_cup, basketball, demonstrations
from sim.tasks.scene import JOINT_MAX_SPEED_RAD_S, SceneError

N_KERNELS = 20
CONTROL_PERIOD_S = 0.001
TASK_NAMES = (ball_in_cup.TASK_NAME, basketball.TASK_NAME)
#: The limits every in-process rollout is checked against: the LWR 4+'s own (the defaults of
#: [limits], which a configuration may only lower; a target rollout is checked against those).
LWR_LIMITS = SafetyLimits()


@dataclass(frozen=True)
class RolloutRequest:
    """One independent rollout: task name, weights (D, N) as nested tuples or an array, task
    parameter (cm; a float or a tuple for the 2-D basketball), environment 1-5 (or an
    explicit air density in kg/m^3 for domain randomisation), seed."""
    task: str
    weights: np.ndarray
    parameter: float | tuple[float, ...]
    environment: int
    seed: int
    density_kg_m3: float | None = None


@dataclass(frozen=True)
class RolloutResult:
    reward: float
    success: bool
    info: dict = field(default_factory=dict)

    def outcome(self) -> Outcome:
        return Outcome(reward=self.reward, success=self.success, cost=None, info=dict(self.info))


@dataclass(frozen=True)
class TaskDefinition:
    """What a trial needs to know about a task."""
    name: str
    n_dims: int
    dimension_names: tuple[str, ...]
    parameter_grid: tuple[float, ...]
    start_parameter: float
    parameter_unit: str
    environment_densities: tuple[float, ...]

    @property
    def n_weights(self) -> int:
        return self.n_dims * N_KERNELS

    @property
    def weights_shape(self) -> tuple[int, int]:
        return (self.n_dims, N_KERNELS)

    @property
    def blocks(self) -> list[int]:
        return [N_KERNELS] * self.n_dims


DEFINITIONS = {
    ball_in_cup.TASK_NAME: TaskDefinition(
        ball_in_cup.TASK_NAME, 2, ("cup y", "cup z"), tuple(float(v) for v in ball_in_cup.STRING_LENGTHS_CM),
        ball_in_cup.START_STRING_LENGTH_CM, "cm string", ball_in_cup.ENVIRONMENT_DENSITIES),
    basketball.TASK_NAME: TaskDefinition(
        basketball.TASK_NAME, 3, ("A2", "E1", "A5"), tuple(float(v) for v in basketball.BASKET_DISTANCES_CM),
        basketball.START_BASKET_DISTANCE_CM, "cm basket distance", basketball.ENVIRONMENT_DENSITIES),
}


def definition(task: str) -> TaskDefinition:
    try:
        return DEFINITIONS[task]
    except KeyError:
        raise UserError(f"unknown task {task!r}: use one of {', '.join(TASK_NAMES)}") from None


@lru_cache(maxsize=None)
def demonstration_dmp(task: str) -> DMP:
    """The DMP fitted to the task's scripted demonstration (20 kernels per dimension)."""
    if task == ball_in_cup.TASK_NAME:
        times, path = demonstrations.ball_in_cup_swing(CONTROL_PERIOD_S)
        return fit_dmp(times, path, N_KERNELS, scaling="amplitude")
    if task == basketball.TASK_NAME:
        times, path = demonstrations.basketball_throw(CONTROL_PERIOD_S)
        return fit_dmp(times, path, N_KERNELS, scaling="unit")
    raise UserError(f"unknown task {task!r}: use one of {', '.join(TASK_NAMES)}")


_PHYSICS: dict[tuple[str, int], object] = {}


def new_physics(task: str, environment: int):
    """A new MuJoCo scene of a task in an environment."""
    if task == ball_in_cup.TASK_NAME:
        return ball_in_cup.BallInCupPhysics(int(environment))
    if task == basketball.TASK_NAME:
        return basketball.BasketballPhysics(int(environment))
    raise UserError(f"unknown task {task!r}: use one of {', '.join(TASK_NAMES)}")


def physics(task: str, environment: int):
    """This process's MuJoCo scene of a task in an environment (built once, then reused)."""
    key = (task, int(environment))
    if key not in _PHYSICS:
        _PHYSICS[key] = new_physics(task, environment)
    return _PHYSICS[key]


def rollout_steps(task: str) -> int:
    """Control cycles (1 kHz) of one rollout of the task."""
    module = ball_in_cup if task == ball_in_cup.TASK_NAME else basketball
    return int(round(module.ROLLOUT_DURATION_S / CONTROL_PERIOD_S))


def policy_path(task: str, weights) -> np.ndarray:
    """The DMP rollout (T, D) of weights (D, N) at 1 kHz over the task's whole rollout: cup
    y/z (m) or joint angles (rad). The DMP is integrated on past its duration (the forcing
    gone, it settles on the goal by itself), so the path comes to rest smoothly instead of
    being held at a last point it may pass at speed."""
    dmp = demonstration_dmp(task)
    w = np.asarray(weights, dtype=float).reshape(dmp.weights.shape)
    return dmp.rollout(CONTROL_PERIOD_S, weights=w, n_steps=rollout_steps(task)).positions


def joint_trajectory(request: RolloutRequest) -> np.ndarray:
    """The rollout's joint setpoints (T, 7) rad at 1 kHz, as the in-process task tracks them and
    the robot streams them (appliance/trials/robot_rollout.py). Raises SceneError for a cup
    path out of the arm's reach."""
    path = policy_path(request.task, request.weights)
    if request.task == ball_in_cup.TASK_NAME:
        return ball_in_cup.cup_joint_angles(path)
    q = np.repeat(basketball.HOME_Q_RAD[None, :], len(path), axis=0)
    q[:, list(basketball.MOVED_JOINTS)] = path
    return q


def joint_limits_refusal(q: np.ndarray, limits: SafetyLimits = LWR_LIMITS, flange_to_tcp=None) -> str | None:
    """Why the link's own check (drivers/fri/joint_safety.py) refuses joint trajectory q (T, 7)
    rad at 1 kHz under ``limits``, or None."""
    # only the fields the check reads: from_joint_samples' flange poses are for plots (5 ms a rollout)
    points = np.zeros(len(q), SETPOINT_DTYPE)
    points["t_s"] = np.arange(len(q)) * CONTROL_PERIOD_S
    points["jnt_pos"] = q
    try:
        check_joint_trajectory(points, limits, flange_to_tcp=flange_to_tcp)
    except TrajectoryRejected as exc:
        return f"motion refused: {exc}"
    return None


def motion_refusal(task: str, weights) -> str | None:
    """Why the LWR 4+ cannot make the motion of weights (D, N) of the task: out of the arm's
    reach, or refused by the link's limit check (`joint_limits_refusal`); None if it can. The
    task parameter and the environment do not enter (the motion is the DMP's path alone).
    The last few answers are kept: a search checks a sample before it spends it."""
    w = np.ascontiguousarray(weights, dtype=float)
    return _motion_refusal_of(task, w.shape, w.tobytes())


@lru_cache(maxsize=16)  # keyed by the weights' bytes: an exploration draw is checked, then run
def _motion_refusal_of(task: str, shape: tuple[int, ...], data: bytes) -> str | None:
    w = np.frombuffer(data, dtype=float).reshape(shape)
    try:
        return joint_limits_refusal(joint_trajectory(RolloutRequest(task, w, definition(task).start_parameter, 1, 0)))
    except SceneError as error:
        return str(error)


def exploration_admissible(task: str) -> Callable[[np.ndarray], bool]:
    """The check of an exploration sample (weights (D, N)) of the task: True if the arm may make its motion."""
    return lambda weights: motion_refusal(task, weights) is None


def simulate(request: RolloutRequest, scene=None):
    """(trace, score) of one rollout; raises SceneError for a motion the arm cannot make.
    scene: a task physics object of the request's environment (default: this process's
    shared one; a thread running rollouts beside the trials needs its own)."""
    path = policy_path(request.task, request.weights)
    scene = physics(request.task, request.environment) if scene is None else scene
    if request.density_kg_m3 is not None:
        scene.scene.set_air(request.density_kg_m3)
    try:
        if request.task == ball_in_cup.TASK_NAME:
            trace = scene.simulate(path, float(np.ravel(request.parameter)[0]) / 100.0, seed=request.seed)
        else:
            parameter = np.atleast_1d(np.asarray(request.parameter, dtype=float))
            height_m = parameter[1] / 100.0 if parameter.size > 1 else basketball.DEFAULT_RIM_HEIGHT_CM / 100.0
            trace = scene.simulate(path, parameter[0] / 100.0, height_m, seed=request.seed)
    finally:
        scene.scene.set_air(scene.density_kg_m3)
    return trace, scene.score(trace)


def run_rollout(request: RolloutRequest) -> RolloutResult:
    """One rollout's result. A motion the LWR 4+ cannot make - out of the arm's reach, or
    beyond an axis's range, speed or acceleration (the link's check with the LWR's own
    limits, as a target rollout on the robot is checked: appliance/trials/robot_rollout.py)
    - is not run and scores 0, with the reason, naming the axis and the limit, in
    info["refused"]. The trials' searches check an exploration sample first and draw it
    again if refused (`exploration_admissible`, AdmissibleDraws), so a rollout gets here
    refused only when the redraws ran out; it then scores a zero, as it would on the robot."""
    refusal = motion_refusal(request.task, request.weights)
    if refusal is not None:
        return RolloutResult(0.0, False, {"refused": refusal})
    try:
        trace, result = simulate(request)
    except SceneError as error:
        return RolloutResult(0.0, False, {"refused": str(error)})
    info = {k: (float(v) if isinstance(v, (np.floating, float)) else v) for k, v in result.info.items()}
    speed = np.max(np.abs(trace.qd), axis=0)
    info["max_joint_speed_ratio"] = float(np.max(speed / JOINT_MAX_SPEED_RAD_S))
    return RolloutResult(float(result.reward), bool(result.success), info)


BatchRunner = Callable[[Sequence[RolloutRequest]], list[RolloutResult]]


def run_batch(requests: Sequence[RolloutRequest]) -> list[RolloutResult]:
    """Every batch of independent rollouts (exploration batch, domain-randomisation batch,
    evaluation grid) goes through here: in-process and in order today; the results depend
    only on the requests, never on where or in which order they run."""
    return [run_rollout(request) for request in requests]


class SkillTask:
    """The learning core's Task for one task in one environment: rollout(weights, parameter)
    -> Outcome. Seeds come from `next_seed` (default: 0, 1, 2, ... per call)."""

    def __init__(self, task: str, environment: int, seed: int = 0,
                 runner: BatchRunner = run_batch):
        self.definition = definition(task)
        self.name = task
        self.environment = int(environment)
        if not 1 <= self.environment <= len(self.definition.environment_densities):
            raise UserError(f"{task} environment must be 1-{len(self.definition.environment_densities)}, "
                            f"got {environment}")
        self.seed = int(seed)
        self.calls = 0
        self.runner = runner

    def request(self, weights, parameter, seed: int | None = None, environment: int | None = None) -> RolloutRequest:
        w = np.asarray(weights, dtype=float).reshape(self.definition.weights_shape)
        return RolloutRequest(self.name, w, parameter, self.environment if environment is None else environment,
                              self.next_seed() if seed is None else int(seed))

    def next_seed(self) -> int:
        self.calls += 1
        return self.seed * 1_000_003 + self.calls

    def rollout(self, weights, task_parameter, seed: int | None = None) -> Outcome:
        """One rollout; `seed` (e.g. from the rollout executor) instead of the next of this task's own."""
        return self.runner([self.request(weights, task_parameter, seed)])[0].outcome()
