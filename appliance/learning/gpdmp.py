"""GPDMP: global parametric skill model w(l) = V^T phi(l) (LEARNING.md 5).

The task parameter l (raw units: cm of string, cm of basket distance; a scalar or a vector of
p entries) is normalised inside the model, x = (l - centre) / scale with centre and half-range
taken from the database, so callers pass raw units and high orders stay well conditioned.
phi(l) holds the monomials of x of total degree < J (J = 1: constant model; for scalar l,
phi_j = x^j, j = 0 .. J-1). The weights w (N_w, all DMP dimensions stacked, dimension-major)
are split into blocks, one per DMP dimension, each with its own order (the thesis picks "2nd
order for Y, zero for Z"); each block is fitted by least squares (lstsq, never an inverse).
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from itertools import combinations_with_replacement
from typing import Sequence

import numpy as np

from .errors import LearningError


@dataclass(frozen=True)
class TaskNormaliser:
    """x = (l - centre) / scale, per task-parameter component."""
    centre: np.ndarray
    scale: np.ndarray

    @classmethod
    def fit(cls, parameters) -> "TaskNormaliser":
        """Centre and half-range of the database's task parameters (scale 1 where constant)."""
        lp = as_parameter_matrix(parameters)
        low, high = lp.min(axis=0), lp.max(axis=0)
        half_range = (high - low) / 2.0
        return cls(centre=(high + low) / 2.0, scale=np.where(half_range > 0, half_range, 1.0))

    def __call__(self, parameters) -> np.ndarray:
        lp = as_parameter_matrix(parameters)
        if lp.shape[1] != self.centre.shape[0]:
            raise LearningError(f"task parameters must have {self.centre.shape[0]} components, "
                                f"got {lp.shape[1]}")
        return (lp - self.centre) / self.scale

    def to_dict(self) -> dict:
        return {"centre": self.centre.tolist(), "scale": self.scale.tolist()}

    @classmethod
    def from_dict(cls, data: dict) -> "TaskNormaliser":
        return cls(np.asarray(data["centre"], dtype=float), np.asarray(data["scale"], dtype=float))


def as_parameter_matrix(parameters) -> np.ndarray:
    """Task parameters as a (K, p) float array: scalars and (K,) become (K, 1)."""
    lp = np.asarray(parameters, dtype=float)
    if lp.ndim == 0:
        lp = lp.reshape(1, 1)
    elif lp.ndim == 1:
        lp = lp[:, None]
    if lp.ndim != 2 or not np.all(np.isfinite(lp)):
        raise LearningError(f"task parameters must be finite scalars or (K, p), got shape {lp.shape}")
    return lp


def monomial_exponents(n_components: int, order: int) -> list[tuple[int, ...]]:
    """Exponent tuples of the monomials of total degree < order, lowest degree first."""
    if order < 1:
        raise LearningError(f"polynomial order J must be >= 1, got {order}")
    exponents = []
    for degree in range(order):
        for combo in combinations_with_replacement(range(n_components), degree):
            exponents.append(tuple(combo.count(i) for i in range(n_components)))
    return exponents


@lru_cache(maxsize=256)
def _exponent_array(n_components: int, order: int) -> np.ndarray:
    exponents = np.array(monomial_exponents(n_components, order), dtype=float)
    exponents.setflags(write=False)
    return exponents


def polynomial_features(normalised: np.ndarray, order: int) -> np.ndarray:
    """Design matrix Phi (K, n_terms) from normalised parameters (K, p)."""
    exponents = _exponent_array(int(normalised.shape[1]), int(order))
    return np.prod(normalised[:, None, :] ** exponents[None, :, :], axis=2)


@dataclass
class GPDMP:
    """Fitted parametric skill model. coefficients[b]: (n_terms(J_b), block size) for weight
    block b; blocks: sizes of the blocks in the stacked weight vector."""
    normaliser: TaskNormaliser
    orders: tuple[int, ...]
    blocks: tuple[int, ...]
    coefficients: list[np.ndarray]

    @property
    def n_weights(self) -> int:
        return int(sum(self.blocks))

    def design(self, parameters, block: int) -> np.ndarray:
        """Phi (K, n_terms) of block `block` at raw task parameters."""
        return polynomial_features(self.normaliser(parameters), self.orders[block])

    def predict(self, parameters) -> np.ndarray:
        """w(l): (N_w,) for one task parameter, (M, N_w) for M of them."""
        lp = as_parameter_matrix(parameters)
        single = np.ndim(parameters) == 0 or (np.ndim(parameters) == 1 and
                                              self.normaliser.centre.shape[0] > 1)
        if single:
            lp = lp.reshape(1, -1)
        out = np.concatenate([self.design(lp, b) @ self.coefficients[b]
                              for b in range(len(self.blocks))], axis=1)
        return out[0] if single else out

    def to_dict(self) -> dict:
        return {"normaliser": self.normaliser.to_dict(), "orders": list(self.orders),
                "blocks": list(self.blocks), "coefficients": [c.tolist() for c in self.coefficients]}

    @classmethod
    def from_dict(cls, data: dict) -> "GPDMP":
        return cls(TaskNormaliser.from_dict(data["normaliser"]), tuple(data["orders"]),
                   tuple(data["blocks"]), [np.asarray(c, dtype=float) for c in data["coefficients"]])


def split_blocks(n_weights: int, blocks: Sequence[int] | None) -> tuple[int, ...]:
    if blocks is None:
        return (n_weights,)
    sizes = tuple(int(b) for b in blocks)
    if sum(sizes) != n_weights or min(sizes) < 1:
        raise LearningError(f"weight blocks {sizes} do not add up to {n_weights} weights")
    return sizes


def block_slices(blocks: Sequence[int]) -> list[slice]:
    edges = np.concatenate([[0], np.cumsum(blocks)])
    return [slice(int(a), int(b)) for a, b in zip(edges[:-1], edges[1:])]


def fit_gpdmp(parameters, weights, orders: int | Sequence[int],
              blocks: Sequence[int] | None = None,
              normaliser: TaskNormaliser | None = None) -> GPDMP:
    """Least-squares fit of w(l) = V^T phi(l) per weight block.

    parameters: K task parameters (raw units). weights: (K, N_w). orders: one J for all blocks
    or one per block; needs K >= number of polynomial terms. blocks: block sizes (default one
    block; for a DMP, [n_kernels] * n_dims). normaliser: fixed normalisation (default: fitted
    to these parameters).
    """
    lp = as_parameter_matrix(parameters)
    w = np.asarray(weights, dtype=float)
    if w.ndim != 2 or w.shape[0] != lp.shape[0]:
        raise LearningError(f"weights must be (K, N_w) with K = {lp.shape[0]}, got {w.shape}")
    sizes = split_blocks(w.shape[1], blocks)
    order_list = (orders,) * len(sizes) if np.ndim(orders) == 0 else tuple(int(j) for j in orders)
    if len(order_list) != len(sizes):
        raise LearningError(f"need one order per block ({len(sizes)}), got {len(order_list)}")
    norm = normaliser or TaskNormaliser.fit(lp)
    x = norm(lp)
    coefficients = []
    for order, part in zip(order_list, block_slices(sizes)):
        phi = polynomial_features(x, order)
        if phi.shape[1] > lp.shape[0]:
            raise LearningError(f"order {order} needs at least {phi.shape[1]} samples, "
                                f"the database has {lp.shape[0]}")
        coefficients.append(np.linalg.lstsq(phi, w[:, part], rcond=None)[0])
    return GPDMP(norm, tuple(int(j) for j in order_list), sizes, coefficients)
