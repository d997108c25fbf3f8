"""Incremental learning of a parametric skill (thesis Algorithm 3, LEARNING.md 8).

DB = {(l_k, w_k)} starts with one optimised demonstration and J = 1. For each task parameter
l: predict w = V^T phi(l); if the rollout fails, optimise from the prediction with policy
search (PoWER by default) using the empirical-Bayes predictive covariance as exploration; add
the result; re-select the orders; refit; recompute the EB covariance.

Generalisation capability g(model): the length of task-parameter range (grid stepped one unit
at a time) over which the prediction succeeds in `n_replications` consecutive rollouts
(thesis: 5). Weights are handled as flat (N_w,) vectors; `weights_shape` (e.g. (D, N)) is the
shape the task's rollout receives.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, Sequence

import numpy as np

from .empirical_bayes import EmpiricalBayesFit, fit_empirical_bayes
from .errors import LearningError
from .exploration import AdmissibleDraws, Exploration
from .gpdmp import GPDMP, as_parameter_matrix, fit_gpdmp, polynomial_features
from .model_selection import DEFAULT_CRITERION, Criterion, select_orders
from .power import PoWER
from .tasks import Task, exploration_draws


@dataclass
class SkillDatabase:
    """Task parameters (K, p) and weights (K, N_w) of the samples learned so far."""
    parameters: list[np.ndarray] = field(default_factory=list)
    weights: list[np.ndarray] = field(default_factory=list)

    def __len__(self) -> int:
        return len(self.parameters)

    def add(self, parameter, weights, replace_within: float | None = None) -> None:
        """Add a sample; with replace_within (task units), samples closer than that to the new
        parameter are dropped first (keep the most recent sample per region)."""
        lp = as_parameter_matrix(parameter)[0]
        w = np.asarray(weights, dtype=float).reshape(-1)
        if self.weights and w.shape != self.weights[0].shape:
            raise LearningError(f"weights must have {self.weights[0].size} entries, got {w.size}")
        if replace_within is not None:
            keep = [i for i, p in enumerate(self.parameters) if np.linalg.norm(p - lp) >= replace_within]
            self.parameters = [self.parameters[i] for i in keep]
            self.weights = [self.weights[i] for i in keep]
        self.parameters.append(lp)
        self.weights.append(w)

    def arrays(self) -> tuple[np.ndarray, np.ndarray]:
        if not self.parameters:
            raise LearningError("the skill database is empty")
        return np.stack(self.parameters), np.stack(self.weights)

    def to_dict(self) -> dict:
        return {"parameters": [p.tolist() for p in self.parameters],
                "weights": [w.tolist() for w in self.weights]}

    @classmethod
    def from_dict(cls, data: dict) -> "SkillDatabase":
        return cls([np.asarray(p, dtype=float) for p in data["parameters"]],
                   [np.asarray(w, dtype=float) for w in data["weights"]])


@dataclass(frozen=True)
class SearchResult:
    """Outcome of policy search on one task parameter: final weights (N_w,), rollouts used,
    whether the final weights succeeded, and the returns seen."""
    weights: np.ndarray
    rollouts: int
    success: bool
    returns: tuple[float, ...]


# policy_search(task, l, w_init, covariance, max_rollouts, initial_return=reward of w_init)
PolicySearch = Callable[..., SearchResult]


def power_search(task: Task, parameter, initial: np.ndarray, covariance: np.ndarray,
                 max_rollouts: int, weights_shape: tuple[int, ...] | None = None,
                 n_best: int = 10, seed: int = 0, stop_on_success: bool = True,
                 initial_return: float | None = None, draws: AdmissibleDraws | None = None) -> SearchResult:
    """PoWER from `initial` (N_w,) with exploration covariance (N_w, N_w), at most
    max_rollouts rollouts. The unperturbed initial policy seeds the memory (its return is
    measured unless initial_return is given, which costs no rollout). Stops at the first
    successful rollout if stop_on_success; returns the best rollout seen.
    draws: the check of every exploration sample before it is spent (default: the task's
    `exploration_draws`, if it has one; see `Task`)."""
    w0 = np.asarray(initial, dtype=float).reshape(-1)
    task_shape = _task_shape(weights_shape, w0.size)
    shape = (1, w0.size) if weights_shape is None else tuple(weights_shape)
    exploration = Exploration.joint(covariance, shape[0], int(np.prod(shape[1:])), seed=seed)
    draws = exploration_draws(task) if draws is None else draws
    optimiser = PoWER(w0.reshape(exploration.n_dims, exploration.n_kernels), exploration, n_best=n_best,
                      draws=draws)
    used = 0
    if initial_return is None:
        initial_outcome = task.rollout(w0.reshape(task_shape), parameter)
        initial_return, used = initial_outcome.reward, 1
        if stop_on_success and initial_outcome.success:
            return SearchResult(w0.copy(), used, True, (initial_return,))
    optimiser.remember(w0, initial_return)
    returns = [float(initial_return)]
    best = (float(initial_return), w0.copy(), False)
    while used < max_rollouts:
        rollout = optimiser.ask()
        outcome = task.rollout(rollout.weights.reshape(task_shape), parameter)
        used += 1
        returns.append(outcome.reward)
        optimiser.tell(rollout, outcome.reward)
        if outcome.reward > best[0]:
            best = (outcome.reward, rollout.weights.reshape(-1), outcome.success)
        if stop_on_success and outcome.success:
            return SearchResult(rollout.weights.reshape(-1), used, True, tuple(returns))
    return SearchResult(best[1], used, bool(best[2]), tuple(returns))


@dataclass(frozen=True)
class GeneralisationReport:
    """successes (G,) per grid point; capability: successful grid points times the step (task
    units); longest_run: length of the longest contiguous successful stretch."""
    grid: np.ndarray
    successes: np.ndarray
    capability: float
    longest_run: float


def generalisation_capability(predict: Callable[[object], np.ndarray], task: Task, grid,
                              weights_shape: tuple[int, ...] | None = None,
                              n_replications: int = 5, executor=None, seed: int = 0) -> GeneralisationReport:
    """Evaluate the model's prediction at every grid point (a 1-D grid stepped one unit);
    a point counts if n_replications consecutive rollouts succeed.

    executor (appliance.executor): run the whole grid as one batch of independent rollouts
    (every replication runs, with per-rollout seeds from ``seed`` for a task that takes one;
    the task must be picklable or a TaskSpec). Without it, in this process, a point's
    replications stop at its first failure."""
    points = np.asarray(grid, dtype=float).reshape(-1)
    if points.size < 2:
        raise LearningError("the generalisation grid needs at least two points")
    step = float(np.median(np.diff(points)))
    successes = np.zeros(points.size, dtype=bool)
    predicted = [np.asarray(predict(point), dtype=float) for point in points]
    shaped = [w.reshape(_task_shape(weights_shape, w.size)) for w in predicted]
    if executor is not None:
        from appliance.executor import run_grid

        rows = run_grid(executor, task, shaped, list(points), n_replications, seed=seed)
        successes[:] = [all(r.outcome.success for r in row) for row in rows]
    else:
        for i, point in enumerate(points):
            successes[i] = all(task.rollout(shaped[i], point).success for _ in range(n_replications))
    longest = current = 0
    for ok in successes:
        current = current + 1 if ok else 0
        longest = max(longest, current)
    return GeneralisationReport(points, successes, float(successes.sum() * step), float(longest * step))


@dataclass(frozen=True)
class StepReport:
    """What one learn() call did."""
    parameter: float
    predicted_success: bool
    rollouts: int
    search_success: bool
    orders: tuple[int, ...]


class IncrementalLearner:
    """Algorithm 3 over an abstract task.

    blocks: weight block sizes (one per DMP dimension) for per-dimension orders; prior_scale:
    Lambda (N_w, N_w) of the EB prior (`structured_prior_scale`); policy_search(task, l,
    w_init, covariance, max_rollouts, initial_return=...) -> SearchResult (default:
    `power_search`, seeded with seed and the number of searches so far).
    The EB covariance uses the design of the highest selected order (one Phi for all weights,
    as in LEARNING.md 7); the mean comes from the per-block GPDMP.
    """

    def __init__(self, task: Task, database: SkillDatabase, prior_scale: np.ndarray,
                 blocks: Sequence[int] | None = None, weights_shape: tuple[int, ...] | None = None,
                 policy_search: PolicySearch | None = None, criterion: Criterion = DEFAULT_CRITERION,
                 max_order: int | None = None, max_rollouts: int = 100,
                 replace_within: float | None = None, seed: int = 0):
        if len(database) == 0:
            raise LearningError("incremental learning starts from a database with one sample")
        self.task = task
        self.database = database
        self.prior_scale = np.asarray(prior_scale, dtype=float)
        self.blocks = blocks
        self.weights_shape = weights_shape
        self.criterion: Criterion = criterion
        self.max_order = max_order
        self.max_rollouts = int(max_rollouts)
        self.replace_within = replace_within
        self.seed = int(seed)
        self.searches = 0
        self.policy_search = policy_search or (
            lambda task_, l, w, cov, budget, initial_return=None: power_search(
                task_, l, w, cov, budget, weights_shape, initial_return=initial_return,
                seed=self.seed * 100003 + self.searches))
        self.model: GPDMP | None = None
        self.evidence: EmpiricalBayesFit | None = None
        self.total_rollouts = 0
        self.refit()

    def refit(self) -> None:
        """Re-select orders, refit V and the EB hyper-parameters on the current database."""
        params, weights = self.database.arrays()
        orders = (1,) * (1 if self.blocks is None else len(self.blocks)) if len(params) == 1 else \
            select_orders(params, weights, self.blocks, self.criterion, self.max_order)
        self.model = fit_gpdmp(params, weights, orders, self.blocks)
        phi = polynomial_features(self.model.normaliser(params), max(orders))
        self.evidence = fit_empirical_bayes(phi, weights, self.prior_scale, blocks=self.blocks)

    def predict(self, parameter) -> np.ndarray:
        return self.model.predict(parameter)

    def exploration_covariance(self, parameter) -> np.ndarray:
        """EB predictive covariance (N_w, N_w) at a task parameter."""
        phi = polynomial_features(self.model.normaliser(parameter), max(self.model.orders))[0]
        return self.evidence.predict(phi)[1]

    def learn(self, parameter, max_rollouts: int | None = None,
              always_search: bool = False) -> StepReport:
        """One step of Algorithm 3 at a task parameter (always_search: optimise even when the
        prediction succeeds, as Algorithm 4 does for its chosen task)."""
        predicted = self.predict(parameter)
        outcome = self.task.rollout(predicted.reshape(_task_shape(self.weights_shape, predicted.size)), parameter)
        self.total_rollouts += 1
        if outcome.success and not always_search:
            return StepReport(float(np.ravel(parameter)[0]), True, 1, True, self.model.orders)
        budget = self.max_rollouts if max_rollouts is None else int(max_rollouts)
        result = self.policy_search(self.task, parameter, predicted,
                                    self.exploration_covariance(parameter), budget,
                                    initial_return=outcome.reward)
        self.searches += 1
        self.total_rollouts += result.rollouts
        self.database.add(parameter, result.weights, self.replace_within)
        self.refit()
        return StepReport(float(np.ravel(parameter)[0]), bool(outcome.success), 1 + result.rollouts,
                          result.success, self.model.orders)


def _task_shape(weights_shape: tuple[int, ...] | None, size: int) -> tuple[int, ...]:
    return (size,) if weights_shape is None else tuple(weights_shape)
