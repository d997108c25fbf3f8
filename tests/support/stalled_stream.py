"""A trajectory streamer that stalls: the link's watchdog must make the robot hold."""
import numpy as np

from drivers.fri.link import ControlResult, TrajectoryState
from drivers.fri.shm_protocol import ControlOp
from drivers.types import LinkMode, SafetyFlag


def stall_a_stream(client, points: np.ndarray, pushed: int, hold_cycles: int, joint: bool = False) -> np.ndarray:
    """Announce all of ``points`` (SETPOINT_DTYPE, their trajectory_id set) to the link of
    ``client`` but push only the first ``pushed``; check that the watchdog ends the trajectory
    into a hold, and return the cycle samples of at least ``hold_cycles`` cycles of that hold."""
    cursor = client._setpoints.write_count
    client._setpoints.push_many(points[:pushed])
    result = client._send(ControlOp.START_TRAJECTORY, 1.0, trajectory_id=int(points["trajectory_id"][0]),
                          count=len(points), cursor=cursor, joint=int(joint))
    assert result == ControlResult.OK
    reader = client.samples()
    st = client.wait_until(lambda s: s.trajectory_state != TrajectoryState.RUNNING, 10.0, "the trajectory to end")
    assert st.trajectory_state == TrajectoryState.ABORTED_WATCHDOG and st.mode == LinkMode.HOLD
    client.wait_until(lambda s: s.cycles > st.cycles + hold_cycles, 10.0, f"{hold_cycles} cycles of hold")
    samples = reader.read()
    held = samples[samples["mode"] == LinkMode.HOLD]
    assert np.all(held["safety_flags"] & SafetyFlag.WATCHDOG_HOLD)
    return held
