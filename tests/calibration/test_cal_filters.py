import numpy as np
import pytest

from calibration.errors import CalibrationError
from calibration.filters import (
    MINI45_NOISE_STD,
    GenericWrenchKalman,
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


@pytest.mark.parametrize("make", [SteadyStateWrenchKalman, GenericWrenchKalman])
def test_reset_restarts_from_the_next_sample(make):
    filt = make()
    _run(filt, _noisy_constant(50))
    filt.reset()
    np.testing.assert_array_equal(filt.step(np.ones(6)), np.ones(6))


def test_bad_settings_and_samples_are_refused():
    with pytest.raises(CalibrationError, match="Nyquist"):
        SteadyStateWrenchKalman(dt_s=0.001, bandwidth_hz=600.0)
    with pytest.raises(CalibrationError, match="positive"):
        SteadyStateWrenchKalman(dt_s=0.0)
    with pytest.raises(CalibrationError, match="6 positive"):
        SteadyStateWrenchKalman(measurement_std=[0.02] * 5)
    with pytest.raises(CalibrationError, match="6 elements"):
        SteadyStateWrenchKalman().step([1.0, 2.0])


def test_batch_of_cycles_equals_step_by_step():
    samples = _noisy_constant(700, seed=5)
    samples[300:, :3] += [5.0, -3.0, 20.0]
    valid = np.ones(700, dtype=bool)
    batch = SteadyStateWrenchKalman()
    out = np.concatenate([batch.filter_cycles(samples[a:b], valid[a:b]) for a, b in ((0, 1), (1, 250), (250, 700))])
    np.testing.assert_allclose(out, _run(SteadyStateWrenchKalman(), samples), atol=1e-12)


def test_cycles_without_a_sample_predict_and_stay_near_the_exact_filter():
    # One F/T sample in ten missing (a CAN reply late for its cycle) and one lost FRI datagram (a step of 2).
    rng = np.random.default_rng(9)
    t = np.arange(3000) * 0.001
    truth = np.outer(np.sin(2 * np.pi * 1.5 * t), [30.0, -10.0, 60.0, 1.0, 0.5, -0.2])
    samples = truth + rng.normal(0.0, SIGMA, size=truth.shape)
    valid = np.arange(3000) % 10 != 9
    steps = np.ones(3000)
    steps[1500] = 2.0
    steady = SteadyStateWrenchKalman().filter_cycles(samples, valid, steps)
    exact = GenericWrenchKalman()
    reference = []
    for z, ok, step in zip(samples, valid, steps):
        for _ in range(int(step) - 1):
            exact.predict()
        reference.append(exact.step(z) if ok else exact.predict())
    reference = np.array(reference)
    rms_steady = np.sqrt(np.mean((steady - truth)[100:] ** 2, axis=0))
    rms_exact = np.sqrt(np.mean((reference - truth)[100:] ** 2, axis=0))
    print("\nrms error / sigma, steady-state vs exact:", rms_steady / SIGMA, rms_exact / SIGMA)
    assert np.all(rms_steady < 1.1 * rms_exact)  # the constant gain costs under 10 % of accuracy (measured ~6 %)
    assert np.all(np.abs(steady - reference)[100:].max(axis=0) < 2.5 * SIGMA)
    # Rows before the first sample have no estimate.
    first = SteadyStateWrenchKalman().filter_cycles(samples[:3], np.array([False, True, True]))
    assert np.all(np.isnan(first[0])) and np.all(np.isfinite(first[1:]))
