"""The emulator's cycle: one FRI measurement per cycle out, the answers in, the physics stepped between.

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
``LOCKSTEP_RESEND_S``, still for the same cycle; one that stays unanswered for
``LOCKSTEP_PROBE_S`` goes out again too (a remote may take a measurement and
stop without answering it, which no ICMP report tells: the next remote on the
port would otherwise wait for ever; a live remote ignores the repeat,
drivers/fri/link.py). So the sequence of states is
fixed by the commands alone: the physics, the F/T sample a poll gets (the
sensor thread answers with the wrench of the measurement the link last got,
since the lockstep link polls before it answers), the hand's programme, the
cutting model (its draws seeded per stroke) and the scale (one settled
reading per load) do not depend on wall-clock time. Only with fault
injection on (a lossy or delaying path) does a lockstep cycle end after
``lockstep_timeout_s`` without an answer (counted in ``lockstep_timeouts``).
Paced lockstep (``lockstep_paced``, for interactive use) adds only a wait: a
measurement never goes out before one cycle after the previous one.

The loop is single-threaded: FRI commands, delayed datagrams of the fault
paths and control-channel requests are all served from one select() between
sends; in lockstep the F/T sensor's socketcand bus too (``ft_in_loop``), so its
polls cost no GIL hand-over between threads (the real-time loop leaves the bus
to the server's thread, which answers a poll mid-step). ``EmulatorProcess`` runs it in a process of its own for the appliance.
"""
from __future__ import annotations

import gc
import select
import socket
import sys
import time
from time import perf_counter
from typing import Callable

from drivers.fri.codec import FriState
from drivers.fri.udp import kernel_stamp_s
from sim.emulator.cycle_timing import tighten_timer_slack

_STOP_CHECK_EVERY = 64
_FT_SWITCH_INTERVAL_S = 0.0001
_FT_POLL_WAIT_S = 0.002  # lockstep: how long a step waits for the F/T poll of a polling remote
LOCKSTEP_RESEND_S = 0.02  # a lockstep measurement nobody received goes out again after this long
LOCKSTEP_PROBE_S = 1.0  # a lockstep measurement unanswered this long goes out again (counted in lockstep_probes)
_LOCKSTEP_STOP_CHECK_S = 0.1  # a lockstep wait for an answer looks at the stop request this often


class EmulatorCycle:
    """The cycle loops of sim/emulator/emulator.py's Emulator (its base class), run by ``run()``.

    They use what the Emulator set up: ``config``, ``cycle_s``, ``krc``, ``physics``, the
    ``fri_sock`` (non-blocking, kernel stamps, IP_RECVERR in lockstep) and its receive buffers,
    the fault paths ``msr_path`` / ``cmd_path``, the ``control`` server (or None) and ``_serve_control``,
    ``hand``, ``planing``, the F/T wrench handed to the sensor thread, and the counters and timing rings.
    Plain attributes of one object, so the per-cycle code costs no indirection.
    """

    def _answered_through(self, seq: int) -> bool:
        """Whether a control request sent after its FRI link answered measurement ``seq`` may be
        served (sim/control.py, after_seq): in lockstep once that answer has arrived, so the
        request finds the emulator at the same point of its cycle whichever socket it came on
        first; in real time at once (timing-dependent by nature)."""
        return not self.config.lockstep or self.krc.answered_through(seq)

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
            ft = self.ft_in_loop
            readable, _, _ = select.select(self._fds if ft is None else self._fds + ft.sockets(), (), (), timeout)
            if ft is not None:
                ready = [sock for sock in readable if ft.owns(sock)]
                if ready:
                    ft.serve_ready(ready)  # the F/T poll of the measurement just sent (lockstep)
            if self.fri_sock in readable:
                self._drain_fri()
                if answered_seq is not None and krc.answered(answered_seq):
                    # Lockstep: a control request waiting beside the answer is served after
                    # the next step, like one that came a moment later (see _run_lockstep).
                    return
            if self.control is not None and self.control.sock in readable:
                self.control.poll(self._serve_control, self._answered_through)

    # ----- loops -----------------------------------------------------------

    def run(self, should_stop: Callable[[], bool] | None = None) -> None:
        """Run until ``should_stop()`` is true (checked every 64 cycles), a
        control-channel shutdown, or ``duration_s``."""
        self.krc.fri_open()
        self.timer_slack_set = tighten_timer_slack()
        switch_interval = sys.getswitchinterval()
        if self.ft_server is not None and self.ft_in_loop is None:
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
        task = self.task
        if task is not None and task.active:
            task.before_cycle()  # the skill task's ball steps with the arm as it stands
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
        control, ft = self.control, self.ft_in_loop
        paced, cycle = self.config.lockstep_paced, self.cycle_s
        wire = self._advance()
        due = perf_counter()  # paced: when the next measurement may go out
        n = 0
        while n % _STOP_CHECK_EVERY != 0 or not stop():
            n += 1
            now = perf_counter()
            if paced:
                if now < due:
                    time.sleep(due - now)  # the answer is in: nothing to serve until the send
                    now = perf_counter()
                due = max(due, now - cycle) + cycle  # behind: catch up by one cycle at most
            seq = krc.send_seq
            self._sent_sim_s = krc.sim_time_s
            self._ft_truth = self._ft_next  # a poll now belongs to the measurement going out
            self._send_measurement(wire, now)
            krc.on_sent(self._sent_sim_s)
            self._wall_minus_perf_s = time.time() - perf_counter()
            sent = wire
            if ft is not None:
                self._serve_ft_poll_first(ft)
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
                control.poll(self._serve_control, self._answered_through)
            self._spin_for_answer(seq, now + spin)
            if not krc.answered(seq) and not self._wait_for_answer(sent, seq, now, stop):
                if stop():
                    return
                self.lockstep_timeouts += 1  # fault injection lost a datagram: the cycle goes on

    def _wait_for_answer(self, wire: bytes, seq: int, sent_s: float, stop: Callable[[], bool]) -> bool:
        """Serve the sockets until the answer to the measurement sent at ``sent_s`` arrives; False
        on a stop request or, with fault injection on, after ``lockstep_timeout_s``. A
        measurement nobody received, or nobody answered for ``LOCKSTEP_PROBE_S``, is sent
        again (same cycle)."""
        krc = self.krc
        probe_s = sent_s + LOCKSTEP_PROBE_S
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
            now = perf_counter()
            if self._refused and now >= deadline:
                self._refused = False
                self._send_measurement(wire, now)
            elif not faults and now >= probe_s:
                probe_s = now + LOCKSTEP_PROBE_S
                self.lockstep_probes += 1
                self._send_measurement(wire, now)

    def _serve_ft_poll_first(self, ft) -> None:
        """Lockstep: when the remote polled the F/T sensor last cycle, wait (at most
        ``_FT_POLL_WAIT_S``) for this cycle's poll and answer it before the physics steps, so the
        remote computes its answer while the physics runs instead of waiting on it. The reply is
        this measurement's wrench whenever it is served (``_ft_truth`` changes only at a send):
        the wait changes when, never what."""
        polls = ft.stats.frames_from_clients
        if polls == self._ft_polls_seen:
            return  # no poll last cycle: a remote without the sensor is not kept waiting
        self._ft_polls_seen = polls
        deadline = perf_counter() + _FT_POLL_WAIT_S
        while ft.stats.frames_from_clients == polls:
            timeout = deadline - perf_counter()
            if timeout <= 0:
                return
            readable, _, _ = select.select(ft.sockets(), (), (), timeout)
            if readable:
                ft.serve_ready(readable)

    def _spin_for_answer(self, seq: int, until_s: float) -> None:
        """Poll the socket without sleeping: a prompt answer then costs no wake-up."""
        krc = self.krc
        while not krc.answered(seq) and perf_counter() < until_s:
            self._drain_fri()
