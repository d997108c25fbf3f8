"""Incremental sim-to-real transfer trial (thesis 6.2.4; Algorithm 5, LEARNING.md 10).

1. Source model: incremental learning (Algorithm 3) in the source environment, walking the
   grid outward from the start until the whole grid succeeds or the walk ends: DB_s, V_s
   with the selected orders J_s, and its source capability g_s.
2. Direct use (0 target samples): g_t of the source model in the target.
3. Incremental transfer: walk outward from the start in the target; where the current target
   model fails, optimise its prediction with PoWER (the source model's EB covariance there),
   add it to DB_t and re-solve V_t = V_0 + V_N Lambda_N with the source orders (c_Y
   weighting); g_t after each target sample, up to `target_samples` (thesis: 1 and 2).
4. Target-only incremental learning (GPDMP_r): the same DB_t fitted alone, g_t.
The target is another MuJoCo environment in this process ("simulation"); the emulator over the
real FRI path ("emulator": each target rollout executed on the emulated arm through the checked
motions, its outcome scored by the emulator's task ball, appliance/trials/robot_rollout.py); or
the robot ("operator": the operator confirms each target rollout, the appliance executes it the
same way, the operator enters its outcome).
Domain randomisation, the other baseline, is its own trial (dr_trial.py).
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from appliance.errors import UserError
from appliance.learning import SkillDatabase, fit_selected_gpdmp, power_search, transfer_gpdmp
from appliance.trials.skill_models import DEFAULT_CRITERION, LearnerSettings, make_learner
from appliance.trials.skill_tasks import RolloutRequest, definition
from appliance.trials.trial_runner import TrialContext, initial_policy, start_and_grid, walk_outward

KIND = "transfer"
TARGETS = ("simulation", "emulator", "operator")


@dataclass(frozen=True)
class TransferSettings:
    task: str = "ball-in-a-cup"
    source_environment: int = 2          # thesis: GPDMP^2_s, air 1.5 kg/m^3
    target_environment: int = 1          # the real air (1.2 kg/m^3)
    target: str = "simulation"          # or "emulator" / "operator": rollouts on the robot (TARGETS)
    start: float | None = None
    seed: int = 0
    budget: int = 100
    initial_budget: int = 150
    replications: int = 1
    target_samples: int = 2
    c_y: float = 10.0
    grid: tuple[float, ...] | None = None
    criterion: str = DEFAULT_CRITERION

    def validated(self) -> "TransferSettings":
        d = definition(self.task)
        start, grid = start_and_grid(self.task, self.start, self.grid)
        for env in (self.source_environment, self.target_environment):
            if not 1 <= env <= len(d.environment_densities):
                raise UserError(f"environments must be 1-{len(d.environment_densities)}, got {env}")
        if self.target not in TARGETS:
            raise UserError(f"target must be one of {', '.join(TARGETS)}, got {self.target!r}")
        if self.target == "simulation" and self.source_environment == self.target_environment:
            raise UserError("source and target environment are the same: nothing to transfer")
        if self.c_y <= 0 or self.target_samples < 1 or self.budget < 1 or self.replications < 1:
            raise UserError("c_y, target samples, budget and replications must be positive")
        return dataclasses.replace(self, start=start, grid=grid)

    def to_dict(self) -> dict:
        return {**dataclasses.asdict(self), "kind": KIND}


def run(context: TrialContext, settings: TransferSettings) -> dict:
    s = settings
    d = definition(s.task)
    grid = np.array(s.grid)
    operator = s.target != "simulation"   # target rollouts on the robot, through the context's operator
    if operator:
        context.target_source = s.target
    source_env, target_env = s.source_environment, s.target_environment
    learner_settings = LearnerSettings(budget=s.budget, criterion=s.criterion)

    w_start, returns, ok = initial_policy(context, s.task, source_env, s.start, s.initial_budget, "source initial")
    db_s = SkillDatabase()
    db_s.add(s.start, w_start)
    context.add_sample("source", s.start, w_start)
    source = make_learner(context, s.task, source_env, db_s, learner_settings, "source search")
    g_source = context.evaluate(s.task, source_env, source.predict, grid, s.replications, "source evaluate")
    for parameter in walk_outward(grid, s.start):
        if g_source.successes.all():
            break
        source.task.phase = f"source search {parameter:g}"
        report = source.learn(parameter)
        if not report.predicted_success:
            context.add_sample("source", parameter, db_s.weights[-1])
            g_source = context.evaluate(s.task, source_env, source.predict, grid, s.replications, "source evaluate")
            context.say(f"source: {parameter:g} learned, orders {list(source.model.orders)}, g_s = {g_source.capability:g}")
    source_model = source.model
    context.add_event("source_model", {"orders": list(source_model.orders), "g_s": g_source.to_dict(),
                                       "database": [float(p[0]) for p in db_s.parameters]})
    context.say(f"source model (env {source_env}): orders {list(source_model.orders)}, g_s = {g_source.capability:g} "
                f"{d.parameter_unit}; now the target (env {target_env}, {s.target})")

    direct = context.evaluate(s.task, target_env, source_model.predict, grid, s.replications, "target direct", operator)
    context.add_event("target_direct", direct.to_dict())
    context.say(f"direct use in the target: g_t = {direct.capability:g}")
    db_t = SkillDatabase()
    transferred = {0: direct.to_dict()}
    model = source_model
    walk_rollouts = 0
    for parameter in [s.start] + walk_outward(grid, s.start):
        if len(db_t) >= s.target_samples:
            break
        predicted = model.predict(parameter)
        outcome = context.run("target walk", [RolloutRequest(s.task, predicted.reshape(d.weights_shape), parameter,
                                                             target_env, 0)], operator)[0]
        walk_rollouts += 1
        if outcome.success:
            continue
        task = context.task(s.task, target_env, f"target search {parameter:g}", operator)
        result = power_search(task, parameter, predicted, source.exploration_covariance(parameter), s.budget,
                              weights_shape=d.weights_shape, seed=context.seed * 53 + len(db_t),
                              initial_return=outcome.reward)
        walk_rollouts += result.rollouts
        db_t.add(parameter, result.weights)
        context.add_sample("target", parameter, result.weights)
        params, weights = db_t.arrays()
        model = transfer_gpdmp(source_model, params, weights, s.c_y)
        evaluation = context.evaluate(s.task, target_env, model.predict, grid, s.replications,
                                      f"target evaluate {len(db_t)}-sample", operator)
        transferred[len(db_t)] = {**evaluation.to_dict(), "parameter": parameter, "search_rollouts": result.rollouts,
                                  "search_success": result.success}
        context.add_event("target_transfer", {"samples": len(db_t), **transferred[len(db_t)]})
        context.say(f"{len(db_t)}-sample transfer (sample at {parameter:g}, {result.rollouts} rollouts): "
                    f"g_t = {evaluation.capability:g}")
    target_only = None
    if len(db_t):
        params, weights = db_t.arrays()
        options = {} if s.criterion == DEFAULT_CRITERION else {"criterion": s.criterion}
        alone = fit_selected_gpdmp(params, weights, d.blocks, **options)
        evaluation = context.evaluate(s.task, target_env, alone.predict, grid, s.replications, "target only", operator)
        target_only = {**evaluation.to_dict(), "orders": list(alone.orders), "samples": len(db_t)}
        context.add_event("target_only", target_only)
        context.say(f"target-only model from the same {len(db_t)} samples: g_t = {evaluation.capability:g}")
    gains = {k: (v["capability"] - direct.capability) / direct.capability if direct.capability > 0 else None
             for k, v in transferred.items() if k > 0}
    return {"kind": KIND, "settings": s.to_dict(), "initial_returns": returns, "initial_success": ok,
            "source": {"orders": list(source_model.orders), "g_s": g_source.to_dict(),
                       "database": [float(p[0]) for p in db_s.parameters]},
            "transferred": {str(k): v for k, v in transferred.items()}, "target_only": target_only,
            "relative_gain_over_direct": {str(k): v for k, v in gains.items()},
            "target_walk_rollouts": walk_rollouts,
            "target_database": [float(p[0]) for p in db_t.parameters]}
