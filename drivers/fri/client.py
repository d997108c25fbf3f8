"""LinkClient: what the appliance uses to drive the link process, through shared memory.

Commands go through the control ring and wait for the link's acknowledgement
in the status block; trajectories are checked against the safety limits
before a point is sent, then streamed through the setpoint ring (a feeder
thread tops it up for trajectories longer than half the ring). See
drivers/fri/shm_protocol.py for the blocks.

The lockstep clock (``LinkConfig.hold_clock``, with a lockstep emulator; the
link's side is in drivers/fri/process.py): the client grants the link its
cycles (``run_cycles``: so many cycles, or fewer when an awaited event
happens first), and its waits (``wait_until``, ``wait_commanding``,
``run_for_s``) grant cycles, so emulator time passes only while the
appliance waits for it and stands still while its Python decides: a
trajectory starts, a recording begins, a mode changes at a cycle fixed by
what came before, never by the host's scheduling. Timeouts of those waits
count emulator seconds; the one wall-clock bound (``LOCKSTEP_STALL_S``
without progress) is a failure with a message.
"""
from __future__ import annotations

import threading
import time
from dataclasses import dataclass

import numpy as np

from drivers.fri.link import CONTROL_RESULT_TEXT, ControlResult, TrajectoryState
from drivers.fri.joint_safety import check_joint_trajectory
from drivers.fri.lwr_kinematics import flange_to_tcp
from drivers.fri.safety import check_trajectory
from drivers.fri.shm_protocol import CONTROL_DTYPE, STATUS_DTYPE, ControlOp, GateEvent, LinkHandle
from drivers.fri.stats import summarize
from drivers.ring import RingReader, ShmRing
from drivers.types import CYCLE_SAMPLE_DTYPE, SETPOINT_DTYPE, LinkMode

#: hold_clock: a grant that makes no progress for this long (wall clock) is a failure.
LOCKSTEP_STALL_S = 60.0
WAIT_GRANT_CYCLES = 10  # hold_clock: wait_until looks at its condition this often (cycles)
#: A wait on the link's doorbell looks at the status block at least this often (s): a second
#: thread waiting beside it, or a ring taken by another wait, costs at most this much latency.
BELL_WAIT_S = 0.01


class LinkCommandError(RuntimeError):
    """A command to the link was refused or not acknowledged."""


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
    krc_clock_s: float = 0.0  # the link's count of KRC cycles times the cycle (s): the emulator's clock in lockstep
    lockstep_fault: str = ""
    joint_space: bool = False  # the link wants joint position control (set_mode(HOLD, joint=True))


class LinkClient:
    """What the appliance uses to drive the link. Thread-safe; one per link."""

    def __init__(self, handle: LinkHandle, _rings=None, _bells=None):
        """``_bells``: the LinkProcess's doorbells (drivers/fri/process.py LinkBells): waits for
        the link block on them instead of polling the status block."""
        self.handle = handle
        self._bells = _bells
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
        return self._send_seq(op, wait_s, **fields)[0]

    def _send_seq(self, op: ControlOp, wait_s: float = 1.0, **fields) -> tuple[ControlResult, int]:
        """Push one control record and wait up to ``wait_s`` for its acknowledgement; (result, seq)."""
        with self._lock:
            self._seq += 1
            rec = np.zeros((), CONTROL_DTYPE)
            rec["seq"] = self._seq
            rec["op"] = op
            for name, value in fields.items():
                rec[name] = value
            self._control.push(rec)
            seq = self._seq
        if self._bells is not None:
            self._bells.to_link.release()
        status = self._status_ring.records[0]
        deadline = time.monotonic() + wait_s
        while wait_s > 0:
            if int(status["control_ack_seq"]) >= seq:
                return ControlResult(int(status["control_result"])), seq
            if time.monotonic() > deadline:
                raise LinkCommandError(f"the link did not acknowledge {op.name.lower()} within {wait_s} s")
            self._wait_for_link(0.0005)
        return ControlResult.OK, seq

    def _wait_for_link(self, poll_s: float) -> None:
        """Until the link rings (it acknowledged a control or a grant ran out), at most
        BELL_WAIT_S; without a doorbell, sleep ``poll_s``. The caller rereads the status block."""
        if self._bells is not None:
            self._bells.to_client.acquire(timeout=BELL_WAIT_S)
        else:
            time.sleep(poll_s)

    def _require_ok(self, result: ControlResult, what: str) -> None:
        if result != ControlResult.OK:
            raise LinkCommandError(f"{what} refused: {CONTROL_RESULT_TEXT[result]}")

    def set_mode(self, mode: LinkMode, timeout_s: float = 1.0, joint: bool = False) -> None:
        """MONITOR, HOLD or TEACH; ``joint``: HOLD in joint position control (what a joint
        trajectory needs; the KRC passes through MON to switch). Raises LinkCommandError when refused."""
        mode = LinkMode(mode)
        if mode == LinkMode.STOPPED:
            self.estop(timeout_s)
            return
        self._stop_feeder()
        self._require_ok(self._send(ControlOp.SET_MODE, timeout_s, mode=mode, joint=int(joint)),
                         f"set_mode({mode.name}{', joint' if joint else ''})")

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

    def execute(self, points: np.ndarray, timeout_s: float = 1.0, joint: bool = False) -> int:
        """Check ``points`` (SETPOINT_DTYPE; t_s from 0, pose, tcp_ft,
        stiffness, damping) against the limits, then stream them. Raises
        TrajectoryRejected before anything is sent, LinkCommandError if the
        link refuses. Returns the trajectory id. ``joint``: their ``jnt_pos`` in joint
        position control (drivers/fri/joint_safety.py checks them, the workspace on the
        forward kinematics of the TCP); the link must hold in joint space (set_mode)."""
        points = np.atleast_1d(np.asarray(points))
        if points.dtype != SETPOINT_DTYPE:
            raise TypeError(f"execute() needs SETPOINT_DTYPE points, got dtype {points.dtype}")
        if joint:
            latest = self.latest_samples(1)
            if len(latest) == 0:
                raise LinkCommandError("execute refused: no measurement yet (the joints are not known)")
            q_now = latest["msr_jnt_pos"][-1]
            check_joint_trajectory(points, self.limits, start_joints=q_now,
                                   flange_to_tcp=flange_to_tcp(q_now, latest["msr_cart_pos"][-1]))
        else:
            check_trajectory(points, self.limits, start_frame=self.status().msr_cart_pos, cycle_s=self.cycle_s)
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
            ControlOp.START_TRAJECTORY, timeout_s, trajectory_id=trajectory_id, count=len(points), cursor=cursor,
            joint=int(joint))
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
            krc_clock_s=float(s["krc_clock_s"]),
            lockstep_fault=s["lockstep_fault"].decode(errors="replace"),
            joint_space=bool(s["joint_space"]),
        )

    # -- the lockstep clock (hold_clock) ------------------------------------------
    @property
    def clock_held(self) -> bool:
        """True when the link answers only the cycles this client grants (module docstring)."""
        return bool(self._status_ring.records[0]["gate_held"])

    def answered_krc_seq(self) -> int | None:
        """The sendSeqCount of the last measurement the link answered (None before the first):
        what the emulator's control channel orders a request after (sim/control.py, after_seq)."""
        seq = int(self._status_ring.records[0]["answered_krc_seq"])
        return seq if seq >= 0 else None

    @property
    def cycle_s(self) -> float:
        """The KRC's cycle (s) as its measurements state it (1 ms before the first one)."""
        return float(self._status_ring.records[0]["krc_cycle_s"]) or 0.001

    @property
    def max_speeds(self) -> tuple[float, float]:
        """The fastest a Cartesian trajectory may move on this KRC's cycle (m/s, rad/s): what
        ``execute`` allows (``SafetyLimits.setpoint_speeds``); planners stay within it."""
        return self.limits.setpoint_speeds(self.cycle_s)

    def run_cycles(self, cycles: int, until: GateEvent = GateEvent(0), what: str = "the emulator") -> LinkStatus:
        """hold_clock: let the emulator run ``cycles`` cycles, fewer when an event of ``until``
        happens first; returns the status once the link paused again. LinkCommandError when
        the link makes no progress for LOCKSTEP_STALL_S (wall clock) or reports a lockstep fault."""
        if not self.clock_held:
            raise LinkCommandError("run_cycles needs a link that holds the lockstep clock (hold_clock)")
        result, seq = self._send_seq(ControlOp.GRANT, 1.0, count=max(0, int(cycles)), mode=int(until))
        self._require_ok(result, "run_cycles")
        status = self._status_ring.records[0]
        progress = (int(status["cycles"]), int(status["setpoint_cursor"]))
        stalled_since = time.monotonic()
        while int(status["gate_done_seq"]) < seq:
            fault = bytes(status["lockstep_fault"]).rstrip(b"\0")
            if fault:
                raise LinkCommandError(f"lockstep: {fault.decode(errors='replace')}")
            now = time.monotonic()
            seen = (int(status["cycles"]), int(status["setpoint_cursor"]))
            if seen != progress:
                progress, stalled_since = seen, now
            elif now - stalled_since > LOCKSTEP_STALL_S:
                raise LinkCommandError(
                    f"lockstep: no cycle for {LOCKSTEP_STALL_S:.0f} s while running {what} (the emulator "
                    f"stopped sending measurements, or a trajectory waits for setpoints that never came)")
            self._wait_for_link(0.0002)
        return self.status()

    def run_for_s(self, seconds: float, until: GateEvent = GateEvent(0), what: str = "the emulator") -> LinkStatus:
        """hold_clock: ``run_cycles`` for ``seconds`` of emulator time (rounded to whole cycles)."""
        return self.run_cycles(int(round(seconds / self.cycle_s)), until, what)

    def wait_until(self, predicate, timeout_s: float, what: str = "condition") -> LinkStatus:
        """Poll status() until predicate(status) holds; LinkCommandError on timeout. With the
        lockstep clock held, the emulator runs in grants of WAIT_GRANT_CYCLES (a grant ends
        early when the KRC enters CMD, the trajectory ends or the mode changes) and
        ``timeout_s`` counts emulator seconds."""
        if self.clock_held:
            return self._wait_until_held(predicate, timeout_s, what)
        deadline = time.monotonic() + timeout_s
        while True:
            st = self.status()
            if predicate(st):
                return st
            if time.monotonic() > deadline:
                raise LinkCommandError(f"timed out after {timeout_s} s waiting for {what} (mode {st.mode.name}, "
                                       f"FRI state {st.fri_state}, quality {st.quality})")
            time.sleep(0.002)

    def _wait_until_held(self, predicate, timeout_s: float, what: str) -> LinkStatus:
        st = self.status()
        began = st.krc_clock_s
        events = GateEvent.COMMANDING | GateEvent.TRAJECTORY_END | GateEvent.MODE_CHANGE
        while not predicate(st):
            if st.krc_clock_s - began >= timeout_s:
                raise LinkCommandError(f"timed out after {timeout_s} s of emulator time waiting for {what} (mode "
                                       f"{st.mode.name}, FRI state {st.fri_state}, quality {st.quality})")
            st = self.run_cycles(WAIT_GRANT_CYCLES, events, what)
        return st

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
