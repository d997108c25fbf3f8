"""The live part of the panel: 3D arm, TCP frame, contact-force arrow,
rolling-window plots, the status bar, the banner and the event log.

One ``LiveUpdater`` thread per panel polls the API (``live_state`` at
``scene_hz``; ``link_status``, the event log, the e-stop and the plots at
``status_hz``) and pushes the result to every admitted client's ``LiveView``.

The plots show the last ``window_s`` seconds on a fixed time axis (-window_s
to 0 s) in every client from its first connection. A poll without a fresh
sample (no link, no F/T reading in the newest cycles) leaves a gap: uPlot
draws NaN as nothing when only points are drawn (it would join a line
across NaN, and Viser sends arrays as typed arrays, which cannot hold null).
"""
from __future__ import annotations

import html
import logging
import threading
import time
from collections import deque
from typing import Callable

import mujoco
import numpy as np
import viser
import viser.uplot

from appliance.api import Event, EstopInfo, LinkStatus, LiveState
from ui.client_context import ClientContext
from ui.force_arrow import ForceArrow
from ui.format import explain, sig
from ui.model_scene import ModelScene

log = logging.getLogger(__name__)

FORCE_ARROW_M_PER_N = 0.01  # 10 N draws a 0.1 m arrow
MIN_ARROW_N = 0.5
ARROW_DEADBAND_N = 0.3  # redraw the arrow when the force changed by more (N)
# Redraw the arm when a joint moved by more (rad; 0.1 mm at 1 m reach) and the TCP frame when it
# moved by more (m, or quaternion components): a holding arm's jitter alone would redraw the 3D
# view of every browser at the scene rate, a core's worth in a software-rendered one.
ARM_DEADBAND_RAD = 1e-4
TCP_DEADBAND = 1e-4
ARROW_DEADBAND_M = 0.001  # or the TCP moved by more (m)
EVENTS_SHOWN = 100
BANNER_STYLE = "padding:8px 10px;border-radius:4px;color:white;font-weight:500;line-height:1.35"
LEVEL_COLOURS = {"info": "#444", "warning": "#b35c00", "error": "#c00000"}


def time_axis(window_s: float) -> dict:
    """A fixed x scale from -window_s to 0 s (uPlot's x axis is a date by default)."""
    return {"x": {"time": False, "auto": False, "range": (-float(window_s), 0.0)}}


def status_html(status: LinkStatus, control: str) -> str:
    """The status bar's text (acronyms explained on hover)."""
    link = f"{status.fri_state} · {status.quality} · {'connected' if status.connected else 'NO DATA'}"
    ft = status.ft_status
    if status.ft_status == "ok" and np.isfinite(status.ft_valid_pct):
        ft = f"ok · readings in {status.ft_valid_pct:.0f} % of the last second's cycles"
    lines = [
        f"<b>Mode</b> <code>{html.escape(status.mode.upper())}</code> &nbsp; <b>Control</b> {control}",
        f"<b>Link</b> {explain('FRI')} {explain(link)}",
        f"<b>Cycles</b> {status.cycles} · deadline misses {status.deadline_misses} · answer {explain('p99')} "
        f"{sig(status.latency_p99_us)} µs",
        f"<b>Dropped datagrams</b> from another sender {status.foreign_datagrams} · implausible "
        f"{status.implausible_measurements}",
        f"<b>{explain('F/T')}</b> {html.escape(ft)} · cycles without a reading since start {status.ft_samples_missing}",
    ]
    # A fixed height: the controls below must not move while the numbers change (10 Hz).
    return ('<div style="font-size:0.85em;line-height:1.5;height:9em;overflow:hidden">'
            + "<br>".join(lines) + "</div>")


def estop_banner_html(info: EstopInfo) -> str:
    when = info.at.replace("T", " ").replace("+00:00", " UTC") if info.at else "earlier"
    return (f'<div style="{BANNER_STYLE};background:#c00000">E-STOP latched at {html.escape(when)} by '
            f"{html.escape(info.who)}: {html.escape(info.why)}.<br>Every motion is disabled. Check the robot, "
            "then press <b>Reset e-stop</b> (control needed).</div>")


def stopped_banner_html(at: str) -> str:
    return (f'<div style="{BANNER_STYLE};background:#555">The appliance stopped at {html.escape(at)}. '
            "Nothing here answers any more: start it again (<code>appliance serve</code>) and reload this page."
            "</div>")


def replay_banner_html(what: str) -> str:
    return (f'<div style="{BANNER_STYLE};background:#1864ab">REPLAY of {html.escape(what)}: the 3D arm shows '
            "the recording, not the live robot.</div>")


def events_html(events: list[Event]) -> str:
    """The event log, newest first, in a scrolling box."""
    if not events:
        return '<div class="event-log" style="font-size:0.8em;color:#666;height:120px">nothing yet</div>'
    rows = []
    for e in reversed(events[-EVENTS_SHOWN:]):
        when = e.at[11:19] if len(e.at) >= 19 else e.at
        who = f" <i>({html.escape(e.who)})</i>" if e.who else ""
        rows.append(f'<div style="color:{LEVEL_COLOURS.get(e.level, "#444")};margin-bottom:2px">'
                    f'<span style="color:#888">{when}</span> {explain(e.message)}{who}</div>')
    # A fixed height (scrolling): a new event must not move the controls below.
    return ('<div class="event-log" style="font-size:0.8em;height:120px;overflow-y:auto;'
            'overflow-wrap:anywhere">' + "".join(rows) + "</div>")


class RollingWindow:
    """The last ``seconds`` of polled live states, one slot per poll, NaN where no fresh sample
    came (thread-safe snapshot). Filled with gaps at creation, so the first plot already spans it."""

    def __init__(self, seconds: float, rate_hz: float, clock: Callable[[], float] = time.monotonic):
        self.seconds = seconds
        self.rate_hz = rate_hz
        self._clock = clock
        n = int(round(seconds * rate_hz)) + 1
        self._t: deque = deque(maxlen=n)
        self._w: deque = deque(maxlen=n)
        self._v: deque = deque(maxlen=n)
        self._lock = threading.Lock()
        self._last_sample_t: float | None = None
        now = clock()
        gap = np.full(6, np.nan)
        for k in range(n - 1, 0, -1):
            self._append(now - k / rate_hz, gap, np.nan)

    def _append(self, t: float, wrench: np.ndarray, speed: float) -> None:
        self._t.append(t)
        self._w.append(wrench)
        self._v.append(speed)

    def add(self, s: LiveState | None) -> None:
        """One poll: ``s`` is the newest live state (None: none at all)."""
        now = self._clock()
        with self._lock:
            fresh = s is not None and s.t_s != self._last_sample_t
            if not fresh:
                self._append(now, np.full(6, np.nan), np.nan)
                return
            self._last_sample_t = s.t_s
            wrench = np.asarray(s.wrench_base, dtype=float) if s.wrench_valid else np.full(6, np.nan)
            self._append(now, wrench, float(s.tcp_speed_m_s))

    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Time relative to now (s, -seconds..0), wrench (N, 6, NaN in gaps), speed (N,)."""
        now = self._clock()
        with self._lock:
            t = np.array(self._t) - now
            keep = t >= -self.seconds - 1.0 / self.rate_hz  # polls slower than rate_hz leave older slots
            return t[keep], np.array(self._w)[keep], np.array(self._v)[keep]


def _points(label: str, color: str) -> viser.uplot.Series:
    """A series drawn as dense points: a missing sample (NaN) is a visible gap."""
    return viser.uplot.Series(label=label, stroke="rgba(0,0,0,0)", width=1,
                              points={"show": True, "size": 3, "stroke": color, "fill": color, "width": 0})


class LiveView:
    """The live scene, plots, status bar, banner and event log of one client."""

    def __init__(self, ctx: ClientContext, model: mujoco.MjModel, window_s: float):
        self.ctx = ctx
        gui, scene = ctx.client.gui, ctx.client.scene
        self.replaying = ""  # what is being replayed, "" for the live arm
        self.followers: list[Callable[[ModelScene], None]] = []
        # Shadow passes re-render the scene per light on every change; a
        # software-rendered browser then answers buttons hundreds of ms late.
        scene.configure_default_lights(enabled=True, cast_shadow=False)
        self.arm = ModelScene(scene, model, root="/robot")
        self.tcp = scene.add_frame("/tcp", axes_length=0.08, axes_radius=0.004)
        self.force = ForceArrow(scene, "/force", FORCE_ARROW_M_PER_N)
        self._arrow_force = np.zeros(3)
        self._arrow_origin = np.zeros(3)
        self._drawn_q: np.ndarray | None = None
        self._drawn_tcp = np.full(7, np.inf)  # position (m) and wxyz last drawn
        scene.add_grid("/grid", width=2.0, height=2.0, cell_size=0.1, position=(0.0, 0.0, -0.0005))

        self.banner = gui.add_html("", order=-1.0, visible=False)
        self._banner_state = ""
        self.stopped_at = ""  # set when the appliance stopped: the banner says so from then on
        with gui.add_folder("Status", order=0):
            self.status = gui.add_html("<b>Mode</b> …")
            self.stop = gui.add_button("STOP", color="red", hint="latch the e-stop: the arm holds where it is")
            self.reset = ctx.needs_control(gui.add_button("Reset e-stop", hint="leave the e-stop into hold"))
        self.stop.on_click(ctx.guard(lambda: ctx.api.estop(who=ctx.who, why="the STOP button"), "STOP failed"))
        self.reset.on_click(ctx.controlled(lambda: ctx.api.reset(who=ctx.who)))
        with gui.add_folder("Event log", order=1.0):
            self.event_log = gui.add_html(events_html([]))
        self._events_seq = -1

        empty = (np.array([-window_s, 0.0]), np.full(2, np.nan))
        scales = time_axis(window_s)
        with gui.add_folder("Live plots", order=3, expand_by_default=True):
            self.plot_normal = gui.add_uplot(
                empty, (viser.uplot.Series(label="t (s)"), _points("Fz (N)", "red")), title="Normal force (N)",
                aspect=3.0, scales=scales,
            )
            self.plot_wrench = gui.add_uplot(
                (empty[0],) + (empty[1],) * 3,
                (viser.uplot.Series(label="t (s)"), _points("Fx", "red"), _points("Fy", "green"), _points("Fz", "blue")),
                title="Contact force (N)", aspect=3.0, scales=scales,
            )
            self.plot_speed = gui.add_uplot(
                empty, (viser.uplot.Series(label="t (s)"), _points("v (m/s)", "purple")), title="TCP speed (m/s)",
                aspect=3.0, scales=scales,
            )
        self.window_s = window_s

    def update_scene(self, s: LiveState) -> None:
        if self.replaying:
            self._drawn_q = None  # the replay moves the drawing: redraw the live arm when it ends
        else:
            q = np.asarray(s.q_rad, dtype=float)
            if self._drawn_q is None or np.max(np.abs(q - self._drawn_q)) > ARM_DEADBAND_RAD:
                self.arm.update(q)
                self._drawn_q = q.copy()
        pose = np.asarray(s.tcp_pose)
        wxyz = np.empty(4)
        mujoco.mju_mat2Quat(wxyz, np.ascontiguousarray(pose[:3, :3]).ravel())
        tcp = np.concatenate([pose[:3, 3], wxyz])
        if np.max(np.abs(tcp - self._drawn_tcp)) > TCP_DEADBAND:
            self.tcp.position = pose[:3, 3]
            self.tcp.wxyz = wxyz
            self._drawn_tcp = tcp
        f = np.asarray(s.wrench_base[:3], dtype=float)
        if s.wrench_valid and np.linalg.norm(f) >= MIN_ARROW_N:
            # Sensor noise alone would redraw the scene every update (costly in
            # a software-rendered browser): move the arrow on visible changes only.
            if (not self.force.visible or np.linalg.norm(f - self._arrow_force) > ARROW_DEADBAND_N
                    or np.linalg.norm(pose[:3, 3] - self._arrow_origin) > ARROW_DEADBAND_M):
                self.force.show(pose[:3, 3], f)
                self._arrow_force, self._arrow_origin = f, pose[:3, 3].copy()
        elif self.force.visible:
            self.force.hide()
        for follow in self.followers:
            follow(self.arm)

    def update_status(self, status: LinkStatus, estop: EstopInfo | None = None) -> None:
        owner = self.ctx.arbiter.owner
        control = "<b>you</b>" if owner == self.ctx.client_id else (
            "nobody" if owner is None else f"browser {owner} (read-only here)")
        content = status_html(status, control)
        if self.status.content != content:
            self.status.content = content
        self.ctx.set_stopped(estop is not None or status.mode in ("stopped", "off"))
        self.show_banner(estop)
        for listener in list(self.ctx.status_listeners):
            listener(status)

    def show_banner(self, estop: EstopInfo | None = None) -> None:
        if self.stopped_at:
            content = stopped_banner_html(self.stopped_at)
        elif estop is not None:
            content = estop_banner_html(estop)
        elif self.replaying:
            content = replay_banner_html(self.replaying)
        else:
            content = ""
        if content != self._banner_state:
            self._banner_state = content
            self.banner.content = content
            self.banner.visible = bool(content)

    def update_events(self, events: list[Event]) -> None:
        seq = events[-1].seq if events else 0
        if seq != self._events_seq:
            self._events_seq = seq
            self.event_log.content = events_html(events)

    def update_plots(self, t: np.ndarray, w: np.ndarray, v: np.ndarray) -> None:
        if len(t) < 2:
            return
        self.plot_normal.data = (t, w[:, 2])
        self.plot_wrench.data = (t, w[:, 0], w[:, 1], w[:, 2])
        self.plot_speed.data = (t, v)


class LiveUpdater:
    """Polls the API and updates every registered LiveView; ``on_events(new)`` gets new events."""

    def __init__(self, api, scene_hz: float = 30.0, status_hz: float = 10.0, window_s: float = 10.0):
        self.api = api
        self.scene_hz = scene_hz
        self.status_every = max(1, round(scene_hz / status_hz))
        self.window = RollingWindow(window_s, scene_hz)
        self._views: dict[int, LiveView] = {}
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="panel-live", daemon=True)
        self.ticks = 0
        self.scene_updates = 0
        self.events: list[Event] = []  # the appliance's kept events, oldest first
        self.on_events: Callable[[list[Event]], None] = lambda new: None

    def add(self, client_id: int, view: LiveView) -> None:
        with self._lock:
            self._views[client_id] = view
        self._show_events(view)

    def remove(self, client_id: int) -> None:
        with self._lock:
            self._views.pop(client_id, None)

    def views(self) -> list[LiveView]:
        with self._lock:
            return list(self._views.values())

    def start(self) -> None:
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=2.0)

    def refresh_status(self, view: LiveView) -> None:
        """Update one view's status bar now (right after an action of its client)."""
        if self._stop.is_set():
            return
        try:
            view.update_status(self.api.link_status(), self.api.estop_info())
            new = self._poll_events()
            self._show_events(view)
            if new:
                self.on_events(new)
        except Exception:  # noqa: BLE001 - the next periodic update retries
            log.exception("status refresh failed")

    def _show_events(self, view: LiveView) -> None:
        view.update_events(self.events)

    def _run(self) -> None:
        period = 1.0 / self.scene_hz
        next_t = time.monotonic()
        while not self._stop.is_set():
            try:
                self._tick()
            except Exception:  # noqa: BLE001 - a failed update must not end the live view
                log.exception("live update failed")
            next_t += period
            delay = next_t - time.monotonic()
            if delay < 0:
                next_t = time.monotonic()
                delay = 0
            self._stop.wait(delay)

    def _poll_events(self) -> list[Event]:
        """The events new since the last poll (each returned to one caller only: whoever polls
        passes them to ``on_events``, or the lists of every browser miss a change of the store)."""
        with self._lock:
            last = self.events[-1].seq if self.events else 0
            new = self.api.events(last)
            if new:
                self.events = (self.events + new)[-EVENTS_SHOWN:]
        return new

    def _tick(self) -> None:
        views = self.views()
        state = self.api.live_state()
        self.window.add(state)
        if state is not None:
            for view in views:
                with view.ctx.client.atomic():
                    view.update_scene(state)
            self.scene_updates += 1
        if self.ticks % self.status_every == 0:
            status = self.api.link_status()
            estop = self.api.estop_info()
            new = self._poll_events()
            t, w, v = self.window.arrays()
            for view in views:
                view.update_status(status, estop)
                view.update_plots(t, w, v)
                self._show_events(view)
            if new:
                self.on_events(new)
        self.ticks += 1
