"""What happened, in the operator's words: the event log and the link watcher.

``EventLog`` keeps the last ``EVENT_LOG_SIZE`` events (thread-safe); every
panel client reads the same log. ``LinkWatcher`` is a thread that polls the
link's status block (20 Hz, shared memory: no socket, no disk) and logs what
the link did on its own: a lost and regained link, a motion it aborted, an
e-stop its force guard latched, the KRC leaving command mode, the F/T sensor
going away. Changes the appliance asked for itself are announced with
``expect(mode)`` first, so they are not reported as surprises.
"""
from __future__ import annotations

import datetime as _dt
import threading
import time
from collections import deque
from typing import Callable

from appliance.api import EVENT_LOG_SIZE, Event
from drivers.fri.codec import FriState
from drivers.fri.link import TrajectoryState
from drivers.types import LinkMode, SafetyFlag

POLL_S = 0.05


def utc_now() -> str:
    return _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")


_ABORT_WORDS = {
    TrajectoryState.ABORTED_WATCHDOG: "the setpoints stopped arriving in time (the computer was too busy)",
    TrajectoryState.ABORTED_STREAM: "the setpoints arrived out of order",
    TrajectoryState.ABORTED_MODE: "the mode changed (or the e-stop was pressed) while it ran",
    TrajectoryState.ABORTED_LINK_LOSS: "the link to the robot was lost (no measurement arrived)",
    TrajectoryState.ABORTED_FRI: "the KRC left command mode (FRI link quality too low)",
}


def abort_reason(state: TrajectoryState | int) -> str:
    """Why the link ended a motion early, in the operator's words."""
    try:
        return _ABORT_WORDS[TrajectoryState(int(state))]
    except (KeyError, ValueError):
        return f"the link ended it ({state})"


def abort_message(state: TrajectoryState | int, what: str = "the motion") -> str:
    """'the stroke stopped: <why>; the arm holds: run it again' for an aborted trajectory."""
    return f"{what} stopped: {abort_reason(state)}; the arm holds: run it again"


class EventLog:
    """The last ``size`` events, newest last; ``listeners`` are called with each new one."""

    def __init__(self, size: int = EVENT_LOG_SIZE):
        self._events: deque[Event] = deque(maxlen=size)
        self._lock = threading.Lock()
        self._seq = 0
        self.listeners: list[Callable[[Event], None]] = []

    def add(self, kind: str, message: str, level: str = "info", who: str = "") -> Event:
        if level not in ("info", "warning", "error"):
            raise ValueError(f"event level must be info, warning or error, got {level!r}")
        with self._lock:
            self._seq += 1
            event = Event(self._seq, utc_now(), kind, level, message, who)
            self._events.append(event)
        for listener in list(self.listeners):
            listener(event)
        return event

    def since(self, seq: int = 0) -> list[Event]:
        with self._lock:
            return [e for e in self._events if e.seq > seq]

    @property
    def last_seq(self) -> int:
        return self._seq


class LinkWatcher:
    """Reports what the link did on its own into an EventLog.

    ``status()`` returns the link's status (drivers.fri.process.LinkStatus);
    ``latest_flags()`` the safety flags of the newest cycle samples OR-ed;
    ``on_mode_left(old, new, cause)`` is called when the link changed the
    mode by itself (the appliance flags a recording whose arm left teach);
    ``on_link_estop(why)`` when the link latched the e-stop.
    """

    def __init__(self, log: EventLog, status: Callable, latest_flags: Callable[[], int], link_loss_timeout_s: float,
                 stop_force_n: float, on_mode_left: Callable[[LinkMode, LinkMode, str], None] = lambda *a: None,
                 on_link_estop: Callable[[str], None] = lambda why: None):
        self.log = log
        self._status = status
        self._latest_flags = latest_flags
        self.link_loss_timeout_s = link_loss_timeout_s
        self.stop_force_n = stop_force_n
        self.on_mode_left = on_mode_left
        self.on_link_estop = on_link_estop
        self._expected: list[tuple[LinkMode, float]] = []
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="link-watcher", daemon=True)
        self._prev = None
        self._lost_since: float | None = None
        self._lost_mode: LinkMode | None = None

    def expect(self, mode: LinkMode, within_s: float = 2.0) -> None:
        """The appliance is about to put the link into ``mode``: not a surprise."""
        with self._lock:
            self._expected.append((mode, time.monotonic() + within_s))

    def _was_expected(self, mode: LinkMode) -> bool:
        now = time.monotonic()
        with self._lock:
            self._expected = [(m, t) for m, t in self._expected if t > now]
            for i, (m, _t) in enumerate(self._expected):
                if m == mode:
                    del self._expected[i]
                    return True
        return False

    def start(self) -> "LinkWatcher":
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        if self._thread.is_alive() and self._thread is not threading.current_thread():
            self._thread.join(timeout=2.0)

    def _run(self) -> None:
        while not self._stop.wait(POLL_S):
            try:
                self.check(self._status())
            except Exception:  # noqa: BLE001 - the link may be going away at shutdown; the next poll retries
                if self._stop.is_set():
                    return

    def check(self, st) -> None:
        """Compare ``st`` with the previous status and log what changed (also called directly by tests)."""
        prev, self._prev = self._prev, st
        if prev is None:
            return
        now = time.monotonic()
        losses = st.stats["link_losses"] - prev.stats["link_losses"]
        link_trouble = st.link_lost or prev.link_lost or losses > 0 or self._lost_since is not None
        if st.link_lost and not prev.link_lost:
            self._lost_since, self._lost_mode = now, prev.mode
            self.log.add("link", f"the link to the robot is lost: no measurement for "
                                 f"{self.link_loss_timeout_s:g} s; the arm holds when it answers again", "error")
        elif prev.link_lost and not st.link_lost or (losses > 0 and not st.link_lost and not prev.link_lost):
            lost_s = self.link_loss_timeout_s + (now - self._lost_since if self._lost_since is not None else 0.0)
            self.log.add("link", f"the link to the robot was lost for {lost_s:.1f} s: "
                                 f"{_consequence(self._lost_mode if self._lost_mode is not None else prev.mode)}",
                         "warning")
            self._lost_since = self._lost_mode = None
        if st.trajectory_id == prev.trajectory_id and prev.trajectory_state == TrajectoryState.RUNNING \
                and st.trajectory_state not in (TrajectoryState.RUNNING, TrajectoryState.DONE, TrajectoryState.IDLE):
            self.log.add("motion", abort_message(st.trajectory_state), "error")
        if prev.commanding and not st.commanding and not st.link_lost and st.mode != LinkMode.MONITOR:
            if st.fri_state != FriState.CMD:
                self.log.add("link", "the KRC left command mode (FRI link quality too low); "
                                     "the appliance asks for it again", "warning")
        if prev.ft_connected and not st.ft_connected:
            self.log.add("sensor", f"the F/T sensor stopped answering: {st.ft_error or 'no reason given'}", "error")
        elif st.ft_connected and not prev.ft_connected:
            self.log.add("sensor", "the F/T sensor answers again")
        if st.mode != prev.mode:
            self._mode_changed(prev, st, link_trouble)

    def _mode_changed(self, prev, st, link_trouble: bool) -> None:
        if self._was_expected(st.mode) or st.mode in (LinkMode.EXECUTE, LinkMode.TEACH, LinkMode.MONITOR):
            return  # the link enters these only when asked (a trajectory streamed, a mode set)
        if prev.mode == LinkMode.EXECUTE and st.mode == LinkMode.HOLD:
            return  # a motion ended (an abort is reported above)
        if st.mode == LinkMode.STOPPED:
            flags = self._latest_flags()
            if flags & SafetyFlag.FORCE_LIMIT_STOP:
                why = f"the measured contact force went beyond the {self.stop_force_n:g} N stop limit"
            else:
                why = "the link latched it"
            self.on_link_estop(why)
            self.log.add("estop", f"E-STOP: {why}; the arm holds where it is: check the robot, then reset",
                         "error", who="the link's safety guard")
            return
        cause = "the link to the robot was lost" if link_trouble else "the link changed it"
        if prev.mode == LinkMode.TEACH:
            self.log.add("mode", f"teach mode ended: {cause}; the arm holds: switch to Teach again", "warning")
        else:
            self.log.add("mode", f"the mode changed from {prev.mode.name.lower()} to {st.mode.name.lower()}: {cause}",
                         "warning")
        self.on_mode_left(prev.mode, st.mode, cause)


def _consequence(mode: LinkMode | None) -> str:
    if mode == LinkMode.EXECUTE:
        return "the motion stopped and the arm holds; run it again"
    if mode == LinkMode.TEACH:
        return "teach mode ended and the arm holds; switch to Teach again"
    if mode == LinkMode.STOPPED:
        return "the e-stop stays latched"
    if mode == LinkMode.HOLD:
        return "the arm holds"
    return "nothing was moving"
