"""The link in its own process.

Why a process: the per-cycle answer must never wait for Python work
elsewhere (the GIL and its 5 ms switch interval). LinkProcess (in the
appliance's process) creates the shared-memory blocks of
drivers/fri/shm_protocol.py and spawns the link, which asks for real-time
scheduling (drivers/fri/realtime.py), connects the F/T sensor if one is
configured, and runs FriLink's cycle until told to shut down. The appliance
drives it through a LinkClient (drivers/fri/client.py).

The lockstep clock (``LinkConfig.hold_clock``, with a lockstep emulator): the
emulator advances one cycle per answer, so whoever decides when the link
answers owns the emulator's clock. A link that holds the clock answers only
the cycles its client grants (ControlOp.GRANT: so many cycles, or fewer when
an awaited GateEvent happens first: the KRC entering CMD, the trajectory
ending, the mode changing by itself); between grants it leaves the next
measurement unread, and the emulator waits. The client's side (waits that
grant cycles, emulator-second timeouts) is in drivers/fri/client.py. Without
``hold_clock`` the link answers every measurement (real time, or a
free-running lockstep for the panel).
"""
from __future__ import annotations

import gc
import multiprocessing
import os
import signal
import sys
import time

import numpy as np

from drivers.ati.connect import open_sensor
from drivers.ati.errors import FtError
from drivers.fri.client import LinkClient
from drivers.fri.link import ControlResult, FriLink, LinkConfig, LinkError, TrajectoryState
from drivers.fri.realtime import ask_realtime, cpu_mask
from drivers.fri.shm_protocol import CONTROL_DTYPE, STATUS_DTYPE, ControlOp, GateEvent, LinkHandle
from drivers.ring import ShmRing
from drivers.types import CYCLE_SAMPLE_DTYPE, SETPOINT_DTYPE, LinkMode
from runtime.lifecycle import end_with_parent, single_threaded_children

#: hold_clock: a paused link sleeps on its control doorbell (rung with every control record) at most
#: this long before it looks at its control ring again (without a doorbell: its polling interval).
_GATE_IDLE_S = 0.05
_GATE_POLL_S = 0.0002


#: The status fields the loop rewrites on every pass (STATUS_DTYPE's offsets, written in one assignment).
_STATUS_CYCLE_FIELDS = (
    "mode", "fri_state", "quality", "control", "power", "commanding", "link_lost", "trajectory_state",
    "trajectory_id", "trajectory_index", "setpoint_cursor", "cycles", "heartbeat_s", "msr_cart_pos",
    "krc_clock_s", "krc_cycle_s", "answered_krc_seq", "joint_space",
)
_STATUS_CYCLE_DTYPE = np.dtype({
    "names": list(_STATUS_CYCLE_FIELDS),
    "formats": [STATUS_DTYPE.fields[name][0] for name in _STATUS_CYCLE_FIELDS],
    "offsets": [STATUS_DTYPE.fields[name][1] for name in _STATUS_CYCLE_FIELDS],
    "itemsize": STATUS_DTYPE.itemsize,
})


class _LinkLoop:
    """The body of the link process."""

    def __init__(self, link: FriLink, control: ShmRing, status_ring: ShmRing, bells: "LinkBells | None" = None):
        self.link = link
        self.control = control
        self.status = status_ring.records[0]
        self._status_cycle = np.ndarray((), _STATUS_CYCLE_DTYPE, buffer=status_ring.records)
        self.bells = bells
        self._done_rung = 0  # the grant whose end the client's doorbell was last rung for
        self.control_cursor = control.write_count
        self.shutdown = False
        self._hold_reason_count = 0
        self._controller_known = False
        self.held = bool(link.config.lockstep and link.config.hold_clock)
        self.grant_until = 0  # hold_clock: answer while link.cycle < grant_until
        self.grant_seq = 0
        self.grant_events = 0
        self.grant_mode = link.mode
        self.grant_commanding = False
        self.grant_running = False
        self._fault_reported = ""

    def run(self) -> None:
        link = self.link
        while not self.shutdown:
            if not self.held:
                link.poll()
            elif link.cycle < self.grant_until and not link.starved:
                if link.poll() and self.grant_events:
                    self._check_events()
            else:
                if self.grant_seq and link.cycle >= self.grant_until:
                    self.status["gate_done_seq"] = self.grant_seq
                    if self._done_rung != self.grant_seq and self.bells is not None:
                        self._done_rung = self.grant_seq
                        self.bells.to_client.release()
                if self.control.write_count == self.control_cursor:
                    if self.bells is not None and link.cycle >= self.grant_until:
                        # paused: only a control (a grant) starts it again, and it rings
                        self.bells.to_link.acquire(timeout=_GATE_IDLE_S)
                    else:
                        time.sleep(_GATE_POLL_S)  # starved: setpoints come without a ring
            if self.control.write_count != self.control_cursor:
                self._apply_controls()
                if self.bells is not None:
                    self.bells.to_client.release()  # the acknowledgement is in the status block
            self._update_status()

    def _check_events(self) -> None:
        """End the grant after this cycle if an awaited event happened in it (edges, not levels:
        what already held when the grant began does not end it)."""
        link, events = self.link, self.grant_events
        if ((events & GateEvent.COMMANDING and link.commanding and not self.grant_commanding)
                or (events & GateEvent.TRAJECTORY_END and self.grant_running
                    and link.trajectory_state != TrajectoryState.RUNNING)
                or (events & GateEvent.MODE_CHANGE and link.mode != self.grant_mode)):
            self.grant_until = link.cycle

    def _grant(self, seq: int, cycles: int, events: int) -> ControlResult:
        if not self.held:
            return ControlResult.BAD_MODE
        self.grant_until = self.link.cycle + cycles
        self.grant_seq = seq
        self.grant_events = events
        self.grant_mode = self.link.mode
        self.grant_commanding = self.link.commanding
        self.grant_running = self.link.trajectory_state == TrajectoryState.RUNNING
        return ControlResult.OK

    def _apply_controls(self) -> None:
        ring = self.control
        link = self.link
        while self.control_cursor < ring.write_count:
            rec = ring.records[self.control_cursor % ring.capacity]
            op = int(rec["op"])
            if op == ControlOp.SET_MODE:
                result = link.set_mode(LinkMode(int(rec["mode"])), joint=bool(rec["joint"]))
            elif op == ControlOp.START_TRAJECTORY:
                result = link.start_trajectory(int(rec["trajectory_id"]), int(rec["cursor"]), int(rec["count"]),
                                               joint=bool(rec["joint"]))
            elif op == ControlOp.ESTOP:
                result = link.estop()
            elif op == ControlOp.RESET:
                result = link.reset()
            elif op == ControlOp.RESET_STATS:
                link.stats.reset()
                result = ControlResult.OK
            elif op == ControlOp.GRANT:
                result = self._grant(int(rec["seq"]), int(rec["count"]), int(rec["mode"]))
            elif op == ControlOp.SHUTDOWN:
                result = ControlResult.OK
                self.shutdown = True
            else:
                result = ControlResult.BAD_MODE
            self.control_cursor += 1
            # the status block shows the control's effect (e.g. HOLD after a reset) before the
            # acknowledgement does: a client that reads the status once acknowledged sees it
            self._update_status()
            self.status["control_result"] = result
            self.status["control_ack_seq"] = rec["seq"]

    def _update_status(self) -> None:
        s, link = self.status, self.link
        trajectory_id, index, cursor = link.trajectory_progress
        # one structured assignment, in _STATUS_CYCLE_FIELDS' order (a call per field costs several times more)
        self._status_cycle[()] = (
            link.mode,
            min(link.fri_state, 255),
            min(link.quality, 255),
            min(link.control, 255),
            link.power,
            link.commanding,
            link.link_lost,
            link.trajectory_state,
            trajectory_id,
            index,
            cursor,
            link.cycle,
            time.monotonic(),
            link.msr_cart_pos,
            link.krc_clock_s,
            link.krc_cycle_s,
            link.answered_krc_seq,
            link.joint_space,
        )
        if link.hold_reason_count != self._hold_reason_count:  # rare: strings only on change
            self._hold_reason_count = link.hold_reason_count
            s["hold_reason"] = link.hold_reason.encode()[:160]
        if not self._controller_known and link.peer.locked is not None:
            self._controller_known = True
            s["controller"] = "{}:{}".format(*link.peer.locked).encode()
        if link.lockstep_fault != self._fault_reported:  # rare: strings only on change
            self._fault_reported = link.lockstep_fault
            s["lockstep_fault"] = link.lockstep_fault.encode()[:160]


def _open_ft_sensor(config: LinkConfig, status):
    """Connect the configured F/T sensor; without it the link still runs
    (the reason is in the status block's ft_error)."""
    if config.ft is None:
        return None
    try:
        sensor = open_sensor(config.ft)
        info = sensor.connect()
    except FtError as exc:
        status["ft_error"] = f"F/T sensor unavailable: {exc}".encode()[:160]
        print(f"fri link: warning: F/T sensor unavailable: {exc}", file=sys.stderr, flush=True)
        return None
    status["ft_connected"] = 1
    status["ft_serial"] = str(info.serial).encode()[:16]
    return sensor


class LinkBells:
    """The two doorbells between a LinkProcess's client and its link (multiprocessing semaphores,
    inherited at spawn): ``to_link`` is released with every control record the client pushes,
    ``to_client`` when the link acknowledged controls or a lockstep grant ran out. Each side
    waits on its bell with a timeout and then reads the shared memory, so a bell only wakes a
    waiter early, never carries data: an extra or a missed ring costs a wake-up or a timeout,
    nothing else."""

    def __init__(self, ctx):
        self.to_link = ctx.Semaphore(0)
        self.to_client = ctx.Semaphore(0)


def _link_process_main(config: LinkConfig, handle: LinkHandle, rt_priority: int | None, cpus,
                       bells: LinkBells | None = None) -> None:
    end_with_parent()
    # Ctrl-C reaches the whole process group: the parent stops the link in
    # order (SHUTDOWN); the link keeps answering the robot until then.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    status_ring = ShmRing(STATUS_DTYPE, name=handle.status_block)
    status = status_ring.records[0]
    samples = ShmRing(CYCLE_SAMPLE_DTYPE, name=handle.sample_ring)
    setpoints = ShmRing(SETPOINT_DTYPE, name=handle.setpoint_ring)
    control = ShmRing(CONTROL_DTYPE, name=handle.control_ring)
    status["pid"] = os.getpid()
    granted, warning = ask_realtime(rt_priority, cpus)
    status["rt_granted"] = granted
    status["rt_priority"] = rt_priority or 0
    status["cpu_affinity_mask"] = cpu_mask(os.sched_getaffinity(0))
    if warning:
        print(f"fri link: warning: {warning}", file=sys.stderr, flush=True)
    sensor = _open_ft_sensor(config, status)
    try:
        link = FriLink(
            config, sample_ring=samples, setpoint_ring=setpoints, stats_record=status["stats"], ft_sensor=sensor
        )
    except LinkError as exc:
        status["error"] = str(exc).encode()[:240]
        if sensor is not None:
            sensor.close()
        return
    status["port"] = link.address[1]
    loop = _LinkLoop(link, control, status_ring, bells)
    status["gate_held"] = loop.held
    status["answered_krc_seq"] = -1
    loop._update_status()
    # Nothing in the cycle builds reference cycles; a collection would only add jitter.
    gc.collect()
    gc.freeze()
    gc.disable()
    status["running"] = 1
    try:
        loop.run()
    finally:
        status["running"] = 0
        link.close()
        if sensor is not None:
            sensor.close()
        for ring in (samples, setpoints, control):
            ring.close()
        status = None
        status_ring.close()


class LinkProcess:
    """Owns the shared memory and the link process."""

    def __init__(
        self,
        config: LinkConfig = LinkConfig(),
        *,
        sample_capacity: int = 1 << 16,
        setpoint_capacity: int = 1 << 14,
        rt_priority: int | None = 80,
        cpu_affinity=None,
    ):
        self.config = config
        self.rt_priority = rt_priority
        self.cpu_affinity = set(cpu_affinity) if cpu_affinity else None
        self._samples = ShmRing(CYCLE_SAMPLE_DTYPE, sample_capacity, create=True)
        self._setpoints = ShmRing(SETPOINT_DTYPE, setpoint_capacity, create=True)
        self._control = ShmRing(CONTROL_DTYPE, 64, create=True)
        self._status = ShmRing(STATUS_DTYPE, 1, create=True)
        self.handle = LinkHandle(
            self._samples.name, self._setpoints.name, self._control.name, self._status.name, config.limits
        )
        self._process = None
        self._client = None
        self._bells = None

    def start(self, timeout_s: float = 10.0) -> "LinkProcess":
        ctx = multiprocessing.get_context("spawn")
        self._bells = LinkBells(ctx)
        self._process = ctx.Process(
            target=_link_process_main,
            args=(self.config, self.handle, self.rt_priority, self.cpu_affinity, self._bells),
            name="fri-link",
            daemon=True,
        )
        with single_threaded_children():
            self._process.start()
        status = self._status.records[0]
        deadline = time.monotonic() + timeout_s
        while not status["running"]:
            if status["error"]:
                message = status["error"].decode()
                self.stop()
                raise LinkError(message)
            if not self._process.is_alive() or time.monotonic() > deadline:
                self.stop()
                raise LinkError("the link process did not start")
            time.sleep(0.005)
        return self

    @property
    def address(self) -> tuple[str, int]:
        return (self.config.listen_host, int(self._status.records[0]["port"]))

    @property
    def pid(self) -> int:
        return int(self._status.records[0]["pid"])

    def client(self) -> "LinkClient":
        """The client for this process (shares the owner's rings)."""
        if self._client is None:
            self._client = LinkClient(self.handle, _rings=(self._samples, self._setpoints, self._control, self._status),
                                      _bells=self._bells)
        return self._client

    def stop(self, timeout_s: float = 3.0) -> None:
        """Shut the link down and free the shared memory."""
        if self._process is not None:
            if self._process.is_alive():
                self.client()._send(ControlOp.SHUTDOWN, wait_s=0.0)
                self._process.join(timeout_s)
            if self._process.is_alive():
                self._process.terminate()
                self._process.join(1.0)
            self._process = None
        if self._client is not None:
            self._client._stop_feeder()
            self._client = None
        self._bells = None  # the semaphores are freed with the last reference (the link has ended)
        for ring in (self._samples, self._setpoints, self._control, self._status):
            if ring.records is not None:
                ring.close()

    def __enter__(self) -> "LinkProcess":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()
