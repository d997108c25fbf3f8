import numpy as np
import pytest

from calibration.errors import CalibrationError
from calibration.tare import average_window, retare_tool_load
from calibration.tool_load import fit_tool_load


def test_window_mean_and_sample_std():
    samples = np.array([[1.0, 2, 3, 4, 5, 6], [3.0, 2, 3, 4, 5, 8]])
    avg = average_window(samples)
    np.testing.assert_array_equal(avg.mean, [2, 2, 3, 4, 5, 7])
    np.testing.assert_allclose(avg.std, [np.sqrt(2), 0, 0, 0, 0, np.sqrt(2)])
    np.testing.assert_allclose(avg.std_of_mean, avg.std / np.sqrt(2))
    assert avg.count == 2


@pytest.mark.parametrize(
    "samples, message",
    [(np.zeros((5, 3)), "shape"), (np.zeros((1, 6)), "at least 2"), (np.full((4, 6), np.nan), "NaN")],
)
def test_bad_windows_are_refused(samples, message):
    with pytest.raises(CalibrationError, match=message):
        average_window(samples)


def test_minimum_window_length_is_enforced():
    with pytest.raises(CalibrationError, match="at least 100"):
        average_window(np.zeros((50, 6)), min_samples=100)


def test_retare_absorbs_bias_drift_and_keeps_the_tool(wrist):
    rng = np.random.default_rng(2)
    poses = wrist.random_rotations(6, rng)
    load = fit_tool_load(poses, np.array([wrist.true_wrench(R) for R in poses]))
    drift = np.array([0.3, -0.2, 0.4, 0.01, 0.0, -0.02])
    R_session = wrist.random_rotations(1, rng)[0]
    window = average_window(wrist.noisy_samples(R_session, 500, rng) + drift)
    retared = retare_tool_load(load, window.mean, R_session)
    assert retared.mass_kg == load.mass_kg
    np.testing.assert_array_equal(retared.com_sensor_m, load.com_sensor_m)
    np.testing.assert_allclose(retared.force_bias_n, load.force_bias_n + drift[:3], atol=0.01)
    np.testing.assert_allclose(retared.torque_bias_nm, load.torque_bias_nm + drift[3:], atol=1e-4)
    R_other = wrist.random_rotations(1, rng)[0]
    np.testing.assert_allclose(retared.static_wrench(R_other), wrist.true_wrench(R_other) + drift, atol=0.01)
