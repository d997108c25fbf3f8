"""Settings that keep every test appliance on free loopback ports."""
import pytest

from appliance.config import Config


@pytest.fixture(scope="session")
def free_ports_config() -> Config:
    """The built-in configuration with the FRI, control and panel ports left to the system."""
    cfg = Config()
    cfg.robot.listen_port = 0
    cfg.emulator.control_port = 0
    cfg.panel.port = 0
    return cfg


@pytest.fixture
def free_ports_toml(tmp_path):
    """The same as an appliance.toml, for the command line."""
    path = tmp_path / "appliance.toml"
    path.write_text("[robot]\nlisten_port = 0\n[emulator]\ncontrol_port = 0\n[panel]\nport = 0\n")
    return path
