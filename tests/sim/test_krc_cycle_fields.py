"""The emulated KRC's per-cycle record work: which command fields it takes over, what it reports."""
import numpy as np
import pytest

from drivers.fri.codec import (
    FLAGS_FOR_CONTROL,
    CmdFlags,
    ControlMode,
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
from sim.krc import POWER_ALL_DRIVES, Krc, KrcConfig, KrcWarning

HS = KrlHandshake()


@pytest.fixture(scope="module")
def physics():
    return ArmPhysics(scene="bare")


class Remote:
    def __init__(self, krc: Krc):
        self.krc, self.cmd, self.seq, self.t = krc, new_command(), 0, 0.0

    def cycle(self, edit=None):
        msr = decode_measurement(self.krc.advance(self.t))
        self.krc.on_sent(self.t)
        c = self.cmd
        self.seq = next_seq(self.seq)
        c["send_seq"], c["refl_seq"] = self.seq, msr["send_seq"]
        mirror_current_command(msr, c)
        HS.set_strategy(c, KrlStrategy.JNT_IMP)
        HS.request_start(c)
        c["cmd_flags"] = int(FLAGS_FOR_CONTROL[ControlMode(int(msr["control"]))])
        if edit:
            edit(c)
        self.krc.on_datagram(encode(c), self.t + 1e-4)
        self.t += self.krc.config.cycle_s
        return msr


@pytest.fixture
def remote(physics):
    physics.reset()
    krc = Krc(physics, KrcConfig(cycle_s=0.002))
    krc.fri_open()
    remote = Remote(krc)
    for _ in range(120):
        msr = remote.cycle()
    assert msr["state"] == FriState.CMD and msr["control"] == ControlMode.JNT_IMP
    return remote


def test_a_datagram_becomes_the_latest_command_byte_for_byte(remote):
    cmd = new_command()
    cmd["send_seq"], cmd["refl_seq"] = 77, 78
    cmd["jnt_pos"] = np.arange(7) * 0.1
    cmd["krl_real"][3] = 2.5
    assert remote.krc.on_datagram(encode(cmd), remote.t)
    assert remote.krc.latest.tobytes() == encode(cmd)


def test_only_the_flagged_fields_are_taken_over(remote):
    krc = remote.krc
    stiffness = np.array(krc.current["jnt_stiffness"])
    trq = np.array(krc.current["add_jnt_trq"])
    target = np.array(krc.current["jnt_pos"])
    target[2] += 0.01

    def joint_positions_only(c):
        c["jnt_pos"] = target
        c["jnt_stiffness"] = 123.0  # not flagged: must be ignored
        c["add_jnt_trq"] = 9.0
        c["cmd_flags"] = int(CmdFlags.JNTPOS)

    remote.cycle(joint_positions_only)
    msr = remote.cycle(joint_positions_only)
    assert not msr["warning"] & KrcWarning.FLAGS_MISMATCH
    assert krc.current["cmd_flags"] == int(CmdFlags.JNTPOS)
    np.testing.assert_array_equal(krc.current["jnt_pos"], target.astype(np.float32))
    np.testing.assert_array_equal(krc.current["jnt_stiffness"], stiffness)
    np.testing.assert_array_equal(krc.current["add_jnt_trq"], trq)
    np.testing.assert_array_equal(msr["cmd_jnt_pos"], target.astype(np.float32))

    def all_joint_fields(c):
        c["jnt_stiffness"] = 321.0

    remote.cycle(all_joint_fields)
    remote.cycle(all_joint_fields)
    assert np.all(krc.current["jnt_stiffness"] == np.float32(321.0))


def test_the_cycle_fields_of_a_two_step_cycle(remote):
    krc = remote.krc
    before, answered = krc.sim_time_s, remote.seq
    msr = remote.cycle()
    assert msr["timestamp"] == np.float32(before + 0.002)
    assert msr["state"] == FriState.CMD and HS.acknowledged(msr)
    assert msr["power"] == POWER_ALL_DRIVES and msr["control"] == ControlMode.JNT_IMP
    assert msr["error"] == 0 and msr["warning"] == 0
    assert msr["refl_seq"] == answered  # the command that answered the previous measurement
    assert msr["answer_rate"] == pytest.approx(1.0, abs=0.05)
    assert msr["krl_bool"] == 1 << HS.ack_bit
    krc.set_power(False)
    msr = remote.cycle()
    msr = remote.cycle()
    assert msr["power"] == 0 and msr["state"] == FriState.MON and not HS.acknowledged(msr)
