"""What each FRI answer commands (FriLink's base class): the KRL handshake, the mirrored command while
not commanding, the active motion source through the safety guards while commanding, and the hold a
finished trajectory leaves. Per-cycle code: it writes into the preallocated command views FriLink made
(``_c_*``) and reads the measurement views (``_m_*``); nothing here allocates beyond small numpy temporaries
of the compliant-axis hold, which runs once per trajectory end.
"""
from __future__ import annotations

import numpy as np

from drivers.fri.codec import ControlMode, FriQuality, FriState, KrlStrategy
from drivers.fri.link_results import TrajectoryState
from drivers.fri.motion import ExecuteState
from drivers.fri.safety import clamp_joints, clamp_to_workspace, clamp_wrench
from drivers.fri.stats import Counter
from drivers.types import LinkMode, SafetyFlag

MOTION_MODES = (LinkMode.HOLD, LinkMode.TEACH, LinkMode.EXECUTE)
_COMPLIANT_STIFFNESS_N_M = 1.0  # below this a translation axis counts as free (force control)
#: Asking for CMD waits while the KRC's command and the measured pose disagree;
#: after this many cycles of it, hold_reason says so.
_UNSYNCED_REPORT_CYCLES = 200


class LinkCommand:
    """The command half of FriLink's cycle; uses FriLink's attributes (its ``__init__`` makes them)."""

    def _handshake(self, mode: LinkMode, state: int, quality: int, control: int) -> None:
        hs, cmd = self.handshake, self._cmd
        if mode in MOTION_MODES:
            joint = self.joint_space
            hs.set_strategy(cmd, KrlStrategy.POSITION if joint else KrlStrategy.CART_IMP)
            # CMD is asked for only while our command mirrors the KRC's own (the field the
            # wanted controller uses), so entering CMD neither jumps nor raises an interpolation error.
            in_sync = self._setpoint.joints_in_sync if joint else self._setpoint.pose_in_sync
            if state == FriState.CMD and control != (ControlMode.POSITION if joint else ControlMode.CART_IMP):
                hs.request_stop(cmd)  # the strategy changes only in MON: friStop, then friStart with it
            elif state == FriState.CMD or (quality >= FriQuality.OK and in_sync):
                hs.request_start(cmd)
            else:
                hs.clear_request(cmd)
            if state != FriState.CMD and quality >= FriQuality.OK and not in_sync:
                self._unsynced_cycles += 1
                if self._unsynced_cycles == _UNSYNCED_REPORT_CYCLES:
                    self._set_hold_reason("not asking for CMD: the KRC's commanded pose disagrees with the "
                                          "measured pose")
            else:
                self._unsynced_cycles = 0
        elif mode == LinkMode.MONITOR:
            if state == FriState.CMD:
                hs.request_stop(cmd)
            else:
                hs.clear_request(cmd)
        else:  # STOPPED: stay where the KRC is; never ask to enter CMD
            hs.clear_request(cmd)

    def _mirror(self, mode: LinkMode, krc_follows: bool) -> int:
        """Duty 3: command what the KRC commands itself (ContinuousSetpoint.mirror)."""
        flags = 0
        if self._setpoint.mirror(krc_follows, self._m_msr_cart, self._m_msr_jnt):
            flags |= SafetyFlag.STEP_CLAMPED
        self._c_tcp_ft[...] = 0.0
        if mode == LinkMode.TEACH:
            self._c_stiff[...] = 0.0
            self._c_damp[...] = self._teach.damping
        else:
            self._c_stiff[...] = self._hold.stiffness
            self._c_damp[...] = self._hold.damping
        return flags

    def _command_motion(self, mode: LinkMode, now_s: float) -> int:
        """Fill the command from the active source and the guards (``now_s``:
        the KRC clock); returns SafetyFlag bits."""
        flags = 0
        target = self._target
        msr_cart = self._m_msr_cart  # plausible: finite, a rotation, reachable
        setpoint = self._setpoint
        setpoint.seed_from_measured(msr_cart, self._m_msr_jnt)  # only if nothing was commanded yet
        if self._need_anchor:
            # A new mode (or CMD just began) holds where the arm is; the
            # setpoint ramps there from the last command, never jumps.
            self._need_anchor = False
            if mode == LinkMode.HOLD:
                self._hold.set_anchor(msr_cart)
            elif mode == LinkMode.STOPPED:
                self._stop_hold.set_anchor(msr_cart)
        if mode == LinkMode.HOLD:
            self._hold.fill(target)
        elif mode == LinkMode.TEACH:
            self._teach.fill(target, msr_cart)
        elif mode == LinkMode.STOPPED:
            self._stop_hold.fill(target)
        else:
            state = self._execute.fill(target, now_s)
            if state != ExecuteState.RUNNING:
                self._finish_execute(state)
                flags |= self._sticky_flags
                self._hold.fill(target)
            elif clamp_to_workspace(target.cart_pos, self.limits):
                flags |= SafetyFlag.WORKSPACE_CLAMPED
        # Teach too: with zero stiffness the lag costs nothing, and the hold
        # that follows starts from a setpoint that never jumped.
        if setpoint.follow(target.cart_pos):
            flags |= SafetyFlag.STEP_CLAMPED
            self.stats.count(Counter.STEP_CLAMPS)
        if clamp_wrench(target.tcp_ft, self.limits):
            flags |= SafetyFlag.FORCE_CLAMPED
            self.stats.count(Counter.FORCE_CLAMPS)
        self._c_tcp_ft[...] = target.tcp_ft
        self._c_stiff[...] = target.stiffness
        self._c_damp[...] = target.damping
        return flags

    def _command_joints(self, mode: LinkMode, now_s: float) -> int:
        """The joint stream's command (joint position control; ``now_s``: the KRC clock): hold the
        joints (HOLD, STOPPED) or play the trajectory's, clamped into the joint range, each joint
        stepping at most its speed per cycle; returns SafetyFlag bits."""
        flags = 0
        target = self._target
        setpoint = self._setpoint
        setpoint.seed_from_measured(self._m_msr_cart, self._m_msr_jnt)
        if self._need_anchor:
            self._need_anchor = False
            if mode == LinkMode.STOPPED:
                self._stop_hold.set_joint_anchor(self._m_msr_jnt)
            else:
                self._hold.set_joint_anchor(self._m_msr_jnt)
        if mode == LinkMode.STOPPED:
            target.jnt_pos[:] = self._stop_hold.anchor_joints
        elif mode == LinkMode.EXECUTE:
            state = self._execute.fill(target, now_s)
            if state != ExecuteState.RUNNING:
                self._finish_execute(state)
                flags |= self._sticky_flags
                target.jnt_pos[:] = self._hold.anchor_joints
        else:  # HOLD (TEACH is Cartesian: set_mode leaves joint space for it)
            target.jnt_pos[:] = self._hold.anchor_joints
        if clamp_joints(target.jnt_pos, self._joint_range_rad):
            flags |= SafetyFlag.JOINT_LIMIT_CLAMPED
        if setpoint.follow_joints(target.jnt_pos):
            flags |= SafetyFlag.STEP_CLAMPED
            self.stats.count(Counter.STEP_CLAMPS)
        self._c_tcp_ft[...] = 0.0
        return flags

    def _finish_execute(self, state: ExecuteState) -> None:
        """The trajectory ended: hold its final point (done) or the last
        commanded pose (stalled, broken), except along the translation axes
        that were compliant (stiffness ~0, e.g. z while pressing), where the
        hold takes the measured position instead of pulling the arm toward
        a setpoint it was never meant to reach. The setpoint then ramps
        there under the per-cycle step bound: no jump."""
        if self.joint_space:  # the final joints, or the joints commanded now
            self._hold.set_joint_anchor(self._target.jnt_pos if state == ExecuteState.DONE else self._setpoint.joints)
        else:
            anchor = self._hold.anchor
            anchor[:] = self._target.cart_pos if state == ExecuteState.DONE else self._setpoint.pose
            self._relax_compliant_axes(anchor)
            clamp_to_workspace(anchor, self.limits)
        if state == ExecuteState.DONE:
            self._trajectory_state = TrajectoryState.DONE
        elif state == ExecuteState.STALLED:
            self._trajectory_state = TrajectoryState.ABORTED_WATCHDOG
            self.stats.count(Counter.WATCHDOG_HOLDS)
        else:
            self._trajectory_state = TrajectoryState.ABORTED_STREAM
        self._execute.stop()
        self.mode = LinkMode.HOLD
        self._sticky_flags = SafetyFlag.WATCHDOG_HOLD if state == ExecuteState.STALLED else 0
        self._need_anchor = False

    def _relax_compliant_axes(self, frame: np.ndarray) -> None:
        """Move ``frame`` (12, in place) to the measured position along the
        task-frame translation axes last commanded with zero stiffness."""
        compliant = self._c_stiff[:3] < _COMPLIANT_STIFFNESS_N_M
        if not compliant.any():
            return
        f = frame.reshape(3, 4)
        rotation = f[:, :3]
        offset_task = rotation.T @ (self._m_msr_cart.reshape(3, 4)[:, 3] - f[:, 3])
        offset_task[~compliant] = 0.0
        f[:, 3] += rotation @ offset_task
