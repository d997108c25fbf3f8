"""The emulated KRC: FRI state machine and per-cycle duties, without sockets.

One ``Krc`` plays the controller side of FRI 1.0 for one physics model. The
network loop (sim/emulator/cycle.py) feeds it every datagram it receives
(``on_datagram``), sends what ``advance`` returns, and reports the send time
(``on_sent``). ``advance`` runs one FRI cycle: grade the link, run the state
machine on the newest command, step the physics ``cycle / 1 ms`` times with
the current command, and fill the next measurement.

The current command is the KRC's total commanded pose (what the remote must
mirror: cmdJntPos + cmdJntPosFriOffset). It is set to the measured pose on
friOpen and on a strategy change, held in MON, replaced by fitting commands
in CMD. In the joint modes the commanded Cartesian pose is reported as the
measured one; in Cartesian impedance the commanded joint pose is reported as
the measured one (the KRC commands only one of the two). The mirror check on
the switch to CMD compares the field the active mode uses: jntPos in the
joint modes, cartPos in Cartesian impedance.

Error and warning bits of robot.error / robot.warning are this emulator's
own convention (the KRC's codes are not public): ``KrcError``,
``KrcWarning``.
"""
from __future__ import annotations

import enum
import struct
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from drivers.fri.codec import (
    CMD_DATAGRAM_ID,
    CMD_DTYPE,
    CMD_SIZE,
    FLAGS_FOR_CONTROL,
    MSR_DTYPE,
    NUM_JOINTS,
    STRATEGY_TO_CONTROL,
    CmdFlags,
    ControlMode,
    FriQuality,
    FriState,
    KrlStrategy,
    encode,
    new_command,
    new_measurement,
    next_seq,
    seq_reached,
)
from drivers.fri.handshake import KrlHandshake
from sim.krc_quality import LinkQualityGrader, QualityConfig

PHYSICS_TIMESTEP_S = 0.001
#: robot.power with every drive on (one bit per joint).
POWER_ALL_DRIVES = (1 << NUM_JOINTS) - 1

_JOINT_FIELDS = {
    CmdFlags.JNTPOS: "jnt_pos",
    CmdFlags.JNTTRQ: "add_jnt_trq",
    CmdFlags.JNTSTIFF: "jnt_stiffness",
    CmdFlags.JNTDAMP: "jnt_damping",
}
_CART_FIELDS = {
    CmdFlags.CARTPOS: "cart_pos",
    CmdFlags.TCPFT: "add_tcp_ft",
    CmdFlags.CARTSTIFF: "cart_stiffness",
    CmdFlags.CARTDAMP: "cart_damping",
}
_FIELDS_FOR_FLAG = {**_JOINT_FIELDS, **_CART_FIELDS}
_HEADER_STRUCT = struct.Struct("<4H")  # send_seq, refl_seq, packet_size, datagram_id
_ALLOWED_FLAGS = {int(control): int(flags) for control, flags in FLAGS_FOR_CONTROL.items()}


def _field_byte_mask(dtype: np.dtype, names) -> np.ndarray:
    """Byte mask (itemsize,) of bool: True on the bytes of the named fields of ``dtype``."""
    mask = np.zeros(dtype.itemsize, dtype=bool)
    for name in names:
        sub, offset = dtype.fields[name][:2]
        mask[offset : offset + sub.itemsize] = True
    return mask


#: The measurement fields the KRC rewrites every cycle, as one structured view
#: (same offsets as MSR_DTYPE) so one tuple assignment writes them all.
_CYCLE_FIELDS = (
    "send_seq", "refl_seq", "krl_bool", "timestamp", "state", "quality",
    "answer_rate", "latency", "jitter", "miss_rate", "miss_counter",
    "power", "control", "error", "warning",
)
_CYCLE_DTYPE = np.dtype(
    {
        "names": list(_CYCLE_FIELDS),
        "formats": [MSR_DTYPE.fields[name][0] for name in _CYCLE_FIELDS],
        "offsets": [MSR_DTYPE.fields[name][1] for name in _CYCLE_FIELDS],
        "itemsize": MSR_DTYPE.itemsize,
    }
)


class KrcError(enum.IntFlag):
    """robot.error bits (emulator convention)."""

    INTERPOLATION = 0x0001  # start refused: the command did not mirror the current one
    QUALITY_FALLBACK = 0x0002  # CMD left because link quality fell below the threshold
    POWER_FALLBACK = 0x0004  # CMD left because the drives went off


class KrcWarning(enum.IntFlag):
    """robot.warning bits (emulator convention)."""

    FLAGS_MISMATCH = 0x0001  # the newest command's flags do not fit the control mode: not executed
    START_REFUSED = 0x0002  # a start request waits for quality or drive power


# Plain ints for the per-cycle bit tests: enum operators are slow Python calls.
_FLAGS_MISMATCH = int(KrcWarning.FLAGS_MISMATCH)
_START_REFUSED = int(KrcWarning.START_REFUSED)
_INTERPOLATION = int(KrcError.INTERPOLATION)


class KrcConfigError(ValueError):
    """An invalid emulated-KRC setting."""


class ArmPhysicsLike(Protocol):
    """What the KRC needs from the physics (sim/arm_physics.py ArmPhysics)."""

    def step(self, cmd, control_mode: int) -> None: ...

    def fill_measurement(self, msr) -> None: ...


@dataclass(frozen=True)
class KrcConfig:
    """Settings of the emulated controller (SI units: s, rad, m)."""

    cycle_s: float = 0.001
    handshake: KrlHandshake = field(default_factory=KrlHandshake)
    quality: QualityConfig | None = None  # None: QualityConfig.for_cycle(cycle_s)
    min_quality_to_start: FriQuality = FriQuality.OK
    min_quality_to_stay: FriQuality = FriQuality.OK
    jnt_mirror_tol_rad: float = 1e-3
    cart_mirror_tol: float = 1e-3  # metres for p, plain units for the rotation elements
    initial_control: ControlMode = ControlMode.POSITION
    jnt_pos_fri_offset_rad: tuple[float, ...] = (0.0,) * NUM_JOINTS
    cart_pos_fri_offset: tuple[float, ...] = (0.0,) * 12
    temperature_c: float = 35.0
    hold_jnt_stiffness: float = 1000.0  # Nm/rad, the current command's default
    hold_jnt_damping: float = 0.7
    hold_cart_stiffness: tuple[float, ...] = (2000.0, 2000.0, 2000.0, 200.0, 200.0, 200.0)
    hold_cart_damping: float = 0.7

    def __post_init__(self) -> None:
        if not 0.001 - 1e-9 <= self.cycle_s <= 0.100 + 1e-9:
            raise KrcConfigError(f"FRI cycle must be 1..100 ms, got {self.cycle_s * 1000:g} ms")
        steps = self.cycle_s / PHYSICS_TIMESTEP_S
        if abs(steps - round(steps)) > 1e-6:
            raise KrcConfigError(
                f"FRI cycle {self.cycle_s * 1000:g} ms is not a whole number of 1 ms physics steps"
            )
        if len(self.jnt_pos_fri_offset_rad) != NUM_JOINTS:
            raise KrcConfigError(f"jnt_pos_fri_offset_rad needs {NUM_JOINTS} values")
        if len(self.cart_pos_fri_offset) != 12:
            raise KrcConfigError("cart_pos_fri_offset needs 12 values (3x4 frame)")
        if len(self.hold_cart_stiffness) != 6:
            raise KrcConfigError("hold_cart_stiffness needs 6 values [x, y, z, A, B, C]")
        for name in ("jnt_mirror_tol_rad", "cart_mirror_tol"):
            if not getattr(self, name) > 0.0:
                raise KrcConfigError(f"{name} must be positive")
        if self.initial_control not in FLAGS_FOR_CONTROL:
            raise KrcConfigError(f"initial_control must be POSITION, CART_IMP or JNT_IMP, got {self.initial_control!r}")

    @property
    def physics_steps_per_cycle(self) -> int:
        return int(round(self.cycle_s / PHYSICS_TIMESTEP_S))


@dataclass
class KrcCounters:
    commands: int = 0
    malformed: int = 0
    flags_mismatch: int = 0
    interpolation_errors: int = 0
    quality_fallbacks: int = 0
    power_fallbacks: int = 0
    cmd_entries: int = 0
    cycles: int = 0


class Krc:
    """The emulated controller; see the module docstring for the cycle."""

    def __init__(self, physics: ArmPhysicsLike, config: KrcConfig | None = None):
        self.physics = physics
        self.config = config or KrcConfig()
        cfg = self.config
        self.grader = LinkQualityGrader(cfg.quality or QualityConfig.for_cycle(cfg.cycle_s))
        self.handshake = cfg.handshake
        self.state = FriState.OFF
        self.control = ControlMode(cfg.initial_control)
        self.quality = FriQuality.UNACCEPTABLE
        self.power_on = True
        self.error = KrcError(0)
        self.warning = KrcWarning(0)
        self.counters = KrcCounters()
        self.sim_time_s = 0.0
        self.msr = new_measurement()
        self.current = new_command()  # the KRC's total current command
        self.latest = new_command()  # the newest valid command received
        self._has_command = False
        self._new_command = False
        self._answered_seq = -1
        self._jnt_offset = np.asarray(cfg.jnt_pos_fri_offset_rad, dtype=np.float32)
        self._cart_offset = np.asarray(cfg.cart_pos_fri_offset, dtype=np.float32)
        self._steps = cfg.physics_steps_per_cycle
        # msr, current and latest stay the same records for the KRC's life:
        # views of them are made once (numpy field indexing costs per call).
        self._latest_bytes = memoryview(self.latest.reshape(1).view(np.uint8))
        self._current_u8 = self.current.reshape(1).view(np.uint8)
        self._latest_u8 = self.latest.reshape(1).view(np.uint8)
        self._copy_masks: dict[int, np.ndarray] = {}  # cmd_flags -> bytes _execute_latest takes over
        self._msr_cycle = self.msr.view(_CYCLE_DTYPE)
        m, c = self.msr, self.current
        self._msr_jnt_pos, self._msr_cart_pos = m["msr_jnt_pos"], m["msr_cart_pos"]
        self._msr_cmd_jnt_pos, self._msr_cmd_cart_pos = m["cmd_jnt_pos"], m["cmd_cart_pos"]
        self._cur_jnt_pos, self._cur_cart_pos = c["jnt_pos"], c["cart_pos"]
        self._latest_send_seq = 0
        self._acks_of = None  # the handshake the cached krl_bool values belong to
        self._acks = (0, 0)  # krl_bool when not acknowledging, when acknowledging
        self._init_constant_fields()

    def _init_constant_fields(self) -> None:
        m = self.msr
        m["desired_msr_sample_time"] = self.config.cycle_s
        m["desired_cmd_sample_time"] = self.config.cycle_s
        m["temperature"][:] = self.config.temperature_c
        m["cmd_jnt_pos_fri_offset"][:] = self._jnt_offset
        m["cmd_cart_pos_fri_offset"][:] = self._cart_offset
        m["send_seq"] = 0xFFFF  # the first measurement goes out with 0

    # ----- KRL-side events -------------------------------------------------

    def fri_open(self) -> None:
        """friOpen: OFF -> MON; the current command becomes the measured pose."""
        if self.state != FriState.OFF:
            return
        self.physics.fill_measurement(self.msr)
        self._sync_command_to_measured()
        self.grader.reset()
        self.state = FriState.MON

    def fri_close(self) -> None:
        """friClose: back to OFF (the emulator stops sending)."""
        self.state = FriState.OFF

    def set_power(self, on: bool) -> None:
        """Drives on/off (off forces MON at the next cycle)."""
        self.power_on = bool(on)

    def _sync_command_to_measured(self) -> None:
        c, m, cfg = self.current, self.msr, self.config
        c["cmd_flags"] = int(FLAGS_FOR_CONTROL[self.control])
        c["jnt_pos"] = m["msr_jnt_pos"]
        c["cart_pos"] = m["msr_cart_pos"]
        c["add_jnt_trq"] = 0.0
        c["add_tcp_ft"] = 0.0
        c["jnt_stiffness"] = cfg.hold_jnt_stiffness
        c["jnt_damping"] = cfg.hold_jnt_damping
        c["cart_stiffness"] = cfg.hold_cart_stiffness
        c["cart_damping"] = cfg.hold_cart_damping

    # ----- network side ----------------------------------------------------

    @property
    def current_answered(self) -> bool:
        """Whether a command reflecting the last sent measurement arrived."""
        return self._answered_seq == int(self.msr["send_seq"])

    @property
    def send_seq(self) -> int:
        """sendSeqCount of the measurement the last advance() made."""
        return int(self._msr_cycle["send_seq"])

    def answered(self, seq: int) -> bool:
        """Whether a command reflecting measurement ``seq`` arrived (the newest answered one)."""
        return self._answered_seq == seq

    def answered_through(self, seq: int) -> bool:
        """Whether measurement ``seq`` or a later one has been answered (across the u16 wrap)."""
        return self._answered_seq >= 0 and seq_reached(self._answered_seq, seq)

    def on_datagram(self, data, now_s: float) -> bool:
        """One received datagram; False (and counted) if it is not a valid command."""
        if len(data) != CMD_SIZE:
            self.counters.malformed += 1
            return False
        send_seq, refl, packet_size, datagram_id = _HEADER_STRUCT.unpack_from(data)
        if datagram_id != CMD_DATAGRAM_ID or packet_size != CMD_SIZE:
            self.counters.malformed += 1
            return False
        self._latest_bytes[:] = memoryview(data).cast("B")
        self._latest_send_seq = send_seq
        self._has_command = True
        self._new_command = True
        self.counters.commands += 1
        self._answered_seq = refl
        self.grader.on_answer(refl, now_s)
        return True

    def on_sent(self, now_s: float) -> None:
        """The datagram from the last advance() left at ``now_s``."""
        self.grader.on_sent(int(self.msr["send_seq"]), now_s)

    # ----- the cycle -------------------------------------------------------

    def advance(self, now_s: float) -> bytes:
        """Run one FRI cycle as of wall time ``now_s``; returns the next measurement."""
        stats = self.grader.grade(now_s)
        self.quality = stats.quality
        if self.state == FriState.CMD:
            self._run_cmd_state()
        elif self.state == FriState.MON:
            self._run_mon_state()
        self._new_command = False
        mode = int(self.control)
        for _ in range(self._steps):
            self.physics.step(self.current, mode)
        self.sim_time_s += self.config.cycle_s
        self.counters.cycles += 1
        self._fill_measurement(stats)
        return encode(self.msr)

    def _run_cmd_state(self) -> None:
        cfg = self.config
        if not self.power_on:
            self._leave_cmd(KrcError.POWER_FALLBACK)
            self.counters.power_fallbacks += 1
            return
        if self.quality < cfg.min_quality_to_stay:
            self._leave_cmd(KrcError.QUALITY_FALLBACK)
            self.counters.quality_fallbacks += 1
            return
        if self.handshake.requested(self.latest) == self.handshake.stop_value:
            self._leave_cmd(KrcError(0))
            return
        if self._new_command:
            self._execute_latest()

    def _leave_cmd(self, reason: KrcError) -> None:
        self.state = FriState.MON
        self.error |= reason

    def _run_mon_state(self) -> None:
        if not self._has_command:
            return
        hs, cmd = self.handshake, self.latest
        strategy = hs.requested_strategy(cmd)
        if strategy in STRATEGY_TO_CONTROL:
            control = STRATEGY_TO_CONTROL[KrlStrategy(strategy)]
            if control != self.control:
                self.control = control
                self._sync_command_to_measured()
        if hs.requested(cmd) != hs.start_value:
            if int(self.error) & _INTERPOLATION:
                self.error &= ~KrcError.INTERPOLATION
            if int(self.warning) & _START_REFUSED:
                self.warning &= ~KrcWarning.START_REFUSED
            return
        if not self.power_on or self.quality < self.config.min_quality_to_start:
            self.warning |= KrcWarning.START_REFUSED
            return
        self.warning &= ~KrcWarning.START_REFUSED
        if not self._mirrors_current(cmd):
            if not self.error & KrcError.INTERPOLATION:
                self.counters.interpolation_errors += 1
            self.error |= KrcError.INTERPOLATION
            return
        self.state = FriState.CMD
        self.error = KrcError(0)
        self.counters.cmd_entries += 1
        self._execute_latest()

    def _mirrors_current(self, cmd) -> bool:
        cfg = self.config
        if self.control == ControlMode.CART_IMP:
            diff = np.max(np.abs(cmd["cart_pos"] - self.current["cart_pos"]))
            return bool(diff <= cfg.cart_mirror_tol)
        diff = np.max(np.abs(cmd["jnt_pos"] - self.current["jnt_pos"]))
        return bool(diff <= cfg.jnt_mirror_tol_rad)

    def _execute_latest(self) -> None:
        """Take the latest command's flagged fields into the current command if its flags fit."""
        flags = int(self.latest["cmd_flags"])
        allowed = _ALLOWED_FLAGS[int(self.control)]
        if flags == 0 or flags & ~allowed:
            self.warning |= KrcWarning.FLAGS_MISMATCH
            self.counters.flags_mismatch += 1
            return
        if int(self.warning) & _FLAGS_MISMATCH:
            self.warning &= ~KrcWarning.FLAGS_MISMATCH
        mask = self._copy_masks.get(flags)
        if mask is None:
            names = [name for flag, name in _FIELDS_FOR_FLAG.items() if flags & int(flag)] + ["cmd_flags"]
            mask = self._copy_masks[flags] = _field_byte_mask(CMD_DTYPE, names)
        np.copyto(self._current_u8, self._latest_u8, where=mask)

    def _krl_bool(self, granted: bool) -> int:
        """msr krl_bool: only the handshake's acknowledgement bit, set while ``granted``."""
        if self.handshake is not self._acks_of:
            values = []
            for ack in (False, True):
                record = {"krl_bool": 0}
                self.handshake.set_ack(record, ack)
                values.append(record["krl_bool"])
            self._acks_of, self._acks = self.handshake, tuple(values)
        return self._acks[granted]

    def _fill_measurement(self, stats) -> None:
        m = self.msr
        self.physics.fill_measurement(m)
        if self.control == ControlMode.CART_IMP:
            np.copyto(self._cur_jnt_pos, self._msr_jnt_pos)
        else:
            np.copyto(self._cur_cart_pos, self._msr_cart_pos)
        np.subtract(self._cur_jnt_pos, self._jnt_offset, out=self._msr_cmd_jnt_pos)
        np.subtract(self._cur_cart_pos, self._cart_offset, out=self._msr_cmd_cart_pos)
        self._msr_cycle[()] = (
            next_seq(int(m["send_seq"])),
            self._latest_send_seq,
            self._krl_bool(self.state == FriState.CMD),
            self.sim_time_s,
            int(self.state),
            int(self.quality),
            stats.answer_rate,
            stats.latency_s,
            stats.jitter_s,
            stats.miss_rate,
            stats.miss_counter & 0xFFFFFFFF,
            POWER_ALL_DRIVES if self.power_on else 0,
            int(self.control),
            int(self.error),
            int(self.warning),
        )
