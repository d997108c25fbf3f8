"""Choosing the polynomial order J of a GPDMP (LEARNING.md 6), one order per weight block.

Criteria (lower score is better; J runs over 1..K, or up to max_order):
- "loo" (DEFAULT_CRITERION): leave-one-out prediction error, the mean over samples of the
  squared error of each sample predicted by the fit on the others (closed form e_i / (1 - h_ii)
  with the hat matrix of the full fit; infinite where a left-out fit would not determine J
  terms). It recovers the true order in >= 95 % of draws wherever the noise is below 10 % of
  the signal and K >= 5 (bench/bench_model_selection.py prints the study).
- "bm": the thesis' penalised likelihood, eq. 5.16, exactly as printed, for reproducing its
  numbers:  B_M(J) = tr((W - Phi V)^T (W - Phi V) Sigma^-1) + J log K,  Sigma = s I, s the
  largest eigenvalue of the ML residual covariance R^T R / K of a linear fit (J = 2; a
  constant fit when K <= 2, where the linear fit is exact). Its trap: a block whose weights
  are a low order plus noise loses more residual per extra order than J log K adds, because s
  is the LARGEST residual eigenvalue while tr(R^T R) sums over all N_w of them, so B_M climbs
  to J = K, the interpolating polynomial: in the study it recovers none of the constant and
  linear blocks for K >= 5 (the quadratic and cubic ones it gets right, because there the
  linear fit's residual, and so s, holds the missing signal).
- "bic", "aic": K log det(Sigma_ML) + penalty * J N_w, with Sigma_ML = R^T R / K, singular
  (log det -> -inf) whenever K - J < N_w, i.e. almost always with few samples; kept for
  comparison, as the thesis does.

"J" counts polynomial terms for scalar task parameters; for vector parameters the orders
are total-degree orders and the penalties use the term count.
"""
from __future__ import annotations

from typing import Literal, Sequence

import numpy as np

from .errors import LearningError
from .gpdmp import (TaskNormaliser, as_parameter_matrix, block_slices, fit_gpdmp,
                    polynomial_features, split_blocks)

Criterion = Literal["bm", "bic", "aic", "loo"]
CRITERIA: tuple[str, ...] = ("bm", "bic", "aic", "loo")
DEFAULT_CRITERION: Criterion = "loo"
LEVERAGE_LIMIT = 1.0 - 1e-9   # h_ii above this: the left-out fit cannot determine the terms


def residuals(phi: np.ndarray, w: np.ndarray) -> np.ndarray:
    """W - Phi V with V the least-squares solution."""
    return w - phi @ np.linalg.lstsq(phi, w, rcond=None)[0]


def residual_scale(x: np.ndarray, w: np.ndarray) -> float:
    """The thesis' s: largest eigenvalue of the ML residual covariance R^T R / K of a linear
    fit (a constant fit for K <= 2), floored at 1e-12 times the weights' variance."""
    k = w.shape[0]
    order = 2 if k > 2 else 1
    r = residuals(polynomial_features(x, order), w)
    largest = np.linalg.svd(r, compute_uv=False)[0] ** 2 / k if r.size else 0.0
    return max(float(largest), 1e-12 * max(float(np.var(w)), 1e-300))


def penalised_likelihood(phi: np.ndarray, w: np.ndarray, s: float) -> float:
    """B_M = tr(R^T R) / s + J log K for design Phi (K, J) and weights W (K, N_w)."""
    r = residuals(phi, w)
    return float(np.sum(r * r) / s + phi.shape[1] * np.log(phi.shape[0]))


def information_criterion(phi: np.ndarray, w: np.ndarray, kind: Literal["bic", "aic"]) -> float:
    """K log det(Sigma_ML) + penalty * (J N_w) with Sigma_ML = R^T R / K; -inf when singular."""
    k = phi.shape[0]
    r = residuals(phi, w)
    sign, logdet = np.linalg.slogdet(r.T @ r / k)
    log_det = logdet if sign > 0 else -np.inf
    n_params = phi.shape[1] * w.shape[1]
    penalty = np.log(k) if kind == "bic" else 2.0
    return float(k * log_det + penalty * n_params)


def leave_one_out_error(x: np.ndarray, w: np.ndarray, order: int) -> float:
    """Mean over the K samples of the squared error (summed over the block's weights) of each
    sample predicted from a least-squares fit on the others; inf where some left-out fit does
    not determine the polynomial (fewer than J distinct samples remain)."""
    phi = polynomial_features(x, order)
    k, terms = phi.shape
    if terms > k - 1:
        return float("inf")
    u, singular, _ = np.linalg.svd(phi, full_matrices=False)
    if singular[-1] <= singular[0] * max(k, terms) * np.finfo(float).eps:
        return float("inf")                                   # Phi itself is rank deficient
    leverage = np.sum(u * u, axis=1)                          # h_ii
    if leverage.max() > LEVERAGE_LIMIT:
        return float("inf")
    r = w - u @ (u.T @ w)
    return float(np.mean(np.sum(r * r, axis=1) / (1.0 - leverage) ** 2))


def order_scores(parameters, weights, criterion: Criterion = DEFAULT_CRITERION,
                 max_order: int | None = None, s: float | None = None,
                 normaliser: TaskNormaliser | None = None) -> dict[int, float]:
    """Score (lower is better) of every order J = 1 .. min(K, max_order) for one weight block.
    s: the B_M scale (default: `residual_scale`, as the thesis)."""
    if criterion not in CRITERIA:
        raise LearningError(f"criterion must be one of {', '.join(map(repr, CRITERIA))}, got {criterion!r}")
    lp = as_parameter_matrix(parameters)
    w = np.asarray(weights, dtype=float)
    if w.ndim != 2 or w.shape[0] != lp.shape[0]:
        raise LearningError(f"weights must be (K, N_w) with K = {lp.shape[0]}, got {w.shape}")
    if not np.all(np.isfinite(w)):
        raise LearningError("weights contain NaN or infinite values")
    k = lp.shape[0]
    x = (normaliser or TaskNormaliser.fit(lp))(lp)
    top = k if max_order is None else min(k, int(max_order))
    if top < 1:
        raise LearningError(f"max_order must be at least 1, got {max_order}")
    scale = residual_scale(x, w) if criterion == "bm" and s is None else s
    scores = {}
    for order in range(1, top + 1):
        phi = polynomial_features(x, order)
        if phi.shape[1] > k:
            break
        if criterion == "bm":
            scores[order] = penalised_likelihood(phi, w, float(scale))
        elif criterion == "loo":
            scores[order] = leave_one_out_error(x, w, order)
        else:
            scores[order] = information_criterion(phi, w, criterion)
    return scores


def select_order(parameters, weights, criterion: Criterion = DEFAULT_CRITERION,
                 max_order: int | None = None, s: float | None = None,
                 normaliser: TaskNormaliser | None = None) -> int:
    """The order J with the lowest score (the lowest such J on ties, and J = 1 when no order
    can be scored, e.g. leave-one-out with a single sample)."""
    scores = order_scores(parameters, weights, criterion, max_order, s, normaliser)
    orders = sorted(scores)
    values = np.array([scores[j] for j in orders])
    if not np.any(values < np.inf):
        return 1
    return orders[int(np.argmin(values))]


def select_orders(parameters, weights, blocks: Sequence[int] | None = None,
                  criterion: Criterion = DEFAULT_CRITERION, max_order: int | None = None,
                  normaliser: TaskNormaliser | None = None) -> tuple[int, ...]:
    """One order per weight block (DMP dimension)."""
    w = np.asarray(weights, dtype=float)
    sizes = split_blocks(w.shape[1], blocks)
    return tuple(select_order(parameters, w[:, part], criterion, max_order, None, normaliser)
                 for part in block_slices(sizes))


def fit_selected_gpdmp(parameters, weights, blocks: Sequence[int] | None = None,
                       criterion: Criterion = DEFAULT_CRITERION, max_order: int | None = None,
                       normaliser: TaskNormaliser | None = None):
    """Select an order per block, then fit the GPDMP with those orders."""
    orders = select_orders(parameters, weights, blocks, criterion, max_order, normaliser)
    return fit_gpdmp(parameters, weights, orders, blocks, normaliser)
