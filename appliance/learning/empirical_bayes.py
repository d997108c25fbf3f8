"""Empirical-Bayes exploration covariance (LEARNING.md 7, thesis 5.4.2).

Model: rows of W (K, N_w) are w_k = V^T phi(l_k) + e_k, e_k ~ N(0, Sigma); prior
vec(V) ~ N(0, alpha^-1 I). vec() stacks COLUMNS (V is (J, N_w), so vec(V) is N_w blocks of J
coefficients, one block per weight), which makes

    Cov(vec W) = Sigma (x) I_K + I_Nw (x) (Phi Phi^T / alpha),
    S^-1 = Sigma^-1 (x) Phi^T Phi,   M_N = (alpha I + S^-1)^-1,   u_N = M_N vec(Phi^T W Sigma^-1),
    predictive  w_n ~ N(A_c u_N, Sigma + A_c M_N A_c^T),  A_c = I_Nw (x) phi(l_n)^T.

(u_N uses Phi^T W instead of Phi^T Phi vec(V_hat), equal where V_hat exists and also valid
while K < J.) With F the eigenvectors of Phi Phi^T (eigenvalues g_k), the rows y_k of F^T W
are independent, y_k ~ N(0, Sigma + (g_k / alpha) I), so the evidence costs one (N_w, N_w)
and one (K, K) eigendecomposition.

Hyper-parameters maximise (eq. 5.46)
    log N(vec W; 0, Cov) + (a - 1) log alpha - b alpha + log p(Sigma).
The printed log p(Sigma) = (nu - N_w - 1)/2 log|Sigma| - 1/2 tr(Lambda^-1 Sigma) (a Wishart
density in Sigma, prior="wishart") has its supremum on SINGULAR Sigma as soon as K > J: each
of the K - J rows of F^T W outside the range of Phi contributes -1/2 log sigma_i in every
direction sigma_i that the residuals do not span; against the prior's +1/2 log sigma_i
(nu = N_w + 2) that cancels for K = J + 1 (and the other rows then still favour
sigma_i -> 0) and wins for K > J + 1 (unbounded above). The fit then stops at the
eigenvalue floor below (see the tests). The default prior="inverse_wishart" uses the conjugate
    log p(Sigma) = -(nu + N_w + 1)/2 log|Sigma| - 1/2 tr(Lambda Sigma^-1),
whose mean for nu = N_w + 2 is Lambda itself (the "pre-structured noise" baseline) and whose
tr(Lambda Sigma^-1) term keeps the maximum inside the positive-definite cone.
a = b = 0.001, nu = N_w + 2, Lambda = s_p (H2^T H2)^-1 per DMP dimension (block diagonal; the
thesis writes one H2 over all weights, which would couple the last kernel of one dimension
with the first of the next), s_p = 0.2 % of the imitated weights' variance.

How the fit stays finite on every finite input:
- Normalised problem. Each weight is centred on its sample mean and each block (DMP
  dimension) divided by one power of two near its RMS; Phi is divided by one power of two
  near its largest entry (one scalar, so the isotropic prior on V keeps its form and alpha
  absorbs it). Powers of two make the transform and its inverse in `predict` exact. Lambda
  is transformed with the weights. The centring makes the prior on V centred on the sample
  mean instead of on zero weights; `alpha` (and a, b) refer to the normalised coefficients.
- Optimiser. Expectation-maximisation over the latent signal rows (g_k / alpha) I of y_k,
  alternated with an exact one-dimensional maximisation over log alpha (a conditional
  maximisation, ECM): every step raises the objective, every Sigma it produces is
  (Lambda + a sum of positive semi-definite matrices) / count, so positive definite, and
  nothing is exponentiated except log alpha, which stays within +-12 decades of the signal
  the design can carry. The inverse-Wishart prior is worth nu + N_w + 1 = 2 N_w + 3 pseudo
  rows against at most J rows with missing information, so the Sigma step contracts by
  about J / (2 N_w + 3 + J) per iteration (~10 iterations for 1e-9). Each iteration is one
  (N_w, N_w) eigendecomposition: the Kronecker structure above.
- Bounds. Sigma's eigenvalues are floored at SIGMA_FLOOR times the largest (condition
  number <= 1e10 in normalised units); the predictive covariance shares Sigma's eigenvectors,
  so it is symmetric positive definite by construction.
- Fallback. If max_iterations pass without convergence, the last iterate (which has at
  least the evidence of the start, the prior's mode) is returned with converged=False and
  the reason in `warning`.
Truly unusable inputs (NaN or inf, K = 0, mismatched shapes, a prior scale that is not
symmetric positive definite, weights whose covariance does not fit in floating point) raise
LearningError.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from typing import Literal, Sequence

import numpy as np
import scipy.linalg
import scipy.optimize

from ._blas import single_blas_thread
from .errors import LearningError
from .exploration import structured_precision

SigmaPrior = Literal["inverse_wishart", "wishart"]
DEFAULT_A = 1e-3
DEFAULT_B = 1e-3
SIGMA_FLOOR = 1e-10          # smallest eigenvalue of Sigma relative to its largest
SIGNAL_DECADES = 12.0        # log10 range of g_max / alpha around the (unit) data variance
PRIOR_DECADES = 30.0         # how far the prior's scale may sit from the weights' (else LearningError)
REPRESENTABLE_SCALE = 1e100  # weights beyond 1e+-100 have covariances outside float64
TOLERANCE = 1e-9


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
    with the pieces that do not depend on the hyper-parameters computed once: the rotated
    weights F^T W split into the rows with g_k > 0 (`signal_rows`, with `signal_gram`) and the
    scatter of the others (`null_scatter`, `n_null` rows)."""

    def __init__(self, phi: np.ndarray, weights: np.ndarray, prior_scale: np.ndarray,
                 a: float = DEFAULT_A, b: float = DEFAULT_B, nu: float | None = None,
                 prior: SigmaPrior = "inverse_wishart"):
        if prior not in ("inverse_wishart", "wishart"):
            raise LearningError(f"prior must be 'inverse_wishart' or 'wishart', got {prior!r}")
        self.phi, self.weights, self.prior_scale, self.prior = phi, weights, prior_scale, prior
        self.a, self.b = float(a), float(b)
        self.n_samples, self.n_weights = weights.shape
        self.degrees_of_freedom = self.n_weights + 2.0 if nu is None else float(nu)
        gram_values, gram_vectors = np.linalg.eigh(phi @ phi.T)
        top = float(gram_values.max(initial=0.0))
        signal = gram_values > 1e-13 * top if top > 0 else np.zeros(gram_values.size, dtype=bool)
        rotated = gram_vectors.T @ weights                                   # F^T W
        self.signal_gram = gram_values[signal]
        self.signal_rows = rotated[signal]
        null_rows = rotated[~signal]
        self.n_null = int(null_rows.shape[0])
        self.null_scatter = null_rows.T @ null_rows
        self.largest_gram = top
        if prior == "wishart":
            self.prior_inverse = np.linalg.inv(prior_scale)

    def log_alpha_bounds(self) -> tuple[float, float]:
        """log alpha such that g_max / alpha stays within 1e+-SIGNAL_DECADES of the mean
        squared weight (1 in the normalised problem)."""
        data = float(np.mean(self.weights ** 2)) if self.weights.size else 0.0
        centre = np.log(self.largest_gram if self.largest_gram > 0 else 1.0) - np.log(data if data > 0 else 1.0)
        span = SIGNAL_DECADES * np.log(10.0)
        return centre - span, centre + span


def log_evidence(terms: EvidenceTerms, alpha: float, sigma: np.ndarray) -> float:
    """Objective of eq. 5.46 (the Gaussian's normalising constant included, the priors'
    normalising constants left out)."""
    return evidence_and_gradient(terms, alpha, sigma, with_gradient=False)[0]


def evidence_and_gradient(terms: EvidenceTerms, alpha: float, sigma: np.ndarray,
                          with_gradient: bool = True) -> tuple[float, float, np.ndarray | None]:
    """(objective, d objective / d log alpha, d objective / d Sigma) at (alpha, Sigma);
    -inf (and no gradient) where Sigma is not positive definite."""
    sigma = 0.5 * (sigma + sigma.T)
    values, vectors = np.linalg.eigh(sigma)
    if not values.min() > 0 or not alpha > 0:
        return -np.inf, 0.0, None
    return _evaluate(terms, np.log(alpha), values, vectors, with_gradient)


def _evaluate(terms: EvidenceTerms, log_alpha: float, values: np.ndarray, vectors: np.ndarray,
              with_gradient: bool):
    k, n_w = terms.n_samples, terms.n_weights
    alpha = np.exp(log_alpha)
    z = terms.signal_rows @ vectors                                   # (r, N_w), Q basis
    variances = values[None, :] + terms.signal_gram[:, None] / alpha   # eigenvalues of Cov rows
    null_q = vectors.T @ terms.null_scatter @ vectors
    log_det = float(np.sum(np.log(values)))
    value = -0.5 * (np.sum(np.log(variances)) + np.sum(z * z / variances)
                    + terms.n_null * log_det + np.sum(np.diag(null_q) / values)
                    + k * n_w * np.log(2 * np.pi))
    value += (terms.a - 1.0) * log_alpha - terms.b * alpha
    if terms.prior == "wishart":
        shape = 0.5 * (terms.degrees_of_freedom - n_w - 1.0)
        value += shape * log_det - 0.5 * np.sum(terms.prior_inverse * ((vectors * values) @ vectors.T))
    else:
        shape = -0.5 * (terms.degrees_of_freedom + n_w + 1.0)
        prior_q = vectors.T @ terms.prior_scale @ vectors
        value += shape * log_det - 0.5 * np.sum(np.diag(prior_q) / values)
    if not with_gradient:
        return float(value), 0.0, None
    # d/dSigma of the signal rows: 1/2 Q (Z~^T Z~ - diag(sum_k 1/v_k)) Q^T with Z~ = Z / v;
    # of the null rows and the priors: the usual -n/2 Sigma^-1 + 1/2 Sigma^-1 B Sigma^-1.
    scaled = z / variances
    inner = 0.5 * (scaled.T @ scaled) - 0.5 * np.diag(np.sum(1.0 / variances, axis=0))
    inverse_q = 1.0 / values
    inner += 0.5 * inverse_q[:, None] * null_q * inverse_q[None, :] - 0.5 * terms.n_null * np.diag(inverse_q)
    if terms.prior == "wishart":
        inner += shape * np.diag(inverse_q) - 0.5 * vectors.T @ terms.prior_inverse @ vectors
    else:
        inner += shape * np.diag(inverse_q) + 0.5 * inverse_q[:, None] * prior_q * inverse_q[None, :]
    d_sigma = vectors @ inner @ vectors.T
    u = terms.signal_gram[:, None] / alpha
    d_log_alpha = 0.5 * np.sum(u * (1.0 / variances - z * z / variances ** 2))
    d_log_alpha += (terms.a - 1.0) - terms.b * alpha
    return float(value), float(d_log_alpha), 0.5 * (d_sigma + d_sigma.T)


@dataclass(frozen=True)
class EmpiricalBayesFit:
    """Fitted hyper-parameters and the posterior over vec(V).

    alpha: prior precision of the normalised coefficients; sigma: the noise covariance
    (N_w, N_w) in the weights' units; phi, weights: the design and weights as given.
    centre, scale (N_w,) and phi_scale: the normalisation (None / 1: none, as in a fit built
    by hand); converged: False when the optimiser stopped at max_iterations (warning says so).
    """
    alpha: float
    sigma: np.ndarray
    log_evidence: float
    iterations: int
    phi: np.ndarray
    weights: np.ndarray
    centre: np.ndarray | None = None
    scale: np.ndarray | None = None
    phi_scale: float = 1.0
    converged: bool = True
    warning: str | None = None

    @cached_property
    def _normalised(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(Phi_n, W_n, E, pi, Q, sigma_values) of the normalised problem."""
        centre = np.zeros(self.weights.shape[1]) if self.centre is None else self.centre
        scale = np.ones(self.weights.shape[1]) if self.scale is None else self.scale
        phi_n = self.phi / self.phi_scale
        w_n = (self.weights - centre) / scale
        sigma_n = self.sigma / np.outer(scale, scale)
        gram_values, gram_vectors = np.linalg.eigh(phi_n.T @ phi_n)
        sig_values, sig_vectors = np.linalg.eigh(0.5 * (sigma_n + sigma_n.T))
        sig_values = np.maximum(sig_values, SIGMA_FLOOR * sig_values.max())
        return phi_n, w_n, gram_vectors, np.clip(gram_values, 0.0, None), sig_vectors, sig_values

    def posterior(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(E, pi, Q, sigma_values): eigenvectors/values of Phi^T Phi and of Sigma, normalised."""
        return self._normalised[2:]

    def posterior_mean_coefficients(self) -> np.ndarray:
        """u_N reshaped to V (J, N_w) of the normalised problem: M_N vec(Phi^T W Sigma^-1)."""
        phi_n, w_n, e, pi, q, s = self._normalised
        x = phi_n.T @ w_n @ (q / s) @ q.T                            # Phi^T W Sigma^-1
        denominators = self.alpha + pi[:, None] / s[None, :]        # eigenvalues of M_N^-1
        return e @ ((e.T @ x @ q) / denominators) @ q.T

    def predict(self, phi_new: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Predictive mean (N_w,) and covariance (N_w, N_w) at features phi(l_n) (J,), in the
        weights' units; the covariance is symmetric positive definite."""
        phi_new = np.asarray(phi_new, dtype=float).reshape(-1)
        if phi_new.size != self.phi.shape[1] or not np.all(np.isfinite(phi_new)):
            raise LearningError(f"phi_new must be {self.phi.shape[1]} finite features, got {phi_new.shape}")
        _, _, e, pi, q, s = self._normalised
        phi_n = phi_new / self.phi_scale
        mean = self.posterior_mean_coefficients().T @ phi_n
        projected = (e.T @ phi_n) ** 2                               # (J,)
        denominators = self.alpha + pi[:, None] / s[None, :]        # (J, N_w)
        covariance = (q * (s + projected @ (1.0 / denominators))) @ q.T   # shares Sigma's basis
        covariance = 0.5 * (covariance + covariance.T)
        if self.scale is not None:
            covariance = covariance * np.outer(self.scale, self.scale)
            mean = mean * self.scale
        if self.centre is not None:
            mean = mean + self.centre
        return mean, covariance

    def epistemic_covariance(self, phi_new: np.ndarray) -> np.ndarray:
        """A_c M_N A_c^T alone (the part that shrinks as samples are added)."""
        return self.predict(phi_new)[1] - self.sigma


def fit_empirical_bayes(phi, weights, prior_scale, a: float = DEFAULT_A, b: float = DEFAULT_B,
                        nu: float | None = None, prior: SigmaPrior = "inverse_wishart",
                        max_iterations: int = 500, *, blocks: Sequence[int] | None = None,
                        tolerance: float = TOLERANCE) -> EmpiricalBayesFit:
    """Maximise the evidence over alpha and Sigma for design Phi (K, J) and weights (K, N_w).

    blocks: sizes of the weight blocks (DMP dimensions) that are scaled separately (default
    one block). Raises LearningError for unusable input; otherwise always returns a fit whose
    covariances are finite and symmetric positive definite (see the module docstring)."""
    phi, w, lam = _checked_inputs(phi, weights, prior_scale, a, b, nu, prior, max_iterations)
    sizes = _block_sizes(w.shape[1], blocks)
    with single_blas_thread():
        centre, scale = _weight_normalisation(w, lam, sizes)
        phi_scale = _power_of_two(float(np.max(np.abs(phi)))) if np.any(phi) else 1.0
        w_n = (w - centre) / scale
        lam_n = lam / np.outer(scale, scale)
        lam_n = 0.5 * (lam_n + lam_n.T)
        terms = EvidenceTerms(phi / phi_scale, w_n, lam_n, a, b, nu, prior)
        log_alpha, values, vectors, iterations, value, warning = _maximise(terms, max_iterations, tolerance)
    sigma_n = (vectors * values) @ vectors.T
    sigma = 0.5 * (sigma_n + sigma_n.T) * np.outer(scale, scale)
    return EmpiricalBayesFit(alpha=float(np.exp(log_alpha)), sigma=sigma, log_evidence=value,
                             iterations=iterations, phi=phi, weights=w, centre=centre, scale=scale,
                             phi_scale=phi_scale, converged=warning is None, warning=warning)


def normalised_terms(fit: EmpiricalBayesFit, prior_scale, a: float = DEFAULT_A, b: float = DEFAULT_B,
                     nu: float | None = None, prior: SigmaPrior = "inverse_wishart") -> EvidenceTerms:
    """The normalised problem a fit solved (for checking its optimality)."""
    phi_n, w_n = fit._normalised[:2]
    lam_n = np.asarray(prior_scale, dtype=float) / np.outer(fit.scale, fit.scale)
    return EvidenceTerms(phi_n, w_n, 0.5 * (lam_n + lam_n.T), a, b, nu, prior)


def _checked_inputs(phi, weights, prior_scale, a, b, nu, prior, max_iterations):
    try:
        phi = np.array(phi, dtype=float)
        w = np.array(weights, dtype=float)
        lam = np.array(prior_scale, dtype=float)
    except (TypeError, ValueError) as error:
        raise LearningError(f"phi, weights and prior_scale must be numeric arrays ({error})") from None
    if phi.ndim != 2 or w.ndim != 2 or phi.shape[0] != w.shape[0]:
        raise LearningError(f"phi (K, J) and weights (K, N_w) must share K, got {phi.shape} "
                            f"and {w.shape}")
    k, n_w = w.shape
    if k < 1 or n_w < 1 or phi.shape[1] < 1:
        raise LearningError(f"need at least one sample, one weight and one feature, got phi "
                            f"{phi.shape} and weights {w.shape}")
    if lam.shape != (n_w, n_w):
        raise LearningError(f"prior_scale must be ({n_w}, {n_w}), got {lam.shape}")
    for name, array in (("phi", phi), ("weights", w), ("prior_scale", lam)):
        if not np.all(np.isfinite(array)):
            raise LearningError(f"{name} contains NaN or infinite values")
    for name, value in (("a", a), ("b", b)):
        if not (np.isfinite(value) and value >= 0):
            raise LearningError(f"{name} must be finite and non-negative, got {value}")
    if not a > 0:
        raise LearningError(f"a must be positive, got {a}")
    degrees = n_w + 2.0 if nu is None else float(nu)
    if not (np.isfinite(degrees) and degrees > n_w - 1):
        raise LearningError(f"nu must exceed N_w - 1 = {n_w - 1}, got {degrees}")
    if prior not in ("inverse_wishart", "wishart"):
        raise LearningError(f"prior must be 'inverse_wishart' or 'wishart', got {prior!r}")
    if int(max_iterations) < 1:
        raise LearningError(f"max_iterations must be at least 1, got {max_iterations}")
    diagonal = np.diag(lam)
    if not np.all(diagonal > 0):
        raise LearningError("prior_scale (Lambda) must be symmetric positive definite "
                            "(its diagonal has entries <= 0)")
    root = np.sqrt(diagonal)
    correlation = lam / root[:, None] / root[None, :]
    if not np.allclose(correlation, correlation.T, rtol=0.0, atol=1e-8):
        raise LearningError("prior_scale (Lambda) must be symmetric")
    try:
        np.linalg.cholesky(0.5 * (correlation + correlation.T))
    except np.linalg.LinAlgError:
        raise LearningError("prior_scale (Lambda) must be symmetric positive definite") from None
    return phi, w, 0.5 * (lam + lam.T)


def _block_sizes(n_weights: int, blocks: Sequence[int] | None) -> tuple[int, ...]:
    if blocks is None:
        return (n_weights,)
    sizes = tuple(int(size) for size in blocks)
    if not sizes or min(sizes) < 1 or sum(sizes) != n_weights:
        raise LearningError(f"weight blocks {sizes} do not add up to {n_weights} weights")
    return sizes


def _power_of_two(value: float) -> float:
    """The power of two nearest to a positive finite value (so scaling by it is exact)."""
    return float(np.ldexp(1.0, int(np.round(np.log2(value)))))


def _weight_normalisation(w: np.ndarray, lam: np.ndarray, sizes: tuple[int, ...]):
    """Per-weight centre (N_w,) and per-block scale (N_w,), a power of two near the block's
    RMS deviation (the prior's scale where the samples do not vary)."""
    centre = np.empty(w.shape[1])
    scale = np.empty(w.shape[1])
    start = 0
    for size in sizes:
        part = slice(start, start + size)
        start += size
        block = w[:, part]
        largest = float(np.max(np.abs(block)))
        unit = largest if largest > 0 else 1.0
        shrunk = block / unit                                        # |entries| <= 1, no overflow
        mean = np.mean(shrunk, axis=0)
        spread = float(np.sqrt(np.mean((shrunk - mean) ** 2))) * unit
        prior_rms = float(np.sqrt(np.mean(np.diag(lam)[part])))
        block_scale = spread if spread > 0 else prior_rms
        if not 1.0 / REPRESENTABLE_SCALE <= block_scale <= REPRESENTABLE_SCALE:
            raise LearningError(f"weights (or prior_scale) of magnitude {block_scale:.3g} have a "
                                f"covariance outside floating-point range")
        if not 10.0 ** -PRIOR_DECADES <= prior_rms / block_scale <= 10.0 ** PRIOR_DECADES:
            raise LearningError(f"prior_scale (RMS {prior_rms:.3g}) and the weights' spread "
                                f"({block_scale:.3g}) differ by more than 1e{PRIOR_DECADES:.0f}: "
                                f"check that they are in the same units")
        centre[part] = mean * unit
        scale[part] = _power_of_two(block_scale)
    return centre, scale


def _maximise(terms: EvidenceTerms, max_iterations: int, tolerance: float):
    """ECM from the prior's mode: (log alpha, Sigma eigenvalues, eigenvectors, iterations,
    objective, warning or None)."""
    low, high = terms.log_alpha_bounds()
    values, vectors, sigma = _sigma_step(terms, None, None, 0.0, first=True)
    signal_power = float(np.mean(terms.signal_rows ** 2)) if terms.signal_rows.size else 0.0
    start = np.log(np.mean(terms.signal_gram)) - np.log(signal_power) if signal_power > 0 else high
    log_alpha = float(np.clip(start, low, high))
    warning = None
    iterations = 0
    for iterations in range(1, max_iterations + 1):
        try:
            with np.errstate(over="raise", invalid="raise", divide="raise"):
                new_log_alpha = _alpha_step(terms, log_alpha, values, vectors, low, high)
                new_values, new_vectors, new_sigma = _sigma_step(terms, values, vectors, new_log_alpha)
        except (FloatingPointError, np.linalg.LinAlgError, ValueError) as error:
            warning = f"stopped after {iterations - 1} iterations ({error}); last finite iterate kept"
            break
        change = np.max(np.abs(new_sigma - sigma)) / np.max(np.abs(new_sigma))
        step = abs(new_log_alpha - log_alpha)
        log_alpha, values, vectors, sigma = new_log_alpha, new_values, new_vectors, new_sigma
        if change < tolerance and step < tolerance * max(1.0, abs(log_alpha)):
            break
    else:
        warning = f"did not converge in {max_iterations} iterations; last iterate kept"
    value = _evaluate(terms, log_alpha, values, vectors, False)[0]
    return log_alpha, values, vectors, iterations, float(value), warning


def _sigma_step(terms: EvidenceTerms, values, vectors, log_alpha: float, first: bool = False):
    """EM update of Sigma given alpha (the first call: the mode without signal rows):
    (floored eigenvalues, eigenvectors, the matrix before flooring)."""
    k, n_w = terms.n_samples, terms.n_weights
    scatter = terms.null_scatter.copy()
    if first:
        count = terms.n_null
    else:
        c = terms.signal_gram / np.exp(log_alpha)                       # signal variances
        z = terms.signal_rows @ vectors
        shrink = values[None, :] / (values[None, :] + c[:, None])       # sigma / (sigma + c)
        expected = (shrink * z).T @ (shrink * z)
        expected[np.diag_indices(n_w)] += np.sum(c[:, None] * shrink, axis=0)
        scatter += vectors @ expected @ vectors.T
        count = k
    if terms.prior == "wishart":
        # maximise -(count/2) log|S| - tr(scatter S^-1)/2 + shape log|S| - tr(Lambda^-1 S)/2:
        # with Lambda = C C^T, S = C X C^T and X^2 + m X = C^-1 scatter C^-T, m = count - 2 shape.
        shape = 0.5 * (terms.degrees_of_freedom - n_w - 1.0)
        m = count - 2.0 * shape
        factor = np.linalg.cholesky(terms.prior_scale)
        whitened = scipy.linalg.solve_triangular(factor, scatter, lower=True)
        whitened = scipy.linalg.solve_triangular(factor, whitened.T, lower=True)
        t_values, t_vectors = np.linalg.eigh(0.5 * (whitened + whitened.T))
        x = 0.5 * (-m + np.sqrt(m * m + 4.0 * np.clip(t_values, 0.0, None)))
        half = factor @ (t_vectors * np.sqrt(np.clip(x, 0.0, None)))
        sigma = half @ half.T
    else:
        sigma = (terms.prior_scale + scatter) / (terms.degrees_of_freedom + n_w + 1.0 + count)
    new_values, new_vectors = np.linalg.eigh(0.5 * (sigma + sigma.T))
    top = new_values.max()
    if not (np.isfinite(top) and top > 0):
        raise FloatingPointError("Sigma step produced no positive eigenvalue")
    return np.maximum(new_values, SIGMA_FLOOR * top), new_vectors, sigma


def _alpha_step(terms: EvidenceTerms, log_alpha: float, values, vectors, low: float, high: float) -> float:
    """Maximise the objective over t = log alpha in [low, high] with Sigma fixed: Newton on
    the slope from the current t, kept inside a shrinking bracket [slope > 0, slope < 0]
    (bisection where a Newton step would leave it or the curvature is not negative)."""
    z2 = (terms.signal_rows @ vectors) ** 2
    gram = terms.signal_gram[:, None]
    sigma = values[None, :]

    def slope_and_curvature(t):
        u = gram * np.exp(-t)
        v = sigma + u
        slope = 0.5 * np.sum(u * (1.0 / v - z2 / v ** 2)) + (terms.a - 1.0) - terms.b * np.exp(t)
        curvature = -0.5 * np.sum(u * (sigma / v ** 2 + z2 * (u - sigma) / v ** 3)) - terms.b * np.exp(t)
        return slope, curvature

    def objective(t):
        v = sigma + gram * np.exp(-t)
        return -0.5 * np.sum(np.log(v) + z2 / v) + (terms.a - 1.0) * t - terms.b * np.exp(t)

    if slope_and_curvature(low)[0] <= 0:
        best = low
    elif slope_and_curvature(high)[0] >= 0:
        best = high
    else:
        lo, hi = low, high
        t = float(np.clip(log_alpha, low, high))
        for _ in range(100):
            slope, curvature = slope_and_curvature(t)
            if slope > 0:
                lo = t
            else:
                hi = t
            step = -slope / curvature if curvature < 0 else np.inf
            new = t + step
            if not lo < new < hi:
                new = 0.5 * (lo + hi)
            if abs(new - t) <= 1e-12 * max(1.0, abs(t)) or hi - lo <= 1e-12 * max(1.0, abs(t)):
                t = new
                break
            t = new
        best = t
    return best if objective(best) >= objective(log_alpha) else log_alpha


def unstructured_covariance(predictive_covariance: np.ndarray, fraction: float = 0.2) -> np.ndarray:
    """Baseline of LEARNING.md 7: s I with s = fraction * tr(Sigma_N) of the EB predictive
    covariance Sigma_N (the thesis' "unstructured" exploration)."""
    cov = np.asarray(predictive_covariance, dtype=float)
    return fraction * float(np.trace(cov)) * np.eye(cov.shape[0])
