"""The skill tasks' balls on the emulated arm: ball-in-a-cup and basketball over the real FRI path.

The emulator's arm (sim/arm_physics.py, driven by the emulated KRC) has no ball: the ball
lives in the task's own MuJoCo scene (sim/tasks: the LWR 4+ with the cup or the holder, the
string, the basket, the air of environment 1-5), stepped here once per FRI cycle with the
arm's joints and joint velocities copied from the emulator's arm before each step. So the
ball's physics is computed at the emulator's cycle and sees the motion the KRC actually made
(its tracking through FRI included), and the reward and success come from the same score
functions as the in-process tasks (sim/tasks/ball_in_cup.py, basketball.py).

One-way coupling: the ball does not push back on the emulator's arm. It weighs 5 g (cup) or
0.6 kg in a holder the KRC's law holds (basketball); the string's pull on the cup is a few
newtons at most, which the stiff Cartesian law absorbs with sub-millimetre deflection. The
copied arm state makes the task scene's arm kinematic for the ball: its contacts and the
string see the arm's true position and velocity every step (tests/sim/test_task_emulation.py
checks that a ball driven by a recorded in-process arm trajectory retraces that rollout).

A rollout: ``begin`` (task, task parameter in cm, environment, seed, duration) places the ball
at rest on the arm as it stands (hanging under the cup, or in the holder's seat, with the same
seeded millimetre jitter as in-process); every cycle ``before_cycle`` steps it; after
``duration_s`` it stops recording, and ``end`` scores what was recorded.
"""
from __future__ import annotations

import math

import mujoco
import numpy as np

from sim.tasks import ball_in_cup, basketball
from sim.tasks.scene import SceneError

TASKS = (ball_in_cup.TASK_NAME, basketball.TASK_NAME)
MAX_DURATION_S = 10.0
_STATE_SPEC = mujoco.mjtState.mjSTATE_FULLPHYSICS
TASK_OPS = ("task_begin", "task_end", "task_state")
ARM_ARMATURE_KG_M2 = 1.0e4


def home_q(task: str) -> np.ndarray:
    """The task's rest pose (7,) rad, where the emulator's arm starts in the task's scene."""
    if task == ball_in_cup.TASK_NAME:
        return ball_in_cup.cup_joint_angles(np.array([ball_in_cup.HOME_CUP_YZ_M]))[0]
    return basketball.HOME_Q_RAD.copy()


class TaskEmulationError(ValueError):
    """A bad task request (unknown task, environment, parameter; no rollout armed)."""


class TaskEmulation:
    """The ball of one skill task beside the emulator's ArmPhysics ``arm``."""

    def __init__(self, arm, default_task: str | None = None, default_environment: int = 1):
        self.arm = arm
        self.default_task = default_task
        self.default_environment = int(default_environment)
        self._physics: dict[tuple[str, int], object] = {}
        self.active = False  # stepping and recording
        self._rollout: dict | None = None
        self._arm_q = arm.data.qpos  # live views, read each cycle
        self._arm_qd = arm.data.qvel

    # --- requests -------------------------------------------------------------------
    def begin(self, task: str | None = None, parameter=None, environment: int | None = None, seed: int = 0,
              duration_s: float | None = None) -> dict:
        task = task or self.default_task
        if task not in TASKS:
            raise TaskEmulationError(f"unknown task {task!r}: use one of {', '.join(TASKS)}")
        environment = self.default_environment if environment is None else int(environment)
        module = ball_in_cup if task == ball_in_cup.TASK_NAME else basketball
        default_duration = module.ROLLOUT_DURATION_S
        duration_s = default_duration if duration_s is None else float(duration_s)
        if not 0.01 <= duration_s <= MAX_DURATION_S:
            raise TaskEmulationError(f"duration_s must be 0.01-{MAX_DURATION_S:g} s, got {duration_s}")
        physics = self._task_physics(task, environment)
        scene = physics.scene
        q0 = np.array(self._arm_q, dtype=float)
        values = np.atleast_1d(np.asarray(module.START_STRING_LENGTH_CM if task == ball_in_cup.TASK_NAME
                                          else module.START_BASKET_DISTANCE_CM, dtype=float)
                               if parameter is None else np.asarray(parameter, dtype=float)).ravel()
        if values.size not in (1, 2) or not np.all(np.isfinite(values)):
            raise TaskEmulationError(f"the task parameter must be 1 or 2 numbers (cm), got {parameter!r}")
        try:
            if task == ball_in_cup.TASK_NAME:
                length_m = float(values[0]) / 100.0
                if not 0.05 <= length_m <= 1.0:
                    raise TaskEmulationError(f"string length must be 5-100 cm, got {values[0]:g}")
                scene.model.tendon_range[physics._string] = [0.0, length_m]
                state = physics.initial_state(q0, length_m, int(seed))
                rim = None
            else:
                height_m = (values[1] if values.size > 1 else basketball.DEFAULT_RIM_HEIGHT_CM) / 100.0
                rim = np.array([float(values[0]) / 100.0, 0.0, float(height_m)])
                if not 0.5 <= rim[0] <= 4.0 or not -0.8 <= rim[2] <= 1.0:
                    raise TaskEmulationError(f"basket at {rim[0]} m, rim height {rim[2]} m is outside 0.5-4 m / -0.8-1 m")
                scene.model.body_pos[physics._basket] = rim
                state = scene.initial_state(q0)
                seat = scene.site_position(state, "tool/seat")
                jitter = np.random.default_rng(int(seed)).normal(0.0, basketball.INITIAL_JITTER_M, 2)
                ball = seat + np.array([jitter[0], jitter[1], 0.0])
                state = scene.initial_state(q0, {"ball": np.concatenate([ball, [1.0, 0.0, 0.0, 0.0]])})
        except SceneError as exc:
            raise TaskEmulationError(str(exc)) from None
        mujoco.mj_setState(scene.model, scene.data, state, _STATE_SPEC)
        n = int(round(duration_s / scene.model.opt.timestep))
        ball_adr = scene.model.jnt_qposadr[scene.model.joint("ball").id]
        self._rollout = {
            "task": task, "environment": environment, "parameter": values.tolist(), "seed": int(seed),
            "physics": physics, "n": n, "k": 0, "rim_centre": rim, "ball_adr": int(ball_adr),
            "ball": np.zeros((n, 3)), "rim": np.zeros((n, 3)), "axis": np.zeros((n, 3)), "length": np.zeros(n),
            "start_sim_s": float(self.arm.sim_time_s), "primed": False,
            "prev_q": np.zeros(7), "prev_qd": np.zeros(7), "acc": np.zeros(scene.model.nv),
            "force": np.zeros(scene.model.nv), "kv_over_kp": scene.kv / scene.kp,
        }
        if task == ball_in_cup.TASK_NAME:
            self._rollout["length_m"] = length_m
        self.active = True
        return self.state()

    def before_cycle(self) -> None:
        """One step of the ball (called before the arm's own step, so the arm stands at the end of
        the last cycle's step). The ball steps one cycle behind the arm: from the arm's previous
        state with the acceleration that took it to the present one, so the holder's push and the
        string's pull act on the ball as they did in the arm's step (a copied state alone would
        shove the holder into the ball, a cycle late)."""
        r = self._rollout
        if r is None or not self.active:
            return
        scene = r["physics"].scene
        m, d = scene.model, scene.data
        arm_q, arm_qd, prev_q, prev_qd = self._arm_q, self._arm_qd, r["prev_q"], r["prev_qd"]
        if r["primed"]:
            dof = scene.arm_dof
            d.qpos[scene.arm_qpos] = prev_q
            d.qvel[dof] = prev_qd
            # actuators idle (kp (ctrl - q) - kv qd = 0): the applied force alone sets the arm's motion
            d.ctrl[:] = prev_q + r["kv_over_kp"] * prev_qd
            mujoco.mj_step1(m, d)  # positions and velocities: M, the bias and passive forces
            acc = r["acc"]
            acc[dof] = (arm_qd - prev_qd) / m.opt.timestep
            force = r["force"]
            mujoco.mj_mulM(m, d, force, acc)  # the ball's block of M is its own: zero acceleration there
            d.qfrc_applied[dof] = force[dof] + d.qfrc_bias[dof] - d.qfrc_passive[dof]
            mujoco.mj_step2(m, d)  # the constraints (string, contacts) and the integration
            k, adr = r["k"], r["ball_adr"]
            r["ball"][k] = d.qpos[adr:adr + 3]
            physics = r["physics"]
            if r["rim_centre"] is None:
                r["rim"][k] = d.sensordata[physics._rim]
                r["axis"][k] = d.sensordata[physics._axis]
                r["length"][k] = d.sensordata[physics._length][0]
            r["k"] = k + 1
            if r["k"] >= r["n"]:
                self.active = False
        prev_q[:] = arm_q
        prev_qd[:] = arm_qd
        r["primed"] = True

    def end(self) -> dict:
        """Stop recording; the rollout's reward, success and info (the in-process score)."""
        r = self._rollout
        if r is None:
            raise TaskEmulationError("no task rollout was begun (task_begin)")
        self.active = False
        k = r["k"]
        if k < 2:
            raise TaskEmulationError(f"the task rollout recorded {k} cycles: nothing to score")
        if r["rim_centre"] is None:
            score = ball_in_cup.score(r["ball"][:k], r["rim"][:k], r["axis"][:k])
            score.info["max_string_stretch"] = float(r["length"][:k].max() / r["length_m"] - 1.0)
        else:
            score = basketball.score(r["ball"][:k], r["rim_centre"])
        info = {key: float(v) if isinstance(v, (float, np.floating)) else v for key, v in score.info.items()}
        if any(isinstance(v, float) and not math.isfinite(v) for v in info.values()):
            info = {key: (v if not isinstance(v, float) or math.isfinite(v) else None) for key, v in info.items()}
        result = {**self.state(), "reward": float(score.reward), "success": bool(score.success), "info": info}
        self._rollout = None
        return result

    def state(self) -> dict:
        r = self._rollout
        if r is None:
            return {"armed": False}
        k = r["k"]
        return {"armed": True, "recording": self.active, "task": r["task"], "environment": r["environment"],
                "parameter": r["parameter"], "seed": r["seed"], "cycles": k, "duration_s": r["n"] * 0.001,
                "ball_position": r["ball"][k - 1].tolist() if k else None}

    def ball_trajectory(self) -> np.ndarray:
        """The recorded ball centre positions (k, 3) m of the current rollout."""
        r = self._rollout
        return np.zeros((0, 3)) if r is None else r["ball"][:r["k"]].copy()

    def _task_physics(self, task: str, environment: int):
        key = (task, environment)
        if key not in self._physics:
            module = ball_in_cup if task == ball_in_cup.TASK_NAME else basketball
            if not 1 <= environment <= len(module.ENVIRONMENT_DENSITIES):
                raise TaskEmulationError(f"{task} environment must be 1-{len(module.ENVIRONMENT_DENSITIES)}, "
                                         f"got {environment}")
            cls = ball_in_cup.BallInCupPhysics if task == ball_in_cup.TASK_NAME else basketball.BasketballPhysics
            physics = cls(environment)
            # The arm's motion is given (copied from the emulator's arm, its reaction to the ball
            # included): a heavy armature on its joints keeps the ball's push from moving it twice.
            physics.scene.model.dof_armature[physics.scene.arm_dof] += ARM_ARMATURE_KG_M2
            self._physics[key] = physics
        return self._physics[key]


def handle_task_request(emulation: TaskEmulation, op: str, req: dict):
    """Serve task_begin / task_end / task_state of the control channel."""
    if op == "task_begin":
        return emulation.begin(req.get("task"), req.get("parameter"), req.get("environment"),
                               int(req.get("seed", 0)), req.get("duration_s"))
    if op == "task_end":
        return emulation.end()
    return emulation.state()
