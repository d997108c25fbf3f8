"""Property tests: fit_empirical_bayes on random finite databases returns finite symmetric
positive-definite covariances, or raises LearningError for unusable input - never anything
else (no overflow, no LinAlgError, no NaN).

Databases: K 1..20 samples, 1..3 weight blocks of 1..20 weights (N_w <= 60), J 1..6 terms,
weights and prior at scales 1e-6..1e6 (blocks up to 1e+-2 apart), noise from none to as
large as the signal, task parameters with duplicates, designs that are normalised
polynomials, raw monomials of offset parameters (near-collinear columns) or random
near-collinear columns.

Two hypothesis profiles: "eb-default" checks 300 databases in the default suite (~10-20 s);
"eb-soak" checks 3000 in `make soak` (pytest -m slow, ~1.5 minutes). No example database is
written (database=None): a failure prints the falsifying example and its reproduction blob.
"""
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from appliance.learning import LearningError
from appliance.learning.empirical_bayes import fit_empirical_bayes, structured_prior_scale
from appliance.learning.gpdmp import TaskNormaliser, polynomial_features

COMMON = dict(deadline=None, database=None, print_blob=True,
              suppress_health_check=[HealthCheck.too_slow])
settings.register_profile("eb-default", max_examples=300, **COMMON)
settings.register_profile("eb-soak", max_examples=3000, **COMMON)


@st.composite
def databases(draw):
    k = draw(st.integers(1, 20))
    n_blocks = draw(st.integers(1, 3))
    kernels = draw(st.integers(1, 60 // n_blocks))
    order = draw(st.integers(1, 6))
    design = draw(st.sampled_from(["normalised", "raw_monomials", "near_collinear"]))
    distinct = draw(st.integers(1, k))                     # fewer distinct parameters: duplicates
    scale = 10.0 ** draw(st.floats(-6, 6))
    block_spread = draw(st.floats(-2, 2))
    noise = draw(st.sampled_from([0.0, 1e-9, 1e-4, 1e-2, 0.3, 1.0]))
    offset = draw(st.sampled_from([0.0, 1.0, 1e3]))
    prior_fraction = 10.0 ** draw(st.floats(-4, 1))
    parameter_offset = draw(st.sampled_from([0.0, 30.0, 1e3]))
    parameter_scale = 10.0 ** draw(st.floats(-6, 6))
    seed = draw(st.integers(0, 2 ** 32 - 1))
    rng = np.random.default_rng(seed)

    pool = parameter_offset * parameter_scale + parameter_scale * rng.uniform(-1, 1, distinct)
    parameters = pool[rng.integers(0, distinct, k)]
    if design == "normalised":
        phi = polynomial_features(TaskNormaliser.fit(parameters)(parameters), order)
    elif design == "raw_monomials":
        phi = parameters[:, None] ** np.arange(order)[None, :]
    else:
        base = rng.normal(size=(k, 1))
        phi = base + 1e-8 * rng.normal(size=(k, order))
    n_w = n_blocks * kernels
    truth = rng.normal(size=(phi.shape[1], n_w)) / np.maximum(np.abs(phi).max(axis=0), 1e-300)[:, None]
    signal = phi @ truth
    w = signal + noise * rng.normal(size=(k, n_w)) * max(float(np.std(signal)), 1.0) + offset
    block_scales = scale * 10.0 ** (block_spread * np.linspace(-1, 1, n_blocks))
    w = w * np.repeat(block_scales, kernels)[None, :]
    lam = structured_prior_scale(kernels, n_blocks, prior_fraction * scale ** 2)
    return phi, w, lam, [kernels] * n_blocks


def assert_spd(matrix):
    assert np.all(np.isfinite(matrix))
    assert np.array_equal(matrix, matrix.T)
    np.linalg.cholesky(matrix)
    root = np.sqrt(np.diag(matrix))
    assert np.linalg.eigvalsh(matrix / root[:, None] / root[None, :]).min() > 0


def check_fit(database):
    phi, w, lam, blocks = database
    try:
        fit = fit_empirical_bayes(phi, w, lam, blocks=blocks)
    except LearningError:
        return "rejected"
    assert np.isfinite(fit.alpha) and fit.alpha > 0 and np.isfinite(fit.log_evidence)
    assert fit.converged == (fit.warning is None)
    assert_spd(fit.sigma)
    for features in (phi[0], phi[-1], 0.5 * (phi[0] + phi[-1]), 2.0 * phi[0]):
        mean, covariance = fit.predict(features)
        assert np.all(np.isfinite(mean))
        assert_spd(covariance)
    return "fitted"


@settings(settings.get_profile("eb-default"))
@given(databases())
def test_random_finite_databases_give_spd_covariances(database):
    assert check_fit(database) == "fitted"  # all of these inputs are usable: no LearningError


@pytest.mark.slow
@settings(settings.get_profile("eb-soak"))
@given(databases())
def test_random_finite_databases_give_spd_covariances_soak(database):
    assert check_fit(database) == "fitted"


@st.composite
def broken_databases(draw):
    phi, w, lam, blocks = draw(databases())
    defect = draw(st.sampled_from(["nan_weight", "inf_phi", "nan_prior", "no_samples",
                                   "short_phi", "wrong_prior_shape", "indefinite_prior"]))
    if defect == "nan_weight":
        w = w.copy()
        w[draw(st.integers(0, w.shape[0] - 1)), draw(st.integers(0, w.shape[1] - 1))] = np.nan
    elif defect == "inf_phi":
        phi = phi.copy()
        phi[0, 0] = -np.inf
    elif defect == "nan_prior":
        lam = lam.copy()
        lam[0, 0] = np.nan
    elif defect == "no_samples":
        phi, w = phi[:0], w[:0]
    elif defect == "short_phi":
        phi = np.vstack([phi, phi[:1]])
    elif defect == "wrong_prior_shape":
        lam = lam[:-1, :-1] if lam.shape[0] > 1 else np.eye(2)
    else:
        lam = lam - 2.0 * np.abs(lam).max() * np.eye(lam.shape[0])
    return phi, w, lam, blocks


@settings(max_examples=100, **COMMON)
@given(broken_databases())
def test_unusable_databases_raise_learning_error(database):
    phi, w, lam, blocks = database
    with pytest.raises(LearningError):
        fit_empirical_bayes(phi, w, lam, blocks=blocks)
