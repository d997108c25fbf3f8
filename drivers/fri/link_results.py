"""What the link's controls answer (ControlResult) and where its trajectory stands (TrajectoryState)."""
from __future__ import annotations

import enum


class ControlResult(enum.IntEnum):
    OK = 0
    ESTOP_LATCHED = 1  # only reset() leaves STOPPED
    NOT_COMMANDING = 2  # execute needs FRI CMD in the link's controller (Cartesian impedance or joint position)
    BAD_TRAJECTORY = 3  # the points in the setpoint ring do not match the request
    BAD_MODE = 4  # not a mode set_mode accepts
    NO_SETPOINT_RING = 5
    WRONG_CONTROL = 6  # the trajectory needs the other controller (joint position / Cartesian impedance)


CONTROL_RESULT_TEXT = {
    ControlResult.OK: "ok",
    ControlResult.ESTOP_LATCHED: "e-stop is latched: reset() first",
    ControlResult.NOT_COMMANDING: "the robot is not commandable yet (needs FRI CMD in Cartesian impedance, or in "
    "joint position for a joint trajectory): set_mode(HOLD) and wait until status().commanding",
    ControlResult.BAD_TRAJECTORY: "the setpoint ring does not hold the announced trajectory",
    ControlResult.BAD_MODE: "set_mode accepts MONITOR, HOLD, TEACH (EXECUTE via execute(), STOPPED via estop())",
    ControlResult.NO_SETPOINT_RING: "this link has no setpoint ring",
    ControlResult.WRONG_CONTROL: "the link holds in the other controller than this trajectory needs: "
    "set_mode(HOLD, joint=True) for a joint trajectory (or HOLD for a Cartesian one) and wait until "
    "status().commanding",
}


class TrajectoryState(enum.IntEnum):
    IDLE = 0
    RUNNING = 1
    DONE = 2
    ABORTED_WATCHDOG = 3  # stream ran dry or stalled: holding
    ABORTED_STREAM = 4  # points overwritten or out of sequence
    ABORTED_MODE = 5  # a mode change or e-stop
    ABORTED_LINK_LOSS = 6
    ABORTED_FRI = 7  # the KRC left CMD (e.g. bad quality)
    ABORTED_IMPLAUSIBLE = 8  # a run of implausible measurements
