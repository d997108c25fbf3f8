"""One-rollout-at-a-time driver shared by the batch policy-search methods (PI2, episodic PI2).

A supervised session asks for one rollout, runs it, tells its cost, and may stop and resume
from `to_dict()` at any point: the noise of the current batch and every cost told so far are
part of the state, so a resumed optimiser hands out exactly the rollouts it would have.
"""
from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Callable, Literal

import numpy as np

from .errors import LearningError
from .exploration import Exploration

EXPLORATION = "exploration"
EVALUATION = "evaluation"


@dataclass(frozen=True)
class Rollout:
    """A rollout to run: weights (D, N); kind "exploration" (index k of the batch) or
    "evaluation" (the noiseless rollout after an update, index -1)."""
    update_index: int
    index: int
    kind: Literal["exploration", "evaluation"]
    weights: np.ndarray


class BatchAskTell(ABC):
    """K noisy rollouts per update, then (optionally) one noiseless evaluation rollout."""

    def __init__(self, weights: np.ndarray, exploration: Exploration, n_rollouts: int,
                 n_steps: int | None, evaluate_noiseless: bool):
        w = np.asarray(weights, dtype=float)
        if w.shape != (exploration.n_dims, exploration.n_kernels):
            raise LearningError(f"weights must have shape ({exploration.n_dims}, "
                                f"{exploration.n_kernels}), got {w.shape}")
        if n_rollouts < 2:
            raise LearningError(f"n_rollouts must be >= 2, got {n_rollouts}")
        self.weights = w.copy()
        self.exploration = exploration
        self.n_rollouts = int(n_rollouts)
        self.n_steps = n_steps
        self.evaluate_noiseless = bool(evaluate_noiseless)
        self.update_index = 0
        self.noise: np.ndarray | None = None
        self.terminal_costs = np.full(self.n_rollouts, np.nan)
        self.step_costs: np.ndarray | None = None
        self.awaiting_evaluation = False
        self.history: list[dict] = []
        self.baseline_cost: float | None = None

    @abstractmethod
    def compute_update(self, noise: np.ndarray, terminal_costs: np.ndarray,
                       step_costs: np.ndarray | None) -> np.ndarray:
        """Weight change (D, N) from a finished batch."""

    def ask(self) -> Rollout:
        """The next rollout to run (the same one again until it is told)."""
        if self.awaiting_evaluation:
            return Rollout(self.update_index, -1, EVALUATION, self.weights.copy())
        self._ensure_batch()
        index = int(np.flatnonzero(np.isnan(self.terminal_costs))[0])
        return Rollout(self.update_index, index, EXPLORATION, self.weights + self.noise[index])

    def ask_batch(self) -> list[Rollout]:
        """All exploration rollouts of the current batch not yet told."""
        if self.awaiting_evaluation:
            return [self.ask()]
        self._ensure_batch()
        return [Rollout(self.update_index, int(k), EXPLORATION, self.weights + self.noise[k])
                for k in np.flatnonzero(np.isnan(self.terminal_costs))]

    def tell(self, rollout: Rollout, terminal_cost: float, step_costs=None) -> None:
        """Record the cost of a rollout from ask(): terminal_cost (scalar) and, optionally,
        per-step costs (n_steps,)."""
        if rollout.update_index != self.update_index:
            raise LearningError(f"rollout belongs to update {rollout.update_index}, the "
                                f"optimiser is at update {self.update_index}")
        cost = float(terminal_cost)
        if not np.isfinite(cost):
            raise LearningError(f"terminal_cost must be finite, got {terminal_cost}")
        if rollout.kind == EVALUATION:
            if not self.awaiting_evaluation:
                raise LearningError("no evaluation rollout is pending")
            self.history[-1]["evaluation_cost"] = cost
            self.awaiting_evaluation = False
            return
        if self.noise is None or not np.isnan(self.terminal_costs[rollout.index]):
            raise LearningError(f"exploration rollout {rollout.index} is not pending")
        if step_costs is not None:
            steps = np.asarray(step_costs, dtype=float).reshape(-1)
            if self.n_steps is not None and steps.shape != (self.n_steps,):
                raise LearningError(f"step_costs must have {self.n_steps} entries, got {steps.shape[0]}")
            if not np.all(np.isfinite(steps)):
                raise LearningError("step_costs contain NaN or infinite values")
            if self.step_costs is None:
                self.step_costs = np.zeros((self.n_rollouts, steps.shape[0]))
            self.step_costs[rollout.index] = steps
        self.terminal_costs[rollout.index] = cost
        if not np.any(np.isnan(self.terminal_costs)):
            self._finish_batch()

    def set_baseline_cost(self, cost: float | None) -> None:
        """The measured cost of the current (unperturbed) policy, or None.

        Not in the thesis' Algorithm 1: with a baseline the update weighs the
        current policy as one more rollout with zero noise, so a batch whose
        every exploration is worse than the current policy moves it little
        instead of toward the least bad exploration. Terminal costs only."""
        if cost is not None and not np.isfinite(cost):
            raise LearningError(f"baseline cost must be finite, got {cost}")
        self.baseline_cost = None if cost is None else float(cost)

    def run_update(self, evaluate: Callable[[np.ndarray], tuple[float, np.ndarray | None]]) -> float | None:
        """Run one full update with `evaluate(weights) -> (terminal_cost, step_costs or None)`;
        returns the noiseless cost after the update (None if evaluation is off)."""
        for rollout in self.ask_batch():
            self.tell(rollout, *evaluate(rollout.weights))
        if self.awaiting_evaluation:
            rollout = self.ask()
            self.tell(rollout, evaluate(rollout.weights)[0])
            return self.history[-1]["evaluation_cost"]
        return None

    def _ensure_batch(self) -> None:
        if self.noise is None:
            self.noise = self.exploration.sample(self.n_rollouts)
            self.terminal_costs = np.full(self.n_rollouts, np.nan)
            self.step_costs = None

    def _finish_batch(self) -> None:
        if self.baseline_cost is not None and self.step_costs is None:
            noise = np.concatenate([self.noise, np.zeros_like(self.noise[:1])])
            delta = self.compute_update(noise, np.append(self.terminal_costs, self.baseline_cost), None)
        else:
            delta = self.compute_update(self.noise, self.terminal_costs, self.step_costs)
        self.weights = self.weights + delta
        totals = self.terminal_costs if self.step_costs is None else \
            self.terminal_costs + self.step_costs.sum(axis=1)
        self.history.append({"update": self.update_index, "rollout_costs": totals.tolist(),
                             "noise_factor": self.exploration.current_factor()})
        self.exploration.advance()  # costs are not returns: no return-driven schedule here
        self.update_index += 1
        self.noise = None
        self.terminal_costs = np.full(self.n_rollouts, np.nan)
        self.step_costs = None
        self.awaiting_evaluation = self.evaluate_noiseless

    def state_dict(self) -> dict:
        """Optimiser state common to every batch method (JSON-serialisable)."""
        return {"weights": self.weights.tolist(), "exploration": self.exploration.to_dict(),
                "n_rollouts": self.n_rollouts, "n_steps": self.n_steps,
                "evaluate_noiseless": self.evaluate_noiseless, "update_index": self.update_index,
                "noise": None if self.noise is None else self.noise.tolist(),
                "terminal_costs": [None if np.isnan(c) else float(c) for c in self.terminal_costs],
                "step_costs": None if self.step_costs is None else self.step_costs.tolist(),
                "awaiting_evaluation": self.awaiting_evaluation, "history": self.history,
                "baseline_cost": self.baseline_cost}

    def load_state(self, data: dict) -> None:
        self.update_index = int(data["update_index"])
        self.noise = None if data["noise"] is None else np.asarray(data["noise"], dtype=float)
        self.terminal_costs = np.array([np.nan if c is None else c for c in data["terminal_costs"]],
                                       dtype=float)
        self.step_costs = None if data["step_costs"] is None else np.asarray(data["step_costs"], dtype=float)
        self.awaiting_evaluation = bool(data["awaiting_evaluation"])
        self.history = list(data["history"])
        self.baseline_cost = data.get("baseline_cost")


def softmax_over_rollouts(costs: np.ndarray, c: float) -> np.ndarray:
    """P = exp(-c (S - min S) / (max S - min S)) normalised over the rollout axis (last).

    lambda is eliminated with c (eq. 3.10). Where max = min (all costs equal) the weights are
    uniform."""
    low = costs.min(axis=-1, keepdims=True)
    spread = costs.max(axis=-1, keepdims=True) - low
    flat = spread <= 1e-12 * np.maximum(1.0, np.abs(low))
    scaled = np.where(flat, 0.0, (costs - low) / np.where(flat, 1.0, spread))
    weights = np.exp(-c * scaled)
    return weights / weights.sum(axis=-1, keepdims=True)
