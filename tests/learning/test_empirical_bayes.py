import numpy as np
import pytest
from scipy.stats import multivariate_normal

from appliance.learning import LearningError
from appliance.learning.empirical_bayes import (SIGMA_FLOOR, EmpiricalBayesFit, EvidenceTerms,
                                                evidence_and_gradient, fit_empirical_bayes,
                                                log_evidence, normalised_terms,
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


def dense_objective(phi, w, lam, alpha, sigma, prior):
    k, n_w = w.shape
    cov = np.kron(sigma, np.eye(k)) + np.kron(np.eye(n_w), phi @ phi.T / alpha)
    dense = multivariate_normal(np.zeros(k * n_w), cov).logpdf(w.reshape(-1, order="F"))
    log_det = np.linalg.slogdet(sigma)[1]
    if prior == "wishart":  # as printed, nu = N_w + 2
        sigma_prior = 0.5 * log_det - 0.5 * np.trace(np.linalg.solve(lam, sigma))
    else:
        sigma_prior = -0.5 * (2 * n_w + 3) * log_det - 0.5 * np.trace(lam @ np.linalg.inv(sigma))
    return dense + (1e-3 - 1) * np.log(alpha) - 1e-3 * alpha + sigma_prior


@pytest.mark.parametrize("prior", ["inverse_wishart", "wishart"])
@pytest.mark.parametrize("k, order", [(4, 2), (2, 3), (5, 5)])
def test_kronecker_evidence_equals_dense_gaussian_plus_priors(prior, k, order):
    phi, w, lam = synthetic(k, order=order)
    terms = EvidenceTerms(phi, w, lam, prior=prior)
    alpha, sigma = 0.7, random_sigma(w.shape[1], 1)
    expected = dense_objective(phi, w, lam, alpha, sigma, prior)
    assert log_evidence(terms, alpha, sigma) == pytest.approx(expected, rel=1e-10)


def test_evidence_with_duplicated_task_parameters_equals_dense():
    phi, w, lam = synthetic(4)
    phi, w = np.vstack([phi, phi[:2]]), np.vstack([w, w[:2] + 0.01])
    terms = EvidenceTerms(phi, w, lam)
    sigma = random_sigma(w.shape[1], 4)
    assert log_evidence(terms, 2.0, sigma) == pytest.approx(
        dense_objective(phi, w, lam, 2.0, sigma, "inverse_wishart"), rel=1e-10)


@pytest.mark.parametrize("prior", ["inverse_wishart", "wishart"])
def test_evidence_gradient_matches_finite_differences(prior):
    phi, w, lam = synthetic(3)
    terms = EvidenceTerms(phi, w, lam, prior=prior)
    alpha, sigma = 0.4, random_sigma(w.shape[1], 2)
    _, d_log_alpha, d_sigma = evidence_and_gradient(terms, alpha, sigma)
    step = 1e-6
    numeric_alpha = (log_evidence(terms, alpha * np.exp(step), sigma)
                     - log_evidence(terms, alpha * np.exp(-step), sigma)) / (2 * step)
    assert d_log_alpha == pytest.approx(numeric_alpha, rel=1e-6)
    rng = np.random.default_rng(3)
    for _ in range(5):
        direction = rng.normal(size=sigma.shape)
        direction = direction + direction.T
        numeric = (log_evidence(terms, alpha, sigma + step * direction)
                   - log_evidence(terms, alpha, sigma - step * direction)) / (2 * step)
        assert np.sum(d_sigma * direction) == pytest.approx(numeric, rel=1e-6)


def test_predictive_of_a_hand_built_fit_equals_dense_posterior():
    phi, w, lam = synthetic(4)
    fit = EmpiricalBayesFit(alpha=0.3, sigma=random_sigma(w.shape[1], 3), log_evidence=0.0,
                            iterations=0, phi=phi, weights=w)
    assert_dense_predictive(fit, phi, w, fit.sigma, 0.3)


def assert_dense_predictive(fit, phi, w, sigma, alpha, centre=0.0, scale=1.0, phi_scale=1.0,
                            feature_factor=1.0):
    """eq. 5.40-5.41 written out with dense Kronecker products (on the normalised problem).
    phi, w, sigma: as fitted (raw); the new features are feature_factor * polynomials."""
    phi, w = phi / phi_scale, (w - centre) / scale
    sigma = sigma / np.outer(scale * np.ones(w.shape[1]), scale * np.ones(w.shape[1]))
    n_w, j = w.shape[1], phi.shape[1]
    s_inv = np.kron(np.linalg.inv(sigma), phi.T @ phi)
    m_n = np.linalg.inv(alpha * np.eye(n_w * j) + s_inv)
    u_n = m_n @ (np.kron(np.linalg.inv(sigma), phi.T) @ w.reshape(-1, order="F"))
    for l_new in (0.3, -1.7):
        phi_new = feature_factor * polynomial_features(np.array([[l_new]]), j)[0]
        a_c = np.kron(np.eye(n_w), (phi_new / phi_scale)[None, :])
        mean, cov = fit.predict(phi_new)
        assert np.allclose(mean, centre + scale * (a_c @ u_n), rtol=1e-8, atol=1e-10)
        expected = np.outer(scale * np.ones(n_w), scale * np.ones(n_w)) * (sigma + a_c @ m_n @ a_c.T)
        assert np.allclose(cov, expected, rtol=1e-7, atol=1e-12 * np.abs(expected).max())


def test_fitted_predictive_is_the_dense_posterior_of_the_normalised_problem():
    phi, w, lam = synthetic(5, n_kernels=4, order=3)
    w = 3e3 * w + 40.0
    fit = fit_empirical_bayes(phi * 7.0, w, 9e6 * lam, blocks=[4, 4])
    assert fit.scale is not None and fit.centre is not None
    assert np.allclose(fit.centre, w.mean(axis=0))
    for part in (slice(0, 4), slice(4, 8)):  # one power of two per block, near its RMS deviation
        block_scale = fit.scale[part]
        assert np.all(block_scale == block_scale[0]) and np.log2(block_scale[0]) % 1 == 0
        rms = np.sqrt(np.mean((w[:, part] - w[:, part].mean(axis=0)) ** 2))
        assert 0.7 < block_scale[0] / rms < 1.42
    assert_dense_predictive(fit, phi * 7.0, w, fit.sigma, fit.alpha, fit.centre, fit.scale, fit.phi_scale,
                            feature_factor=7.0)


def test_fit_is_a_stationary_point_of_the_normalised_evidence():
    for k, order in ((3, 2), (8, 3), (12, 2)):
        phi, w, lam = synthetic(k, n_kernels=20, n_dims=2, order=order)
        fit = fit_empirical_bayes(phi, w, lam, blocks=[20, 20])
        assert fit.converged and fit.warning is None and fit.iterations < 50
        terms = normalised_terms(fit, lam)
        sigma_n = fit.sigma / np.outer(fit.scale, fit.scale)
        value, d_alpha, d_sigma = evidence_and_gradient(terms, fit.alpha, sigma_n)
        assert value == pytest.approx(fit.log_evidence, rel=1e-12)
        start_sigma = (terms.prior_scale + terms.null_scatter) / (2 * 40 + 3 + terms.n_null)
        start, _, start_gradient = evidence_and_gradient(terms, 1.0, start_sigma)
        assert value > start
        # the gradient in Sigma's own scale (Sigma dL/dSigma Sigma) is ~0 relative to the start's
        relative = np.linalg.norm(sigma_n @ d_sigma @ sigma_n) / np.linalg.norm(start_sigma @ start_gradient @ start_sigma)
        assert relative < 1e-6, relative
        assert abs(d_alpha) < 1e-6 * w.size
        rng = np.random.default_rng(k)
        for _ in range(5):  # and a maximum: nearby points are lower
            bump = rng.normal(size=sigma_n.shape) * 1e-3 * np.abs(sigma_n).max()
            assert log_evidence(terms, fit.alpha * np.exp(rng.normal() * 1e-2), sigma_n + bump @ bump.T) < value


def test_printed_wishart_prior_drifts_to_a_near_singular_covariance():
    """The trap documented in empirical_bayes: with K > J the printed prior's optimum is
    degenerate; the fit stops at the eigenvalue floor instead of failing."""
    phi, w, lam = synthetic(6, order=2)
    literal = fit_empirical_bayes(phi, w, lam, prior="wishart", max_iterations=3000)
    conjugate = fit_empirical_bayes(phi, w, lam)
    assert np.linalg.cond(literal.sigma) > 1e3 * np.linalg.cond(conjugate.sigma)
    values = np.linalg.eigvalsh(literal.sigma / np.outer(literal.scale, literal.scale))
    assert values.min() >= 0.99 * SIGMA_FLOOR * values.max()
    np.linalg.cholesky(literal.predict(phi[0])[1])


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
        fitted = fit_empirical_bayes(phi, w_all[:k], lam)
        fitted_traces.append(np.trace(fitted.epistemic_covariance(phi_new)))
    assert np.all(np.diff(fixed_traces) < 0)
    assert np.all(np.diff(fitted_traces) < 0), fitted_traces


def test_fit_is_equivariant_to_units_and_offsets():
    phi, w, lam = synthetic(5)
    base = fit_empirical_bayes(phi, w, lam)
    mean, cov = base.predict(phi[1] * 0.5)
    factor = 2.0 ** 30  # exact in floating point, like the internal normalisation
    scaled = fit_empirical_bayes(phi, factor * w + 5.0, factor ** 2 * lam)
    scaled_mean, scaled_cov = scaled.predict(phi[1] * 0.5)
    assert np.abs(scaled_mean - (factor * mean + 5.0)).max() < 1e-9 * np.abs(scaled_mean).max()
    assert np.abs(scaled_cov - factor ** 2 * cov).max() < 1e-9 * np.abs(scaled_cov).max()
    assert scaled.alpha == pytest.approx(base.alpha, rel=1e-6)


def test_database_that_overflowed_the_old_fit_in_the_active_learning_bench():
    """bench_active_learning's 4-sample database: the old L-BFGS fit overflowed in exp and
    then eigh raised 'Eigenvalues did not converge'."""
    phi = np.array([[1.0, 0.0], [1.0, 0.8], [1.0, -1.0], [1.0, 1.0]])
    w = np.array([
        [0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        [0.15777229782186483, 0.4640278823046998, 0.6307014399902877, 0.5008095354969604,
         0.35685904790847056, 0.10572463008926763],
        [-0.7131572553278391, -0.755777469728232, -0.7627229198560957, -0.45046776729457777,
         -0.28788143703526103, -0.30301757824303066],
        [0.9716638720071871, 0.8461223668603852, 0.7901449310450539, 0.16605824246550002,
         0.01453529662881653, 0.02594755228576867]])
    fit = fit_empirical_bayes(phi, w, structured_prior_scale(6, 1, 0.3))
    assert fit.converged
    mean, cov = fit.predict(np.array([1.0, 0.4]))
    assert np.all(np.isfinite(mean))
    np.linalg.cholesky(cov)


def test_non_convergence_keeps_the_last_iterate_and_says_so():
    phi, w, lam = synthetic(8, n_kernels=10, order=3)
    fit = fit_empirical_bayes(phi, w, lam, max_iterations=1)
    assert not fit.converged and "did not converge in 1 iterations" in fit.warning
    np.linalg.cholesky(fit.sigma)
    np.linalg.cholesky(fit.predict(phi[2])[1])
    assert fit.log_evidence <= fit_empirical_bayes(phi, w, lam).log_evidence


def test_one_sample_gives_the_prior_shaped_covariance_around_the_sample():
    lam = structured_prior_scale(6, 1, 0.3)
    w = np.array([[0.5, 0.1, -0.2, 0.3, 0.0, 1.0]])
    fit = fit_empirical_bayes(np.ones((1, 1)), w, lam)
    mean, cov = fit.predict(np.ones(1))
    assert np.allclose(mean, w[0])
    # Sigma = (Lambda + P) / (2 N_w + 3 + 1) with 0 <= P <= Sigma (the zero signal row's
    # posterior variance), so Lambda / 16 <= Sigma <= Lambda / 15 in the Loewner order
    assert np.linalg.eigvalsh(fit.sigma - lam / 16).min() > -1e-12
    assert np.linalg.eigvalsh(lam / 15 - fit.sigma).min() > -1e-12
    np.linalg.cholesky(cov)


@pytest.mark.parametrize("change, message", [
    (lambda phi, w, lam: (phi, w, np.eye(3)), "prior_scale"),
    (lambda phi, w, lam: (phi[:2], w, lam), "share K"),
    (lambda phi, w, lam: (phi[:0], w[:0], lam), "at least one sample"),
    (lambda phi, w, lam: (phi, np.where(np.arange(w.size).reshape(w.shape) == 3, np.nan, w), lam), "NaN"),
    (lambda phi, w, lam: (np.full_like(phi, np.inf), w, lam), "NaN or infinite"),
    (lambda phi, w, lam: (phi, w, -lam), "positive definite"),
    (lambda phi, w, lam: (phi, w, lam + np.triu(np.full(lam.shape, 1e-3 * lam.max()), 1)), "symmetric"),
    (lambda phi, w, lam: (phi, w, np.ones_like(lam)), "positive definite"),
    (lambda phi, w, lam: (phi, w * 1e200, lam), "floating-point range"),
    (lambda phi, w, lam: (phi, w, lam * 1e-90), "same units"),
])
def test_unusable_inputs_raise_learning_error(change, message):
    phi, w, lam = synthetic(3)
    with pytest.raises(LearningError, match=message):
        fit_empirical_bayes(*change(phi, w, lam))


def test_bad_settings_raise_learning_error():
    phi, w, lam = synthetic(3)
    with pytest.raises(LearningError, match="nu must exceed"):
        fit_empirical_bayes(phi, w, lam, nu=3.0)
    with pytest.raises(LearningError, match="do not add up"):
        fit_empirical_bayes(phi, w, lam, blocks=[5, 6])
    with pytest.raises(LearningError, match="prior must be"):
        fit_empirical_bayes(phi, w, lam, prior="flat")
    fit = fit_empirical_bayes(phi, w, lam)
    with pytest.raises(LearningError, match="phi_new"):
        fit.predict(np.ones(5))


def test_unstructured_baseline_is_a_fifth_of_the_trace():
    from appliance.learning.empirical_bayes import unstructured_covariance
    cov = np.diag([1.0, 2.0, 7.0])
    assert np.allclose(unstructured_covariance(cov), 2.0 * np.eye(3))
