"""Orchestration: the processes and services of one running appliance.

``Appliance(config, data_dir).start()`` brings up, in order: the emulator
process (``appliance.emulation``, when ``robot.hardware = "emulator"``), the real-time link process
(FRI remote side, with the F/T sensor polled in its cycle), the session store
and the recorder. ``stop()`` takes them down in reverse order, leaving the
robot holding. Everything binds loopback unless configured otherwise.

What a running appliance does is in one module each, joined in :class:`Appliance`:
robot modes, e-stop and checked motions (``robot_control``), F/T mounting, calibration and
compensation (``ft_compensation``), recording (``recording``), the episode list and export
(``episode_library``), what the panel shows (``panel_state``) and the panel's longer jobs
(``panel_jobs``). This module starts and stops the processes, opens the data directory
and holds the host tare.
"""
from __future__ import annotations

import dataclasses
import socket
import sys
import time
from pathlib import Path

import numpy as np

from appliance import emulation
from appliance.api import EstopInfo
from appliance.config import Config
from appliance.emulation import Emulation
from appliance.episode_library import EpisodeLibrary
from appliance.errors import UserError
from appliance.events import EventLog, LinkWatcher
from appliance.ft_compensation import FtCompensation
from appliance.panel_jobs import PanelJobs
from appliance.panel_state import PanelState
from appliance.recording import Recording
from appliance.robot_control import RobotControl
from appliance.store import SessionStore
from calibration.tare import retare_tool_load
from drivers.ati.connect import FtConnection
from drivers.fri.client import LinkClient, LinkCommandError
from drivers.fri.link import LinkConfig, LinkError
from drivers.fri.process import LinkProcess
from drivers.types import LinkMode
from recorder.recorder import Recorder, RecordingError
from recorder.recovery import recover_all


def free_udp_port(host: str = "127.0.0.1") -> int:
    """A UDP port free on ``host`` right now (the emulator needs the link's
    port before the link binds it)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind((host, 0))
        return sock.getsockname()[1]


class Appliance(RobotControl, FtCompensation, Recording, EpisodeLibrary, PanelState, PanelJobs):
    """One running appliance. Use as a context manager or start()/stop()."""

    def __init__(self, config: Config, data_dir: Path, *, lockstep: bool | None = None, rt_priority: int | None = 80,
                 hold_clock: bool = False):
        """``hold_clock`` (with the lockstep emulator): the emulator's time passes only while the
        appliance waits for it (drivers/fri/process.py), so an unattended run computes the same
        numbers however the host schedules it; the panel's interactive use leaves it free."""
        self.config = config
        self.data_dir = Path(data_dir)
        self.lockstep = config.emulator.lockstep if lockstep is None else lockstep
        self.hold_clock = bool(hold_clock and self.lockstep and emulation.configured(config))
        self.rt_priority = rt_priority
        paced = config.emulator.paced and not self.hold_clock
        self.emulation: Emulation | None = Emulation(config, self.lockstep, paced) if emulation.configured(config) else None
        self.link: LinkProcess | None = None
        self.client: LinkClient | None = None
        self.store: SessionStore | None = None
        self.recorder: Recorder | None = None
        self.recovered: list = []  # Recovery/QuarantineReports of unfinished recordings found at start
        self.calibration = None  # calibration.store.CalibrationRecord in use
        self.ft_bias = np.zeros(6)  # host tare, sensor frame [fx fy fz tx ty tz] N / Nm
        self.message = ""  # the last refusal or fault, for the operator
        self.board_frame = None  # appliance.api.BoardFrame: the board registered on a real robot (3D view)
        self.event_log = EventLog()
        self.watcher: LinkWatcher | None = None
        self._estop: EstopInfo | None = None
        self._recording_flags: dict | None = None  # {"episode_id", "flags"} of a demonstration being recorded
        self.taught_corners: list = []  # board corners taught in teach mode (base, m), for register_board
        self._chip_scale = None  # the lab balance, opened by chip_scale()

    @property
    def uses_emulator(self) -> bool:
        return self.emulation is not None

    def start(self, timeout_s: float = 120.0) -> "Appliance":
        """Start everything; ``timeout_s`` bounds each process's start (a cold interpreter importing
        MuJoCo and SciPy takes tens of seconds on a loaded host)."""
        robot = self.config.robot
        listen_port = robot.listen_port
        self._open_data_dir()  # first: a damaged store or crashed recording is said before any process starts
        try:
            limits = self.config.limits
            if self.emulation is not None:
                if listen_port == 0:
                    listen_port = free_udp_port(robot.listen_host)
                self.emulation.start((robot.listen_host, listen_port), timeout_s)
                if self.lockstep:
                    # In lockstep the emulated robot stands still while no datagram
                    # flows, so a busy host's pause is not a lost link.
                    limits = dataclasses.replace(limits, link_loss_timeout_s=max(limits.link_loss_timeout_s, 1.0))
            self.link = LinkProcess(
                LinkConfig(
                    listen_host=robot.listen_host,
                    listen_port=listen_port,
                    limits=limits,
                    ft=self._ft_connection(),
                    lockstep=self.lockstep and self.emulation is not None,
                    hold_clock=self.hold_clock,
                    cycle_s=robot.cycle_ms / 1000.0,
                    # the one controller: the emulator's own socket, else the configured KRC
                    krc_host=self.emulation.fri_address[0] if self.emulation else robot.krc_host,
                    krc_port=self.emulation.fri_address[1] if self.emulation else robot.krc_port,
                ),
                rt_priority=self.rt_priority,
            ).start(timeout_s)
            self.client = self.link.client()
            if self.hold_clock:  # control requests are served after the FRI answer the appliance last saw
                self.emulation.observed_seq = self.client.answered_krc_seq
            self._wrist = self._wrist_frames()
            self.recorder = Recorder(self.data_dir, self.store, compensator=self._compensator(),
                                     cycle_s=robot.cycle_ms / 1000.0)
            self.load_calibration()
            self._start_watcher(limits)
        except (LinkError, OSError) as exc:
            self.stop()
            raise UserError(f"cannot start the link on {robot.listen_host}:{listen_port}: {exc}") from None
        except BaseException:
            self.stop()
            raise
        return self

    def _open_data_dir(self) -> None:
        """Open the store (backed up at every start) and recover or quarantine
        what a crash left in recordings/; each report is one line on stderr."""
        try:
            self.data_dir.mkdir(parents=True, exist_ok=True)
            self.store = SessionStore(self.data_dir)
            self.store.backup()
            self.recovered = recover_all(self.data_dir, self.store)
        except OSError as exc:
            self.stop()
            raise UserError(f"cannot use the data directory {self.data_dir}: {exc}") from None
        except UserError:
            self.stop()
            raise
        for report in self.recovered:
            print(f"appliance: {report}", file=sys.stderr)

    def _start_watcher(self, limits) -> None:
        self.watcher = LinkWatcher(
            self.event_log, self.client.status, self._latest_safety_flags, limits.link_loss_timeout_s,
            limits.stop_force_n, on_mode_left=self._mode_left, on_link_estop=self._link_estop,
        ).start()
        for report in self.recovered:
            self.event_log.add("recovery", str(report), "warning")
        where = "the emulator" if self.uses_emulator else "the KRC"
        self.event_log.add("appliance", f"the appliance started on {where}")

    def _latest_safety_flags(self) -> int:
        recent = self.client.latest_samples(50)
        return int(np.bitwise_or.reduce(recent["safety_flags"])) if len(recent) else 0

    def _require_running(self) -> None:
        if self.client is None or self.store is None or self.recorder is None:
            raise UserError("the appliance is stopped: start it again (appliance serve)")

    def _ft_connection(self) -> FtConnection | None:
        sensor = self.config.sensor
        if sensor.protocol == "none":
            return None
        if self.emulation is not None:
            return self.emulation.ft_connection(sensor)
        return FtConnection(
            protocol=sensor.protocol, interface=sensor.interface, channel=sensor.channel,
            host=sensor.host, port=sensor.port or None, base_id=sensor.base_id, calibration=sensor.calibration,
        )

    def wait_connected(self, timeout_s: float = 10.0) -> None:
        """Wait until measurements arrive and the KRC is in CMD."""
        try:
            self.client.wait_commanding(timeout_s)
        except LinkCommandError as exc:
            raise UserError(f"the robot did not come up: {exc}") from None

    # --- F/T ---------------------------------------------------------------
    def ft_samples(self, count: int) -> np.ndarray:
        """The newest cycle samples that carry an F/T reading (up to ``count``)."""
        recent = self.client.latest_samples(count * 4)
        return recent[recent["ft_valid"] == 1][-count:]

    def tare(self, window_samples: int = 500) -> np.ndarray:
        """Host tare over the newest samples (tool unloaded, at rest): the
        bias later recordings subtract; returns it (N, Nm)."""
        if not self.client.status().ft_connected:
            raise UserError(f"no F/T sensor to tare: {self.client.status().ft_error or 'none configured'}")
        if self.client.clock_held:  # lockstep: let the window's cycles pass (one sample each)
            self.client.run_cycles(window_samples + 1, what="the tare's samples")
        deadline = time.monotonic() + 5.0
        samples = self.ft_samples(window_samples)
        while len(samples) < window_samples and time.monotonic() < deadline:
            time.sleep(0.05)
            samples = self.ft_samples(window_samples)
        if len(samples) < window_samples // 2:
            raise UserError(f"tare needs {window_samples} F/T samples, only {len(samples)} arrived in 5 s")
        mean = samples["ft_wrench"].mean(axis=0)
        if self.calibration is None:
            # Without a tool-load fit the tool's weight is part of the bias:
            # right only near this orientation.
            self.ft_bias = mean
        else:
            R_base_msr = samples["msr_cart_pos"][-1].reshape(3, 4)[:, :3]
            R_base_sensor = R_base_msr @ self.calibration.frames.T_flange_sensor[:3, :3]
            load = retare_tool_load(self.calibration.tool_load, mean, R_base_sensor)
            self.ft_bias = np.concatenate([load.force_bias_n, load.torque_bias_nm])
        self.recorder.compensator = self._compensator()
        return self.ft_bias.copy()

    def stop(self) -> None:
        if getattr(self, "_trials", None) is not None:
            self._trials.stop()
        if self.watcher is not None:
            self.watcher.stop()
            self.watcher = None
        if self._chip_scale is not None:
            self._chip_scale.close()
            self._chip_scale = None
        if self.recorder is not None and self.recorder.recording:
            try:
                self.recorder.stop({"stopped_by": "appliance shutdown"})
            except RecordingError as exc:
                print(f"appliance: {exc}", file=sys.stderr)
        self.recorder = None
        if self.store is not None:
            self.store.close()
            self.store = None
        if self.client is not None:
            try:
                self.client.set_mode(LinkMode.HOLD, timeout_s=0.5)
            except Exception:  # the link may already be gone; stopping goes on
                pass
        if self.link is not None:
            self.link.stop()
            self.link = None
            self.client = None
        if self.emulation is not None:
            self.emulation.stop()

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
