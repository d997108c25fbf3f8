"""Execute, watchdog, e-stop latch, force stop and link loss, in lockstep with a fake KRC."""
import time

import numpy as np
import pytest

from drivers.fri.codec import FriState
from drivers.fri.link import ControlResult, TrajectoryState
from drivers.fri.safety import SafetyLimits
from drivers.fri.stats import Counter
from drivers.types import LinkMode, SafetyFlag
from tests.support.fri_fake_krc import HOME_FRAME, frame, trajectory


def _commanding(bench):
    bench.link.set_mode(LinkMode.HOLD)
    bench.run(3)
    assert bench.link.commanding


def _load(bench, points):
    cursor = bench.setpoints.write_count
    bench.setpoints.push_many(points)
    return cursor


def test_execute_needs_commanding(bench):
    points = trajectory([frame()] * 5)
    cursor = _load(bench, points)
    bench.cycle()  # MON, monitor mode
    assert bench.link.start_trajectory(1, cursor, 5) == ControlResult.NOT_COMMANDING


def test_execute_streams_pose_force_and_per_axis_stiffness(bench):
    _commanding(bench)
    # 40 ms of points 1 ms apart, moving 0.1 mm per point along x
    frames = [frame(x=0.5 + 0.0001 * i) for i in range(40)]
    points = trajectory(frames, tcp_ft=(0, 0, -20, 0, 0, 0), stiffness=(4000, 4000, 0, 150, 150, 150))
    cursor = _load(bench, points)
    assert bench.link.start_trajectory(1, cursor, len(points)) == ControlResult.OK
    reader = bench.samples.reader()
    while bench.link.mode == LinkMode.EXECUTE:
        cmd = bench.cycle()
        if bench.link.mode == LinkMode.EXECUTE:
            np.testing.assert_allclose(cmd["cart_stiffness"], [4000, 4000, 0, 150, 150, 150])
            np.testing.assert_allclose(cmd["add_tcp_ft"], [0, 0, -20, 0, 0, 0])
        time.sleep(0.0005)
    assert bench.link.trajectory_state == TrajectoryState.DONE
    samples = reader.read()
    executing = samples[samples["mode"] == LinkMode.EXECUTE]
    idx = executing["trajectory_index"]
    assert np.all(np.diff(idx.astype(int)) >= 0) and idx[-1] >= 30
    # the commanded x is the point in use (within float32)
    np.testing.assert_allclose(executing["setpoint_cart_pos"][:, 3], 0.5 + 0.0001 * idx, atol=1e-6)
    assert np.all(executing["trajectory_id"] == 1)
    # done: holds the final point with the hold stiffness, no force
    cmd = bench.cycle()
    np.testing.assert_allclose(cmd["cart_stiffness"][:3], 2000)
    np.testing.assert_array_equal(cmd["add_tcp_ft"], 0.0)


def test_far_setpoint_is_ramped_not_jumped(bench):
    _commanding(bench)
    points = trajectory([frame(x=0.505)] * 300)  # 5 mm from the held pose
    cursor = _load(bench, points)
    bench.link.start_trajectory(1, cursor, len(points))
    reader = bench.samples.reader()
    xs = [float(bench.cycle()["cart_pos"][3]) for _ in range(14)]
    steps = np.diff([0.5] + xs)
    np.testing.assert_allclose(steps[:10], 0.0005, atol=1e-6)  # float32 on the wire
    assert xs[-1] == pytest.approx(0.505, abs=1e-6)
    flags = reader.read()["safety_flags"]
    assert np.all(flags[:10] & SafetyFlag.STEP_CLAMPED) and not np.any(flags[10:] & SafetyFlag.STEP_CLAMPED)
    assert bench.link.stats.get(Counter.STEP_CLAMPS) == 10


def test_commanded_force_is_clamped_per_cycle(bench):
    _commanding(bench)
    points = trajectory([frame()] * 50, tcp_ft=(0, 0, -150, 0, 0, 0))  # unchecked: beyond 100 N
    bench.link.start_trajectory(1, _load(bench, points), len(points))
    cmd = bench.cycle()
    np.testing.assert_allclose(cmd["add_tcp_ft"], [0, 0, -100, 0, 0, 0])


def test_stream_running_dry_makes_the_robot_hold(make_bench):
    bench = make_bench(limits=SafetyLimits(watchdog_timeout_s=0.02))
    _commanding(bench)
    frames = [frame(x=0.5 + 0.0001 * i) for i in range(100)]
    points = trajectory(frames)
    cursor = _load(bench, points[:10])  # the streamer stalls after 10 of 100 points
    assert bench.link.start_trajectory(1, cursor, 100) == ControlResult.OK
    bench.krc.track = False
    reader = bench.samples.reader()
    t0 = time.monotonic()
    while bench.link.mode == LinkMode.EXECUTE and time.monotonic() - t0 < 1.0:
        bench.krc.msr["msr_cart_pos"] = bench.krc.last_command["cart_pos"] if bench.krc.last_command is not None else HOME_FRAME
        bench.cycle()
        time.sleep(0.001)
    elapsed = time.monotonic() - t0
    assert bench.link.mode == LinkMode.HOLD
    assert bench.link.trajectory_state == TrajectoryState.ABORTED_WATCHDOG
    assert 0.009 + 0.02 <= elapsed < 0.5
    held = bench.krc.msr["msr_cart_pos"].copy()
    bench.krc.msr["msr_cart_pos"][3] += 0.003  # pushed after the stall
    cmd = bench.run(3)
    np.testing.assert_allclose(cmd["cart_pos"], held, atol=1e-7)  # holds the pose at the stall
    np.testing.assert_allclose(cmd["cart_stiffness"][:3], 2000)
    flags = reader.read()["safety_flags"]
    assert flags[-1] & SafetyFlag.WATCHDOG_HOLD
    assert bench.link.stats.get(Counter.WATCHDOG_HOLDS) == 1


def test_estop_latches_until_reset(bench):
    _commanding(bench)
    points = trajectory([frame(x=0.5 + 0.0001 * i) for i in range(500)], tcp_ft=(0, 0, -20, 0, 0, 0))
    bench.link.start_trajectory(1, _load(bench, points), len(points))
    bench.run(5)
    bench.krc.track = False
    for z in np.linspace(0.6, 0.59, 11)[1:]:  # the arm sinks 1 cm below its setpoint, at 1 m/s
        bench.krc.msr["msr_cart_pos"][11] = z
        bench.cycle()
    assert bench.link.estop() == ControlResult.OK
    assert bench.link.trajectory_state == TrajectoryState.ABORTED_MODE
    zs = [float(bench.cycle()["cart_pos"][11]) for _ in range(30)]
    assert bench.link.mode == LinkMode.STOPPED
    assert np.abs(np.diff(zs)).max() <= 0.0005 + 1e-6  # ramps to the measured pose, never jumps
    assert zs[-1] == pytest.approx(0.59, abs=1e-7)
    cmd = bench.cycle()
    np.testing.assert_allclose(cmd["cart_stiffness"], [2000, 2000, 2000, 200, 200, 200])
    np.testing.assert_array_equal(cmd["add_tcp_ft"], 0.0)
    for z in np.linspace(0.59, 0.58, 11)[1:]:  # pushed: the latch keeps the pose
        bench.krc.msr["msr_cart_pos"][11] = z
        assert bench.cycle()["cart_pos"][11] == pytest.approx(0.59, abs=1e-7)
    assert bench.link.set_mode(LinkMode.HOLD) == ControlResult.ESTOP_LATCHED
    assert bench.link.set_mode(LinkMode.MONITOR) == ControlResult.ESTOP_LATCHED
    assert bench.link.start_trajectory(1, 0, 500) == ControlResult.ESTOP_LATCHED
    assert bench.link.mode == LinkMode.STOPPED
    assert bench.link.reset() == ControlResult.OK
    zs = [float(bench.cycle()["cart_pos"][11]) for _ in range(30)]
    assert bench.link.mode == LinkMode.HOLD
    assert np.abs(np.diff([0.59] + zs)).max() <= 0.0005 + 1e-6
    assert zs[-1] == pytest.approx(0.58, abs=1e-7)


def test_estop_in_mon_never_requests_cmd(bench):
    bench.link.estop()
    cmd = bench.run(3)
    assert bench.link.handshake.requested(cmd) == 0
    assert bench.krc.msr["state"] == FriState.MON


def test_measured_force_beyond_the_stop_limit_latches_stopped(bench):
    _commanding(bench)
    reader = bench.samples.reader()
    bench.krc.msr["est_ext_tcp_ft"] = [0, 0, 250, 0, 0, 0]
    bench.cycle()
    assert bench.link.mode == LinkMode.STOPPED
    bench.krc.msr["est_ext_tcp_ft"] = 0.0
    bench.run(2)
    assert bench.link.mode == LinkMode.STOPPED
    assert np.all(reader.read()["safety_flags"] & SafetyFlag.FORCE_LIMIT_STOP)
    assert bench.link.stats.get(Counter.ESTOPS) == 1


def test_a_person_guiding_in_teach_mode_does_not_latch_the_force_stop(bench):
    _commanding(bench)
    bench.link.set_mode(LinkMode.TEACH)
    bench.krc.msr["est_ext_tcp_ft"] = [0, 250, 0, 0, 0, 0]  # the person's push on the handle
    bench.run(3)
    assert bench.link.mode == LinkMode.TEACH
    assert bench.link.stats.get(Counter.ESTOPS) == 0


def test_link_loss_is_reported_and_recovery_resumes_in_hold_at_the_new_pose(make_bench):
    bench = make_bench(limits=SafetyLimits(link_loss_timeout_s=0.03))
    _commanding(bench)
    points = trajectory([frame(x=0.5 + 0.0001 * i) for i in range(800)])
    assert bench.link.start_trajectory(1, _load(bench, points), len(points)) == ControlResult.OK
    bench.run(2)
    t0 = time.monotonic()  # before the last measurement is sent: the timeout counts from its arrival
    bench.cycle()
    while not bench.link.link_lost and time.monotonic() - t0 < 1.0:
        assert not bench.link.poll()  # nothing arrives
    # 1 ms allowance: the arrival is the kernel's stamp, converted to the monotonic clock
    assert bench.link.link_lost and time.monotonic() - t0 >= 0.03 - 0.001
    assert bench.link.trajectory_state == TrajectoryState.ABORTED_LINK_LOSS
    assert bench.link.stats.get(Counter.LINK_LOSSES) == 1
    bench.krc.track = False
    bench.krc.msr["msr_cart_pos"] = frame(x=0.52)  # the arm moved meanwhile
    reader = bench.samples.reader()
    before = float(bench.krc.last_command["cart_pos"][3])
    xs = [float(bench.cycle()["cart_pos"][3]) for _ in range(50)]
    assert not bench.link.link_lost
    assert bench.link.mode == LinkMode.HOLD
    assert np.abs(np.diff([before] + xs)).max() <= 0.0005 + 1e-6  # ramps to the new pose
    assert xs[-1] == pytest.approx(0.52, abs=1e-7)
    assert reader.read()["safety_flags"][0] & SafetyFlag.LINK_LOST


def test_leaving_cmd_during_execute_falls_back_to_hold(bench):
    _commanding(bench)
    points = trajectory([frame(x=0.5 + 0.0001 * i) for i in range(500)])
    bench.link.start_trajectory(1, _load(bench, points), len(points))
    bench.run(3)
    bench.krc.auto_state = False
    bench.krc.msr["state"] = FriState.MON  # the KRC dropped to MON (bad quality)
    bench.cycle()
    assert bench.link.mode == LinkMode.HOLD
    assert bench.link.trajectory_state == TrajectoryState.ABORTED_FRI


def test_overwritten_setpoints_abort_the_stream(bench):
    _commanding(bench)
    points = trajectory([frame()] * 2000)  # ring holds 1024
    cursor = _load(bench, points[:1000])
    bench.link.start_trajectory(1, cursor, len(points))
    bench.setpoints.push_many(points[1000:])  # overruns the unread start
    bench.cycle()
    assert bench.link.trajectory_state == TrajectoryState.ABORTED_STREAM
    assert bench.link.mode == LinkMode.HOLD


def test_start_refuses_a_ring_position_without_the_trajectory(bench):
    _commanding(bench)
    cursor = _load(bench, trajectory([frame()] * 5, trajectory_id=7))
    assert bench.link.start_trajectory(8, cursor, 5) == ControlResult.BAD_TRAJECTORY
    assert bench.link.start_trajectory(7, cursor + 1, 4) == ControlResult.BAD_TRAJECTORY
    assert bench.link.start_trajectory(7, cursor, 5) == ControlResult.OK


def test_link_loss_during_a_joint_stream_resumes_holding_the_joints_where_the_arm_is(make_bench):
    from drivers.fri.codec import ControlMode
    from drivers.fri.trajectory import joint_point_to_point

    bench = make_bench(limits=SafetyLimits(link_loss_timeout_s=0.03))
    bench.krc.msr["control"] = ControlMode.POSITION  # the KRL program applied strategy 10 (the fake does not switch)
    assert bench.link.set_mode(LinkMode.HOLD, joint=True) == ControlResult.OK
    cmd = bench.run(3)
    assert bench.link.commanding and int(cmd["cmd_flags"]) == 0x0001 and int(cmd["krl_int"][1]) == 10
    q0 = np.array(bench.krc.msr["msr_jnt_pos"], dtype=float)
    points = joint_point_to_point(q0, q0 + 0.3, 1.0)
    points["trajectory_id"] = 1
    assert bench.link.start_trajectory(1, _load(bench, points), len(points), joint=True) == ControlResult.OK
    bench.run(3)
    t0 = time.monotonic()
    while not bench.link.link_lost and time.monotonic() - t0 < 1.0:
        assert not bench.link.poll()  # nothing arrives
    assert bench.link.trajectory_state == TrajectoryState.ABORTED_LINK_LOSS
    moved = q0 + 0.01  # the arm moved meanwhile
    bench.krc.msr["msr_jnt_pos"] = moved
    before = np.array(bench.krc.last_command["jnt_pos"], dtype=float)
    joints = np.array([bench.cycle()["jnt_pos"] for _ in range(50)], dtype=float)
    assert bench.link.mode == LinkMode.HOLD and bench.link.joint_space
    steps = np.abs(np.diff(np.vstack([before, joints]), axis=0))
    # ramps, never jumps (each joint its speed per cycle; float32 on the wire)
    assert np.all(steps <= bench.link.limits.max_joint_speed_rad_s * 0.001 + 1e-6)
    assert np.allclose(joints[-1], moved, atol=1e-6)  # holds where the arm is
