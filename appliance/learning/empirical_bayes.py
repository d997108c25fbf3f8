"""Empirical-Bayes exploration covariance (LEARNING.md 7, thesis 5.4.2).

Model: rows of W (K, N_w) are w_k = V^T phi(l_k) + e_k, e_k ~ N(0, Sigma); prior
vec(V) ~ N(0, alpha^-1 I). vec() stacks COLUMNS (V is (J, N_w), so vec(V) is N_w blocks of J
coefficients, one block per weight), which makes

    Cov(vec W) = Sigma (x) I_K + I_Nw (x) (Phi Phi^T / alpha),
    S^-1 = Sigma^-1 (x) Phi^T Phi,   M_N = (alpha I + S^-1)^-1,   u_N = M_N vec(Phi^T W Sigma^-1),
    predictive  w_n ~ N(A_c u_N, Sigma + A_c M_N A_c^T),  A_c = I_Nw (x) phi(l_n)^T.

(u_N uses Phi^T W instead of Phi^T Phi vec(V_hat), equal where V_hat exists and also valid
while K < J.) Both Kronecker terms share eigenvectors (eigenvectors of Sigma (x) those of
Phi Phi^T), so the evidence costs one (N_w, N_w) and one (K, K) eigendecomposition.

Hyper-parameters maximise (eq. 5.46)
    log N(vec W; 0, Cov) + (a - 1) log alpha - b alpha + log p(Sigma).
The printed log p(Sigma) = (nu - N_w - 1)/2 log|Sigma| - 1/2 tr(Lambda^-1 Sigma) (a Wishart
density in Sigma, prior="wishart") has its supremum on SINGULAR Sigma as soon as K > J: each
of the K - J rows of F^T W outside the range of Phi contributes -1/2 log sigma_i in every
direction sigma_i that the residuals do not span; against the prior's +1/2 log sigma_i
(nu = N_w + 2) that cancels for K = J + 1 (and the other rows then still favour
sigma_i -> 0) and wins for K > J + 1 (unbounded above). The optimiser drifts toward a
degenerate covariance (see the tests). The
default prior="inverse_wishart" uses the conjugate
    log p(Sigma) = -(nu + N_w + 1)/2 log|Sigma| - 1/2 tr(Lambda Sigma^-1),
whose mean for nu = N_w + 2 is Lambda itself (the "pre-structured noise" baseline) and whose
tr(Lambda Sigma^-1) term keeps the maximum inside the positive-definite cone.
a = b = 0.001, nu = N_w + 2, Lambda = s_p (H2^T H2)^-1 per DMP dimension (block diagonal; the
thesis writes one H2 over all weights, which would couple the last kernel of one dimension
with the first of the next), s_p = 0.2 % of the imitated weights' variance. The optimiser is
L-BFGS on theta = (log alpha, Cholesky factor of Sigma with log diagonal), with the analytic
gradient.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
import scipy.linalg
import scipy.optimize

from ._blas import single_blas_thread
from .errors import LearningError
from .exploration import structured_precision

SigmaPrior = Literal["inverse_wishart", "wishart"]
DEFAULT_A = 1e-3
DEFAULT_B = 1e-3


def structured_prior_scale(n_kernels: int, n_dims: int, s_p: float) -> np.ndarray:
    """Lambda = s_p (H2^T H2)^-1 for each DMP dimension, block diagonal (N_w, N_w)."""
    if s_p <= 0:
        raise LearningError(f"s_p must be positive, got {s_p}")
    block = s_p * np.linalg.inv(structured_precision(n_kernels))
    return scipy.linalg.block_diag(*([block] * n_dims))


def prior_variance_fraction(imitated_weights, fraction: float = 0.002) -> float:
    """s_p: `fraction` (thesis 0.2 %) of the variance of the imitated weights."""
    return fraction * float(np.var(np.asarray(imitated_weights, dtype=float)))


class EvidenceTerms:
    """The problem data: design Phi (K, J), weights W (K, N_w), prior scale Lambda, a, b, nu,
    with the pieces that do not depend on the hyper-parameters computed once."""

    def __init__(self, phi: np.ndarray, weights: np.ndarray, prior_scale: np.ndarray,
                 a: float = DEFAULT_A, b: float = DEFAULT_B, nu: float | None = None,
                 prior: SigmaPrior = "inverse_wishart"):
        if prior not in ("inverse_wishart", "wishart"):
            raise LearningError(f"prior must be 'inverse_wishart' or 'wishart', got {prior!r}")
        self.phi, self.weights, self.prior_scale, self.prior = phi, weights, prior_scale, prior
        self.a, self.b = float(a), float(b)
        self.n_weights = weights.shape[1]
        self.degrees_of_freedom = self.n_weights + 2.0 if nu is None else float(nu)
        self.prior_inverse = np.linalg.inv(prior_scale)
        gram_values, self.gram_vectors = np.linalg.eigh(phi @ phi.T)
        self.gram_values = np.clip(gram_values, 0.0, None)
        self.rotated_weights = self.gram_vectors.T @ weights     # F^T W
        self.lower_indices = np.tril_indices(self.n_weights)
        self.diagonal_mask = self.lower_indices[0] == self.lower_indices[1]
        # theta parametrises Sigma relative to the prior scale, Sigma = C L L^T C^T with
        # C = chol(Lambda): this whitens the prior term (Lambda's condition number is ~1e4
        # for 20 kernels) and cuts the L-BFGS iterations by two orders of magnitude.
        try:
            self.prior_factor = np.linalg.cholesky(prior_scale)
        except np.linalg.LinAlgError:
            raise LearningError("prior_scale (Lambda) must be symmetric positive definite") from None

    def pack(self, alpha: float, sigma: np.ndarray) -> np.ndarray:
        """theta = (log alpha, lower triangle of chol(C^-1 Sigma C^-T) row by row, diagonal as logs)."""
        whitened = scipy.linalg.solve_triangular(self.prior_factor, sigma, lower=True)
        whitened = scipy.linalg.solve_triangular(self.prior_factor, whitened.T, lower=True)
        lower = np.linalg.cholesky(0.5 * (whitened + whitened.T))
        rows, cols = self.lower_indices
        entries = lower[rows, cols].copy()
        entries[self.diagonal_mask] = np.log(entries[self.diagonal_mask])
        return np.concatenate([[np.log(alpha)], entries])

    def unpack(self, theta: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
        """(alpha, Sigma, B) from theta, with Sigma = B B^T and B = C L."""
        rows, cols = self.lower_indices
        entries = np.array(theta[1:], dtype=float)
        entries[self.diagonal_mask] = np.exp(entries[self.diagonal_mask])
        lower = np.zeros((self.n_weights, self.n_weights))
        lower[rows, cols] = entries
        factor = self.prior_factor @ lower
        return float(np.exp(theta[0])), factor @ factor.T, lower


def log_evidence(terms: EvidenceTerms, alpha: float, sigma: np.ndarray) -> float:
    """Objective of eq. 5.46 (the Gaussian's normalising constant included, the priors'
    normalising constants left out)."""
    return _objective(terms, alpha, sigma, with_gradient=False)[0]


def log_evidence_and_gradient(theta: np.ndarray, terms: EvidenceTerms) -> tuple[float, np.ndarray]:
    """Objective and its analytic gradient with respect to theta (see `EvidenceTerms.pack`)."""
    alpha, sigma, lower = terms.unpack(theta)
    value, d_alpha, d_sigma = _objective(terms, alpha, sigma, with_gradient=True)
    # Sigma = C L L^T C^T: d tr(G dSigma) = tr(2 C^T G C L dL^T) for symmetric G
    c = terms.prior_factor
    d_lower = 2.0 * c.T @ d_sigma @ c @ lower
    rows, cols = terms.lower_indices
    grad_entries = d_lower[rows, cols]
    diagonal = terms.diagonal_mask
    grad_entries[diagonal] *= lower[rows[diagonal], cols[diagonal]]
    return value, np.concatenate([[d_alpha * alpha], grad_entries])


def _objective(terms: EvidenceTerms, alpha: float, sigma: np.ndarray, with_gradient: bool):
    k, n_w = terms.weights.shape
    sigma = 0.5 * (sigma + sigma.T)
    sig_values, sig_vectors = np.linalg.eigh(sigma)
    if sig_values.min() <= 0:
        return -np.inf, 0.0, np.zeros_like(sigma)
    gram_values, gram_vectors = terms.gram_values, terms.gram_vectors
    rotated = terms.rotated_weights @ sig_vectors                  # F^T W Q, (K, N_w)
    variances = sig_values[None, :] + gram_values[:, None] / alpha  # eigenvalues of Cov(vec W)
    z = rotated / variances
    log_likelihood = -0.5 * (np.sum(np.log(variances)) + np.sum(rotated * z)
                             + k * n_w * np.log(2 * np.pi))
    log_det_sigma = np.sum(np.log(sig_values))
    sigma_inverse = (sig_vectors / sig_values) @ sig_vectors.T
    if terms.prior == "wishart":
        shape = 0.5 * (terms.degrees_of_freedom - n_w - 1.0)
        log_prior_sigma = shape * log_det_sigma - 0.5 * np.sum(terms.prior_inverse * sigma)
    else:
        shape = -0.5 * (terms.degrees_of_freedom + n_w + 1.0)
        log_prior_sigma = shape * log_det_sigma - 0.5 * np.sum(terms.prior_scale * sigma_inverse)
    value = (log_likelihood + (terms.a - 1.0) * np.log(alpha) - terms.b * alpha + log_prior_sigma)
    if not with_gradient:
        return float(value), 0.0, None
    # d loglik / d Sigma = 1/2 (Y^T Y - Q diag(sum_k 1/D_ki) Q^T), Y = F Z Q^T
    y = gram_vectors @ z @ sig_vectors.T
    d_sigma = 0.5 * (y.T @ y - (sig_vectors * np.sum(1.0 / variances, axis=0)) @ sig_vectors.T)
    if terms.prior == "wishart":
        d_sigma += shape * sigma_inverse - 0.5 * terms.prior_inverse
    else:
        d_sigma += shape * sigma_inverse + 0.5 * sigma_inverse @ terms.prior_scale @ sigma_inverse
    d_alpha = 0.5 * np.sum((z ** 2 - 1.0 / variances) * (-gram_values[:, None] / alpha ** 2))
    d_alpha += (terms.a - 1.0) / alpha - terms.b
    return float(value), float(d_alpha), 0.5 * (d_sigma + d_sigma.T)


@dataclass(frozen=True)
class EmpiricalBayesFit:
    """Fitted hyper-parameters and the posterior over vec(V)."""
    alpha: float
    sigma: np.ndarray
    log_evidence: float
    iterations: int
    phi: np.ndarray
    weights: np.ndarray

    def posterior(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(E, pi, Q, sigma_values): eigenvectors/values of Phi^T Phi and of Sigma."""
        gram_values, gram_vectors = np.linalg.eigh(self.phi.T @ self.phi)
        sig_values, sig_vectors = np.linalg.eigh(self.sigma)
        return gram_vectors, np.clip(gram_values, 0.0, None), sig_vectors, sig_values

    def posterior_mean_coefficients(self) -> np.ndarray:
        """u_N reshaped to V (J, N_w): M_N vec(Phi^T W Sigma^-1)."""
        e, pi, q, s = self.posterior()
        x = self.phi.T @ self.weights @ (q / s) @ q.T                # Phi^T W Sigma^-1
        denominators = self.alpha + pi[:, None] / s[None, :]        # eigenvalues of M_N^-1
        return e @ ((e.T @ x @ q) / denominators) @ q.T

    def predict(self, phi_new: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Predictive mean (N_w,) and covariance (N_w, N_w) at features phi(l_n) (J,)."""
        phi_new = np.asarray(phi_new, dtype=float).reshape(-1)
        e, pi, q, s = self.posterior()
        mean = self.posterior_mean_coefficients().T @ phi_new
        projected = (e.T @ phi_new) ** 2                             # (J,)
        denominators = self.alpha + pi[:, None] / s[None, :]        # (J, N_w)
        epistemic = (q * (projected @ (1.0 / denominators))) @ q.T
        return mean, self.sigma + epistemic

    def epistemic_covariance(self, phi_new: np.ndarray) -> np.ndarray:
        """A_c M_N A_c^T alone (the part that shrinks as samples are added)."""
        return self.predict(phi_new)[1] - self.sigma


def fit_empirical_bayes(phi, weights, prior_scale, a: float = DEFAULT_A, b: float = DEFAULT_B,
                        nu: float | None = None, prior: SigmaPrior = "inverse_wishart",
                        max_iterations: int = 500) -> EmpiricalBayesFit:
    """Maximise the evidence over alpha and Sigma for design Phi (K, J) and weights (K, N_w)."""
    phi = np.asarray(phi, dtype=float)
    w = np.asarray(weights, dtype=float)
    lam = np.asarray(prior_scale, dtype=float)
    if phi.ndim != 2 or w.ndim != 2 or phi.shape[0] != w.shape[0]:
        raise LearningError(f"phi (K, J) and weights (K, N_w) must share K, got {phi.shape} "
                            f"and {w.shape}")
    if lam.shape != (w.shape[1], w.shape[1]):
        raise LearningError(f"prior_scale must be ({w.shape[1]}, {w.shape[1]}), got {lam.shape}")
    with single_blas_thread():
        return _fit(EvidenceTerms(phi, w, lam, a, b, nu, prior), max_iterations)


def _fit(terms: EvidenceTerms, max_iterations: int) -> EmpiricalBayesFit:
    w, lam, prior = terms.weights, terms.prior_scale, terms.prior
    if terms.degrees_of_freedom <= w.shape[1] - 1:
        raise LearningError(f"nu must exceed N_w - 1 = {w.shape[1] - 1}")
    alpha0 = 1.0 / max(float(np.mean(w ** 2)), 1e-12)
    n_w = w.shape[1]
    mode_fraction = (1.0 / (terms.degrees_of_freedom + n_w + 1.0) if prior == "inverse_wishart"
                     else max(terms.degrees_of_freedom - n_w - 1.0, 1e-3))
    theta0 = terms.pack(alpha0, mode_fraction * lam)  # start at the prior's mode

    def negative(theta):
        value, gradient = log_evidence_and_gradient(theta, terms)
        if not np.isfinite(value):
            return 1e300, np.zeros_like(theta)
        return -value, -gradient

    result = scipy.optimize.minimize(negative, theta0, jac=True, method="L-BFGS-B",
                                     options={"maxiter": max_iterations})
    alpha, sigma, _ = terms.unpack(result.x)
    return EmpiricalBayesFit(alpha=alpha, sigma=sigma, log_evidence=float(-result.fun),
                             iterations=int(result.nit), phi=terms.phi, weights=w)


def unstructured_covariance(predictive_covariance: np.ndarray, fraction: float = 0.2) -> np.ndarray:
    """Baseline of LEARNING.md 7: s I with s = fraction * tr(Sigma_N) of the EB predictive
    covariance Sigma_N (the thesis' "unstructured" exploration)."""
    cov = np.asarray(predictive_covariance, dtype=float)
    return fraction * float(np.trace(cov)) * np.eye(cov.shape[0])
