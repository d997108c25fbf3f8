"""appliance.toml: every setting has a built-in default, so no file is needed.

A file may set any subset. Unknown sections or keys, wrong types and values
out of range are refused with a message naming the key, so a typo never
silently falls back to a default.
"""
from __future__ import annotations

import dataclasses
import os
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

from drivers.fri.peer import PeerConfigError, resolve_host
from drivers.fri.safety import SafetyLimits


class ConfigError(ValueError):
    """appliance.toml (or a command-line override) is not valid."""


def default_data_dir() -> Path:
    base = os.environ.get("XDG_DATA_HOME") or os.path.join(os.path.expanduser("~"), ".local", "share")
    return Path(base) / "skill-appliance"


@dataclass
class RobotConfig:
    hardware: str = "emulator"  # "emulator" or "krc"
    listen_host: str = "127.0.0.1"  # where the FRI remote side binds
    listen_port: int = 49938
    cycle_ms: float = 1.0
    # The one controller the link answers: the KRC's address ('' = the first
    # sender of a plausible measurement, locked) and source port (0 = any).
    krc_host: str = ""
    krc_port: int = 0


@dataclass
class EmulatorConfig:
    scene: str = "planing"
    lockstep: bool = False
    # Lockstep at the robot's real speed (never faster than one cycle per cycle_ms): for the panel
    # on a shared machine. Ignored while the appliance holds the lockstep clock (improve, trial).
    paced: bool = False
    control_port: int = 0  # 0: any free loopback port
    black_box: bool = False  # `appliance emulator`: FRI, CAN and the balance only, no control channel


@dataclass
class ScaleConfig:
    """The lab balance for the chips (drivers/scale). port "": none, the operator types the weights."""

    port: str = ""  # e.g. "/dev/ttyUSB0" (any pyserial URL)
    baud: int = 9600
    protocol: str = "mt-sics"  # or "continuous"
    stable_timeout_s: float = 10.0  # a stable reading after the chips are in
    load_timeout_s: float = 60.0  # the operator tipping the chips in after the zero


@dataclass
class SensorConfig:
    protocol: str = "netcanoem"  # "netcanoem", "netft-can", "rdt" or "none"
    interface: str = "socketcand"
    channel: str = "can0"
    host: str = "127.0.0.1"
    port: int = 0  # 0 with the emulator: the emulator's socketcand port
    base_id: int = 0x20
    calibration: str = "SI-580-20"  # the Mini45's calibration: SI-145-5 or SI-580-20 (its rated range)
    # The sensor frame in the frame the robot reports (msr_cart_pos): x, y, z
    # metres and a rotation vector (rad); empty: not known. A real robot needs
    # it until the first calibration file records it; the emulator takes it
    # from its model.
    pose_in_robot_frame: list = field(default_factory=list)


@dataclass
class ToolConfig:
    """The plane's sole around the TCP, from the tool's drawing (metres, TCP frame: +y the toe).
    Board registration places the board's edges with it. Default: a No. 4 smoothing plane
    (240 x 60 mm sole), the TCP on the sole under the iron, 105 mm from the heel."""
    sole_ahead_m: float = 0.135
    sole_behind_m: float = 0.105
    sole_half_width_m: float = 0.030


@dataclass
class CalibrationConfig:
    """The guided tool-load calibration the panel (and `appliance calibrate` by default) runs
    (appliance/calibration_procedure.py CalibrationSettings): orientations on a cone of ``tilt_deg``
    around the start, ``samples`` F/T samples averaged at rest in each, after a lift of ``lift_m``."""
    poses: int = 6
    tilt_deg: float = 40.0
    samples: int = 300
    lift_m: float = 0.15


@dataclass
class PanelConfig:
    host: str = "127.0.0.1"
    port: int = 8080
    require_token: bool = False  # a token is always required off loopback


@dataclass
class ExecutorConfig:
    """Batches of simulated rollouts (appliance/executor): where they run."""
    backend: str = "auto"  # "auto", "in-process", "processes" or "ray"
    workers: int = 0  # 0: the free cores (processes), the cluster's CPUs (ray)
    ray_address: str = "local"  # "local" (a private Ray on this machine), "auto", "ray://head:10001"
    rollout_timeout_s: float = 300.0  # a rollout running longer is rerun on a fresh worker


@dataclass
class Config:
    robot: RobotConfig = field(default_factory=RobotConfig)
    emulator: EmulatorConfig = field(default_factory=EmulatorConfig)
    sensor: SensorConfig = field(default_factory=SensorConfig)
    limits: SafetyLimits = field(default_factory=SafetyLimits)  # [limits]: drivers/fri/safety.py
    panel: PanelConfig = field(default_factory=PanelConfig)
    scale: ScaleConfig = field(default_factory=ScaleConfig)
    tool: ToolConfig = field(default_factory=ToolConfig)
    executor: ExecutorConfig = field(default_factory=ExecutorConfig)
    calibration: CalibrationConfig = field(default_factory=CalibrationConfig)

    def validate(self) -> "Config":
        _one_of("robot.hardware", self.robot.hardware, ("emulator", "krc"))
        _one_of("sensor.protocol", self.sensor.protocol, ("netcanoem", "netft-can", "rdt", "none"))
        _one_of("sensor.calibration", self.sensor.calibration, ("SI-145-5", "SI-580-20"))
        _port("robot.listen_port", self.robot.listen_port, allow_zero=True)
        _port("robot.krc_port", self.robot.krc_port, allow_zero=True)
        if self.robot.krc_host:
            try:
                resolve_host(self.robot.krc_host)
            except PeerConfigError as exc:
                raise ConfigError(f"robot.krc_host: {exc}") from None
        _port("emulator.control_port", self.emulator.control_port, allow_zero=True)
        _port("sensor.port", self.sensor.port, allow_zero=True)
        _port("panel.port", self.panel.port, allow_zero=True)
        if not 1.0 <= self.robot.cycle_ms <= 100.0:
            raise ConfigError(f"robot.cycle_ms must be 1..100 ms (FRI's range), got {self.robot.cycle_ms}")
        try:
            self.limits.check_cycle(self.robot.cycle_ms / 1000.0)
        except ValueError as exc:
            raise ConfigError(f"[limits] {exc} (robot.cycle_ms = {self.robot.cycle_ms:g})") from None
        pose = self.sensor.pose_in_robot_frame
        if pose and (len(pose) != 6 or not all(isinstance(v, (int, float)) for v in pose)):
            raise ConfigError("sensor.pose_in_robot_frame must be 6 numbers: x, y, z (m), rotation vector (rad)")
        _one_of("executor.backend", self.executor.backend, ("auto", "in-process", "processes", "ray"))
        if self.executor.workers < 0 or not self.executor.rollout_timeout_s > 0:
            raise ConfigError("executor.workers must be >= 0 (0: automatic) and executor.rollout_timeout_s > 0")
        if not 0 <= self.sensor.base_id <= 0x7F:
            raise ConfigError(f"sensor.base_id must be 0..0x7F, got {self.sensor.base_id:#x}")
        self._validate_scale()
        self._validate_calibration()
        tool = self.tool
        if not all(0.0 < v <= 0.5 for v in (tool.sole_ahead_m, tool.sole_behind_m, tool.sole_half_width_m)):
            raise ConfigError("tool.sole_ahead_m, sole_behind_m and sole_half_width_m must be 0..0.5 m")
        return self

    def calibration_settings(self):
        """The calibration procedure's settings from [calibration] (speeds and limits its defaults)."""
        from appliance.calibration_procedure import CalibrationSettings

        c = self.calibration
        return CalibrationSettings(poses=c.poses, tilt_deg=c.tilt_deg, samples=c.samples, lift_m=c.lift_m)

    def _validate_calibration(self) -> None:
        problems = self.calibration_settings().problems()
        if problems:
            raise ConfigError("[calibration] " + "; ".join(problems))

    def _validate_scale(self) -> None:
        from drivers.scale import ScaleSettings

        scale = self.scale
        _one_of("scale.protocol", scale.protocol, ("mt-sics", "continuous"))
        for key in ("stable_timeout_s", "load_timeout_s"):
            value = getattr(scale, key)
            if not (0 < value <= 3600):
                raise ConfigError(f"scale.{key} must be 0..3600 s, got {value}")
        if scale.port:
            problems = ScaleSettings(port=scale.port, baud=scale.baud, protocol=scale.protocol).problems()
            if problems:
                raise ConfigError("scale: " + "; ".join(problems))


def _one_of(key: str, value, allowed) -> None:
    if value not in allowed:
        raise ConfigError(f"{key} must be one of {', '.join(map(repr, allowed))}, got {value!r}")


def _port(key: str, value: int, allow_zero: bool = False) -> None:
    if not (0 if allow_zero else 1) <= value <= 65535:
        raise ConfigError(f"{key} must be a port number, got {value}")


def _merge(section_obj, section_name: str, values: dict) -> None:
    fields = {f.name: f for f in dataclasses.fields(section_obj)}
    for key, value in values.items():
        if key not in fields:
            raise ConfigError(f"unknown setting [{section_name}] {key} (known: {', '.join(fields)})")
        current = getattr(section_obj, key)
        if isinstance(current, bool) != isinstance(value, bool) or (
            isinstance(current, (int, float)) and not isinstance(value, (int, float))
        ):
            raise ConfigError(f"[{section_name}] {key} must be {type(current).__name__}, got {value!r}")
        if isinstance(current, str) and not isinstance(value, str):
            raise ConfigError(f"[{section_name}] {key} must be a string, got {value!r}")
        if isinstance(current, int) and not isinstance(current, bool) and isinstance(value, float):
            raise ConfigError(f"[{section_name}] {key} must be a whole number, got {value!r}")
        setattr(section_obj, key, value)


def _limits(values: dict) -> SafetyLimits:
    known = {f.name for f in dataclasses.fields(SafetyLimits)}
    for key in values:
        if key not in known:
            raise ConfigError(f"unknown setting [limits] {key} (known: {', '.join(sorted(known))})")
    values = {k: tuple(v) if isinstance(v, list) else v for k, v in values.items()}
    try:
        return SafetyLimits(**values)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"[limits] {exc}") from None


def load_config(path: str | os.PathLike | None = None) -> Config:
    """The configuration: built-in defaults overlaid with ``path`` (or ./appliance.toml)."""
    config = Config()
    if path is None:
        candidate = Path("appliance.toml")
        if not candidate.exists():
            return config.validate()
        path = candidate
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ConfigError(f"config file {path} does not exist") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path} is not valid TOML: {exc}") from None
    sections = {f.name for f in dataclasses.fields(config)}
    for name, values in data.items():
        if name not in sections:
            raise ConfigError(f"{path}: unknown section [{name}] (known: {', '.join(sorted(sections))})")
        if not isinstance(values, dict):
            raise ConfigError(f"{path}: [{name}] must be a table")
        try:
            if name == "limits":
                config.limits = _limits(values)
            else:
                _merge(getattr(config, name), name, values)
        except ConfigError as exc:
            raise ConfigError(f"{path}: {exc}") from None
    try:
        return config.validate()
    except ConfigError as exc:
        raise ConfigError(f"{path}: {exc}") from None


def resolve_data_dir(arg: str | None) -> Path:
    """The data directory from --data-dir or the default, created if missing."""
    path = Path(arg) if arg else default_data_dir()
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ConfigError(f"cannot create data directory {path}: {exc.strerror}") from None
    return path
