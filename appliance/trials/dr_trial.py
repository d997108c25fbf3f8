"""Domain-randomisation baseline (thesis 6.2.4, Figure 6.7): one policy optimised over
randomised air density, then tested in each of the five environments.

At each task parameter (thesis: 34, 36, 38 cm; here the start -3, -1, +1 grid steps by
default) PoWER runs `budget` rollouts from the imitated demonstration (the same structured
exploration as the initial policies), each rollout in air of a density drawn uniformly
between the lowest and the highest environment's. The final PoWER mean is then rolled out
`replications` times in every environment (one batch); an environment counts as solved when
every replication succeeds (thesis: one of five).
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from appliance.errors import UserError
from appliance.learning import Exploration, PoWER
from appliance.trials.skill_tasks import RolloutRequest, definition, demonstration_dmp
from appliance.trials.trial_runner import TrialContext, initial_exploration

KIND = "dr"


@dataclass(frozen=True)
class DomainRandomisationSettings:
    task: str = "ball-in-a-cup"
    parameters: tuple[float, ...] | None = None
    seed: int = 0
    budget: int = 60
    replications: int = 3

    def validated(self) -> "DomainRandomisationSettings":
        d = definition(self.task)
        if self.parameters is None:
            grid = list(d.parameter_grid)
            i = grid.index(d.start_parameter)
            parameters = tuple(grid[max(0, min(len(grid) - 1, i + k))] for k in (-3, -1, 1))
        else:
            parameters = tuple(float(p) for p in self.parameters)
        for p in parameters:
            if not d.parameter_grid[0] <= p <= d.parameter_grid[-1]:
                raise UserError(f"task parameter {p:g} is outside {d.parameter_grid[0]:g}..{d.parameter_grid[-1]:g}")
        if self.budget < 2 or self.replications < 1:
            raise UserError("the budget must be >= 2 rollouts and replications >= 1")
        return dataclasses.replace(self, parameters=parameters)

    def to_dict(self) -> dict:
        return {**dataclasses.asdict(self), "kind": KIND}


def run(context: TrialContext, settings: DomainRandomisationSettings) -> dict:
    s = settings
    d = definition(s.task)
    low, high = min(d.environment_densities), max(d.environment_densities)
    dmp = demonstration_dmp(s.task)
    results = []
    for index, parameter in enumerate(s.parameters):
        context.say(f"domain randomisation at {parameter:g}: {s.budget} rollouts, density {low}-{high} kg/m^3")
        rng = np.random.default_rng([context.seed, index])
        exploration = Exploration.joint(initial_exploration(s.task), d.n_dims, dmp.n_kernels,
                                        seed=context.seed * 97 + index)
        optimiser = PoWER(dmp.weights, exploration, n_best=10, draws=context.draws(s.task, f"dr search {parameter:g}"))
        rewards, densities = [], []
        for _ in range(s.budget):
            rollout = optimiser.ask()
            density = float(rng.uniform(low, high))
            result = context.run(f"dr search {parameter:g}", [RolloutRequest(s.task, rollout.weights, parameter, 1, 0,
                                                                             density)])[0]
            optimiser.tell(rollout, result.reward)
            rewards.append(result.reward)
            densities.append(density)
        requests = [RolloutRequest(s.task, optimiser.weights, parameter, env, 0)
                    for env in range(1, len(d.environment_densities) + 1) for _ in range(s.replications)]
        tested = context.run(f"dr test {parameter:g}", requests)
        per_env = np.array([r.success for r in tested]).reshape(len(d.environment_densities), s.replications)
        env_rewards = np.array([r.reward for r in tested]).reshape(per_env.shape).mean(axis=1)
        solved = [int(e + 1) for e in np.nonzero(per_env.all(axis=1))[0]]
        entry = {"parameter": parameter, "rewards": rewards, "densities": densities,
                 "environment_rewards": env_rewards.tolist(), "environments_solved": solved,
                 "solved_count": len(solved)}
        context.add_event("dr_result", entry)
        context.say(f"{parameter:g}: the randomised policy succeeds in {len(solved)} of "
                    f"{len(d.environment_densities)} environments {solved}")
        results.append(entry)
    return {"kind": KIND, "settings": s.to_dict(), "results": results,
            "solved_counts": [r["solved_count"] for r in results]}
