"""The link in its own process, and the client the appliance uses.

Why a process: the per-cycle answer must never wait for Python work
elsewhere (the GIL and its 5 ms switch interval). LinkProcess (in the
appliance's process) creates four shared-memory blocks and spawns the link:

- sample ring (CYCLE_SAMPLE_DTYPE, link -> everyone): one record per cycle;
- setpoint ring (SETPOINT_DTYPE, client -> link): trajectory points;
- control ring (CONTROL_DTYPE, client -> link): set mode, start a
  trajectory, e-stop, reset, shut down; the link acknowledges each by its
  sequence number in the status block;
- status block (STATUS_DTYPE, one record the link updates in place):
  state, real-time scheduling outcome, trajectory progress, statistics.

The link asks for SCHED_FIFO (configurable priority) and optional CPU
affinity, records whether it got them, and runs anyway (with a warning on
stderr at start, outside the cycle) when it did not.

The rings are single-writer: one LinkClient writes setpoints and controls.
Any number of processes may read samples and status.
"""
from __future__ import annotations

import enum
import gc
import multiprocessing
import os
import signal
import sys
import threading
import time
from dataclasses import dataclass, field

import numpy as np

from drivers.ati.connect import open_sensor
from drivers.ati.errors import FtError
from drivers.fri.link import CONTROL_RESULT_TEXT, ControlResult, FriLink, LinkConfig, LinkError, TrajectoryState
from drivers.fri.safety import SafetyLimits, check_trajectory
from drivers.fri.stats import STATS_DTYPE, summarize
from drivers.lifecycle import end_with_parent, single_threaded_children
from drivers.ring import RingReader, ShmRing
from drivers.types import CYCLE_SAMPLE_DTYPE, SETPOINT_DTYPE, LinkMode


class ControlOp(enum.IntEnum):
    SET_MODE = 1
    START_TRAJECTORY = 2
    ESTOP = 3
    RESET = 4
    SHUTDOWN = 5
    RESET_STATS = 6


CONTROL_DTYPE = np.dtype(
    [
        ("seq", "<u8"),
        ("op", "u1"),
        ("mode", "u1"),
        ("trajectory_id", "<u4"),
        ("count", "<u4"),
        ("cursor", "<u8"),  # setpoint ring position of point 0
    ]
)

STATUS_DTYPE = np.dtype(
    [
        ("pid", "<i8"),
        ("running", "u1"),  # 1 while the loop runs
        ("rt_granted", "u1"),  # 1 if SCHED_FIFO was granted
        ("rt_priority", "<i4"),  # the priority asked for (0: not asked)
        ("cpu_affinity_mask", "<u8"),  # CPUs the link runs on
        ("port", "<u2"),
        ("mode", "u1"),  # LinkMode
        ("fri_state", "u1"),
        ("quality", "u1"),
        ("control", "u1"),
        ("power", "<u2"),
        ("commanding", "u1"),
        ("link_lost", "u1"),
        ("trajectory_state", "u1"),  # TrajectoryState
        ("trajectory_id", "<u4"),
        ("trajectory_index", "<u4"),
        ("setpoint_cursor", "<u8"),  # setpoint ring position the link is using
        ("cycles", "<u8"),
        ("heartbeat_s", "<f8"),  # monotonic time of the last loop pass
        ("msr_cart_pos", "<f8", (12,)),  # latest measured TCP frame
        ("control_ack_seq", "<u8"),
        ("control_result", "u1"),  # ControlResult of control_ack_seq
        ("error", "S240"),  # why the link stopped or could not start
        ("ft_connected", "u1"),  # 1 when the configured F/T sensor answered at start
        ("ft_serial", "S16"),
        ("ft_error", "S160"),  # why the F/T sensor is not polled
        ("hold_reason", "S160"),  # why the link last held on its own or would not start
        ("controller", "S24"),  # host:port of the locked controller ('' until one is heard)
        ("stats", STATS_DTYPE),
    ]
)


class LinkCommandError(RuntimeError):
    """A command to the link was refused or not acknowledged."""


@dataclass(frozen=True)
class LinkHandle:
    """Everything another process needs to attach a LinkClient (picklable)."""

    sample_ring: str
    setpoint_ring: str
    control_ring: str
    status_block: str
    limits: SafetyLimits = field(default_factory=SafetyLimits)


def _cpu_mask(cpus) -> int:
    return sum(1 << c for c in cpus)


def _ask_realtime(priority: int | None, cpus) -> tuple[bool, str]:
    """Apply CPU affinity and SCHED_FIFO where permitted; (granted, warning)."""
    warnings = []
    if cpus:
        try:
            os.sched_setaffinity(0, set(cpus))
        except (OSError, ValueError) as exc:
            warnings.append(f"CPU affinity {sorted(cpus)} refused ({exc})")
    granted = False
    if priority:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
            granted = True
        except (OSError, AttributeError) as exc:
            warnings.append(f"SCHED_FIFO priority {priority} refused ({exc}); running with normal scheduling")
    return granted, "; ".join(warnings)


class _LinkLoop:
    """The body of the link process."""

    def __init__(self, link: FriLink, control: ShmRing, status):
        self.link = link
        self.control = control
        self.status = status
        self.control_cursor = control.write_count
        self.shutdown = False
        self._hold_reason_count = 0
        self._controller_known = False

    def run(self) -> None:
        link = self.link
        while not self.shutdown:
            link.poll()
            if self.control.write_count != self.control_cursor:
                self._apply_controls()
            self._update_status()

    def _apply_controls(self) -> None:
        ring = self.control
        link = self.link
        while self.control_cursor < ring.write_count:
            rec = ring.records[self.control_cursor % ring.capacity]
            op = int(rec["op"])
            if op == ControlOp.SET_MODE:
                result = link.set_mode(LinkMode(int(rec["mode"])))
            elif op == ControlOp.START_TRAJECTORY:
                result = link.start_trajectory(int(rec["trajectory_id"]), int(rec["cursor"]), int(rec["count"]))
            elif op == ControlOp.ESTOP:
                result = link.estop()
            elif op == ControlOp.RESET:
                result = link.reset()
            elif op == ControlOp.RESET_STATS:
                link.stats.reset()
                result = ControlResult.OK
            elif op == ControlOp.SHUTDOWN:
                result = ControlResult.OK
                self.shutdown = True
            else:
                result = ControlResult.BAD_MODE
            self.control_cursor += 1
            self.status["control_result"] = result
            self.status["control_ack_seq"] = rec["seq"]

    def _update_status(self) -> None:
        s, link = self.status, self.link
        s["mode"] = link.mode
        s["fri_state"] = min(link.fri_state, 255)
        s["quality"] = min(link.quality, 255)
        s["control"] = min(link.control, 255)
        s["power"] = link.power
        s["commanding"] = link.commanding
        s["link_lost"] = link.link_lost
        s["trajectory_state"] = link.trajectory_state
        trajectory_id, index, cursor = link.trajectory_progress
        s["trajectory_id"] = trajectory_id
        s["trajectory_index"] = index
        s["setpoint_cursor"] = cursor
        s["cycles"] = link.cycle
        s["msr_cart_pos"] = link.msr_cart_pos
        s["heartbeat_s"] = time.monotonic()
        if link.hold_reason_count != self._hold_reason_count:  # rare: strings only on change
            self._hold_reason_count = link.hold_reason_count
            s["hold_reason"] = link.hold_reason.encode()[:160]
        if not self._controller_known and link.peer.locked is not None:
            self._controller_known = True
            s["controller"] = "{}:{}".format(*link.peer.locked).encode()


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


def _link_process_main(config: LinkConfig, handle: LinkHandle, rt_priority: int | None, cpus) -> None:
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
    granted, warning = _ask_realtime(rt_priority, cpus)
    status["rt_granted"] = granted
    status["rt_priority"] = rt_priority or 0
    status["cpu_affinity_mask"] = _cpu_mask(os.sched_getaffinity(0))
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
    loop = _LinkLoop(link, control, status)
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

    def start(self, timeout_s: float = 10.0) -> "LinkProcess":
        ctx = multiprocessing.get_context("spawn")
        self._process = ctx.Process(
            target=_link_process_main,
            args=(self.config, self.handle, self.rt_priority, self.cpu_affinity),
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
            self._client = LinkClient(self.handle, _rings=(self._samples, self._setpoints, self._control, self._status))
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
        for ring in (self._samples, self._setpoints, self._control, self._status):
            if ring.records is not None:
                ring.close()

    def __enter__(self) -> "LinkProcess":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()


@dataclass(frozen=True)
class LinkStatus:
    running: bool
    pid: int
    rt_granted: bool
    rt_priority: int
    cpu_affinity: tuple[int, ...]
    port: int
    mode: LinkMode
    fri_state: int
    quality: int
    control: int
    power: int
    commanding: bool
    link_lost: bool
    trajectory_state: TrajectoryState
    trajectory_id: int
    trajectory_index: int
    cycles: int
    heartbeat_s: float
    msr_cart_pos: np.ndarray
    error: str
    ft_connected: bool
    ft_serial: str
    ft_error: str
    stats: dict
    hold_reason: str = ""  # why the link last held on its own (implausible measurements) or would not start
    controller: str = ""  # host:port of the KRC the link is locked to


class LinkClient:
    """What the appliance uses to drive the link. Thread-safe; one per link."""

    def __init__(self, handle: LinkHandle, _rings=None):
        self.handle = handle
        self.limits = handle.limits
        if _rings is None:
            _rings = (
                ShmRing(CYCLE_SAMPLE_DTYPE, name=handle.sample_ring),
                ShmRing(SETPOINT_DTYPE, name=handle.setpoint_ring),
                ShmRing(CONTROL_DTYPE, name=handle.control_ring),
                ShmRing(STATUS_DTYPE, name=handle.status_block),
            )
            self._owns = True
        else:
            self._owns = False
        self._samples, self._setpoints, self._control, self._status_ring = _rings
        self._lock = threading.Lock()
        self._seq = int(self._status_ring.records[0]["control_ack_seq"])
        self._trajectory_id = 0
        self._feeder = None
        self._feeder_stop = threading.Event()

    # -- commands ------------------------------------------------------------
    def _send(self, op: ControlOp, wait_s: float = 1.0, **fields) -> ControlResult:
        with self._lock:
            self._seq += 1
            rec = np.zeros((), CONTROL_DTYPE)
            rec["seq"] = self._seq
            rec["op"] = op
            for name, value in fields.items():
                rec[name] = value
            self._control.push(rec)
            seq = self._seq
        status = self._status_ring.records[0]
        deadline = time.monotonic() + wait_s
        while wait_s > 0:
            if int(status["control_ack_seq"]) >= seq:
                return ControlResult(int(status["control_result"]))
            if time.monotonic() > deadline:
                raise LinkCommandError(f"the link did not acknowledge {op.name.lower()} within {wait_s} s")
            time.sleep(0.0005)
        return ControlResult.OK

    def _require_ok(self, result: ControlResult, what: str) -> None:
        if result != ControlResult.OK:
            raise LinkCommandError(f"{what} refused: {CONTROL_RESULT_TEXT[result]}")

    def set_mode(self, mode: LinkMode, timeout_s: float = 1.0) -> None:
        """MONITOR, HOLD or TEACH; raises LinkCommandError when refused."""
        mode = LinkMode(mode)
        if mode == LinkMode.STOPPED:
            self.estop(timeout_s)
            return
        self._stop_feeder()
        self._require_ok(self._send(ControlOp.SET_MODE, timeout_s, mode=mode), f"set_mode({mode.name})")

    def estop(self, timeout_s: float = 1.0) -> None:
        """Latch STOPPED: the link holds the measured pose until reset()."""
        self._stop_feeder()
        self._require_ok(self._send(ControlOp.ESTOP, timeout_s), "estop")

    def reset(self, timeout_s: float = 1.0) -> None:
        """Leave STOPPED into HOLD around the measured pose."""
        self._require_ok(self._send(ControlOp.RESET, timeout_s), "reset")

    def reset_stats(self, timeout_s: float = 1.0) -> None:
        """Zero the link statistics (e.g. after start-up, to measure a steady state)."""
        self._require_ok(self._send(ControlOp.RESET_STATS, timeout_s), "reset_stats")

    def execute(self, points: np.ndarray, timeout_s: float = 1.0) -> int:
        """Check ``points`` (SETPOINT_DTYPE; t_s from 0, pose, tcp_ft,
        stiffness, damping) against the limits, then stream them. Raises
        TrajectoryRejected before anything is sent, LinkCommandError if the
        link refuses. Returns the trajectory id."""
        points = np.atleast_1d(np.asarray(points))
        if points.dtype != SETPOINT_DTYPE:
            raise TypeError(f"execute() needs SETPOINT_DTYPE points, got dtype {points.dtype}")
        check_trajectory(points, self.limits, start_frame=self.status().msr_cart_pos)
        self._stop_feeder()
        with self._lock:
            self._trajectory_id += 1
            trajectory_id = self._trajectory_id
        points = points.copy()
        points["trajectory_id"] = trajectory_id
        points["index"] = np.arange(len(points))
        points["count"] = len(points)
        ring = self._setpoints
        cursor = ring.write_count
        first = min(len(points), ring.capacity // 2)
        ring.push_many(points[:first])
        result = self._send(
            ControlOp.START_TRAJECTORY, timeout_s, trajectory_id=trajectory_id, count=len(points), cursor=cursor
        )
        self._require_ok(result, "execute")
        if first < len(points):
            self._feeder_stop.clear()
            self._feeder = threading.Thread(
                target=self._feed, args=(points, first, cursor, trajectory_id), name="fri-setpoint-feeder", daemon=True
            )
            self._feeder.start()
        return trajectory_id

    def _feed(self, points: np.ndarray, next_index: int, start_cursor: int, trajectory_id: int) -> None:
        """Top the setpoint ring up as the link consumes it (keeps half a ring ahead)."""
        ring = self._setpoints
        status = self._status_ring.records[0]
        while next_index < len(points) and not self._feeder_stop.is_set():
            if int(status["trajectory_id"]) == trajectory_id:
                if int(status["trajectory_state"]) != TrajectoryState.RUNNING:
                    return  # done, aborted or held: stop streaming
                in_use = int(status["setpoint_cursor"])
            else:  # the status block has not caught up with the start yet
                in_use = start_cursor
            room = ring.capacity // 2 - (ring.write_count - in_use)
            if room > 0:
                end = min(len(points), next_index + room)
                ring.push_many(points[next_index:end])
                next_index = end
            self._feeder_stop.wait(0.005)

    def _stop_feeder(self) -> None:
        feeder = self._feeder
        if feeder is not None:
            self._feeder_stop.set()
            if feeder is not threading.current_thread():
                feeder.join(1.0)
            self._feeder = None

    # -- state -----------------------------------------------------------------
    def status(self) -> LinkStatus:
        s = self._status_ring.records[0].copy()
        mask = int(s["cpu_affinity_mask"])
        return LinkStatus(
            running=bool(s["running"]),
            pid=int(s["pid"]),
            rt_granted=bool(s["rt_granted"]),
            rt_priority=int(s["rt_priority"]),
            cpu_affinity=tuple(i for i in range(64) if mask >> i & 1),
            port=int(s["port"]),
            mode=LinkMode(int(s["mode"])),
            fri_state=int(s["fri_state"]),
            quality=int(s["quality"]),
            control=int(s["control"]),
            power=int(s["power"]),
            commanding=bool(s["commanding"]),
            link_lost=bool(s["link_lost"]),
            trajectory_state=TrajectoryState(int(s["trajectory_state"])),
            trajectory_id=int(s["trajectory_id"]),
            trajectory_index=int(s["trajectory_index"]),
            cycles=int(s["cycles"]),
            heartbeat_s=float(s["heartbeat_s"]),
            msr_cart_pos=np.array(s["msr_cart_pos"]),
            error=s["error"].decode(errors="replace"),
            ft_connected=bool(s["ft_connected"]),
            ft_serial=s["ft_serial"].decode(errors="replace"),
            ft_error=s["ft_error"].decode(errors="replace"),
            stats=summarize(s["stats"]),
            hold_reason=s["hold_reason"].decode(errors="replace"),
            controller=s["controller"].decode(errors="replace"),
        )

    def wait_until(self, predicate, timeout_s: float, what: str = "condition") -> LinkStatus:
        """Poll status() until predicate(status) holds; LinkCommandError on timeout."""
        deadline = time.monotonic() + timeout_s
        while True:
            st = self.status()
            if predicate(st):
                return st
            if time.monotonic() > deadline:
                raise LinkCommandError(f"timed out after {timeout_s} s waiting for {what} (mode {st.mode.name}, "
                                       f"FRI state {st.fri_state}, quality {st.quality})")
            time.sleep(0.002)

    def wait_commanding(self, timeout_s: float = 5.0) -> LinkStatus:
        return self.wait_until(lambda st: st.commanding, timeout_s, "the KRC to enter CMD")

    def latest_samples(self, count: int = 1) -> np.ndarray:
        """Copies of the newest ``count`` cycle samples (fewer at start-up)."""
        ring = self._samples
        count = min(count, ring.write_count, ring.capacity)
        reader = RingReader(ring, ring.write_count - count)
        return reader.read()

    def samples(self, from_start: bool = False) -> RingReader:
        """A reader of the per-cycle samples (each reader has its own cursor)."""
        return self._samples.reader(from_start)

    def close(self) -> None:
        self._stop_feeder()
        if self._owns:
            for ring in (self._samples, self._setpoints, self._control, self._status_ring):
                ring.close()
