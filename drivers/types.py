"""Typed records that cross process boundaries through shared-memory rings.

``CYCLE_SAMPLE_DTYPE``: what the link process publishes every FRI cycle (the
KRC measurement it answered, the F/T sample aligned with it, the setpoint it
sent, and the link's own state). ``SETPOINT_DTYPE``: one point of a checked
trajectory streamed into the link (execute mode).

Units: metres, radians, newtons, newton-metres, seconds. Frames are FRI
3x4 [R|p] row-major (12 values) in the robot base frame. Task-frame wrenches
follow FRI's order [Fx, Fy, Fz, Tz, Ty, Tx]; F/T sensor wrenches are
[fx, fy, fz, tx, ty, tz] in the sensor frame.
"""
from __future__ import annotations

import enum

import numpy as np


class LinkMode(enum.IntEnum):
    """What the link process does with the robot (ARCHITECTURE.md, modes)."""

    MONITOR = 0  # answer, mirror the current command, move nothing
    HOLD = 1  # Cartesian impedance around the pose held when entering (or joint position around the joints)
    TEACH = 2  # gravity compensation, zero stiffness
    EXECUTE = 3  # stream a checked trajectory
    STOPPED = 4  # e-stop latched; only an explicit reset leaves it


class SafetyFlag(enum.IntFlag):
    """Per-cycle safety events, OR-ed into CycleSample.safety_flags."""

    STEP_CLAMPED = 0x01  # setpoint step limited to the per-cycle bound
    FORCE_CLAMPED = 0x02  # commanded force limited
    WATCHDOG_HOLD = 0x04  # no fresh setpoint: holding
    LINK_LOST = 0x08  # no measurement within the timeout
    FORCE_LIMIT_STOP = 0x10  # measured force beyond the stop limit
    WORKSPACE_CLAMPED = 0x20  # setpoint outside the workspace box
    JOINT_LIMIT_CLAMPED = 0x40  # joint setpoint outside the configured joint range


CYCLE_SAMPLE_DTYPE = np.dtype(
    [
        ("cycle", "<u8"),  # link cycle counter
        ("t_host_s", "<f8"),  # host monotonic time the measurement arrived
        ("krc_time_s", "<f8"),  # the KRC's own timestamp
        ("krc_seq", "<u2"),  # the measurement's sendSeqCount
        ("fri_state", "u1"),  # FriState
        ("quality", "u1"),  # FriQuality
        ("control", "u1"),  # ControlMode reported by the KRC
        ("mode", "u1"),  # LinkMode
        ("power", "<u2"),
        ("answer_latency_s", "<f4"),  # measurement arrival -> command sent
        ("safety_flags", "<u4"),
        ("msr_jnt_pos", "<f8", (7,)),
        ("cmd_jnt_pos", "<f8", (7,)),  # KRC's total commanded joint position
        ("msr_jnt_trq", "<f8", (7,)),
        ("est_ext_jnt_trq", "<f8", (7,)),
        ("msr_cart_pos", "<f8", (12,)),
        ("cmd_cart_pos", "<f8", (12,)),  # KRC's total commanded TCP frame
        ("est_ext_tcp_ft", "<f8", (6,)),
        ("setpoint_cart_pos", "<f8", (12,)),  # what this cycle commanded
        ("setpoint_tcp_ft", "<f8", (6,)),
        ("setpoint_cart_stiffness", "<f8", (6,)),
        ("trajectory_id", "<u4"),  # 0 when not executing
        ("trajectory_index", "<u4"),
        ("ft_valid", "u1"),  # 1 when an F/T sample belongs to this cycle
        ("ft_saturated", "u1"),
        ("ft_status", "<u2"),
        ("ft_counter", "<u4"),
        ("ft_t_host_s", "<f8"),
        ("ft_wrench", "<f8", (6,)),  # tared sensor-frame wrench
    ("cmd_flags", "<u4"),  # FRI cmdFlags sent this cycle
    ("setpoint_cart_damping", "<f8", (6,)),  # normalised, with setpoint_cart_stiffness
    ]
)

SETPOINT_DTYPE = np.dtype(
    [
        ("trajectory_id", "<u4"),
        ("index", "<u4"),
        ("count", "<u4"),  # points in the whole trajectory
        ("t_s", "<f8"),  # time from the trajectory's start
        ("cart_pos", "<f8", (12,)),
        ("tcp_ft", "<f8", (6,)),  # task frame, [Fx, Fy, Fz, Tz, Ty, Tx]
        ("cart_stiffness", "<f8", (6,)),
        ("cart_damping", "<f8", (6,)),
        ("jnt_pos", "<f8", (7,)),  # rad: what a joint trajectory commands (a Cartesian one leaves it 0)
    ]
)
