"""Starting the REAL appliance.service.Appliance on the emulator for the browser tests."""
from __future__ import annotations


def appliance_config():
    """The default configuration with every port free on loopback."""
    from appliance.config import Config
    from appliance.service import free_udp_port

    config = Config()
    config.robot.listen_port = free_udp_port(config.robot.listen_host)
    config.panel.port = 0
    return config.validate()


def bring_up(app):
    """Start ``app`` (not started yet) as `appliance serve` does: robot holding, KRC in CMD."""
    app.start()
    try:
        app.set_mode("hold")  # the KRC enters CMD once the link commands
        app.wait_connected(15.0)
    except Exception:
        app.stop()
        raise
    return app


def start_appliance(data_dir, lockstep: bool = False):
    """A started Appliance on the emulator (real time unless ``lockstep``), robot holding."""
    from appliance.service import Appliance

    return bring_up(Appliance(appliance_config(), data_dir, lockstep=lockstep))
