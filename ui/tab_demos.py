"""Demonstrations tab: kinesthetic recording, the episode list, replay in the
3D view, an episode's plots, soft delete, the scripted demonstrator and the
draggable hand that pushes the emulated arm in teach mode."""
from __future__ import annotations

import threading
import time
from typing import Callable

import numpy as np
import viser.uplot

from appliance.api import EpisodeInfo
from appliance.errors import UserError
from ui.client_context import ClientContext
from ui.format import table_html
from ui.live import LiveView
from ui.model_scene import ModelScene
from ui.preview import motion_preview

HAND_N_PER_M = 300.0  # drag offset -> push force: 5 cm pulls with 15 N
HAND_MAX_N = 40.0
REPLAY_HZ = 20.0  # joint-angle updates per second: each redraws the software-rendered 3D view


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


def episodes_html(episodes: list[EpisodeInfo]) -> str:
    if not episodes:
        return "<i>no demonstrations yet</i>"
    rows = [(e.episode_id, e.name, e.board, e.duration_s, e.peak_force_n,
             "FLAGGED: " + "; ".join(e.flags) if e.flags else "-") for e in episodes]
    return table_html(("id", "name", "board", "duration (s)", "peak force (N)", "flag"), rows)


def episode_label(e: EpisodeInfo) -> str:
    return f"{e.episode_id}: {e.name}" + (" (flagged)" if e.flags else "")


CUSTOM_BOARD = "custom…"


class BoardChoice:
    """A board preset dropdown with a custom option (a free name, shown only when chosen)."""

    def __init__(self, gui, presets, label: str = "Board"):
        options = [p.name for p in presets] + [CUSTOM_BOARD]
        hint = "; ".join(f"{p.name}: {p.description}" for p in presets)
        self.dropdown = gui.add_dropdown(label, options, initial_value=options[0], hint=hint)
        self.custom = gui.add_text("Custom board", "", visible=False, hint="the board's name as it is labelled")
        self.dropdown.on_update(lambda _e: setattr(self.custom, "visible", self.dropdown.value == CUSTOM_BOARD))

    @property
    def value(self) -> str:
        if self.dropdown.value == CUSTOM_BOARD:
            name = self.custom.value.strip()
            if not name:
                raise UserError("type the custom board's name, or choose a preset")
            return name
        return self.dropdown.value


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
            board = BoardChoice(gui, api.board_presets())
            start = ctx.needs_control(gui.add_button("Start recording", hint="record what the arm does; switch to Teach first"))
            stop = ctx.needs_control(gui.add_button("Stop recording"))
            scripted = ctx.needs_control(gui.add_button("Run scripted demonstrator"), motion=True)
            use_hand = ctx.needs_control(gui.add_checkbox("Teach with the hand (emulator)", False))
            recording = gui.add_markdown("")
            progress = gui.add_progress_bar(0.0, visible=False)
        with gui.add_folder("Episodes"):
            table = gui.add_html(episodes_html([]))
            refresh = gui.add_button("Refresh list")
            chosen = gui.add_dropdown("Episode", ["(none)"])
            replay = gui.add_button("Replay in 3D", hint="show the recorded joint angles in the 3D view")
            stop_replay = gui.add_button("Stop replay", visible=False)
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
        content = episodes_html(episodes)
        if table.content != content:
            table.content = content
        options = list(by_label) or ["(none)"]
        current = chosen.value
        if tuple(chosen.options) != tuple(options):
            chosen.options = options
        if chosen.value != (current if current in options else options[-1]):
            chosen.value = current if current in options else options[-1]

    def selected() -> EpisodeInfo:
        episode = by_label.get(chosen.value)
        if episode is None:
            raise UserError("choose an episode first")
        return episode

    def show_plot() -> None:
        curves = episode_curves(api.episode_arrays(selected().episode_id))
        if curves is not None:
            plot.data = curves

    def saved_text(info: EpisodeInfo) -> str:
        text = f"saved episode {info.episode_id} ({info.duration_s:.1f} s, peak {info.peak_force_n:.1f} N)"
        if info.flags:
            text += f" — **FLAGGED: {'; '.join(info.flags)}** (kept; left out of imitation and exports unless chosen)"
        return text

    def start_recording() -> None:
        eid = api.start_recording(name.value.strip(), task.value.strip(), board.value)
        recording.content = f"● recording episode {eid}"

    def stop_recording() -> None:
        info = api.stop_recording()
        recording.content = saved_text(info)
        refresh_list()

    def run_scripted() -> None:
        progress.visible, progress.value = True, 0.0
        recording.content = "scripted demonstrator running"

        def report(fraction: float, phase: str) -> None:
            # called at every look at the hand (100 per second): send only what the operator sees change
            text = f"scripted demonstrator: {phase} ({100.0 * fraction:.0f} %)"
            if text != recording.content:
                progress.value = round(100.0 * fraction)
                recording.content = text

        try:
            info = api.run_scripted_demonstrator(board.value, report, name=name.value.strip())
        except Exception as exc:
            recording.content = f"**the scripted demonstration failed:** {exc}"
            refresh_list()
            raise
        finally:
            progress.visible = False
        recording.content = saved_text(info)
        refresh_list()
        chosen.value = episode_label(info)

    def run_replay() -> None:
        episode = selected()
        arrays = api.episode_arrays(episode.episode_id)
        t, q = pick(arrays, "t_s"), pick(arrays, "joint_position_rad")
        if t is None or q is None or len(t) == 0:
            raise UserError("this episode has no joint angles to replay")
        replays["stop"].set()
        replays["stop"] = threading.Event()
        what = f"episode {episode.episode_id} ({episode.name})"
        threading.Thread(target=_replay, args=(view, t - t[0], q, what, replays["stop"], replay_shown),
                         daemon=True, name="panel-replay").start()

    def replay_shown(active: bool) -> None:
        replay.visible, stop_replay.visible = not active, active
        view.show_banner(ctx.api.estop_info())

    replays = {"stop": threading.Event()}
    def toggle_hand() -> None:
        hand.gizmo.visible = bool(use_hand.value)

    controlled_toggle = ctx.controlled(toggle_hand)

    def hand_box_changed(event) -> None:
        if event.client is None:  # the panel unticked it itself (below): no control needed
            toggle_hand()
        else:
            controlled_toggle(event)

    last_mode = {"mode": ""}

    def hand_only_in_teach(status) -> None:
        # The hand pushes in teach mode only: when the arm leaves it (hold, a stroke, an e-stop),
        # the box unticks and the gizmo goes, rather than staying as a handle that does nothing.
        left_teach = last_mode["mode"] == "teach" and status.mode != "teach"
        last_mode["mode"] = status.mode
        if left_teach and use_hand.value:
            use_hand.value = False

    def confirm_delete() -> None:
        episode = selected()
        modal = gui.add_modal(f"Delete episode {episode.episode_id}?")
        with modal:
            gui.add_markdown(f"**{episode.name}** ({episode.duration_s:.1f} s) is hidden from lists; the file is kept.")
            yes = gui.add_button("Delete", color="orange")
            no = gui.add_button("Cancel")

        def do_delete() -> None:
            modal.close()
            api.delete_episode(episode.episode_id, who=ctx.who)
            refresh_list()

        yes.on_click(ctx.controlled(do_delete))
        no.on_click(lambda _e: modal.close())

    start.on_click(ctx.controlled(start_recording))
    stop.on_click(ctx.controlled(stop_recording))
    scripted.on_click(
        ctx.confirm_motion("scripted demonstrator",
                           lambda: motion_preview(api, "scripted_demonstrator", board=board.value), run_scripted)
    )
    use_hand.on_update(hand_box_changed)
    ctx.status_listeners.append(hand_only_in_teach)
    refresh.on_click(ctx.guard(refresh_list))
    chosen.on_update(ctx.guard(show_plot))
    replay.on_click(ctx.guard(run_replay))
    stop_replay.on_click(lambda _e: replays["stop"].set())
    delete.on_click(ctx.controlled(confirm_delete))
    ctx.episode_listeners.append(ctx.guard(refresh_list))
    ctx.guard(refresh_list)()


def _replay(view: LiveView, t: np.ndarray, q: np.ndarray, what: str, stop: threading.Event,
            shown: Callable[[bool], None]) -> None:
    """Show the recorded joint angles in the 3D view at their own pace (labelled as a replay), then go back to live."""
    view.replaying = what
    shown(True)
    try:
        start = time.monotonic()
        while not stop.is_set():
            elapsed = time.monotonic() - start
            i = int(np.searchsorted(t, elapsed))
            if i >= len(t):
                break
            view.arm.update(q[i])
            time.sleep(1.0 / REPLAY_HZ)
    finally:
        view.replaying = ""
        shown(False)
