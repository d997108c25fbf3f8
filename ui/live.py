"""The live part of the panel: 3D arm, TCP frame, contact-force arrow,
sliding-window plots and the always-visible status bar.

One ``LiveUpdater`` thread per panel polls the API (``live_state`` at
``scene_hz``, ``link_status`` and the plots at ``status_hz``) and pushes the
result to every admitted client's ``LiveView``.
"""
from __future__ import annotations

import logging
import threading
import time
from collections import deque
from typing import Callable

import mujoco
import numpy as np
import viser
import viser.uplot

from appliance.api import LinkStatus, LiveState
from ui.client_context import ClientContext
from ui.force_arrow import ForceArrow
from ui.model_scene import ModelScene

log = logging.getLogger(__name__)

FORCE_ARROW_M_PER_N = 0.01  # 10 N draws a 0.1 m arrow
MIN_ARROW_N = 0.5
ARROW_DEADBAND_N = 0.3  # redraw the arrow when the force changed by more (N)
ARROW_DEADBAND_M = 0.001  # or the TCP moved by more (m)
_X_SECONDS = {"x": {"time": False}}  # uPlot's x axis is a date by default


def status_markdown(status: LinkStatus, control: str) -> str:
    """The status bar's text."""
    link = f"{status.fri_state} · {status.quality} · {'connected' if status.connected else 'NO DATA'}"
    lines = [
        f"**Mode** `{status.mode.upper()}` &nbsp; **Control** {control}",
        f"**Link** {link}",
        f"**Cycles** {status.cycles} · misses {status.deadline_misses} · p99 {status.latency_p99_us:.0f} µs",
        f"**Dropped** foreign {status.foreign_datagrams} · implausible {status.implausible_measurements}",
        f"**F/T** {status.ft_status} · missing {status.ft_samples_missing}",
    ]
    if status.message:
        lines.append(f"**Last message** {status.message}")
    return "  \n".join(lines)


class SlidingWindow:
    """The last ``seconds`` of live states, for the plots (thread-safe snapshot)."""

    def __init__(self, seconds: float, rate_hz: float):
        self.seconds = seconds
        n = int(seconds * rate_hz) + 1
        self._t: deque = deque(maxlen=n)
        self._w: deque = deque(maxlen=n)
        self._v: deque = deque(maxlen=n)
        self._lock = threading.Lock()

    def add(self, s: LiveState) -> None:
        with self._lock:
            self._t.append(s.t_s)
            self._w.append(np.asarray(s.wrench_base, dtype=float))
            self._v.append(float(s.tcp_speed_m_s))

    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Time relative to now (s, <= 0), wrench (N, 6), speed (N,)."""
        with self._lock:
            if not self._t:
                return np.zeros(0), np.zeros((0, 6)), np.zeros(0)
            t = np.array(self._t)
            return t - t[-1], np.array(self._w), np.array(self._v)


def _series(label: str, color: str) -> viser.uplot.Series:
    return viser.uplot.Series(label=label, stroke=color, width=2)


class LiveView:
    """The live scene, plots and status bar of one client."""

    def __init__(self, ctx: ClientContext, model: mujoco.MjModel, window_s: float):
        self.ctx = ctx
        gui, scene = ctx.client.gui, ctx.client.scene
        self.replaying = False
        self.followers: list[Callable[[ModelScene], None]] = []
        # Shadow passes re-render the scene per light on every change; a
        # software-rendered browser then answers buttons hundreds of ms late.
        scene.configure_default_lights(enabled=True, cast_shadow=False)
        self.arm = ModelScene(scene, model, root="/robot")
        self.tcp = scene.add_frame("/tcp", axes_length=0.08, axes_radius=0.004)
        self.force = ForceArrow(scene, "/force", FORCE_ARROW_M_PER_N)
        self._arrow_force = np.zeros(3)
        self._arrow_origin = np.zeros(3)
        scene.add_grid("/grid", width=2.0, height=2.0, cell_size=0.1, position=(0.0, 0.0, -0.0005))

        with gui.add_folder("Status", order=0):
            self.status = gui.add_markdown("**Mode** …")
            self.stop = gui.add_button("STOP", color="red", hint="latch the e-stop")
            self.reset = ctx.needs_control(gui.add_button("Reset e-stop"))
        self.stop.on_click(ctx.guard(ctx.api.estop, "STOP failed"))
        self.reset.on_click(ctx.controlled(ctx.api.reset))

        empty = (np.zeros(2), np.zeros(2))
        with gui.add_folder("Live plots", order=3, expand_by_default=True):
            self.plot_normal = gui.add_uplot(
                empty, (viser.uplot.Series(label="t (s)"), _series("Fz (N)", "red")), title="Normal force", aspect=3.0, scales=_X_SECONDS
            )
            self.plot_wrench = gui.add_uplot(
                (np.zeros(2),) * 4,
                (viser.uplot.Series(label="t (s)"), _series("Fx", "red"), _series("Fy", "green"), _series("Fz", "blue")),
                title="Contact force (N)",
                aspect=3.0,
                scales=_X_SECONDS,
            )
            self.plot_speed = gui.add_uplot(
                empty, (viser.uplot.Series(label="t (s)"), _series("v (m/s)", "purple")), title="TCP speed", aspect=3.0, scales=_X_SECONDS
            )
        self.window_s = window_s

    def update_scene(self, s: LiveState) -> None:
        if not self.replaying:
            self.arm.update(s.q_rad)
        pose = np.asarray(s.tcp_pose)
        wxyz = np.empty(4)
        mujoco.mju_mat2Quat(wxyz, np.ascontiguousarray(pose[:3, :3]).ravel())
        self.tcp.position = pose[:3, 3]
        self.tcp.wxyz = wxyz
        f = np.asarray(s.wrench_base[:3], dtype=float)
        if np.linalg.norm(f) >= MIN_ARROW_N:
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

    def update_status(self, status: LinkStatus) -> None:
        owner = self.ctx.arbiter.owner
        control = "**you**" if owner == self.ctx.client_id else ("nobody" if owner is None else f"client {owner} (read-only here)")
        self.status.content = status_markdown(status, control)

    def update_plots(self, t: np.ndarray, w: np.ndarray, v: np.ndarray) -> None:
        if len(t) < 2:
            return
        self.plot_normal.data = (t, w[:, 2])
        self.plot_wrench.data = (t, w[:, 0], w[:, 1], w[:, 2])
        self.plot_speed.data = (t, v)


class LiveUpdater:
    """Polls the API and updates every registered LiveView."""

    def __init__(self, api, scene_hz: float = 30.0, status_hz: float = 10.0, window_s: float = 10.0):
        self.api = api
        self.scene_hz = scene_hz
        self.status_every = max(1, round(scene_hz / status_hz))
        self.window = SlidingWindow(window_s, scene_hz)
        self._views: dict[int, LiveView] = {}
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="panel-live", daemon=True)
        self.ticks = 0
        self.scene_updates = 0

    def add(self, client_id: int, view: LiveView) -> None:
        with self._lock:
            self._views[client_id] = view

    def remove(self, client_id: int) -> None:
        with self._lock:
            self._views.pop(client_id, None)

    def start(self) -> None:
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=2.0)

    def refresh_status(self, view: LiveView) -> None:
        """Update one view's status bar now (right after an action of its client)."""
        try:
            view.update_status(self.api.link_status())
        except Exception:  # noqa: BLE001 - the next periodic update retries
            log.exception("status refresh failed")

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

    def _tick(self) -> None:
        with self._lock:
            views = list(self._views.values())
        state = self.api.live_state()
        if state is not None:
            self.window.add(state)
            for view in views:
                with view.ctx.client.atomic():
                    view.update_scene(state)
            self.scene_updates += 1
        if self.ticks % self.status_every == 0:
            status = self.api.link_status()
            t, w, v = self.window.arrays()
            for view in views:
                view.update_status(status)
                view.update_plots(t, w, v)
        self.ticks += 1
