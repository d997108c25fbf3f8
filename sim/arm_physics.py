"""MuJoCo physics of the emulated KUKA LWR 4+, stepped one FRI control period at a time.

``ArmPhysics`` owns one MjModel/MjData and advances it one FRI control period
(1 ms, one MuJoCo step) at a time under one of the KRC's control laws:
POSITION (1) and JNT_IMP (3) in sim/joint_control.py, CART_IMP (2), thesis
eq. 3.14, in sim/cartesian_impedance.py. Stiffness and damping are clamped to
the KRC's ranges there, the commanded torque to the LWR's joint torque limits
here. Contacts, the sole's friction and hand pushes are sim/arm_contact.py;
the scenes sim/arm_scene.py; reading FRI commands sim/fri_command_fields.py
and writing FRI measurements sim/fri_measurement.py.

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

import mujoco
import numpy as np

from drivers.fri.codec import FRI_TO_XYZ  # [x y z A B C] / [Fx Fy Fz Tz Ty Tx] <-> [x y z rx ry rz]
from sim.arm_contact import ExternalForces
from sim.arm_scene import SCENES, ArmPhysicsError, check_scene, inertia_diagonal_addresses, scene_path
from sim.cartesian_impedance import SLOW_TERMS_EVERY_STEPS, WRENCH_DLS_DAMPING, CartesianImpedance
from sim.fri_measurement import MeasurementStaging
from sim.joint_control import JointImpedance, JointPosition
from sim.kinematics import JOINT_COUNT, JOINT_MAX_TORQUE_NM

POSITION = 1  # FRI robot.control values
CART_IMP = 2
JNT_IMP = 3
CONTROL_MODES = {POSITION: "POSITION", CART_IMP: "CART_IMP", JNT_IMP: "JNT_IMP"}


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
        """``min_damping_rate_per_s`` (c_min) keeps compliant axes damped, so a released arm
        comes to rest; ``joint_damping_rate_per_s`` damps the elbow's self-motion in CART_IMP."""
        if not (0.0 < timestep_s <= 0.01):
            raise ArmPhysicsError(f"timestep_s must be in (0, 0.01] s, got {timestep_s}")
        if min_damping_rate_per_s < 0.0 or joint_damping_rate_per_s < 0.0:
            raise ArmPhysicsError(
                "damping rates must be >= 0, got "
                f"min_damping_rate_per_s={min_damping_rate_per_s}, joint_damping_rate_per_s={joint_damping_rate_per_s}"
            )
        path = scene_path(scene)
        try:
            self._model = mujoco.MjModel.from_xml_path(str(path))
        except ValueError as exc:
            raise ArmPhysicsError(f"cannot load scene {path}: {exc}") from None
        m = self._model
        check_scene(m, path)
        self._site_ids: dict[str, int] = {}
        m.opt.timestep = timestep_s
        self._data = mujoco.MjData(m)
        self._scratch = mujoco.MjData(m)
        d = self._data

        self._tcp = self._site_id("tcp")
        self._flange = self._site_id("flange")
        self._ft_site = self._site_id("ft_site")
        self._ft_body = m.body("ft_sensor").id
        self._ft_force_adr = m.sensor_adr[m.sensor("ft_force").id]
        self._ft_torque_adr = m.sensor_adr[m.sensor("ft_torque").id]
        self._home_key = m.key("home").id
        # The sole friction acts at the tcp on the plane body; its joint torques
        # are J_tcp^T f only if both ride on the same rigid part of the arm.
        if m.body_weldid[m.site_bodyid[self._tcp]] != m.body_weldid[m.body("hand_plane").id]:
            raise ArmPhysicsError(f"scene {path}: the tcp site must be rigidly attached to the hand_plane body")

        n = JOINT_COUNT
        self._dt = float(timestep_s)
        self._max_torque = JOINT_MAX_TORQUE_NM.astype(float)
        self._neg_max_torque = -self._max_torque
        self._diag_adr = inertia_diagonal_addresses(m)
        # Gravity torques are -M J_com^T g, J_com the Jacobian of the centre of
        # mass of everything the first joint carries (mass M).
        self._arm_body = int(m.jnt_bodyid[0])
        self._neg_arm_weight = -m.body_subtreemass[self._arm_body] * m.opt.gravity
        self._jac_com = np.zeros((3, n))
        self._inertia = np.zeros(n)  # diagonal of the joint-space inertia (kg m^2)

        self._cartesian = CartesianImpedance(m, d, self._tcp, self._joint_inertia,
                                             min_damping_rate_per_s, joint_damping_rate_per_s)
        self._jac = np.zeros((6, n))  # world-frame tcp Jacobian [linear; angular]
        self._jacp, self._jacr = self._jac[:3], self._jac[3:]
        self._jac_pairs = self._jac.reshape(2, 3, n)
        self._jac_t = self._cartesian.jac_t  # the same in the task (tcp) frame, shared with the law
        self._jac_t_pairs = self._jac_t.reshape(2, 3, n)
        self._jac_fresh = False
        self._joint_position = JointPosition(d.qpos, d.qvel, d.qfrc_bias)
        self._joint_impedance = JointImpedance(d.qpos, d.qvel, d.qfrc_bias, min_damping_rate_per_s)
        self._forces = ExternalForces(m, d, self._tcp, self._ft_body, self._jacp, self._fresh_jacobians, self._dt)
        self._tau = np.zeros(n)
        self._gram = np.zeros((6, 6))
        self._dls_eye = WRENCH_DLS_DAMPING * np.eye(6)
        self._wrench_rhs = np.zeros(6)
        self._wrench = np.zeros(6)
        self._steps_until_refresh = 0
        self._msr = MeasurementStaging()
        # Views into MjData's fixed buffers, made once: each attribute access
        # of the bindings builds a new array object, which adds up at 1 kHz.
        self._qpos = d.qpos
        self._qfrc_applied = d.qfrc_applied  # the clamped drive torques of the step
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
        self._forces.board_placed()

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
        self._forces.reset()
        self._cartesian.invalidate()
        self._steps_until_refresh = 0
        self._jac_fresh = False
        # Settle the derived quantities as if the arm were held at rest, so the
        # F/T sensor reads the static tool weight from the first cycle on.
        mujoco.mj_forward(m, d)
        d.qfrc_applied[:] = d.qfrc_bias
        mujoco.mj_forward(m, d)
        self._forces.collect_contacts()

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
        refresh = self._steps_until_refresh <= 0
        self._steps_until_refresh = SLOW_TERMS_EVERY_STEPS - 1 if refresh else self._steps_until_refresh - 1
        if mode == CART_IMP:
            self._fresh_jacobians()
            self._cartesian.torques(cmd, refresh, self._tau)
        elif mode == JNT_IMP:
            self._cartesian.invalidate()
            self._joint_impedance.torques(cmd, self._joint_inertia(), self._tau)
        elif mode == POSITION:
            self._cartesian.invalidate()
            self._joint_position.torques(cmd, self._joint_inertia(), self._tau)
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
        self._forces.before_step(refresh)
        mujoco.mj_step2(m, d)
        self._forces.collect_contacts()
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

    # ------------------------------------------------------------------ external pushes
    def apply_external_wrench(self, site: str, force_n, torque_nm=(0.0, 0.0, 0.0)) -> None:
        """Push at ``site`` ("handle", "knob", "tcp", ...) with a world-frame force (N) and torque (Nm).

        Persistent (and moving with the site) until ``clear_external_wrench``;
        a second call for the same site replaces its wrench, pushes at
        different sites add up.
        """
        self._forces.apply(self._site_id(site), force_n, torque_nm)

    def clear_external_wrench(self, site: str | None = None) -> None:
        """Release the push at ``site``, or every push when ``site`` is None."""
        self._forces.clear(None if site is None else self._site_id(site))

    def contact_normal_force_n(self) -> float:
        """Normal force of the plane on the board in the last step (N, >= 0; 0 without a board)."""
        return self._forces.normal_force_n()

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
        staging = self._msr
        views = staging.views
        np.copyto(views["msr_jnt_pos"], self._qpos)
        np.copyto(staging.cart_rot, self._tcp_rot)
        np.copyto(staging.cart_p, self._tcp_xpos)
        np.copyto(views["msr_jnt_trq"], self._qfrc_applied)
        tau_ext = views["est_ext_jnt_trq"]
        self._forces.external_joint_torques(out=tau_ext)
        self._fresh_jacobians()
        self._external_tcp_wrench(tau_ext)
        self._wrench.take(FRI_TO_XYZ, out=views["est_ext_tcp_ft"])
        self._jac.take(FRI_TO_XYZ, axis=0, out=staging.jacobian)
        mujoco.mj_fullM(m, d, staging.mass)
        self._gravity_into(views["gravity"])
        staging.write(msr)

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
