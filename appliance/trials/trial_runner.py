"""What every transfer trial shares: recorded rollouts (stored at once, replayed on resume),
batched evaluation of a skill model over the task-parameter grid, pause / stop, progress,
and the initial policy (demonstration -> DMP -> PoWER at the start parameter).

A trial is a deterministic program over its settings: rollout number `seq` always gets
seed `seed * 1_000_003 + seq`, and every random draw of the learning core is seeded. So a
trial resumed after a crash runs the same program again; `TrialContext.run` answers each
rollout that is already stored from the store (after checking that the replayed request
matches it: same phase, parameter, environment, seed and weights) and runs only the rest.
Derived entries (skill-database samples, events) are written once, in the same order.
"""
from __future__ import annotations

import threading
from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np
import scipy.linalg

from appliance.errors import UserError
from appliance.learning import AdmissibleDraws, Outcome, power_search, structured_covariance
from appliance.trials.skill_tasks import (BatchRunner, RolloutRequest, RolloutResult, definition,
                                          demonstration_dmp, exploration_admissible, run_batch)
from appliance.trials.trial_store import TrialRun, TrialStore, weights_digest

Progress = Callable[[str], None]
#: Per-dimension scale, per task, of the structured exploration that optimises the imitated
#: policy: covariance kappa var(w_d) R^-1 (normalised, LEARNING.md 2). The pumping swing's
#: catch comes late, where the DMP's phase has decayed to 2 %, so its weights' variance is
#: large: 5 % of it sent 34 of 40 rollouts beyond the LWR's axis ranges or speeds (refused);
#: 1 % reaches a success within 40 rollouts at 6 of 7 seeds. The throw succeeds with 5 % in 6-14.
INITIAL_EXPLORATION_KAPPA = {"ball-in-a-cup": 0.01, "basketball": 0.05}


class TrialStopped(Exception):
    """The operator stopped the trial (it can be resumed)."""


class TrialReplayError(UserError):
    """A stored trial cannot be resumed: its program no longer reproduces its rollouts."""


class TrialControl:
    """Pause, resume and stop, set from another thread (the panel); checked between rollouts."""

    def __init__(self):
        self._running = threading.Event()
        self._running.set()
        self._stop = threading.Event()

    def pause(self) -> None:
        self._running.clear()

    def resume(self) -> None:
        self._running.set()

    def stop(self) -> None:
        self._stop.set()
        self._running.set()

    @property
    def paused(self) -> bool:
        return not self._running.is_set()

    def check(self) -> None:
        self._running.wait()
        if self._stop.is_set():
            raise TrialStopped()


# operator(request, seq, phase) -> RolloutResult: a target rollout run by the robot and judged by a person
# (or by the emulator's task ball: appliance/trials/robot_rollout.py)
OperatorOutcome = Callable[[RolloutRequest, int, str], RolloutResult]


@dataclass(frozen=True)
class Evaluation:
    """A model's predictions over the grid: per point the mean reward and whether every
    replication succeeded; capability = successful points x step (task units, thesis g(.));
    longest_run = the longest contiguous successful stretch x step."""
    grid: np.ndarray
    rewards: np.ndarray
    successes: np.ndarray
    capability: float
    longest_run: float

    def to_dict(self) -> dict:
        return {"grid": self.grid.tolist(), "rewards": self.rewards.tolist(), "successes": self.successes.tolist(),
                "capability": self.capability, "longest_run": self.longest_run,
                "success_fraction": float(self.successes.mean())}


class TrialContext:
    """One trial's recorded rollouts, derived entries and controls."""

    def __init__(self, store: TrialStore, trial: TrialRun, progress: Progress | None = None,
                 control: TrialControl | None = None, runner: BatchRunner = run_batch,
                 operator: OperatorOutcome | None = None,
                 listener: Callable[[int, str, RolloutRequest, RolloutResult], None] | None = None):
        self.store = store
        self.trial = trial
        self.seed = int(trial.settings.get("seed", 0))
        self.progress = progress or (lambda message: None)
        self.control = control or TrialControl()
        self.runner = runner
        self.operator = operator
        self.listener = listener
        self.target_source = "operator"  # how a rollout `operator` answered is stored: "operator" or "emulator"
        self._stored = {r.seq: r for r in store.rollouts(trial.id)}
        self._samples = {s["seq"]: s for s in store.samples(trial.id)}
        self._events = {e["seq"]: e for e in store.events(trial.id)}
        self.replayed = 0
        self.executed = 0
        self._seq = 0
        self._sample_seq = 0
        self._event_seq = 0
        self._draws: dict[str, AdmissibleDraws] = {}

    @property
    def stored_rollouts(self) -> int:
        """Rollouts found in the store when the trial was opened (a resumed trial replays them)."""
        return len(self._stored)

    @property
    def rollouts_so_far(self) -> int:
        return self._seq

    def seed_for(self, seq: int) -> int:
        return self.seed * 1_000_003 + seq

    # --- rollouts -----------------------------------------------------------------
    def run(self, phase: str, requests: Sequence[RolloutRequest], by_operator: bool = False) -> list[RolloutResult]:
        """Run a batch of independent rollouts (their seeds are assigned here), each stored
        as soon as its result is known; stored ones are answered from the store."""
        self.control.check()
        numbered = []
        for request in requests:
            seq = self._seq
            self._seq += 1
            numbered.append((seq, RolloutRequest(request.task, np.asarray(request.weights, dtype=float),
                                                 request.parameter, request.environment, self.seed_for(seq),
                                                 request.density_kg_m3)))
        results: dict[int, RolloutResult] = {}
        missing = []
        for seq, request in numbered:
            stored = self._stored.get(seq)
            if stored is None:
                missing.append((seq, request))
                continue
            self._check_replay(seq, phase, request, stored)
            results[seq] = RolloutResult(stored.reward, stored.success, stored.info)
            self.replayed += 1
        if missing and self._stored and min(s for s, _ in missing) <= max(self._stored):
            raise TrialReplayError(f"trial {self.trial.id}: rollout {missing[0][0]} is missing from the store "
                                   "although later ones exist")
        if missing:
            if by_operator:
                if self.operator is None:
                    raise UserError("this trial's target rollouts need an operator (run it from the CLI or the panel)")
                outcomes = []
                for seq, request in missing:
                    self.control.check()
                    outcomes.append(self.operator(request, seq, phase))
                    self._record(seq, phase, request, outcomes[-1], self.target_source)
                    results[seq] = outcomes[-1]
            else:
                for (seq, request), result in zip(missing, self.runner([r for _, r in missing])):
                    self._record(seq, phase, request, result, "simulation")
                    results[seq] = result
        return [results[seq] for seq, _ in numbered]

    def _record(self, seq: int, phase: str, request: RolloutRequest, result: RolloutResult, source: str) -> None:
        self.store.add_rollout(self.trial.id, seq, phase, request.parameter, request.environment,
                               request.density_kg_m3, request.seed, request.weights, result.reward,
                               result.success, result.info, source)
        self.executed += 1
        if self.listener is not None:
            self.listener(seq, phase, request, result)

    def _check_replay(self, seq: int, phase: str, request: RolloutRequest, stored) -> None:
        same = (stored.phase == phase and stored.environment == request.environment
                and stored.seed == request.seed
                and np.allclose(stored.parameter, np.atleast_1d(request.parameter).astype(float))
                and stored.weights_sha256 == weights_digest(request.weights)
                and (stored.density_kg_m3 is None) == (request.density_kg_m3 is None))
        if not same:
            raise TrialReplayError(
                f"trial {self.trial.id} does not replay at rollout {seq} (stored {stored.phase!r} at "
                f"{stored.parameter}, replayed {phase!r} at {request.parameter}): the software changed since it "
                "was stored; start a new trial with --new")

    def task(self, task: str, environment: int, phase: str, by_operator: bool = False) -> "RecordedTask":
        return RecordedTask(self, task, environment, phase, by_operator)

    # --- exploration draws -------------------------------------------------------------
    def draws(self, task: str, phase: str) -> AdmissibleDraws:
        """The check of every exploration sample of a phase before it is spent: a sample whose
        motion the LWR 4+'s limits refuse is drawn again (AdmissibleDraws), the same for every
        explorer. Counted per phase (a resumed trial runs the same draws again, so the counts
        are those of an uninterrupted run)."""
        if phase not in self._draws:
            self._draws[phase] = AdmissibleDraws(exploration_admissible(task))
        return self._draws[phase]

    def draw_counts(self) -> dict:
        """Exploration draws per phase and in total: drawn, redrawn (refused before they ran),
        spent as rollouts, of which refused (redraws exhausted; scored 0) and executed."""
        phases = {phase: draws.to_dict() for phase, draws in self._draws.items()}
        keys = ("drawn", "redrawn", "spent", "spent_refused", "executed")
        return {"phases": phases, "total": {k: sum(p[k] for p in phases.values()) for k in keys}}

    # --- derived entries ----------------------------------------------------------------
    def add_sample(self, database: str, parameter, weights: np.ndarray, rollout_seq: int | None = None) -> None:
        seq = self._sample_seq
        self._sample_seq += 1
        if seq in self._samples:
            if not np.allclose(self._samples[seq]["weights"], np.ravel(weights)):
                raise TrialReplayError(f"trial {self.trial.id} does not replay at database entry {seq}")
            return
        self.store.add_sample(self.trial.id, seq, database, parameter, np.ravel(weights), rollout_seq)

    def add_event(self, kind: str, data: dict) -> None:
        seq = self._event_seq
        self._event_seq += 1
        if seq in self._events:
            return
        self.store.add_event(self.trial.id, seq, kind, data)

    def say(self, message: str) -> None:
        self.progress(f"[{self._seq} rollouts] {message}")

    # --- evaluation ------------------------------------------------------------------
    def evaluate(self, task: str, environment: int, predict: Callable[[float], np.ndarray], grid,
                 replications: int, phase: str, by_operator: bool = False) -> Evaluation:
        """The model's prediction at every grid point, `replications` rollouts each, in one batch."""
        points = np.asarray(grid, dtype=float).reshape(-1)
        requests = [RolloutRequest(task, np.asarray(predict(p), dtype=float), float(p), environment, 0)
                    for p in points for _ in range(replications)]
        results = self.run(phase, requests, by_operator)
        rewards = np.array([r.reward for r in results]).reshape(points.size, replications)
        successes = np.array([r.success for r in results]).reshape(points.size, replications).all(axis=1)
        step = float(np.median(np.diff(points))) if points.size > 1 else 1.0
        longest = current = 0
        for ok in successes:
            current = current + 1 if ok else 0
            longest = max(longest, current)
        return Evaluation(points, rewards.mean(axis=1), successes, float(successes.sum() * step), float(longest * step))


class RecordedTask:
    """The learning core's Task over a trial's recorded rollouts (one rollout per call)."""

    def __init__(self, context: TrialContext, task: str, environment: int, phase: str, by_operator: bool = False):
        self.context = context
        self.definition = definition(task)
        self.name = task
        self.environment = int(environment)
        self.phase = phase
        self.by_operator = by_operator

    @property
    def exploration_draws(self) -> AdmissibleDraws:
        """The redraw check of the current phase's exploration samples (the learning core's searches use it)."""
        return self.context.draws(self.name, self.phase)

    def rollout(self, weights, task_parameter) -> Outcome:
        w = np.asarray(weights, dtype=float).reshape(self.definition.weights_shape)
        request = RolloutRequest(self.name, w, _parameter(task_parameter), self.environment, 0)
        return self.context.run(self.phase, [request], self.by_operator)[0].outcome()


def _parameter(value):
    flat = np.ravel(np.asarray(value, dtype=float))
    return float(flat[0]) if flat.size == 1 else tuple(float(v) for v in flat)


def initial_exploration(task: str) -> np.ndarray:
    """The structured exploration covariance (N_w, N_w) used on the imitated policy."""
    w = demonstration_dmp(task).weights
    scale = [np.var(w[d]) if np.var(w[d]) > 0 else np.var(w) for d in range(w.shape[0])]
    return scipy.linalg.block_diag(*[structured_covariance(w.shape[1], INITIAL_EXPLORATION_KAPPA[task] * s)
                                     for s in scale])


def initial_policy(context: TrialContext, task: str, environment: int, parameter: float, budget: int,
                   phase: str = "initial") -> tuple[np.ndarray, list[float], bool]:
    """The imitated demonstration optimised with PoWER at `parameter` until a rollout
    succeeds (at most `budget` rollouts): (weights (N_w,), returns, success)."""
    dmp = demonstration_dmp(task)
    recorded = context.task(task, environment, phase)
    context.say(f"{task}: optimising the imitated demonstration at {parameter:g} (env {environment}) with PoWER")
    result = power_search(recorded, parameter, dmp.weights.reshape(-1), initial_exploration(task), budget,
                          weights_shape=dmp.weights.shape, seed=context.seed)
    context.say(f"initial policy: {'success' if result.success else 'NO success'} after {result.rollouts} rollouts")
    return result.weights, list(result.returns), result.success


def start_and_grid(task: str, start: float | None, grid) -> tuple[float, tuple[float, ...]]:
    """The start parameter and the grid of a trial (defaults: the task's), checked."""
    d = definition(task)
    start = d.start_parameter if start is None else float(start)
    grid = d.parameter_grid if grid is None else tuple(float(g) for g in grid)
    if start not in grid:
        raise UserError(f"start parameter {start:g} is not on the grid {grid[0]:g}..{grid[-1]:g}")
    return start, grid


def walk_outward(grid: Sequence[float], start: float) -> list[float]:
    """Task parameters ordered outward from `start`, alternating below and above (the
    thesis steps the string length one unit at a time away from the demonstrated one)."""
    points = sorted(float(p) for p in grid)
    below = [p for p in points if p < start][::-1]
    above = [p for p in points if p > start]
    order = []
    for i in range(max(len(below), len(above))):
        if i < len(below):
            order.append(below[i])
        if i < len(above):
            order.append(above[i])
    return order

