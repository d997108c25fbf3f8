"""Demonstrations tab: kinesthetic recording, the episode list, replay in the
3D view, an episode's plots, soft delete, the scripted demonstrator and the
draggable hand that pushes the emulated arm in teach mode."""
from __future__ import annotations

import threading
import time

import numpy as np
import viser.uplot

from appliance.api import EpisodeInfo
from appliance.errors import UserError
from ui.client_context import ClientContext
from ui.live import LiveView
from ui.model_scene import ModelScene
from ui.preview import motion_preview

HAND_N_PER_M = 300.0  # drag offset -> push force: 5 cm pulls with 15 N
HAND_MAX_N = 40.0
REPLAY_HZ = 30.0


def hand_force(offset_m: np.ndarray) -> np.ndarray:
    """Push force (N, 3) for a drag offset (m), proportional and capped at HAND_MAX_N."""
    force = HAND_N_PER_M * np.asarray(offset_m, dtype=float)
    norm = float(np.linalg.norm(force))
    return force if norm <= HAND_MAX_N else force * (HAND_MAX_N / norm)


PLOT_POINTS = 2000  # an episode's plot is decimated to about this many points


def pick(arrays, *names: str) -> np.ndarray | None:
    """The first of ``names`` in an episode's arrays (a dict or an object with attributes, e.g. recorder's Episode)."""
    for name in names:
        value = arrays.get(name) if isinstance(arrays, dict) else getattr(arrays, name, None)
        if value is not None:
            return np.asarray(value)
    return None


def episode_curves(arrays) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """Time (s from start), contact force magnitude (N) and TCP speed (cm/s), decimated; None without data."""
    t = pick(arrays, "t_s")
    w = pick(arrays, "wrench_ft_base")
    p = pick(arrays, "position_m")
    if t is None or w is None or len(t) < 2:
        return None
    step = max(1, len(t) // PLOT_POINTS)
    t, w = t[::step], w[::step]
    if p is not None:
        p = p[::step]
        speed = 100.0 * np.linalg.norm(np.gradient(p, t, axis=0), axis=1)
    else:
        speed = np.zeros(len(t))
    return t - t[0], np.linalg.norm(w[:, :3], axis=1), speed


def episodes_markdown(episodes: list[EpisodeInfo]) -> str:
    if not episodes:
        return "_no demonstrations yet_"
    rows = "\n".join(
        f"| {e.episode_id} | {e.name} | {e.task} | {e.board} | {e.duration_s:.1f} s | {e.peak_force_n:.1f} N |" for e in episodes
    )
    return f"| id | name | task | board | duration | peak force |\n|---|---|---|---|---|---|\n{rows}"


def episode_label(e: EpisodeInfo) -> str:
    return f"{e.episode_id}: {e.name}"


class HandDrag:
    """A transform gizmo on the plate's handle; dragging it pushes the arm (teach mode)."""

    def __init__(self, ctx: ClientContext, view: LiveView):
        self.ctx = ctx
        self.gizmo = ctx.client.scene.add_transform_controls(
            "/hand", scale=0.15, disable_rotations=True, visible=False, depth_test=False
        )
        self.dragging = False
        self._anchor = np.zeros(3)
        self._refusal: UserError | None = None
        # Sync callbacks run on a thread pool and may arrive out of order: the
        # lock plus the dragging flag keep a late "update" from pushing after "end".
        self._lock = threading.Lock()
        self.gizmo.on_update(self._event)
        view.followers.append(self._follow)

    def _follow(self, arm: ModelScene) -> None:
        if self.gizmo.visible and not self.dragging:
            handle = arm.site_pose("handle")[0]
            self.gizmo.position = handle
            self._anchor = np.array(handle, dtype=float)

    def _event(self, event) -> None:
        with self._lock:
            if event.phase == "start":
                # The anchor is where _follow last put the gizmo: this callback may run
                # after the first move has already changed gizmo.position.
                self.dragging, self._refusal = True, None
            elif event.phase == "end":
                self.dragging = False
                self._push(np.zeros(3))
                if self._refusal is not None:
                    # Viser drops notifications sent while a gizmo is dragged: tell now.
                    self.ctx.notify_error("Hand", self._refusal)
            elif self.dragging:
                self._push(hand_force(np.asarray(self.gizmo.position, dtype=float) - self._anchor))

    def _push(self, force: np.ndarray) -> None:
        try:
            self.ctx.arbiter.require(self.ctx.client_id)
            if np.any(force) and self.ctx.api.link_status().mode != "teach":
                raise UserError("the hand pushes the arm in teach mode only: switch to Teach first")
            self.ctx.api.push_hand(force)
        except UserError as exc:
            if self._refusal is None and np.any(force):
                self._refusal = exc


def build_demos_tab(ctx: ClientContext, tab, view: LiveView) -> None:
    gui, api = ctx.client.gui, ctx.api
    hand = HandDrag(ctx, view)
    with tab:
        with gui.add_folder("Record"):
            name = gui.add_text("Name", "demo")
            task = gui.add_text("Task", "planing")
            board = gui.add_text("Board", "A")
            start = ctx.needs_control(gui.add_button("Start recording"))
            stop = ctx.needs_control(gui.add_button("Stop recording"))
            scripted = ctx.needs_control(gui.add_button("Run scripted demonstrator"))
            use_hand = ctx.needs_control(gui.add_checkbox("Teach with the hand (emulator)", False))
            recording = gui.add_markdown("")
            progress = gui.add_progress_bar(0.0, visible=False)
        with gui.add_folder("Episodes"):
            table = gui.add_markdown(episodes_markdown([]))
            refresh = gui.add_button("Refresh list")
            chosen = gui.add_dropdown("Episode", ["(none)"])
            replay = gui.add_button("Replay in 3D")
            delete = ctx.needs_control(gui.add_button("Delete episode", color="orange"))
            plot = gui.add_uplot(
                (np.zeros(2),) * 3,
                (viser.uplot.Series(label="t (s)"), viser.uplot.Series(label="|F| (N)", stroke="red", width=2),
                 viser.uplot.Series(label="v (cm/s)", stroke="purple", width=2)),
                title="Episode",
                aspect=2.0,
                scales={"x": {"time": False}},
            )

    by_label: dict[str, EpisodeInfo] = {}

    def refresh_list() -> None:
        episodes = api.episodes("demonstration")
        by_label.clear()
        by_label.update({episode_label(e): e for e in episodes})
        table.content = episodes_markdown(episodes)
        options = list(by_label) or ["(none)"]
        current = chosen.value
        chosen.options = options
        chosen.value = current if current in options else options[-1]
        for listener in ctx.episode_listeners:
            listener()

    def selected() -> EpisodeInfo:
        episode = by_label.get(chosen.value)
        if episode is None:
            raise UserError("choose an episode first")
        return episode

    def show_plot() -> None:
        curves = episode_curves(api.episode_arrays(selected().episode_id))
        if curves is not None:
            plot.data = curves

    def start_recording() -> None:
        eid = api.start_recording(name.value.strip(), task.value.strip(), board.value.strip())
        recording.content = f"● recording episode {eid}"

    def stop_recording() -> None:
        info = api.stop_recording()
        recording.content = f"saved episode {info.episode_id} ({info.duration_s:.1f} s, peak {info.peak_force_n:.1f} N)"
        refresh_list()

    def run_scripted() -> None:
        progress.visible = True
        recording.content = "scripted demonstrator running"
        try:
            info = api.run_scripted_demonstrator(board.value.strip(), lambda f, _m: setattr(progress, "value", 100.0 * f))
        finally:
            progress.visible = False
        recording.content = f"saved episode {info.episode_id} ({info.duration_s:.1f} s, peak {info.peak_force_n:.1f} N)"
        refresh_list()
        chosen.value = episode_label(info)

    def run_replay() -> None:
        arrays = api.episode_arrays(selected().episode_id)
        t, q = pick(arrays, "t_s"), pick(arrays, "joint_position_rad")
        if t is None or q is None or len(t) == 0:
            raise UserError("this episode has no joint angles to replay")
        threading.Thread(target=_replay, args=(view, t - t[0], q), daemon=True, name="panel-replay").start()

    def toggle_hand() -> None:
        hand.gizmo.visible = bool(use_hand.value)

    def confirm_delete() -> None:
        episode = selected()
        modal = gui.add_modal(f"Delete episode {episode.episode_id}?")
        with modal:
            gui.add_markdown(f"**{episode.name}** ({episode.duration_s:.1f} s) is hidden from lists; the file is kept.")
            yes = gui.add_button("Delete", color="orange")
            no = gui.add_button("Cancel")

        def do_delete() -> None:
            modal.close()
            api.delete_episode(episode.episode_id)
            refresh_list()

        yes.on_click(ctx.controlled(do_delete))
        no.on_click(lambda _e: modal.close())

    start.on_click(ctx.controlled(start_recording))
    stop.on_click(ctx.controlled(stop_recording))
    scripted.on_click(
        ctx.confirm_motion("scripted demonstrator", lambda: motion_preview(api, "scripted_demonstrator", board=board.value), run_scripted)
    )
    use_hand.on_update(ctx.controlled(toggle_hand))
    refresh.on_click(ctx.guard(refresh_list))
    chosen.on_update(ctx.guard(show_plot))
    replay.on_click(ctx.guard(run_replay))
    delete.on_click(ctx.controlled(confirm_delete))
    ctx.guard(refresh_list)()


def _replay(view: LiveView, t: np.ndarray, q: np.ndarray) -> None:
    """Show the recorded joint angles in the 3D view at their own pace, then go back to live."""
    view.replaying = True
    try:
        start = time.monotonic()
        while True:
            elapsed = time.monotonic() - start
            i = int(np.searchsorted(t, elapsed))
            if i >= len(t):
                break
            view.arm.update(q[i])
            time.sleep(1.0 / REPLAY_HZ)
    finally:
        view.replaying = False
