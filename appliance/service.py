"""Orchestration: the processes and services of one running appliance.

``Appliance(config, data_dir).start()`` brings up, in order: the emulator
process (when ``robot.hardware == "emulator"``), the real-time link process
(FRI remote side, with the F/T sensor polled in its cycle), the session store
and the recorder. ``stop()`` takes them down in reverse order, leaving the
robot holding. Everything binds loopback unless configured otherwise.
"""
from __future__ import annotations

import socket
import sys
import time
from pathlib import Path

from appliance.config import Config
from appliance.errors import UserError
from drivers.ati.connect import FtConnection
from drivers.fri.link import LinkConfig, LinkError
from drivers.fri.process import LinkClient, LinkCommandError, LinkProcess
from drivers.types import LinkMode


def free_udp_port(host: str = "127.0.0.1") -> int:
    """A UDP port free on ``host`` right now (the emulator needs the link's
    port before the link binds it)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind((host, 0))
        return sock.getsockname()[1]


class Appliance:
    """One running appliance. Use as a context manager or start()/stop()."""

    def __init__(self, config: Config, data_dir: Path, *, lockstep: bool | None = None, rt_priority: int | None = 80):
        self.config = config
        self.data_dir = Path(data_dir)
        self.lockstep = config.emulator.lockstep if lockstep is None else lockstep
        self.rt_priority = rt_priority
        self.emulator = None
        self.link: LinkProcess | None = None
        self.client: LinkClient | None = None

    @property
    def uses_emulator(self) -> bool:
        return self.config.robot.hardware == "emulator"

    def start(self, timeout_s: float = 30.0) -> "Appliance":
        robot = self.config.robot
        listen_port = robot.listen_port
        try:
            if self.uses_emulator:
                from sim.emulator import EmulatorConfig, EmulatorProcess

                if listen_port == 0:
                    listen_port = free_udp_port(robot.listen_host)
                self.emulator = EmulatorProcess(
                    EmulatorConfig(
                        remote=(robot.listen_host, listen_port),
                        cycle_ms=robot.cycle_ms,
                        scene=self.config.emulator.scene,
                        lockstep=self.lockstep,
                        control_port=self.config.emulator.control_port,
                    )
                ).start(timeout_s)
            self.link = LinkProcess(
                LinkConfig(
                    listen_host=robot.listen_host,
                    listen_port=listen_port,
                    limits=self.config.limits,
                    ft=self._ft_connection(),
                ),
                rt_priority=self.rt_priority,
            ).start(timeout_s)
            self.client = self.link.client()
        except (LinkError, OSError) as exc:
            self.stop()
            raise UserError(f"cannot start the link on {robot.listen_host}:{listen_port}: {exc}") from None
        except Exception as exc:
            self.stop()
            if type(exc).__name__ == "EmulatorError":
                raise UserError(str(exc)) from None
            raise
        return self

    def _ft_connection(self) -> FtConnection | None:
        sensor = self.config.sensor
        if sensor.protocol == "none":
            return None
        if self.emulator is not None:
            if self.emulator.ft_address is None:
                return None
            host, port = self.emulator.ft_address
            return FtConnection(protocol="netcanoem", interface="socketcand", channel="can0", host=host, port=port)
        return FtConnection(
            protocol=sensor.protocol, interface=sensor.interface, channel=sensor.channel,
            host=sensor.host, port=sensor.port or None, base_id=sensor.base_id,
        )

    def wait_connected(self, timeout_s: float = 10.0) -> None:
        """Wait until measurements arrive and the KRC is in CMD."""
        try:
            self.client.wait_commanding(timeout_s)
        except LinkCommandError as exc:
            raise UserError(f"the robot did not come up: {exc}") from None

    def emulator_control(self):
        """The emulator's control channel client (pushes, truth, faults)."""
        if self.emulator is None or self.emulator.control_address is None:
            raise UserError("this appliance runs a real robot: there is no emulator to control")
        from sim.control import EmulatorControl

        return EmulatorControl(*self.emulator.control_address)

    # --- robot -------------------------------------------------------------
    def set_mode(self, mode: str) -> None:
        names = {"monitor": LinkMode.MONITOR, "hold": LinkMode.HOLD, "teach": LinkMode.TEACH}
        if mode not in names:
            raise UserError(f"unknown mode {mode!r}: use monitor, hold or teach")
        try:
            self.client.set_mode(names[mode])
        except LinkCommandError as exc:
            raise UserError(str(exc)) from None

    def estop(self) -> None:
        self.client.estop()

    def reset(self) -> None:
        try:
            self.client.reset()
        except LinkCommandError as exc:
            raise UserError(str(exc)) from None

    def stop(self) -> None:
        if self.client is not None:
            try:
                self.client.set_mode(LinkMode.HOLD, timeout_s=0.5)
            except Exception:  # the link may already be gone; stopping goes on
                pass
        if self.link is not None:
            self.link.stop()
            self.link = None
            self.client = None
        if self.emulator is not None:
            self.emulator.stop()
            self.emulator = None

    def __enter__(self) -> "Appliance":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()

    def run_until_interrupted(self, report_every_s: float = 5.0, duration_s: float | None = None, out=None) -> None:
        """Print a status line every few seconds until Ctrl-C (or ``duration_s``)."""
        out = out or sys.stdout
        end = time.monotonic() + duration_s if duration_s else float("inf")
        try:
            while time.monotonic() < end:
                time.sleep(max(0.0, min(report_every_s, end - time.monotonic())))
                st = self.client.status()
                s = st.stats
                print(
                    f"link: mode {st.mode.name.lower()}, FRI state {st.fri_state}, quality {st.quality}, "
                    f"cycles {st.cycles}, deadline misses {s['deadline_misses']}, "
                    f"answer latency p99 {s['answer_latency_us']['p99']:.0f} us",
                    file=out,
                    flush=True,
                )
        except KeyboardInterrupt:
            pass
