"""Starting the REAL appliance.service.Appliance on the emulator for the browser tests.

While the service does not yet implement the whole ApplianceApi, the tests
that need it are skipped with the list of missing methods."""
from __future__ import annotations

import inspect

from appliance.api import ApplianceApi

API_METHODS = [
    name for name, value in vars(ApplianceApi).items() if inspect.isfunction(value) and not name.startswith("_")
]


def missing_api_methods() -> list[str]:
    """The ApplianceApi methods appliance.service.Appliance lacks (all of them if it does not import)."""
    try:
        from appliance.service import Appliance
    except Exception as exc:  # noqa: BLE001 - reported as the skip reason
        return [f"(appliance.service does not import: {exc})"]
    return [name for name in API_METHODS if not callable(getattr(Appliance, name, None))]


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
