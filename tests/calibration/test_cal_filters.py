import time

import numpy as np
import pytest

from calibration.errors import CalibrationError
from calibration.filters import (
    MINI45_NOISE_STD,
    GenericWrenchKalman,
    LowPassWrenchFilter,
    SteadyStateWrenchKalman,
)

SIGMA = np.array(MINI45_NOISE_STD)
CONSTANT = np.array([3.0, -1.0, 20.0, 0.1, -0.05, 0.02])


def _run(filt, samples):
    return np.array([filt.step(z) for z in samples])


def _noisy_constant(count, seed=0):
    return CONSTANT + np.random.default_rng(seed).normal(0.0, SIGMA, size=(count, 6))


def test_kalman_reduces_noise_variance_on_a_constant():
    samples = _noisy_constant(6000)
    out = _run(SteadyStateWrenchKalman(), samples)[500:]
    variance_ratio = samples[500:].var(axis=0) / out.var(axis=0)
    assert np.all(variance_ratio > 5.0), variance_ratio
    # Unbiased: the mean error is within a few standard errors (filtered samples ~50 apart are independent).
    assert np.all(np.abs(out.mean(axis=0) - CONSTANT) < 4 * SIGMA / np.sqrt(len(out) / 50))


def test_kalman_follows_a_step_within_40_ms():
    samples = np.zeros((200, 6))
    samples[1:] = [10.0, -10.0, 50.0, 1.0, -1.0, 0.5]
    out = _run(SteadyStateWrenchKalman(dt_s=0.001, bandwidth_hz=20.0), samples)
    relative = out[1:] / samples[1] - 1.0
    # Documented: 90 % rise within ~8 ms, within 5 % from ~35 ms on.
    assert np.all(relative[10] > -0.1)
    assert np.all(np.abs(relative[40:]) < 0.05)
    assert np.all(relative[:5] < -0.2)  # not an all-pass


def test_kalman_rate_estimate_tracks_a_ramp():
    t = np.arange(400) * 0.001
    slope = np.array([100.0, 0, -50.0, 1.0, 0, 0])  # N/s and N*m/s
    filt = SteadyStateWrenchKalman()
    _run(filt, t[:, None] * slope)
    np.testing.assert_allclose(filt.rate, slope, atol=1e-6)


def test_steady_state_form_matches_filterpy_generic_filter():
    samples = _noisy_constant(500, seed=3)
    samples[250:, 2] += 15.0
    steady, generic = SteadyStateWrenchKalman(), GenericWrenchKalman()
    np.testing.assert_allclose(_run(steady, samples), _run(generic, samples), atol=1e-9)
    np.testing.assert_allclose(steady.rate, generic.rate, atol=1e-6)


def test_lowpass_matches_first_order_closed_form():
    dt, fc = 0.001, 20.0
    filt = LowPassWrenchFilter(dt_s=dt, cutoff_hz=fc)
    samples = np.zeros((101, 6))
    samples[1:] = 1.0
    out = _run(filt, samples)
    n = np.arange(101)
    expected = 1.0 - (1.0 - filt.alpha) ** n
    np.testing.assert_allclose(out[:, 0], expected, atol=1e-12)
    # After one time constant 1/(2 pi fc) the response is 1 - 1/e.
    tau_steps = round(1.0 / (2 * np.pi * fc * dt))
    assert out[tau_steps, 0] == pytest.approx(1.0 - np.exp(-tau_steps * 2 * np.pi * fc * dt), rel=1e-12)


def test_lowpass_reduces_noise_variance():
    samples = _noisy_constant(6000)
    out = _run(LowPassWrenchFilter(cutoff_hz=20.0), samples)[500:]
    # White noise through y += a (z - y): variance ratio (2 - a) / a.
    alpha = LowPassWrenchFilter(cutoff_hz=20.0).alpha
    np.testing.assert_allclose(samples[500:].var(axis=0) / out.var(axis=0), (2 - alpha) / alpha, rtol=0.15)


@pytest.mark.parametrize("make", [SteadyStateWrenchKalman, GenericWrenchKalman, LowPassWrenchFilter])
def test_reset_restarts_from_the_next_sample(make):
    filt = make()
    _run(filt, _noisy_constant(50))
    filt.reset()
    np.testing.assert_array_equal(filt.step(np.ones(6)), np.ones(6))


def test_bad_settings_and_samples_are_refused():
    with pytest.raises(CalibrationError, match="Nyquist"):
        SteadyStateWrenchKalman(dt_s=0.001, bandwidth_hz=600.0)
    with pytest.raises(CalibrationError, match="positive"):
        LowPassWrenchFilter(dt_s=0.0)
    with pytest.raises(CalibrationError, match="6 positive"):
        SteadyStateWrenchKalman(measurement_std=[0.02] * 5)
    with pytest.raises(CalibrationError, match="6 elements"):
        SteadyStateWrenchKalman().step([1.0, 2.0])


def test_per_step_cost_fits_a_1khz_cycle():
    samples = _noisy_constant(2000)
    costs = {}
    for make in (SteadyStateWrenchKalman, GenericWrenchKalman, LowPassWrenchFilter):
        filt = make()
        filt.step(samples[0])
        start = time.perf_counter()
        for z in samples:
            filt.step(z)
        costs[make.__name__] = (time.perf_counter() - start) / len(samples) * 1e6
    print("\nper-step cost (us): " + ", ".join(f"{k} {v:.1f}" for k, v in costs.items()))
    # Generous bound (shared 2-core machine): a tenth of the 1 ms cycle.
    assert costs["SteadyStateWrenchKalman"] < 100.0
    assert costs["LowPassWrenchFilter"] < 100.0
