"""The emulator process: the emulated KRC on a UDP socket, the ATI sensor on a
socketcand CAN bus, the lab balance on a pseudo-terminal, plus its control channel.

    python -m sim.emulator --remote HOST:PORT [--cycle-ms 1] [--scene NAME]
                           [--lockstep] [--control-port P] [--duration S]
                           [--black-box --board A [--board-seed N] [--board-state FILE]] ...

Black box (``--black-box``): only what a lab has, FRI over UDP, the F/T
sensor on the CAN bus and the balance's serial line; no control channel. The
planing scene's board is clamped on the bench (sim/planing_emulation.py
``clamp``): a stroke begins whenever the sole touches it, and its chips go to
the balance's tray. Nothing tells the client where the board lies.

Real time (default): one measurement per cycle on a wall-clock schedule
(coarse wait in select() until ``spin_s`` before the tick, then a spin on
perf_counter); right after each send the physics steps with the newest
command, so the step never delays a send and every command takes effect one
cycle after it arrived. Received datagrams carry kernel arrival stamps, so
latency grading is not skewed by the step. Real-time runs are timing-dependent
by nature: which cycle a command, an F/T poll or a control request lands in
depends on the host's scheduling.

Lockstep: emulator time is the only clock of everything the emulator
computes. The cycle is pipelined like the real-time one: right after
measurement k goes out the physics steps to k+1 with the newest command (the
answer to k-1), while the remote computes its answer to k, which takes
effect one cycle after it arrived; the step reads no socket, so the pairing
is fixed. Measurement k+1 goes out as soon as the answer to k arrived, and
not before: however long the remote takes (a link
holding the clock while the appliance decides, a loaded host), the emulator
waits without a timeout, steps nothing and counts no miss; the link quality
is graded on the emulator's clock (every answer arrives "at once"). A
measurement that found nobody listening (ICMP port unreachable, reported
through IP_RECVERR: the link not up yet, or restarting) is sent again after
``LOCKSTEP_RESEND_S``, still for the same cycle. So the sequence of states is
fixed by the commands alone: the physics, the F/T sample a poll gets (the
sensor thread answers with the wrench of the measurement the link last got,
since the lockstep link polls before it answers), the hand's programme, the
cutting model (its draws seeded per stroke) and the scale (one settled
reading per load) do not depend on wall-clock time. Only with fault
injection on (a lossy or delaying path) does a lockstep cycle end after
``lockstep_timeout_s`` without an answer (counted in ``lockstep_timeouts``).

The loop is single-threaded: FRI commands, delayed datagrams of the fault
paths and control-channel requests are all served from one select() between
sends. ``EmulatorProcess`` runs it in a process of its own for the appliance.
"""
from __future__ import annotations

import argparse
import gc
import json
import multiprocessing
import select
import socket
import sys
import time
from dataclasses import asdict, dataclass, field
from time import perf_counter
from typing import Any, Callable

import numpy as np

from drivers.fri.codec import FriState
from drivers.fri.udp import STAMP_ANCILLARY_BYTES, enable_kernel_timestamps, kernel_stamp_s, parse_host_port
from runtime.lifecycle import end_with_parent, single_threaded_children
from sim.demonstrator import EmulatedHand
from sim.control import DEFAULT_CONTROL_PORT, LOOPBACK, ControlRequestError, ControlServer, EmulatorControlError
from sim.faults import FaultConfig, FaultConfigError, FaultyPath
from sim.krc import Krc, KrcConfig, KrcConfigError
from sim.planing_emulation import PLANING_OPS, PlaningEmulation, handle_planing_request

# What a black box's operator port serves: a person's hands on the plane (sim/demonstrator.py EmulatedHand).
OPERATOR_OPS = ("ping", "hand_set", "hand_programme", "hand_state", "push", "clear_push")

DEFAULT_REMOTE = ("127.0.0.1", 49938)
SCENES = ("planing", "bare")
_TIMING_SAMPLES = 1 << 16
_STOP_CHECK_EVERY = 64
_FT_SWITCH_INTERVAL_S = 0.0001
#: Linux IP_RECVERR: ICMP errors of unconnected UDP sends are reported on the
#: socket (ECONNREFUSED on the next receive) instead of being dropped.
_IP_RECVERR = 11
LOCKSTEP_RESEND_S = 0.02  # a lockstep measurement nobody received goes out again after this long
_LOCKSTEP_STOP_CHECK_S = 0.1  # a lockstep wait for an answer looks at the stop request this often


class EmulatorError(RuntimeError):
    """The emulator cannot start or run (bad setting, socket, physics)."""


@dataclass(frozen=True)
class EmulatorConfig:
    """Settings of one emulator run (times in seconds unless named _ms)."""

    remote: tuple[str, int] = DEFAULT_REMOTE
    local_port: int = 0  # the KRC's own UDP port on 127.0.0.1 (0: any free)
    cycle_ms: float = 1.0
    scene: str = "planing"
    lockstep: bool = False
    lockstep_timeout_s: float = 0.05  # only with fault injection on: a lost datagram must not stall the cycle
    # poll for the answer this long before sleeping in select(); 0: a shared host needs the core more
    # than the answer needs the microseconds a wake-up costs (bench/bench_emulator.py, CPU factor)
    lockstep_spin_s: float = 0.0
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
        if not self.lockstep_timeout_s > 0:
            raise EmulatorError("lockstep timeout must be positive")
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


def _tighten_timer_slack() -> bool:
    """Ask Linux for 1 us timer slack (default 50 us) so select() wakes on time."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        import ctypes

        pr_set_timerslack = 29
        return ctypes.CDLL(None).prctl(pr_set_timerslack, 1000, 0, 0, 0) == 0
    except (OSError, AttributeError):
        return False


def default_physics(scene: str):
    """The project's MuJoCo arm (sim/arm_physics.py) for ``scene``."""
    try:
        from sim.arm_physics import ArmPhysics
    except ImportError as exc:
        raise EmulatorError(f"the MuJoCo arm physics (sim.arm_physics) is not available: {exc}") from None
    return ArmPhysics(scene=scene, timestep_s=0.001)


class _TimingRing:
    """Preallocated ring of the last samples of one duration (seconds)."""

    def __init__(self) -> None:
        self.values = np.zeros(_TIMING_SAMPLES)
        self.count = 0

    def add(self, value_s: float) -> None:
        self.values[self.count % _TIMING_SAMPLES] = value_s
        self.count += 1

    def summary_us(self) -> dict:
        n = min(self.count, _TIMING_SAMPLES)
        if n == 0:
            return {"samples": 0}
        us = self.values[:n] * 1e6
        p50, p99, p999 = np.percentile(us, [50, 99, 99.9])
        return {"samples": self.count, "p50_us": float(p50), "p99_us": float(p99), "p999_us": float(p999), "max_us": float(us.max())}


def _vector(value, n: int, name: str) -> list[float]:
    try:
        out = [float(v) for v in value]
    except TypeError:
        raise ControlRequestError(f"{name} must be a list of {n} numbers") from None
    if len(out) != n:
        raise ControlRequestError(f"{name} must have {n} values, got {len(out)}")
    return out


def _start_ft_device(config: EmulatorConfig, wrench_source, clock):
    from sim.ati_device import EmulatedNetCanOem
    from sim.socketcand_server import SocketcandServer

    from drivers.ati.mini45 import MINI45_CALIBRATIONS

    device = EmulatedNetCanOem(None, wrench_source, seed=config.ft_seed, clock=clock,
                               rated_range=MINI45_CALIBRATIONS[config.ft_calibration])
    return SocketcandServer(device.handle, port=config.ft_port).start()


class Emulator:
    """One emulated KRC bound to 127.0.0.1; ``run()`` until stopped."""

    def __init__(self, config: EmulatorConfig, physics=None):
        self.config = config
        self.cycle_s = config.cycle_ms / 1000.0
        self.physics = physics if physics is not None else default_physics(config.scene)
        self.krc = Krc(self.physics, config.krc_config())
        self.remote = (config.remote[0], int(config.remote[1]))
        self.msr_path = FaultyPath(config.msr_faults)
        self.cmd_path = FaultyPath(config.cmd_faults)
        self.fri_sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self.fri_sock.bind((LOOPBACK, config.local_port))
        except OSError as exc:
            self.fri_sock.close()
            raise EmulatorError(f"cannot bind the KRC socket to {LOOPBACK}:{config.local_port}: {exc}") from None
        self.fri_sock.setblocking(False)
        # kernel arrival stamps: the grading sees when an answer arrived, not when this process read it
        self.kernel_timestamps = enable_kernel_timestamps(self.fri_sock)
        self._ancbufsize = STAMP_ANCILLARY_BYTES
        if config.lockstep:
            # a measurement sent before the link listens must be sent again (same cycle)
            self.fri_sock.setsockopt(socket.IPPROTO_IP, _IP_RECVERR, 1)
        self._refused = False  # lockstep: the last measurement found no listener
        self._sent_sim_s = 0.0  # lockstep: the emulator time of the last measurement sent (its clock for grading)
        self._wall_minus_perf_s = time.time() - perf_counter()
        self.control = None
        self._operator_only = config.control_port is None and config.operator_port is not None
        if config.control_port is not None or self._operator_only:
            try:
                self.control = ControlServer(config.control_port if not self._operator_only else config.operator_port)
            except Exception:
                self.fri_sock.close()
                raise
        self._ft_truth = self.physics.sensor_wrench() if config.ft_port is not None else None
        self._ft_next = self._ft_truth  # the wrench of the measurement about to be sent
        self.ft_server = None
        if config.ft_port is not None:
            try:
                # The sensor warms up on the emulator's clock, like everything it computes; in
                # lockstep on the time of the measurement its poll belongs to (the sensor's thread
                # must not see the next cycle's step half done).
                self.ft_server = _start_ft_device(config, lambda: self._ft_truth, self._ft_clock_s)
            except Exception:
                self.fri_sock.close()
                if self.control:
                    self.control.close()
                raise
        self.balance = None  # sim.planing.balance.MtSicsBalance
        self.planing = None  # sim.planing_emulation.PlaningEmulation, made on the first planing request
        try:
            if config.balance:
                from sim.planing.balance import BalancePan, MtSicsBalance

                self.balance = MtSicsBalance(BalancePan(seed=config.balance_seed)).start()
            if config.black_box and config.scene == "planing":
                self.planing = self._planing_emulation()
                self.planing.clamp(config.board, config.board_seed, config.board_state_path)
        except Exception as exc:
            self.close()
            if isinstance(exc, (OSError, ValueError)):
                raise EmulatorError(f"cannot set up the bench: {exc}") from None
            raise
        self._fds = [self.fri_sock] + ([self.control.sock] if self.control else [])
        self._rxbuf = bytearray(4096)
        self._rxview = memoryview(self._rxbuf)
        self.send_jitter = _TimingRing()
        self.step_time = _TimingRing()
        self.overruns = 0
        self.lockstep_timeouts = 0
        self.send_errors = 0
        self.sent = 0
        self._stop_requested = False
        self.wall_time_s = 0.0
        self.hand = None  # sim.demonstrator.EmulatedHand, made on the first hand_set

    def _answered_through(self, seq: int) -> bool:
        """Whether a control request sent after its FRI link answered measurement ``seq`` may be
        served (sim/control.py, after_seq): in lockstep once that answer has arrived, so the
        request finds the emulator at the same point of its cycle whichever socket it came on
        first; in real time at once (timing-dependent by nature)."""
        return not self.config.lockstep or self.krc.answered_through(seq)

    def _ft_clock_s(self) -> float:
        return self._sent_sim_s if self.config.lockstep else self.krc.sim_time_s

    # ----- addresses -------------------------------------------------------

    @property
    def fri_address(self) -> tuple[str, int]:
        """The KRC's own UDP address (where the remote's answers go)."""
        return self.fri_sock.getsockname()

    @property
    def control_address(self) -> tuple[str, int] | None:
        return self.control.address if self.control else None

    @property
    def scale_device(self) -> str | None:
        """The emulated balance's serial device (a pseudo-terminal), e.g. /dev/pts/7."""
        return self.balance.device_path if self.balance else None

    def _planing_emulation(self) -> PlaningEmulation:
        return PlaningEmulation(self.physics, pan=self.balance.pan if self.balance else None)

    @property
    def ft_address(self) -> tuple[str, int] | None:
        """The emulated F/T sensor's socketcand server (python-can interface "socketcand")."""
        return (LOOPBACK, self.ft_server.port) if self.ft_server else None

    def request_stop(self) -> None:
        self._stop_requested = True

    # ----- datagram paths --------------------------------------------------

    def _send_now(self, data: bytes) -> None:
        try:
            self.fri_sock.sendto(data, self.remote)
            self.sent += 1
        except OSError:
            self.send_errors += 1

    def _send_measurement(self, wire: bytes, now_s: float) -> None:
        if self.msr_path.active:
            self.msr_path.submit(wire, now_s)
            self.msr_path.release(now_s, self._send_now)
        else:
            self._send_now(wire)

    def _deliver_command(self, data: bytes) -> None:
        self.krc.on_datagram(data, self._sent_sim_s if self.config.lockstep else perf_counter())

    def _arrival_s(self, ancdata) -> float:
        """A datagram's arrival on the perf_counter clock (kernel stamp if any)."""
        stamp_s = kernel_stamp_s(ancdata)
        return perf_counter() if stamp_s is None else stamp_s - self._wall_minus_perf_s

    def _drain_fri(self) -> None:
        krc, cmd_path, view = self.krc, self.cmd_path, self._rxview
        buffers = [self._rxbuf]
        lockstep = self.config.lockstep
        while True:
            try:
                n, ancdata, _, _ = self.fri_sock.recvmsg_into(buffers, self._ancbufsize)
            except (BlockingIOError, InterruptedError):
                return
            except ConnectionRefusedError:
                if lockstep:
                    self._refused = True
                    self._drain_error_queue()
                return
            except OSError:
                return  # e.g. an ICMP error report; the next cycle carries on
            now = self._arrival_s(ancdata) if ancdata else perf_counter()
            if cmd_path.active:
                cmd_path.submit(bytes(view[:n]), now)
                cmd_path.release(now, self._deliver_command)
            else:
                krc.on_datagram(view[:n], self._sent_sim_s if lockstep else now)

    def _drain_error_queue(self) -> None:
        """Read the ICMP reports IP_RECVERR queued (they count against the receive buffer)."""
        while True:
            try:
                self.fri_sock.recvmsg(64, 512, socket.MSG_ERRQUEUE)
            except OSError:
                return

    def _release_due(self, now_s: float) -> None:
        if self.msr_path.active or self.msr_path.next_release_s() is not None:
            self.msr_path.release(now_s, self._send_now)
        if self.cmd_path.active or self.cmd_path.next_release_s() is not None:
            self.cmd_path.release(now_s, self._deliver_command)

    def _next_wake(self, deadline_s: float) -> float:
        for path in (self.msr_path, self.cmd_path):
            due = path.next_release_s()
            if due is not None and due < deadline_s:
                deadline_s = due
        return deadline_s

    def _service_until(self, deadline_s: float, answered_seq: int | None = None) -> None:
        """Serve sockets and fault queues until ``deadline_s`` (or the answer to measurement ``answered_seq``)."""
        krc = self.krc
        while True:
            now = perf_counter()
            self._release_due(now)
            if (answered_seq is not None and krc.answered(answered_seq)) or now >= deadline_s:
                return
            timeout = self._next_wake(deadline_s) - now
            if timeout <= 0:
                continue
            readable, _, _ = select.select(self._fds, (), (), timeout)
            if self.fri_sock in readable:
                self._drain_fri()
                if answered_seq is not None and krc.answered(answered_seq):
                    # Lockstep: a control request waiting beside the answer is served after
                    # the next step, like one that came a moment later (see _run_lockstep).
                    return
            if len(readable) > 1 or (readable and readable[0] is not self.fri_sock):
                self.control.poll(self._handle_control, self._answered_through)

    # ----- loops -----------------------------------------------------------

    def run(self, should_stop: Callable[[], bool] | None = None) -> None:
        """Run until ``should_stop()`` is true (checked every 64 cycles), a
        control-channel shutdown, or ``duration_s``."""
        self.krc.fri_open()
        self.timer_slack_set = _tighten_timer_slack()
        switch_interval = sys.getswitchinterval()
        if self.ft_server is not None:
            # The F/T server thread needs the GIL within a fraction of a
            # cycle; this loop only drops it briefly in syscalls and would
            # keep it for the default 5 ms switch interval.
            sys.setswitchinterval(_FT_SWITCH_INTERVAL_S)
        gc.collect()
        gc.freeze()  # setup objects out of the collector's way in the cycle
        start = perf_counter()
        end = start + self.config.duration_s if self.config.duration_s else float("inf")

        def stop() -> bool:
            return self._stop_requested or perf_counter() >= end or (should_stop is not None and should_stop())

        try:
            if self.config.lockstep:
                self._run_lockstep(stop)
            else:
                self._run_realtime(stop)
        finally:
            self.wall_time_s = perf_counter() - start
            sys.setswitchinterval(switch_interval)
            gc.unfreeze()

    def _advance(self) -> bytes:
        lockstep = self.config.lockstep
        if not lockstep:
            # Answers that arrived while this process was not scheduled are still
            # in the socket: take them (with their kernel arrival stamps) before
            # the grading settles overdue measurements, or they count as misses.
            # (Lockstep reads nothing here: the step must use the answer it is due.)
            self._drain_fri()
        t0 = perf_counter()
        hand, planing = self.hand, self.planing
        if hand is not None and hand.engaged:
            hand.before_cycle()  # the demonstrator's pushes for this cycle's physics steps
        if planing is not None and planing.active:
            planing.before_cycle()  # the blade's forces for this cycle's physics steps
        wire = self.krc.advance(self._sent_sim_s if lockstep else t0)
        if self._ft_truth is not None:
            # A fresh array each cycle: the sensor's server thread reads it
            # while the next step runs, and never sees a half-written one.
            # Lockstep: the wrench of this measurement, served once it is sent.
            self._ft_next = self.physics.sensor_wrench()
            if not lockstep:
                self._ft_truth = self._ft_next
        self.step_time.add(perf_counter() - t0)
        return wire

    def _run_realtime(self, stop: Callable[[], bool]) -> None:
        # Send on the tick, then step at once with the newest command (the
        # answer to the previous measurement): the step never sits between a
        # tick and its send, and answers arriving during the step keep their
        # kernel arrival stamps. Commands take effect one cycle after they
        # arrive, every cycle alike.
        cycle, spin, krc = self.cycle_s, self.config.spin_s, self.krc
        wire = self._advance()
        tick = perf_counter() + cycle
        n = 0
        while not (n % _STOP_CHECK_EVERY == 0 and stop()):
            n += 1
            self._service_until(tick - spin)
            now = perf_counter()
            while now < tick:
                now = perf_counter()
            if krc.state != FriState.OFF:
                self._send_measurement(wire, now)
                krc.on_sent(now)
            self.send_jitter.add(now - tick)
            self._wall_minus_perf_s = time.time() - perf_counter()
            wire = self._advance()
            tick += cycle
            late = perf_counter() - tick
            if late > 0:
                self.overruns += 1
                if late > cycle:
                    tick += late  # resynchronise rather than send a burst

    def _run_lockstep(self, stop: Callable[[], bool]) -> None:
        # Pipelined like the real-time cycle: right after measurement k is sent the
        # physics steps to k+1 with the newest command (the answer to k-1) while the
        # remote computes its answer to k, which takes effect one cycle after it
        # arrived. The pairing is fixed (the step reads no socket), so it is the
        # same however the processes are scheduled, and the two run in parallel.
        krc, spin = self.krc, self.config.lockstep_spin_s
        control = self.control
        wire = self._advance()
        n = 0
        while n % _STOP_CHECK_EVERY != 0 or not stop():
            n += 1
            now = perf_counter()
            seq = krc.send_seq
            self._sent_sim_s = krc.sim_time_s
            self._ft_truth = self._ft_next  # a poll now belongs to the measurement going out
            self._send_measurement(wire, now)
            krc.on_sent(self._sent_sim_s)
            self._wall_minus_perf_s = time.time() - perf_counter()
            sent = wire
            wire = self._advance()
            if control is not None:
                # Control requests are served only here and while waiting for the answer,
                # i.e. after the step, never between an answer and the next step. One that
                # names the last measurement its link answered (after_seq, sim/control.py)
                # waits until that answer is in: the answer and the request come on different
                # sockets, so either may be read first, and the request is then served here,
                # in the cycle after that answer, whichever it was. A prompt answer returns
                # before select() sees the control socket: one non-blocking recvfrom per
                # cycle, so requests never wait.
                control.poll(self._handle_control, self._answered_through)
            self._spin_for_answer(seq, now + spin)
            if not krc.answered(seq) and not self._wait_for_answer(sent, seq, now, stop):
                if stop():
                    return
                self.lockstep_timeouts += 1  # fault injection lost a datagram: the cycle goes on

    def _wait_for_answer(self, wire: bytes, seq: int, sent_s: float, stop: Callable[[], bool]) -> bool:
        """Serve the sockets until the answer to the measurement sent at ``sent_s`` arrives; False
        on a stop request or, with fault injection on, after ``lockstep_timeout_s``. A
        measurement nobody received is sent again (same cycle)."""
        krc = self.krc
        while True:
            now = perf_counter()
            faults = self.msr_path.active or self.cmd_path.active
            if faults:
                deadline = sent_s + self.config.lockstep_timeout_s
                if now >= deadline:
                    return False
            else:
                deadline = now + (LOCKSTEP_RESEND_S if self._refused else _LOCKSTEP_STOP_CHECK_S)
            self._service_until(deadline, answered_seq=seq)
            if krc.answered(seq):
                return True
            if not faults and stop():
                return False
            if self._refused and perf_counter() >= deadline:
                self._refused = False
                self._send_measurement(wire, perf_counter())

    def _spin_for_answer(self, seq: int, until_s: float) -> None:
        """Poll the socket without sleeping: a prompt answer then costs no wake-up."""
        krc = self.krc
        while not krc.answered(seq) and perf_counter() < until_s:
            self._drain_fri()

    # ----- control channel -------------------------------------------------

    def truth(self) -> dict:
        """The true simulated state and the KRC's state."""
        p, krc = self.physics, self.krc
        return {
            "q_rad": np.asarray(p.q_rad, dtype=float).tolist(),
            "tcp_pose": np.asarray(p.tcp_pose(), dtype=float).tolist(),
            "contact_normal_force_n": float(p.contact_normal_force_n()),
            "sensor_wrench": np.asarray(p.sensor_wrench(), dtype=float).tolist(),
            "state": krc.state.name,
            "quality": krc.quality.name,
            "control": krc.control.name,
            "error": int(krc.error),
            "warning": int(krc.warning),
            "power_on": krc.power_on,
            "sim_time_s": krc.sim_time_s,
        }

    def stats(self) -> dict:
        """Counters and timing of this run (durations in microseconds)."""
        s = self.krc.grader.stats
        wall = self.wall_time_s or 0.0
        return {
            "cycles": self.krc.counters.cycles,
            "sent": self.sent,
            "send_errors": self.send_errors,
            "overruns": self.overruns,
            "lockstep_timeouts": self.lockstep_timeouts,
            "send_jitter": self.send_jitter.summary_us(),
            "step_time": self.step_time.summary_us(),
            "krc": asdict(self.krc.counters),
            "link": {
                "quality": s.quality.name,
                "answer_rate": s.answer_rate,
                "latency_us": s.latency_s * 1e6,
                "jitter_us": s.jitter_s * 1e6,
                "miss_rate": s.miss_rate,
                "miss_counter": s.miss_counter,
            },
            "state": self.krc.state.name,
            "msr_faults": asdict(self.msr_path.counters),
            "cmd_faults": asdict(self.cmd_path.counters),
            "sim_time_s": self.krc.sim_time_s,
            "wall_time_s": wall,
        }

    def _hand_state(self) -> dict:
        p = self.physics
        return {
            "sim_time_s": self.krc.sim_time_s,
            "tcp_pose": np.asarray(p.tcp_pose(), dtype=float).tolist(),
            "contact_normal_force_n": float(p.contact_normal_force_n()),
            "programme": self.hand.programme_state() if self.hand is not None else None,
        }

    def set_faults(self, path: str, config: FaultConfig) -> None:
        """Set fault injection on the "msr", "cmd" or "both" paths."""
        if path not in ("msr", "cmd", "both"):
            raise FaultConfigError(f'fault path must be "msr", "cmd" or "both", got {path!r}')
        if path in ("msr", "both"):
            self.msr_path.configure(config)
        if path in ("cmd", "both"):
            self.cmd_path.configure(config)

    def _handle_control(self, req: dict) -> Any:
        op = req["op"]
        if self._operator_only and op not in OPERATOR_OPS:
            raise ControlRequestError(f"the operator's hands do {', '.join(OPERATOR_OPS)} only, not {op!r}")
        if op == "ping":
            return {"fri_port": self.fri_address[1], "remote": list(self.remote), "lockstep": self.config.lockstep}
        if op == "push":
            if not isinstance(req.get("site"), str):
                raise ControlRequestError('push needs a string "site"')
            force = _vector(req.get("force_n", (0, 0, 0)), 3, "force_n")
            torque = _vector(req.get("torque_nm", (0, 0, 0)), 3, "torque_nm")
            self.physics.apply_external_wrench(req["site"], np.array(force), np.array(torque))
            return None
        if op == "clear_push":
            self.physics.clear_external_wrench()
            return None
        if op in ("hand_set", "hand_programme"):  # the virtual demonstrator's hand (sim/demonstrator.py)
            if self.hand is None:
                self.hand = EmulatedHand(self.physics)
            if op == "hand_set":
                self.hand.set(req)
            else:
                self.hand.run_programme(req)
            return self._hand_state()
        if op == "hand_state":
            return self._hand_state()
        if op == "truth":
            return self.truth()
        if op == "set_fault":
            settings = {k: v for k, v in req.items() if k not in ("id", "op", "path")}
            config = FaultConfig.from_dict(settings)
            self.set_faults(req.get("path", "both"), config)
            return config.to_dict()
        if op == "set_power":
            self.krc.set_power(bool(req.get("on", True)))
            return None
        if op == "stats":
            return self.stats()
        if op == "shutdown":
            self._stop_requested = True
            return None
        if op in PLANING_OPS:
            if self.planing is None:
                self.planing = self._planing_emulation()
            return handle_planing_request(self.planing, op, req)
        raise ControlRequestError(
            f"unknown op {op!r}; known: ping, push, clear_push, hand_set, hand_programme, hand_state, truth, set_fault, "
            "set_power, stats, shutdown, "
            + ", ".join(PLANING_OPS)
        )

    def close(self) -> None:
        self.fri_sock.close()
        if self.control:
            self.control.close()
        if getattr(self, "ft_server", None):
            self.ft_server.stop()
        if getattr(self, "balance", None):
            self.balance.stop()
        if getattr(self, "planing", None):
            self.planing.flush()

    def __enter__(self) -> "Emulator":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


# ----- its own process -------------------------------------------------------


def _process_main(config: EmulatorConfig, physics_factory, conn, stop_event) -> None:
    end_with_parent()
    try:
        physics = physics_factory() if physics_factory is not None else None
        emulator = Emulator(config, physics)
    except Exception as exc:  # reported to the parent, which raises it with this message
        conn.send(("error", f"{type(exc).__name__}: {exc}"))
        conn.close()
        return
    with emulator:
        conn.send(("ready", emulator.fri_address, emulator.control_address, emulator.ft_address,
                   emulator.scale_device))
        try:
            emulator.run(stop_event.is_set)
        except KeyboardInterrupt:
            pass
        conn.send(("stats", emulator.stats()))
        conn.close()


class EmulatorProcess:
    """The emulator in a process of its own (what ``appliance serve`` starts).

    ``physics_factory`` (a picklable zero-argument callable under "spawn")
    replaces the default ArmPhysics(scene); tests pass "fork" to use a local
    stand-in.
    """

    def __init__(self, config: EmulatorConfig, physics_factory: Callable[[], Any] | None = None, start_method: str = "spawn"):
        self.config = config
        ctx = multiprocessing.get_context(start_method)
        self._stop = ctx.Event()
        self._conn, child_conn = ctx.Pipe(duplex=False)
        self._process = ctx.Process(
            target=_process_main, args=(config, physics_factory, child_conn, self._stop), name="emulator", daemon=True
        )
        self._child_conn = child_conn
        self.fri_address: tuple[str, int] | None = None
        self.control_address: tuple[str, int] | None = None
        self.ft_address: tuple[str, int] | None = None
        self.scale_device: str | None = None
        self.final_stats: dict | None = None

    def start(self, timeout_s: float = 30.0) -> "EmulatorProcess":
        """Start and wait until the sockets are bound; raises EmulatorError."""
        with single_threaded_children():
            self._process.start()
        self._child_conn.close()
        if not self._conn.poll(timeout_s):
            self._process.kill()
            raise EmulatorError(f"the emulator process did not come up within {timeout_s:g} s")
        try:
            message = self._conn.recv()
        except EOFError:
            raise EmulatorError(f"the emulator process died on start (exit code {self._process.exitcode})") from None
        if message[0] == "error":
            self._process.join(5)
            raise EmulatorError(f"the emulator failed to start: {message[1]}")
        _, self.fri_address, self.control_address, self.ft_address, self.scale_device = message
        return self

    @property
    def alive(self) -> bool:
        return self._process.is_alive()

    def stop(self, timeout_s: float = 5.0) -> int | None:
        """Stop cleanly (kill after ``timeout_s``); returns the exit code."""
        self._stop.set()
        if self._conn.poll(timeout_s):
            try:
                message = self._conn.recv()
                if message[0] == "stats":
                    self.final_stats = message[1]
            except EOFError:
                pass
        self._process.join(timeout_s)
        if self._process.is_alive():
            self._process.kill()
            self._process.join(1.0)
        return self._process.exitcode

    def __enter__(self) -> "EmulatorProcess":
        return self.start() if self.fri_address is None else self

    def __exit__(self, *exc) -> None:
        self.stop()


# ----- command line ----------------------------------------------------------


def add_emulator_arguments(parser: argparse.ArgumentParser) -> None:
    """The emulator's options (shared by `python -m sim.emulator` and `appliance emulator`)."""
    parser.add_argument("--remote", type=parse_host_port, default=DEFAULT_REMOTE, metavar="HOST:PORT",
                        help="the FRI remote to send measurements to (default 127.0.0.1:49938)")
    parser.add_argument("--local-port", type=int, default=0, metavar="P",
                        help="the KRC's own UDP port on 127.0.0.1 (default: any free)")
    parser.add_argument("--cycle-ms", type=float, default=1.0, help="FRI cycle, 1..100 ms (default 1)")
    parser.add_argument("--scene", choices=SCENES, default="planing", help="MuJoCo scene (default planing)")
    parser.add_argument("--lockstep", action="store_true",
                        help="send the next measurement as soon as the command arrives (faster than real time)")
    parser.add_argument("--lockstep-timeout-ms", type=float, default=50.0,
                        help="in lockstep, send the next measurement after this long without an answer (default 50)")
    parser.add_argument("--control-port", type=int, default=DEFAULT_CONTROL_PORT, metavar="P",
                        help=f"JSON control channel on 127.0.0.1 (default {DEFAULT_CONTROL_PORT}; 0: any free; -1: off)")
    parser.add_argument("--ft-port", type=int, default=29536, metavar="P",
                        help="emulated ATI F/T sensor: socketcand server on 127.0.0.1 (default 29536; 0: any free; -1: off)")
    parser.add_argument("--black-box", action="store_true",
                        help="only what a lab has (FRI, the CAN bus, the balance's serial line): no control channel; "
                             "the board is clamped on the bench and planed by whatever touches it")
    parser.add_argument("--operator-port", type=int, default=-1, metavar="P",
                        help="black box: the lab operator's hands (hand_set, hand_state, push) on 127.0.0.1:P, for "
                             "tests that guide the arm in teach mode (0: any free; default -1: off)")
    parser.add_argument("--board", default="A", help="black box: the board preset clamped on the bench (default A)")
    parser.add_argument("--board-seed", type=int, default=0, help="black box: the board's grain seed (default 0)")
    parser.add_argument("--board-state", default=None, metavar="FILE",
                        help="black box: load the board's surface from FILE if it exists, save it after every stroke")
    parser.add_argument("--no-balance", action="store_true", help="do not serve the lab balance (MT-SICS, a pty)")
    parser.add_argument("--duration", type=float, default=None, metavar="S", help="stop after S seconds")
    parser.add_argument("--stats-json", default=None, metavar="FILE", help="write the run's statistics here at exit")
    for path, what in (("msr", "measurement (KRC -> remote)"), ("cmd", "command (remote -> KRC)")):
        group = parser.add_argument_group(f"faults on the {what} path")
        group.add_argument(f"--{path}-loss-pct", type=float, default=0.0)
        group.add_argument(f"--{path}-delay-ms", type=float, default=0.0)
        group.add_argument(f"--{path}-delay-jitter-ms", type=float, default=0.0)
        group.add_argument(f"--{path}-duplicate-pct", type=float, default=0.0)
        group.add_argument(f"--{path}-reorder-pct", type=float, default=0.0)
    parser.add_argument("--fault-seed", type=int, default=0, help="seed of the fault injection (default 0)")


def config_from_args(args: argparse.Namespace) -> EmulatorConfig:
    """EmulatorConfig from parsed add_emulator_arguments options; raises EmulatorError."""

    def faults(path: str, seed: int) -> FaultConfig:
        return FaultConfig(
            loss_pct=getattr(args, f"{path}_loss_pct"),
            delay_ms=getattr(args, f"{path}_delay_ms"),
            delay_jitter_ms=getattr(args, f"{path}_delay_jitter_ms"),
            duplicate_pct=getattr(args, f"{path}_duplicate_pct"),
            reorder_pct=getattr(args, f"{path}_reorder_pct"),
            seed=seed,
        )

    try:
        config = EmulatorConfig(
            remote=tuple(args.remote),
            local_port=args.local_port,
            cycle_ms=args.cycle_ms,
            scene=args.scene,
            lockstep=args.lockstep,
            lockstep_timeout_s=args.lockstep_timeout_ms / 1000.0,
            control_port=None if args.control_port < 0 or args.black_box else args.control_port,
            ft_port=None if args.ft_port < 0 else args.ft_port,
            duration_s=args.duration,
            msr_faults=faults("msr", args.fault_seed),
            cmd_faults=faults("cmd", args.fault_seed + 1),
            black_box=args.black_box,
            board=args.board,
            board_seed=args.board_seed,
            board_state_path=args.board_state,
            balance=not args.no_balance,
            operator_port=None if args.operator_port < 0 else args.operator_port,
        )
    except FaultConfigError as exc:
        raise EmulatorError(str(exc)) from None
    config.krc_config()  # validates the cycle
    return config


def run_from_args(args: argparse.Namespace, out=sys.stdout) -> int:
    """Run the emulator in this process from parsed options; returns an exit code."""
    try:
        config = config_from_args(args)
        emulator = Emulator(config)
    except (EmulatorError, EmulatorControlError, KrcConfigError, ValueError) as exc:
        print(f"emulator: {exc}", file=sys.stderr)
        return 2
    with emulator:
        control = emulator.control_address
        print(
            f"emulator: KRC at {emulator.fri_address[0]}:{emulator.fri_address[1]} sending to "
            f"{config.remote[0]}:{config.remote[1]} every {config.cycle_ms:g} ms"
            f"{' (lockstep)' if config.lockstep else ''}; control channel "
            f"{f'{control[0]}:{control[1]}' if control and not config.black_box else 'off'}; F/T sensor (socketcand) "
            f"{f'{emulator.ft_address[0]}:{emulator.ft_address[1]}' if emulator.ft_address else 'off'}; Ctrl-C stops",
            file=out,
            flush=True,
        )
        if emulator.scale_device:
            print(f"emulator: lab balance (MT-SICS, 9600 8N1) on {emulator.scale_device}", file=out, flush=True)
        if config.black_box and control:
            print(f"emulator: the operator's hands on {control[0]}:{control[1]}", file=out, flush=True)
        if config.black_box:
            print(f"emulator: black box: no control channel; board {config.board} (seed {config.board_seed}) "
                  f"clamped on the bench" + (f", its surface kept in {config.board_state_path}"
                                             if config.board_state_path else ""), file=out, flush=True)
        try:
            emulator.run()
        except KeyboardInterrupt:
            pass
        stats = emulator.stats()
    print(_summary(stats), file=out, flush=True)
    if args.stats_json:
        with open(args.stats_json, "w") as f:
            json.dump(stats, f, indent=2)
    return 0


def _summary(stats: dict) -> str:
    jitter = stats["send_jitter"]
    link = stats["link"]
    parts = [
        f"cycles {stats['cycles']}",
        f"state {stats['state']}",
        f"quality {link['quality']}",
        f"answer rate {link['answer_rate']:.3f}",
        f"misses {link['miss_counter']}",
        f"malformed {stats['krc']['malformed']}",
    ]
    if jitter.get("samples"):
        parts.append(f"send jitter p99 {jitter['p99_us']:.0f} us")
    if stats["wall_time_s"]:
        parts.append(f"real-time factor {stats['sim_time_s'] / stats['wall_time_s']:.2f}")
    return "emulator: " + ", ".join(parts)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m sim.emulator", description="The emulated KUKA KRC (FRI 1.0 over UDP).")
    add_emulator_arguments(parser)
    return run_from_args(parser.parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
