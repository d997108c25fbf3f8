"""Trials tab: incremental, active, transfer and domain-randomisation trials on the
ball-in-a-cup and basketball tasks (the appliance's TrialService, ``api.trials``).

Choose task, method and environments; start, pause, resume, stop; watch the reward of every
rollout and the latest evaluation of the model over the task-parameter range; see the latest
rollout replayed in the 3D view (arm, cup or holder, ball; beside the live robot); and, for
target rollouts on the robot, confirm each before it moves ("Run it") and enter its outcome
in the dialog that opens (target "emulator": the emulator scores them).
"""
from __future__ import annotations

import logging
import threading
import time

import mujoco
import numpy as np
import viser
import viser.uplot

from appliance.errors import UserError
from ui.client_context import ClientContext
from ui.model_scene import ModelScene

log = logging.getLogger(__name__)

TASKS = ("ball-in-a-cup", "basketball")
METHODS = ("incremental", "active", "transfer", "dr")
ENVIRONMENTS = ("1", "2", "3", "4", "5")
SCENE_OFFSET_M = (1.3, 1.0, 0.0)     # the trial's scene stands to the right of the live robot (initial camera)
POLL_S = 0.5
REPLAY_FPS = 12.0


def supports_trials(api) -> bool:
    return getattr(api, "trials", None) is not None


def trial_options(method: str, environment: str, source: str, target_env: str, target: str, seed: float,
                  budget: float, replications: float, range_from: float = 0.0, range_to: float = 0.0) -> dict:
    """The TrialService options of the form's values (only those the method takes)."""
    options = {"seed": int(seed)}
    if method != "dr" and range_from > 0 and range_to > 0:
        options["grid_range"] = (float(range_from), float(range_to))
    if int(budget) > 0:
        options["budget"] = int(budget)
    options["replications"] = int(replications)
    if method in ("incremental", "active"):
        options["environment"] = int(environment)
    if method == "transfer":
        options.update(source_environment=int(source), target_environment=int(target_env), target=target)
    return options


def status_markdown(status) -> str:
    if status.trial_id is None and status.state == "idle":
        return "_no trial running_"
    head = f"**Trial {status.trial_id if status.trial_id is not None else '-'}** {status.kind} · {status.task} · " \
           f"`{status.state}` · {status.rollouts} rollouts"
    lines = [head]
    if status.message:
        lines.append(status.message)
    if status.report_path:
        lines.append(f"Report: `{status.report_path}`")
    return "  \n".join(lines)


class TaskScene(ModelScene):
    """A task's MuJoCo model drawn like the live robot, with its free ball placed too."""

    def __init__(self, scene: viser.SceneApi, model: mujoco.MjModel, root: str):
        super().__init__(scene, model, root)
        self._ball_qpos = int(model.jnt_qposadr[model.joint("ball").id])
        # geoms welded to the world (floor, basket) are placed once, not on every frame
        self._static = [(g, f) for g, f in self._frames if model.body_weldid[model.geom_bodyid[g]] == 0]
        self._frames = [(g, f) for g, f in self._frames if model.body_weldid[model.geom_bodyid[g]] != 0]

    def set_visible(self, visible: bool) -> None:
        for _, frame in self._frames + self._static:
            frame.visible = visible

    def place_static(self) -> None:
        """Re-place the world's geoms (the basket moves with the basket distance)."""
        mujoco.mj_kinematics(self._model, self._data)
        moving, self._frames = self._frames, self._static
        self._place()
        self._frames = moving

    def show(self, q_rad, ball_position, ball_wxyz) -> None:
        self._data.qpos[self._ball_qpos:self._ball_qpos + 3] = ball_position
        self._data.qpos[self._ball_qpos + 3:self._ball_qpos + 7] = ball_wxyz
        self.update(q_rad)


class TrialsTab:
    """The tab of one client; close() ends its update thread."""

    def __init__(self, ctx: ClientContext, tab):
        self.ctx = ctx
        self.service = ctx.api.trials
        gui = ctx.client.gui
        with tab:
            with gui.add_folder("Trial"):
                self.task = gui.add_dropdown("Task", TASKS)
                self.method = gui.add_dropdown("Method", METHODS)
                self.environment = gui.add_dropdown("Environment", ENVIRONMENTS)
                self.source = gui.add_dropdown("Source env", ENVIRONMENTS, initial_value="2")
                self.target_env = gui.add_dropdown("Target env", ENVIRONMENTS)
                self.target = gui.add_dropdown("Target", ("simulation", "emulator", "operator"))
                self.seed = gui.add_number("Seed", 0, min=0, step=1)
                self.budget = gui.add_number("Budget / search", 0, min=0, step=1, hint="0: the method's default")
                self.replications = gui.add_number("Replications", 1, min=1, step=1)
                self.range_from = gui.add_number("Range from (cm)", 0, min=0, step=1, hint="0: the task's whole range")
                self.range_to = gui.add_number("Range to (cm)", 0, min=0, step=1, hint="0: the task's whole range")
                self.new = gui.add_checkbox("New trial", False, hint="off: resume an unfinished one with these settings")
                self.start = ctx.needs_control(gui.add_button("Start trial", color="green"))
                self.pause = ctx.needs_control(gui.add_button("Pause"))
                self.resume = ctx.needs_control(gui.add_button("Resume"))
                self.stop_button = ctx.needs_control(gui.add_button("Stop", color="red"))
            self.status = gui.add_markdown("_no trial running_")
            self.rewards = gui.add_uplot((np.zeros(1), np.zeros(1)),
                                         (viser.uplot.Series(label="rollout"),
                                          viser.uplot.Series(label="reward", stroke="blue", width=0, points={"size": 4})),
                                         title="Reward of every rollout", aspect=2.0,
                                         scales={"x": {"time": False}, "y": {"range": [0, 1]}})
            self.general = gui.add_uplot((np.zeros(1), np.zeros(1), np.zeros(1)),
                                         (viser.uplot.Series(label="task parameter"),
                                          viser.uplot.Series(label="mean reward", stroke="blue", width=2),
                                          viser.uplot.Series(label="success", stroke="green", width=2)),
                                         title="Generalisation (latest evaluation)", aspect=2.0,
                                         scales={"x": {"time": False}, "y": {"range": [0, 1]}})
            with gui.add_folder("3D view"):
                self.follow = gui.add_checkbox("Replay the latest rollout", True)
                self.look = gui.add_button("Look at the trial scene")
                self.replayed = gui.add_markdown("")
            self.log = gui.add_markdown("")
        self.start.on_click(ctx.controlled(self._start))
        self.pause.on_click(ctx.controlled(self.service.pause))
        self.resume.on_click(ctx.controlled(self.service.resume))
        self.stop_button.on_click(ctx.controlled(lambda: threading.Thread(target=self.service.stop, daemon=True).start()))
        self.look.on_click(ctx.guard(self._look))
        self._scenes: dict[str, TaskScene] = {}
        self._root = ctx.client.scene.add_frame("/trial", position=SCENE_OFFSET_M, show_axes=False)
        self._modal = None
        self._stopped = threading.Event()
        self._seen_version = -1
        self._replayed_request = None
        self._thread = threading.Thread(target=self._loop, daemon=True, name=f"trials tab {ctx.client_id}")
        self._thread.start()

    def close(self) -> None:
        self._stopped.set()

    # --- actions -----------------------------------------------------------------------------
    def _start(self) -> None:
        options = trial_options(self.method.value, self.environment.value, self.source.value, self.target_env.value,
                                self.target.value, self.seed.value, self.budget.value, self.replications.value,
                                self.range_from.value, self.range_to.value)
        self.service.start(self.method.value, self.task.value, options, new=bool(self.new.value))
        self._refresh()

    def _look(self) -> None:
        x, y, z = SCENE_OFFSET_M
        camera = self.ctx.client.camera
        camera.position = (x + 1.6, y - 1.2, z + 1.0)
        camera.look_at = (x, y + 0.4, z + 0.5)

    # --- updates -----------------------------------------------------------------------------
    def _loop(self) -> None:
        while not self._stopped.wait(POLL_S):
            try:
                if self.service.version != self._seen_version:
                    self._seen_version = self.service.version
                    self._refresh()
                if self.follow.value:
                    self._replay_latest()
            except Exception:  # noqa: BLE001 - a failed redraw must not end the updates
                log.exception("trials tab update failed")

    def _refresh(self) -> None:
        status = self.service.status()
        self.status.content = status_markdown(status)
        points = self.service.rewards()
        if points:
            self.rewards.data = (np.array([p.seq for p in points], dtype=float),
                                 np.array([p.reward for p in points], dtype=float))
        evaluation = self.service.latest_evaluation()
        if evaluation and evaluation["grid"]:
            order = np.argsort(np.ravel([np.ravel(g)[0] for g in evaluation["grid"]]))
            grid = np.array([np.ravel(evaluation["grid"][i])[0] for i in order], dtype=float)
            self.general.data = (grid, np.array(evaluation["rewards"], dtype=float)[order],
                                 np.array(evaluation["successes"], dtype=float)[order])
        self.log.content = "  \n".join(f"`{line}`" for line in self.service.log()[-6:])
        self._ask_outcome()

    def _ask_outcome(self) -> None:
        pending = self.service.pending_outcome()
        if pending is None or self._modal is not None or not self.ctx.has_control:
            return
        gui = self.ctx.client.gui
        if pending.stage == "confirm":
            self._ask_to_run(pending)
            return
        modal = gui.add_modal(f"Outcome of target rollout {pending.seq + 1}")
        ran = self.service.app is not None
        with modal:
            gui.add_markdown(f"{'The robot ran' if ran else 'Run'} rollout {pending.seq + 1} ({pending.phase}) of "
                             f"{pending.task} at **{pending.parameter}** cm{'' if ran else ' on the robot'}: "
                             "enter what happened.")
            distance = gui.add_number("Miss distance (cm)", 0.0, min=0.0, max=500.0, step=0.5,
                                      hint="0: not measured")
            error = gui.add_markdown("")
            ball_in = gui.add_button("Ball in", color="green")
            missed = gui.add_button("Missed", color="red")
        self._modal = modal

        def enter(text: str) -> None:
            try:
                self.service.enter_outcome(text)
            except UserError as exc:
                error.content = f"**Not saved:** {exc}"
                return
            modal.close()
            self._modal = None

        ball_in.on_click(self.ctx.controlled(lambda: enter("y")))
        missed.on_click(self.ctx.controlled(
            lambda: enter("n" if float(distance.value) <= 0 else f"n {float(distance.value)}")))

    def _ask_to_run(self, pending) -> None:
        """The operator's go before the robot moves to the target rollout's start and runs it."""
        gui = self.ctx.client.gui
        modal = gui.add_modal(f"Run target rollout {pending.seq + 1}?")
        with modal:
            gui.add_markdown(f"The robot moves to the start of rollout {pending.seq + 1} ({pending.phase}) of "
                             f"{pending.task} at **{pending.parameter}** cm and runs it. Clear the workspace first.")
            run = gui.add_button("Run it", color="green")
        self._modal = modal

        def go() -> None:
            modal.close()
            self._modal = None
            try:
                self.service.confirm_rollout()
            except UserError:
                pass  # the trial stopped meanwhile: nothing waits any more

        run.on_click(self.ctx.controlled(go))

    def _replay_latest(self) -> None:
        request = self.service.latest_rollout()
        if request is None or request is self._replayed_request:
            return
        self._replayed_request = request
        replay = self.service.replay(request)
        scene = self._scenes.get(request.task)
        if scene is None:
            scene = self._scenes[request.task] = TaskScene(self.ctx.client.scene, replay.model,
                                                           f"/trial/{request.task}")
        for name, other in self._scenes.items():
            other.set_visible(name == request.task)
        scene.place_static()
        step = max(1, int(round(1.0 / (REPLAY_FPS * (replay.times[1] - replay.times[0])))))
        self.replayed.content = (f"rollout at {request.parameter} (env {request.environment}): reward "
                                 f"{replay.reward:.3f}, {'success' if replay.success else 'no success'}")
        for k in range(0, len(replay.times), step):
            if self._stopped.is_set():
                return
            with self.ctx.client.atomic():
                scene.show(replay.q[k], replay.ball_position[k], replay.ball_quaternion[k])
            time.sleep(1.0 / REPLAY_FPS)


def build_trials_tab(ctx: ClientContext, tab) -> TrialsTab | None:
    if not supports_trials(ctx.api):
        with tab:
            ctx.client.gui.add_markdown("Transfer trials are not available in this appliance.")
        return None
    return TrialsTab(ctx, tab)
