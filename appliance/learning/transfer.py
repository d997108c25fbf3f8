"""Incremental sim-to-real transfer of a GPDMP (thesis Algorithm 5, LEARNING.md 10).

With the source model V_s (order J_s, from simulation) and K_t target samples:

    V_t = V_0 + V_N Lambda_N,
    V_0 = pinv(Phi_t) W_t                       (minimum-norm solution of Phi_t V = W_t; the
                                                 printed (Phi^T Phi)^-1 is singular while K_t < J_s)
    V_N = null(Phi_t)                           (J_s x (J_s - rank))
    Lambda_N = (V_N^T Y V_N)^-1 V_N^T Y (V_s - V_0),  Y = diag(c_Y^0 ... c_Y^(J_s - 1)).

V_t reproduces every target sample exactly and, among those solutions, is closest to the
source in the Y-weighted norm: with c_Y > 1 (not given in the thesis: a parameter here)
higher-order coefficients are held closer to the source, so the few target samples mostly
move the low-order ones. With K_t >= J_s samples the null space is empty and V_t is the
target-only least-squares model.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg

from .errors import LearningError
from .gpdmp import GPDMP, as_parameter_matrix, block_slices, monomial_exponents
from .incremental import PolicySearch, SkillDatabase, generalisation_capability, power_search
from .tasks import Task


def transfer_coefficients(source: np.ndarray, phi_target: np.ndarray, weights_target: np.ndarray,
                          c_y: float = 10.0, degrees: np.ndarray | None = None) -> np.ndarray:
    """V_t (J_s, N_w) from the source V_s (J_s, N_w), target design Phi_t (K_t, J_s) and
    target weights W_t (K_t, N_w). degrees: polynomial degree of each term (default 0..J_s-1),
    used for the weights c_Y^degree."""
    v_s = np.asarray(source, dtype=float)
    phi = np.asarray(phi_target, dtype=float)
    w_t = np.asarray(weights_target, dtype=float)
    if phi.ndim != 2 or phi.shape[1] != v_s.shape[0] or w_t.shape != (phi.shape[0], v_s.shape[1]):
        raise LearningError(f"shapes do not fit: source {v_s.shape}, target design {phi.shape}, "
                            f"target weights {w_t.shape}")
    if c_y <= 0:
        raise LearningError(f"c_Y must be positive, got {c_y}")
    v_0 = np.linalg.pinv(phi) @ w_t  # least squares where K_t >= J_s, minimum norm otherwise
    v_n = scipy.linalg.null_space(phi)
    if v_n.shape[1] == 0:
        return v_0
    exponents = np.arange(v_s.shape[0]) if degrees is None else np.asarray(degrees, dtype=float)
    y = np.diag(float(c_y) ** exponents)
    lam = np.linalg.solve(v_n.T @ y @ v_n, v_n.T @ y @ (v_s - v_0))
    return v_0 + v_n @ lam


def transfer_gpdmp(source: GPDMP, target_parameters, target_weights, c_y: float = 10.0) -> GPDMP:
    """A target GPDMP with the source's normalisation and orders, fitted per weight block
    with `transfer_coefficients` (target_weights (K_t, N_w), raw task parameters)."""
    lp = as_parameter_matrix(target_parameters)
    w_t = np.asarray(target_weights, dtype=float)
    if w_t.ndim != 2 or w_t.shape != (lp.shape[0], source.n_weights):
        raise LearningError(f"target weights must be ({lp.shape[0]}, {source.n_weights}), got {w_t.shape}")
    coefficients = []
    for b, part in enumerate(block_slices(source.blocks)):
        degrees = np.array([sum(e) for e in monomial_exponents(lp.shape[1], source.orders[b])], dtype=float)
        coefficients.append(transfer_coefficients(source.coefficients[b], source.design(lp, b),
                                                  w_t[:, part], c_y, degrees))
    return GPDMP(source.normaliser, source.orders, source.blocks, coefficients)


@dataclass(frozen=True)
class TransferStep:
    """One target sample added: task parameter, rollouts spent there, target samples so far,
    and the generalisation capability afterwards (None without an evaluation grid)."""
    parameter: float
    rollouts: int
    n_target_samples: int
    capability: float | None


@dataclass
class TransferResult:
    model: GPDMP
    database: SkillDatabase
    steps: list[TransferStep]
    total_rollouts: int


def incremental_transfer(source: GPDMP, task: Task, walk, covariance, c_y: float = 10.0,
                         max_rollouts: int = 100, weights_shape: tuple[int, ...] | None = None,
                         grid=None, target_capability: float | None = None,
                         n_replications: int = 1, seed: int = 0,
                         policy_search: PolicySearch | None = None) -> TransferResult:
    """Algorithm 5: walk the task parameters in order (e.g. outward from a start value);
    wherever the current target model fails, optimise with policy search from its
    prediction, add the result to DB_t and re-solve V_t with the source orders. Stops when the
    generalisation capability on `grid` reaches target_capability, or when DB_t has as many
    samples as the largest source order (then the target model no longer uses the source).

    covariance: exploration covariance (N_w, N_w), or a callable l -> covariance.
    policy_search(task, l, w_init, covariance, max_rollouts, initial_return=...) defaults to
    `power_search`.
    """
    database = SkillDatabase()
    model = source
    steps: list[TransferStep] = []
    total = 0
    searches = 0
    search = policy_search or (lambda task_, l, w, cov, budget, initial_return=None: power_search(
        task_, l, w, cov, budget, weights_shape, initial_return=initial_return, seed=seed * 100003 + searches))
    full_order = max(len(monomial_exponents(source.normaliser.centre.shape[0], j)) for j in source.orders)
    shape = (source.n_weights,) if weights_shape is None else tuple(weights_shape)
    for parameter in np.asarray(walk, dtype=float).reshape(-1):
        predicted = model.predict(parameter)
        outcome = task.rollout(predicted.reshape(shape), parameter)
        total += 1
        if outcome.success:
            continue
        cov = covariance(parameter) if callable(covariance) else np.asarray(covariance, dtype=float)
        result = search(task, parameter, predicted, cov, max_rollouts, initial_return=outcome.reward)
        searches += 1
        total += result.rollouts
        database.add(parameter, result.weights)
        params, weights = database.arrays()
        model = transfer_gpdmp(source, params, weights, c_y)
        capability = None
        if grid is not None:
            capability = generalisation_capability(model.predict, task, grid, weights_shape,
                                                   n_replications).capability
        steps.append(TransferStep(float(parameter), 1 + result.rollouts, len(database), capability))
        if target_capability is not None and capability is not None and capability >= target_capability:
            break
        if len(database) >= full_order:
            break
    return TransferResult(model, database, steps, total)
