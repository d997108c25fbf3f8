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

Cost per cycle: a step is one mj_step plus a few dozen small numpy calls
(each ~0.5-1 us, far more than its arithmetic), so the code minimises calls:
every array is preallocated and written with out=; MjData views are made
once; command records are read from their bytes and only changed fields are
converted; the tcp Jacobian is computed once per state and shared by the
control law, the sole friction and fill_measurement; the Cartesian law is two
matrix products; 3-vectors of the friction are Python floats; the FRI
gravity field is -M J_com^T g from one mj_jacSubtreeCom; the measurement is
staged in one float64 buffer and copied into the FRI record in two calls.
"""
from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path
from typing import NamedTuple

import mujoco
import numpy as np

from drivers.fri.codec import FRI_TO_XYZ  # [x y z A B C] / [Fx Fy Fz Tz Ty Tx] <-> [x y z rx ry rz]
from sim.kinematics import JOINT_COUNT, JOINT_MAX_TORQUE_NM

POSITION = 1  # FRI robot.control values
CART_IMP = 2
JNT_IMP = 3
CONTROL_MODES = {POSITION: "POSITION", CART_IMP: "CART_IMP", JNT_IMP: "JNT_IMP"}

MODELS_DIR = Path(__file__).resolve().parent / "models"
SCENES = {"planing": "scene_planing.xml", "bare": "scene_bare.xml"}

#: FRI [R|p] 12-vector -> [p; R row-major].
_TARGET_FROM_FRAME12 = np.array([3, 7, 11, 0, 1, 2, 4, 5, 6, 8, 9, 10])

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


class _RecordFields:
    """Reads a few float fields of 0-d structured records (FRI commands) from their bytes.

    ``changed(cmd)`` answers per field whether its bytes differ from the last
    record seen, with the new float32 values, or None when ``cmd`` is not a
    record with those fields as little-endian float32 (read it with _field
    then). Slicing the record's bytes costs far less than indexing numpy
    fields, and an unchanged field (gains held for a whole trajectory,
    every physics step of a multi-step FRI cycle) needs no work at all.
    """

    def __init__(self, fields: tuple[tuple[str, int], ...]) -> None:
        self._fields = fields
        self._dtype: np.dtype | None = None
        self._spans: tuple[tuple[int, int], ...] | None = None
        self._raw = b""
        self._parts: list[bytes | None] = [None] * len(fields)

    def forget(self) -> None:
        """Treat every field as changed at the next read."""
        self._raw = b""
        self._parts = [None] * len(self._fields)

    def changed(self, cmd) -> list[np.ndarray | None] | None:
        if not (isinstance(cmd, np.void) or (isinstance(cmd, np.ndarray) and cmd.shape == ())):
            return None
        if cmd.dtype is not self._dtype:
            self._dtype, self._spans = cmd.dtype, self._float32_spans(cmd.dtype)
            self.forget()
        spans = self._spans
        if spans is None:
            return None
        raw = cmd.tobytes()
        if raw == self._raw:
            return [None] * len(spans)
        self._raw = raw
        out: list[np.ndarray | None] = []
        for i, (start, stop) in enumerate(spans):
            part = raw[start:stop]
            if part == self._parts[i]:
                out.append(None)
            else:
                self._parts[i] = part
                out.append(np.frombuffer(part, dtype="<f4"))
        return out

    def _float32_spans(self, dtype: np.dtype) -> tuple[tuple[int, int], ...] | None:
        fields = dtype.fields or {}
        spans = []
        for name, size in self._fields:
            if name not in fields:
                return None
            sub, offset = fields[name][:2]
            if sub.base != np.dtype("<f4") or sub.shape != (size,):
                return None
            spans.append((offset, offset + 4 * size))
        return tuple(spans)


class _Push(NamedTuple):
    """A persistent external wrench at a site, with views of where it acts."""

    force: np.ndarray  # world frame, N
    torque: np.ndarray  # world frame, Nm
    force_list: list[float]  # the same as Python floats, for the per-step body force
    torque_list: list[float]
    site_xpos: np.ndarray
    body: int
    body_com: np.ndarray
    body_xfrc: np.ndarray


_CART_FIELDS = (("cart_pos", 12), ("cart_stiffness", 6), ("cart_damping", 6), ("add_tcp_ft", 6))
_JNT_IMP_FIELDS = (("jnt_pos", 7), ("add_jnt_trq", 7), ("jnt_stiffness", 7), ("jnt_damping", 7))
_POSITION_FIELDS = (("jnt_pos", 7),)

#: The FRI robot-data fields fill_measurement writes, in the order of its
#: float64 staging buffer (FRI's own order), with their sizes.
MEASUREMENT_FIELDS = (
    ("msr_jnt_pos", 7),
    ("msr_cart_pos", 12),
    ("msr_jnt_trq", 7),
    ("est_ext_jnt_trq", 7),
    ("est_ext_tcp_ft", 6),
    ("jacobian", 42),
    ("mass_matrix", 49),
    ("gravity", 7),
)


def _record_runs(dtype: np.dtype) -> list[tuple[int, int, int]] | None:
    """(first staging index, end staging index, byte offset) of each run of MEASUREMENT_FIELDS
    that lies in ``dtype`` as consecutive float32 values in staging order; None if a field is
    missing or not float32 of its size."""
    fields = dtype.fields or {}
    runs: list[list[int]] = []
    index = 0
    for name, size in MEASUREMENT_FIELDS:
        if name not in fields:
            return None
        sub, offset = fields[name][:2]
        if sub.base != np.dtype("<f4") or sub.shape != (size,):
            return None
        if runs and runs[-1][2] + 4 * (index - runs[-1][0]) == offset:  # continues the last run
            runs[-1][1] = index + size
        else:
            runs.append([index, index + size, offset])
        index += size
    return [tuple(run) for run in runs]


_REQUIRED_NAMES = {
    mujoco.mjtObj.mjOBJ_SITE: ("tcp", "flange", "ft_site", "knob", "handle"),
    mujoco.mjtObj.mjOBJ_BODY: ("ft_sensor", "hand_plane"),
    mujoco.mjtObj.mjOBJ_SENSOR: ("ft_force", "ft_torque"),
    mujoco.mjtObj.mjOBJ_KEY: ("home",),
}


def _inertia_diagonal_addresses(m: mujoco.MjModel) -> np.ndarray:
    """Indices of the joint-space inertia's diagonal in MjData.M (rows in compressed sparse form)."""
    addresses = np.empty(m.nv, dtype=np.intp)
    for i in range(m.nv):
        row = range(m.M_rowadr[i], m.M_rowadr[i] + m.M_rownnz[i])
        addresses[i] = next(k for k in row if m.M_colind[k] == i)
    return addresses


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
    derived from them (kinematics, mass matrix, bias forces) are current;
    contact forces and the F/T sensor belong to the step just taken. The
    tcp Jacobian is computed at most once per state, on first use (by the
    next step's control law, its sole friction or fill_measurement).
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
        self._site_ids: dict[str, int] = {}
        m.opt.timestep = timestep_s
        self._data = mujoco.MjData(m)
        self._scratch = mujoco.MjData(m)
        self._min_damping_rate = float(min_damping_rate_per_s)
        self._joint_damping_rate = float(joint_damping_rate_per_s)

        self._tcp = self._site_id("tcp")
        self._flange = self._site_id("flange")
        self._ft_site = self._site_id("ft_site")
        self._ft_body = m.body("ft_sensor").id
        # Geom pairs (as geom1 * ngeom + geom2) of the tool below the sensor and the board.
        is_plane = np.isin(m.geom_bodyid, [m.body("hand_plane").id, self._ft_body])
        board = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "board")  # -1: no board
        pair_table = np.zeros((m.ngeom, m.ngeom), dtype=bool)
        if board >= 0:
            pair_table[board, is_plane] = pair_table[is_plane, board] = True
        self._has_board = board >= 0
        self._plane_body = m.body("hand_plane").id
        self._plane_board_keys = frozenset(np.flatnonzero(pair_table.reshape(-1)).tolist())
        self._geom_pair_key = np.array([m.ngeom, 1], dtype=np.int32)
        self._ft_force_adr = m.sensor_adr[m.sensor("ft_force").id]
        self._ft_torque_adr = m.sensor_adr[m.sensor("ft_torque").id]
        self._home_key = m.key("home").id
        # The sole friction acts at the tcp on the plane body; its joint torques
        # are J_tcp^T f only if both ride on the same rigid part of the arm.
        if m.body_weldid[m.site_bodyid[self._tcp]] != m.body_weldid[self._plane_body]:
            raise ArmPhysicsError(f"scene {path}: the tcp site must be rigidly attached to the hand_plane body")

        n = JOINT_COUNT
        self._dt = float(timestep_s)
        self._max_torque = JOINT_MAX_TORQUE_NM.astype(float)
        self._neg_max_torque = -self._max_torque
        self._diag_adr = _inertia_diagonal_addresses(m)
        # Gravity torques are -M J_com^T g, J_com the Jacobian of the centre of
        # mass of everything the first joint carries (mass M).
        self._arm_body = int(m.jnt_bodyid[0])
        self._neg_arm_weight = -m.body_subtreemass[self._arm_body] * m.opt.gravity
        self._jac_com = np.zeros((3, n))

        self._jac = np.zeros((6, n))  # world-frame tcp Jacobian [linear; angular]
        self._jacp, self._jacr = self._jac[:3], self._jac[3:]
        self._jac_pairs = self._jac.reshape(2, 3, n)
        # Cartesian law as two products over one buffer z = [w; err; qdot; 1]:
        # w = B z[6:] = K err - D J_t qdot + F is the task wrench, then
        # tau = z[:-1] @ A with A = [J_t; 0; N^T] (J_t the task-frame Jacobian,
        # N the null-space damping matrix).
        self._law_z = np.zeros(13 + n)
        self._law_z[-1] = 1.0
        self._law_wrench, self._law_y, self._law_x = self._law_z[:6], self._law_z[6:], self._law_z[:-1]
        self._err_p, self._err_r, self._law_qd = self._law_z[6:9], self._law_z[9:12], self._law_z[12:-1]
        self._law_a = np.zeros((12 + n, n))
        self._jac_t = self._law_a[:6]
        self._jac_t_pairs = self._jac_t.reshape(2, 3, n)
        self._null_damping_t = self._law_a[12:]
        self._law_b = np.zeros((6, 7 + n))
        self._law_b_stiffness = self._law_b.reshape(-1)[0 : 6 * (7 + n) : 8 + n]  # its diagonal, 6 values
        self._law_b_damped_jac = self._law_b[:, 6 : 6 + n]
        self._law_b_force = self._law_b[:, 6 + n]
        self._neg_damping_col = np.zeros((6, 1))
        self._p_err_world = np.zeros(3)
        self._minv_jt = np.zeros((6, n))
        self._inertia = np.zeros(n)  # diagonal of the joint-space inertia (kg m^2)
        self._gram = np.zeros((6, 6))
        self._dls_eye = _WRENCH_DLS_DAMPING * np.eye(6)
        self._wrench_rhs = np.zeros(6)
        self._wrench = np.zeros(6)
        self._tau = np.zeros(n)
        self._tau_contact = np.zeros(n)
        self._tau_push = np.zeros(n)
        self._tau_friction = np.zeros(n)
        self._friction_applied = False
        self._minv_jp_sole = np.zeros((3, n))
        self._sole_inverse_mass = np.zeros((3, 3))  # J M^-1 J^T of the tcp's linear motion
        self._sole_inverse_mass_list = [0.0] * 9
        self._sole_velocity = np.zeros(3)
        self._quat_cur = np.zeros(4)
        self._quat_des = np.zeros(4)
        self._target = np.zeros(12)  # desired tcp [p; R row-major]
        self._p_des, self._rot_des = self._target[:3], self._target[3:]
        self._cart_gains = np.zeros((3, 6))  # FRI order: stiffness, damping, add_tcp_ft
        self._k_zeta = np.zeros((2, 6))  # [x, y, z, rx, ry, rz], clamped
        self._apparent_mass = np.ones(6)  # kg and kg m^2 per task axis
        self._jnt_q_des = np.zeros(n)
        self._jnt_tau_add = np.zeros(n)
        self._jnt_k = np.zeros(n)
        self._jnt_zeta = np.zeros(n)
        self._jnt_tmp = np.zeros(n)
        self._cart_reader = _RecordFields(_CART_FIELDS)
        self._jnt_imp_reader = _RecordFields(_JNT_IMP_FIELDS)
        self._position_reader = _RecordFields(_POSITION_FIELDS)
        self._steps_until_refresh = 0
        self._refresh_now = True
        self._cart_terms_fresh = False
        self._cart_damping_fresh = False
        self._sole_terms_fresh = False
        self._jac_fresh = False
        self._cart_gain_limits = np.vstack((MAX_CART_STIFFNESS, np.full(6, MAX_NORMALISED_DAMPING)))
        self._normal_force_n = 0.0
        self._friction_limit_n = 0.0
        self._pushes: dict[int, _Push] = {}
        self._push_site_views: dict[int, tuple] = {}
        self._push_torques_stale = False
        self._xfrc_dirty = True  # xfrc_applied may hold pushes (forces other than the sole friction's)
        self._msr_target = None  # the last measurement record and how to write into it
        self._msr_runs: list[tuple[np.ndarray, np.ndarray]] = []
        self._msr_values = np.zeros(sum(size for _, size in MEASUREMENT_FIELDS))
        self._msr_views: dict[str, np.ndarray] = {}
        index = 0
        for name, size in MEASUREMENT_FIELDS:
            self._msr_views[name] = self._msr_values[index : index + size]
            index += size
        views = self._msr_views
        cart = views["msr_cart_pos"].reshape(3, 4)
        self._msr_cart_rot, self._msr_cart_p = cart[:, :3], cart[:, 3]
        self._msr_jacobian = views["jacobian"].reshape(6, n)
        self._msr_mass = views["mass_matrix"].reshape(n, n)
        # Views into MjData's fixed buffers, made once: each attribute access
        # of the bindings builds a new array object, which adds up at 1 kHz.
        d = self._data
        self._qpos, self._qvel, self._bias = d.qpos, d.qvel, d.qfrc_bias
        self._qfrc_applied = d.qfrc_applied  # the clamped drive torques of the step
        self._xfrc = d.xfrc_applied
        self._xfrc_plane = d.xfrc_applied[self._plane_body]
        self._plane_com = d.xipos[self._plane_body]
        self._mass_sparse = d.M
        self._tcp_xpos, self._tcp_xmat = d.site_xpos[self._tcp], d.site_xmat[self._tcp]
        self._tcp_rot = self._tcp_xmat.reshape(3, 3)
        self._tcp_rot_t = self._tcp_rot.T
        self._instability_warnings = [
            d.warning[int(w)]
            for w in (mujoco.mjtWarning.mjWARN_BADQPOS, mujoco.mjtWarning.mjWARN_BADQVEL, mujoco.mjtWarning.mjWARN_BADQACC)
        ]
        self._instabilities_seen = 0
        self.reset()
        # The board is static (no joints): its top-face normal, once, after the first kinematics.
        self._board_normal = d.geom_xmat[board].reshape(3, 3)[:, 2].copy() if board >= 0 else np.zeros(3)
        self._board_normal_list = self._board_normal.tolist()

    # ------------------------------------------------------------------ state
    @property
    def model(self) -> mujoco.MjModel:
        """The MuJoCo model (read it, e.g. to draw the scene; do not change it while stepping)."""
        return self._model

    @property
    def data(self) -> mujoco.MjData:
        """The live MuJoCo data (read only, for viewers: the tcp Jacobian is cached per step)."""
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
        self._push_torques_stale = False
        self._tau_friction[:] = 0.0
        self._friction_applied = False
        self._xfrc_dirty = True
        self._steps_until_refresh = 0
        self._cart_terms_fresh = self._sole_terms_fresh = self._cart_damping_fresh = False
        self._jac_fresh = False
        # Settle the derived quantities as if the arm were held at rest, so the
        # F/T sensor reads the static tool weight from the first cycle on.
        mujoco.mj_forward(m, d)
        d.qfrc_applied[:] = d.qfrc_bias
        mujoco.mj_forward(m, d)
        self._collect_contact_results()

    # ------------------------------------------------------------------ stepping
    def _instability_count(self) -> int:
        w_pos, w_vel, w_acc = self._instability_warnings
        return w_pos.number + w_vel.number + w_acc.number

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
        if not math.isfinite(np.add.reduce(tau)):  # one reduction catches any NaN or inf
            raise ArmPhysicsError("the command produced a non-finite joint torque (NaN or inf in the command?)")
        np.maximum(tau, self._neg_max_torque, out=tau)
        np.minimum(tau, self._max_torque, out=self._qfrc_applied)
        m, d = self._model, self._data
        self._apply_pushes()
        self._apply_sole_friction()
        mujoco.mj_step2(m, d)
        self._collect_contact_results()
        mujoco.mj_step1(m, d)
        self._jac_fresh = False
        if self._instability_count() != self._instabilities_seen:
            # MuJoCo has already reset the state to qpos0: say so instead of jumping silently.
            self._instabilities_seen = self._instability_count()
            raise ArmPhysicsError(
                f"the physics became unstable at t = {d.time:.3f} s and MuJoCo reset the arm to "
                "all-zero joint angles; call reset()"
            )

    def _fresh_jacobians(self) -> None:
        """World-frame tcp Jacobian (self._jac) and its task-frame rotation (self._jac_t), once per state."""
        if self._jac_fresh:
            return
        mujoco.mj_jacSite(self._model, self._data, self._jacp, self._jacr, self._tcp)
        np.matmul(self._tcp_rot_t, self._jac_pairs, out=self._jac_t_pairs)
        self._jac_fresh = True

    def _joint_inertia(self) -> np.ndarray:
        """Diagonal of the joint-space inertia matrix (7, kg m^2), from MuJoCo's sparse M."""
        return self._mass_sparse.take(self._diag_adr, out=self._inertia)

    def _joint_position(self, cmd) -> None:
        changed = self._position_reader.changed(cmd)
        if changed is None:
            self._jnt_q_des[:] = _field(cmd, "jnt_pos", JOINT_COUNT)
        elif changed[0] is not None:
            self._jnt_q_des[:] = changed[0]
        inertia = self._joint_inertia()
        w = POSITION_BANDWIDTH_RAD_S
        tau, tmp = self._tau, self._jnt_tmp
        np.subtract(self._jnt_q_des, self._qpos, out=tau)
        tau *= w * w
        np.multiply(self._qvel, 2.0 * w, out=tmp)
        tau -= tmp
        tau *= inertia
        tau += self._bias

    def _joint_impedance(self, cmd) -> None:
        changed = self._jnt_imp_reader.changed(cmd)
        if changed is None:
            changed = [_field(cmd, name, size) for name, size in _JNT_IMP_FIELDS]
        q_des, tau_add, k, zeta = changed
        if q_des is not None:
            self._jnt_q_des[:] = q_des
        if tau_add is not None:
            self._jnt_tau_add[:] = tau_add
        if k is not None:
            np.minimum(np.maximum(k, 0.0), MAX_JNT_STIFFNESS_NM_RAD, out=self._jnt_k)
        if zeta is not None:
            np.minimum(np.maximum(zeta, 0.0), MAX_NORMALISED_DAMPING, out=self._jnt_zeta)
        k, tau, tmp = self._jnt_k, self._tau, self._jnt_tmp
        inertia = self._joint_inertia()
        damping = np.maximum(2.0 * self._jnt_zeta * np.sqrt(k * inertia), self._min_damping_rate * inertia)
        np.subtract(self._jnt_q_des, self._qpos, out=tau)
        tau *= k
        np.multiply(damping, self._qvel, out=tmp)
        tau -= tmp
        tau += self._jnt_tau_add
        tau += self._bias

    def _cartesian_impedance(self, cmd) -> None:
        changed = self._cart_reader.changed(cmd)
        if changed is None:
            changed = [_field(cmd, name, size) for name, size in _CART_FIELDS]
        frame, stiffness, damping, wrench = changed
        if frame is not None:
            self._set_cartesian_target(frame)
        if stiffness is not None or damping is not None or wrench is not None:
            self._set_cartesian_gains(stiffness, damping, wrench)

        self._fresh_jacobians()
        # Pose error in the task frame: translation rotated in, rotation as the
        # rotation vector taking the current frame to the desired one.
        np.subtract(self._p_des, self._tcp_xpos, out=self._p_err_world)
        np.matmul(self._p_err_world, self._tcp_rot, out=self._err_p)
        mujoco.mju_mat2Quat(self._quat_cur, self._tcp_xmat)
        mujoco.mju_subQuat(self._err_r, self._quat_des, self._quat_cur)

        if self._refresh_now or not self._cart_terms_fresh:
            self._refresh_cartesian_terms()
        if not self._cart_damping_fresh:
            self._update_cartesian_damping()
        # tau = J_t^T (K err - D J_t qdot + F) + N qdot + qfrc_bias
        np.multiply(self._neg_damping_col, self._jac_t, out=self._law_b_damped_jac)
        np.copyto(self._law_qd, self._qvel)
        np.matmul(self._law_b, self._law_y, out=self._law_wrench)
        np.matmul(self._law_x, self._law_a, out=self._tau)
        self._tau += self._bias

    def _set_cartesian_target(self, frame: np.ndarray) -> None:
        """Desired tcp position and orientation (quaternion) from an FRI 12-vector [R|p]."""
        self._target[:] = frame[_TARGET_FROM_FRAME12]
        mujoco.mju_mat2Quat(self._quat_des, self._rot_des)
        mujoco.mju_normalize4(self._quat_des)

    def _set_cartesian_gains(self, stiffness, damping, wrench) -> None:
        """Stiffness and damping (reordered, clamped) and add_tcp_ft; None keeps a field's last value."""
        staged = self._cart_gains
        for row, values in enumerate((stiffness, damping, wrench)):
            if values is not None:
                staged[row] = values
        reordered = staged[:, FRI_TO_XYZ]
        np.minimum(np.maximum(reordered[:2], 0.0), self._cart_gain_limits, out=self._k_zeta)
        self._law_b_stiffness[:] = self._k_zeta[0]
        self._law_b_force[:] = reordered[2]
        self._cart_damping_fresh = False

    def _update_cartesian_damping(self) -> None:
        """D = max(2 zeta sqrt(k m), c_min m) per task axis, from the current apparent masses."""
        k, zeta = self._k_zeta
        apparent_mass = self._apparent_mass
        damping = np.maximum(2.0 * zeta * np.sqrt(k * apparent_mass), self._min_damping_rate * apparent_mass)
        np.negative(damping, out=self._neg_damping_col[:, 0])
        self._cart_damping_fresh = True

    def _refresh_cartesian_terms(self) -> None:
        """Apparent mass per task axis and the null-space damping matrix at the current pose.

        Apparent mass: 1 / diag(J_t M^-1 J_t^T). Null-space damping: joint
        damping -c M_ii qdot through the projector I - J^T (J J^T)^-1 J, so it
        damps only the elbow's self-motion and neither pulls on the task axes
        nor changes a commanded force while the arm moves.
        """
        m, d = self._model, self._data
        jac_t = self._jac_t
        mujoco.mj_solveM(m, d, self._minv_jt, jac_t)
        np.reciprocal((jac_t * self._minv_jt).sum(axis=1), out=self._apparent_mass)
        joint_damping = self._joint_damping_rate * self._joint_inertia()
        gram = self._gram
        np.matmul(jac_t, jac_t.T, out=gram)
        gram += self._dls_eye
        projector = np.eye(JOINT_COUNT) - jac_t.T @ np.linalg.solve(gram, jac_t)
        self._null_damping_t[:] = (projector * -joint_damping).T  # N = -P diag(c M_ii)
        self._cart_terms_fresh = True
        self._cart_damping_fresh = False


    # ------------------------------------------------------------------ external pushes
    def apply_external_wrench(self, site: str, force_n, torque_nm=(0.0, 0.0, 0.0)) -> None:
        """Push at ``site`` ("handle", "knob", "tcp", ...) with a world-frame force (N) and torque (Nm).

        Persistent (and moving with the site) until ``clear_external_wrench``;
        a second call for the same site replaces its wrench, pushes at
        different sites add up.
        """
        site_id = self._site_id(site)
        force = np.array(force_n, dtype=float)
        torque = np.array(torque_nm, dtype=float)
        if force.shape != (3,) or torque.shape != (3,):
            raise ArmPhysicsError(
                f"force_n and torque_nm must have 3 values each, got {force.shape} and {torque.shape}"
            )
        force_list, torque_list = force.tolist(), torque.tolist()
        if not all(map(math.isfinite, force_list + torque_list)):
            raise ArmPhysicsError("external wrench must be finite")
        self._pushes[site_id] = _Push(force, torque, force_list, torque_list, *self._push_views(site_id))
        self._push_torques_stale = True

    def clear_external_wrench(self, site: str | None = None) -> None:
        """Release the push at ``site``, or every push when ``site`` is None."""
        if site is None:
            self._pushes.clear()
        else:
            self._pushes.pop(self._site_id(site), None)
        self._push_torques_stale = True

    def _push_views(self, site_id: int) -> tuple:
        """(site position, body id, body CoM, body's xfrc_applied row) views for pushes at ``site_id``."""
        views = self._push_site_views.get(site_id)
        if views is None:
            d, body = self._data, int(self._model.site_bodyid[site_id])
            views = self._push_site_views[site_id] = (d.site_xpos[site_id], body, d.xipos[body], d.xfrc_applied[body])
        return views

    def _apply_pushes(self) -> None:
        """Start this step's body forces: clear the last step's, then add the pushes.

        Without pushes only the sole friction's row can be set, and
        _apply_sole_friction overwrites or clears it, so nothing is cleared here.
        """
        if self._xfrc_dirty or (self._pushes and self._friction_applied):
            self._xfrc.fill(0.0)
            self._xfrc_dirty = False
            self._friction_applied = False
        if not self._pushes:
            return
        self._xfrc_dirty = True
        self._update_push_torques()
        for push in self._pushes.values():
            fx, fy, fz = push.force_list
            tx, ty, tz = push.torque_list
            px, py, pz = push.site_xpos.tolist()
            cx, cy, cz = push.body_com.tolist()
            rx, ry, rz = px - cx, py - cy, pz - cz  # xfrc_applied acts at the body's CoM
            wrench = (fx, fy, fz, tx + (ry * fz - rz * fy), ty + (rz * fx - rx * fz), tz + (rx * fy - ry * fx))
            np.add(push.body_xfrc, wrench, out=push.body_xfrc)

    def _update_push_torques(self) -> None:
        """Joint torques J^T [f; t] of the pushes at the current state."""
        self._tau_push.fill(0.0)
        m, d = self._model, self._data
        for push in self._pushes.values():
            mujoco.mj_applyFT(m, d, push.force, push.torque, push.site_xpos, push.body, self._tau_push)
        self._push_torques_stale = False

    # ------------------------------------------------------------------ contacts
    def _collect_contact_results(self) -> None:
        """Joint torques of all contacts and the plane-on-board normal force, from the solved step."""
        d = self._data
        self._normal_force_n = 0.0
        self._friction_limit_n = 0.0
        if d.ncon == 0:
            self._tau_contact.fill(0.0)
            return
        contact = d.contact
        addresses = contact.efc_address.tolist()  # first constraint row of each contact, -1: excluded
        rows = [address for address in addresses if address >= 0]
        if not rows:
            self._tau_contact.fill(0.0)
            return
        # Constraint rows come as equality, friction, limit, then contact rows in contact order.
        first = min(rows)
        efc_force = d.efc_force
        nefc = len(efc_force)
        jac = d.efc_J[first * JOINT_COUNT : nefc * JOINT_COUNT].reshape(nefc - first, JOINT_COUNT)
        np.matmul(efc_force[first:], jac, out=self._tau_contact)
        if not self._has_board:
            return
        # A Python loop over the few contacts costs less than numpy's masks here.
        keys = (contact.geom @ self._geom_pair_key).tolist()
        board_pairs = self._plane_board_keys
        selected = [i for i, key in enumerate(keys) if key in board_pairs and addresses[i] >= 0]
        if not selected:
            return
        forces = efc_force.tolist()
        friction = contact.friction[:, 0].tolist()
        normal_sum = friction_limit = 0.0
        for i in selected:
            # Elliptic cones: the first constraint row of a contact is its normal force.
            normal = forces[addresses[i]]
            normal_sum += normal
            # MuJoCo mixes each pair's friction coefficient even for condim 1 contacts.
            friction_limit += normal * friction[i]
        self._normal_force_n = normal_sum
        self._friction_limit_n = friction_limit

    def _apply_sole_friction(self) -> None:
        """Coulomb friction of the board on the sliding sole, at the tcp (on the sole, under the iron).

        MuJoCo's own soft friction makes a sliding sole hop (the normal force
        chatters between 0 and twice its mean, whatever the solver settings),
        so sole and board have condim 1 in the MJCF and the friction is added here.

        f = -(sum mu_i N_i) v_t / sqrt(|v_t|^2 + v_eps^2), N_i from the last step; the
        regularisation v_eps makes it a stiff damper near rest (MuJoCo's own
        friction creeps as well: no true stiction), its slope capped for
        stability by the sole's apparent mass. Three-vectors are Python floats
        here: cheaper than numpy calls at this size.
        """
        friction_limit = self._friction_limit_n  # sum of mu_i N_i over the sole's contacts
        if friction_limit <= 0.0:
            if self._friction_applied:  # last step's friction is still in the plane's row
                self._tau_friction.fill(0.0)
                self._xfrc_plane.fill(0.0)
                self._friction_applied = False
            self._sole_terms_fresh = False
            return
        self._fresh_jacobians()
        jacp = self._jacp
        vx, vy, vz = np.matmul(jacp, self._qvel, out=self._sole_velocity).tolist()
        nx, ny, nz = self._board_normal_list
        along_normal = vx * nx + vy * ny + vz * nz
        vx, vy, vz = vx - along_normal * nx, vy - along_normal * ny, vz - along_normal * nz
        speed_sq = vx * vx + vy * vy + vz * vz
        slope = friction_limit / math.sqrt(speed_sq + SOLE_FRICTION_V_EPS_M_S**2)
        # Near rest the friction is an explicit damper; keep it below half the
        # rate that would reverse the sole's velocity within one step.
        # 1 / apparent mass of the sole along its sliding direction: u^T (J M^-1 J^T) u;
        # near rest the tangential trace, which bounds it for every direction.
        if self._refresh_now or not self._sole_terms_fresh:
            mujoco.mj_solveM(self._model, self._data, self._minv_jp_sole, jacp)
            np.matmul(self._minv_jp_sole, jacp.T, out=self._sole_inverse_mass)
            self._sole_inverse_mass_list = self._sole_inverse_mass.reshape(9).tolist()
            self._sole_terms_fresh = True
        a00, a01, a02, a10, a11, a12, a20, a21, a22 = self._sole_inverse_mass_list
        sliding = speed_sq > 1e-12
        ux, uy, uz = (vx, vy, vz) if sliding else (nx, ny, nz)
        quadratic = (
            ux * (a00 * ux + a01 * uy + a02 * uz)
            + uy * (a10 * ux + a11 * uy + a12 * uz)
            + uz * (a20 * ux + a21 * uy + a22 * uz)
        )
        inverse_mass_along = quadratic / speed_sq if sliding else a00 + a11 + a22 - quadratic
        slope = min(slope, 0.5 / (inverse_mass_along * self._dt))
        fx, fy, fz = -slope * vx, -slope * vy, -slope * vz
        px, py, pz = self._tcp_xpos.tolist()
        cx, cy, cz = self._plane_com.tolist()
        rx, ry, rz = px - cx, py - cy, pz - cz  # xfrc_applied acts at the body's CoM
        row = (fx, fy, fz, ry * fz - rz * fy, rz * fx - rx * fz, rx * fy - ry * fx)
        if self._xfrc_dirty:  # pushes share the rows: add to them
            self._xfrc_plane += row
        else:
            self._xfrc_plane[:] = row
        self._friction_applied = True
        np.matmul((fx, fy, fz), jacp, out=self._tau_friction)  # J_tcp^T f: the tcp rides on the plane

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
        mass_matrix(49) row-major; gravity(7) Nm (see gravity_torques_nm).

        Everything is computed into one float64 buffer and copied into a 0-d
        structured record with one call per run of consecutive float32 fields
        (two for the FRI measurement); other targets get one assignment per field.
        """
        m, d = self._model, self._data
        views = self._msr_views
        np.copyto(views["msr_jnt_pos"], self._qpos)
        np.copyto(self._msr_cart_rot, self._tcp_rot)
        np.copyto(self._msr_cart_p, self._tcp_xpos)
        np.copyto(views["msr_jnt_trq"], self._qfrc_applied)
        tau_ext = views["est_ext_jnt_trq"]
        if self._pushes:
            if self._push_torques_stale:  # pushed since the last step
                self._update_push_torques()
            np.add(self._tau_contact, self._tau_push, out=tau_ext)
            tau_ext += self._tau_friction
        else:
            np.add(self._tau_contact, self._tau_friction, out=tau_ext)
        self._fresh_jacobians()
        self._external_tcp_wrench(tau_ext)
        self._wrench.take(FRI_TO_XYZ, out=views["est_ext_tcp_ft"])
        self._jac.take(FRI_TO_XYZ, axis=0, out=self._msr_jacobian)
        mujoco.mj_fullM(m, d, self._msr_mass)
        self._gravity_into(views["gravity"])
        self._write_measurement(msr)

    def _write_measurement(self, msr) -> None:
        if msr is not self._msr_target:
            self._msr_target = msr
            self._msr_runs = []
            runs = _record_runs(msr.dtype) if isinstance(msr, np.ndarray) and msr.shape == () else None
            for first, end, offset in runs or ():
                view = np.ndarray((end - first,), dtype="<f4", buffer=msr, offset=offset)
                self._msr_runs.append((view, self._msr_values[first:end]))
            if runs is None:
                self._msr_runs = None
        if self._msr_runs is None:
            for name, values in self._msr_views.items():
                msr[name] = values.copy()  # a mapping would keep a view of the buffer
            return
        for view, values in self._msr_runs:
            np.copyto(view, values)

    def _external_tcp_wrench(self, tau_ext: np.ndarray) -> None:
        """Task-frame wrench [f; t] at the tcp explaining tau_ext into self._wrench:
        (J_t J_t^T + eps) w = J_t tau_ext. Expects self._jac_t to be current."""
        jac_t, gram = self._jac_t, self._gram
        np.matmul(jac_t, jac_t.T, out=gram)
        gram += self._dls_eye
        mujoco.mju_cholFactor(gram, 0.0)
        np.matmul(jac_t, tau_ext, out=self._wrench_rhs)
        mujoco.mju_cholSolve(self._wrench, gram, self._wrench_rhs)

    def gravity_torques_nm(self) -> np.ndarray:
        """Joint torques (7, Nm) that hold the arm and tool against gravity at the current pose.

        Gravity alone, as the KRC reports it in FRI's 'gravity' field: no
        Coriolis or centrifugal terms (MuJoCo's qfrc_bias has them, and they
        are not small while planing), no contact or drive torques. Exact for
        the model, from the potential energy: tau = -M J_com^T g, with M and
        J_com the mass and the centre-of-mass Jacobian of all the arm carries.
        """
        return self._gravity_into(np.empty(JOINT_COUNT))

    def _gravity_into(self, out: np.ndarray) -> np.ndarray:
        mujoco.mj_jacSubtreeCom(self._model, self._data, self._jac_com, self._arm_body)
        return np.matmul(self._neg_arm_weight, self._jac_com, out=out)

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
        site_id = self._site_ids.get(site)
        if site_id is not None:
            return site_id
        site_id = mujoco.mj_name2id(self._model, mujoco.mjtObj.mjOBJ_SITE, site)
        if site_id < 0:
            names = [self._model.site(i).name for i in range(self._model.nsite)]
            raise ArmPhysicsError(f"unknown site {site!r}: the model has {names}")
        self._site_ids[site] = site_id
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
