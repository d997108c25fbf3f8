"""Simulation-side planing study: the session's PI2 rounds with every batch run by the executor.

The supervised session (planing_session.py) is sequential: one board, planed
stroke after stroke, each weight entered before the next stroke. This study
asks what the same learning does when the strokes are independent
(appliance/trials/simulated_planing.py: every stroke on a copy of the board as
it was at the start), so whole batches run in parallel and many seeds fit in
an afternoon: per seed, imitate the simulated demonstration, evaluate the
imitated policy (IP), then per round r a PI2 exploration batch of K strokes
(alpha_eps as the session, force weights only, the policy's measured mean cost
as the zero-noise baseline), the update, and an evaluation of the updated
policy (UP r). Every batch (evaluations, explorations) is one executor batch;
the results are bit-identical on every back end.
"""
from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Callable

import numpy as np

from appliance.executor import BatchProgress, RolloutExecutor, RolloutRequest, TaskSpec, rollout_seeds
from appliance.learning.exploration import Exploration
from appliance.learning.pi2 import PI2
from appliance.trials.imitation import PlaningPolicy
from appliance.trials.simulated_planing import planing_task_spec

EVALUATION_STREAM = 0
EXPLORATION_STREAM = 1


@dataclass(frozen=True)
class StudySettings:
    board: str = "A"
    model: str = "cutting"  # "cutting" or "mujoco" (simulated_planing.MODELS)
    seeds: tuple[int, ...] = (0,)
    rounds: int = 2
    rollouts: int = 10  # K exploration strokes per round
    evaluations: int = 10  # strokes per evaluated policy (IP, UP1, ...)
    alpha_eps: tuple[float, ...] = (0.40, 0.30)
    c: float = 12.0


def _evaluate(executor: RolloutExecutor, spec: TaskSpec, weights: np.ndarray, count: int, seed: int, stage: int,
              progress) -> list[float]:
    seeds = rollout_seeds(seed, (EVALUATION_STREAM, stage), count)
    requests = [RolloutRequest(k, spec, weights, None, seeds[k]) for k in range(count)]
    return [r.outcome.info["chips_g"] for r in executor.map(requests, progress)]


def run_study(settings: StudySettings, executor: RolloutExecutor,
              progress: Callable[[str, BatchProgress], None] | None = None) -> dict:
    """Run the study; returns the JSON-ready report: per seed and policy the chips weights (g),
    the force weights before and after each round, rollout counts and the wall time."""
    if settings.rounds < 1 or settings.rollouts < 2 or settings.evaluations < 1:
        from appliance.trials.planing_session import SessionError

        raise SessionError("a study needs rounds >= 1, rollouts >= 2 and evaluations >= 1")
    if len(settings.alpha_eps) < settings.rounds:
        from appliance.trials.planing_session import SessionError

        raise SessionError(f"{settings.rounds} rounds need {settings.rounds} alpha_eps values")
    started = time.monotonic()
    report = {"settings": {**settings.__dict__, "seeds": list(settings.seeds), "alpha_eps": list(settings.alpha_eps)},
              "executor": executor.describe(), "seeds": {}}
    total_rollouts = 0
    for seed in settings.seeds:
        spec, weights = planing_task_spec(settings.board, settings.model, seed=seed)
        policy = PlaningPolicy.from_dict(spec.kwargs["policy"])

        def stage_progress(label):
            return None if progress is None else (lambda p: progress(f"seed {seed} {label}", p))

        chips = {"IP": _evaluate(executor, spec, weights, settings.evaluations, seed, 0, stage_progress("IP"))}
        rounds = []
        base = weights
        for r in range(1, settings.rounds + 1):
            noise_seed = int(np.random.SeedSequence([seed, r]).generate_state(1)[0])
            exploration = Exploration.diagonal(weights, [0], settings.alpha_eps[r - 1], seed=noise_seed)
            pi2 = PI2(policy.force.with_weights(base), policy.dt_s, exploration, n_rollouts=settings.rollouts,
                      c=settings.c, evaluate_noiseless=False, n_steps=policy.n_steps)
            previous = "IP" if r == 1 else f"UP{r - 1}"
            pi2.set_baseline_cost(float(np.mean([np.exp(-2.0 * g) for g in chips[previous]])))
            batch = pi2.ask_batch()
            seeds = rollout_seeds(seed, (EXPLORATION_STREAM, r), settings.rollouts)
            results = executor.map([RolloutRequest(x.index, spec, x.weights, None, seeds[x.index]) for x in batch],
                                   stage_progress(f"EXP{r}"))
            for rollout, result in zip(batch, results):
                pi2.tell(rollout, result.outcome.cost)
            rounds.append({"round": r, "alpha_eps": settings.alpha_eps[r - 1],
                           "exploration_chips_g": [res.outcome.info["chips_g"] for res in results],
                           "force_weights_before": base.tolist(), "force_weights_after": pi2.weights.tolist()})
            base = pi2.weights.copy()
            chips[f"UP{r}"] = _evaluate(executor, spec, base, settings.evaluations, seed, r, stage_progress(f"UP{r}"))
        total_rollouts += settings.evaluations * (settings.rounds + 1) + settings.rollouts * settings.rounds
        report["seeds"][str(seed)] = {"chips_g": chips, "means_g": {k: float(np.mean(v)) for k, v in chips.items()},
                                      "rounds": rounds}
    wall = time.monotonic() - started
    report.update(rollouts=total_rollouts, wall_s=wall, rollouts_per_s=total_rollouts / wall if wall > 0 else 0.0,
                  incidents=[i.text() for i in executor.incidents])
    return report
