"""Orchestration: the processes and services of one running appliance.

``Appliance(config, data_dir).start()`` brings up, in order: the emulator
process (``appliance.emulation``, when ``robot.hardware = "emulator"``), the real-time link process
(FRI remote side, with the F/T sensor polled in its cycle), the session store
and the recorder. ``stop()`` takes them down in reverse order, leaving the
robot holding. Everything binds loopback unless configured otherwise.
"""
from __future__ import annotations

import dataclasses
import functools
import os
import socket
import sys
import time
from pathlib import Path

import numpy as np

from appliance import emulation, motion
from appliance.api import BoardPreset, EpisodeInfo, EstopInfo, Event, LinkStatus, LiveState, MotionPreview, Progress
from appliance.calibration_procedure import robot_wrist_frames
from appliance.config import Config
from appliance.emulation import Emulation
from appliance.errors import UserError
from appliance.events import EventLog, LinkWatcher, abort_message, utc_now
from appliance.motion import MotionAborted, MotionError
from appliance.store import FLAG_TAG, SessionStore, StoreError
from calibration.errors import CalibrationError
from calibration.frames import WristFrames
from calibration.store import latest_calibration
from calibration.tare import retare_tool_load
from drivers.ati.connect import FtConnection
from drivers.fri.codec import FriQuality, FriState
from drivers.fri.client import LinkClient, LinkCommandError
from drivers.fri.link import LinkConfig, LinkError
from drivers.fri.process import LinkProcess
from drivers.fri.trajectory import path_length_m, peak_force_n
from drivers.types import LinkMode
from calibration.gravity_compensation import GravityCompensator
from calibration.tool_load import bias_only_load
from recorder.reader import EpisodeReadError, load_episode
from recorder.recorder import Recorder, RecordingError
from recorder.recovery import recover_all


def _episode_summary(path: str) -> tuple[float, float]:
    """Duration (s, on the robot's clock: in lockstep the host's runs otherwise) and peak
    compensated contact force (N) of a recorded episode (read once per file version: listing
    episodes must not reread every file)."""
    try:
        stat = os.stat(path)
    except OSError:
        return 0.0, 0.0
    return _episode_summary_of(path, stat.st_size, stat.st_mtime_ns)


@functools.lru_cache(maxsize=4096)
def _episode_summary_of(path: str, _size: int, _mtime_ns: int) -> tuple[float, float]:
    try:
        ep = load_episode(path)
    except (EpisodeReadError, OSError):
        return 0.0, 0.0
    if len(ep.t_s) == 0:
        return 0.0, 0.0
    wrench = ep.wrench_ft_base[ep.ft_valid.astype(bool)] if ep.ft_valid.any() else ep.wrench_krc
    peak = float(np.linalg.norm(wrench[:, :3], axis=1).max()) if len(wrench) else 0.0
    return float(ep.krc_t_s[-1] - ep.krc_t_s[0]), peak


def free_udp_port(host: str = "127.0.0.1") -> int:
    """A UDP port free on ``host`` right now (the emulator needs the link's
    port before the link binds it)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind((host, 0))
        return sock.getsockname()[1]


class Appliance:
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
        self.emulation: Emulation | None = Emulation(config, self.lockstep) if emulation.configured(config) else None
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

    def _emulation(self, what: str) -> Emulation:
        if self.emulation is None:
            raise UserError(f"{what} is emulator-only: this appliance runs a real robot")
        return self.emulation

    def emulator_control(self):
        """The emulator's control channel client (pushes, truth, faults)."""
        return self._emulation("the emulator's control channel").control()

    # --- robot -------------------------------------------------------------
    def set_mode(self, mode: str, who: str = "") -> None:
        names = {"monitor": LinkMode.MONITOR, "hold": LinkMode.HOLD, "teach": LinkMode.TEACH}
        if mode not in names:
            raise UserError(f"unknown mode {mode!r}: use monitor, hold or teach")
        self._require_running()
        before = self.client.status().mode
        if before == LinkMode.STOPPED:
            raise UserError(f"the e-stop is latched ({self._estop_words()}): reset it first")
        self.watcher.expect(names[mode])
        try:
            self.client.set_mode(names[mode])
        except LinkCommandError as exc:
            raise UserError(str(exc)) from None
        if before != names[mode]:
            self.event_log.add("mode", f"mode {mode}", who=who)

    def estop(self, who: str = "", why: str = "") -> None:
        self._require_running()
        already = self.client.status().mode == LinkMode.STOPPED
        self.watcher.expect(LinkMode.STOPPED)
        self.client.estop()
        if not already:
            self._estop = EstopInfo(who or "unknown", why or "the STOP button", utc_now())
            self.event_log.add("estop", f"E-STOP: {self._estop.why}; the arm holds where it is", "error", who=who)

    def reset(self, who: str = "") -> None:
        self._require_running()
        stopped = self.client.status().mode == LinkMode.STOPPED
        self.watcher.expect(LinkMode.HOLD)
        try:
            self.client.reset()
        except LinkCommandError as exc:
            raise UserError(str(exc)) from None
        if stopped:
            self.event_log.add("estop", "e-stop reset: the arm holds", who=who)
        self._estop = None

    def estop_info(self) -> EstopInfo | None:
        """Who latched the e-stop, why and when; None while it is not latched."""
        if self.client is None or self.client.status().mode != LinkMode.STOPPED:
            return None
        return self._estop or EstopInfo("unknown", "the e-stop is latched", "")

    def _estop_words(self) -> str:
        info = self.estop_info()
        return "latched" if info is None else f"{info.why}, by {info.who}"

    def _link_estop(self, why: str) -> None:
        self._estop = EstopInfo("the link's safety guard", why, utc_now())

    def _mode_left(self, old: LinkMode, new: LinkMode, cause: str) -> None:
        """The link changed the mode by itself: flag a demonstration whose arm left teach mode."""
        watch = self._recording_flags
        if watch is None or old != LinkMode.TEACH:
            return
        flag = f"the arm left teach mode while recording ({cause})"
        if flag not in watch["flags"]:
            watch["flags"].append(flag)
            self.event_log.add("recording", f"episode {watch['episode_id']}: {flag}; the recording goes on but is "
                                            "flagged (left out of imitation and exports): stop it and record again",
                               "warning")

    # --- events ---------------------------------------------------------------
    def events(self, since: int = 0) -> list[Event]:
        return self.event_log.since(since)

    def log_event(self, kind: str, message: str, level: str = "info", who: str = "") -> Event:
        return self.event_log.add(kind, message, level, who)

    @property
    def wrist_frames(self) -> WristFrames:
        """The sensor's mounting in the frame the robot reports (flange -> sensor -> tool)."""
        return self._wrist

    def _wrist_frames(self) -> WristFrames:
        if self.emulation is not None:
            return self.emulation.wrist_frames()
        try:
            return robot_wrist_frames(self.config, self.data_dir)
        except UserError as exc:
            print(f"appliance: warning: {exc}; base-frame wrenches assume the sensor axes are the robot's", file=sys.stderr)
            return WristFrames(T_flange_sensor=np.eye(4), T_sensor_tool=np.eye(4))

    def load_calibration(self) -> None:
        """Use the newest calibration file under data_dir/calibration (if any)."""
        try:
            self.calibration = latest_calibration(self.data_dir / "calibration")
        except CalibrationError:
            self.calibration = None
            return
        load = self.calibration.tool_load
        self.ft_bias = np.concatenate([load.force_bias_n, load.torque_bias_nm])
        if self.recorder is not None:
            self.recorder.compensator = self._compensator()

    def _compensator(self) -> GravityCompensator:
        if self.calibration is None:
            # No tool load yet: remove the tare only, but turn the wrench into
            # base axes with the sensor's true mounting.
            return GravityCompensator(bias_only_load(self.ft_bias), self._wrist)
        load = dataclasses.replace(self.calibration.tool_load, force_bias_n=self.ft_bias[:3].copy(),
                                   torque_bias_nm=self.ft_bias[3:].copy())
        return GravityCompensator(load, self.calibration.frames)

    def execute(self, points: np.ndarray, timeout_s: float | None = None):
        """Check and stream a trajectory, then wait until it ends (appliance/motion.py); returns
        the final link status. Raises a MotionError naming the violated limit, or why the
        motion stopped early (in the operator's words); the message is kept for the panel."""
        self._require_running()
        try:
            return motion.execute(self.client, points, timeout_s=timeout_s)
        except MotionAborted as exc:
            if exc.state is None or not exc.state.name.startswith("ABORTED"):
                self.message = str(exc)
                raise
            self.message = abort_message(exc.state)
            raise MotionAborted(self.message, exc.state, exc.error) from None
        except MotionError as exc:
            self.message = str(exc)
            raise

    def preview(self, points: np.ndarray, description: str):
        """What a motion will do, for the operator's confirmation."""
        return MotionPreview(
            description=description,
            duration_s=float(points["t_s"][-1]) if len(points) else 0.0,
            path_length_m=path_length_m(points),
            peak_force_n=peak_force_n(points),
        )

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

    def calibrate(self, progress: Progress | None = None) -> dict:
        """The guided tool-load calibration (appliance/calibration_procedure.py) with default settings."""
        from appliance.calibration_procedure import run_calibration

        self._require_running()
        report = (lambda event: progress(event.fraction, event.message)) if progress else None
        try:
            summary = run_calibration(self, self._wrist, self.data_dir, progress=report).summary()
        except UserError as exc:
            self.event_log.add("calibration", f"calibration failed: {exc}", "error")
            raise
        self.event_log.add("calibration", f"calibration saved: tool {summary['mass_kg']:.3g} kg "
                                          f"({Path(summary['file']).name})")
        return summary

    # --- recording ------------------------------------------------------------
    def start_recording(
        self, name: str = "", task: str = "", board: str = "", kind: str = "demonstration", metadata: dict | None = None
    ) -> int:
        """Start an episode (a kinesthetic demonstration or a rollout); returns its id."""
        self._require_running()
        if self.recorder.recording:
            raise UserError("a recording is already running: stop it first")
        meta = dict(metadata or {})
        meta.setdefault("ft_bias", self.ft_bias.tolist())
        if self.calibration is not None:
            meta.setdefault("calibration_file", str(self.calibration.path))
        try:
            handle = self.recorder.start_episode(kind, task, board, meta, source=self.client.samples())
        except RecordingError as exc:
            raise UserError(str(exc)) from None
        if name:
            self.store.label_episode(handle.id, name)
        if kind == "demonstration":
            self._recording_flags = {"episode_id": handle.id, "flags": []}
            mode = self.client.status().mode
            if mode != LinkMode.TEACH:
                flag = f"recorded while the arm was in {mode.name.lower()} mode, not teach"
                self._recording_flags["flags"].append(flag)
                self.event_log.add("recording", f"episode {handle.id}: {flag}: it is flagged (left out of "
                                                "imitation and exports); switch to Teach to demonstrate", "warning")
            else:
                self.event_log.add("recording", f"recording episode {handle.id}")
        return handle.id

    def add_event(self, kind: str, data: dict | None = None) -> None:
        if self.recorder.recording:
            self.recorder.add_event(kind, data)

    def stop_recording(self) -> EpisodeInfo:
        self._require_running()
        if not self.recorder.recording:
            raise UserError("no recording is running")
        episode_id = self.recorder.episode.id
        watch, self._recording_flags = self._recording_flags, None
        try:
            self.recorder.stop()
        except RecordingError as exc:
            raise UserError(str(exc)) from None
        if watch is not None and watch["flags"]:
            self.flag_episode(episode_id, *watch["flags"])
        info = self.episode_info(episode_id)
        if info.kind == "demonstration":
            flagged = f", FLAGGED: {'; '.join(info.flags)}" if info.flags else ""
            self.event_log.add("recording", f"saved episode {episode_id} ({info.duration_s:.1f} s){flagged}",
                               "warning" if info.flags else "info")
        return info

    def flag_episode(self, episode_id: int, *flags: str) -> None:
        """Mark an episode as not an ordinary recording (kept, listed, left out of imitation and default exports)."""
        row = self._row(episode_id)
        tags = list(row.tags) + [FLAG_TAG + f for f in flags if f and FLAG_TAG + f not in row.tags]
        self.store.label_episode(episode_id, row.name, tags=tags)

    def _row(self, episode_id: int):
        self._require_running()
        try:
            return self.store.get_episode(episode_id)
        except StoreError:
            raise UserError(f"there is no episode {episode_id}") from None

    def episode_info(self, episode_id: int) -> EpisodeInfo:
        row = self._row(episode_id)
        duration, peak = _episode_summary(row.path)
        return EpisodeInfo(
            episode_id=row.id, kind=row.kind, name=row.name, task=row.task, board=row.board,
            started_at=row.started_at, duration_s=duration, peak_force_n=peak, path=row.path, flags=row.flags,
        )

    def episodes(self, kind: str | None = None) -> list[EpisodeInfo]:
        """The finished episodes (one being recorded is listed once it is saved)."""
        self._require_running()
        return [self.episode_info(row.id) for row in self.store.list_episodes(kind=kind) if row.status != "recording"]

    def episode_arrays(self, episode_id: int):
        """The episode as aligned arrays (recorder.reader.Episode)."""
        row = self._row(episode_id)
        try:
            return load_episode(row.path)
        except EpisodeReadError as exc:
            raise UserError(f"episode {episode_id} cannot be read: {exc}") from None

    def delete_episode(self, episode_id: int, who: str = "") -> None:
        row = self._row(episode_id)
        self.store.delete_episode(episode_id)
        self.event_log.add("store", f"deleted episode {episode_id} ({row.name or row.kind}); its file is kept",
                           who=who)

    # --- state for the panel ----------------------------------------------------
    def link_status(self) -> LinkStatus:
        if self.client is None:
            return LinkStatus(fri_state="OFF", quality="-", mode="off", connected=False, cycles=0, deadline_misses=0,
                              latency_p99_us=float("nan"), ft_status="-", ft_samples_missing=0,
                              message="the appliance is stopped")
        st = self.client.status()
        stats = st.stats
        return LinkStatus(
            fri_state=FriState(st.fri_state).name if st.fri_state in FriState._value2member_map_ else str(st.fri_state),
            quality=FriQuality(st.quality).name if st.quality in FriQuality._value2member_map_ else str(st.quality),
            mode=st.mode.name.lower(),
            connected=st.cycles > 0 and not st.link_lost,
            cycles=st.cycles,
            deadline_misses=stats["deadline_misses"],
            latency_p99_us=stats["answer_latency_us"]["p99"],
            ft_status="ok" if st.ft_connected else (st.ft_error or "no sensor"),
            ft_samples_missing=stats["ft_missing"],
            message=self.message or st.error or st.hold_reason,
            ft_valid_pct=self._ft_valid_pct() if st.ft_connected else float("nan"),
            foreign_datagrams=stats["foreign_datagrams"],
            implausible_measurements=stats["implausible"],
            controller=st.controller,
        )

    def _ft_valid_pct(self) -> float:
        recent = self.client.latest_samples(int(1000.0 / self.config.robot.cycle_ms))
        return 100.0 * float(recent["ft_valid"].mean()) if len(recent) else float("nan")

    def live_state(self) -> LiveState | None:
        if self.client is None or self.recorder is None:
            return None
        recent = self.client.latest_samples(20)
        if len(recent) == 0:
            return None
        last = recent[-1]
        frames = recent["msr_cart_pos"].reshape(-1, 3, 4)
        tcp = np.eye(4)
        tcp[:3, :] = frames[-1]
        speed = 0.0
        if len(recent) > 1:
            dt = recent["t_host_s"][-1] - recent["t_host_s"][0]
            if dt > 0:
                speed = float(np.linalg.norm(frames[-1, :, 3] - frames[0, :, 3]) / dt)
        wrench_base = np.zeros(6)
        valid = recent[recent["ft_valid"] == 1]
        if len(valid):
            _, comp_base = self.recorder.compensator.contact_wrench_batch(valid["ft_wrench"][-1:], frames[-1:, :, :3])
            wrench_base = comp_base[0]
        return LiveState(t_s=float(last["t_host_s"]), q_rad=last["msr_jnt_pos"].copy(), tcp_pose=tcp,
                         wrench_base=wrench_base, tcp_speed_m_s=speed, wrench_valid=bool(len(valid)))

    def recent_samples(self, seconds: float) -> np.ndarray:
        self._require_running()
        return self.client.latest_samples(int(seconds * 1000.0 / self.config.robot.cycle_ms))

    # --- emulator-only conveniences (appliance/emulation.py) ---------------------
    def push_hand(self, force_n) -> None:
        """The panel's draggable hand: push the plate's handle (emulator, teach mode)."""
        self._emulation("the draggable hand").push_hand(self, force_n)

    def run_scripted_demonstrator(
        self, board: str, progress: Progress | None = None, *, seed: int = 0, name: str = "", task: str = "planing"
    ) -> EpisodeInfo:
        """Emulator only: the virtual demonstrator guides the arm in teach mode
        through one planing stroke on ``board`` while it is recorded (as ``task``)."""
        return self._emulation("the scripted demonstrator").run_scripted_demonstrator(
            self, board, progress, seed=seed, name=name, task=task)

    # --- the board (real robot) ---------------------------------------------------
    @property
    def needs_board_registration(self) -> bool:
        """A real robot finds the board by touching it; the emulator knows where it is."""
        return self.emulation is None

    def register_board(self, board: str, progress: Progress | None = None, *, extent: str = "probe",
                       edge_search_m: float | None = None):
        """Find the clamped board under the parked plane by guarded contacts
        (appliance/trials/board_registration.py): its plane, and its extent by probing the
        edges (each within ``edge_search_m`` of where the board's nominal size puts it), from
        the two corners taught in teach mode (``teach_board_corner``), or the nominal size.
        Returns its BoardFrame and keeps it."""
        import dataclasses

        from appliance.trials.board_registration import (RegistrationRefused, RegistrationSettings, SoleFootprint,
                                                         register_board)
        from appliance.trials.boards import board_spec

        spec = board_spec(board)
        tool = self.config.tool
        settings = RegistrationSettings(sole=SoleFootprint(tool.sole_ahead_m, tool.sole_behind_m,
                                                           tool.sole_half_width_m))
        if edge_search_m is not None:
            if not 0.005 <= edge_search_m <= 0.2:
                raise RegistrationRefused(f"the edge search must be 5..200 mm, got {1000 * edge_search_m:g} mm")
            settings = dataclasses.replace(settings, edge_search_m=float(edge_search_m))
        corners = None
        if extent == "corners":
            if len(self.taught_corners) < 2:
                raise RegistrationRefused(f"teach two opposite corners of the board first (taught: "
                                          f"{len(self.taught_corners)}): in teach mode guide the plane's tcp mark "
                                          "over a corner and confirm it, then the opposite corner")
            corners = np.array(self.taught_corners[-2:])
        say = (lambda message: progress(0.5, message)) if progress else (lambda message: None)
        self.board_frame = register_board(self, spec.length_m, spec.width_m, settings, say=say, extent=extent,
                                          corners_m=corners)
        self.taught_corners = []
        return self.board_frame

    def end_failed_demonstration(self, episode_id: int, why: str) -> None:
        """Stop the recording of a demonstration that failed: kept, flagged with ``why``, said in the event log."""
        if self._recording_flags is not None:
            self._recording_flags["flags"].append(why)
        info = self.stop_recording()
        self.event_log.add("recording", f"scripted demonstration: {why}; episode {info.episode_id} is kept and "
                                        "flagged", "error")
        if self.client.status().mode != LinkMode.STOPPED:
            self.set_mode("hold")
    def teach_board_corner(self) -> np.ndarray:
        """Teach mode: keep where the operator holds the plane (its TCP) as a corner of the board;
        the last two taught are the ones ``register_board(extent="corners")`` uses."""
        from appliance.trials.board_registration import taught_corner

        corner = taught_corner(self)
        self.taught_corners = (self.taught_corners + [corner])[-2:]
        return corner

    def chip_scale(self):
        """The lab balance of [scale] (appliance/trials/weighing.py ChipScale), opened on first
        use and kept until ``stop``; None when no balance is configured."""
        if not self.config.scale.port:
            return None
        if self._chip_scale is None:
            from appliance.trials.weighing import ChipScale

            self._chip_scale = ChipScale.open(self.config.scale)
        return self._chip_scale

    # --- improvement sessions (the panel's Improve tab) ------------------------
    def start_improvement(self, demo_id: int, board: str):
        from appliance import improvement

        return improvement.start(self, demo_id, board)

    def resume_improvement(self, session_id: int):
        from appliance import improvement

        return improvement.resume(self, session_id)

    def improvement_sessions(self) -> list:
        from appliance import improvement

        return improvement.summaries(self)

    # --- transfer trials (the panel's Trials tab) ---------------------------------
    @property
    def trials(self):
        """The TrialService that runs ball-in-a-cup / basketball trials in the background."""
        from appliance.trials.trial_service import TrialService

        if getattr(self, "_trials", None) is None:
            self._trials = TrialService(self.data_dir)
        return self._trials

    # --- export -----------------------------------------------------------------
    def export(self, fmt: str, out_dir: str, episode_ids: list[int] | None, progress: Progress | None = None) -> str:
        """Export episodes (default: every unflagged one; flagged ones only when chosen) to ``out_dir``."""
        from recorder.export import ExportError, export_episodes, no_progress

        self._require_running()
        if episode_ids:
            rows = [self._row(i) for i in episode_ids]
        else:
            every = self.store.list_episodes()
            rows = [r for r in every if not r.flags]
            if not rows:
                left = len(every) - len(rows)
                raise UserError("no episodes to export" + (f" ({left} flagged ones are left out unless chosen)"
                                                           if left else ""))
        try:
            export_episodes([r.path for r in rows], out_dir, fmt, progress=progress or no_progress)
        except (ValueError, OSError, ExportError, EpisodeReadError) as exc:
            self.event_log.add("export", f"export failed: {exc}", "error")
            raise UserError(f"export failed: {exc}") from None
        self.event_log.add("export", f"exported {len(rows)} episode(s) as {fmt} to {out_dir}")
        return str(out_dir)

    # --- previews and boards ----------------------------------------------------
    def preview_action(self, action: str, **params) -> MotionPreview:
        """What a panel action will do before it is confirmed (appliance/previews.py)."""
        from appliance import previews

        self._require_running()
        return previews.preview_action(self, action, **params)

    def board_presets(self) -> list[BoardPreset]:
        from sim.planing import BOARD_PRESETS

        return [BoardPreset(b.name, f"{b.species.name}, {100 * b.length_m:.0f} x {100 * b.width_m:.0f} cm, "
                                    f"{b.moisture_pct:g} % moisture, blade {b.blade_projection_mm:g} mm")
                for b in BOARD_PRESETS.values()]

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
