"""Incremental learning trial (thesis 5.3.4, 5.4.3; Algorithm 3, LEARNING.md 8).

1. The imitated demonstration, optimised with PoWER at the start parameter, is DB's first
   sample (J = 1).
2. Walk the grid outward from the start: predict; where the prediction fails, optimise it
   with PoWER and the empirical-Bayes covariance, add it to DB, re-select the orders, refit,
   and measure the generalisation capability g (grid points whose prediction succeeds in
   `replications` rollouts, times the step). Wherever a search ran, the same parameter is
   also learned in isolation: PoWER from the start policy alone (a one-sample database's
   EB covariance), so "rollouts incrementally vs from the start policy" is measured at
   every such parameter (thesis: 18 vs 97 at 40 cm).
3. Exploration comparison at the first failing parameter once DB holds three samples (the
   thesis' setup: a three-sample model extrapolating): `compare_repeats` PoWER runs each with
   the EB covariance, unstructured s I, pre-structured Lambda, and CMA-ES from s I; the index
   of the first successful rollout of each run (budget + 1 when none) and one-sided
   Mann-Whitney p-values of "EB is earlier" (thesis 0.015, 0.002, 0.00016).
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from appliance.errors import UserError
from appliance.learning import CMABaseline, SkillDatabase, mann_whitney_less, power_search
from appliance.trials.skill_models import (DEFAULT_CRITERION, LearnerSettings, covariance_summary,
                                           exploration_covariances, make_learner)
from appliance.trials.skill_tasks import RolloutRequest, definition
from appliance.trials.trial_runner import TrialContext, initial_policy, start_and_grid, walk_outward

KIND = "incremental"
COMPARED = ("EB", "UN", "PN", "CMA")


@dataclass(frozen=True)
class IncrementalSettings:
    task: str = "ball-in-a-cup"
    environment: int = 1
    start: float | None = None          # default: the task's (37 cm, 180 cm)
    seed: int = 0
    budget: int = 100                   # rollouts per policy search
    initial_budget: int = 150
    replications: int = 1               # rollouts per grid point in g (thesis: 5 or 10)
    compare_repeats: int = 10           # PoWER runs per exploration method (thesis: 10)
    compare_budget: int = 50            # rollouts per comparison run (thesis: 50)
    cma_popsize: int = 7                # thesis: 7 noise vectors per CMA update
    isolated: bool = True
    isolated_at: float | None = None    # always compared here (default: start + 3 steps, 40 cm / 210 cm)
    grid: tuple[float, ...] | None = None
    criterion: str = DEFAULT_CRITERION

    def validated(self) -> "IncrementalSettings":
        d = definition(self.task)
        start, grid = start_and_grid(self.task, self.start, self.grid)
        isolated_at = self.isolated_at
        if isolated_at is None:
            index = min(grid.index(start) + 3, len(grid) - 1)
            isolated_at = grid[index] if grid[index] != start else None
        elif isolated_at not in grid:
            raise UserError(f"the isolated-learning parameter {isolated_at:g} is not on the grid")
        if not 1 <= self.environment <= len(d.environment_densities):
            raise UserError(f"environment must be 1-{len(d.environment_densities)}, got {self.environment}")
        for name in ("budget", "initial_budget", "replications", "compare_budget", "cma_popsize"):
            if getattr(self, name) < 1:
                raise UserError(f"{name.replace('_', ' ')} must be >= 1, got {getattr(self, name)}")
        if self.compare_repeats < 0:
            raise UserError(f"compare repeats must be >= 0, got {self.compare_repeats}")
        return dataclasses.replace(self, start=start, grid=grid, isolated_at=isolated_at)

    def to_dict(self) -> dict:
        return {**dataclasses.asdict(self), "kind": KIND}


def run(context: TrialContext, settings: IncrementalSettings) -> dict:
    """The whole trial; returns the report's data (also stored as events on the way)."""
    s = settings
    d = definition(s.task)
    grid = np.array(s.grid)
    learner_settings = LearnerSettings(budget=s.budget, criterion=s.criterion)
    w_start, initial_returns, ok = initial_policy(context, s.task, s.environment, s.start, s.initial_budget)
    context.add_event("initial_policy", {"parameter": s.start, "returns": initial_returns, "success": ok})
    database = SkillDatabase()
    database.add(s.start, w_start)
    context.add_sample("source", s.start, w_start)
    learner = make_learner(context, s.task, s.environment, database, learner_settings, "search")
    isolated = make_learner(context, s.task, s.environment, SkillDatabase([np.atleast_1d(s.start)], [w_start]),
                            learner_settings, "isolated", seed_offset=1)
    steps, comparison = [], None
    evaluation = context.evaluate(s.task, s.environment, learner.predict, grid, s.replications, "evaluate")
    curve = [_curve_point(context, database, learner, evaluation)]
    context.add_event("generalisation", curve[-1])
    context.say(f"g = {evaluation.capability:g} {d.parameter_unit} with 1 sample")
    for parameter in walk_outward(grid, s.start):
        if evaluation.successes.all():
            break
        if comparison is None and len(database) >= 3 and s.compare_repeats > 0 and \
                not evaluation.successes[int(np.argmin(np.abs(grid - parameter)))]:
            comparison = compare_exploration(context, s, learner, parameter)
        learner.task.phase = f"search {parameter:g}"
        before = learner.total_rollouts
        report = learner.learn(parameter)
        step = {"parameter": parameter, "predicted_success": report.predicted_success,
                "rollouts": learner.total_rollouts - before, "search_success": report.search_success,
                "orders": list(report.orders), "database_size": len(database)}
        if not report.predicted_success:
            context.add_sample("source", parameter, database.weights[-1])
            step["covariance"] = covariance_summary(learner.exploration_covariance(parameter), d.n_dims)
            if s.isolated:
                isolated.task.phase = f"isolated {parameter:g}"
                result = power_search(isolated.task, parameter, w_start, isolated.exploration_covariance(parameter),
                                      s.budget, weights_shape=d.weights_shape, seed=context.seed * 31 + len(steps))
                step["isolated_rollouts"] = result.rollouts
                step["isolated_success"] = result.success
            evaluation = context.evaluate(s.task, s.environment, learner.predict, grid, s.replications, "evaluate")
            curve.append(_curve_point(context, database, learner, evaluation))
            context.add_event("generalisation", curve[-1])
            context.say(f"{parameter:g}: learned in {step['rollouts']} rollouts"
                        + (f" (isolated: {step['isolated_rollouts']})" if s.isolated else "")
                        + f", orders {list(report.orders)}, g = {evaluation.capability:g}")
        steps.append(step)
        context.add_event("step", step)
    versus = None
    if s.isolated and s.isolated_at is not None:
        versus = incremental_versus_isolated(context, s, learner, isolated, w_start, steps)
    return {"kind": KIND, "settings": s.to_dict(), "initial_returns": initial_returns, "initial_success": ok,
            "steps": steps, "generalisation": curve, "final": evaluation.to_dict(),
            "orders": list(learner.model.orders), "exploration_comparison": comparison,
            "incremental_versus_isolated": versus,
            "database": {"parameters": [float(p[0]) for p in database.parameters]}}


def incremental_versus_isolated(context: TrialContext, s: IncrementalSettings, learner, isolated, w_start,
                                steps: list[dict]) -> dict:
    """Rollouts to learn `isolated_at` incrementally (the walk's count there, or a new step
    of the learner if the walk did not reach it) and from the start policy alone."""
    d = definition(s.task)
    parameter = s.isolated_at
    step = next((x for x in steps if x["parameter"] == parameter), None)
    if step is None:
        learner.task.phase = f"search {parameter:g}"
        before = learner.total_rollouts
        report = learner.learn(parameter)
        step = {"parameter": parameter, "rollouts": learner.total_rollouts - before,
                "search_success": report.search_success, "predicted_success": report.predicted_success}
    if "isolated_rollouts" not in step:
        isolated.task.phase = f"isolated {parameter:g}"
        result = power_search(isolated.task, parameter, w_start, isolated.exploration_covariance(parameter),
                              s.budget, weights_shape=d.weights_shape, seed=context.seed * 31 + 999)
        step = {**step, "isolated_rollouts": result.rollouts, "isolated_success": result.success}
    versus = {"parameter": parameter, "incremental_rollouts": step["rollouts"],
              "incremental_success": bool(step["predicted_success"] or step["search_success"]),
              "isolated_rollouts": step["isolated_rollouts"], "isolated_success": step["isolated_success"]}
    context.add_event("incremental_versus_isolated", versus)
    context.say(f"at {parameter:g}: {versus['incremental_rollouts']} rollouts incrementally, "
                f"{versus['isolated_rollouts']} from the start policy alone")
    return versus


def _curve_point(context: TrialContext, database: SkillDatabase, learner, evaluation) -> dict:
    return {"rollouts": context.rollouts_so_far, "database_size": len(database), "orders": list(learner.model.orders),
            **evaluation.to_dict()}


def compare_exploration(context: TrialContext, s: IncrementalSettings, learner, parameter: float) -> dict:
    """First-success rollout index of EB, UN, PN and CMA from the model's prediction."""
    d = definition(s.task)
    predicted = learner.predict(parameter)
    start = context.run("compare prediction", [RolloutRequest(s.task, predicted.reshape(d.weights_shape),
                                                              parameter, s.environment, 0)])[0]
    covariances = exploration_covariances(learner, s.task, parameter)
    first_success: dict[str, list[int]] = {m: [] for m in COMPARED}
    curves: dict[str, list[list[float]]] = {m: [] for m in COMPARED}
    context.say(f"exploration comparison at {parameter:g}: {s.compare_repeats} runs each of {', '.join(COMPARED)}")
    for repeat in range(s.compare_repeats):
        for index, method in enumerate(COMPARED):
            phase = f"compare {method}"
            if method == "CMA":
                returns = _cma_returns(context, s, predicted, covariances["UN"], parameter, repeat, phase)
                hits = [k for k, (_, ok) in enumerate(returns, 1) if ok]
                first = hits[0] if hits else s.compare_budget + 1
                rewards = [r for r, _ in returns]
            else:
                task = context.task(s.task, s.environment, phase)
                result = power_search(task, parameter, predicted, covariances[method], s.compare_budget,
                                      weights_shape=d.weights_shape, seed=context.seed * 1009 + repeat * 17 + index,
                                      initial_return=start.reward)   # stops at the first success
                first = result.rollouts if result.success else s.compare_budget + 1
                rewards = list(result.returns[1:])
            first_success[method].append(first)
            curves[method].append(rewards)
    p_values = {f"EB<{m}": mann_whitney_less(first_success["EB"], first_success[m]) for m in COMPARED[1:]} \
        if s.compare_repeats > 0 else {}
    result = {"parameter": parameter, "prediction_reward": start.reward, "first_success": first_success,
              "p_values": p_values, "returns": curves,
              "covariances": {m: covariance_summary(c, d.n_dims) for m, c in covariances.items()}}
    context.add_event("exploration_comparison", result)
    context.say("first success (median rollout): " + ", ".join(
        f"{m} {np.median(v):g}" for m, v in first_success.items()) + "; p " +
        ", ".join(f"{k} {v:.3g}" for k, v in p_values.items()))
    return result


def _cma_returns(context: TrialContext, s: IncrementalSettings, predicted: np.ndarray, unstructured: np.ndarray,
                 parameter: float, repeat: int, phase: str) -> list[tuple[float, bool]]:
    """CMA-ES from the prediction with step size sqrt(s) of the unstructured s I, batches of
    popsize rollouts, until one succeeds or the budget is spent."""
    d = definition(s.task)
    sigma0 = float(np.sqrt(unstructured[0, 0]))
    strategy = CMABaseline(predicted.reshape(d.weights_shape), explored=range(d.n_dims), sigma0=sigma0,
                           popsize=s.cma_popsize, seed=context.seed * 101 + repeat + 1)
    returns: list[tuple[float, bool]] = []
    while len(returns) < s.compare_budget:
        candidates = strategy.ask(context.draws(s.task, phase), number=s.compare_budget - len(returns))
        results = context.run(phase, [RolloutRequest(s.task, w, parameter, s.environment, 0) for w in candidates])
        returns.extend((r.reward, r.success) for r in results)
        if any(r.success for r in results) or len(candidates) < s.cma_popsize:
            break
        strategy.tell([-r.reward for r in results])
    return returns
