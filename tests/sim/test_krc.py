"""The emulated KRC's state machine and per-cycle duties, on a fake clock (no sockets)."""
import numpy as np
import pytest

from drivers.fri.codec import (
    CMD_SIZE,
    FLAGS_FOR_CONTROL,
    CmdFlags,
    ControlMode,
    FriQuality,
    FriState,
    KrlStrategy,
    decode_measurement,
    encode,
    mirror_current_command,
    new_command,
    next_seq,
)
from drivers.fri.handshake import KrlHandshake
from sim.arm_physics import ArmPhysics
from sim.krc import POWER_ALL_DRIVES, Krc, KrcConfig, KrcConfigError, KrcError, KrcWarning

HS = KrlHandshake()


class FakeLoop:
    """Drives a Krc cycle by cycle like the network loop, with a fake clock."""

    def __init__(self, krc: Krc):
        self.krc = krc
        self.t = 0.0
        self.cmd = new_command()
        self.seq = 0

    def cycle(self, edit=None, answer=True, latency_s=100e-6):
        krc = self.krc
        msr = decode_measurement(krc.advance(self.t))
        krc.on_sent(self.t)
        if answer:
            c = self.cmd
            self.seq = next_seq(self.seq)
            c["send_seq"] = self.seq
            c["refl_seq"] = msr["send_seq"]
            mirror_current_command(msr, c)
            c["cmd_flags"] = int(FLAGS_FOR_CONTROL[ControlMode(int(msr["control"]))])
            if edit:
                edit(msr, c)
            krc.on_datagram(encode(c), self.t + latency_s)
        self.t += krc.config.cycle_s
        return msr

    def cycles(self, n, **kw):
        for _ in range(n):
            msr = self.cycle(**kw)
        return msr


@pytest.fixture(scope="module")
def physics():
    return ArmPhysics(scene="bare")


@pytest.fixture
def loop(physics):
    physics.reset()
    krc = Krc(physics, KrcConfig())
    krc.fri_open()
    return FakeLoop(krc)


def start(msr, cmd):
    HS.request_start(cmd)


def stop(msr, cmd):
    HS.request_stop(cmd)


def test_first_measurement_fields(loop):
    msr = loop.cycle()
    assert msr["send_seq"] == 0
    assert FriState(int(msr["state"])) == FriState.MON
    assert FriQuality(int(msr["quality"])) == FriQuality.UNACCEPTABLE
    assert msr["power"] == POWER_ALL_DRIVES and msr["control"] == ControlMode.POSITION
    assert msr["desired_msr_sample_time"] == np.float32(0.001) == msr["desired_cmd_sample_time"]
    assert msr["timestamp"] == np.float32(0.001)
    assert np.all(msr["temperature"] == np.float32(35.0))
    np.testing.assert_allclose(msr["cmd_jnt_pos"], msr["msr_jnt_pos"], atol=1e-4)
    assert np.all(msr["cmd_jnt_pos_fri_offset"] == 0)
    frame = msr["msr_cart_pos"].reshape(3, 4)
    np.testing.assert_allclose(frame[:, :3] @ frame[:, :3].T, np.eye(3), atol=1e-5)
    assert np.any(msr["mass_matrix"] != 0) and np.any(msr["jacobian"] != 0)


def test_send_and_reflected_sequence_counters_wrap(loop):
    loop.krc.msr["send_seq"] = 65533
    loop.seq = 65533
    seen = [(int(m["send_seq"]), int(m["refl_seq"])) for m in (loop.cycle() for _ in range(4))]
    # the measurement reflects the command answering the previous measurement
    assert seen == [(65534, 0), (65535, 65534), (0, 65535), (1, 0)]


def test_timestamps_advance_one_cycle_each(loop):
    stamps = [float(loop.cycle()["timestamp"]) for _ in range(50)]
    np.testing.assert_allclose(np.diff(stamps), 0.001, atol=1e-6)


def test_start_waits_for_quality_then_enters_cmd_and_acks(loop):
    msrs = [loop.cycle(edit=start) for _ in range(110)]
    states = [int(m["state"]) for m in msrs]
    first_cmd = states.index(FriState.CMD)
    assert first_cmd >= 100  # quality is UNACCEPTABLE until 100 packets were graded
    assert all(m["warning"] & KrcWarning.START_REFUSED for m in msrs[1:first_cmd])
    cmd_msr = msrs[first_cmd]
    assert HS.acknowledged(cmd_msr) and not HS.acknowledged(msrs[first_cmd - 1])
    assert cmd_msr["quality"] >= FriQuality.OK and cmd_msr["warning"] == 0
    after_stop = loop.cycles(2, edit=stop)
    assert after_stop["state"] == FriState.MON and not HS.acknowledged(after_stop)


def test_interpolation_error_when_the_command_does_not_mirror(loop):
    loop.cycles(105)

    def start_off_pose(msr, cmd):
        HS.request_start(cmd)
        cmd["jnt_pos"][2] += 0.01  # 10 mrad off the current command

    msr = loop.cycles(20, edit=start_off_pose)
    assert msr["state"] == FriState.MON
    assert msr["error"] & KrcError.INTERPOLATION
    assert loop.krc.counters.interpolation_errors == 1
    msr = loop.cycles(2, edit=start)
    assert msr["state"] == FriState.CMD and msr["error"] == 0


def enter_cmd(loop, strategy=None):
    def edit(msr, cmd):
        HS.request_start(cmd)
        if strategy is not None:
            HS.set_strategy(cmd, strategy)
            cmd["cmd_flags"] = int(FLAGS_FOR_CONTROL[{10: 1, 20: 2, 30: 3}[strategy]])

    msr = loop.cycles(110, edit=edit)
    assert msr["state"] == FriState.CMD
    return msr


def test_position_command_moves_the_arm(loop):
    msr = enter_cmd(loop)
    target = np.array(msr["cmd_jnt_pos"], dtype=np.float32)
    target[0] += 0.02

    def move(msr, cmd):
        HS.request_start(cmd)
        cmd["jnt_pos"] = target

    msr = loop.cycles(300, edit=move)
    np.testing.assert_allclose(msr["cmd_jnt_pos"], target, atol=1e-6)
    assert abs(msr["msr_jnt_pos"][0] - target[0]) < 1e-3


def test_commands_whose_flags_do_not_fit_are_not_executed(loop):
    msr = enter_cmd(loop)
    held = np.array(msr["cmd_jnt_pos"])

    def wrong_flags(msr, cmd):
        HS.request_start(cmd)
        cmd["jnt_pos"][0] = held[0] + 0.05
        cmd["cmd_flags"] = int(CmdFlags.JNTPOS | CmdFlags.CARTPOS)

    msr = loop.cycles(50, edit=wrong_flags)
    assert msr["state"] == FriState.CMD
    assert msr["warning"] & KrcWarning.FLAGS_MISMATCH
    assert loop.krc.counters.flags_mismatch == 49  # the 50th waits for the next cycle
    np.testing.assert_array_equal(msr["cmd_jnt_pos"], held)
    assert abs(msr["msr_jnt_pos"][0] - held[0]) < 1e-3


def test_strategy_changes_only_in_mon(loop):
    def cart(msr, cmd):
        HS.set_strategy(cmd, KrlStrategy.CART_IMP)

    msr = loop.cycles(3, edit=cart)
    assert msr["control"] == ControlMode.CART_IMP
    np.testing.assert_allclose(msr["cmd_cart_pos"], msr["msr_cart_pos"], atol=1e-4)
    msr = enter_cmd(loop, strategy=KrlStrategy.CART_IMP)

    def joint_in_cmd(msr, cmd):
        HS.request_start(cmd)
        HS.set_strategy(cmd, KrlStrategy.JNT_IMP)

    msr = loop.cycles(5, edit=joint_in_cmd)
    assert msr["state"] == FriState.CMD and msr["control"] == ControlMode.CART_IMP


def test_lost_answers_force_mon(loop):
    enter_cmd(loop)
    msr = None
    for i in range(60):
        msr = loop.cycle(edit=start, answer=(i % 2 == 0))
    assert msr["state"] == FriState.MON
    assert msr["error"] & KrcError.QUALITY_FALLBACK
    assert msr["quality"] < FriQuality.OK
    assert loop.krc.counters.quality_fallbacks == 1


def test_drives_off_force_mon_and_refuse_start(loop):
    enter_cmd(loop)
    loop.krc.set_power(False)
    msr = loop.cycles(5, edit=start)
    assert msr["state"] == FriState.MON and msr["power"] == 0
    assert msr["error"] & KrcError.POWER_FALLBACK and msr["warning"] & KrcWarning.START_REFUSED
    loop.krc.set_power(True)
    assert loop.cycles(2, edit=start)["state"] == FriState.CMD


def test_fri_offset_is_reported_and_must_be_mirrored(physics):
    physics.reset()
    offset = (0.1, -0.05, 0.0, 0.02, 0.0, 0.0, 0.3)
    krc = Krc(physics, KrcConfig(jnt_pos_fri_offset_rad=offset))
    krc.fri_open()
    loop = FakeLoop(krc)
    msr = loop.cycle()
    np.testing.assert_allclose(msr["cmd_jnt_pos_fri_offset"], offset, atol=1e-7)
    np.testing.assert_allclose(msr["cmd_jnt_pos"] + msr["cmd_jnt_pos_fri_offset"], msr["msr_jnt_pos"], atol=1e-4)

    def ignore_offset(msr, cmd):
        HS.request_start(cmd)
        cmd["jnt_pos"] = msr["cmd_jnt_pos"]

    msr = loop.cycles(110, edit=ignore_offset)
    assert msr["state"] == FriState.MON and msr["error"] & KrcError.INTERPOLATION
    assert loop.cycles(2, edit=start)["state"] == FriState.CMD  # mirror_current_command adds the offset


def test_malformed_datagrams_are_dropped_and_counted(loop):
    good = new_command()
    wrong_id = new_command()
    wrong_id["datagram_id"] = 0x2006
    wrong_size_field = new_command()
    wrong_size_field["packet_size"] = 916
    for junk in (b"", b"\x00" * (CMD_SIZE - 1), encode(wrong_id), encode(wrong_size_field), b"\xff" * 916):
        assert not loop.krc.on_datagram(junk, 0.0)
    assert loop.krc.on_datagram(encode(good), 0.0)
    assert loop.krc.counters.malformed == 5 and loop.krc.counters.commands == 1


def test_bad_settings_raise_clear_errors(physics):
    with pytest.raises(KrcConfigError, match="1..100 ms"):
        KrcConfig(cycle_s=0.2)
    with pytest.raises(KrcConfigError, match="whole number"):
        KrcConfig(cycle_s=0.0015)
    with pytest.raises(KrcConfigError, match="jnt_pos_fri_offset_rad"):
        KrcConfig(jnt_pos_fri_offset_rad=(0.0,))


def test_longer_cycle_steps_physics_per_millisecond(physics):
    physics.reset()
    krc = Krc(physics, KrcConfig(cycle_s=0.004))
    krc.fri_open()
    before = physics.sim_time_s
    msr = decode_measurement(krc.advance(0.0))
    assert physics.sim_time_s - before == pytest.approx(0.004)
    assert msr["desired_msr_sample_time"] == np.float32(0.004) and msr["timestamp"] == np.float32(0.004)
