"""The abstract task the learning loops run, and cheap synthetic tasks for tests and benches.

A task runs one rollout with weights w at a task parameter l (string length, basket distance,
board; a scalar or a vector) and reports an `Outcome`: a non-negative reward (higher is
better; what PoWER needs), a success flag, and optionally a cost (lower is better; what PI2
needs). Real trials (robot or MuJoCo emulator) implement the same protocol.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from .dmp import DMP, fit_dmp
from .errors import LearningError


@dataclass(frozen=True)
class Outcome:
    """Result of one rollout: reward >= 0, success, cost (None if the task has none),
    step_costs (T,) or None, info: task-specific measurements."""
    reward: float
    success: bool
    cost: float | None = None
    step_costs: np.ndarray | None = None
    info: dict = field(default_factory=dict)


class Task(Protocol):
    """Anything that runs a rollout with weights at a task parameter.

    A task that checks its motions before they run (the robot's limits) may also have an
    attribute `exploration_draws`: an `AdmissibleDraws` (exploration.py) with that check,
    which the policy searches use to redraw exploration samples it would refuse."""

    def rollout(self, weights: np.ndarray, task_parameter) -> Outcome: ...


def exploration_draws(task):
    """The task's `exploration_draws` (an AdmissibleDraws), or None if it has none."""
    return getattr(task, "exploration_draws", None)


class ViaPointTask:
    """2-D point-to-point movement that must pass a via point (a standard PI2 benchmark).

    A DMP with `n_kernels` per dimension is fitted to a straight minimum-jerk line from (0, 0)
    to (1, 1) m in 1 s and rolled out at dt_s. Cost = via_weight * |x(t_via) - p_via|^2
    (metres) as the step cost at t_via, plus accel_weight * |a_t|^2 dt at every step.
    Reward = exp(-cost); success = via distance below tolerance_m. The task parameter is ignored.
    """

    def __init__(self, n_kernels: int = 10, dt_s: float = 0.01, via_time_s: float = 0.5,
                 via_point=(0.3, 0.6), via_weight: float = 1e3, accel_weight: float = 1e-5,
                 tolerance_m: float = 0.01):
        t = np.arange(0.0, 1.0 + dt_s / 2, dt_s)
        u = t / t[-1]
        s = 10 * u ** 3 - 15 * u ** 4 + 6 * u ** 5
        self.dmp: DMP = fit_dmp(t, np.column_stack([s, s]), n_kernels)
        self.dt_s = dt_s
        self.n_steps = len(t)
        self.via_index = int(round(via_time_s / dt_s))
        self.via_point = np.asarray(via_point, dtype=float)
        self.via_weight = via_weight
        self.accel_weight = accel_weight
        self.tolerance_m = tolerance_m

    def step_costs(self, weights: np.ndarray) -> np.ndarray:
        """Per-step costs (T,) or (K, T) for weights (D, N) or (K, D, N)."""
        trajectory = self.dmp.rollout(self.dt_s, weights=weights)
        costs = self.accel_weight * np.sum(trajectory.accelerations ** 2, axis=-1) * self.dt_s
        miss = trajectory.positions[..., self.via_index, :] - self.via_point
        costs[..., self.via_index] += self.via_weight * np.sum(miss ** 2, axis=-1)
        return costs

    def via_distance(self, weights: np.ndarray) -> np.ndarray:
        positions = self.dmp.rollout(self.dt_s, weights=weights).positions
        return np.linalg.norm(positions[..., self.via_index, :] - self.via_point, axis=-1)

    def cost(self, weights: np.ndarray) -> np.ndarray:
        """Total cost, scalar or (K,)."""
        return self.step_costs(weights).sum(axis=-1)

    def evaluate(self, weights: np.ndarray) -> tuple[float, np.ndarray]:
        """(terminal cost 0, step costs (T,)): the form PI2's run_update expects."""
        return 0.0, self.step_costs(weights)

    def rollout(self, weights: np.ndarray, task_parameter=None) -> Outcome:
        steps = self.step_costs(weights)
        cost = float(steps.sum())
        distance = float(self.via_distance(weights))
        return Outcome(reward=float(np.exp(-cost)), success=distance < self.tolerance_m,
                       cost=cost, step_costs=steps, info={"via_distance_m": distance})


class PolynomialSkillTask:
    """Synthetic parametric skill: the ideal weights are a known polynomial of the task
    parameter, w*(l) = sum_j coefficients[j] ((l - centre) / scale)^j + offset.

    Reward = exp(-|w - w*(l)|^2 / width^2), success = |w - w*(l)| < tolerance. `offset`
    (N_w,) plays the environment difference between simulation and the real system.
    Scalar task parameters only.
    """

    def __init__(self, coefficients, centre: float = 0.0, scale: float = 1.0,
                 width: float = 1.0, tolerance: float = 0.3, offset=None):
        self.coefficients = np.atleast_2d(np.asarray(coefficients, dtype=float))
        self.centre, self.scale = float(centre), float(scale)
        self.width, self.tolerance = float(width), float(tolerance)
        n_weights = self.coefficients.shape[1]
        self.offset = np.zeros(n_weights) if offset is None else np.asarray(offset, dtype=float)
        if self.offset.shape != (n_weights,):
            raise LearningError(f"offset must have {n_weights} entries, got {self.offset.shape}")

    @property
    def n_weights(self) -> int:
        return self.coefficients.shape[1]

    def ideal_weights(self, task_parameter: float) -> np.ndarray:
        x = (float(task_parameter) - self.centre) / self.scale
        powers = x ** np.arange(self.coefficients.shape[0])
        return powers @ self.coefficients + self.offset

    def rollout(self, weights: np.ndarray, task_parameter) -> Outcome:
        w = np.asarray(weights, dtype=float).reshape(-1)
        if w.shape != (self.n_weights,):
            raise LearningError(f"weights must have {self.n_weights} entries, got {w.shape}")
        distance = float(np.linalg.norm(w - self.ideal_weights(task_parameter)))
        return Outcome(reward=float(np.exp(-(distance / self.width) ** 2)),
                       success=distance < self.tolerance, cost=distance ** 2,
                       info={"distance": distance})
