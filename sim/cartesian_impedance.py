"""The KRC's Cartesian impedance law for the emulated LWR 4+ (FRI control mode CART_IMP).

Thesis eq. 3.14, ``tau_cmd = J^T (k_c (X_des - X_msr) + D(d_c) + F_des) + tau_dynamics``,
as the emulator runs it:

    tau = J_t^T (K e - D J_t qdot + F) + P (-c M_ii qdot) + qfrc_bias

- J_t: the tcp Jacobian in the TASK (tcp) frame, rows [x y z rx ry rz];
- e: the pose error in the task frame: the position error rotated in, and the
  rotation vector taking the current tcp frame to the desired one;
- K, F: the commanded stiffness and ``add_tcp_ft``, reordered from FRI's
  [x y z A B C] / [Fx Fy Fz Tz Ty Tx]; K clamped to [0, MAX_CART_STIFFNESS];
- D = max(2 d sqrt(k m), c_min m) per axis, d the normalised damping (clamped
  to [0, 1]), m = 1 / (J_t M^-1 J_t^T)_ii the apparent mass of the axis and
  ``c_min = min_damping_rate_per_s`` (keeps a compliant axis damped);
- P = I - J_t^T (J_t J_t^T + eps I)^-1 J_t: the null-space projector, so the
  joint damping ``c = joint_damping_rate_per_s`` times the joint inertia M_ii
  damps only the elbow's self-motion, which J^T cannot reach;
- qfrc_bias: gravity and Coriolis compensation (tau_dynamics).
Zero stiffness is gravity compensation (kinesthetic teaching).

``cartesian_impedance_torques`` is that equation written out plainly (fresh
from MuJoCo's state, allocating as it likes): the reference the tests hold
``CartesianImpedance``, the law the emulator steps at 1 kHz, to. The fast
law computes the same torques with two matrix products over preallocated
buffers, and refreshes the configuration-dependent terms (apparent masses,
null-space damping) every SLOW_TERMS_EVERY_STEPS steps.
"""
from __future__ import annotations

from typing import Callable

import mujoco
import numpy as np

from drivers.fri.codec import FRI_TO_XYZ  # [x y z A B C] / [Fx Fy Fz Tz Ty Tx] <-> [x y z rx ry rz]
from sim.fri_command_fields import CART_FIELDS, RecordFields, command_field
from sim.kinematics import JOINT_COUNT

#: Stiffness and damping are clamped to the KRC's ranges: 5000 N/m, 300 Nm/rad and
#: damping 1.0 as open LWR drivers quote the FRI documentation (unconfirmed here).
MAX_CART_STIFFNESS = np.array([5000.0, 5000.0, 5000.0, 300.0, 300.0, 300.0])  # [x, y, z, rx, ry, rz]
MAX_NORMALISED_DAMPING = 1.0
#: Configuration-dependent terms (apparent masses, the null-space damping
#: matrix) are refreshed every this many steps: they change little in 10 ms,
#: and recomputing them every step was a large share of the per-step work.
SLOW_TERMS_EVERY_STEPS = 10
#: Regularises the J^T pseudo-inverse near singularities.
WRENCH_DLS_DAMPING = 1e-6

#: FRI [R|p] 12-vector -> [p; R row-major].
_TARGET_FROM_FRAME12 = np.array([3, 7, 11, 0, 1, 2, 4, 5, 6, 8, 9, 10])


def cartesian_impedance_torques(
    model: mujoco.MjModel,
    data: mujoco.MjData,
    tcp_site: int,
    cart_pos,
    cart_stiffness,
    cart_damping,
    add_tcp_ft,
    min_damping_rate_per_s: float,
    joint_damping_rate_per_s: float,
) -> np.ndarray:
    """Joint torques (7, Nm) of eq. 3.14 at ``data``'s current state for one FRI command
    (``cart_pos`` 12 [R|p]; stiffness, damping and add_tcp_ft in FRI order), before the
    drives' torque limits. Plain and slow: the reference for CartesianImpedance."""
    n = JOINT_COUNT
    rot = data.site_xmat[tcp_site].reshape(3, 3)  # tcp (task) frame in the base frame
    p = data.site_xpos[tcp_site]
    jac = np.zeros((6, n))
    mujoco.mj_jacSite(model, data, jac[:3], jac[3:], tcp_site)
    jac_task = np.vstack((rot.T @ jac[:3], rot.T @ jac[3:]))
    mass = np.zeros((n, n))
    mujoco.mj_fullM(model, data, mass)
    qdot = data.qvel.copy()

    desired = np.asarray(cart_pos, dtype=float).reshape(3, 4)
    rot_des, p_des = desired[:, :3], desired[:, 3]
    quat_cur, quat_des, rotation_error = np.zeros(4), np.zeros(4), np.zeros(3)
    mujoco.mju_mat2Quat(quat_cur, rot.reshape(9))
    mujoco.mju_mat2Quat(quat_des, np.ascontiguousarray(rot_des).reshape(9))
    mujoco.mju_normalize4(quat_des)
    mujoco.mju_subQuat(rotation_error, quat_des, quat_cur)  # rotation vector, current -> desired, task frame
    error = np.concatenate((rot.T @ (p_des - p), rotation_error))  # X_des - X_msr

    k_c = np.clip(np.asarray(cart_stiffness, dtype=float)[FRI_TO_XYZ], 0.0, MAX_CART_STIFFNESS)
    d_c = np.clip(np.asarray(cart_damping, dtype=float)[FRI_TO_XYZ], 0.0, MAX_NORMALISED_DAMPING)
    f_des = np.asarray(add_tcp_ft, dtype=float)[FRI_TO_XYZ]
    apparent_mass = 1.0 / np.diag(jac_task @ np.linalg.solve(mass, jac_task.T))
    damping = np.maximum(2.0 * d_c * np.sqrt(k_c * apparent_mass), min_damping_rate_per_s * apparent_mass)
    task_wrench = k_c * error - damping * (jac_task @ qdot) + f_des  # k_c (X_des - X_msr) + D(d_c) + F_des

    gram = jac_task @ jac_task.T + WRENCH_DLS_DAMPING * np.eye(6)
    projector = np.eye(n) - jac_task.T @ np.linalg.solve(gram, jac_task)
    null_space_damping = projector @ (-joint_damping_rate_per_s * np.diag(mass) * qdot)
    return jac_task.T @ task_wrench + null_space_damping + data.qfrc_bias


class CartesianImpedance:
    """Eq. 3.14 at 1 kHz over preallocated buffers (see the module docstring).

    ``jac_t`` is the task-frame tcp Jacobian (6, 7) the owner keeps current
    (ArmPhysics computes it once per state and shares it); ``joint_inertia()``
    returns the diagonal of the joint-space inertia (7, kg m^2).
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        data: mujoco.MjData,
        tcp_site: int,
        joint_inertia: Callable[[], np.ndarray],
        min_damping_rate_per_s: float,
        joint_damping_rate_per_s: float,
    ) -> None:
        n = JOINT_COUNT
        self._model, self._data = model, data
        self._joint_inertia = joint_inertia
        self._min_damping_rate = float(min_damping_rate_per_s)
        self._joint_damping_rate = float(joint_damping_rate_per_s)
        self._qvel, self._bias = data.qvel, data.qfrc_bias
        self._tcp_xpos, self._tcp_xmat = data.site_xpos[tcp_site], data.site_xmat[tcp_site]
        self._tcp_rot = self._tcp_xmat.reshape(3, 3)
        # Two products over one buffer z = [w; err; qdot; 1]:
        # w = B z[6:] = K err - D J_t qdot + F is the task wrench, then
        # tau = z[:-1] @ A with A = [J_t; 0; N^T] (J_t the task-frame Jacobian,
        # N the null-space damping matrix).
        self._law_z = np.zeros(13 + n)
        self._law_z[-1] = 1.0
        self._law_wrench, self._law_y, self._law_x = self._law_z[:6], self._law_z[6:], self._law_z[:-1]
        self._err_p, self._err_r, self._law_qd = self._law_z[6:9], self._law_z[9:12], self._law_z[12:-1]
        self._law_a = np.zeros((12 + n, n))
        self.jac_t = self._law_a[:6]
        self._null_damping_t = self._law_a[12:]
        self._law_b = np.zeros((6, 7 + n))
        self._law_b_stiffness = self._law_b.reshape(-1)[0 : 6 * (7 + n) : 8 + n]  # its diagonal, 6 values
        self._law_b_damped_jac = self._law_b[:, 6 : 6 + n]
        self._law_b_force = self._law_b[:, 6 + n]
        self._neg_damping_col = np.zeros((6, 1))
        self._p_err_world = np.zeros(3)
        self._minv_jt = np.zeros((6, n))
        self._gram = np.zeros((6, 6))
        self._dls_eye = WRENCH_DLS_DAMPING * np.eye(6)
        self._quat_cur = np.zeros(4)
        self._quat_des = np.zeros(4)
        self._target = np.zeros(12)  # desired tcp [p; R row-major]
        self._p_des, self._rot_des = self._target[:3], self._target[3:]
        self._cart_gains = np.zeros((3, 6))  # FRI order: stiffness, damping, add_tcp_ft
        self._k_zeta = np.zeros((2, 6))  # [x, y, z, rx, ry, rz], clamped
        self._apparent_mass = np.ones(6)  # kg and kg m^2 per task axis
        self._gain_limits = np.vstack((MAX_CART_STIFFNESS, np.full(6, MAX_NORMALISED_DAMPING)))
        self._reader = RecordFields(CART_FIELDS)
        self.terms_fresh = False  # apparent masses and null-space damping match the pose
        self._damping_fresh = False

    def invalidate(self) -> None:
        """Recompute the configuration-dependent terms at the next step (another law ran, or a reset)."""
        self.terms_fresh = self._damping_fresh = False

    def torques(self, cmd, refresh: bool, tau: np.ndarray) -> None:
        """The law's joint torques for FRI command ``cmd`` into ``tau`` (7, Nm); ``refresh``: a
        slow-terms step. Expects ``jac_t`` to be current."""
        changed = self._reader.changed(cmd)
        if changed is None:
            changed = [command_field(cmd, name, size) for name, size in CART_FIELDS]
        frame, stiffness, damping, wrench = changed
        if frame is not None:
            self._set_target(frame)
        if stiffness is not None or damping is not None or wrench is not None:
            self._set_gains(stiffness, damping, wrench)

        # Pose error in the task frame: translation rotated in, rotation as the
        # rotation vector taking the current frame to the desired one.
        np.subtract(self._p_des, self._tcp_xpos, out=self._p_err_world)
        np.matmul(self._p_err_world, self._tcp_rot, out=self._err_p)
        mujoco.mju_mat2Quat(self._quat_cur, self._tcp_xmat)
        mujoco.mju_subQuat(self._err_r, self._quat_des, self._quat_cur)

        if refresh or not self.terms_fresh:
            self._refresh_terms()
        if not self._damping_fresh:
            self._update_damping()
        # tau = J_t^T (K err - D J_t qdot + F) + N qdot + qfrc_bias
        np.multiply(self._neg_damping_col, self.jac_t, out=self._law_b_damped_jac)
        np.copyto(self._law_qd, self._qvel)
        np.matmul(self._law_b, self._law_y, out=self._law_wrench)
        np.matmul(self._law_x, self._law_a, out=tau)
        tau += self._bias

    def _set_target(self, frame: np.ndarray) -> None:
        """Desired tcp position and orientation (quaternion) from an FRI 12-vector [R|p]."""
        self._target[:] = frame[_TARGET_FROM_FRAME12]
        mujoco.mju_mat2Quat(self._quat_des, self._rot_des)
        mujoco.mju_normalize4(self._quat_des)

    def _set_gains(self, stiffness, damping, wrench) -> None:
        """Stiffness and damping (reordered, clamped) and add_tcp_ft; None keeps a field's last value."""
        staged = self._cart_gains
        for row, values in enumerate((stiffness, damping, wrench)):
            if values is not None:
                staged[row] = values
        reordered = staged[:, FRI_TO_XYZ]
        np.minimum(np.maximum(reordered[:2], 0.0), self._gain_limits, out=self._k_zeta)
        self._law_b_stiffness[:] = self._k_zeta[0]
        self._law_b_force[:] = reordered[2]
        self._damping_fresh = False

    def _update_damping(self) -> None:
        """D = max(2 zeta sqrt(k m), c_min m) per task axis, from the current apparent masses."""
        k, zeta = self._k_zeta
        apparent_mass = self._apparent_mass
        damping = np.maximum(2.0 * zeta * np.sqrt(k * apparent_mass), self._min_damping_rate * apparent_mass)
        np.negative(damping, out=self._neg_damping_col[:, 0])
        self._damping_fresh = True

    def _refresh_terms(self) -> None:
        """Apparent mass per task axis and the null-space damping matrix at the current pose.

        Apparent mass: 1 / diag(J_t M^-1 J_t^T). Null-space damping: joint
        damping -c M_ii qdot through the projector I - J^T (J J^T)^-1 J, so it
        damps only the elbow's self-motion and neither pulls on the task axes
        nor changes a commanded force while the arm moves.
        """
        jac_t = self.jac_t
        mujoco.mj_solveM(self._model, self._data, self._minv_jt, jac_t)
        np.reciprocal((jac_t * self._minv_jt).sum(axis=1), out=self._apparent_mass)
        joint_damping = self._joint_damping_rate * self._joint_inertia()
        gram = self._gram
        np.matmul(jac_t, jac_t.T, out=gram)
        gram += self._dls_eye
        projector = np.eye(JOINT_COUNT) - jac_t.T @ np.linalg.solve(gram, jac_t)
        self._null_damping_t[:] = (projector * -joint_damping).T  # N = -P diag(c M_ii)
        self.terms_fresh = True
        self._damping_fresh = False
