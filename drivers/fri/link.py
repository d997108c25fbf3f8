"""The FRI 1.0 remote side: one measurement in, one command out, every cycle.

FriLink owns the UDP socket. ``poll()`` waits for one datagram and, for a
valid measurement, does the cycle's duties (HARDWARE.md section 1):

1. size and id checked (anything else is dropped and counted);
2. the answer goes out at once to the sender of the last packet, with its
   own sendSeqCount + 1 (u16 wrap) and reflSeqCount = the measurement's;
3. while not commanding (not in CMD, drives off, or the KRC not in
   Cartesian impedance) the KRC's current command is mirrored;
4. only the flags of the KRC's active controller are set;
5. MON is answered like CMD.

While commanding, the active motion source (hold, teach, execute, or the
latched e-stop) gives the target, the safety guards bound it (setpoint step
per cycle, workspace, force), and it is encoded into the one preallocated
command record. The sample of the cycle is published into the sample ring
after the answer has left. Mode changes (set_mode, start_trajectory, estop,
reset) are calls between cycles, from the same thread.

Nothing in the cycle logs, writes files or builds large objects: the
datagram lands in a preallocated buffer (recvmsg_into), the command is a
numpy view over the preallocated send buffer.

Lockstep (``LinkConfig.lockstep``: the KRC is the lockstep emulator, whose
clock advances only when it gets an answer): the link's computations follow
cycles, never seconds. The F/T sensor is polled before the answer and its
reply awaited, so the sample of a cycle is the wrench of that cycle's
measurement (the emulator stands still until it is answered) and is stamped
with that measurement's arrival; no wall-clock link loss is declared (a
silent emulator is the appliance's failure to report, not a reason to change
what the link commands); a trajectory whose next setpoint has not been
streamed yet makes the link wait (``starved``) instead of stalling on the
watchdog. Whether the link answers at all is the process loop's gate
(drivers/fri/process.py, ``hold_clock``).
"""
from __future__ import annotations

import enum
import math
import socket
import struct
import sys
import time
from dataclasses import dataclass, field

import numpy as np

from drivers.ati.connect import FtConnection
from drivers.ati.errors import FtError, FtTimeoutError
from drivers.fri import codec
from drivers.fri.codec import CMD_DTYPE, FLAGS_FOR_CONTROL, MSR_DTYPE, ControlMode, FriQuality, FriState, KrlStrategy
from drivers.fri.handshake import KrlHandshake
from drivers.fri.motion import (
    DEFAULT_DAMPING,
    DEFAULT_HOLD_STIFFNESS,
    ExecuteSource,
    ExecuteState,
    HoldSource,
    MotionTarget,
    TeachSource,
)
from drivers.fri.safety import (
    SafetyLimits,
    StepLimiter,
    clamp_to_workspace,
    clamp_wrench,
    force_beyond_stop,
)
from drivers.fri.stats import Counter, LinkStats
from drivers.ring import ShmRing
from drivers.types import CYCLE_SAMPLE_DTYPE, LinkMode, SafetyFlag

_HEADER = struct.Struct("<4H")
_SEQ_PAIR = struct.Struct("<HH")
_STATE_QUALITY = struct.Struct("<HH")  # @144
_POWER_CONTROL = struct.Struct("<HH")  # @180
_KRC_TIME = struct.Struct("<f")  # @140
_SAMPLE_TIME = struct.Struct("<f")  # desiredMsrSampleTime @148
_TIMESPEC = struct.Struct("@qq")
#: SO_TIMESTAMPNS (Linux 35): the kernel stamps each datagram's arrival, so the
#: latency counts the time a measurement waited for this process to wake up.
#: Python's socket module does not always name it.
_SO_TIMESTAMPNS = getattr(socket, "SO_TIMESTAMPNS", 35 if sys.platform.startswith("linux") else None)
_RX_BYTES = 4096  # larger datagrams arrive truncated and are dropped as wrong-size
_CART_IMP_FLAGS = int(FLAGS_FOR_CONTROL[ControlMode.CART_IMP])
_FLAGS_BY_CONTROL = [int(FLAGS_FOR_CONTROL.get(c, 0)) for c in ControlMode]
_MOTION_MODES = (LinkMode.HOLD, LinkMode.TEACH, LinkMode.EXECUTE)
_FORCE_STOP_MODES = (LinkMode.HOLD, LinkMode.EXECUTE)
_COMPLIANT_STIFFNESS_N_M = 1.0  # below this a translation axis counts as free (force control)
#: Lockstep: the F/T reply to a poll is awaited this long (wall clock); longer is a lockstep fault.
LOCKSTEP_FT_TIMEOUT_S = 5.0


class LinkError(RuntimeError):
    """The link cannot start (e.g. the port is taken)."""


class ControlResult(enum.IntEnum):
    OK = 0
    ESTOP_LATCHED = 1  # only reset() leaves STOPPED
    NOT_COMMANDING = 2  # execute needs FRI CMD with Cartesian impedance
    BAD_TRAJECTORY = 3  # the points in the setpoint ring do not match the request
    BAD_MODE = 4  # not a mode set_mode accepts
    NO_SETPOINT_RING = 5


CONTROL_RESULT_TEXT = {
    ControlResult.OK: "ok",
    ControlResult.ESTOP_LATCHED: "e-stop is latched: reset() first",
    ControlResult.NOT_COMMANDING: "the robot is not commandable yet (needs FRI CMD in Cartesian impedance): "
    "set_mode(HOLD) and wait until status().commanding",
    ControlResult.BAD_TRAJECTORY: "the setpoint ring does not hold the announced trajectory",
    ControlResult.BAD_MODE: "set_mode accepts MONITOR, HOLD, TEACH (EXECUTE via execute(), STOPPED via estop())",
    ControlResult.NO_SETPOINT_RING: "this link has no setpoint ring",
}


class TrajectoryState(enum.IntEnum):
    IDLE = 0
    RUNNING = 1
    DONE = 2
    ABORTED_WATCHDOG = 3  # stream ran dry or stalled: holding
    ABORTED_STREAM = 4  # points overwritten or out of sequence
    ABORTED_MODE = 5  # a mode change or e-stop
    ABORTED_LINK_LOSS = 6
    ABORTED_FRI = 7  # the KRC left CMD (e.g. bad quality)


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

    def __post_init__(self) -> None:
        if not 0 <= self.listen_port <= 65535:
            raise ValueError(f"listen_port must be 0..65535, got {self.listen_port}")
        if self.initial_mode not in (LinkMode.MONITOR, LinkMode.HOLD, LinkMode.TEACH):
            raise ValueError(f"initial_mode must be MONITOR, HOLD or TEACH, got {LinkMode(self.initial_mode).name}")
        if self.deadline_s < 0 or self.recv_timeout_s <= 0:
            raise ValueError("deadline_s must be >= 0 and recv_timeout_s > 0")


class FriLink:
    """The remote side of one FRI connection (single-threaded use)."""

    def __init__(
        self,
        config: LinkConfig = LinkConfig(),
        sample_ring: ShmRing | None = None,
        setpoint_ring: ShmRing | None = None,
        stats_record=None,
        ft_sensor=None,
    ):
        """``ft_sensor``: a connected FtSensor (drivers.ati) polled once per
        cycle after the answer is sent, or None."""
        self.config = config
        self._ft = ft_sensor
        self.limits = config.limits
        self.handshake = config.handshake
        self.sample_ring = sample_ring
        self.stats = LinkStats(stats_record)
        self._sock = self._open_socket(config)
        self.address = self._sock.getsockname()

        self._rx = bytearray(_RX_BYTES)
        self._rx_view = memoryview(self._rx)
        self._msr = np.ndarray((), MSR_DTYPE, buffer=self._rx)
        self._tx = bytearray(codec.CMD_SIZE)
        self._cmd = np.ndarray((), CMD_DTYPE, buffer=self._tx)
        self._cmd[...] = codec.new_command()
        self._anc_size = socket.CMSG_SPACE(_TIMESPEC.size) if self._kernel_stamps else 0

        # views into the records, made once
        m, c = self._msr, self._cmd
        self._m_msr_cart = m["msr_cart_pos"]
        self._m_cmd_cart = m["cmd_cart_pos"]
        self._m_cmd_cart_off = m["cmd_cart_pos_fri_offset"]
        self._m_ext_ft = m["est_ext_tcp_ft"]
        self._c_cart_pos = c["cart_pos"]
        self._c_tcp_ft = c["add_tcp_ft"]
        self._c_stiff = c["cart_stiffness"]
        self._c_damp = c["cart_damping"]
        self._c_flags = c["cmd_flags"]
        self._krl_int = c["krl_int"]

        self._last_msr_cart = np.zeros(12)
        self._target = MotionTarget()
        self._setpoint = np.zeros(12)  # float64 pose commanded last cycle
        self._limiter = StepLimiter(self.limits.max_step_m, self.limits.max_step_rad)
        self._hold = HoldSource(config.hold_stiffness, config.hold_damping)
        self._stop_hold = HoldSource(config.hold_stiffness, config.hold_damping)
        self._teach = TeachSource(config.teach_damping)
        self._execute = ExecuteSource(setpoint_ring, self.limits.watchdog_timeout_s) if setpoint_ring else None
        self._trajectory_state = TrajectoryState.IDLE

        self.mode = LinkMode(config.initial_mode)
        self._need_anchor = True  # re-anchor hold / e-stop at the next measured pose
        self._ramp_from_mirror = True  # CMD just began: ramp from the mirrored command
        self._commanding = False
        self.send_seq = 0
        self._last_krc_seq = -1
        self._peer = None
        self._last_arrival = 0.0
        # Trajectories play on the KRC's clock: measurement cycles counted by
        # sendSeqCount (lost ones included) times desiredMsrSampleTime. It is
        # the wall clock with a real KRC, and the simulated clock when a
        # lockstep emulator runs faster or slower than real time.
        self._krc_clock_s = 0.0
        self.link_lost = False
        self._resume_hold = False
        self._sticky_flags = 0
        self.cycle = 0
        self.fri_state = FriState.OFF
        self.quality = FriQuality.UNACCEPTABLE
        self.control = ControlMode.OTHER
        self.power = 0
        self.last_latency_s = 0.0
        self.lockstep_fault = ""  # lockstep: why a cycle could not be computed as it must (reported, not hidden)

    # -- setup -----------------------------------------------------------
    def _open_socket(self, config: LinkConfig) -> socket.socket:
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            if config.rcvbuf_bytes:
                sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, config.rcvbuf_bytes)
            sock.bind((config.listen_host, config.listen_port))
        except OSError as exc:
            sock.close()
            raise LinkError(f"cannot bind the FRI port {config.listen_host}:{config.listen_port}: {exc}") from None
        self._kernel_stamps = False
        if config.kernel_timestamps and _SO_TIMESTAMPNS is not None:
            try:
                sock.setsockopt(socket.SOL_SOCKET, _SO_TIMESTAMPNS, 1)
                self._kernel_stamps = True
            except OSError:
                pass
        sock.settimeout(config.recv_timeout_s)
        return sock

    def close(self) -> None:
        self._sock.close()

    def fileno(self) -> int:
        return self._sock.fileno()

    # -- controls (between cycles) ---------------------------------------
    @property
    def commanding(self) -> bool:
        """True while the KRC is in CMD with drives on in Cartesian impedance."""
        return self._commanding and not self.link_lost

    @property
    def msr_cart_pos(self) -> np.ndarray:
        """The last valid measurement's TCP frame (float64 copy, updated every cycle)."""
        return self._last_msr_cart

    @property
    def trajectory_state(self) -> TrajectoryState:
        return self._trajectory_state

    @property
    def trajectory_progress(self) -> tuple[int, int, int]:
        """(trajectory id, index in use, setpoint ring cursor)."""
        ex = self._execute
        return (ex.trajectory_id, ex.index, ex.cursor) if ex else (0, 0, 0)

    def _abort_trajectory(self, state: TrajectoryState) -> None:
        ex = self._execute
        if self.mode == LinkMode.EXECUTE and ex is not None and ex.state == ExecuteState.RUNNING:
            ex.stop()
            self._trajectory_state = state

    def _enter(self, mode: LinkMode) -> None:
        if self.mode == LinkMode.EXECUTE and mode != LinkMode.EXECUTE:
            self._abort_trajectory(TrajectoryState.ABORTED_MODE)
        self.mode = mode
        self._sticky_flags = 0
        self._need_anchor = True

    def set_mode(self, mode: LinkMode) -> ControlResult:
        if self.mode == LinkMode.STOPPED:
            return ControlResult.ESTOP_LATCHED
        if mode not in (LinkMode.MONITOR, LinkMode.HOLD, LinkMode.TEACH):
            return ControlResult.BAD_MODE
        self._enter(LinkMode(mode))
        return ControlResult.OK

    def start_trajectory(self, trajectory_id: int, cursor: int, count: int, now_s: float | None = None) -> ControlResult:
        """Play a trajectory from the setpoint ring; ``now_s`` on the KRC clock (default: now)."""
        if self.mode == LinkMode.STOPPED:
            return ControlResult.ESTOP_LATCHED
        if self._execute is None:
            return ControlResult.NO_SETPOINT_RING
        if not self.commanding:
            return ControlResult.NOT_COMMANDING
        if self.mode == LinkMode.EXECUTE:
            self._abort_trajectory(TrajectoryState.ABORTED_MODE)
        now = self._krc_clock_s if now_s is None else now_s
        if self._execute.start(trajectory_id, cursor, count, now) is not None:
            return ControlResult.BAD_TRAJECTORY
        self.mode = LinkMode.EXECUTE
        self._sticky_flags = 0
        self._trajectory_state = TrajectoryState.RUNNING
        return ControlResult.OK

    def estop(self) -> ControlResult:
        if self.mode != LinkMode.STOPPED:
            self._enter(LinkMode.STOPPED)
            self.stats.count(Counter.ESTOPS)
        return ControlResult.OK

    def reset(self) -> ControlResult:
        """Leave STOPPED into HOLD around the measured pose (no-op otherwise)."""
        if self.mode == LinkMode.STOPPED:
            self._enter(LinkMode.HOLD)
        return ControlResult.OK

    # -- the cycle ---------------------------------------------------------
    def poll(self) -> bool:
        """Wait up to recv_timeout_s for one datagram and handle it.
        True if a valid measurement was answered."""
        try:
            if self._kernel_stamps:
                nbytes, anc, _flags, addr = self._sock.recvmsg_into((self._rx_view,), self._anc_size)
            else:
                nbytes, addr = self._sock.recvfrom_into(self._rx_view)
                anc = None
        except socket.timeout:
            self.check_link_loss(time.monotonic())
            return False
        except OSError:
            # e.g. ECONNREFUSED reported for an earlier send: not a measurement
            return False
        now_mono = time.monotonic()
        if anc:
            now_real = time.time()
            sec, nsec = _TIMESPEC.unpack_from(anc[0][2])
            stamp_real = sec + nsec * 1e-9
            arrival = now_mono - (now_real - stamp_real)
        else:
            stamp_real = 0.0
            arrival = now_mono
        if nbytes != codec.MSR_SIZE:
            self.stats.count(Counter.MALFORMED_SIZE)
            self.check_link_loss(now_mono)
            return False
        krc_seq, _refl, size, datagram_id = _HEADER.unpack_from(self._rx)
        if datagram_id != codec.MSR_DATAGRAM_ID or size != codec.MSR_SIZE:
            self.stats.count(Counter.MALFORMED_ID)
            self.check_link_loss(now_mono)
            return False
        self._answer(krc_seq, addr, arrival, stamp_real)
        return True

    def check_link_loss(self, now_s: float) -> bool:
        """Declare the link lost after link_loss_timeout_s without a measurement (never in lockstep)."""
        if self.config.lockstep:
            return False
        if (
            not self.link_lost
            and self._last_arrival > 0.0
            and now_s - self._last_arrival > self.limits.link_loss_timeout_s
        ):
            self.link_lost = True
            self.stats.count(Counter.LINK_LOSSES)
            if self.mode in _MOTION_MODES:
                self._abort_trajectory(TrajectoryState.ABORTED_LINK_LOSS)
                self._resume_hold = True
        return self.link_lost

    def _track_sequence(self, krc_seq: int) -> int:
        """Count lost and out-of-order measurements; returns the KRC cycles
        since the last in-order measurement (0 for an out-of-order one)."""
        last = self._last_krc_seq
        gap = 1
        if last >= 0:
            gap = (krc_seq - last) & 0xFFFF
            if gap == 0 or gap > 0x8000:
                self.stats.count(Counter.OUT_OF_ORDER)
                return 0
            if gap > 1:
                self.stats.count(Counter.LOST_MEASUREMENTS, gap - 1)
        self._last_krc_seq = krc_seq
        return gap

    def _answer(self, krc_seq: int, addr, arrival: float, stamp_real: float) -> None:
        rx = self._rx
        cycles = self._track_sequence(krc_seq)
        if cycles:
            cycle_s = _SAMPLE_TIME.unpack_from(rx, 148)[0]
            self._krc_clock_s += cycles * (cycle_s if cycle_s > 0.0 else 0.001)
        state, quality = _STATE_QUALITY.unpack_from(rx, 144)
        power, control = _POWER_CONTROL.unpack_from(rx, 180)
        self.fri_state, self.quality, self.control, self.power = state, quality, control, power
        self._peer = addr
        self._last_arrival = arrival
        self._last_msr_cart[:] = self._m_msr_cart
        flags = 0
        if self.link_lost:
            self.link_lost = False
            if self._resume_hold:
                self._resume_hold = False
                self._enter(LinkMode.HOLD)
                flags |= SafetyFlag.LINK_LOST

        self.send_seq = (self.send_seq + 1) & 0xFFFF
        _SEQ_PAIR.pack_into(self._tx, 0, self.send_seq, krc_seq)

        commanding = state == FriState.CMD and power != 0 and control == ControlMode.CART_IMP
        if commanding != self._commanding:
            if not commanding and self.mode == LinkMode.EXECUTE:
                self._abort_trajectory(TrajectoryState.ABORTED_FRI)
                self._enter(LinkMode.HOLD)
            self._need_anchor = True
            self._ramp_from_mirror = True
            self._commanding = commanding
        mode = self.mode
        # Not in TEACH: there the external force is the person guiding a compliant
        # arm that commands no force of its own.
        if commanding and mode in _FORCE_STOP_MODES and force_beyond_stop(self._m_ext_ft, self.limits):
            self._enter(LinkMode.STOPPED)
            self.stats.count(Counter.ESTOPS)
            self._sticky_flags = SafetyFlag.FORCE_LIMIT_STOP
            mode = LinkMode.STOPPED

        self._handshake(mode, state, quality)
        if commanding and mode != LinkMode.MONITOR:
            flags |= self._command_motion(mode, self._krc_clock_s)
            self._c_flags[...] = _CART_IMP_FLAGS
        else:
            self._mirror(mode)
            self._c_flags[...] = _FLAGS_BY_CONTROL[control] if control < len(_FLAGS_BY_CONTROL) else 0
        lockstep_ft = self._ft is not None and self.config.lockstep
        ft_sample = self._poll_ft_lockstep(arrival) if lockstep_ft else None
        try:
            self._sock.sendto(self._tx, addr)
        except OSError:
            self.stats.count(Counter.SEND_ERRORS)
        if stamp_real:
            latency = time.time() - stamp_real
        else:
            latency = time.monotonic() - arrival
        self.last_latency_s = latency
        deadline = self.config.deadline_s
        if deadline <= 0.0:
            deadline = float(self._msr["desired_cmd_sample_time"]) or 0.001
        self.stats.record_cycle(latency, quality, deadline)
        flags |= self._sticky_flags
        if self._ft is not None and not lockstep_ft:
            ft_sample = self._poll_ft()  # after the answer, so the sensor never delays it
        if self.sample_ring is not None:
            self._publish(krc_seq, arrival, latency, flags, ft_sample)
        self.cycle += 1

    def _handshake(self, mode: LinkMode, state: int, quality: int) -> None:
        hs, cmd = self.handshake, self._cmd
        if mode in _MOTION_MODES:
            hs.set_strategy(cmd, KrlStrategy.CART_IMP)
            if state == FriState.CMD or quality >= FriQuality.OK:
                hs.request_start(cmd)
            else:
                hs.clear_request(cmd)
        elif mode == LinkMode.MONITOR:
            if state == FriState.CMD:
                hs.request_stop(cmd)
            else:
                hs.clear_request(cmd)
        else:  # STOPPED: stay where the KRC is; never ask to enter CMD
            hs.clear_request(cmd)

    def _mirror(self, mode: LinkMode) -> None:
        msr = self._msr
        codec.mirror_current_command(msr, self._cmd)
        # The next commanded pose starts from what the KRC commands now.
        np.add(self._m_cmd_cart, self._m_cmd_cart_off, out=self._setpoint)
        self._c_tcp_ft[...] = 0.0
        if mode == LinkMode.TEACH:
            self._c_stiff[...] = 0.0
            self._c_damp[...] = self._teach.damping
        else:
            self._c_stiff[...] = self._hold.stiffness
            self._c_damp[...] = self._hold.damping

    def _command_motion(self, mode: LinkMode, now_s: float) -> int:
        """Fill the command from the active source and the guards (``now_s``:
        the KRC clock); returns SafetyFlag bits."""
        flags = 0
        target = self._target
        msr_cart = self._m_msr_cart
        if not math.isfinite(float(msr_cart.sum())):
            # A corrupt measured pose: keep commanding the last setpoint.
            self._c_cart_pos[...] = self._setpoint
            return flags
        if self._need_anchor:
            self._need_anchor = False
            if mode == LinkMode.HOLD:
                self._hold.set_anchor(msr_cart)
            elif mode == LinkMode.STOPPED:
                self._stop_hold.set_anchor(msr_cart)
            if not self._ramp_from_mirror:
                # A mode change while commanding starts with a relaxed spring,
                # not pulled toward the old setpoint; entering CMD instead
                # ramps from the mirrored command (no interpolation error).
                self._setpoint[:] = msr_cart
        self._ramp_from_mirror = False
        if mode == LinkMode.HOLD:
            self._hold.fill(target)
        elif mode == LinkMode.TEACH:
            self._teach.fill(target, msr_cart)
        elif mode == LinkMode.STOPPED:
            self._stop_hold.fill(target)
        else:
            state = self._execute.fill(target, now_s)
            if state != ExecuteState.RUNNING:
                self._finish_execute(state)
                flags |= self._sticky_flags
                self._hold.fill(target)
            elif clamp_to_workspace(target.cart_pos, self.limits):
                flags |= SafetyFlag.WORKSPACE_CLAMPED
        if mode == LinkMode.TEACH:
            self._setpoint[:] = target.cart_pos
        elif self._limiter.step(self._setpoint, target.cart_pos):
            flags |= SafetyFlag.STEP_CLAMPED
            self.stats.count(Counter.STEP_CLAMPS)
        if clamp_wrench(target.tcp_ft, self.limits):
            flags |= SafetyFlag.FORCE_CLAMPED
            self.stats.count(Counter.FORCE_CLAMPS)
        self._c_cart_pos[...] = self._setpoint
        self._c_tcp_ft[...] = target.tcp_ft
        self._c_stiff[...] = target.stiffness
        self._c_damp[...] = target.damping
        # joint fields are ignored in Cartesian impedance; keep them consistent
        np.add(self._msr["cmd_jnt_pos"], self._msr["cmd_jnt_pos_fri_offset"], out=self._cmd["jnt_pos"])
        return flags

    def _finish_execute(self, state: ExecuteState) -> None:
        """The trajectory ended: hold its final point (done) or the last
        commanded pose (stalled, broken), except along the translation axes
        that were compliant (stiffness ~0, e.g. z while pressing), where the
        hold takes the measured position instead of pulling the arm toward
        a setpoint it was never meant to reach. The setpoint then ramps
        there under the per-cycle step bound: no jump."""
        anchor = self._hold.anchor
        anchor[:] = self._target.cart_pos if state == ExecuteState.DONE else self._setpoint
        self._relax_compliant_axes(anchor)
        clamp_to_workspace(anchor, self.limits)
        if state == ExecuteState.DONE:
            self._trajectory_state = TrajectoryState.DONE
        elif state == ExecuteState.STALLED:
            self._trajectory_state = TrajectoryState.ABORTED_WATCHDOG
            self.stats.count(Counter.WATCHDOG_HOLDS)
        else:
            self._trajectory_state = TrajectoryState.ABORTED_STREAM
        self._execute.stop()
        self.mode = LinkMode.HOLD
        self._sticky_flags = SafetyFlag.WATCHDOG_HOLD if state == ExecuteState.STALLED else 0
        self._need_anchor = False

    def _relax_compliant_axes(self, frame: np.ndarray) -> None:
        """Move ``frame`` (12, in place) to the measured position along the
        task-frame translation axes last commanded with zero stiffness."""
        compliant = self._c_stiff[:3] < _COMPLIANT_STIFFNESS_N_M
        if not compliant.any():
            return
        f = frame.reshape(3, 4)
        rotation = f[:, :3]
        offset_task = rotation.T @ (self._m_msr_cart.reshape(3, 4)[:, 3] - f[:, 3])
        offset_task[~compliant] = 0.0
        f[:, 3] += rotation @ offset_task

    @property
    def krc_clock_s(self) -> float:
        """The KRC's clock (s): measurement cycles counted (lost ones included) times the cycle."""
        return self._krc_clock_s

    @property
    def krc_cycle_s(self) -> float:
        """The cycle the last measurement states (desiredMsrSampleTime, s; 0 before the first)."""
        return float(_SAMPLE_TIME.unpack_from(self._rx, 148)[0]) if self.cycle else 0.0

    @property
    def starved(self) -> bool:
        """A trajectory runs whose next setpoint is not in the ring yet (lockstep waits for it)."""
        ex = self._execute
        return (self.mode == LinkMode.EXECUTE and ex is not None and ex.state == ExecuteState.RUNNING
                and ex.index + 1 < ex.count and ex.cursor + 1 >= ex.ring.write_count)

    def _poll_ft_lockstep(self, arrival: float):
        """Lockstep: poll and wait for the reply before answering, so the sample is the wrench of
        this cycle's measurement; stamped with its arrival. A silent sensor is a lockstep fault."""
        try:
            sample = self._ft.read(LOCKSTEP_FT_TIMEOUT_S)
        except FtTimeoutError:
            self.stats.count(Counter.FT_MISSING)
            self.lockstep_fault = (f"the F/T sensor did not answer a lockstep poll within "
                                   f"{LOCKSTEP_FT_TIMEOUT_S:g} s (cycle {self.cycle})")
            return None
        except (FtError, OSError):
            self.stats.count(Counter.FT_ERRORS)
            return None
        sample.t_host_s = arrival
        return sample

    def _poll_ft(self):
        """The F/T reply to last cycle's poll (or None), then the next poll.
        After the FRI answer, so the sensor never delays it."""
        try:
            sample = self._ft.collect()
            self._ft.request()
        except (FtError, OSError):
            self.stats.count(Counter.FT_ERRORS)
            return None
        if sample is None:
            self.stats.count(Counter.FT_MISSING)
        return sample

    def _publish(self, krc_seq: int, arrival: float, latency: float, flags: int, ft_sample=None) -> None:
        ring = self.sample_ring
        s = ring.slot()
        m = self._msr
        s["cycle"] = self.cycle
        s["t_host_s"] = arrival
        s["krc_time_s"] = _KRC_TIME.unpack_from(self._rx, 140)[0]
        s["krc_seq"] = krc_seq
        # u16 on the wire, u8 in the sample: out-of-range values saturate
        s["fri_state"] = min(self.fri_state, 255)
        s["quality"] = min(self.quality, 255)
        s["control"] = min(self.control, 255)
        s["mode"] = self.mode
        s["power"] = self.power
        s["answer_latency_s"] = latency
        s["safety_flags"] = flags
        s["cmd_flags"] = self._c_flags
        s["msr_jnt_pos"] = m["msr_jnt_pos"]
        np.add(m["cmd_jnt_pos"], m["cmd_jnt_pos_fri_offset"], out=s["cmd_jnt_pos"])
        s["msr_jnt_trq"] = m["msr_jnt_trq"]
        s["est_ext_jnt_trq"] = m["est_ext_jnt_trq"]
        s["msr_cart_pos"] = self._m_msr_cart
        np.add(self._m_cmd_cart, self._m_cmd_cart_off, out=s["cmd_cart_pos"])
        s["est_ext_tcp_ft"] = self._m_ext_ft
        s["setpoint_cart_pos"] = self._c_cart_pos
        s["setpoint_tcp_ft"] = self._c_tcp_ft
        s["setpoint_cart_stiffness"] = self._c_stiff
        s["setpoint_cart_damping"] = self._c_damp
        ex = self._execute
        executing = self.mode == LinkMode.EXECUTE
        s["trajectory_id"] = ex.trajectory_id if executing else 0
        s["trajectory_index"] = ex.index if executing else 0
        if ft_sample is None:
            s["ft_valid"] = 0
        else:
            s["ft_valid"] = 1
            s["ft_saturated"] = ft_sample.saturated
            s["ft_status"] = ft_sample.status
            s["ft_counter"] = ft_sample.counter
            s["ft_t_host_s"] = ft_sample.t_host_s
            s["ft_wrench"] = ft_sample.wrench
        ring.commit()

