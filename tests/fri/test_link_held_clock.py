"""The lockstep clock held by the link's client (drivers/fri/process.py, client.py: hold_clock)
against the lockstep emulator over loopback UDP: the emulator's time passes only by the cycles
the client grants, and stands still between grants however long the client takes; a control
request names the last answered measurement (after_seq), so it sees the state of a fixed cycle."""
import time

import pytest

from drivers.fri.client import LinkCommandError
from drivers.fri.link import LinkConfig
from drivers.fri.process import LinkProcess
from drivers.fri.shm_protocol import GateEvent
from drivers.types import LinkMode
from sim.control import EmulatorControl

emulator = pytest.importorskip("sim.emulator")


@pytest.fixture(scope="module")
def held():
    config = LinkConfig(listen_port=0, lockstep=True, hold_clock=True)
    with LinkProcess(config, sample_capacity=1 << 14, setpoint_capacity=1 << 10) as link:
        emu_config = emulator.EmulatorConfig(remote=link.address, lockstep=True, control_port=0, ft_port=None)
        emu = emulator.EmulatorProcess(emu_config).start(timeout_s=60.0)
        client = link.client()
        control = EmulatorControl(port=emu.control_address[1], timeout_s=5.0, after_seq=client.answered_krc_seq)
        try:
            yield client, control
        finally:
            control.close()
            emu.stop()


def test_the_emulator_runs_exactly_the_granted_cycles_and_stands_still_between_grants(held):
    client, control = held
    assert client.clock_held
    before = client.status().cycles
    time.sleep(0.3)  # nothing granted: no cycle, however long we take
    assert client.status().cycles == before
    sim_before = control.truth()["sim_time_s"]
    assert client.answered_krc_seq() is None  # nothing answered yet
    st = client.run_cycles(100)
    assert st.cycles == before + 100 and client.answered_krc_seq() == 99  # measurements 0..99
    assert control.truth()["sim_time_s"] == pytest.approx(sim_before + 0.100, abs=1e-9)
    time.sleep(0.3)
    assert client.status().cycles == before + 100
    assert control.truth()["sim_time_s"] == pytest.approx(sim_before + 0.100, abs=1e-9)
    st = client.run_for_s(0.05)
    assert st.cycles == before + 150 and st.krc_clock_s == pytest.approx(st.cycles * 0.001, abs=1e-6)  # float32 cycle


def test_a_grant_ends_at_the_awaited_event_and_waits_count_emulator_seconds(held):
    client, _ = held
    client.run_cycles(20)
    client.set_mode(LinkMode.HOLD)
    st = client.run_cycles(5000, GateEvent.COMMANDING)  # ends in the cycle the KRC enters CMD
    assert st.commanding and st.cycles < 5000
    assert client.status().cycles == st.cycles  # and the link paused there
    began = st.krc_clock_s
    with pytest.raises(LinkCommandError, match="emulator time"):
        client.wait_until(lambda s: False, 0.05, "nothing")
    assert 0.05 <= client.status().krc_clock_s - began < 0.05 + 0.011  # in grants of 10 cycles


def test_a_link_that_does_not_hold_the_clock_refuses_grants():
    with LinkProcess(LinkConfig(listen_port=0, lockstep=True), sample_capacity=1 << 10,
                     setpoint_capacity=1 << 8) as link:
        client = link.client()
        assert not client.clock_held
        with pytest.raises(LinkCommandError, match="hold_clock"):
            client.run_cycles(10)
