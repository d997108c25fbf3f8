"""The settings of one emulator run (sim/emulator/emulator.py), checked when made."""
from __future__ import annotations

from dataclasses import dataclass, field

from sim.control import DEFAULT_CONTROL_PORT
from sim.faults import FaultConfig
from sim.krc import KrcConfig, KrcConfigError

DEFAULT_REMOTE = ("127.0.0.1", 49938)
SCENES = ("planing", "bare", "ball-in-a-cup", "basketball")  # the last two: sim/task_emulation.py


class EmulatorError(RuntimeError):
    """The emulator cannot start or run (bad setting, socket, physics)."""


@dataclass(frozen=True)
class EmulatorConfig:
    """Settings of one emulator run (times in seconds unless named _ms)."""

    remote: tuple[str, int] = DEFAULT_REMOTE
    local_port: int = 0  # the KRC's own UDP port on 127.0.0.1 (0: any free)
    cycle_ms: float = 1.0
    scene: str = "planing"
    task_environment: int = 1  # ball-in-a-cup / basketball scenes: the air of environment 1-5 (sim/tasks)
    lockstep: bool = False
    lockstep_timeout_s: float = 0.05  # only with fault injection on: a lost datagram must not stall the cycle
    # poll for the answer this long before sleeping in select(); 0: a shared host needs the core more
    # than the answer needs the microseconds a wake-up costs (bench/bench_emulator.py, CPU factor)
    lockstep_spin_s: float = 0.0
    # Lockstep at the robot's own speed: measurement k+1 goes out no earlier than one cycle after
    # measurement k (never dropped, never bunched to catch up more than a cycle). For interactive
    # use (the panel on a shared machine): the arm moves at its real speed and the emulator and
    # link cost a fraction of a core instead of running flat out on two.
    lockstep_paced: bool = False
    control_port: int | None = DEFAULT_CONTROL_PORT  # None: no control channel; 0: any free
    ft_port: int | None = 0  # emulated ATI NETCANOEM behind socketcand on 127.0.0.1; None: no sensor
    ft_seed: int = 0  # the emulated sensor's noise
    ft_calibration: str = "SI-580-20"  # the emulated Mini45's calibration (drivers.ati.mini45.MINI45_CALIBRATIONS)
    duration_s: float | None = None
    spin_s: float = 0.0003  # spin this long before each tick (select() oversleeps)
    msr_faults: FaultConfig = field(default_factory=FaultConfig)
    cmd_faults: FaultConfig = field(default_factory=FaultConfig)
    krc: KrcConfig | None = None  # None: KrcConfig(cycle_s=cycle_ms / 1000)
    black_box: bool = False  # only FRI, the CAN bus and the balance: no control channel
    board: str = "A"  # black box: the board preset clamped on the bench (planing scene)
    board_seed: int = 0
    board_state_path: str | None = None  # black box: the board's surface survives restarts here
    balance: bool = True  # serve the lab balance (MT-SICS) on a pseudo-terminal
    balance_seed: int = 0
    # Black box: the lab operator's hands (OPERATOR_OPS only: guiding the plane in teach mode, as
    # a person does at a real KRC) on this loopback port; 0: any free. Nothing the client reads.
    operator_port: int | None = None

    def __post_init__(self) -> None:
        if self.black_box and self.control_port is not None:
            raise EmulatorError("a black-box emulator has no control channel: leave the control port unset (-1)")
        if self.operator_port is not None and not self.black_box:
            raise EmulatorError("the operator's hands port is for a black box (the control channel has the hand)")
        host, port = self.remote
        if not 0 < int(port) < 65536:
            raise EmulatorError(f"remote port must be 1..65535, got {port}")
        if self.scene not in SCENES:
            raise EmulatorError(f"unknown scene {self.scene!r}; known: {', '.join(SCENES)}")
        if not 1 <= self.task_environment <= 5:
            raise EmulatorError(f"the task environment (--env) must be 1-5, got {self.task_environment}")
        if not self.lockstep_timeout_s > 0:
            raise EmulatorError("lockstep timeout must be positive")
        if self.lockstep_paced and not self.lockstep:
            raise EmulatorError("lockstep_paced paces a lockstep emulator: set lockstep too")
        if not 0 <= self.lockstep_spin_s <= self.lockstep_timeout_s:
            raise EmulatorError("lockstep_spin_s must be 0..lockstep_timeout_s")
        if not 1.0 <= self.cycle_ms <= 100.0:
            raise EmulatorError(f"cycle_ms (--cycle-ms) must be 1..100 ms (FRI's cycle range), got {self.cycle_ms:g}")
        if not 0 <= self.spin_s < self.cycle_ms / 1000.0:
            raise EmulatorError("spin_s must be 0..one cycle")
        if self.duration_s is not None and not self.duration_s > 0:
            raise EmulatorError("duration must be positive seconds")
        if self.krc is not None and abs(self.krc.cycle_s * 1000.0 - self.cycle_ms) > 1e-9:
            raise EmulatorError(f"krc.cycle_s ({self.krc.cycle_s}) disagrees with cycle_ms ({self.cycle_ms})")

    def krc_config(self) -> KrcConfig:
        """The KRC settings (in lockstep the link quality is graded on the emulator's clock)."""
        try:
            if self.krc is not None:
                return self.krc
            return KrcConfig(cycle_s=self.cycle_ms / 1000.0)
        except KrcConfigError as exc:
            raise EmulatorError(str(exc)) from None
