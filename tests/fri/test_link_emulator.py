"""Integration: the link process against the emulated KRC (sim.emulator) over loopback UDP."""
import numpy as np
import pytest

from drivers.fri.codec import FriState
from drivers.fri.link import LinkConfig
from drivers.fri.process import LinkProcess
from drivers.fri.safety import SafetyLimits
from drivers.types import LinkMode
from tests.support.fri_fake_krc import trajectory
from tests.support.stalled_stream import stall_a_stream

emulator = pytest.importorskip("sim.emulator")


@pytest.fixture(scope="module")
def link_and_emulator():
    config = LinkConfig(listen_port=0, limits=SafetyLimits(watchdog_timeout_s=0.05))
    with LinkProcess(config, sample_capacity=1 << 15, setpoint_capacity=1 << 12) as link:
        emu_config = emulator.EmulatorConfig(remote=link.address, lockstep=True, control_port=None)
        emu = emulator.EmulatorProcess(emu_config).start(timeout_s=60.0)
        try:
            yield link, emu
        finally:
            emu.stop()


def test_reaches_cmd_through_the_handshake_and_holds_within_1mm(link_and_emulator):
    link, _ = link_and_emulator
    client = link.client()
    st = client.wait_until(lambda s: s.cycles > 20, 30.0, "measurements from the emulator")
    assert st.fri_state == FriState.MON
    client.set_mode(LinkMode.HOLD)
    st = client.wait_commanding(10.0)
    assert st.fri_state == FriState.CMD
    start = st.msr_cart_pos.copy()
    reader = client.samples()
    client.wait_until(lambda s: s.cycles > st.cycles + 1000, 20.0, "1000 cycles in hold")
    samples = reader.read()
    drift = np.linalg.norm(samples["msr_cart_pos"][:, [3, 7, 11]] - start[[3, 7, 11]], axis=1)
    assert drift.max() < 0.001
    assert np.all(samples["fri_state"] == FriState.CMD)
    assert client.status().stats["dropped_datagrams"] == 0


def test_stale_stream_makes_the_emulated_robot_hold(link_and_emulator):
    link, _ = link_and_emulator
    client = link.client()
    client.set_mode(LinkMode.HOLD)
    st = client.wait_commanding(10.0)
    here = st.msr_cart_pos.copy()
    n = 400
    frames = np.repeat(here[None, :], n, axis=0)
    frames[:, 3] += np.linspace(0.0, 0.01, n)  # 1 cm along x in 0.4 s
    points = trajectory(frames, trajectory_id=900, stiffness=(2000, 2000, 2000, 200, 200, 200))
    held = stall_a_stream(client, points, pushed=150, hold_cycles=300)  # announces 400 points, stalls after 150
    # it holds where the stall left it: the setpoint stays put, the arm settles near it
    np.testing.assert_allclose(held["setpoint_cart_pos"][:, 3], held["setpoint_cart_pos"][0, 3], atol=1e-6)
    assert abs(held["msr_cart_pos"][-1, 3] - held["setpoint_cart_pos"][0, 3]) < 0.001
    assert held["setpoint_cart_pos"][0, 3] < here[3] + 0.0045  # never went on toward the far end
