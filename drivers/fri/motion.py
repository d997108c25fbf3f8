"""Motion sources of the link: what Cartesian impedance setpoint (or, in joint
position control, what joints) each mode asks for this cycle.

Every source writes into one preallocated MotionTarget (pose, task-frame
wrench, stiffness, damping; float64). The link then applies the per-cycle
safety guards and encodes it. Monitor mode has no source: the link mirrors
the KRC's current command instead.

- HoldSource: impedance around an anchor frame (the measured pose when the
  mode was entered), default 2000 N/m, 200 Nm/rad, damping 0.7.
- TeachSource: zero stiffness, the setpoint follows the measured pose so a
  later hold starts where the arm was left (gravity compensation by the KRC).
- ExecuteSource: plays SETPOINT_DTYPE points streamed through a shared
  ring, by their t_s against the clock it is given (the link gives the
  KRC's cycle clock); reports DONE at the end and STALLED when the stream
  runs dry or stalls (the link then holds).
"""
from __future__ import annotations

import enum

import numpy as np

from drivers.ring import ShmRing

DEFAULT_HOLD_STIFFNESS = (2000.0, 2000.0, 2000.0, 200.0, 200.0, 200.0)  # N/m, Nm/rad
DEFAULT_DAMPING = (0.7,) * 6


class MotionTarget:
    """The setpoint a source asks for (float64, FRI layouts)."""

    __slots__ = ("cart_pos", "tcp_ft", "stiffness", "damping", "jnt_pos")

    def __init__(self):
        self.jnt_pos = np.zeros(7)  # rad: the joint stream's setpoint
        self.cart_pos = np.zeros(12)
        self.tcp_ft = np.zeros(6)
        self.stiffness = np.zeros(6)
        self.damping = np.zeros(6)


class HoldSource:
    def __init__(self, stiffness=DEFAULT_HOLD_STIFFNESS, damping=DEFAULT_DAMPING):
        self.stiffness = np.array(stiffness, dtype=float)
        self.damping = np.array(damping, dtype=float)
        if self.stiffness.shape != (6,) or self.damping.shape != (6,):
            raise ValueError("hold stiffness and damping need 6 values each [x, y, z, A, B, C]")
        self.anchor = np.zeros(12)
        self.anchor_joints = np.zeros(7)  # rad: what a hold in joint position control holds

    def set_anchor(self, frame) -> None:
        self.anchor[:] = frame

    def set_joint_anchor(self, joints) -> None:
        self.anchor_joints[:] = joints

    def fill(self, target: MotionTarget) -> None:
        target.cart_pos[:] = self.anchor
        target.tcp_ft[:] = 0.0
        target.stiffness[:] = self.stiffness
        target.damping[:] = self.damping


class TeachSource:
    def __init__(self, damping=DEFAULT_DAMPING):
        self.damping = np.array(damping, dtype=float)
        if self.damping.shape != (6,):
            raise ValueError("teach damping needs 6 values")

    def fill(self, target: MotionTarget, msr_cart_pos) -> None:
        target.cart_pos[:] = msr_cart_pos
        target.tcp_ft[:] = 0.0
        target.stiffness[:] = 0.0
        target.damping[:] = self.damping


class ExecuteState(enum.IntEnum):
    IDLE = 0
    RUNNING = 1
    DONE = 2  # last point reached
    STALLED = 3  # stream ran dry or stalled: watchdog
    STREAM_ERROR = 4  # points overwritten before use, or out of sequence


class ExecuteSource:
    """Plays one trajectory from the setpoint ring (the link is its only reader)."""

    def __init__(self, ring: ShmRing, watchdog_timeout_s: float):
        self.ring = ring
        self.watchdog_timeout_s = float(watchdog_timeout_s)
        self.state = ExecuteState.IDLE
        self.trajectory_id = 0
        self.count = 0
        self.index = 0  # index of the point in use
        self.cursor = 0  # ring position of the point in use
        self._t0 = 0.0
        self._t_current = 0.0
        self._final_sent = False

    def start(self, trajectory_id: int, cursor: int, count: int, now_s: float) -> str | None:
        """Begin playing at ring position ``cursor``; an error message or None."""
        ring = self.ring
        if count <= 0:
            return "trajectory has no points"
        if cursor >= ring.write_count or ring.write_count - cursor > ring.capacity:
            return f"trajectory start {cursor} is not in the setpoint ring (written {ring.write_count})"
        first = ring.records[cursor % ring.capacity]
        if int(first["trajectory_id"]) != trajectory_id or int(first["index"]) != 0:
            return f"setpoint ring position {cursor} does not hold point 0 of trajectory {trajectory_id}"
        self.trajectory_id = trajectory_id
        self.count = count
        self.index = 0
        self.cursor = cursor
        self._t0 = now_s - float(first["t_s"])
        self._t_current = float(first["t_s"])
        self._final_sent = False
        self.state = ExecuteState.RUNNING
        return None

    def stop(self) -> None:
        self.state = ExecuteState.IDLE

    def fill(self, target: MotionTarget, now_s: float) -> ExecuteState:
        """Advance to the newest due point and write it into ``target``."""
        ring = self.ring
        records = ring.records
        capacity = ring.capacity
        elapsed = now_s - self._t0
        written = ring.write_count
        if written - self.cursor > capacity:
            self.state = ExecuteState.STREAM_ERROR
            return self.state
        while self.index + 1 < self.count and self.cursor + 1 < written:
            nxt = records[(self.cursor + 1) % capacity]
            t_next = float(nxt["t_s"])
            if t_next > elapsed:
                break
            if int(nxt["index"]) != self.index + 1 or int(nxt["trajectory_id"]) != self.trajectory_id:
                self.state = ExecuteState.STREAM_ERROR
                return self.state
            self.cursor += 1
            self.index += 1
            self._t_current = t_next
        point = records[self.cursor % capacity]
        target.cart_pos[:] = point["cart_pos"]
        target.jnt_pos[:] = point["jnt_pos"]
        target.tcp_ft[:] = point["tcp_ft"]
        target.stiffness[:] = point["cart_stiffness"]
        target.damping[:] = point["cart_damping"]
        if self.index + 1 >= self.count:
            # the last point is commanded for one cycle before DONE
            if self._final_sent:
                self.state = ExecuteState.DONE
            self._final_sent = True
        elif self.cursor + 1 >= written and elapsed > self._t_current + self.watchdog_timeout_s:
            # The next point is not there although it is due since the timeout.
            self.state = ExecuteState.STALLED
        return self.state
