"""The parts of a DMP on their own: canonical system, forcing basis, derivatives, BLAS threads."""
import ctypes

import numpy as np
import pytest

from appliance.learning import LearningError
from appliance.learning._blas import _local_thread_setters, single_blas_thread
from appliance.learning.canonical_system import canonical_alpha, phase
from appliance.learning.derivatives import resolve_window, savgol_first_second
from appliance.learning.forcing_term import basis_on_grid, fit_forcing_weights, forcing_basis, kernel_centres_widths


def test_phase_decays_to_the_final_phase_at_the_duration():
    alpha_z = canonical_alpha(0.01)
    assert alpha_z == pytest.approx(np.log(100.0))
    z = phase(np.array([0.0, 1.5, 3.0]), 3.0, alpha_z)
    np.testing.assert_allclose(z, [1.0, 0.1, 0.01])


def test_basis_rows_sum_to_the_phase_and_the_grid_cache_is_read_only():
    alpha_z = canonical_alpha()
    basis, psi = basis_on_grid(101, 0.01, 1.0, 8, alpha_z)
    z = phase(np.arange(101) * 0.01, 1.0, alpha_z)
    np.testing.assert_allclose(basis.sum(axis=1), z, rtol=1e-12)
    centres, widths = kernel_centres_widths(8, alpha_z)
    np.testing.assert_allclose(basis, forcing_basis(z, centres, widths), rtol=1e-13)
    assert not basis.flags.writeable and not psi.flags.writeable
    assert basis_on_grid(101, 0.01, 1.0, 8, alpha_z)[0] is basis


def test_least_squares_weights_reproduce_a_forcing_term_in_the_basis_span():
    alpha_z = canonical_alpha()
    basis, psi = basis_on_grid(500, 0.002, 1.0, 12, alpha_z)
    weights = np.random.default_rng(1).normal(size=(2, 12))
    np.testing.assert_allclose(fit_forcing_weights(basis, psi, basis @ weights.T, "least_squares"), weights, atol=1e-6)
    with pytest.raises(LearningError, match="method"):
        fit_forcing_weights(basis, psi, basis @ weights.T, "ridge")


def test_savitzky_golay_is_exact_on_a_cubic_up_to_the_edges():
    t = np.linspace(0.0, 2.0, 201)
    y = np.column_stack([1 - 2 * t + 0.5 * t ** 2 - 0.3 * t ** 3, t ** 3])
    vel, acc = savgol_first_second(y, 11, t[1] - t[0])
    np.testing.assert_allclose(vel, np.column_stack([-2 + t - 0.9 * t ** 2, 3 * t ** 2]), atol=1e-9)
    np.testing.assert_allclose(acc, np.column_stack([1 - 1.8 * t, 6 * t]), atol=1e-8)


def test_savitzky_golay_edges_use_the_cubic_of_the_first_and_last_window():
    t = np.linspace(0.0, 1.0, 300)
    y = np.sin(7 * t) + 0.02 * np.random.default_rng(2).normal(size=t.size)
    window, dt = 21, t[1] - t[0]
    vel, acc = savgol_first_second(y, window, dt)
    for edge in (slice(0, window), slice(t.size - window, t.size)):
        cubic = np.polynomial.Polynomial.fit(t[edge], y[edge], 3)
        inside = slice(0, window // 2) if edge.start == 0 else slice(t.size - window // 2, t.size)
        np.testing.assert_allclose(vel[inside], cubic.deriv(1)(t[inside]), rtol=1e-8, atol=1e-8)
        np.testing.assert_allclose(acc[inside], cubic.deriv(2)(t[inside]), rtol=1e-7, atol=1e-6)
    centre = 150
    local = np.polynomial.Polynomial.fit(t[centre - 10:centre + 11], y[centre - 10:centre + 11], 3)
    assert vel[centre] == pytest.approx(local.deriv(1)(t[centre]), rel=1e-9)


@pytest.mark.parametrize("shape, window", [((1000, 8), 11), ((300, 3, 2), 201), ((7, 4), 7)])
def test_savitzky_golay_equals_scipys_filter_with_interp_edges(shape, window):
    """The cached coefficients give what scipy.signal.savgol_filter(mode="interp") gives, edges and all."""
    import scipy.signal
    y = np.cumsum(np.random.default_rng(5).normal(size=shape), axis=0)
    for deriv, ours in zip((1, 2), savgol_first_second(y, window, 0.002)):
        theirs = scipy.signal.savgol_filter(y, window, 3, deriv=deriv, delta=0.002, axis=0, mode="interp")
        np.testing.assert_allclose(ours, theirs, rtol=0, atol=1e-8 * np.abs(theirs).max())


def test_derivative_windows():
    assert resolve_window(1000, None) == 11  # ~1 % of the samples, odd
    assert resolve_window(100, None) == 5
    assert resolve_window(1000, 0) == resolve_window(1000, 1) == 0  # central differences
    assert resolve_window(1000, 8) == 9
    assert resolve_window(6, 51) == 5
    with pytest.raises(LearningError, match="cannot fit a cubic"):
        resolve_window(1000, 3)


def test_single_blas_thread_sets_and_restores_the_calling_threads_openblas_threads():
    setters = _local_thread_setters()
    if not setters:
        pytest.skip("no OpenBLAS with openblas_set_num_threads_local (>= 0.3.27) loaded")
    setter = setters[0]
    before = setter(3)  # the setter answers the previous value
    with single_blas_thread():
        assert setter(1) == 1
    assert setter(before) == 3
    assert all(isinstance(s, ctypes._CFuncPtr) for s in setters)
