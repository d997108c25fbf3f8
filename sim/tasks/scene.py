"""Assembling a skill-task scene: the LWR 4+ model with a task tool, tracked by the KRC's
joint position law, simulated in C with ``mujoco.rollout``.

The arm is the project's sim/models/lwr4plus.xml (included by the task's scene file); its
planing tool (body ``tool_plate`` and the F/T sensors on it) is replaced by the task's tool
file, attached at the ``flange`` site with the name prefix ``tool/``.

Controller: the KRC's joint POSITION mode as sim/arm_physics.py plays it (a joint PD with
gains scaled by each joint's inertia, 15 Hz bandwidth, damping ratio 1, plus gravity
compensation), built from MuJoCo pieces so a whole rollout runs in C at 1 kHz:
``general`` actuators ``tau = kp (q_des - q) - kv qdot`` (torques clamped to the LWR's
limits) and body ``gravcomp`` on the arm and the tool (the KRC knows its load; the ball it
does not). The joint inertias M_ii are taken once, at the task's home pose. Unlike the
emulator's law, Coriolis terms are not compensated: at these speeds they are a few per cent
of the PD torque, and the policy is learned through whatever the tracking does.

Air: ``set_air(density)`` sets MuJoCo's fluid model (option density; viscosity of air), which
acts on every body; the balls use the ellipsoid model (fluidshape="ellipsoid").
"""
from __future__ import annotations

from pathlib import Path

import mujoco
import mujoco.rollout
import numpy as np

from sim.joint_control import POSITION_BANDWIDTH_RAD_S
from sim.kinematics import JOINT_COUNT, JOINT_MAX_TORQUE_NM

MODELS_DIR = Path(__file__).resolve().parent.parent / "models"
ARM_JOINTS = ("A1", "A2", "E1", "A3", "A4", "A5", "A6")
#: Joint speed limits of the LWR 4+ (shared/HARDWARE.md section 3), rad/s.
JOINT_MAX_SPEED_RAD_S = np.deg2rad(np.array([110.0, 110.0, 128.0, 128.0, 204.0, 184.0, 184.0]))
AIR_VISCOSITY_PA_S = 1.8e-5
TOOL_PREFIX = "tool/"
_PLANING_TOOL_BODY = "tool_plate"
_STATE_SPEC = mujoco.mjtState.mjSTATE_FULLPHYSICS


class SceneError(ValueError):
    """A task scene that cannot be built or a bad input to it."""


def environment_density(task: str, environment: int, densities: tuple[float, ...],
                        density_kg_m3: float | None) -> float:
    """The air density (kg/m^3) of environment 1..len(densities), unless given explicitly."""
    if density_kg_m3 is not None:
        return float(density_kg_m3)
    if environment not in range(1, len(densities) + 1):
        raise SceneError(f"{task} environment must be 1-{len(densities)}, got {environment}")
    return float(densities[environment - 1])


def build_model(scene_file: str, tool_file: str) -> mujoco.MjModel:
    """Compile sim/models/<scene_file> with the planing tool replaced by <tool_file>, joint
    position actuators on the seven arm joints and gravity compensation on arm and tool."""
    spec = mujoco.MjSpec.from_file(str(MODELS_DIR / scene_file))
    planing_tool = spec.body(_PLANING_TOOL_BODY)
    if planing_tool is None:
        raise SceneError(f"{scene_file}: the arm model has no body {_PLANING_TOOL_BODY!r} to replace")
    spec.delete(planing_tool)
    for sensor in list(spec.sensors):
        if sensor.name.startswith("ft_"):
            spec.delete(sensor)
    for key in list(spec.keys):  # the arm's keyframe has the arm's qpos only
        spec.delete(key)
    tool = mujoco.MjSpec.from_file(str(MODELS_DIR / tool_file))
    spec.site("flange").attach_body(tool.worldbody.first_body(), TOOL_PREFIX, "")
    arm_bodies = {f"link{i}" for i in range(1, 8)}
    for body in spec.bodies:
        if body.name in arm_bodies or body.name.startswith(TOOL_PREFIX):
            body.gravcomp = 1.0
    for name, limit in zip(ARM_JOINTS, JOINT_MAX_TORQUE_NM):
        actuator = spec.add_actuator()
        actuator.name = name
        actuator.target = name
        actuator.trntype = mujoco.mjtTrn.mjTRN_JOINT
        actuator.gaintype = mujoco.mjtGain.mjGAIN_FIXED
        actuator.biastype = mujoco.mjtBias.mjBIAS_AFFINE
        actuator.forcelimited = 1
        actuator.forcerange = [-limit, limit]
        actuator.ctrllimited = 0
    return spec.compile()


class ArmScene:
    """One compiled task model, its data and the position-law gains.

    home_q: (7,) joint angles (rad) at which the gains are computed and rollouts start.
    """

    def __init__(self, model: mujoco.MjModel, home_q: np.ndarray):
        self.model = model
        self.data = mujoco.MjData(model)
        self.home_q = np.asarray(home_q, dtype=float).copy()
        if self.home_q.shape != (JOINT_COUNT,):
            raise SceneError(f"home_q must have 7 joint angles, got {self.home_q.shape}")
        self.arm_qpos = np.array([model.jnt_qposadr[model.joint(n).id] for n in ARM_JOINTS])
        self.arm_dof = np.array([model.jnt_dofadr[model.joint(n).id] for n in ARM_JOINTS])
        self._set_gains()
        self.state_size = mujoco.mj_stateSize(model, _STATE_SPEC)
        self._qpos_offset = 1  # FULLPHYSICS state: time, qpos, qvel, act, ...
        self._qvel_offset = 1 + model.nq

    def _set_gains(self) -> None:
        m, d = self.model, self.data
        d.qpos[self.arm_qpos] = self.home_q
        mujoco.mj_forward(m, d)
        inertia = np.zeros((m.nv, m.nv))
        mujoco.mj_fullM(m, d, inertia)
        diag = inertia[self.arm_dof, self.arm_dof]
        kp = diag * POSITION_BANDWIDTH_RAD_S ** 2
        kv = 2.0 * diag * POSITION_BANDWIDTH_RAD_S
        m.actuator_gainprm[:, :] = 0.0
        m.actuator_biasprm[:, :] = 0.0
        m.actuator_gainprm[:, 0] = kp
        m.actuator_biasprm[:, 1] = -kp
        m.actuator_biasprm[:, 2] = -kv
        self.kp, self.kv = kp, kv

    def set_air(self, density_kg_m3: float) -> None:
        if not np.isfinite(density_kg_m3) or density_kg_m3 < 0:
            raise SceneError(f"air density must be >= 0 kg/m^3, got {density_kg_m3}")
        self.model.opt.density = float(density_kg_m3)
        self.model.opt.viscosity = AIR_VISCOSITY_PA_S

    def initial_state(self, q: np.ndarray, free_qpos: dict[str, np.ndarray] | None = None) -> np.ndarray:
        """The full physics state with the arm at rest at q and free bodies at given qpos (7,)."""
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        d.qpos[self.arm_qpos] = q
        for joint, qpos in (free_qpos or {}).items():
            adr = m.jnt_qposadr[m.joint(joint).id]
            d.qpos[adr:adr + 7] = qpos
        d.ctrl[:] = q
        mujoco.mj_forward(m, d)
        state = np.empty(self.state_size)
        mujoco.mj_getState(m, d, state, _STATE_SPEC)
        return state

    def site_position(self, state: np.ndarray, site: str) -> np.ndarray:
        """World position of a site in the given state."""
        m, d = self.model, self.data
        mujoco.mj_setState(m, d, state, _STATE_SPEC)
        mujoco.mj_kinematics(m, d)
        return d.site(site).xpos.copy()

    def free_body_states(self, states: np.ndarray, joint: str) -> np.ndarray:
        adr = self.model.jnt_qposadr[self.model.joint(joint).id]
        return states[:, self._qpos_offset + adr:self._qpos_offset + adr + 7]

    def run_states(self, state: np.ndarray, joint_setpoints: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Track joint setpoints (T, 7) at the model's timestep (1 ms) from `state`; the full
        physics states (T, nstate) and sensor data (T, S) after each step."""
        setpoints = np.ascontiguousarray(joint_setpoints, dtype=float)
        if setpoints.ndim != 2 or setpoints.shape[1] != JOINT_COUNT or not np.all(np.isfinite(setpoints)):
            raise SceneError(f"joint setpoints must be finite (T, 7), got {setpoints.shape}")
        states, sensors = mujoco.rollout.rollout(self.model, self.data, state[None, :], setpoints[None, :, :])
        return states[0], sensors[0]

    def arm_q(self, states: np.ndarray) -> np.ndarray:
        return states[:, self._qpos_offset + self.arm_qpos]

    def arm_qd(self, states: np.ndarray) -> np.ndarray:
        return states[:, self._qvel_offset + self.arm_dof]

    def sensor_slice(self, name: str) -> slice:
        sensor = self.model.sensor(name)
        return slice(int(sensor.adr[0]), int(sensor.adr[0] + sensor.dim[0]))
