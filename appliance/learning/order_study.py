"""Model-selection study on synthetic skill databases with known per-block orders.

A database has K samples of a task parameter in [29, 43] (cm of string, as ball-in-a-cup),
one per equal stratum of the range at a uniformly random place in it, and one weight block
of `n_kernels` weights per true order (default orders 1, 2, 3, 4: constant, linear,
quadratic, cubic). A block of order J is sum_{d < J} p_d(x) c_d with x the parameter mapped to
[-1, 1] over the range, p_d the Legendre polynomial of degree d scaled to unit RMS over
[-1, 1] and c_d a random vector of unit RMS, so every term carries the same share of the
signal and the top term is as visible as the others. Noise: independent Gaussian per
weight, standard deviation `noise` times the block's signal RMS over the range.

Per criterion ("default": select_orders called without one, whatever the default is) the
study reports the recovery rate (blocks whose selected order equals the
true one) and the held-out prediction error: RMS over 50 task parameters spanning the
samples' range of the selected model's prediction minus the noiseless truth, relative to
the block's signal RMS.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np
from numpy.polynomial import legendre

from .errors import LearningError
from .gpdmp import TaskNormaliser, fit_gpdmp
from .model_selection import CRITERIA, select_orders

RANGE_CM = (29.0, 43.0)


@dataclass(frozen=True)
class SyntheticDatabase:
    """parameters (K,) in cm, weights (K, N_w), true orders per block, block sizes, and the
    noiseless truth as a function of task parameters."""
    parameters: np.ndarray
    weights: np.ndarray
    orders: tuple[int, ...]
    blocks: tuple[int, ...]
    coefficients: tuple[np.ndarray, ...]     # per block, (order, n_kernels) Legendre weights
    signal_rms: np.ndarray                   # per block

    def truth(self, parameters) -> np.ndarray:
        """Noiseless weights (M, N_w) at task parameters (M,) in cm."""
        x = _unit_interval(np.asarray(parameters, dtype=float).reshape(-1))
        return np.hstack([_legendre_design(x, c.shape[0]) @ c for c in self.coefficients])


def _unit_interval(parameters: np.ndarray) -> np.ndarray:
    low, high = RANGE_CM
    return (parameters - low) / (high - low) * 2.0 - 1.0


def _legendre_design(x: np.ndarray, order: int) -> np.ndarray:
    """(M, order): sqrt(2 d + 1) P_d(x), unit RMS over [-1, 1]."""
    return legendre.legvander(x, order - 1) * np.sqrt(2.0 * np.arange(order) + 1.0)[None, :]


def synthetic_database(n_samples: int, noise: float, rng: np.random.Generator,
                       orders: Sequence[int] = (1, 2, 3, 4), n_kernels: int = 20) -> SyntheticDatabase:
    """One random database (see the module docstring)."""
    if n_samples < 1 or noise < 0 or n_kernels < 1 or min(orders) < 1:
        raise LearningError("need n_samples >= 1, noise >= 0, n_kernels >= 1 and orders >= 1")
    low, high = RANGE_CM
    edges = np.linspace(low, high, n_samples + 1)
    parameters = edges[:-1] + rng.uniform(0.0, 1.0, n_samples) * np.diff(edges)
    coefficients, rms = [], []
    for order in orders:
        c = rng.normal(size=(order, n_kernels))
        c /= np.sqrt(np.mean(c * c, axis=1, keepdims=True))
        coefficients.append(c)
        rms.append(np.sqrt(order))               # orthonormal unit-RMS terms: RMS sqrt(J)
    db = SyntheticDatabase(parameters, np.empty(0), tuple(int(j) for j in orders),
                           (n_kernels,) * len(orders), tuple(coefficients), np.array(rms))
    clean = db.truth(parameters)
    scale = np.repeat(db.signal_rms, n_kernels)[None, :]
    weights = clean + noise * scale * rng.normal(size=clean.shape)
    return SyntheticDatabase(parameters, weights, db.orders, db.blocks, db.coefficients, db.signal_rms)


@dataclass(frozen=True)
class CellResult:
    """One (K, noise) cell: per criterion the selected orders (draws, blocks) and the
    held-out relative RMS errors (draws, blocks)."""
    n_samples: int
    noise: float
    true_orders: tuple[int, ...]
    selected: dict[str, np.ndarray]
    errors: dict[str, np.ndarray]

    def recovery(self, criterion: str) -> float:
        return float(np.mean(self.selected[criterion] == np.array(self.true_orders)[None, :]))


def run_cell(n_samples: int, noise: float, n_draws: int = 100, seed: int = 0,
             criteria: Sequence[str] = CRITERIA + ("default",), orders: Sequence[int] = (1, 2, 3, 4),
             n_kernels: int = 20) -> CellResult:
    """Draw n_draws databases and apply every criterion to each."""
    rng = np.random.default_rng([seed, n_samples, int(round(noise * 1e6))])
    selected = {c: np.zeros((n_draws, len(orders)), dtype=int) for c in criteria}
    errors = {c: np.zeros((n_draws, len(orders))) for c in criteria}
    for draw in range(n_draws):
        db = synthetic_database(n_samples, noise, rng, orders, n_kernels)
        grid = np.linspace(db.parameters.min(), db.parameters.max(), 50)
        truth = db.truth(grid)
        normaliser = TaskNormaliser.fit(db.parameters)
        for criterion in criteria:
            if criterion == "default":
                chosen = select_orders(db.parameters, db.weights, db.blocks, normaliser=normaliser)
            else:
                chosen = select_orders(db.parameters, db.weights, db.blocks, criterion,
                                       normaliser=normaliser)
            model = fit_gpdmp(db.parameters, db.weights, chosen, db.blocks, normaliser)
            miss = model.predict(grid) - truth
            per_block = np.sqrt(np.mean(miss.reshape(grid.size, len(orders), n_kernels) ** 2, axis=(0, 2)))
            selected[criterion][draw] = chosen
            errors[criterion][draw] = per_block / db.signal_rms
    return CellResult(n_samples, float(noise), tuple(int(j) for j in orders), selected, errors)

