"""Active incremental learning trial (thesis 5.5.5; Algorithm 4, LEARNING.md 9) against
random task order, over several seeds.

The initial policy (PoWER at the start parameter until it succeeds) is shared by every run;
the learning-rate model phi(t) = c - exp(a (t - b)) is fitted to its best-so-far return per
policy update (`rollouts_per_update` rollouts). Each run then repeats: evaluate the current
model over the grid (one batch); stop if every point succeeds; choose the task with the
largest expected improvement of skill performance (active: GP reward model + EISP) or
uniformly at random; run Delta = `delta` PoWER updates there (delta x rollouts_per_update
rollouts, from the model's prediction with the EB covariance, not to convergence); add the
result to DB (replacing an older sample of the same parameter) and refit.
Reported: the success fraction of the grid after every update, per run, and the updates
until the whole range succeeds (thesis: 20 / 23 updates; random order reached 75 % / 80 %).
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
import scipy.optimize

from appliance.errors import UserError
from appliance.learning import (LearningError, LearningRateModel, RewardModel, SkillDatabase, eisp_scores,
                                fit_learning_rate_model)
from appliance.trials.skill_models import DEFAULT_CRITERION, LearnerSettings, make_learner
from appliance.trials.skill_tasks import definition
from appliance.trials.trial_runner import TrialContext, initial_policy, start_and_grid

KIND = "active"
SELECTIONS = ("active", "random")


@dataclass(frozen=True)
class ActiveSettings:
    task: str = "ball-in-a-cup"
    environment: int = 1
    start: float | None = None
    seed: int = 0
    runs: int = 5                         # seeds per selection (thesis: 5)
    updates: int = 25                     # task choices per run
    delta: int = 2                        # PoWER updates per choice (thesis: 2)
    rollouts_per_update: int = 5
    initial_budget: int = 150
    replications: int = 1
    c_d: float = -0.1
    grid: tuple[float, ...] | None = None
    criterion: str = DEFAULT_CRITERION

    def validated(self) -> "ActiveSettings":
        d = definition(self.task)
        start, grid = start_and_grid(self.task, self.start, self.grid)
        for name in ("runs", "updates", "delta", "rollouts_per_update", "initial_budget", "replications"):
            if getattr(self, name) < 1:
                raise UserError(f"{name.replace('_', ' ')} must be >= 1, got {getattr(self, name)}")
        if not 1 <= self.environment <= len(d.environment_densities):
            raise UserError(f"environment must be 1-{len(d.environment_densities)}, got {self.environment}")
        return dataclasses.replace(self, start=start, grid=grid)

    def to_dict(self) -> dict:
        return {**dataclasses.asdict(self), "kind": KIND}


def learning_rate_rewards(returns: list[float], per_update: int) -> list[float]:
    """Best return seen after the start and after each policy update of `per_update` rollouts."""
    best = np.maximum.accumulate(np.asarray(returns, dtype=float))
    ends = list(range(0, len(best), per_update))
    if ends[-1] != len(best) - 1:
        ends.append(len(best) - 1)
    return [float(best[k]) for k in ends]


def learning_rate_model(rates: list[float]) -> LearningRateModel:
    """The core's fit of phi(t) = c - exp(a (t - b)); where it fails (a nearly linear rise
    leaves c unbounded and curve_fit runs out of evaluations), the same least-squares fit
    with c bounded to [max reward, 1]: these rewards, exp(-alpha d^2), never exceed 1."""
    try:
        return fit_learning_rate_model(rates)
    except LearningError:
        r = np.asarray(rates, dtype=float)
        t = np.arange(r.size, dtype=float)
        top = max(float(r.max()), 1e-6)
        c0 = min(1.0, top + 0.05)
        a0 = -1.0 / max(r.size / 3.0, 1.0)
        b0 = np.log(max(c0 - r[0], 1e-9)) / -a0
        try:
            (a, b, c), _ = scipy.optimize.curve_fit(lambda x, a, b, c: c - np.exp(a * (x - b)), t, r,
                                                    p0=[a0, b0, c0], bounds=([-np.inf, -np.inf, top], [-1e-9, np.inf, 1.0 + 1e-9]),
                                                    maxfev=20000)
        except RuntimeError as error:
            raise UserError(f"the learning-rate model does not fit the initial task's rewards {np.round(r, 3).tolist()}: "
                            f"{error}") from None
        return LearningRateModel(float(a), float(b), float(c))


def run(context: TrialContext, settings: ActiveSettings) -> dict:
    s = settings
    grid = np.array(s.grid)
    w_start, returns, ok = initial_policy(context, s.task, s.environment, s.start, s.initial_budget)
    rates = learning_rate_rewards(returns, s.rollouts_per_update)
    if len(rates) < 3:   # converged within two updates: pad with the converged value
        rates = rates + [rates[-1]] * (3 - len(rates))
    rate_model = learning_rate_model(rates)
    context.add_event("learning_rate_model", {"rewards": rates, "a": rate_model.a, "b": rate_model.b, "c": rate_model.c})
    runs = {selection: [] for selection in SELECTIONS}
    for run_index in range(s.runs):
        for selection in SELECTIONS:
            context.say(f"{selection} run {run_index + 1}/{s.runs}")
            runs[selection].append(_one_run(context, s, selection, run_index, w_start, rate_model, grid))
    summary = summarise(runs, len(grid))
    context.add_event("active_summary", summary)
    return {"kind": KIND, "settings": s.to_dict(), "initial_returns": returns, "initial_success": ok,
            "learning_rate_model": {"a": rate_model.a, "b": rate_model.b, "c": rate_model.c, "rewards": rates},
            "runs": runs, "summary": summary}


def _one_run(context: TrialContext, s: ActiveSettings, selection: str, run_index: int, w_start: np.ndarray,
             rate_model, grid: np.ndarray) -> dict:
    database = SkillDatabase()
    database.add(s.start, w_start)
    learner = make_learner(context, s.task, s.environment, database,
                           LearnerSettings(budget=s.delta * s.rollouts_per_update, criterion=s.criterion),
                           f"{selection} search", replace_within=0.5, seed_offset=1000 * run_index + SELECTIONS.index(selection))
    rng = np.random.default_rng([context.seed, run_index, SELECTIONS.index(selection)])
    scale = float(np.ptp(grid) / 5.0)
    fractions, chosen = [], []
    evaluation = context.evaluate(s.task, s.environment, learner.predict, grid, s.replications, f"{selection} evaluate")
    fractions.append(float(evaluation.successes.mean()))
    for update in range(s.updates):
        if evaluation.successes.all():
            break
        if selection == "active":
            estimate = RewardModel(scale).fit(grid, evaluation.rewards).predict(grid)
            parameter = float(grid[int(np.argmax(eisp_scores(grid, estimate, rate_model, s.delta, s.c_d)))])
        else:
            parameter = float(grid[int(rng.integers(grid.size))])
        learner.task.phase = f"{selection} search {parameter:g}"
        learner.learn(parameter, max_rollouts=s.delta * s.rollouts_per_update, always_search=True)
        chosen.append(parameter)
        evaluation = context.evaluate(s.task, s.environment, learner.predict, grid, s.replications,
                                      f"{selection} evaluate")
        fractions.append(float(evaluation.successes.mean()))
        context.add_event("active_update", {"selection": selection, "run": run_index, "update": update + 1,
                                            "parameter": parameter, "success_fraction": fractions[-1],
                                            "orders": list(learner.model.orders), "rollouts": context.rollouts_so_far})
        context.say(f"{selection} run {run_index + 1}: update {update + 1} at {parameter:g}, "
                    f"{fractions[-1] * 100:.0f} % of the range succeeds")
    whole = next((k for k, f in enumerate(fractions) if f >= 1.0), None)
    return {"success_fraction": fractions, "chosen": chosen, "updates_to_whole_range": whole,
            "final_orders": list(learner.model.orders)}


def summarise(runs: dict, grid_size: int) -> dict:
    """Updates until the whole range succeeds (active runs) and the success fraction of each
    method after that many updates (the comparison the thesis reports)."""
    def at(fractions, k):
        return fractions[min(k, len(fractions) - 1)] if k is not None else None

    reached = [r["updates_to_whole_range"] for r in runs["active"]]
    budget = max((k for k in reached if k is not None), default=None)
    out = {"active_updates_to_whole_range": reached,
           "random_updates_to_whole_range": [r["updates_to_whole_range"] for r in runs["random"]],
           "compared_after_updates": budget}
    if budget is not None:
        out["active_success_fraction"] = [at(r["success_fraction"], budget) for r in runs["active"]]
        out["random_success_fraction"] = [at(r["success_fraction"], budget) for r in runs["random"]]
    return out
