"""Exploration noise for policy search (LEARNING.md 2).

Weights are (D, N): D DMP dimensions with N kernels each. Noise is drawn per dimension from
an (N, N) covariance; dimensions that are not explored (planing explores the force DMP only)
get exactly zero noise.

- Plain: Sigma = alpha_eps * var(w_imitated) * I (eq. 3.15-3.16).
- Structured: Sigma = gamma * beta * R^-1 with R = A2^T A2, A2 the (N + 2) x N second-order
  finite-difference matrix: smooth perturbations that are small at the start and the end.
The factor beta follows a schedule (`ConstantSchedule`, `GeometricSchedule`, or the thesis'
`InverseSquaredReturnSchedule`, beta = 1 / sum_i r_i^2). Draws are seeded and the generator
state is part of `to_dict()` so a stored session resumes with the same draws.
`AdmissibleDraws` redraws a sample whose motion a check (the robot's limits) refuses before it
is spent as a rollout, the same for every explorer (PoWER's samples, CMA-ES's candidates).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Protocol, Sequence, TypeVar

import numpy as np

from .errors import LearningError

T = TypeVar("T")


def second_difference_matrix(n: int) -> np.ndarray:
    """A2, shape (n + 2, n): rows [1], [-2 1], [1 -2 1], ..., [1 -2], [1]."""
    if n < 1:
        raise LearningError(f"second_difference_matrix needs n >= 1, got {n}")
    a2 = np.zeros((n + 2, n))
    for j in range(n):
        a2[j, j] = 1.0
        a2[j + 1, j] = -2.0
        a2[j + 2, j] = 1.0
    return a2


def structured_precision(n: int, omega_2: float = 1.0) -> np.ndarray:
    """R = omega_2 A2^T A2 (n x n), the control-cost / precision matrix of structured noise."""
    a2 = second_difference_matrix(n)
    return omega_2 * (a2.T @ a2)


def structured_covariance(n: int, gamma: float = 1.0) -> np.ndarray:
    """gamma R^-1, normalised so that its largest diagonal entry equals gamma (the raw R^-1
    has entries of order n^4, which makes gamma hard to choose)."""
    inverse = np.linalg.inv(structured_precision(n))
    return gamma * inverse / np.max(np.diag(inverse))


def diagonal_covariance(imitated_weights, alpha_eps: float) -> np.ndarray:
    """alpha_eps * var(imitated weights of the dimension) * I (N x N)."""
    w = np.asarray(imitated_weights, dtype=float).reshape(-1)
    if w.size < 2:
        raise LearningError("diagonal_covariance needs at least two imitated weights")
    if alpha_eps <= 0:
        raise LearningError(f"alpha_eps must be positive, got {alpha_eps}")
    return alpha_eps * float(np.var(w)) * np.eye(w.size)


class NoiseSchedule(Protocol):
    """Scale factor beta of the exploration covariance for an update."""

    def factor(self, update_index: int, returns: np.ndarray | None) -> float: ...

    def to_dict(self) -> dict: ...


@dataclass(frozen=True)
class ConstantSchedule:
    """beta = value for every update."""
    value: float = 1.0

    def factor(self, update_index: int, returns: np.ndarray | None) -> float:
        return self.value

    def to_dict(self) -> dict:
        return {"kind": "constant", "value": self.value}


@dataclass(frozen=True)
class GeometricSchedule:
    """beta = initial * decay^update_index, never below floor."""
    initial: float = 1.0
    decay: float = 0.9
    floor: float = 0.0

    def factor(self, update_index: int, returns: np.ndarray | None) -> float:
        return max(self.floor, self.initial * self.decay ** update_index)

    def to_dict(self) -> dict:
        return {"kind": "geometric", "initial": self.initial, "decay": self.decay,
                "floor": self.floor}


@dataclass(frozen=True)
class InverseSquaredReturnSchedule:
    """The thesis' beta = scale / sum_i r_i^2 over the last update's returns (eq. 3.13; scale
    before the first update); the result is clipped to [floor, ceiling]. It needs returns
    (higher is better), which PoWER reports; the cost-based PI2 reports none, so with PI2 it
    stays at `scale` - use GeometricSchedule there."""
    scale: float = 1.0
    floor: float = 1e-6
    ceiling: float = 1.0

    def factor(self, update_index: int, returns: np.ndarray | None) -> float:
        if returns is None or len(returns) == 0:
            return min(self.ceiling, self.scale)
        total = float(np.sum(np.square(returns)))
        raw = self.ceiling if total <= 0 else self.scale / total
        return float(np.clip(raw, self.floor, self.ceiling))

    def to_dict(self) -> dict:
        return {"kind": "inverse_squared_return", "scale": self.scale, "floor": self.floor,
                "ceiling": self.ceiling}


def schedule_from_dict(data: dict) -> NoiseSchedule:
    kinds = {"constant": ConstantSchedule, "geometric": GeometricSchedule,
             "inverse_squared_return": InverseSquaredReturnSchedule}
    kind = data.get("kind")
    if kind not in kinds:
        raise LearningError(f"unknown noise schedule kind {kind!r}")
    return kinds[kind](**{k: v for k, v in data.items() if k != "kind"})


class Exploration:
    """Seeded Gaussian exploration over (D, N) weights.

    covariances: one (N, N) covariance per explored dimension, keyed by dimension index;
    other dimensions get zero noise. The effective covariance of an update is
    schedule.factor(...) * covariance.
    """

    def __init__(self, n_dims: int, n_kernels: int, covariances: dict[int, np.ndarray],
                 schedule: NoiseSchedule | None = None, seed: int | None = 0):
        if not covariances:
            raise LearningError("Exploration needs at least one explored dimension")
        self.n_dims, self.n_kernels = int(n_dims), int(n_kernels)
        self.covariances: dict[int, np.ndarray] = {}
        self._factors: dict[int, np.ndarray] = {}
        for dim, cov in covariances.items():
            dim = int(dim)
            cov = np.asarray(cov, dtype=float)
            if not 0 <= dim < self.n_dims:
                raise LearningError(f"explored dimension {dim} is outside 0..{self.n_dims - 1}")
            if cov.shape != (self.n_kernels, self.n_kernels):
                raise LearningError(f"covariance of dimension {dim} must be "
                                    f"({self.n_kernels}, {self.n_kernels}), got {cov.shape}")
            self.covariances[dim] = cov
            self._factors[dim] = _psd_factor(cov, f"covariance of dimension {dim}")
        self.joint_covariance: np.ndarray | None = None
        self._joint_factor: np.ndarray | None = None
        self.schedule: NoiseSchedule = schedule or ConstantSchedule()
        self.rng = np.random.default_rng(seed)
        self.update_index = 0
        self.last_returns: np.ndarray | None = None

    @classmethod
    def joint(cls, covariance: np.ndarray, n_dims: int, n_kernels: int,
              schedule: NoiseSchedule | None = None, seed: int | None = 0) -> "Exploration":
        """Noise from one full (D N, D N) covariance over the stacked weights (dimension-major,
        as `weights.reshape(-1)`), e.g. the empirical-Bayes predictive covariance."""
        cov = np.asarray(covariance, dtype=float)
        size = n_dims * n_kernels
        if cov.shape != (size, size):
            raise LearningError(f"joint covariance must be ({size}, {size}), got {cov.shape}")
        exploration = cls(n_dims, n_kernels,
                          {d: cov[d * n_kernels:(d + 1) * n_kernels, d * n_kernels:(d + 1) * n_kernels]
                           for d in range(n_dims)}, schedule, seed)
        exploration.joint_covariance = cov
        exploration._joint_factor = _psd_factor(cov, "joint covariance")
        return exploration

    @classmethod
    def structured(cls, n_dims: int, n_kernels: int, explored: Sequence[int], gamma: float,
                   schedule: NoiseSchedule | None = None, seed: int | None = 0) -> "Exploration":
        """Structured R^-1 noise of peak variance gamma on the explored dimensions."""
        cov = structured_covariance(n_kernels, gamma)
        return cls(n_dims, n_kernels, {d: cov for d in explored}, schedule, seed)

    @classmethod
    def diagonal(cls, imitated_weights: np.ndarray, explored: Sequence[int], alpha_eps: float,
                 schedule: NoiseSchedule | None = None, seed: int | None = 0) -> "Exploration":
        """Plain noise alpha_eps * var(w_d) * I from the imitated weights (D, N)."""
        w = np.asarray(imitated_weights, dtype=float)
        return cls(w.shape[0], w.shape[1], {d: diagonal_covariance(w[d], alpha_eps) for d in explored},
                   schedule, seed)

    @property
    def explored(self) -> tuple[int, ...]:
        return tuple(sorted(self.covariances))

    def current_factor(self) -> float:
        return float(self.schedule.factor(self.update_index, self.last_returns))

    def current_covariance(self, dim: int) -> np.ndarray:
        """Effective (N, N) covariance of dimension dim for the current update (zeros if not
        explored; for a joint covariance, the dimension's diagonal block)."""
        if dim not in self.covariances:
            return np.zeros((self.n_kernels, self.n_kernels))
        return self.current_factor() * self.covariances[dim]

    def sample(self, n_samples: int) -> np.ndarray:
        """Noise of shape (n_samples, D, N) at the current schedule factor."""
        scale = np.sqrt(self.current_factor())
        if self.joint_covariance is not None:
            standard = self.rng.standard_normal((n_samples, self.n_dims * self.n_kernels))
            flat = scale * standard @ self._joint_factor.T
            return flat.reshape(n_samples, self.n_dims, self.n_kernels)
        noise = np.zeros((n_samples, self.n_dims, self.n_kernels))
        for dim in self.explored:
            standard = self.rng.standard_normal((n_samples, self.n_kernels))
            noise[:, dim, :] = scale * standard @ self._factors[dim].T
        return noise

    def advance(self, returns=None) -> None:
        """Move the schedule on by one update (returns: that update's returns, for the thesis schedule)."""
        self.update_index += 1
        self.last_returns = None if returns is None else np.asarray(returns, dtype=float)

    def to_dict(self) -> dict:
        return {"n_dims": self.n_dims, "n_kernels": self.n_kernels,
                "covariances": {str(d): c.tolist() for d, c in self.covariances.items()},
                "joint_covariance": None if self.joint_covariance is None else self.joint_covariance.tolist(),
                "schedule": self.schedule.to_dict(), "rng": self.rng.bit_generator.state,
                "update_index": self.update_index,
                "last_returns": None if self.last_returns is None else self.last_returns.tolist()}

    @classmethod
    def from_dict(cls, data: dict) -> "Exploration":
        schedule = schedule_from_dict(data["schedule"])
        if data.get("joint_covariance") is not None:
            exploration = cls.joint(np.asarray(data["joint_covariance"]), data["n_dims"],
                                    data["n_kernels"], schedule, seed=None)
        else:
            exploration = cls(data["n_dims"], data["n_kernels"],
                              {int(d): np.asarray(c) for d, c in data["covariances"].items()},
                              schedule, seed=None)
        exploration.rng.bit_generator.state = data["rng"]
        exploration.update_index = int(data["update_index"])
        returns = data.get("last_returns")
        exploration.last_returns = None if returns is None else np.asarray(returns, dtype=float)
        return exploration


def _psd_factor(cov: np.ndarray, name: str) -> np.ndarray:
    """F with F F^T = cov for a symmetric positive semi-definite cov."""
    if not np.allclose(cov, cov.T, atol=1e-12 * max(1.0, np.abs(cov).max())):
        raise LearningError(f"{name} is not symmetric")
    values, vectors = np.linalg.eigh(cov)
    if values.min() < -1e-9 * max(1.0, values.max()):
        raise LearningError(f"{name} is not positive semi-definite (eigenvalue {values.min():.3g})")
    return vectors * np.sqrt(np.clip(values, 0.0, None))


#: Draws per exploration sample before a refused one is spent anyway (then it scores as the
#: task scores a refused motion). With a fifth of all draws admissible, 1 in 100 samples is spent.
DEFAULT_MAX_REDRAWS = 20


class AdmissibleDraws:
    """Exploration samples whose motion the system may make: each drawn sample is checked
    (``admissible(weights)``, e.g. the robot's joint-limit check of the motion they encode)
    before it is spent as a rollout, and a refused one is drawn again from the same
    distribution, at most ``max_redraws`` times; if every draw is refused, the last one is
    spent (the task refuses it and it scores as a refused rollout does). The same rule for
    every explorer: the exploration distribution restricted to admissible motions.

    Counts: ``drawn`` samples, ``redrawn`` (refused by the check and replaced), ``spent``
    (handed out as rollouts) of which ``spent_refused`` were refused (redraws exhausted)."""

    def __init__(self, admissible: Callable[[np.ndarray], bool], max_redraws: int = DEFAULT_MAX_REDRAWS):
        if max_redraws < 0:
            raise LearningError(f"max_redraws must be >= 0, got {max_redraws}")
        self.admissible = admissible
        self.max_redraws = int(max_redraws)
        self.drawn = self.redrawn = self.spent = self.spent_refused = 0

    def draw(self, sample: Callable[[], T], first: T | None = None,
             weights_of: Callable[[T], np.ndarray] = lambda x: x) -> T:
        """A sample from ``sample()`` (``first``, if given, is the first draw, already made)
        that ``admissible(weights_of(sample))`` accepts, or the last of max_redraws + 1 draws."""
        candidate = sample() if first is None else first
        for attempt in range(self.max_redraws + 1):
            self.drawn += 1
            ok = bool(self.admissible(weights_of(candidate)))
            if ok or attempt == self.max_redraws:
                break
            self.redrawn += 1
            candidate = sample()
        self.spent += 1
        self.spent_refused += 0 if ok else 1
        return candidate

    def to_dict(self) -> dict:
        return {"drawn": self.drawn, "redrawn": self.redrawn, "spent": self.spent,
                "spent_refused": self.spent_refused, "executed": self.spent - self.spent_refused,
                "max_redraws": self.max_redraws}
