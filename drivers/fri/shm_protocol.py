"""The shared-memory protocol between the link process and its client.

LinkProcess (drivers/fri/process.py) creates four shared-memory blocks
(drivers/ring.py ShmRing) and hands their names to the link and to any
LinkClient (drivers/fri/client.py) as a LinkHandle:

- sample ring (CYCLE_SAMPLE_DTYPE, link -> everyone): one record per cycle;
- setpoint ring (SETPOINT_DTYPE, client -> link): trajectory points;
- control ring (CONTROL_DTYPE, client -> link): set mode, start a
  trajectory, e-stop, reset, shut down, grant lockstep cycles; the link acknowledges each by its
  sequence number in the status block (control_ack_seq, control_result);
- status block (STATUS_DTYPE, one record the link updates in place):
  state, real-time scheduling outcome, trajectory progress, statistics.

The rings are single-writer: one LinkClient writes setpoints and controls.
Any number of processes may read samples and status.
"""
from __future__ import annotations

import enum
from dataclasses import dataclass, field

import numpy as np

from drivers.fri.safety import SafetyLimits
from drivers.fri.stats import STATS_DTYPE


class ControlOp(enum.IntEnum):
    SET_MODE = 1
    START_TRAJECTORY = 2
    ESTOP = 3
    RESET = 4
    SHUTDOWN = 5
    RESET_STATS = 6
    GRANT = 7  # hold_clock: answer ``count`` more cycles, or until an event of ``mode`` (GateEvent bits)


class GateEvent(enum.IntFlag):
    """Events that end a lockstep grant early (the link pauses after the cycle they happen in)."""

    COMMANDING = 1  # the KRC entered CMD (status.commanding became true)
    TRAJECTORY_END = 2  # the trajectory left RUNNING
    MODE_CHANGE = 4  # the link's mode changed by itself (e-stop, force stop, trajectory end, fault)


CONTROL_DTYPE = np.dtype(
    [
        ("seq", "<u8"),
        ("op", "u1"),
        ("mode", "u1"),
        ("trajectory_id", "<u4"),
        ("count", "<u4"),
        ("cursor", "<u8"),  # setpoint ring position of point 0
        ("joint", "u1"),  # set mode HOLD / start trajectory: 1 in joint position control, 0 Cartesian impedance
    ]
)

STATUS_DTYPE = np.dtype(
    [
        ("pid", "<i8"),
        ("running", "u1"),  # 1 while the loop runs
        ("rt_granted", "u1"),  # 1 if SCHED_FIFO was granted
        ("rt_priority", "<i4"),  # the priority asked for (0: not asked)
        ("cpu_affinity_mask", "<u8"),  # CPUs the link runs on
        ("port", "<u2"),
        ("mode", "u1"),  # LinkMode
        ("fri_state", "u1"),
        ("quality", "u1"),
        ("control", "u1"),
        ("power", "<u2"),
        ("commanding", "u1"),
        ("link_lost", "u1"),
        ("trajectory_state", "u1"),  # TrajectoryState
        ("trajectory_id", "<u4"),
        ("trajectory_index", "<u4"),
        ("setpoint_cursor", "<u8"),  # setpoint ring position the link is using
        ("cycles", "<u8"),
        ("heartbeat_s", "<f8"),  # monotonic time of the last loop pass
        ("msr_cart_pos", "<f8", (12,)),  # latest measured TCP frame
        ("control_ack_seq", "<u8"),
        ("control_result", "u1"),  # ControlResult of control_ack_seq
        ("error", "S240"),  # why the link stopped or could not start
        ("gate_held", "u1"),  # 1: the link answers only granted cycles (hold_clock)
        ("gate_done_seq", "<u8"),  # the control seq of the last grant used up (the link paused)
        ("krc_clock_s", "<f8"),  # the link's KRC clock: cycles counted times the KRC's cycle (s)
        ("krc_cycle_s", "<f8"),  # the KRC's cycle as its last measurement states it (s)
        ("lockstep_fault", "S160"),  # lockstep: why a cycle could not be computed as it must
        ("answered_krc_seq", "<i4"),  # sendSeqCount of the last measurement answered (-1: none yet)
        ("joint_space", "u1"),  # 1: the link wants joint position control (a joint hold or trajectory)
        ("ft_connected", "u1"),  # 1 when the configured F/T sensor answered at start
        ("ft_serial", "S16"),
        ("ft_error", "S160"),  # why the F/T sensor is not polled
        ("hold_reason", "S160"),  # why the link last held on its own or would not start
        ("controller", "S24"),  # host:port of the locked controller ('' until one is heard)
        ("stats", STATS_DTYPE),
    ]
)


@dataclass(frozen=True)
class LinkHandle:
    """Everything another process needs to attach a LinkClient (picklable)."""

    sample_ring: str
    setpoint_ring: str
    control_ring: str
    status_block: str
    limits: SafetyLimits = field(default_factory=SafetyLimits)
