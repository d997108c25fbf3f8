"""Choosing the polynomial order J of a GPDMP (LEARNING.md 6).

Penalised likelihood (thesis eq. 5.16):
    B_M(J) = tr((W - Phi V)^T (W - Phi V) Sigma^-1) + J log K,  Sigma = s I,
s fixed beforehand as the largest eigenvalue of the residual covariance of a linear fit
(J = 2; a constant fit when K <= 2 makes the linear fit exact), normalised by the residual
degrees of freedom instead of K (see `residual_scale` for why). J runs over 1..K, one order
per weight block (DMP dimension). "J" counts polynomial terms for scalar task parameters; for
vector parameters the orders are total-degree orders and the penalty uses the term count.

BIC, AIC (with the ML covariance of the residuals, which becomes singular with few samples:
log det -> -inf, so they degenerate - kept for comparison, as the thesis does) and
leave-one-out cross-validation are available through the same interface.
"""
from __future__ import annotations

from typing import Literal, Sequence

import numpy as np

from .errors import LearningError
from .gpdmp import (TaskNormaliser, as_parameter_matrix, block_slices, fit_gpdmp,
                    polynomial_features, split_blocks)

Criterion = Literal["bm", "bic", "aic", "loo"]


def residuals(phi: np.ndarray, w: np.ndarray) -> np.ndarray:
    """W - Phi V with V the least-squares solution."""
    return w - phi @ np.linalg.lstsq(phi, w, rcond=None)[0]


def residual_scale(x: np.ndarray, w: np.ndarray) -> float:
    """s: largest eigenvalue of the residual covariance of a linear fit (a constant fit for
    K <= 2), floored at 1e-12 times the weights' variance.

    The covariance divides by the residual degrees of freedom (K - J) rather than K (the ML
    estimate LEARNING.md 6 names): with 3-5 samples the ML estimate is smaller by (K - 2)/K,
    which makes every residual term tr(R^T R)/s about K (K - J)/(K - 2) and B_M then always
    picks the highest order (tests/learning/test_model_selection.py shows both).
    """
    k = w.shape[0]
    order = 2 if k > 2 else 1
    r = residuals(polynomial_features(x, order), w)
    dof = max(k - order, 1)
    largest = np.linalg.svd(r, compute_uv=False)[0] ** 2 / dof if r.size else 0.0
    floor = 1e-12 * max(float(np.var(w)), 1e-300)
    return max(float(largest), floor)


def ml_residual_scale(x: np.ndarray, w: np.ndarray) -> float:
    """The literal ML variant of `residual_scale` (divides by K), for comparison."""
    k = w.shape[0]
    order = 2 if k > 2 else 1
    r = residuals(polynomial_features(x, order), w)
    return max(float(np.linalg.svd(r, compute_uv=False)[0] ** 2 / k), 1e-12 * max(float(np.var(w)), 1e-300))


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
    """Mean squared prediction error of each sample from a fit on the others (inf if the
    remaining K - 1 samples cannot determine the order)."""
    k = w.shape[0]
    if polynomial_features(x[:1], order).shape[1] > k - 1:
        return float("inf")
    errors = []
    for held_out in range(k):
        keep = np.arange(k) != held_out
        phi = polynomial_features(x[keep], order)
        v = np.linalg.lstsq(phi, w[keep], rcond=None)[0]
        errors.append(np.sum((polynomial_features(x[[held_out]], order) @ v - w[held_out]) ** 2))
    return float(np.mean(errors))


def order_scores(parameters, weights, criterion: Criterion = "bm", max_order: int | None = None,
                 s: float | None = None, normaliser: TaskNormaliser | None = None) -> dict[int, float]:
    """Score (lower is better) of every order J = 1 .. min(K, max_order) for one weight block."""
    lp = as_parameter_matrix(parameters)
    w = np.asarray(weights, dtype=float)
    if w.ndim != 2 or w.shape[0] != lp.shape[0]:
        raise LearningError(f"weights must be (K, N_w) with K = {lp.shape[0]}, got {w.shape}")
    k = lp.shape[0]
    x = (normaliser or TaskNormaliser.fit(lp))(lp)
    top = k if max_order is None else min(k, int(max_order))
    scale = residual_scale(x, w) if s is None else float(s)
    scores = {}
    for order in range(1, top + 1):
        phi = polynomial_features(x, order)
        if phi.shape[1] > k:
            break
        if criterion == "bm":
            scores[order] = penalised_likelihood(phi, w, scale)
        elif criterion in ("bic", "aic"):
            scores[order] = information_criterion(phi, w, criterion)
        elif criterion == "loo":
            scores[order] = leave_one_out_error(x, w, order)
        else:
            raise LearningError(f"criterion must be 'bm', 'bic', 'aic' or 'loo', got {criterion!r}")
    return scores


def select_order(parameters, weights, criterion: Criterion = "bm", max_order: int | None = None,
                 s: float | None = None, normaliser: TaskNormaliser | None = None) -> int:
    """The order J with the lowest score (the lowest such J on ties)."""
    scores = order_scores(parameters, weights, criterion, max_order, s, normaliser)
    orders = sorted(scores)
    return orders[int(np.argmin([scores[j] for j in orders]))]


def select_orders(parameters, weights, blocks: Sequence[int] | None = None,
                  criterion: Criterion = "bm", max_order: int | None = None,
                  normaliser: TaskNormaliser | None = None) -> tuple[int, ...]:
    """One order per weight block (DMP dimension)."""
    w = np.asarray(weights, dtype=float)
    sizes = split_blocks(w.shape[1], blocks)
    return tuple(select_order(parameters, w[:, part], criterion, max_order, None, normaliser)
                 for part in block_slices(sizes))


def fit_selected_gpdmp(parameters, weights, blocks: Sequence[int] | None = None,
                       criterion: Criterion = "bm", max_order: int | None = None,
                       normaliser: TaskNormaliser | None = None):
    """Select an order per block, then fit the GPDMP with those orders."""
    orders = select_orders(parameters, weights, blocks, criterion, max_order, normaliser)
    return fit_gpdmp(parameters, weights, orders, blocks, normaliser)
