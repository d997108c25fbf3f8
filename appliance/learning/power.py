"""PoWER with importance sampling (thesis Algorithm 2, LEARNING.md 4), ask/tell.

Each rollout runs w + eps (eps ~ N(0, Sigma) from an `Exploration`, e.g. the empirical-Bayes
predictive covariance). Every told rollout enters a memory; the best `n_best` by return are
kept (importance sampling) and after every `rollouts_per_update` rollouts

    w <- w + sum_k Q_k (w_k - w) / sum_k Q_k    over the memory,

w_k the weights the rollout ran with. Returns must be non-negative (they act as improper
probabilities); a negative return is rejected with LearningError rather than silently
clipped. With per-time-step rewards r_t (and constant noise over the rollout), Q_kt is the
reward-to-go and each kernel n uses Q_kn = sum_t psi_n(t) Q_kt / sum_t psi_n(t).
"""
from __future__ import annotations

import numpy as np

from .ask_tell import EXPLORATION, Rollout
from .errors import LearningError
from .exploration import AdmissibleDraws, Exploration


class PoWER:
    """PoWER over (D, N) weights.

    activations: (T, N) kernel activations psi_n(t) for per-step rewards (optional; e.g.
    `dmp.basis(dt)`); needed only when tell() gets step_rewards.
    draws: an `AdmissibleDraws` that checks every sample w + eps before ask() hands it out
    (a refused one is drawn again); None: every sample is handed out.
    """

    def __init__(self, weights: np.ndarray, exploration: Exploration, n_best: int = 10,
                 rollouts_per_update: int = 1, activations: np.ndarray | None = None,
                 draws: AdmissibleDraws | None = None):
        w = np.asarray(weights, dtype=float)
        if w.shape != (exploration.n_dims, exploration.n_kernels):
            raise LearningError(f"weights must have shape ({exploration.n_dims}, "
                                f"{exploration.n_kernels}), got {w.shape}")
        if n_best < 1 or rollouts_per_update < 1:
            raise LearningError("n_best and rollouts_per_update must be >= 1")
        self.weights = w.copy()
        self.exploration = exploration
        self.n_best = int(n_best)
        self.rollouts_per_update = int(rollouts_per_update)
        self.activations = None if activations is None else np.asarray(activations, dtype=float)
        self.draws = draws
        self.memory: list[dict] = []  # {"weights": (D, N), "return": float, "kernel_returns": (N,)}
        self.pending: np.ndarray | None = None
        self.rollout_count = 0
        self.update_index = 0
        self.returns: list[float] = []

    @property
    def best_return(self) -> float:
        return max(self.returns) if self.returns else float("nan")

    @property
    def best_weights(self) -> np.ndarray:
        """Weights of the best rollout in memory (the current mean if the memory is empty)."""
        return self.memory[0]["weights"].copy() if self.memory else self.weights.copy()

    def remember(self, weights: np.ndarray, episode_return: float) -> None:
        """Put an already-run rollout (e.g. the unperturbed initial policy) into the memory,
        so the first update does not jump to the first noisy rollout."""
        _check_non_negative(np.array([float(episode_return)]), "episode_return")
        w = np.asarray(weights, dtype=float).reshape(self.weights.shape)
        self.memory.append({"weights": w.copy(), "return": float(episode_return),
                            "kernel_returns": np.full(self.exploration.n_kernels, float(episode_return))})
        self.memory.sort(key=lambda entry: entry["return"], reverse=True)
        del self.memory[self.n_best:]

    def ask(self) -> Rollout:
        """The next rollout (the same one again until it is told)."""
        if self.pending is None:
            def sample() -> np.ndarray:
                return self.weights + self.exploration.sample(1)[0]
            self.pending = sample() if self.draws is None else self.draws.draw(sample)
        return Rollout(self.update_index, self.rollout_count, EXPLORATION, self.pending.copy())

    def tell(self, rollout: Rollout, episode_return: float, step_rewards=None) -> None:
        """Record the return (>= 0) of the pending rollout; step_rewards (T,) >= 0 optional,
        in which case the return used for ranking is their sum."""
        if self.pending is None or rollout.index != self.rollout_count:
            raise LearningError(f"rollout {rollout.index} is not the pending rollout")
        n_kernels = self.exploration.n_kernels
        if step_rewards is not None:
            if self.activations is None:
                raise LearningError("step_rewards need the kernel activations (activations=...)")
            rewards = np.asarray(step_rewards, dtype=float).reshape(-1)
            if rewards.shape[0] != self.activations.shape[0]:
                raise LearningError(f"step_rewards must have {self.activations.shape[0]} entries")
            _check_non_negative(rewards, "step_rewards")
            to_go = np.cumsum(rewards[::-1])[::-1]
            kernel_returns = (self.activations.T @ to_go) / self.activations.sum(axis=0)
            total = float(rewards.sum())
        else:
            total = float(episode_return)
            _check_non_negative(np.array([total]), "episode_return")
            kernel_returns = np.full(n_kernels, total)
        self.memory.append({"weights": self.pending, "return": total, "kernel_returns": kernel_returns})
        self.memory.sort(key=lambda entry: entry["return"], reverse=True)
        del self.memory[self.n_best:]
        self.returns.append(total)
        self.pending = None
        self.rollout_count += 1
        if self.rollout_count % self.rollouts_per_update == 0:
            self._update()

    def _update(self) -> None:
        q = np.stack([entry["kernel_returns"] for entry in self.memory])   # (M, N)
        offsets = np.stack([entry["weights"] for entry in self.memory]) - self.weights  # (M, D, N)
        total = q.sum(axis=0)
        safe = np.where(total > 0, total, 1.0)
        delta = np.einsum("mn,mdn->dn", q, offsets) / safe
        self.weights = self.weights + np.where(total > 0, delta, 0.0)
        self.exploration.advance(np.array([entry["return"] for entry in self.memory]))
        self.update_index += 1

    def to_dict(self) -> dict:
        return {"method": "power", "weights": self.weights.tolist(),
                "exploration": self.exploration.to_dict(), "n_best": self.n_best,
                "rollouts_per_update": self.rollouts_per_update,
                "activations": None if self.activations is None else self.activations.tolist(),
                "memory": [{"weights": e["weights"].tolist(), "return": e["return"],
                            "kernel_returns": e["kernel_returns"].tolist()} for e in self.memory],
                "pending": None if self.pending is None else self.pending.tolist(),
                "rollout_count": self.rollout_count, "update_index": self.update_index,
                "returns": self.returns}

    @classmethod
    def from_dict(cls, data: dict) -> "PoWER":
        if data.get("method") != "power":
            raise LearningError(f"state is not a PoWER state (method {data.get('method')!r})")
        optimiser = cls(np.asarray(data["weights"]), Exploration.from_dict(data["exploration"]),
                        n_best=data["n_best"], rollouts_per_update=data["rollouts_per_update"],
                        activations=None if data["activations"] is None else np.asarray(data["activations"]))
        optimiser.memory = [{"weights": np.asarray(e["weights"]), "return": float(e["return"]),
                             "kernel_returns": np.asarray(e["kernel_returns"])} for e in data["memory"]]
        optimiser.pending = None if data["pending"] is None else np.asarray(data["pending"])
        optimiser.rollout_count = int(data["rollout_count"])
        optimiser.update_index = int(data["update_index"])
        optimiser.returns = [float(r) for r in data["returns"]]
        return optimiser


def _check_non_negative(values: np.ndarray, name: str) -> None:
    if not np.all(np.isfinite(values)):
        raise LearningError(f"{name} must be finite")
    if np.any(values < 0):
        raise LearningError(f"{name} must be non-negative for PoWER (got {values.min():.6g}); "
                            f"transform costs into rewards, e.g. exp(-cost)")
