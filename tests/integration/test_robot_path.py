"""The robot path end to end over real loopback UDP: the link process
against the emulator process (emulated KRC in MuJoCo, emulated ATI sensor).

Reaching CMD, holding within 1 mm and the stale-stream hold are covered by
tests/fri/test_link_emulator.py; this file covers executing a trajectory,
pressing with addTcpFT on the board, teaching by pushing, 10 % packet loss
and the F/T sample in the link cycle. Lockstep where simulated behaviour
is the point (robust on a loaded machine), real time where timing is.
"""
import numpy as np
import pytest

from drivers.fri.codec import FriQuality, FriState
from drivers.fri.link import TrajectoryState
from drivers.fri.safety import SafetyLimits
from drivers.fri.trajectory import point_to_point
from drivers.types import LinkMode
from sim.ft_transducer import DEFAULT_OFFSET, MINI45_NOISE_STD
from tests.support.robot_rig import POS, SampleLog

BOARD_TOP_Z_M = 0.03  # sim/models/scene_planing.xml: board top on the table at z = 0
PRESS_STIFFNESS = (4000.0, 4000.0, 0.0, 200.0, 200.0, 200.0)
PRESS_FT = (0.0, 0.0, -20.0, 0.0, 0.0, 0.0)  # the robot presses down with 20 N
MAX_STEP_M = SafetyLimits().max_step_m + 1e-6  # the per-cycle bound, float32 on the wire


def _max_step_m(frames: np.ndarray) -> float:
    """Largest translation between consecutive frames (metres)."""
    return float(np.linalg.norm(np.diff(frames[:, POS], axis=0), axis=1).max(initial=0.0))


def _assert_within(actual, expected, tolerance, what: str) -> None:
    error = np.abs(np.asarray(actual, float) - np.asarray(expected, float))
    assert np.all(error <= np.asarray(tolerance)), (
        f"{what}: {np.round(actual, 4)} vs {np.round(expected, 4)} (tolerance {tolerance})"
    )


def _moved(frame, dx=0.0, dy=0.0, dz=0.0) -> np.ndarray:
    out = np.array(frame, dtype=float)
    out[POS] += (dx, dy, dz)
    return out


def _run(rig, points, timeout_s: float = 60.0):
    """Execute ``points`` and wait until the trajectory ended; returns the status."""
    trajectory_id = rig.client.execute(points)
    st = rig.client.wait_until(
        lambda s: s.trajectory_id == trajectory_id and s.trajectory_state != TrajectoryState.RUNNING,
        timeout_s,
        "the trajectory to end",
    )
    return trajectory_id, st


def _tare(log: SampleLog, truth_wrench) -> tuple[np.ndarray, np.ndarray]:
    """(offset, valid F/T wrenches) of the samples read so far, against a
    static true sensor wrench: offset = mean reading - truth (N, Nm)."""
    samples = log.read()
    valid = samples[samples["ft_valid"] == 1]
    assert len(valid) > 50, f"only {len(valid)} F/T samples in {len(samples)} cycles"
    return valid["ft_wrench"].mean(axis=0) - np.asarray(truth_wrench), valid["ft_wrench"]


# Per reading: 5 sigma of the emulated Mini45 noise plus its int16 gauge
# quantisation (about 0.006 N and 0.0002 Nm per count).
FT_TOLERANCE = 5.0 * MINI45_NOISE_STD + np.array([0.02, 0.02, 0.02, 0.0005, 0.0005, 0.0005])


def _at_home(rig):
    """HOLD, then back to where the rig first held (a test may have moved the arm)."""
    st = rig.hold()
    distance = np.linalg.norm(st.msr_cart_pos[POS] - rig.home_frame[POS])
    turned = np.abs(st.msr_cart_pos - rig.home_frame).max()
    if distance > 0.001 or turned > 0.01:
        _, st = _run(rig, point_to_point(st.msr_cart_pos, rig.home_frame, duration_s=max(1.0, distance / 0.05)))
        assert st.trajectory_state == TrajectoryState.DONE
    return rig.client.status()


def test_cartesian_trajectory_ends_within_2mm_of_its_goal(lockstep_rig):
    rig = lockstep_rig
    start = _at_home(rig).msr_cart_pos
    goal = _moved(start, dx=0.04, dy=-0.03, dz=0.02)
    points = point_to_point(start, goal, duration_s=1.5)
    log = SampleLog(rig.client)
    trajectory_id, st = _run(rig, points)
    assert st.trajectory_state == TrajectoryState.DONE and st.mode == LinkMode.HOLD
    samples = log.read()
    ran = samples[samples["trajectory_id"] == trajectory_id]
    assert len(ran) > 100
    # the streamed path went the whole way, in steps within the per-cycle bound
    np.testing.assert_allclose(ran["setpoint_cart_pos"][-1][POS], goal[POS], atol=1e-6)
    assert _max_step_m(samples["setpoint_cart_pos"]) <= MAX_STEP_M
    # the arm followed it: at the end within 2 mm of the goal, and it stays there
    end_error = np.linalg.norm(ran["msr_cart_pos"][-1][POS] - goal[POS])
    assert end_error < 0.002, f"tracking error at the end {end_error * 1000:.2f} mm"
    settled = log.until_krc_time(float(ran["krc_time_s"][-1]) + 0.3)
    assert np.linalg.norm(settled["msr_cart_pos"][-1][POS] - goal[POS]) < 0.002
    truth = rig.control.truth()
    assert np.linalg.norm(np.array(truth["tcp_pose"])[:3, 3] - goal[POS]) < 0.002


def test_teach_push_moves_the_arm_and_it_stays_where_left(lockstep_rig):
    rig = lockstep_rig
    _at_home(rig)
    rig.client.set_mode(LinkMode.TEACH)
    rig.wait_cycles(50)
    before = rig.position_m()
    log = SampleLog(rig.client)
    rig.control.push("handle", (0.0, 10.0, 0.0))
    try:
        rig.client.wait_until(
            lambda s: np.linalg.norm(s.msr_cart_pos[POS] - before) > 0.025, 30.0, "the push to move the arm 2.5 cm"
        )
    finally:
        rig.control.clear_push()
    t_release = log.krc_time_s()
    samples = log.until_krc_time(t_release + 2.0)
    assert np.all(samples["mode"] == LinkMode.TEACH)
    np.testing.assert_array_equal(samples["setpoint_cart_stiffness"], 0.0)  # gravity compensation only
    assert np.all(samples["fri_state"] == FriState.CMD)
    # it came to rest where it was left and stays there for a second
    resting = samples[samples["krc_time_s"] >= t_release + 1.0]["msr_cart_pos"][:, POS]
    assert np.linalg.norm(resting[0] - before) > 0.02
    drift = np.linalg.norm(resting - resting[0], axis=1).max()
    assert drift < 0.003, f"drift {drift * 1000:.2f} mm over 1 s after the release"
    # and a hold taken there keeps it
    rig.client.set_mode(LinkMode.HOLD)
    held = rig.position_m()
    rig.wait_cycles(300)
    assert np.linalg.norm(rig.position_m() - held) < 0.001


def test_pressing_with_20n_on_the_board_settles_within_10_percent(lockstep_rig):
    rig = lockstep_rig
    start = _at_home(rig).msr_cart_pos
    assert rig.client.status().ft_connected

    # tare over a static window in hold: the reading is truth + the sensor's offset
    log = SampleLog(rig.client)
    log.until_krc_time(log.krc_time_s() + 0.5)  # at rest after the move home
    log = SampleLog(rig.client)
    log.until_krc_time(log.krc_time_s() + 0.5)
    static = rig.control.truth()
    offset, readings = _tare(log, static["sensor_wrench"])
    _assert_within(offset, DEFAULT_OFFSET, [0.05, 0.05, 0.05, 0.002, 0.002, 0.002], "F/T offset")
    agree = np.all(np.abs(readings - offset - static["sensor_wrench"]) <= FT_TOLERANCE, axis=1)
    assert agree.mean() > 0.99, f"only {agree.mean():.3f} of the F/T readings agree with the truth"
    assert static["contact_normal_force_n"] == 0.0

    # down to 5 mm above the board, then press: z free, 20 N down, x/y held
    near = _moved(start, dz=BOARD_TOP_Z_M + 0.005 - start[11])
    _, st = _run(rig, point_to_point(start, near, duration_s=1.0))
    assert st.trajectory_state == TrajectoryState.DONE
    log = SampleLog(rig.client)
    press_s = 10.0  # simulated seconds: trajectories play on the KRC clock (lockstep runs several times real time)
    press = point_to_point(near, near, duration_s=press_s, stiffness=PRESS_STIFFNESS, tcp_ft=PRESS_FT)
    press_id = rig.client.execute(press)
    rig.client.wait_until(lambda s: s.trajectory_id == press_id, 10.0, "the press to start")
    samples = log.until_krc_time(log.krc_time_s() + 0.01)
    t_start = float(samples["krc_time_s"][samples["trajectory_id"] == press_id][0])
    log.until_krc_time(t_start + 1.0)  # settled
    truths = [rig.control.truth() for _ in range(5)]
    assert truths[-1]["sim_time_s"] < t_start + press_s - 0.5, "the press ended before it was measured"
    forces = [t["contact_normal_force_n"] for t in truths]
    assert all(abs(f - 20.0) <= 2.0 for f in forces), f"contact normal forces {forces} N"
    t_truth = truths[-1]["sim_time_s"]
    samples = log.until_krc_time(t_truth + 0.3)
    window = samples[(samples["trajectory_id"] == press_id) & (samples["krc_time_s"] >= t_start + 1.0)]
    assert len(window) > 200
    np.testing.assert_allclose(window["setpoint_tcp_ft"][:, 2], -20.0)
    ext_fz = window["est_ext_tcp_ft"][:, 2]
    assert np.all(np.abs(ext_fz - 20.0) <= 2.0), f"est_ext_tcp_ft Fz {ext_fz.min():.2f}..{ext_fz.max():.2f} N"
    # the F/T sensor sees the press too: tared readings against the true wrench
    truth_wrench = np.mean([t["sensor_wrench"] for t in truths], axis=0)
    pressed_n = np.linalg.norm(truth_wrench[:3] - np.asarray(static["sensor_wrench"][:3]))
    assert pressed_n == pytest.approx(20.0, abs=2.0)  # the board pushes back on the plane
    # (in lockstep the F/T round trip may take longer than a cycle: fewer samples; see the real-time test)
    valid = window[window["ft_valid"] == 1]
    near_truth = valid[np.abs(valid["krc_time_s"] - truths[0]["sim_time_s"]) < 0.2]
    assert len(near_truth) >= 5, f"F/T samples in {len(valid)} of {len(window)} cycles"
    # Torques: the contact's centre of pressure wanders by millimetres between the
    # truth snapshots and the F/T window (20 N x 2 mm = 0.04 Nm).
    _assert_within(near_truth["ft_wrench"].mean(axis=0) - offset, truth_wrench, [0.3, 0.3, 0.3, 0.06, 0.06, 0.06],
                   "tared F/T wrench while pressing")

    # at the end the hold takes the measured height (z was free): no pull into the board
    st = rig.client.wait_until(lambda s: s.trajectory_state != TrajectoryState.RUNNING, 30.0, "the press to end")
    assert st.trajectory_state == TrajectoryState.DONE
    samples = log.until_krc_time(log.krc_time_s() + 0.5)
    assert rig.control.truth()["contact_normal_force_n"] < 5.0
    assert _max_step_m(samples["setpoint_cart_pos"]) <= MAX_STEP_M


def test_ft_sample_of_the_real_time_cycle_agrees_with_the_true_wrench(realtime_rig):
    rig = realtime_rig
    rig.hold()
    rig.client.reset_stats()
    log = SampleLog(rig.client)
    samples = log.until_krc_time(log.krc_time_s() + 1.5)
    static = rig.control.truth()
    offset, readings = _tare(log, static["sensor_wrench"])
    valid_fraction = samples["ft_valid"].mean()
    # real time on a 2-core host that the other test worker loads: about half the cycles get a
    # fresh sample (47 % seen once); bench_ft measures the rate, this checks the samples agree
    assert valid_fraction > 0.3, f"F/T sample in only {valid_fraction:.1%} of the cycles"
    _assert_within(offset, DEFAULT_OFFSET, [0.05, 0.05, 0.05, 0.002, 0.002, 0.002], "F/T offset")
    agree = np.all(np.abs(readings - offset - static["sensor_wrench"]) <= FT_TOLERANCE, axis=1)
    assert agree.mean() > 0.99, f"only {agree.mean():.3f} of the F/T readings agree with the truth"
    # every cycle without a sample is counted; the sensor's counter moves on
    st = rig.client.status()
    assert st.stats["ft_missing"] >= np.count_nonzero(samples["ft_valid"] == 0) and st.stats["ft_errors"] == 0
    assert np.all(np.diff(samples["ft_counter"][samples["ft_valid"] == 1].astype(np.int64)) != 0)


def test_10_percent_measurement_loss_degrades_quality_without_a_setpoint_jump(realtime_rig):
    rig = realtime_rig
    here = rig.hold().msr_cart_pos
    log = SampleLog(rig.client)
    clean = log.until_krc_time(log.krc_time_s() + 0.5)
    assert np.all(clean["quality"] >= FriQuality.OK)

    # a slow move is under way when the measurement path starts losing 10 %
    rig.client.execute(point_to_point(here, _moved(here, dx=0.02), duration_s=3.0))
    rig.control.set_fault("msr", loss_pct=10.0, seed=7)
    t_fault = log.krc_time_s()
    lossy = log.until_krc_time(t_fault + 1.5)
    lossy = lossy[lossy["krc_time_s"] > t_fault + 0.2]  # the grading window has seen the loss
    faults = rig.control.stats()["msr_faults"]
    rig.control.set_fault("msr")  # healthy again
    assert 0.05 < faults["dropped"] / faults["submitted"] < 0.15
    gaps = np.diff(lossy["krc_seq"].astype(np.int64)) % 65536
    assert 0.05 < np.count_nonzero(gaps > 1) / len(gaps) < 0.15  # the link saw the gaps
    # the KRC grades the link below OK most of the time and leaves CMD for MON
    degraded = np.count_nonzero(lossy["quality"] < FriQuality.OK) / len(lossy)
    assert degraded > 0.5, f"quality below OK in only {degraded:.1%} of the lossy cycles"
    assert np.any(lossy["fri_state"] == FriState.MON)

    st = rig.client.wait_commanding(20.0)  # back in CMD once the window is clean
    assert st.mode == LinkMode.HOLD and st.quality >= FriQuality.OK
    samples = log.until_krc_time(log.krc_time_s() + 0.3)
    # through all of it, neither the link's setpoint nor the KRC's commanded pose jumped
    assert _max_step_m(samples["setpoint_cart_pos"]) <= MAX_STEP_M
    assert _max_step_m(samples["cmd_cart_pos"]) <= MAX_STEP_M
    assert _max_step_m(samples["msr_cart_pos"]) < 0.001
