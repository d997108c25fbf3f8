"""The KRC's joint-level control laws for the emulated LWR 4+ (FRI control modes POSITION, JNT_IMP).

- POSITION: stiff joint PD around ``jnt_pos`` plus gravity/Coriolis
  compensation, ``tau = M_ii (w^2 (q_des - q) - 2 w qdot) + qfrc_bias``
  (w = 2 pi 15 Hz, damping ratio 1, gains scaled by the joint's inertia M_ii);
- JNT_IMP: ``tau = k (q_des - q) - D qdot + add_jnt_trq + qfrc_bias`` with
  ``D = max(2 d sqrt(k M_ii), c_min M_ii)`` for the normalised damping d;
  k is clamped to [0, MAX_JNT_STIFFNESS_NM_RAD], d to [0, 1].
Both write into the owner's torque buffer; ``inertia`` is the diagonal of the
joint-space inertia (7, kg m^2) at the current state.
"""
from __future__ import annotations

import numpy as np

from sim.cartesian_impedance import MAX_NORMALISED_DAMPING
from sim.fri_command_fields import JNT_IMP_FIELDS, POSITION_FIELDS, RecordFields, command_field
from sim.kinematics import JOINT_COUNT

POSITION_BANDWIDTH_RAD_S = 2.0 * np.pi * 15.0
#: An assumption: the FRI documentation's joint stiffness maximum is not confirmed here.
MAX_JNT_STIFFNESS_NM_RAD = 5000.0


class JointPosition:
    """POSITION mode's law."""

    def __init__(self, qpos: np.ndarray, qvel: np.ndarray, bias: np.ndarray) -> None:
        self._qpos, self._qvel, self._bias = qpos, qvel, bias
        self._q_des = np.zeros(JOINT_COUNT)
        self._tmp = np.zeros(JOINT_COUNT)
        self._reader = RecordFields(POSITION_FIELDS)

    def torques(self, cmd, inertia: np.ndarray, tau: np.ndarray) -> None:
        changed = self._reader.changed(cmd)
        if changed is None:
            self._q_des[:] = command_field(cmd, "jnt_pos", JOINT_COUNT)
        elif changed[0] is not None:
            self._q_des[:] = changed[0]
        w = POSITION_BANDWIDTH_RAD_S
        tmp = self._tmp
        np.subtract(self._q_des, self._qpos, out=tau)
        tau *= w * w
        np.multiply(self._qvel, 2.0 * w, out=tmp)
        tau -= tmp
        tau *= inertia
        tau += self._bias


class JointImpedance:
    """JNT_IMP mode's law; ``min_damping_rate_per_s`` is c_min."""

    def __init__(self, qpos: np.ndarray, qvel: np.ndarray, bias: np.ndarray, min_damping_rate_per_s: float) -> None:
        self._qpos, self._qvel, self._bias = qpos, qvel, bias
        self._min_damping_rate = float(min_damping_rate_per_s)
        n = JOINT_COUNT
        self._q_des = np.zeros(n)
        self._tau_add = np.zeros(n)
        self._k = np.zeros(n)
        self._zeta = np.zeros(n)
        self._tmp = np.zeros(n)
        self._reader = RecordFields(JNT_IMP_FIELDS)

    def torques(self, cmd, inertia: np.ndarray, tau: np.ndarray) -> None:
        changed = self._reader.changed(cmd)
        if changed is None:
            changed = [command_field(cmd, name, size) for name, size in JNT_IMP_FIELDS]
        q_des, tau_add, k, zeta = changed
        if q_des is not None:
            self._q_des[:] = q_des
        if tau_add is not None:
            self._tau_add[:] = tau_add
        if k is not None:
            np.minimum(np.maximum(k, 0.0), MAX_JNT_STIFFNESS_NM_RAD, out=self._k)
        if zeta is not None:
            np.minimum(np.maximum(zeta, 0.0), MAX_NORMALISED_DAMPING, out=self._zeta)
        k, tmp = self._k, self._tmp
        damping = np.maximum(2.0 * self._zeta * np.sqrt(k * inertia), self._min_damping_rate * inertia)
        np.subtract(self._q_des, self._qpos, out=tau)
        tau *= k
        np.multiply(damping, self._qvel, out=tmp)
        tau -= tmp
        tau += self._tau_add
        tau += self._bias
