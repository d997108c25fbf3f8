"""The link's joint-position stream against the emulated KRC (sim.emulator) over loopback UDP: the
controller switch through MON, a joint trajectory followed, a stalled stream and an e-stop holding,
and the way back to Cartesian impedance."""
import numpy as np
import pytest

from drivers.fri.client import LinkCommandError
from drivers.fri.codec import ControlMode, FriState
from drivers.fri.link import LinkConfig, TrajectoryState
from drivers.fri.process import LinkProcess
from drivers.fri.safety import SafetyLimits, TrajectoryRejected
from drivers.fri.trajectory import joint_point_to_point, point_to_point
from drivers.types import LinkMode, SafetyFlag
from tests.support.stalled_stream import stall_a_stream

emulator = pytest.importorskip("sim.emulator")

#: The emulated KRC's joint position law: a 15 Hz critically damped PD (sim/joint_control.py) lags
#: 2 v / w behind a ramp: 12 mrad at this test's 0.56 rad/s.
FOLLOW_TOL_RAD = 0.02
#: At rest after a move, the arm within this of the last commanded joints.
REST_TOL_RAD = 1e-3
MOVE = np.array([0.0, 0.0, 0.0, 0.3, 0.0, -0.2, 0.0])  # A3 and A5, 1 s


@pytest.fixture(scope="module")
def client():
    # a lockstep emulator starved by a loaded host for 0.1 s would count as a lost link (tested in
    # tests/fri/test_link_modes.py): here a second
    config = LinkConfig(listen_port=0, limits=SafetyLimits(watchdog_timeout_s=0.05, link_loss_timeout_s=1.0))
    with LinkProcess(config, sample_capacity=1 << 15, setpoint_capacity=1 << 12) as link:
        emu = emulator.EmulatorProcess(emulator.EmulatorConfig(remote=link.address, lockstep=True,
                                                               control_port=None)).start(timeout_s=60.0)
        try:
            c = link.client()
            c.wait_until(lambda s: s.cycles > 20, 30.0, "measurements from the emulator")
            c.set_mode(LinkMode.HOLD)
            c.wait_commanding(10.0)
            yield c
        finally:
            emu.stop()


def _joints(client) -> np.ndarray:
    return client.latest_samples(1)["msr_jnt_pos"][-1].copy()


def _joint_hold(client):
    client.set_mode(LinkMode.HOLD, joint=True)
    st = client.wait_commanding(10.0)
    assert st.control == ControlMode.POSITION and st.joint_space
    return st


def test_the_switch_to_joint_position_control_passes_through_mon_and_the_arm_holds(client):
    before = _joints(client)
    reader = client.samples()
    st = _joint_hold(client)
    assert st.fri_state == FriState.CMD and st.mode == LinkMode.HOLD
    client.wait_until(lambda s: s.cycles > st.cycles + 300, 10.0, "300 cycles of joint hold")
    samples = reader.read()
    states = samples["fri_state"]
    # CART_IMP in CMD, then MON (friStop: the strategy changes only there), then CMD in POSITION
    assert FriState.MON in states and samples["control"][-1] == ControlMode.POSITION
    first_position_cmd = int(np.flatnonzero((states == FriState.CMD) & (samples["control"] == ControlMode.POSITION))[0])
    assert np.all(states[first_position_cmd:] == FriState.CMD)
    assert np.all(samples["cmd_flags"][first_position_cmd + 1:] == 0x0001)  # JNTPOS only
    assert np.abs(samples["msr_jnt_pos"] - before).max() < REST_TOL_RAD  # no jump, no drift


def test_a_joint_trajectory_is_followed_and_ends_holding_its_last_point(client):
    _joint_hold(client)
    q0 = _joints(client)
    points = joint_point_to_point(q0, q0 + MOVE, 1.0)
    reader = client.samples()
    trajectory_id = client.execute(points, joint=True)
    st = client.wait_until(lambda s: s.trajectory_id == trajectory_id and s.trajectory_state != TrajectoryState.RUNNING,
                           20.0, "the joint trajectory to end")
    assert st.trajectory_state == TrajectoryState.DONE and st.mode == LinkMode.HOLD and st.joint_space
    client.wait_until(lambda s: s.cycles > st.cycles + 300, 10.0, "300 cycles of hold")
    samples = reader.read()
    mine = samples[samples["trajectory_id"] == trajectory_id]
    assert len(mine) > 900
    commanded = points["jnt_pos"][mine["trajectory_index"]]
    # the KRC executed what was streamed (its commanded joints lag ours by the cycle the answer takes)
    assert np.abs(mine["cmd_jnt_pos"] - commanded).max() < 0.005
    assert np.abs(mine["msr_jnt_pos"] - commanded).max() < FOLLOW_TOL_RAD
    assert np.all(mine["safety_flags"] & SafetyFlag.STEP_CLAMPED == 0)
    assert np.abs(samples["msr_jnt_pos"][-1] - (q0 + MOVE)).max() < REST_TOL_RAD


def test_a_stalled_joint_stream_holds_where_it_stalled(client):
    _joint_hold(client)
    q0 = _joints(client)
    points = joint_point_to_point(q0, q0 - MOVE, 1.0)
    points["trajectory_id"] = 901
    held = stall_a_stream(client, points, pushed=400, hold_cycles=400, joint=True)  # 1001 announced
    # the KRC is commanded the stalled point, constant; the arm settles there, short of the far end
    assert np.abs(held["cmd_jnt_pos"] - held["cmd_jnt_pos"][0]).max() < 1e-6
    assert np.abs(held["cmd_jnt_pos"][0] - points["jnt_pos"][399]).max() < 1e-3
    assert np.abs(held["msr_jnt_pos"][-1] - held["cmd_jnt_pos"][0]).max() < REST_TOL_RAD


def test_an_estop_during_a_joint_trajectory_holds_the_measured_joints(client):
    _joint_hold(client)
    q0 = _joints(client)
    client.execute(joint_point_to_point(q0, q0 - MOVE, 1.0), joint=True)
    client.wait_until(lambda s: s.trajectory_index > 500, 10.0, "half the trajectory")
    client.estop()
    st = client.wait_until(lambda s: s.mode == LinkMode.STOPPED, 5.0, "the e-stop")
    client.wait_until(lambda s: s.cycles > st.cycles + 400, 10.0, "400 cycles stopped")
    reader_tail = client.latest_samples(300)
    assert np.all(reader_tail["control"] == ControlMode.POSITION) and np.all(reader_tail["fri_state"] == FriState.CMD)
    assert np.abs(reader_tail["cmd_jnt_pos"] - reader_tail["cmd_jnt_pos"][-1]).max() < 1e-6  # holding still
    q_stop = reader_tail["msr_jnt_pos"][-1]
    assert 0.05 < (q0 - q_stop)[3] < 0.25  # stopped between the ends, not at either
    client.reset()


def test_refusals_name_the_controller_or_the_joint_and_the_way_back_is_cartesian(client):
    _joint_hold(client)
    q0 = _joints(client)
    too_fast = joint_point_to_point(q0, q0 - np.array([0, 0, 0, 1.0, 0, 0, 0]), 0.5)  # A3 at 215 deg/s
    with pytest.raises(TrajectoryRejected, match=r"max joint speed A3 = 12[89].* at point \d+ \(limit 128 deg/s\)"):
        client.execute(too_fast, joint=True)
    here = client.status().msr_cart_pos
    with pytest.raises(LinkCommandError, match="other controller"):
        client.execute(point_to_point(here, here, 0.1))  # Cartesian while the link holds the joints
    client.set_mode(LinkMode.HOLD)
    st = client.wait_commanding(10.0)
    assert st.control == ControlMode.CART_IMP and not st.joint_space
    with pytest.raises(LinkCommandError, match="other controller"):
        client.execute(joint_point_to_point(q0, q0, 0.1), joint=True)
    client.execute(point_to_point(st.msr_cart_pos, st.msr_cart_pos, 0.2))
    st = client.wait_until(lambda s: s.trajectory_state != TrajectoryState.RUNNING, 10.0, "the Cartesian move")
    assert st.trajectory_state == TrajectoryState.DONE
