"""The link's per-cycle duties against a fake KRC over loopback UDP."""
import socket

import numpy as np
import pytest

from drivers.fri import codec
from drivers.fri.codec import FLAGS_FOR_CONTROL, ControlMode, CmdFlags, FriQuality, FriState, KrlStrategy
from drivers.fri.link import IMPLAUSIBLE_RUN, ControlResult
from drivers.fri.safety import SafetyLimits
from drivers.fri.stats import Counter
from drivers.types import LinkMode
from tests.support.fri_fake_krc import HOME_FRAME

CART_FLAGS = int(FLAGS_FOR_CONTROL[ControlMode.CART_IMP])


def test_answers_every_measurement_with_mirrored_and_wrapping_counters(bench):
    bench.krc.seq = 65533
    bench.link.send_seq = 65532
    seen = []
    for _ in range(6):
        krc_seq = bench.krc.send()
        assert bench.link.poll()
        cmd = bench.krc.receive()
        seen.append((krc_seq, int(cmd["refl_seq"]), int(cmd["send_seq"])))
        assert cmd["packet_size"] == codec.CMD_SIZE and cmd["datagram_id"] == codec.CMD_DATAGRAM_ID
    assert [s[0] for s in seen] == [65533, 65534, 65535, 0, 1, 2]
    assert [s[1] for s in seen] == [65533, 65534, 65535, 0, 1, 2]  # reflSeqCount = the KRC's
    assert [s[2] for s in seen] == [65533, 65534, 65535, 0, 1, 2]  # own counter + 1, wraps
    assert bench.link.stats.get(Counter.CYCLES) == 6
    assert bench.link.stats.get(Counter.LOST_MEASUREMENTS) == 0


def test_only_the_first_sender_is_answered_everyone_else_is_counted_by_address(bench):
    bench.cycle()
    other = type(bench.krc)(bench.link.address)
    try:
        for _ in range(3):
            other.send()  # a valid, plausible measurement from another socket
            assert not bench.link.poll()
        assert other.try_receive(0.05) is None
        host, port = other.sock.getsockname()
        summary = bench.link.stats.summary()
        assert summary["foreign_senders"] == {f"{host}:{port}": 3}
        assert summary["foreign_datagrams"] == 3 and summary["cycles"] == 1
        assert bench.cycle()["refl_seq"] == 1  # the controller still is
    finally:
        other.close()


def test_a_configured_krc_address_is_the_only_one_heard_even_first(make_bench):
    krc = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    krc.bind(("127.0.0.1", 0))
    try:
        bench = make_bench(krc_host="localhost", krc_port=krc.getsockname()[1])
        bench.krc.send()  # the fake KRC's own socket is not the configured one
        assert not bench.link.poll()
        assert bench.krc.try_receive(0.05) is None
        bench.krc.sock.close()
        bench.krc.sock = krc  # now it sends from the configured address
        krc = None
        assert bench.cycle()["refl_seq"] == 1
        assert bench.link.stats.get(Counter.FOREIGN_DATAGRAMS) == 1
    finally:
        if krc is not None:
            krc.close()


@pytest.mark.parametrize("control", [ControlMode.POSITION, ControlMode.JNT_IMP, ControlMode.CART_IMP])
def test_monitor_mirrors_current_command_and_sets_only_the_active_flags(bench, control):
    m = bench.krc.msr
    m["control"] = control
    m["cmd_jnt_pos"] = [0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7]
    m["cmd_jnt_pos_fri_offset"] = [0.01, -0.02, 0.03, 0.0, 0.0, 0.0, -0.07]
    m["cmd_cart_pos_fri_offset"] = [0, 0, 0, 0.001, 0, 0, 0, -0.002, 0, 0, 0, 0.003]
    # a consistent KRC: the arm is where it is commanded (command + FRI offset)
    m["msr_jnt_pos"] = m["cmd_jnt_pos"] + m["cmd_jnt_pos_fri_offset"]
    m["msr_cart_pos"] = m["cmd_cart_pos"] + m["cmd_cart_pos_fri_offset"]
    for state in (FriState.MON, FriState.CMD):  # monitor mode mirrors in CMD too
        bench.krc.auto_state = False
        m["state"] = state
        cmd = bench.cycle()
        np.testing.assert_array_equal(cmd["jnt_pos"], m["cmd_jnt_pos"] + m["cmd_jnt_pos_fri_offset"])
        np.testing.assert_array_equal(cmd["cart_pos"], m["cmd_cart_pos"] + m["cmd_cart_pos_fri_offset"])
        assert int(cmd["cmd_flags"]) == int(FLAGS_FOR_CONTROL[control])
        np.testing.assert_array_equal(cmd["add_tcp_ft"], 0.0)


def test_in_cmd_under_a_joint_controller_a_far_commanded_joint_is_approached_by_bounded_steps(bench):
    m = bench.krc.msr
    m["control"] = ControlMode.JNT_IMP
    bench.krc.auto_state = False
    first = bench.cycle()["jnt_pos"].copy()
    m["state"] = FriState.CMD  # the KRC follows jntPos now
    m["cmd_jnt_pos"][2] += 0.5  # a corrupt (or forged) commanded joint, half a radian away
    steps = []
    last = first
    for _ in range(5):
        cmd = bench.cycle()
        steps.append(np.abs(cmd["jnt_pos"] - last).max())
        last = cmd["jnt_pos"].copy()
    bound = bench.link.limits.max_joint_step_rad + 1e-6
    assert max(steps) <= bound and steps[-1] > 0.9 * bench.link.limits.max_joint_step_rad


def test_unknown_control_sets_no_flags(bench):
    bench.krc.msr["control"] = ControlMode.OTHER
    assert int(bench.cycle()["cmd_flags"]) == 0


def test_hold_requests_cmd_only_with_ok_quality_and_then_commands_impedance(bench):
    hs = bench.link.handshake
    bench.krc.msr["quality"] = FriQuality.BAD
    assert bench.link.set_mode(LinkMode.HOLD) == ControlResult.OK
    cmd = bench.run(3)
    assert hs.requested_strategy(cmd) == KrlStrategy.CART_IMP
    assert hs.requested(cmd) == 0  # no start below OK
    assert bench.krc.msr["state"] == FriState.MON
    bench.krc.msr["quality"] = FriQuality.OK  # OK is enough: never wait for PERFECT
    cmd = bench.cycle()
    assert hs.requested(cmd) == hs.start_value
    assert bench.krc.msr["state"] == FriState.CMD
    cmd = bench.run(2)
    assert bench.link.commanding
    assert int(cmd["cmd_flags"]) == CART_FLAGS
    np.testing.assert_allclose(cmd["cart_pos"], HOME_FRAME, atol=1e-7)
    np.testing.assert_allclose(cmd["cart_stiffness"], [2000, 2000, 2000, 200, 200, 200])
    np.testing.assert_allclose(cmd["cart_damping"], 0.7, rtol=1e-6)
    np.testing.assert_array_equal(cmd["add_tcp_ft"], 0.0)


def test_hold_stays_at_the_entry_pose_when_pushed(bench):
    bench.link.set_mode(LinkMode.HOLD)
    bench.run(3)
    bench.krc.track = False
    for _ in range(4):
        bench.krc.msr["msr_cart_pos"][3] += 0.001  # the arm is pushed 4 mm in x, at 1 m/s
        cmd = bench.cycle()
    cmd = bench.run(3)
    assert cmd["cart_pos"][3] == pytest.approx(HOME_FRAME[3], abs=1e-6)


def test_entering_cmd_ramps_from_the_mirrored_command(bench):
    m = bench.krc.msr
    m["cmd_cart_pos"][3] = 0.5 + 0.002  # KRC commands 2 mm from where the arm is
    bench.link.set_mode(LinkMode.HOLD)
    bench.krc.track = False
    xs = []
    for _ in range(8):
        cmd = bench.cycle()
        if bench.link.commanding:
            xs.append(float(cmd["cart_pos"][3]))
    steps = np.diff([0.502] + xs)
    # the first commanded pose is one bounded step from the mirrored one
    assert np.all(np.abs(steps) <= 0.0005 + 1e-6)
    assert xs[-1] == pytest.approx(0.5, abs=1e-6)


def test_teach_commands_zero_stiffness_and_follows_the_arm(bench):
    bench.link.set_mode(LinkMode.TEACH)
    bench.run(3)
    bench.krc.track = False
    ys = []
    for i in range(1, 51):  # guided 2 cm along y at 1 m/s, then left there
        bench.krc.msr["msr_cart_pos"][7] = min(0.001 * i, 0.02)
        cmd = bench.cycle()
        ys.append(float(cmd["cart_pos"][7]))
    np.testing.assert_array_equal(cmd["cart_stiffness"], 0.0)
    assert int(cmd["cmd_flags"]) == CART_FLAGS
    assert np.abs(np.diff([0.0] + ys)).max() <= 0.0005 + 1e-6  # follows at the step bound
    assert ys[-1] == pytest.approx(0.02, abs=1e-7)
    # teach -> hold: holds where it was left
    bench.link.set_mode(LinkMode.HOLD)
    cmd = bench.cycle()
    assert cmd["cart_pos"][7] == pytest.approx(0.02, abs=1e-7)
    np.testing.assert_allclose(cmd["cart_stiffness"][:3], 2000)


def test_monitor_mode_asks_the_krc_back_to_mon(bench):
    hs = bench.link.handshake
    bench.link.set_mode(LinkMode.HOLD)
    bench.run(3)
    assert bench.krc.msr["state"] == FriState.CMD
    bench.link.set_mode(LinkMode.MONITOR)
    cmd = bench.cycle()
    assert hs.requested(cmd) == hs.stop_value
    assert bench.krc.msr["state"] == FriState.MON
    cmd = bench.cycle()
    assert hs.requested(cmd) == 0


def test_drives_off_in_cmd_mirrors_a_commanded_pose_only_where_the_arm_is(bench):
    bench.link.set_mode(LinkMode.HOLD)
    bench.run(3)
    m = bench.krc.msr
    m["power"] = 0
    bench.krc.track = False
    held = float(m["msr_cart_pos"][11])
    m["cmd_cart_pos"][11] = 0.7  # 10 cm from the arm: corrupt, never mirrored
    for _ in range(20):
        cmd = bench.cycle()
        assert not bench.link.commanding
        assert cmd["cart_pos"][11] == pytest.approx(held, abs=1e-7)
    # 2 mm: a commanded pose the arm agrees with, and the KRC has not followed
    # for 20 cycles: re-seeded, mirrored exactly (what FRI asks before CMD)
    m["cmd_cart_pos"][11] = held + 0.002
    assert bench.cycle()["cart_pos"][11] == pytest.approx(held + 0.002, abs=1e-7)


def test_one_mon_datagram_between_cmd_ones_moves_the_command_by_one_bounded_step_only(bench):
    bench.link.set_mode(LinkMode.HOLD)
    held = bench.run(5)["cart_pos"].copy()
    assert bench.link.commanding
    m = bench.krc.msr
    bench.krc.auto_state = bench.krc.track = False
    m["state"] = FriState.MON  # one datagram says MON, commanding 3 mm away (close to the arm)
    m["cmd_cart_pos"][3] += 0.003
    m["msr_cart_pos"][3] += 0.001
    first = bench.cycle()["cart_pos"].copy()
    m["state"] = FriState.CMD
    second = bench.cycle()["cart_pos"].copy()
    for a, b in ((held, first), (first, second)):
        assert np.linalg.norm(b[[3, 7, 11]] - a[[3, 7, 11]]) <= 0.0005 + 1e-6


def test_every_cycle_is_published_into_the_sample_ring(bench):
    reader = bench.samples.reader()
    bench.link.set_mode(LinkMode.HOLD)
    bench.krc.msr["est_ext_tcp_ft"] = [1, 2, 3, 0.1, 0.2, 0.3]
    n = 25
    bench.run(n)
    samples = reader.read()
    assert len(samples) == n and reader.lost == 0
    np.testing.assert_array_equal(samples["cycle"], np.arange(n))
    np.testing.assert_array_equal(samples["krc_seq"], np.arange(n))
    assert samples["fri_state"][0] == FriState.MON and samples["fri_state"][-1] == FriState.CMD
    assert np.all(samples["mode"] == LinkMode.HOLD)
    assert np.all(samples["answer_latency_s"] > 0)
    np.testing.assert_allclose(samples["est_ext_tcp_ft"][-1], [1, 2, 3, 0.1, 0.2, 0.3], rtol=1e-6)
    np.testing.assert_allclose(samples["setpoint_cart_stiffness"][-1], [2000, 2000, 2000, 200, 200, 200])
    assert samples["cmd_flags"][-1] == CART_FLAGS
    assert np.all(np.diff(samples["t_host_s"]) > 0)


def test_sequence_gaps_are_counted_and_late_or_far_ones_dropped(bench):
    bench.cycle()
    bench.krc.seq += 3  # three measurements lost on the wire
    bench.cycle()
    bench.krc.seq -= 2  # an old one arrives late: dropped, never answered
    bench.krc.send()
    assert not bench.link.poll()
    bench.krc.seq += 5000  # a jump far beyond the link-loss timeout's cycles
    bench.krc.send()
    assert not bench.link.poll()
    assert bench.krc.try_receive(0.05) is None
    stats = bench.link.stats
    assert stats.get(Counter.LOST_MEASUREMENTS) == 3
    assert stats.get(Counter.OUT_OF_ORDER) == 1
    assert stats.get(Counter.IMPLAUSIBLE) == 2
    assert stats.summary()["implausible_by_reason"] == {"sequence": 2}
    assert stats.get(Counter.CYCLES) == 2


def test_a_repeat_of_the_answered_measurement_is_ignored_not_a_fault(make_bench):
    """A lockstep emulator's probe (or a duplicated datagram) repeats the last measurement: it is
    counted, never answered twice, and no run of them makes the link hold as implausible ones do.
    (A loaded host may pause this test longer than the default 0.1 s link-loss timeout, and after
    a declared loss the next measurement, whatever its counter, starts afresh.)"""
    bench = make_bench(limits=SafetyLimits(link_loss_timeout_s=5.0))
    bench.cycle()
    for _ in range(2 * IMPLAUSIBLE_RUN):
        bench.krc.seq = (bench.krc.seq - 1) & 0xFFFF  # the one just answered
        bench.krc.send()
        assert not bench.link.poll()
    assert bench.krc.try_receive(0.05) is None
    bench.cycle()  # the next measurement is answered as usual
    stats = bench.link.stats
    assert stats.get(Counter.REPEATED) == 2 * IMPLAUSIBLE_RUN
    assert stats.get(Counter.IMPLAUSIBLE) == 0 and stats.get(Counter.IMPLAUSIBLE_HOLDS) == 0
    assert stats.get(Counter.CYCLES) == 2 and bench.link.hold_reason_count == 0


def test_quality_histogram_counts_reported_quality(bench):
    for q in (FriQuality.BAD, FriQuality.OK, FriQuality.OK, FriQuality.PERFECT):
        bench.krc.msr["quality"] = q
        bench.cycle()
    summary = bench.link.stats.summary()
    assert summary["quality_cycles"] == {"unacceptable": 0, "bad": 1, "ok": 2, "perfect": 1}
    assert summary["cycles"] == 4
    assert 0 < summary["answer_latency_us"]["p50"] <= summary["answer_latency_us"]["p999"]


def test_flag_constants_of_the_cartesian_controller():
    assert CART_FLAGS == CmdFlags.CARTPOS | CmdFlags.TCPFT | CmdFlags.CARTSTIFF | CmdFlags.CARTDAMP == 0x3500
