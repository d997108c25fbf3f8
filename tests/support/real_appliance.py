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


def start_appliance(data_dir, lockstep: bool = False, hold_clock: bool = False):
    """A started Appliance on the emulator (real time unless ``lockstep``), robot holding.
    ``hold_clock`` (lockstep): the emulator steps only while something waits on the robot, so an
    appliance whose robot stands idle costs no CPU (its tab's work runs beside it)."""
    from appliance.service import Appliance

    return bring_up(Appliance(appliance_config(), data_dir, lockstep=lockstep or hold_clock, hold_clock=hold_clock))


def serve_process(tmp_path, lockstep: bool = False):
    """`appliance serve` (emulator default, every port free, data dir ``tmp_path``/data) as its own
    process group, its output in ``tmp_path``/serve.log. Returns (process, log path, panel URL) once
    it says the robot holds. Stop it with ``stop_serve``."""
    import os
    import re
    import signal
    import subprocess
    import sys

    from tests.support.browser import wait_until

    config = tmp_path / "appliance.toml"
    config.write_text("[robot]\nlisten_port = 0\n[emulator]\ncontrol_port = 0\n[panel]\nport = 0\n")
    log = tmp_path / "serve.log"
    with open(log, "w") as out:
        proc = subprocess.Popen(
            [sys.executable, "-m", "appliance", "--config", str(config), "--data-dir", str(tmp_path / "data"), "serve"]
            + (["--lockstep"] if lockstep else []),
            stdout=out, stderr=subprocess.STDOUT, start_new_session=True,
        )
    try:
        assert wait_until(lambda: "robot holding" in log.read_text() or proc.poll() is not None, 120.0), log.read_text()
        found = re.search(r"panel at (http://\S+/)", log.read_text())
        assert found and proc.poll() is None, log.read_text()
    except BaseException:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
        raise
    return proc, log, found.group(1)


def stop_serve(proc, timeout_s: float = 60.0) -> None:
    """Ctrl-C to the process group of ``serve_process``'s process; killed when it does not end in time."""
    import os
    import signal
    import subprocess

    if proc.poll() is not None:
        return
    os.killpg(proc.pid, signal.SIGINT)
    try:
        proc.wait(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
        raise
