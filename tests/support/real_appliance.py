"""Starting the REAL appliance.service.Appliance on the emulator for the browser tests."""
from __future__ import annotations


def start_appliance(data_dir):
    """A started Appliance on the emulator, every port chosen free on loopback, robot holding."""
    from appliance.config import Config
    from appliance.service import Appliance, free_udp_port

    config = Config()
    config.robot.listen_port = free_udp_port(config.robot.listen_host)
    config.panel.port = 0
    app = Appliance(config.validate(), data_dir).start()
    try:
        app.set_mode("hold")  # as `appliance serve` does: the KRC enters CMD once the link commands
        app.wait_connected(15.0)
    except Exception:
        app.stop()
        raise
    return app
