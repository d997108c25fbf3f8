"""MuJoCo physics of the emulated KUKA LWR 4+ and its joint-level controllers.

``ArmPhysics`` owns one MjModel/MjData and advances it one FRI control period
(1 ms, one MuJoCo step) at a time under one of the KRC's control laws:

- POSITION (1): stiff joint PD around ``jnt_pos`` plus gravity/Coriolis
  compensation (gains scaled by the joint's inertia, 15 Hz, damping ratio 1).
- CART_IMP (2): thesis eq. 3.14,
  ``tau = J^T (K (X_des - X) - D xdot + F_des) + N (-c M_ii qdot) + qfrc_bias``
  with the pose error, stiffness, damping and ``add_tcp_ft`` all in the TASK
  (tcp) frame; zero stiffness is gravity compensation (teaching). The
  null-space term (projector N, ``c = joint_damping_rate_per_s``, 5 /s)
  damps the elbow's self-motion, which the J^T law cannot reach.
- JNT_IMP (3): ``tau = k (q_des - q) - D qdot + add_jnt_trq + qfrc_bias``.

Normalised damping d becomes ``D = max(2 d sqrt(k m), c_min m)`` per axis,
where m is the apparent mass of that axis: the joint's own inertia M_ii in
joint space, ``1 / (J_t M^-1 J_t^T)_ii`` in Cartesian space, and
``c_min = min_damping_rate_per_s`` (20 /s) keeps a compliant axis damped so
a released arm comes to rest. Stiffness and damping are clamped to the KRC's
ranges (MAX_CART_STIFFNESS, MAX_JNT_STIFFNESS_NM_RAD, damping <= 1) and the
commanded torque to the LWR's joint torque limits.

Contact: MuJoCo gives the sole-on-board normal force; the sliding friction
(Coulomb, mu from the MJCF) is applied by this class at the tcp, because
MuJoCo's own soft friction makes a sliding sole hop. The F/T sensor and
the external-torque estimate see it like any contact force.

Sign conventions (FRI units):
- ``add_tcp_ft`` = [Fx, Fy, Fz, Tz, Ty, Tx] is the wrench the ROBOT exerts
  at the TCP, in the task frame. The task frame's z points from the sole
  into the plane (up at the home pose), so Fz = -20 N presses the plane on
  the board with 20 N.
- ``est_ext_tcp_ft`` (same order and frame) is the wrench the ENVIRONMENT
  exerts on the robot: pressing with 20 N reads Fz = +20 N.
- ``est_ext_jnt_trq`` is J^T of the external forces (contacts and the
  pushes set with ``apply_external_wrench``).
- ``sensor_wrench()`` is [fx, fy, fz, tx, ty, tz] in the F/T sensor frame:
  the wrench that everything below the sensor (adapter + plane) exerts on
  it, so at rest f = m R_bs^T g (the tool's weight in sensor coordinates).
"""
from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path

import mujoco
import numpy as np

from sim.kinematics import JOINT_COUNT, JOINT_MAX_TORQUE_NM, frame12_from_pose

POSITION = 1  # FRI robot.control values
CART_IMP = 2
JNT_IMP = 3
CONTROL_MODES = {POSITION: "POSITION", CART_IMP: "CART_IMP", JNT_IMP: "JNT_IMP"}

MODELS_DIR = Path(__file__).resolve().parent / "models"
SCENES = {"planing": "scene_planing.xml", "bare": "scene_bare.xml"}

#: FRI [x, y, z, A(Rz), B(Ry), C(Rx)] / [Fx, Fy, Fz, Tz, Ty, Tx] <-> [x, y, z, rx, ry, rz].
FRI_TO_XYZ = np.array([0, 1, 2, 5, 4, 3])

_ROTATION_IN_FRAME12 = np.array([0, 1, 2, 4, 5, 6, 8, 9, 10])
_POSITION_IN_FRAME12 = np.array([3, 7, 11])

POSITION_BANDWIDTH_RAD_S = 2.0 * np.pi * 15.0
#: Stiffness and damping are clamped to the KRC's ranges: 5000 N/m, 300 Nm/rad and
#: damping 1.0 as open LWR drivers quote the FRI documentation (unconfirmed here);
#: the joint stiffness maximum is an assumption.
MAX_CART_STIFFNESS = np.array([5000.0, 5000.0, 5000.0, 300.0, 300.0, 300.0])  # [x, y, z, rx, ry, rz]
MAX_JNT_STIFFNESS_NM_RAD = 5000.0
MAX_NORMALISED_DAMPING = 1.0
#: Configuration-dependent terms (apparent masses, the null-space damping
#: matrix) are refreshed every this many steps: they change little in 10 ms,
#: and recomputing them every step was a large share of the per-step work.
SLOW_TERMS_EVERY_STEPS = 10
#: Below this sliding speed the sole's Coulomb friction fades into viscous (m/s).
SOLE_FRICTION_V_EPS_M_S = 0.005
_WRENCH_DLS_DAMPING = 1e-6  # regularises the J^T pseudo-inverse near singularities


class ArmPhysicsError(ValueError):
    """A bad scene, command, site or joint configuration for ArmPhysics."""


def _scene_path(scene: str) -> Path:
    if scene in SCENES:
        return MODELS_DIR / SCENES[scene]
    path = Path(scene)
    if path.suffix == ".xml" and path.is_file():
        return path
    raise ArmPhysicsError(
        f"unknown scene {scene!r}: use one of {sorted(SCENES)} or the path of an MJCF file"
    )


def _field(cmd, name: str, size: int) -> np.ndarray:
    """Field ``name`` of a command record, mapping or attribute object, checked to ``size``."""
    try:
        if isinstance(cmd, (np.ndarray, np.void, Mapping)):
            value = cmd[name]
        else:
            value = getattr(cmd, name)
    except (KeyError, ValueError, IndexError, AttributeError):
        raise ArmPhysicsError(f"command has no field {name!r}") from None
    arr = np.asarray(value)
    if arr.shape != (size,):
        raise ArmPhysicsError(f"command field {name!r} must have {size} values, got shape {arr.shape}")
    return arr


_REQUIRED_NAMES = {
    mujoco.mjtObj.mjOBJ_SITE: ("tcp", "flange", "ft_site", "knob", "handle"),
    mujoco.mjtObj.mjOBJ_BODY: ("ft_sensor", "hand_plane"),
    mujoco.mjtObj.mjOBJ_SENSOR: ("ft_force", "ft_torque"),
    mujoco.mjtObj.mjOBJ_KEY: ("home",),
}


def _check_scene(m: mujoco.MjModel, path: Path) -> None:
    if m.nv != JOINT_COUNT or m.nq != JOINT_COUNT:
        raise ArmPhysicsError(f"scene {path} must have exactly 7 hinge joints, has nq={m.nq}")
    if m.opt.cone != mujoco.mjtCone.mjCONE_ELLIPTIC:
        raise ArmPhysicsError(f"scene {path} must use elliptic friction cones (option cone='elliptic')")
    for kind, names in _REQUIRED_NAMES.items():
        for name in names:
            if mujoco.mj_name2id(m, kind, name) < 0:
                raise ArmPhysicsError(f"scene {path} lacks the {kind.name[6:].lower()} {name!r}")


class ArmPhysics:
    """The LWR 4+ with the plane tool in MuJoCo, stepped one 1 ms control period at a time.

    Invariant between public calls: positions, velocities and everything
    derived from them (kinematics, Jacobians, mass matrix, bias forces) are
    current; contact forces and the F/T sensor belong to the step just taken.
    """

    def __init__(
        self,
        scene: str = "planing",
        timestep_s: float = 0.001,
        min_damping_rate_per_s: float = 20.0,
        joint_damping_rate_per_s: float = 5.0,
    ) -> None:
        if not (0.0 < timestep_s <= 0.01):
            raise ArmPhysicsError(f"timestep_s must be in (0, 0.01] s, got {timestep_s}")
        if min_damping_rate_per_s < 0.0 or joint_damping_rate_per_s < 0.0:
            raise ArmPhysicsError(
                "damping rates must be >= 0, got "
                f"min_damping_rate_per_s={min_damping_rate_per_s}, joint_damping_rate_per_s={joint_damping_rate_per_s}"
            )
        path = _scene_path(scene)
        try:
            self._model = mujoco.MjModel.from_xml_path(str(path))
        except ValueError as exc:
            raise ArmPhysicsError(f"cannot load scene {path}: {exc}") from None
        m = self._model
        _check_scene(m, path)
        m.opt.timestep = timestep_s
        self._data = mujoco.MjData(m)
        self._scratch = mujoco.MjData(m)
        self._min_damping_rate = float(min_damping_rate_per_s)
        self._joint_damping_rate = float(joint_damping_rate_per_s)

        self._tcp = self._site_id("tcp")
        self._flange = self._site_id("flange")
        self._ft_site = self._site_id("ft_site")
        self._ft_body = m.body("ft_sensor").id
        # Lookup table over geom pairs (geom1 * ngeom + geom2): is it tool-below-sensor vs board?
        # Cheaper per step than comparing ids with np.isin.
        is_plane = np.isin(m.geom_bodyid, [m.body("hand_plane").id, self._ft_body])
        board = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "board")  # -1: no board
        pair_table = np.zeros((m.ngeom, m.ngeom), dtype=bool)
        if board >= 0:
            pair_table[board, is_plane] = pair_table[is_plane, board] = True
        self._has_board = board >= 0
        self._board_geom_id = board
        self._plane_body = m.body("hand_plane").id
        self._plane_board_pair = pair_table.reshape(-1)
        self._ngeom = m.ngeom
        self._ft_force_adr = m.sensor_adr[m.sensor("ft_force").id]
        self._ft_torque_adr = m.sensor_adr[m.sensor("ft_torque").id]
        self._home_key = m.key("home").id
        self._jnt_body = m.jnt_bodyid.copy()
        self._subtree_mass = m.body_subtreemass[self._jnt_body]
        self._gravity = m.opt.gravity.copy()

        n = JOINT_COUNT
        self._jac = np.zeros((6, n))  # world-frame tcp Jacobian [linear; angular]
        self._jac_t = np.zeros((6, n))  # the same in the task frame
        self._minv_jt = np.zeros((6, n))
        self._mass = np.zeros((n, n))
        self._gram = np.zeros((6, 6))
        self._tau = np.zeros(n)
        self._tau_applied = np.zeros(n)
        self._tau_contact = np.zeros(n)
        self._tau_push = np.zeros(n)
        self._tau_friction = np.zeros(n)
        self._jacp_sole = np.zeros((3, n))
        self._minv_jp_sole = np.zeros((3, n))
        self._zero3 = np.zeros(3)
        self._quat_cur = np.zeros(4)
        self._quat_des = np.zeros(4)
        self._rot_des = np.zeros(9)
        self._err = np.zeros(6)
        self._cart_gains = np.zeros((3, 6))
        self._apparent_mass = np.ones(6)  # kg and kg m^2 per task axis
        self._null_damping = np.zeros((n, n))  # joint torque per joint velocity, null space only
        self._sole_inverse_mass = np.zeros((3, 3))  # J M^-1 J^T of the tcp's linear motion
        self._steps_until_refresh = 0
        self._refresh_now = True
        self._cart_terms_fresh = False
        self._sole_terms_fresh = False
        self._cart_gain_limits = np.vstack((MAX_CART_STIFFNESS, np.full(6, MAX_NORMALISED_DAMPING)))
        self._normal_force_n = 0.0
        self._pushes: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        self._xfrc_dirty = True  # xfrc_applied may hold forces from the last step
        # Views into MjData's fixed buffers, made once: each attribute access
        # of the bindings builds a new array object, which adds up at 1 kHz.
        d = self._data
        self._qpos, self._qvel, self._bias = d.qpos, d.qvel, d.qfrc_bias
        self._qfrc_applied = d.qfrc_applied
        self._tcp_xpos, self._tcp_xmat = d.site_xpos[self._tcp], d.site_xmat[self._tcp]
        self._tcp_rot = self._tcp_xmat.reshape(3, 3)
        self._instability_warnings = [
            d.warning[int(w)]
            for w in (mujoco.mjtWarning.mjWARN_BADQPOS, mujoco.mjtWarning.mjWARN_BADQVEL, mujoco.mjtWarning.mjWARN_BADQACC)
        ]
        self._instabilities_seen = 0
        self.reset()
        # The board is static (no joints): its top-face normal, once, after the first kinematics.
        self._board_normal = d.geom_xmat[board].reshape(3, 3)[:, 2].copy() if board >= 0 else np.zeros(3)

    # ------------------------------------------------------------------ state
    @property
    def model(self) -> mujoco.MjModel:
        """The MuJoCo model (read it, e.g. to draw the scene; do not change it while stepping)."""
        return self._model

    @property
    def data(self) -> mujoco.MjData:
        """The live MuJoCo data (read only, for viewers)."""
        return self._data

    @property
    def q_rad(self) -> np.ndarray:
        """Joint positions A1..A6 (7, rad), a copy."""
        return self._data.qpos.copy()

    @property
    def qd_rad_s(self) -> np.ndarray:
        """Joint velocities (7, rad/s), a copy."""
        return self._data.qvel.copy()

    @property
    def dt_s(self) -> float:
        """Control period = physics time step (s)."""
        return float(self._model.opt.timestep)

    @property
    def sim_time_s(self) -> float:
        """Simulated time since the last reset (s)."""
        return float(self._data.time)

    def home_q_rad(self) -> np.ndarray:
        """Joint angles (7, rad) of the "home" keyframe."""
        return self._model.key_qpos[self._home_key].copy()

    def reset(self, q_rad=None) -> None:
        """Back to rest at the "home" keyframe, or at ``q_rad`` (7, rad); clears pushes."""
        m, d = self._model, self._data
        mujoco.mj_resetDataKeyframe(m, d, self._home_key)
        self._instabilities_seen = self._instability_count()
        if q_rad is not None:
            d.qpos[:] = self._checked_q(q_rad)
        d.qvel[:] = 0.0
        self._pushes.clear()
        self._tau_push[:] = 0.0
        self._tau_friction[:] = 0.0
        self._steps_until_refresh = 0
        self._cart_terms_fresh = self._sole_terms_fresh = False
        # Settle the derived quantities as if the arm were held at rest, so the
        # F/T sensor reads the static tool weight from the first cycle on.
        mujoco.mj_forward(m, d)
        d.qfrc_applied[:] = d.qfrc_bias
        mujoco.mj_forward(m, d)
        self._tau_applied[:] = d.qfrc_bias
        self._collect_contact_results()

    # ------------------------------------------------------------------ stepping
    def _instability_count(self) -> int:
        return sum(w.number for w in self._instability_warnings)

    def step(self, cmd, control_mode: int) -> None:
        """Advance one control period (one MuJoCo step) under ``control_mode`` with FRI command ``cmd``.

        ``cmd`` is a numpy structured record (e.g. drivers.fri.codec's command),
        a mapping, or an object with attributes; the fields each mode reads:
        POSITION: jnt_pos; JNT_IMP: jnt_pos, add_jnt_trq, jnt_stiffness,
        jnt_damping; CART_IMP: cart_pos, cart_stiffness, cart_damping, add_tcp_ft.
        """
        mode = int(control_mode)
        self._refresh_now = self._steps_until_refresh <= 0
        self._steps_until_refresh = SLOW_TERMS_EVERY_STEPS - 1 if self._refresh_now else self._steps_until_refresh - 1
        if mode == CART_IMP:
            self._cartesian_impedance(cmd)
        elif mode == JNT_IMP:
            self._cart_terms_fresh = False
            self._joint_impedance(cmd)
        elif mode == POSITION:
            self._cart_terms_fresh = False
            self._joint_position(cmd)
        else:
            raise ArmPhysicsError(
                f"unknown control mode {control_mode!r}: use {', '.join(f'{k} {v}' for k, v in CONTROL_MODES.items())}"
            )
        tau = self._tau
        if not math.isfinite(tau.sum()):  # one reduction catches any NaN or inf
            raise ArmPhysicsError("the command produced a non-finite joint torque (NaN or inf in the command?)")
        np.maximum(tau, -JOINT_MAX_TORQUE_NM, out=self._tau_applied)
        np.minimum(self._tau_applied, JOINT_MAX_TORQUE_NM, out=self._tau_applied)
        m, d = self._model, self._data
        self._qfrc_applied[:] = self._tau_applied
        self._apply_pushes()
        self._apply_sole_friction()
        mujoco.mj_step2(m, d)
        self._collect_contact_results()
        mujoco.mj_step1(m, d)
        if self._instability_count() != self._instabilities_seen:
            # MuJoCo has already reset the state to qpos0: say so instead of jumping silently.
            self._instabilities_seen = self._instability_count()
            raise ArmPhysicsError(
                f"the physics became unstable at t = {d.time:.3f} s and MuJoCo reset the arm to "
                "all-zero joint angles; call reset()"
            )

    def _joint_position(self, cmd) -> None:
        q_des = _field(cmd, "jnt_pos", JOINT_COUNT)
        mujoco.mj_fullM(self._model, self._data, self._mass)
        inertia = self._mass.diagonal()
        w = POSITION_BANDWIDTH_RAD_S
        np.multiply(inertia * w * w, q_des - self._qpos, out=self._tau)
        self._tau -= (2.0 * w) * inertia * self._qvel
        self._tau += self._bias

    def _joint_impedance(self, cmd) -> None:
        q_des = _field(cmd, "jnt_pos", JOINT_COUNT)
        tau_add = _field(cmd, "add_jnt_trq", JOINT_COUNT)
        k = _field(cmd, "jnt_stiffness", JOINT_COUNT)
        zeta = _field(cmd, "jnt_damping", JOINT_COUNT)
        k = np.minimum(np.maximum(k, 0.0), MAX_JNT_STIFFNESS_NM_RAD)
        zeta = np.minimum(np.maximum(zeta, 0.0), MAX_NORMALISED_DAMPING)
        mujoco.mj_fullM(self._model, self._data, self._mass)
        inertia = self._mass.diagonal()
        damping = np.maximum(2.0 * zeta * np.sqrt(k * inertia), self._min_damping_rate * inertia)
        np.multiply(k, q_des - self._qpos, out=self._tau)
        self._tau -= damping * self._qvel
        self._tau += tau_add
        self._tau += self._bias

    def _cartesian_impedance(self, cmd) -> None:
        m, d = self._model, self._data
        frame = _field(cmd, "cart_pos", 12)
        # Stiffness, damping, force staged in one FRI-ordered array, reordered and
        # clamped together (fewer small numpy calls per cycle; np.clip's wrapper is slow).
        staged = self._cart_gains
        staged[0] = _field(cmd, "cart_stiffness", 6)
        staged[1] = _field(cmd, "cart_damping", 6)
        staged[2] = _field(cmd, "add_tcp_ft", 6)
        k, zeta, wrench = staged[:, FRI_TO_XYZ]
        k, zeta = np.minimum(np.maximum(np.stack((k, zeta)), 0.0), self._cart_gain_limits)

        rot_t = self._tcp_rot.T
        jac, jac_t = self._jac, self._jac_t
        mujoco.mj_jacSite(m, d, jac[:3], jac[3:], self._tcp)
        np.matmul(rot_t, jac.reshape(2, 3, JOINT_COUNT), out=jac_t.reshape(2, 3, JOINT_COUNT))

        # Pose error in the task frame: translation rotated in, rotation as the
        # rotation vector taking the current frame to the desired one.
        np.matmul(rot_t, frame[_POSITION_IN_FRAME12] - self._tcp_xpos, out=self._err[:3])
        self._rot_des[:] = frame[_ROTATION_IN_FRAME12]
        mujoco.mju_mat2Quat(self._quat_des, self._rot_des)
        mujoco.mju_normalize4(self._quat_des)
        mujoco.mju_mat2Quat(self._quat_cur, self._tcp_xmat)
        mujoco.mju_subQuat(self._err[3:], self._quat_des, self._quat_cur)

        if self._refresh_now or not self._cart_terms_fresh:
            self._refresh_cartesian_terms(jac_t)
        apparent_mass = self._apparent_mass
        damping = np.maximum(
            2.0 * zeta * np.sqrt(k * apparent_mass), self._min_damping_rate * apparent_mass
        )
        task_wrench = k * self._err - damping * (jac_t @ self._qvel) + wrench
        np.matmul(task_wrench, jac_t, out=self._tau)
        self._tau += self._null_damping @ self._qvel
        self._tau += self._bias

    def _refresh_cartesian_terms(self, jac_t: np.ndarray) -> None:
        """Apparent mass per task axis and the null-space damping matrix at the current pose.

        Apparent mass: 1 / diag(J_t M^-1 J_t^T). Null-space damping: joint
        damping -c M_ii qdot through the projector I - J^T (J J^T)^-1 J, so it
        damps only the elbow's self-motion and neither pulls on the task axes
        nor changes a commanded force while the arm moves.
        """
        m, d = self._model, self._data
        mujoco.mj_solveM(m, d, self._minv_jt, jac_t)
        np.reciprocal((jac_t * self._minv_jt).sum(axis=1), out=self._apparent_mass)
        mujoco.mj_fullM(m, d, self._mass)
        joint_damping = self._joint_damping_rate * self._mass.diagonal()
        gram = self._gram
        np.matmul(jac_t, jac_t.T, out=gram)
        gram.flat[::7] += _WRENCH_DLS_DAMPING
        projector = np.eye(JOINT_COUNT) - jac_t.T @ np.linalg.solve(gram, jac_t)
        np.multiply(projector, -joint_damping, out=self._null_damping)  # -P diag(c M_ii)
        self._cart_terms_fresh = True

    # ------------------------------------------------------------------ external pushes
    def apply_external_wrench(self, site: str, force_n, torque_nm=(0.0, 0.0, 0.0)) -> None:
        """Push at ``site`` ("handle", "knob", "tcp", ...) with a world-frame force (N) and torque (Nm).

        Persistent (and moving with the site) until ``clear_external_wrench``;
        a second call for the same site replaces its wrench, pushes at
        different sites add up.
        """
        site_id = self._site_id(site)
        force = np.asarray(force_n, dtype=float)
        torque = np.asarray(torque_nm, dtype=float)
        if force.shape != (3,) or torque.shape != (3,):
            raise ArmPhysicsError(
                f"force_n and torque_nm must have 3 values each, got {force.shape} and {torque.shape}"
            )
        if not (np.isfinite(force).all() and np.isfinite(torque).all()):
            raise ArmPhysicsError("external wrench must be finite")
        self._pushes[site_id] = (force.copy(), torque.copy())
        self._update_push_torques()

    def clear_external_wrench(self, site: str | None = None) -> None:
        """Release the push at ``site``, or every push when ``site`` is None."""
        if site is None:
            self._pushes.clear()
        else:
            self._pushes.pop(self._site_id(site), None)
        self._update_push_torques()

    def _apply_pushes(self) -> None:
        """Start this step's body forces: clear the last step's, then add the pushes."""
        d = self._data
        if self._xfrc_dirty:
            d.xfrc_applied[:] = 0.0
            self._xfrc_dirty = False
        if not self._pushes:
            return
        self._xfrc_dirty = True
        self._update_push_torques()
        for site_id, (force, torque) in self._pushes.items():
            body = self._model.site_bodyid[site_id]
            moment = np.zeros(3)  # xfrc_applied acts at the body's CoM
            mujoco.mju_cross(moment, d.site_xpos[site_id] - d.xipos[body], force)
            d.xfrc_applied[body, :3] += force
            d.xfrc_applied[body, 3:] += torque + moment

    def _update_push_torques(self) -> None:
        self._tau_push[:] = 0.0
        d = self._data
        for site_id, (force, torque) in self._pushes.items():
            mujoco.mj_applyFT(
                self._model, d, force, torque, d.site_xpos[site_id],
                self._model.site_bodyid[site_id], self._tau_push,
            )

    # ------------------------------------------------------------------ contacts
    def _collect_contact_results(self) -> None:
        """Joint torques of all contacts and the plane-on-board normal force, from the solved step."""
        d = self._data
        self._tau_contact[:] = 0.0
        self._normal_force_n = 0.0
        self._friction_limit_n = 0.0
        if d.ncon == 0:
            return
        # Constraint rows come as equality, friction, limit, then contact rows.
        first, nefc = d.ne + d.nf + d.nl, d.nefc
        jac = d.efc_J[first * JOINT_COUNT : nefc * JOINT_COUNT].reshape(nefc - first, JOINT_COUNT)
        np.matmul(d.efc_force[first:nefc], jac, out=self._tau_contact)
        if not self._has_board:
            return
        contact = d.contact
        geoms = contact.geom
        address = contact.efc_address
        on_board = self._plane_board_pair[geoms[:, 0] * self._ngeom + geoms[:, 1]] & (address >= 0)
        # Elliptic cones: the first constraint row of a contact is its normal force.
        normal = d.efc_force[address[on_board]]
        self._normal_force_n = float(normal.sum())
        # MuJoCo mixes each pair's friction coefficient even for condim 1 contacts.
        self._friction_limit_n = float(normal @ contact.friction[on_board, 0])

    def _apply_sole_friction(self) -> None:
        """Coulomb friction of the board on the sliding sole, at the tcp (on the sole, under the iron).

        MuJoCo's own soft friction makes a sliding sole hop (the normal force
        chatters between 0 and twice its mean, whatever the solver settings),
        so sole and board have condim 1 in the MJCF and the friction is added here.

        f = -(sum mu_i N_i) v_t / sqrt(|v_t|^2 + v_eps^2), N_i from the last step; the
        regularisation v_eps makes it a stiff damper near rest (MuJoCo's own
        friction creeps as well: no true stiction), its slope capped for
        stability by the sole's apparent mass.
        """
        self._tau_friction[:] = 0.0
        friction_limit = self._friction_limit_n  # sum of mu_i N_i over the sole's contacts
        if friction_limit <= 0.0:
            self._sole_terms_fresh = False
            return
        m, d = self._model, self._data
        mujoco.mj_jacSite(m, d, self._jacp_sole, None, self._tcp)
        velocity = self._jacp_sole @ self._qvel
        normal = self._board_normal
        velocity -= (velocity @ normal) * normal
        slope = friction_limit / math.sqrt(float(velocity @ velocity) + SOLE_FRICTION_V_EPS_M_S**2)
        # Near rest the friction is an explicit damper; keep it below half the
        # rate that would reverse the sole's velocity within one step.
        # 1 / apparent mass of the sole along its sliding direction: u^T (J M^-1 J^T) u;
        # near rest the tangential trace, which bounds it for every direction.
        inverse_mass = self._sole_inverse_mass
        if self._refresh_now or not self._sole_terms_fresh:
            mujoco.mj_solveM(m, d, self._minv_jp_sole, self._jacp_sole)
            np.matmul(self._minv_jp_sole, self._jacp_sole.T, out=inverse_mass)
            self._sole_terms_fresh = True
        speed_sq = float(velocity @ velocity)
        if speed_sq > 1e-12:
            inverse_mass_along = float(velocity @ inverse_mass @ velocity) / speed_sq
        else:
            inverse_mass_along = float(inverse_mass.trace() - normal @ inverse_mass @ normal)
        slope = min(slope, 0.5 / (inverse_mass_along * m.opt.timestep))
        force = -slope * velocity
        moment = np.zeros(3)
        mujoco.mju_cross(moment, self._tcp_xpos - d.xipos[self._plane_body], force)
        d.xfrc_applied[self._plane_body, :3] += force
        d.xfrc_applied[self._plane_body, 3:] += moment
        self._xfrc_dirty = True
        mujoco.mj_applyFT(m, d, force, self._zero3, self._tcp_xpos, self._plane_body, self._tau_friction)

    def contact_normal_force_n(self) -> float:
        """Normal force of the plane on the board in the last step (N, >= 0; 0 without a board)."""
        return max(self._normal_force_n, 0.0)

    # ------------------------------------------------------------------ measurements
    def fill_measurement(self, msr) -> None:
        """Write the FRI robot-data fields into ``msr`` (a structured record or mutable mapping).

        Fields: msr_jnt_pos(7) rad; msr_cart_pos(12) tcp in base [R|p] row-major;
        msr_jnt_trq(7) Nm, the drive torques applied in the last step;
        est_ext_jnt_trq(7) Nm; est_ext_tcp_ft(6) [Fx,Fy,Fz,Tz,Ty,Tx] task frame;
        jacobian(42) 6x7 row-major, base frame, rows [X Y Z RZ RY RX];
        mass_matrix(49) row-major; gravity(7) Nm (torques holding the arm and tool).
        """
        m, d = self._model, self._data
        msr["msr_jnt_pos"] = d.qpos
        msr["msr_cart_pos"] = frame12_from_pose(self.tcp_pose())
        msr["msr_jnt_trq"] = self._tau_applied
        tau_ext = self._tau_contact + self._tau_push + self._tau_friction
        msr["est_ext_jnt_trq"] = tau_ext

        mujoco.mj_jacSite(m, d, self._jac[:3], self._jac[3:], self._tcp)
        msr["est_ext_tcp_ft"] = self._external_tcp_wrench(tau_ext)[FRI_TO_XYZ]
        msr["jacobian"] = self._jac[FRI_TO_XYZ].reshape(42)

        mujoco.mj_fullM(m, d, self._mass)
        msr["mass_matrix"] = self._mass.reshape(49)
        msr["gravity"] = self.gravity_torques_nm()

    def _external_tcp_wrench(self, tau_ext: np.ndarray) -> np.ndarray:
        """Task-frame wrench [f; t] at the tcp explaining tau_ext: (J_t J_t^T + eps) w = J_t tau_ext.

        Expects self._jac to hold the current world-frame tcp Jacobian.
        """
        jac_t = self._jac_t
        np.matmul(self._tcp_rot.T, self._jac.reshape(2, 3, JOINT_COUNT), out=jac_t.reshape(2, 3, JOINT_COUNT))
        gram = self._gram
        np.matmul(jac_t, jac_t.T, out=gram)
        gram.flat[::7] += _WRENCH_DLS_DAMPING
        mujoco.mju_cholFactor(gram, 0.0)
        wrench = np.empty(6)
        mujoco.mju_cholSolve(wrench, gram, jac_t @ tau_ext)
        return wrench

    def gravity_torques_nm(self) -> np.ndarray:
        """Joint torques (7, Nm) that hold the arm and tool against gravity at the current pose."""
        d = self._data
        lever = d.subtree_com[self._jnt_body] - d.xanchor
        axis = d.xaxis
        # axis . (lever x m g) = m g . (axis x lever), written out (np.cross is slow on small arrays)
        ax, ay, az = axis[:, 0], axis[:, 1], axis[:, 2]
        lx, ly, lz = lever[:, 0], lever[:, 1], lever[:, 2]
        gx, gy, gz = self._gravity
        moment = gx * (ay * lz - az * ly) + gy * (az * lx - ax * lz) + gz * (ax * ly - ay * lx)
        return -self._subtree_mass * moment

    def tcp_pose(self) -> np.ndarray:
        """Current tcp frame in the base frame (4x4, metres)."""
        return self._site_pose(self._data, self._tcp)

    def forward_kinematics(self, q_rad, site: str = "tcp") -> np.ndarray:
        """Pose (4x4) of ``site`` in the base frame at joint angles ``q_rad``; the live state is untouched."""
        scratch = self._scratch
        scratch.qpos[:] = self._checked_q(q_rad, check_limits=False)
        mujoco.mj_kinematics(self._model, scratch)
        return self._site_pose(scratch, self._site_id(site))

    def inverse_kinematics(
        self, pose, q_start_rad=None, tolerance_m: float = 1e-6, max_iterations: int = 200
    ) -> np.ndarray:
        """Joint angles (7, rad) putting the tcp at ``pose`` (4x4), damped least squares from ``q_start_rad``.

        Starts from the current joint angles by default; keeps the result
        inside the joint ranges. Raises ArmPhysicsError if it does not converge.
        """
        target = np.asarray(pose, dtype=float)
        if target.shape != (4, 4):
            raise ArmPhysicsError(f"pose must be a 4x4 matrix, got shape {target.shape}")
        m, scratch = self._model, self._scratch
        q = self._data.qpos.copy() if q_start_rad is None else self._checked_q(q_start_rad, check_limits=False)
        low, high = m.jnt_range[:, 0], m.jnt_range[:, 1]
        jac = np.zeros((6, JOINT_COUNT))
        quat_cur, quat_des, err = np.zeros(4), np.zeros(4), np.zeros(6)
        mujoco.mju_mat2Quat(quat_des, np.ascontiguousarray(target[:3, :3]).reshape(9))
        for _ in range(max_iterations):
            scratch.qpos[:] = q
            mujoco.mj_kinematics(m, scratch)
            mujoco.mj_comPos(m, scratch)
            err[:3] = target[:3, 3] - scratch.site_xpos[self._tcp]
            mujoco.mju_mat2Quat(quat_cur, scratch.site_xmat[self._tcp])
            mujoco.mju_subQuat(err[3:], quat_des, quat_cur)
            err[3:] = scratch.site_xmat[self._tcp].reshape(3, 3) @ err[3:]  # to world
            if np.abs(err).max() < tolerance_m:
                return q
            mujoco.mj_jacSite(m, scratch, jac[:3], jac[3:], self._tcp)
            q = np.clip(q + jac.T @ np.linalg.solve(jac @ jac.T + 1e-6 * np.eye(6), err), low, high)
        raise ArmPhysicsError(
            f"inverse kinematics did not converge (error {np.abs(err).max():.2e} after {max_iterations} iterations)"
        )

    # ------------------------------------------------------------------ F/T sensor and tool truth
    def sensor_wrench(self) -> np.ndarray:
        """[fx, fy, fz, tx, ty, tz] (N, Nm) in the F/T sensor frame: the tool side's wrench on the sensor."""
        data = self._data.sensordata
        out = np.empty(6)
        # MuJoCo reports the force of the parent on the child; the sensor feels the opposite.
        out[:3] = -data[self._ft_force_adr : self._ft_force_adr + 3]
        out[3:] = -data[self._ft_torque_adr : self._ft_torque_adr + 3]
        return out

    def sensor_rotation(self) -> np.ndarray:
        """Orientation of the sensor frame in the base frame (3x3): v_base = R @ v_sensor."""
        return self._data.site_xmat[self._ft_site].reshape(3, 3).copy()

    def sensor_in_flange(self) -> np.ndarray:
        """Fixed pose (4x4) of the sensor frame in the flange frame."""
        flange = self._site_pose(self._data, self._flange)
        sensor = self._site_pose(self._data, self._ft_site)
        return np.linalg.solve(flange, sensor)

    def tool_mass_kg(self) -> float:
        """True mass below the sensing origin (adapter + plane), kg."""
        return float(self._model.body_subtreemass[self._ft_body])

    def tool_com_sensor_m(self) -> np.ndarray:
        """True centre of mass of the load below the sensor, in the sensor frame (3, m)."""
        d = self._data
        rot = d.site_xmat[self._ft_site].reshape(3, 3)
        return rot.T @ (d.subtree_com[self._ft_body] - d.site_xpos[self._ft_site])

    # ------------------------------------------------------------------ helpers
    def _site_id(self, site: str) -> int:
        site_id = mujoco.mj_name2id(self._model, mujoco.mjtObj.mjOBJ_SITE, site)
        if site_id < 0:
            names = [self._model.site(i).name for i in range(self._model.nsite)]
            raise ArmPhysicsError(f"unknown site {site!r}: the model has {names}")
        return site_id

    @staticmethod
    def _site_pose(data: mujoco.MjData, site_id: int) -> np.ndarray:
        pose = np.eye(4)
        pose[:3, :3] = data.site_xmat[site_id].reshape(3, 3)
        pose[:3, 3] = data.site_xpos[site_id]
        return pose

    def _checked_q(self, q_rad, check_limits: bool = True) -> np.ndarray:
        q = np.asarray(q_rad, dtype=float)
        if q.shape != (JOINT_COUNT,):
            raise ArmPhysicsError(f"joint angles must have 7 values, got shape {q.shape}")
        if not np.isfinite(q).all():
            raise ArmPhysicsError("joint angles must be finite")
        if check_limits:
            low, high = self._model.jnt_range[:, 0], self._model.jnt_range[:, 1]
            outside = np.flatnonzero((q < low) | (q > high))
            if outside.size:
                j = outside[0]
                raise ArmPhysicsError(
                    f"joint {self._model.joint(j).name} at {np.rad2deg(q[j]):.1f} deg is outside its range "
                    f"[{np.rad2deg(low[j]):.0f}, {np.rad2deg(high[j]):.0f}] deg"
                )
        return q


__all__ = [
    "ArmPhysics",
    "ArmPhysicsError",
    "CART_IMP",
    "CONTROL_MODES",
    "JNT_IMP",
    "POSITION",
    "SCENES",
]
