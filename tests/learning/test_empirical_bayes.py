import time

import numpy as np
import pytest
from scipy.stats import multivariate_normal

from appliance.learning import LearningError
from appliance.learning.empirical_bayes import (EmpiricalBayesFit, EvidenceTerms,
                                                fit_empirical_bayes, log_evidence,
                                                log_evidence_and_gradient,
                                                structured_prior_scale)
from appliance.learning.exploration import structured_covariance
from appliance.learning.gpdmp import polynomial_features


def synthetic(k, n_kernels=5, n_dims=2, order=2, seed=0, noise=0.05):
    rng = np.random.default_rng(seed)
    n_w = n_kernels * n_dims
    x = np.linspace(-1, 1, k)
    phi = polynomial_features(x[:, None], order)
    smooth = np.linalg.cholesky(structured_covariance(n_w, 1.0) + 1e-9 * np.eye(n_w))
    v = (smooth @ rng.normal(0, 3, (n_w, order))).T
    w = phi @ v + noise * rng.normal(size=(k, n_w)) @ smooth.T
    lam = structured_prior_scale(n_kernels, n_dims, 0.002 * np.var(w))
    return phi, w, lam


def random_sigma(n, seed):
    a = np.random.default_rng(seed).normal(size=(n, n))
    return a @ a.T / n + 0.1 * np.eye(n)


@pytest.mark.parametrize("prior", ["inverse_wishart", "wishart"])
def test_kronecker_evidence_equals_dense_gaussian_plus_priors(prior):
    phi, w, lam = synthetic(4)
    terms = EvidenceTerms(phi, w, lam, prior=prior)
    alpha, sigma = 0.7, random_sigma(w.shape[1], 1)
    k, n_w = w.shape
    cov = np.kron(sigma, np.eye(k)) + np.kron(np.eye(n_w), phi @ phi.T / alpha)
    dense = multivariate_normal(np.zeros(k * n_w), cov).logpdf(w.reshape(-1, order="F"))
    log_det = np.linalg.slogdet(sigma)[1]
    if prior == "wishart":  # as printed, nu = N_w + 2
        sigma_prior = 0.5 * log_det - 0.5 * np.trace(np.linalg.solve(lam, sigma))
    else:
        sigma_prior = -0.5 * (2 * n_w + 3) * log_det - 0.5 * np.trace(lam @ np.linalg.inv(sigma))
    prior_alpha = (1e-3 - 1) * np.log(alpha) - 1e-3 * alpha
    assert log_evidence(terms, alpha, sigma) == pytest.approx(dense + prior_alpha + sigma_prior, rel=1e-10)


@pytest.mark.parametrize("prior", ["inverse_wishart", "wishart"])
def test_evidence_gradient_matches_finite_differences(prior):
    phi, w, lam = synthetic(3)
    terms = EvidenceTerms(phi, w, lam, prior=prior)
    theta = terms.pack(0.4, random_sigma(w.shape[1], 2))
    assert np.allclose(terms.unpack(theta)[1], random_sigma(w.shape[1], 2))
    _, gradient = log_evidence_and_gradient(theta, terms)
    step = 1e-6
    numeric = np.empty_like(theta)
    for i in range(theta.size):
        up, down = theta.copy(), theta.copy()
        up[i] += step
        down[i] -= step
        numeric[i] = (log_evidence_and_gradient(up, terms)[0] - log_evidence_and_gradient(down, terms)[0]) / (2 * step)
    assert np.allclose(gradient, numeric, rtol=1e-5, atol=1e-5 * np.abs(numeric).max())


def test_predictive_equals_dense_posterior():
    phi, w, lam = synthetic(4)
    fit = EmpiricalBayesFit(alpha=0.3, sigma=random_sigma(w.shape[1], 3), log_evidence=0.0,
                            iterations=0, phi=phi, weights=w)
    n_w, j = w.shape[1], phi.shape[1]
    s_inv = np.kron(np.linalg.inv(fit.sigma), phi.T @ phi)
    m_n = np.linalg.inv(fit.alpha * np.eye(n_w * j) + s_inv)
    u_n = m_n @ (np.kron(np.linalg.inv(fit.sigma), phi.T) @ w.reshape(-1, order="F"))
    phi_new = polynomial_features(np.array([[0.3]]), j)[0]
    a_c = np.kron(np.eye(n_w), phi_new[None, :])
    mean, cov = fit.predict(phi_new)
    assert np.allclose(mean, a_c @ u_n)
    assert np.allclose(cov, fit.sigma + a_c @ m_n @ a_c.T)


def test_fit_is_fast_for_forty_weights_and_three_samples():
    phi, w, lam = synthetic(3, n_kernels=20, n_dims=2)
    fit_empirical_bayes(phi, w, lam)  # warm-up
    start = time.perf_counter()
    fit = fit_empirical_bayes(phi, w, lam)
    elapsed = time.perf_counter() - start
    assert elapsed < 0.5, elapsed  # bench target 0.2 s; loose here for a shared machine
    terms = EvidenceTerms(phi, w, lam)
    start = terms.pack(1.0 / np.mean(w ** 2), lam / (2 * w.shape[1] + 3))
    assert fit.log_evidence > log_evidence_and_gradient(start, terms)[0]
    _, gradient = log_evidence_and_gradient(terms.pack(fit.alpha, fit.sigma), terms)
    assert np.linalg.norm(gradient) < 1e-3 * np.linalg.norm(log_evidence_and_gradient(start, terms)[1])


def test_printed_wishart_prior_drifts_to_a_singular_covariance():
    """The trap documented in empirical_bayes: with K > J the printed prior's optimum is degenerate."""
    phi, w, lam = synthetic(4, order=2)
    literal = fit_empirical_bayes(phi, w, lam, prior="wishart", max_iterations=3000)
    conjugate = fit_empirical_bayes(phi, w, lam)
    assert np.linalg.cond(literal.sigma) > 1e3 * np.linalg.cond(conjugate.sigma)


def test_predictive_covariance_shrinks_as_samples_are_added():
    rng = np.random.default_rng(5)
    n_w, order = 10, 2
    smooth = np.linalg.cholesky(structured_covariance(n_w, 1.0) + 1e-9 * np.eye(n_w))
    v = (smooth @ rng.normal(0, 3, (n_w, order))).T
    lam = structured_prior_scale(10, 1, 1e-3)
    x_all = np.array([-1.0, 1.0, 0.0, -0.5, 0.5, 0.8])
    w_all = polynomial_features(x_all[:, None], order) @ v + 0.01 * rng.normal(size=(6, n_w)) @ smooth.T
    phi_new = polynomial_features(np.array([[0.25]]), order)[0]
    fixed_traces, fitted_traces = [], []
    for k in range(2, 7):
        phi = polynomial_features(x_all[:k, None], order)
        fixed = EmpiricalBayesFit(0.1, 0.01 * np.eye(n_w), 0.0, 0, phi, w_all[:k])
        fixed_traces.append(np.trace(fixed.epistemic_covariance(phi_new)))
        fitted_traces.append(np.trace(fit_empirical_bayes(phi, w_all[:k], lam).predict(phi_new)[1]))
    assert np.all(np.diff(fixed_traces) < 0)
    assert np.all(np.diff(fitted_traces) < 0), fitted_traces


def test_mismatched_shapes_are_rejected():
    phi, w, lam = synthetic(3)
    with pytest.raises(LearningError, match="prior_scale"):
        fit_empirical_bayes(phi, w, np.eye(3))
    with pytest.raises(LearningError, match="share K"):
        fit_empirical_bayes(phi[:2], w, lam)


def test_unstructured_baseline_is_a_fifth_of_the_trace():
    from appliance.learning.empirical_bayes import unstructured_covariance
    cov = np.diag([1.0, 2.0, 7.0])
    assert np.allclose(unstructured_covariance(cov), 2.0 * np.eye(3))
