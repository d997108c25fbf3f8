"""The settings of one FRI link (drivers/fri/link.py), checked when made."""
from __future__ import annotations

from dataclasses import dataclass, field

from drivers.ati.connect import FtConnection
from drivers.fri.handshake import KrlHandshake
from drivers.fri.motion import DEFAULT_DAMPING, DEFAULT_HOLD_STIFFNESS
from drivers.fri.safety import FRI_MIN_CYCLE_S, SafetyLimits
from drivers.types import LinkMode


class LinkError(RuntimeError):
    """The link cannot start (e.g. the port is taken)."""


@dataclass(frozen=True)
class LinkConfig:
    listen_host: str = "127.0.0.1"
    listen_port: int = 49938  # 0: any free port
    initial_mode: LinkMode = LinkMode.MONITOR
    limits: SafetyLimits = field(default_factory=SafetyLimits)
    handshake: KrlHandshake = field(default_factory=KrlHandshake)
    hold_stiffness: tuple = DEFAULT_HOLD_STIFFNESS  # N/m x3, Nm/rad x3
    hold_damping: tuple = DEFAULT_DAMPING
    teach_damping: tuple = DEFAULT_DAMPING
    deadline_s: float = 0.0  # answer deadline after arrival; 0: the KRC's desiredCmdSampleTime
    lockstep: bool = False  # the KRC is a lockstep emulator: cycles, not seconds (module docstring)
    hold_clock: bool = False  # lockstep: answer only the cycles the client grants (process.py)
    recv_timeout_s: float = 0.005  # how often an idle link checks for link loss and controls
    kernel_timestamps: bool = True  # latency from the kernel's arrival stamp (SO_TIMESTAMPNS)
    rcvbuf_bytes: int = 0  # 0: the system default
    ft: FtConnection | None = None  # the F/T sensor the link process opens and polls
    krc_host: str = ""  # the KRC's address; '': the first sender of a plausible measurement, locked
    krc_port: int = 0  # the KRC's source port when the lab fixes it; 0: any port of krc_host
    cycle_s: float = 0.001  # the FRI cycle configured on the KRC (bounds the setpoint's speed per cycle)

    def __post_init__(self) -> None:
        if not 0 <= self.listen_port <= 65535:
            raise ValueError(f"listen_port must be 0..65535, got {self.listen_port}")
        if not 0 <= self.krc_port <= 65535:
            raise ValueError(f"krc_port must be 0..65535, got {self.krc_port}")
        if not FRI_MIN_CYCLE_S <= self.cycle_s <= 0.1:
            raise ValueError(f"cycle_s must be 0.001..0.1 s (FRI's range), got {self.cycle_s}")
        if self.initial_mode not in (LinkMode.MONITOR, LinkMode.HOLD, LinkMode.TEACH):
            raise ValueError(f"initial_mode must be MONITOR, HOLD or TEACH, got {LinkMode(self.initial_mode).name}")
        if self.deadline_s < 0 or self.recv_timeout_s <= 0:
            raise ValueError("deadline_s must be >= 0 and recv_timeout_s > 0")
