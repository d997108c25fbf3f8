
import pytest

from tests.support.blackbox import BlackBoxEmulator, free_udp_port


@pytest.fixture(scope="session")
def black_box():
    """One `appliance emulator --black-box --lockstep` (with the operator's hands) for the lab tests, and the port it sends to."""
    port = free_udp_port()
    emulator = BlackBoxEmulator(port, operator=True)
    yield emulator, port
    emulator.stop()
