"""Transfer trials run by the appliance for the panel: one trial at a time in a background
thread, with pause / resume / stop, a live view of its rollouts, and the operator's outcome
dialog for target rollouts on the robot.

The panel's Trials tab calls only this object (``Appliance.trials``); every trial goes
through trial_session.run_trial, exactly as ``appliance trial`` runs it, so what the panel
starts the CLI can resume and the other way round. With the appliance attached (``app``), a
transfer trial's target rollouts run on its robot (appliance/trials/robot_rollout.py): on
the emulator, scored by it (target "emulator"); with target "operator" each waits for the
operator's confirmation before anything moves (the dialog's "Run it"), runs, and then waits
for the outcome.
"""
from __future__ import annotations

import threading
from collections import deque
from dataclasses import dataclass
from pathlib import Path

from appliance.errors import UserError
from appliance.store import SessionStore
from appliance.trials.operator_outcome import parse_outcome, record_outcome
from appliance.trials.skill_tasks import RolloutRequest, RolloutResult, new_physics, simulate
from appliance.trials.trial_runner import TrialControl
from appliance.trials.trial_session import make_settings, run_trial
from appliance.trials.trial_store import TrialStore

LOG_LINES = 200


@dataclass(frozen=True)
class TrialStatus:
    trial_id: int | None
    kind: str
    task: str
    state: str            # "idle", "running", "paused", "waiting for the operator", "complete", "stopped", "failed"
    rollouts: int
    message: str
    report_path: str


@dataclass(frozen=True)
class PendingOutcome:
    """A target rollout waiting for the operator: run it on the robot, then enter the outcome."""
    trial_id: int
    seq: int
    phase: str
    task: str
    parameter: float | tuple
    stage: str = "outcome"  # "confirm": waiting for "run it" before the robot moves


@dataclass(frozen=True)
class RolloutReplay:
    """A re-simulated rollout: the task's MjModel (its basket moved to the rollout's), times
    (T,) s, arm joints (T, 7) rad, ball position (T, 3) m and orientation (T, 4) wxyz."""
    model: object
    times: object
    q: object
    ball_position: object
    ball_quaternion: object
    reward: float
    success: bool


@dataclass(frozen=True)
class RolloutPoint:
    seq: int
    phase: str
    reward: float
    success: bool


class TrialService:
    def __init__(self, data_dir: str | Path, app=None):
        self.data_dir = Path(data_dir)
        self.app = app  # appliance.service.Appliance: target rollouts on its robot
        self._lock = threading.Lock()
        self._thread: threading.Thread | None = None
        self._control: TrialControl | None = None
        self._status = TrialStatus(None, "", "", "idle", 0, "", "")
        self._points: list[RolloutPoint] = []
        self._latest: RolloutRequest | None = None
        self._evaluation: dict | None = None
        self._log: deque[str] = deque(maxlen=LOG_LINES)
        self._pending: PendingOutcome | None = None
        self._answer: RolloutResult | None = None
        self._answered = threading.Event()
        self._version = 0
        self._replay_lock = threading.Lock()
        self._status_lock = threading.Lock()
        self._replay_scenes: dict = {}

    # --- starting and controlling ------------------------------------------------------
    def start(self, kind: str, task: str, options: dict | None = None, new: bool = False) -> TrialStatus:
        """Start (or resume, if one with the same settings is unfinished) a trial in the background."""
        settings = make_settings(kind, task=task, **(options or {}))
        with self._lock:
            if self._thread is not None and self._thread.is_alive():
                raise UserError(f"trial {self._status.trial_id} is still running: stop it first")
            self._control = TrialControl()
            self._points, self._latest, self._evaluation, self._pending = [], None, None, None
            self._log.clear()
            self._status = TrialStatus(None, kind, task, "running", 0, "starting", "")
            self._thread = threading.Thread(target=self._run, args=(kind, settings, new), daemon=True,
                                            name=f"trial {kind} {task}")
            self._thread.start()
        return self.status()

    def pause(self) -> None:
        with self._lock:
            self._require_running()
            self._control.pause()
            self._set(state="paused")

    def resume(self) -> None:
        with self._lock:
            self._require_running()
            self._control.resume()
            self._set(state="waiting for the operator" if self._pending else "running")

    def stop(self, timeout_s: float = 30.0) -> None:
        """Stop the running trial after its current rollout (it stays resumable)."""
        thread = self._thread
        if self._control is not None:
            self._control.stop()
        self._answered.set()          # a trial waiting for the operator stops too
        if thread is not None:
            thread.join(timeout_s)

    def wait(self, timeout_s: float | None = None) -> TrialStatus:
        thread = self._thread
        if thread is not None:
            thread.join(timeout_s)
        return self.status()

    def _require_running(self) -> None:
        if self._thread is None or not self._thread.is_alive():
            raise UserError("no trial is running")

    # --- what the panel shows -------------------------------------------------------------
    def status(self) -> TrialStatus:
        return self._status

    @property
    def version(self) -> int:
        """Grows with every change the panel may want to draw."""
        return self._version

    def rewards(self) -> list[RolloutPoint]:
        with self._lock:
            return list(self._points)

    def latest_rollout(self) -> RolloutRequest | None:
        return self._latest

    def latest_evaluation(self) -> dict | None:
        """The newest evaluation of a model over the grid: grid, rewards, successes, phase."""
        return self._evaluation

    def log(self) -> list[str]:
        with self._lock:
            return list(self._log)

    def trials(self) -> list[dict]:
        with TrialStore(self.data_dir) as store:
            return [{"trial_id": t.id, "kind": t.kind, "task": t.task, "status": t.status, "settings": t.settings,
                     "rollouts": store.count("trial_rollouts", t.id)} for t in reversed(store.trials())]

    def replay(self, request: RolloutRequest) -> "RolloutReplay":
        """The rollout re-simulated (deterministic) for drawing, on the panel's own scenes."""
        key = (request.task, request.environment)
        with self._replay_lock:
            if key not in self._replay_scenes:
                self._replay_scenes[key] = new_physics(request.task, request.environment)
            scene = self._replay_scenes[key]
            trace, score = simulate(request, scene)
            return RolloutReplay(scene.scene.model, trace.times, trace.q, trace.ball_position, trace.ball_quaternion,
                                 float(score.reward), bool(score.success))

    # --- the operator's outcome -------------------------------------------------------------
    def pending_outcome(self) -> PendingOutcome | None:
        return self._pending

    def enter_outcome(self, text: str) -> None:
        """The operator's outcome of the waiting target rollout (e.g. "y", "n 12")."""
        pending = self._pending
        if pending is None:
            raise UserError("no target rollout is waiting for an outcome")
        if pending.stage == "confirm":
            raise UserError(f"target rollout {pending.seq + 1} has not run yet: confirm it first")
        self._answer = parse_outcome(text, pending.task)
        self._answered.set()

    def confirm_rollout(self) -> None:
        """The operator's go for the waiting target rollout: the robot moves to its start and runs it."""
        pending = self._pending
        if pending is None or pending.stage != "confirm":
            raise UserError("no target rollout is waiting to run")
        self._answered.set()

    # --- the trial thread ---------------------------------------------------------------------
    def _run(self, kind: str, settings, new: bool) -> None:
        try:
            outcome = run_trial(self.data_dir, kind, settings, new=new, progress=self._say, control=self._control,
                                operator=self._target(settings), listener=self._rollout_done,
                                on_start=self._started)
            self._set(state=outcome.status, report_path=str(outcome.report_path or ""),
                      message=f"trial {outcome.trial_id} {outcome.status}")
        except UserError as error:
            self._set(state="failed", message=str(error))
        except Exception as error:  # noqa: BLE001 - the panel must see it; the trial stays resumable
            self._set(state="failed", message=f"internal error: {error}")
            raise

    def _started(self, context) -> None:
        self._set(trial_id=context.trial.id)
        for stored in context.store.rollouts(context.trial.id):
            self._points.append(RolloutPoint(stored.seq, stored.phase, stored.reward, stored.success))
        self._bump()

    def _say(self, message: str) -> None:
        with self._lock:
            self._log.append(message)
        self._set(message=message)

    def _rollout_done(self, seq: int, phase: str, request: RolloutRequest, result: RolloutResult) -> None:
        with self._lock:
            self._points.append(RolloutPoint(seq, phase, result.reward, result.success))
            self._latest = request
        if "evaluate" in phase or phase.startswith(("target direct", "target only")):
            self._track_evaluation(phase, request, result)
        self._set(rollouts=seq + 1)

    def _track_evaluation(self, phase: str, request: RolloutRequest, result: RolloutResult) -> None:
        current = self._evaluation
        if current is None or current["phase"] != phase or request.parameter in current["grid"]:
            current = {"phase": phase, "grid": [], "rewards": [], "successes": []}
        current["grid"].append(request.parameter)
        current["rewards"].append(result.reward)
        current["successes"].append(result.success)
        self._evaluation = current

    def _target(self, settings):
        """operator(context) of run_trial: how target rollouts run and are judged."""
        target = getattr(settings, "target", "simulation")
        if target == "simulation":
            return None
        if self.app is None:
            if target == "emulator":
                raise UserError("target emulator needs the appliance's emulator: start the trial from its panel")
            return self._operator
        from appliance.trials.robot_rollout import RobotRollouts

        if target == "emulator":
            return lambda context: RobotRollouts(self.app, "emulator", say=self._say)
        return lambda context: RobotRollouts(self.app, "operator", confirm=self._confirm(context),
                                             ask=self._operator(context, executed=True), say=self._say)

    def _wait_for_operator(self, context, pending: PendingOutcome, message: str) -> None:
        self._answered.clear()
        self._answer = None
        self._pending = pending
        self._set(state="waiting for the operator", message=message)
        self._answered.wait()
        self._pending = None
        context.control.check()        # a stop while waiting ends the trial here
        self._set(state="running")

    def _confirm(self, context):
        def confirm(request: RolloutRequest, seq: int, phase: str) -> None:
            self._latest = request
            self._wait_for_operator(context, PendingOutcome(context.trial.id, seq, phase, request.task,
                                                            request.parameter, "confirm"),
                                    f"target rollout {seq + 1} ({phase}) at {request.parameter}: run it on the "
                                    "robot?")
        return confirm

    def _operator(self, context, executed: bool = False):
        def ask(request: RolloutRequest, seq: int, phase: str) -> RolloutResult:
            self._latest = request
            what = "the robot ran it: enter the outcome" if executed else "run it, then enter the outcome"
            self._wait_for_operator(context, PendingOutcome(context.trial.id, seq, phase, request.task,
                                                            request.parameter),
                                    f"target rollout {seq + 1} ({phase}) at {request.parameter}: {what}")
            answer = self._answer
            with SessionStore(self.data_dir) as store:
                record_outcome(store, context.trial.session_id, context.trial.id, seq, answer, operator="panel")
            return answer
        return ask

    def _set(self, **changes) -> None:
        with self._status_lock:      # the trial thread and the panel's threads both change it
            self._status = TrialStatus(**{**self._status.__dict__, **changes})
        self._bump()

    def _bump(self) -> None:
        self._version += 1
