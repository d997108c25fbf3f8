import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))

from blackbox import BlackBoxEmulator, free_udp_port  # noqa: E402


@pytest.fixture(scope="session")
def black_box():
    """One `appliance emulator --black-box --lockstep` for the module's appliances, and the port it sends to."""
    port = free_udp_port()
    emulator = BlackBoxEmulator(port)
    yield emulator, port
    emulator.stop()
