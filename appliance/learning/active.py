"""Active task selection for incremental learning (thesis Algorithm 4, LEARNING.md 9).

Learning-rate model: rewards along policy-search iterations follow phi(t) = c - exp(a (t - b))
with a < 0, so they rise toward c (the thesis prints exp(a (t - b)) + c, which with a < 0
falls; LEARNING.md 9 says fit the sign so it rises). Fitted once, on the first task.

Reward model R(tau): a Gaussian-process regression (RBF kernel) of the current model's rewards
on an evaluation grid. For each candidate tau_c: t_c = phi^-1(R(tau_c)),
dR = phi(t_c + Delta) - R(tau_c), predicted r(tau) = R(tau) + dR exp(c_d |tau - tau_c|^2)
(c_d = -0.1 per squared task unit), EISP(tau_c) = mean over the grid of r - R. The task with
the largest EISP is trained for Delta policy-search updates (not to convergence).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
import scipy.optimize

from .errors import LearningError
from .incremental import IncrementalLearner
from .tasks import Task


@dataclass(frozen=True)
class LearningRateModel:
    """phi(t) = c - exp(a (t - b)), a < 0 (rewards per policy-search iteration t)."""
    a: float
    b: float
    c: float

    def __call__(self, t) -> np.ndarray:
        return self.c - np.exp(self.a * (np.asarray(t, dtype=float) - self.b))

    def inverse(self, reward) -> np.ndarray:
        """Iteration t at which phi(t) = reward; rewards at or above c map to +inf."""
        r = np.asarray(reward, dtype=float)
        gap = self.c - r
        with np.errstate(divide="ignore", invalid="ignore"):
            t = self.b + np.log(np.where(gap > 0, gap, 1.0)) / self.a
        return np.where(gap > 0, t, np.inf)


def fit_learning_rate_model(rewards) -> LearningRateModel:
    """Least-squares fit of phi to rewards[t], t = 0, 1, ... (at least 3 values)."""
    r = np.asarray(rewards, dtype=float).reshape(-1)
    if r.size < 3 or not np.all(np.isfinite(r)):
        raise LearningError("fitting the learning-rate model needs at least 3 finite rewards")
    t = np.arange(r.size, dtype=float)
    c0 = r.max() + 0.1 * max(np.ptp(r), 1e-6)
    a0 = -1.0 / max(r.size / 3.0, 1.0)
    b0 = np.log(max(c0 - r[0], 1e-9)) / -a0

    def model(t_, a, b, c):
        return c - np.exp(a * (t_ - b))

    try:
        (a, b, c), _ = scipy.optimize.curve_fit(
            model, t, r, p0=[a0, b0, c0],
            bounds=([-np.inf, -np.inf, r.max()], [-1e-9, np.inf, np.inf]), maxfev=20000)
    except RuntimeError as error:
        raise LearningError(f"the learning-rate model did not fit: {error}") from None
    return LearningRateModel(float(a), float(b), float(c))


class RewardModel:
    """GP regression of rewards over scalar task parameters (RBF kernel, fixed length scale in
    task units, noise variance relative to the reward variance)."""

    def __init__(self, length_scale: float, noise: float = 1e-2):
        if length_scale <= 0:
            raise LearningError(f"length_scale must be positive, got {length_scale}")
        self.length_scale, self.noise = float(length_scale), float(noise)
        self._points = self._alpha = None
        self._mean = 0.0

    def _kernel(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        return np.exp(-0.5 * ((x[:, None] - y[None, :]) / self.length_scale) ** 2)

    def fit(self, points, rewards) -> "RewardModel":
        x = np.asarray(points, dtype=float).reshape(-1)
        r = np.asarray(rewards, dtype=float).reshape(-1)
        if x.shape != r.shape:
            raise LearningError("points and rewards must have the same length")
        self._mean = float(r.mean())
        gram = self._kernel(x, x) + self.noise * np.eye(x.size)
        self._points, self._alpha = x, np.linalg.solve(gram, r - self._mean)
        return self

    def predict(self, points) -> np.ndarray:
        if self._points is None:
            raise LearningError("fit the reward model first")
        x = np.asarray(points, dtype=float).reshape(-1)
        return self._mean + self._kernel(x, self._points) @ self._alpha


def eisp_scores(grid, reward_estimate, learning_rate: LearningRateModel, delta: int = 2,
                c_d: float = -0.1) -> np.ndarray:
    """Expected improvement of the skill performance for every candidate on the grid."""
    tau = np.asarray(grid, dtype=float).reshape(-1)
    current = np.asarray(reward_estimate, dtype=float).reshape(-1)
    if tau.shape != current.shape:
        raise LearningError("grid and reward_estimate must have the same length")
    t_c = learning_rate.inverse(current)
    gain = np.where(np.isfinite(t_c), learning_rate(np.where(np.isfinite(t_c), t_c, 0.0) + delta) - current, 0.0)
    spread = np.exp(c_d * (tau[None, :] - tau[:, None]) ** 2)       # (candidate, grid)
    return np.mean(gain[:, None] * spread, axis=1)


@dataclass(frozen=True)
class ActiveStep:
    """One iteration: chosen task, fraction of the grid succeeding after it, rollouts so far."""
    parameter: float
    success_fraction: float
    total_rollouts: int


def active_incremental_learning(learner: IncrementalLearner, task: Task, grid,
                                learning_rate: LearningRateModel, n_iterations: int,
                                delta: int = 2, rollouts_per_update: int = 1,
                                selection: Literal["active", "random"] = "active",
                                length_scale: float | None = None, c_d: float = -0.1,
                                seed: int = 0) -> list[ActiveStep]:
    """Run Algorithm 4 (or the random-order baseline) for n_iterations; stops early once
    the whole grid succeeds. The chosen task gets delta policy-search updates of
    rollouts_per_update rollouts each (PoWER as used here updates after every rollout, so
    the default is delta rollouts)."""
    points = np.asarray(grid, dtype=float).reshape(-1)
    rng = np.random.default_rng(seed)
    scale = float(np.ptp(points) / 5.0) if length_scale is None else length_scale
    history = []
    for _ in range(n_iterations):
        outcomes = [task.rollout(_shape(learner, learner.predict(p)), p) for p in points]
        rewards = np.array([o.reward for o in outcomes])
        successes = np.array([o.success for o in outcomes])
        if successes.all():
            break
        if selection == "active":
            estimate = RewardModel(scale).fit(points, rewards).predict(points)
            chosen = points[int(np.argmax(eisp_scores(points, estimate, learning_rate, delta, c_d)))]
        elif selection == "random":
            chosen = points[int(rng.integers(points.size))]
        else:
            raise LearningError(f"selection must be 'active' or 'random', got {selection!r}")
        learner.learn(chosen, max_rollouts=delta * rollouts_per_update, always_search=True)
        after = np.mean([task.rollout(_shape(learner, learner.predict(p)), p).success for p in points])
        history.append(ActiveStep(float(chosen), float(after), learner.total_rollouts))
    return history


def _shape(learner: IncrementalLearner, weights: np.ndarray) -> np.ndarray:
    return weights.reshape(learner.weights_shape) if learner.weights_shape else weights
