"""The commanded setpoint of the link: the ONE owner of its continuity invariant.

INVARIANT (setpoint continuity): every cartPos and jntPos the link sends is
``ContinuousSetpoint.pose`` / ``.joints``, and these change only in this
module. Whenever the KRC follows the command (FRI CMD, drives on), each
change from one command to the next is at most the per-cycle bound
(translation ``step_m``, rotation ``step_rad``, each joint
``joint_step_rad``, or while the link streams joints in joint position
control each joint its configured speed over one cycle) whatever the path: mirror, ramp, hold, teach, execute,
e-stop, a mode change, or the KRC passing MON -> CMD -> MON.

The only change beyond the bound is a re-seed: jumping exactly onto the
KRC's own commanded pose and joints (what FRI wants mirrored before CMD, or
the KRC raises an interpolation error). It is allowed only while the KRC
does not follow the command (not CMD, or drives off), and has not for
``quiet_cycles`` measurements in a row (one forged MON datagram between CMD
ones cannot trigger it), and only when the commanded pose agrees with the
measured one (a commanded pose far from the arm is a corrupt or forged
datagram, never a place to go). The first command of a connection has no
predecessor: it seeds from the KRC's commanded pose when that agrees with
the measured one, else from the measured pose.

All arrays are preallocated; the bounded step is ``StepLimiter`` (it
allocates only on the rare rotation-clamping path).
"""
from __future__ import annotations

import math
import operator

import numpy as np

from drivers.fri.safety import SafetyLimits, StepLimiter

#: A re-seed waits for this many measurements in a row without the KRC following.
QUIET_CYCLES = 10
#: The KRC's commanded pose "agrees" with the measured one within these bounds.
AGREE_M = 0.005
AGREE_RAD = 0.02
AGREE_JOINT_RAD = 0.02
#: The setpoint mirrors the KRC's command once they differ by no more than this.
IN_SYNC_TOL = 1e-6
_COS_AGREE = math.cos(AGREE_RAD)


def step_bounds(limits: SafetyLimits, cycle_s: float) -> tuple[float, float]:
    """Per-cycle translation (m) and rotation (rad) bound: the step limit, and
    never faster than the configured speeds over one ``cycle_s`` cycle."""
    return (
        min(limits.max_step_m, limits.max_speed_m_s * cycle_s),
        min(limits.max_step_rad, limits.max_angular_speed_rad_s * cycle_s),
    )


class ContinuousSetpoint:
    """The pose (12 floats, FRI [R|p] row-major, metres) and joints (7, rad)
    the link commands; see the module docstring for the invariant."""

    def __init__(self, limits: SafetyLimits, cycle_s: float = 0.001, quiet_cycles: int = QUIET_CYCLES):
        self.step_m, self.step_rad = step_bounds(limits, cycle_s)
        self.joint_step_rad = float(limits.max_joint_step_rad)
        # the joint stream: each joint at most its configured speed over one cycle
        self.joint_stream_steps_rad = (limits.max_joint_speed_rad_s * cycle_s).tolist()
        self.quiet_cycles = int(quiet_cycles)
        self._limiter = StepLimiter(self.step_m, self.step_rad)
        self.pose = np.zeros(12)
        self.joints = np.zeros(7)
        self.seeded = False
        self.pose_in_sync = False  # the pose equals the KRC's commanded pose
        self.joints_in_sync = False  # the joints equal the KRC's commanded joints
        self._quiet = 0  # measurements in a row the KRC did not follow
        self._krc_pose = np.zeros(12)
        self._krc_joints = np.zeros(7)

    # -- the two ways a cycle may change the setpoint ---------------------------------
    def follow(self, target_pose: np.ndarray) -> int:
        """One bounded step of the pose toward ``target_pose`` (the KRC follows
        Cartesian commands); the joints step toward the KRC's commanded joints
        last given to ``observe``. Returns StepLimiter's STEP_* bits."""
        self._quiet = 0
        clamped = self._limiter.step(self.pose, target_pose)
        self._step_joints(self._krc_joints.tolist())
        self.pose_in_sync = self.joints_in_sync = False
        return clamped

    def follow_joints(self, target_joints: np.ndarray) -> bool:
        """One bounded step of the joints toward ``target_joints`` (7, rad; the KRC follows joint
        position commands): each joint at most its configured speed over one cycle. The pose
        steps toward the KRC's commanded pose (in joint control: the measured one). True if a
        joint was clamped."""
        self._quiet = 0
        self._limiter.step(self.pose, self._krc_pose)
        q = self.joints.tolist()
        clamped = False
        stepped = []
        for qi, ti, bound in zip(q, target_joints.tolist(), self.joint_stream_steps_rad):
            d = ti - qi
            if d > bound:
                d, clamped = bound, True
            elif d < -bound:
                d, clamped = -bound, True
            stepped.append(qi + d)
        self.joints[:] = stepped
        self.pose_in_sync = self.joints_in_sync = False
        return clamped

    def mirror(self, krc_follows: bool, msr_pose: np.ndarray, msr_joints: np.ndarray) -> int:
        """FRI duty 3: command what the KRC commands itself (given to ``observe``).

        While the KRC follows (CMD in a controller the link does not drive,
        e.g. joint impedance) this is a bounded step toward it. While it does
        not, it is a re-seed when the rules allow (see the module), else a
        bounded step when the KRC's command agrees with the measurement, else
        nothing. Pose and joints are judged apart (a Cartesian controller
        ignores the joints, and the other way round). Returns STEP_* bits."""
        kp, kj = self._krc_pose.tolist(), self._krc_joints.tolist()
        pose_agrees = _frames_agree(kp, msr_pose.tolist())
        joints_agree = _max_abs_diff(kj, msr_joints.tolist()) <= AGREE_JOINT_RAD
        if krc_follows:
            self._quiet = 0
        elif self._quiet < self.quiet_cycles:
            self._quiet += 1
        reseed = not krc_follows and self._quiet >= self.quiet_cycles
        clamped = 0
        if not self.seeded:
            self.pose[:] = kp if pose_agrees else msr_pose
            self.joints[:] = kj if joints_agree else msr_joints
            self.seeded = True
        else:
            if reseed and pose_agrees:
                self.pose[:] = kp
            elif krc_follows or pose_agrees:
                clamped = self._limiter.step(self.pose, self._krc_pose)
            if reseed and joints_agree:
                self.joints[:] = kj
            elif krc_follows or joints_agree:
                self._step_joints(kj)
        self.pose_in_sync = _max_abs_diff(self.pose.tolist(), kp) <= IN_SYNC_TOL
        self.joints_in_sync = _max_abs_diff(self.joints.tolist(), kj) <= IN_SYNC_TOL
        return clamped

    def observe(self, cmd_cart, cmd_cart_offset, cmd_jnt, cmd_jnt_offset) -> None:
        """The KRC's total commanded pose and joints of this cycle (command +
        FRI offset, element-wise as FRI defines it)."""
        np.add(cmd_cart, cmd_cart_offset, out=self._krc_pose)
        np.add(cmd_jnt, cmd_jnt_offset, out=self._krc_joints)

    def seed_from_measured(self, msr_pose: np.ndarray, msr_joints: np.ndarray) -> None:
        """Before the first command only: there is nothing to be continuous with."""
        if not self.seeded:
            self.pose[:] = msr_pose
            self.joints[:] = msr_joints
            self.seeded = True

    # -- helpers -------------------------------------------------------------------
    def _step_joints(self, target: list) -> None:
        """Each joint at most joint_step_rad toward ``target`` (7 floats)."""
        q = self.joints.tolist()
        bound = self.joint_step_rad
        if _max_abs_diff(q, target) <= bound:
            self.joints[:] = target
            return
        self.joints[:] = [qi + min(bound, max(-bound, ti - qi)) for qi, ti in zip(q, target)]


def _max_abs_diff(a: list, b: list) -> float:
    """Largest |a_i - b_i| (finite inputs: the measurement passed the plausibility check)."""
    return max(map(abs, map(operator.sub, a, b)))


def _frames_agree(a: list, b: list) -> bool:
    """Two 12-float frames within AGREE_M and AGREE_RAD of each other."""
    dx, dy, dz = a[3] - b[3], a[7] - b[7], a[11] - b[11]
    if dx * dx + dy * dy + dz * dz > AGREE_M * AGREE_M:
        return False
    trace = (a[0] * b[0] + a[1] * b[1] + a[2] * b[2] + a[4] * b[4] + a[5] * b[5] + a[6] * b[6]
             + a[8] * b[8] + a[9] * b[9] + a[10] * b[10])
    return (trace - 1.0) * 0.5 >= _COS_AGREE
