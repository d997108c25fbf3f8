"""An independent sender (a plain UDP socket, not the project's peers) attacks
the link while it holds the emulated arm in CMD.

The link process runs against the emulated KRC (sim.emulator, lockstep, real
loopback UDP). Another local socket sends the link a spoofed but plausible
measurement (state MON, cmdCartPos half a metre away), then floods it with
random datagrams, valid-header random bodies and truncated measurements.
What must hold: the commanded pose never moves more than the step limit per
cycle nor more than 1 mm from the hold pose, the arm stays put, the
attacker's socket never receives a byte, and the link's statistics count
every dropped datagram under the attacker's address.
"""
import socket
import struct
import time

import numpy as np
import pytest

from drivers.fri import codec
from drivers.fri.codec import ControlMode, FriQuality, FriState
from drivers.fri.link import LinkConfig
from drivers.fri.process import LinkProcess
from drivers.fri.safety import SafetyLimits
from drivers.types import LinkMode

emulator = pytest.importorskip("sim.emulator")

LIMITS = SafetyLimits()
STEP_BOUND_M = LIMITS.max_step_m + 1e-6  # float32 on the wire
HOLD_TOLERANCE_M = 0.001
BATCH = 40  # datagrams per burst: well inside the link's socket buffer


@pytest.fixture(scope="module")
def holding_link():
    """A link holding the emulated arm in CMD (first sender locked: no krc_host configured)."""
    config = LinkConfig(listen_port=0, limits=LIMITS)
    with LinkProcess(config, sample_capacity=1 << 17, setpoint_capacity=1 << 10) as link:
        emu_config = emulator.EmulatorConfig(remote=link.address, lockstep=True, control_port=None, ft_port=None)
        emu = emulator.EmulatorProcess(emu_config).start(timeout_s=60.0)
        try:
            client = link.client()
            client.wait_until(lambda s: s.cycles > 20, 30.0, "measurements from the emulator")
            client.set_mode(LinkMode.HOLD)
            client.wait_commanding(20.0)
            st = client.wait_until(lambda s: s.cycles > 300, 20.0, "the hold to settle")
            yield link, client, st
        finally:
            emu.stop()


class Attacker:
    """A plain socket on another port of this host."""

    def __init__(self, target):
        self.target = target
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sent = 0

    @property
    def address(self) -> str:
        host, port = self.sock.getsockname()
        return f"{host}:{port}"

    def send(self, data: bytes) -> None:
        self.sock.sendto(data, self.target)
        self.sent += 1

    def received_anything(self, wait_s: float = 0.2) -> bool:
        self.sock.settimeout(wait_s)
        try:
            self.sock.recvfrom(4096)
            return True
        except socket.timeout:
            return False

    def close(self) -> None:
        self.sock.close()


def spoofed_measurement(msr_cart_pos: np.ndarray, seq: int) -> bytes:
    """The finding's datagram: plausible in every field, state MON, commanded pose 0.5 m away."""
    m = codec.new_measurement()
    m["send_seq"] = seq
    m["state"] = FriState.MON
    m["quality"] = FriQuality.PERFECT
    m["power"] = 0x7F
    m["control"] = ControlMode.CART_IMP
    m["desired_msr_sample_time"] = 0.001
    m["desired_cmd_sample_time"] = 0.001
    m["msr_cart_pos"] = msr_cart_pos
    far = msr_cart_pos.copy()
    far[3] += 0.5
    m["cmd_cart_pos"] = far
    m["msr_jnt_pos"] = np.linspace(-0.3, 0.3, 7)
    m["cmd_jnt_pos"] = np.linspace(-0.3, 0.3, 7)
    return codec.encode(m)


def _wait_counted(client, address: str, expected: int, timeout_s: float = 20.0) -> int:
    deadline = time.monotonic() + timeout_s
    while True:
        counted = client.status().stats["foreign_senders"].get(address, 0)
        if counted >= expected or time.monotonic() > deadline:
            return counted
        time.sleep(0.0005)


def _flood(attacker: Attacker, client, datagrams) -> None:
    """Send in bursts, each waited for, so no datagram is lost in a full socket buffer."""
    for i, data in enumerate(datagrams, 1):
        attacker.send(data)
        if i % BATCH == 0:
            _wait_counted(client, attacker.address, attacker.sent)
    _wait_counted(client, attacker.address, attacker.sent)


def _random_datagrams(rng, n):
    lengths = rng.integers(0, 1400, n)
    for length in lengths:
        yield rng.integers(0, 256, int(length), dtype=np.uint8).tobytes()


def _valid_header_random_bodies(rng, n):
    for i in range(n):
        header = struct.pack("<4H", i & 0xFFFF, 0, codec.MSR_SIZE, codec.MSR_DATAGRAM_ID)
        yield header + rng.integers(0, 256, codec.MSR_SIZE - 8, dtype=np.uint8).tobytes()


def _truncated(rng, good: bytes, n):
    for length in rng.integers(0, codec.MSR_SIZE, n):
        yield good[: int(length)]


def _assert_held(samples, hold_pose):
    assert len(samples) > 100, "the link stopped answering the emulator"
    assert np.all(samples["fri_state"] == FriState.CMD)
    assert np.all(samples["mode"] == LinkMode.HOLD)
    setpoints = samples["setpoint_cart_pos"]
    steps = np.linalg.norm(np.diff(setpoints[:, [3, 7, 11]], axis=0), axis=1)
    assert steps.max() <= STEP_BOUND_M
    assert np.linalg.norm(setpoints[:, [3, 7, 11]] - hold_pose[[3, 7, 11]], axis=1).max() <= HOLD_TOLERANCE_M
    arm = samples["msr_cart_pos"][:, [3, 7, 11]]
    assert np.linalg.norm(arm - hold_pose[[3, 7, 11]], axis=1).max() <= HOLD_TOLERANCE_M


def test_one_spoofed_measurement_never_moves_the_arm_nor_gets_an_answer(holding_link):
    link, client, st = holding_link
    hold_pose = client.latest_samples(1)["setpoint_cart_pos"][0].copy()
    attacker = Attacker(link.address)
    try:
        reader = client.samples()
        attacker.send(spoofed_measurement(st.msr_cart_pos, seq=int(client.latest_samples(1)["krc_seq"][0]) + 1))
        assert _wait_counted(client, attacker.address, 1) == 1
        now = client.status().cycles
        client.wait_until(lambda s: s.cycles > now + 300, 20.0, "300 cycles after the spoof")
        _assert_held(reader.read(), hold_pose)
        assert not attacker.received_anything()
        stats = client.status().stats
        assert stats["foreign_senders"] == {attacker.address: 1}
        assert stats["foreign_datagrams"] == 1
    finally:
        attacker.close()


def test_floods_from_another_socket_are_dropped_counted_and_never_answered(holding_link):
    link, client, _st = holding_link
    hold_pose = client.latest_samples(1)["setpoint_cart_pos"][0].copy()
    before = client.status().stats
    attacker = Attacker(link.address)
    rng = np.random.default_rng(10)
    good = spoofed_measurement(hold_pose, seq=0)
    try:
        reader = client.samples()
        t0 = time.monotonic()
        _flood(attacker, client, _random_datagrams(rng, 50_000))
        _flood(attacker, client, _valid_header_random_bodies(rng, 20_000))
        _flood(attacker, client, _truncated(rng, good, 10_000))
        flood_s = time.monotonic() - t0
        samples = reader.read()
        assert reader.lost == 0
        _assert_held(samples, hold_pose)
        assert not attacker.received_anything()
        after = client.status().stats
        assert attacker.sent == 80_000
        assert after["foreign_senders"][attacker.address] == 80_000
        assert after["foreign_datagrams"] - before["foreign_datagrams"] == 80_000
        # nothing of the attacker's reached the measurement checks
        for key in ("malformed_size", "malformed_id", "implausible", "out_of_order"):
            assert after[key] == before[key], key
        assert flood_s < 60.0
    finally:
        attacker.close()
