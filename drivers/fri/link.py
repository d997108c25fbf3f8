"""The FRI 1.0 remote side: one measurement in, one command out, every cycle.

FriLink owns the UDP socket. ``poll()`` waits for one datagram and, for a
valid measurement, does the cycle's duties (HARDWARE.md section 1):

1. the sender checked: only the one controller (drivers.fri.peer) is heard;
   anyone else's datagrams are dropped, counted by sender, never answered;
2. size and id checked, then plausibility (drivers.fri.plausibility):
   anything else is dropped and counted; a run of implausible measurements
   makes the link hold, with the reason in ``hold_reason``;
3. the answer goes out at once to the controller, with its own
   sendSeqCount + 1 (u16 wrap) and reflSeqCount = the measurement's;
4. while not commanding (not in CMD, drives off, or the KRC not in the
   controller the link wants) the KRC's current command is mirrored;
5. only the flags of the KRC's active controller are set;
6. MON is answered like CMD.

While commanding, the active motion source (hold, teach, execute, or the
latched e-stop) gives the target, the safety guards bound it (workspace,
force), and the commanded setpoint steps toward it. Whatever the path, the
pose and joints sent go through drivers.fri.setpoint.ContinuousSetpoint,
the one owner of the continuity invariant (every per-cycle change bounded).
The sample of the cycle is published into the sample ring after the answer
has left. Mode changes (set_mode, start_trajectory, estop, reset) are calls
between cycles, from the same thread.

Nothing in the cycle logs, writes files or builds large objects: the
datagram lands in a preallocated buffer (recvmsg_into), the command is a
numpy view over the preallocated send buffer.

The controller: Cartesian impedance for hold, teach and Cartesian
trajectories; joint position control (FRI POSITION, flags JNTPOS) for a hold
in joint space and joint trajectories (``set_mode(HOLD, joint=True)``, then
``start_trajectory(..., joint=True)``). FRI 1.0 changes the control strategy
only in MON, on the KRL side: when the KRC is in CMD with the other
controller, the link asks for friStop, then (in MON, the arm holding its
current command) asks for friStart with the wanted strategy in the
handshake's strategy field, once its command mirrors the KRC's again; the KRL
program applies the strategy before friStart (README, "Real KRC: the KRL
side"; the emulator's KRC applies it on entering MON likewise).

Lockstep (``LinkConfig.lockstep``: the KRC is the lockstep emulator, whose
clock advances only when it gets an answer): the link's computations follow
cycles, never seconds. The F/T sensor is polled before the answer and its
reply awaited, so the sample of a cycle is the wrench of that cycle's
measurement (the emulator stands still until it is answered) and is stamped
with that measurement's arrival; while the appliance holds the clock no
wall-clock link loss is declared (a silent emulator is then the appliance's
failure to report, not a reason to change what the link commands), and a
free-running lockstep link (the panel's `serve --lockstep`) declares it as
in real time; a trajectory whose next setpoint has not been
streamed yet makes the link wait (``starved``) instead of stalling on the
watchdog. Whether the link answers at all is the process loop's gate
(drivers/fri/process.py, ``hold_clock``).

Here: the socket, the controls between cycles and the cycle itself (receive,
check, answer). Beside it: the link's settings (link_config.py), its controls'
results and trajectory states (link_results.py), what an answer commands
(link_command.py: handshake, mirror, motion sources through the guards) and
what a cycle hands on (link_sample.py: the F/T poll, the published sample);
the last two are FriLink's base classes, so the cycle calls them as before.
"""
from __future__ import annotations

import socket
import time

import numpy as np

from drivers.fri import codec
from drivers.fri.codec import CMD_DTYPE, FLAGS_FOR_CONTROL, MSR_DTYPE, ControlMode, FriQuality, FriState
from drivers.fri.link_command import MOTION_MODES, LinkCommand
from drivers.fri.link_config import LinkConfig, LinkError
from drivers.fri.link_results import CONTROL_RESULT_TEXT, ControlResult, TrajectoryState
from drivers.fri.link_sample import LOCKSTEP_FT_TIMEOUT_S, LinkSample
from drivers.fri.motion import ExecuteSource, ExecuteState, HoldSource, MotionTarget, TeachSource
from drivers.fri.peer import PeerConfigError, PeerLock, resolve_host
from drivers.fri.plausibility import IMPLAUSIBLE_TEXT, Implausible, MeasurementCheck
from drivers.fri.safety import FRI_MIN_CYCLE_S, force_beyond_stop
from drivers.fri.setpoint import ContinuousSetpoint
from drivers.fri.stats import Counter, LinkStats
from drivers.fri.udp import STAMP_ANCILLARY_BYTES, enable_kernel_timestamps, kernel_stamp_s
from drivers.ring import ShmRing
from drivers.types import LinkMode, SafetyFlag

_HEADER, _HEADER_AT = codec.field_struct(MSR_DTYPE, "send_seq", "refl_seq", "packet_size", "datagram_id")
_SEQ_PAIR, _SEQ_PAIR_AT = codec.field_struct(CMD_DTYPE, "send_seq", "refl_seq")
_STATE_QUALITY, _STATE_QUALITY_AT = codec.field_struct(MSR_DTYPE, "state", "quality")
_POWER_CONTROL, _POWER_CONTROL_AT = codec.field_struct(MSR_DTYPE, "power", "control")
_SAMPLE_TIME, _SAMPLE_TIME_AT = codec.field_struct(MSR_DTYPE, "desired_msr_sample_time")
_RX_BYTES = 4096  # larger datagrams arrive truncated and are dropped as wrong-size
_CART_IMP_FLAGS = int(FLAGS_FOR_CONTROL[ControlMode.CART_IMP])
_JNT_POS_FLAGS = int(FLAGS_FOR_CONTROL[ControlMode.POSITION])
_FLAGS_BY_CONTROL = [int(FLAGS_FOR_CONTROL.get(c, 0)) for c in ControlMode]
_FORCE_STOP_MODES = (LinkMode.HOLD, LinkMode.EXECUTE)
#: This many implausible measurements in a row make the link hold.
IMPLAUSIBLE_RUN = 10


class FriLink(LinkCommand, LinkSample):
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
        try:
            self.peer = PeerLock(resolve_host(config.krc_host), config.krc_port)
        except PeerConfigError as exc:
            raise LinkError(str(exc)) from None
        self._sock = self._open_socket(config)
        self.address = self._sock.getsockname()

        self._rx = bytearray(_RX_BYTES)
        self._rx_view = memoryview(self._rx)
        self._msr = np.ndarray((), MSR_DTYPE, buffer=self._rx)
        self._tx = bytearray(codec.CMD_SIZE)
        self._cmd = np.ndarray((), CMD_DTYPE, buffer=self._tx)
        self._cmd[...] = codec.new_command()
        self._anc_size = STAMP_ANCILLARY_BYTES if self._kernel_stamps else 0
        self._check = MeasurementCheck(
            self._rx, max_gap_cycles=max(1, round(self.limits.link_loss_timeout_s / FRI_MIN_CYCLE_S))
        )

        # views into the records, made once
        m, c = self._msr, self._cmd
        self._m_msr_cart = m["msr_cart_pos"]
        self._m_msr_jnt = m["msr_jnt_pos"]
        self._m_cmd_cart = m["cmd_cart_pos"]
        self._m_cmd_cart_off = m["cmd_cart_pos_fri_offset"]
        self._m_cmd_jnt = m["cmd_jnt_pos"]
        self._m_cmd_jnt_off = m["cmd_jnt_pos_fri_offset"]
        self._m_ext_ft = m["est_ext_tcp_ft"]
        self._c_cart_pos = c["cart_pos"]
        self._c_jnt_pos = c["jnt_pos"]
        self._c_tcp_ft = c["add_tcp_ft"]
        self._c_stiff = c["cart_stiffness"]
        self._c_damp = c["cart_damping"]
        self._c_flags = c["cmd_flags"]
        self._krl_int = c["krl_int"]

        self._init_sample_views()
        self._last_msr_cart = np.zeros(12)
        self._target = MotionTarget()
        self._setpoint = ContinuousSetpoint(self.limits, config.cycle_s)  # the only writer of cart_pos / jnt_pos
        self._hold = HoldSource(config.hold_stiffness, config.hold_damping)
        self._stop_hold = HoldSource(config.hold_stiffness, config.hold_damping)
        self._teach = TeachSource(config.teach_damping)
        self._execute = ExecuteSource(setpoint_ring, self.limits.watchdog_timeout_s) if setpoint_ring else None
        self._trajectory_state = TrajectoryState.IDLE
        self._joint_range_rad = self.limits.joint_range_rad
        self.joint_space = False  # the link wants joint position control (else Cartesian impedance)

        self.mode = LinkMode(config.initial_mode)
        self._need_anchor = True  # re-anchor hold / e-stop at the next measured pose
        self._commanding = False
        self.send_seq = 0
        self._last_arrival = 0.0
        self._implausible_run = 0
        self._unsynced_cycles = 0
        self.hold_reason = ""  # why the link last held or would not start, for the operator
        self.hold_reason_count = 0  # bumped with every new hold_reason
        # Trajectories play on the KRC's clock: measurement cycles counted by
        # sendSeqCount (lost ones included) times desiredMsrSampleTime. It is
        # the wall clock with a real KRC, and the simulated clock when a
        # lockstep emulator runs faster or slower than real time.
        self._krc_clock_s = 0.0
        self._wall_offset_s: float | None = None  # _wall_minus_mono_s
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
        self.answered_krc_seq = -1  # sendSeqCount of the last measurement answered (-1: none yet)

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
        # kernel arrival stamps: the latency counts the time a measurement waited for this process to wake up
        self._kernel_stamps = config.kernel_timestamps and enable_kernel_timestamps(sock)
        sock.settimeout(config.recv_timeout_s)
        return sock

    def close(self) -> None:
        self._sock.close()

    def fileno(self) -> int:
        return self._sock.fileno()

    # -- controls (between cycles) ---------------------------------------
    @property
    def commanding(self) -> bool:
        """True while the KRC is in CMD with drives on in the controller the link wants
        (Cartesian impedance, or joint position with ``joint_space``)."""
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

    def set_mode(self, mode: LinkMode, joint: bool = False) -> ControlResult:
        """MONITOR, HOLD or TEACH; ``joint``: HOLD in joint position control (the joints held
        where they are), which a joint trajectory needs. HOLD and TEACH without it: Cartesian
        impedance. A change of controller is a friStop / friStart (module docstring)."""
        if self.mode == LinkMode.STOPPED:
            return ControlResult.ESTOP_LATCHED
        if mode not in (LinkMode.MONITOR, LinkMode.HOLD, LinkMode.TEACH) or (joint and mode != LinkMode.HOLD):
            return ControlResult.BAD_MODE
        self._enter(LinkMode(mode))
        if mode != LinkMode.MONITOR and bool(joint) != self.joint_space:
            self.joint_space = bool(joint)
            self._commanding = False  # not in the wanted controller until a measurement says so
        return ControlResult.OK

    def start_trajectory(self, trajectory_id: int, cursor: int, count: int, now_s: float | None = None,
                         joint: bool = False) -> ControlResult:
        """Play a trajectory from the setpoint ring; ``now_s`` on the KRC clock (default: now);
        ``joint``: its points' jnt_pos in joint position control (the link must hold in joint
        space already: set_mode(HOLD, joint=True))."""
        if self.mode == LinkMode.STOPPED:
            return ControlResult.ESTOP_LATCHED
        if self._execute is None:
            return ControlResult.NO_SETPOINT_RING
        if bool(joint) != self.joint_space:
            return ControlResult.WRONG_CONTROL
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
        if not self.peer.admits(addr):
            self.stats.count_foreign(addr)
            self.check_link_loss(time.monotonic())
            return False
        now_mono = time.monotonic()
        stamp_real = kernel_stamp_s(anc) if anc else None
        if stamp_real is not None:
            # the kernel's wall-clock stamp on the monotonic clock: never after now, never before
            # the previous measurement's (datagrams arrive in order)
            arrival = max(self._last_arrival, min(now_mono, stamp_real - self._wall_minus_mono_s()))
        else:
            stamp_real = 0.0
            arrival = now_mono
        if nbytes != codec.MSR_SIZE:
            self.stats.count(Counter.MALFORMED_SIZE)
            self.check_link_loss(now_mono)
            return False
        krc_seq, _refl, size, datagram_id = _HEADER.unpack_from(self._rx, _HEADER_AT)
        if datagram_id != codec.MSR_DATAGRAM_ID or size != codec.MSR_SIZE:
            self.stats.count(Counter.MALFORMED_ID)
            self.check_link_loss(now_mono)
            return False
        reason = self._check.check()
        if reason == Implausible.SEQUENCE and self._check.gap == 0:
            # the measurement just answered, sent again (a lockstep emulator's probe, a
            # duplicated datagram): not a fault of the controller, and never answered twice
            self.stats.count(Counter.REPEATED)
            self.check_link_loss(now_mono)
            return False
        if reason:
            self._drop_implausible(reason, now_mono)
            return False
        self._check.accept()
        self._implausible_run = 0
        self.peer.lock(addr)
        self._answer(krc_seq, addr, arrival, stamp_real)
        return True

    def _wall_minus_mono_s(self) -> float:
        """time.time() - time.monotonic() from a reading bracketed within 20 us, else the last such
        one: a preemption between two clock reads would shift a converted stamp by its length (in
        lockstep, past the previous cycle's: host times then ran backwards in a recording)."""
        before = time.monotonic()
        wall = time.time()
        after = time.monotonic()
        if after - before < 20e-6 or self._wall_offset_s is None:
            self._wall_offset_s = wall - 0.5 * (before + after)
        return self._wall_offset_s

    def _drop_implausible(self, reason: Implausible, now_s: float) -> None:
        self.stats.count_implausible(reason)
        if reason == Implausible.SEQUENCE:
            gap = self._check.gap
            if gap == 0 or gap > 0x8000:
                self.stats.count(Counter.OUT_OF_ORDER)
        self._implausible_run += 1
        if self._implausible_run == IMPLAUSIBLE_RUN:
            self.stats.count(Counter.IMPLAUSIBLE_HOLDS)
            self._hold_on_setpoint(f"{IMPLAUSIBLE_RUN} implausible measurements in a row "
                                   f"(last: {IMPLAUSIBLE_TEXT[reason]}): holding")
        self.check_link_loss(now_s)

    def _set_hold_reason(self, text: str) -> None:
        self.hold_reason = text
        self.hold_reason_count += 1

    def _hold_on_setpoint(self, reason: str) -> None:
        """Hold the pose commanded now (not the measured one, which is suspect)."""
        self._set_hold_reason(reason)
        if self.mode in (LinkMode.TEACH, LinkMode.EXECUTE):
            self._abort_trajectory(TrajectoryState.ABORTED_IMPLAUSIBLE)
            self._enter(LinkMode.HOLD)
            self._hold.set_anchor(self._setpoint.pose)
            self._hold.set_joint_anchor(self._setpoint.joints)
            self._need_anchor = False

    def check_link_loss(self, now_s: float) -> bool:
        """Declare the link lost after link_loss_timeout_s without a measurement. Never while the
        appliance holds a lockstep emulator's clock: its waits stall the measurements on purpose
        (a stall there is the client's wall-clock failure, drivers/fri/client.py). A free-running
        lockstep link (the panel's) is judged like a real-time one."""
        if self.config.lockstep and self.config.hold_clock:
            return False
        if (
            not self.link_lost
            and self._last_arrival > 0.0
            and now_s - self._last_arrival > self.limits.link_loss_timeout_s
        ):
            self.link_lost = True
            self.stats.count(Counter.LINK_LOSSES)
            self._check.reset()  # the next measurement starts afresh
            if self.mode in MOTION_MODES:
                self._abort_trajectory(TrajectoryState.ABORTED_LINK_LOSS)
                self._resume_hold = True
        return self.link_lost

    def _answer(self, krc_seq: int, addr, arrival: float, stamp_real: float) -> None:
        lockstep_ft = self._ft is not None and self.config.lockstep
        if lockstep_ft:
            # The poll goes out first: the sensor answers while this cycle's answer is computed
            # (which never reads the sample), and the reply is awaited before the answer goes out.
            ft_poll_error = self._request_ft_lockstep()
        rx = self._rx
        cycles = self._check.gap
        if cycles > 1:
            self.stats.count(Counter.LOST_MEASUREMENTS, cycles - 1)
        self._krc_clock_s += cycles * _SAMPLE_TIME.unpack_from(rx, _SAMPLE_TIME_AT)[0]  # plausible: 1..100 ms
        state, quality = _STATE_QUALITY.unpack_from(rx, _STATE_QUALITY_AT)
        power, control = _POWER_CONTROL.unpack_from(rx, _POWER_CONTROL_AT)
        self.fri_state, self.quality, self.control, self.power = state, quality, control, power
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
        _SEQ_PAIR.pack_into(self._tx, _SEQ_PAIR_AT, self.send_seq, krc_seq)

        krc_follows = state == FriState.CMD and power != 0  # the KRC executes what we send
        commanding = krc_follows and control == (ControlMode.POSITION if self.joint_space else ControlMode.CART_IMP)
        if commanding != self._commanding:
            if not commanding and self.mode == LinkMode.EXECUTE:
                self._abort_trajectory(TrajectoryState.ABORTED_FRI)
                self._enter(LinkMode.HOLD)
            self._need_anchor = True
            self._commanding = commanding
        mode = self.mode
        # Not in TEACH: there the external force is the person guiding a compliant
        # arm that commands no force of its own.
        if commanding and mode in _FORCE_STOP_MODES and force_beyond_stop(self._m_ext_ft, self.limits):
            self._enter(LinkMode.STOPPED)
            self.stats.count(Counter.ESTOPS)
            self._sticky_flags = SafetyFlag.FORCE_LIMIT_STOP
            mode = LinkMode.STOPPED

        setpoint = self._setpoint
        setpoint.observe(self._m_cmd_cart, self._m_cmd_cart_off, self._m_cmd_jnt, self._m_cmd_jnt_off)
        if commanding and mode != LinkMode.MONITOR and self.joint_space:
            flags |= self._command_joints(mode, self._krc_clock_s)
            self._c_flags[...] = _JNT_POS_FLAGS
        elif commanding and mode != LinkMode.MONITOR:
            flags |= self._command_motion(mode, self._krc_clock_s)
            self._c_flags[...] = _CART_IMP_FLAGS
        else:
            flags |= self._mirror(mode, krc_follows)
            self._c_flags[...] = _FLAGS_BY_CONTROL[control]  # control is a plausible enum value
        self._c_cart_pos[...] = setpoint.pose
        self._c_jnt_pos[...] = setpoint.joints
        self._handshake(mode, state, quality, control)
        ft_sample = None
        if lockstep_ft and not ft_poll_error:
            ft_sample = self._collect_ft_lockstep(arrival)
        try:
            self._sock.sendto(self._tx, addr)
        except OSError:
            self.stats.count(Counter.SEND_ERRORS)
        self.answered_krc_seq = krc_seq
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

    @property
    def krc_clock_s(self) -> float:
        """The KRC's clock (s): measurement cycles counted (lost ones included) times the cycle."""
        return self._krc_clock_s

    @property
    def krc_cycle_s(self) -> float:
        """The cycle the last measurement states (desiredMsrSampleTime, s; 0 before the first)."""
        return float(_SAMPLE_TIME.unpack_from(self._rx, _SAMPLE_TIME_AT)[0]) if self.cycle else 0.0

    @property
    def starved(self) -> bool:
        """A trajectory runs whose next setpoint is not in the ring yet (lockstep waits for it)."""
        ex = self._execute
        return (self.mode == LinkMode.EXECUTE and ex is not None and ex.state == ExecuteState.RUNNING
                and ex.index + 1 < ex.count and ex.cursor + 1 >= ex.ring.write_count)


# The link's settings and its controls' results have their own modules (link_config.py, link_results.py);
# their users import them from here as before.
__all__ = ["CONTROL_RESULT_TEXT", "IMPLAUSIBLE_RUN", "LOCKSTEP_FT_TIMEOUT_S", "ControlResult", "FriLink", "LinkConfig",
           "LinkError", "TrajectoryState"]
