import json

import numpy as np
import pytest

from appliance.learning import LearningError
from appliance.learning.dmp import fit_dmp
from appliance.learning.exploration import (Exploration, GeometricSchedule,
                                            InverseSquaredReturnSchedule, diagonal_covariance,
                                            second_difference_matrix, structured_covariance,
                                            structured_precision)

from .demos import planing_stroke


def test_second_difference_matrix_rows():
    expected = np.array([[1, 0, 0], [-2, 1, 0], [1, -2, 1], [0, 1, -2], [0, 0, 1]], dtype=float)
    assert np.array_equal(second_difference_matrix(3), expected)
    assert np.array_equal(structured_precision(3), expected.T @ expected)


def test_diagonal_covariance_is_alpha_times_weight_variance():
    w = np.array([1.0, 3.0, 5.0, 7.0])
    assert np.allclose(diagonal_covariance(w, 0.4), 0.4 * 5.0 * np.eye(4))


def test_noise_only_on_explored_dimensions_and_seeded():
    a = Exploration.structured(3, 8, explored=[2], gamma=2.0, seed=5)
    b = Exploration.structured(3, 8, explored=[2], gamma=2.0, seed=5)
    noise = a.sample(4000)
    assert np.array_equal(noise, b.sample(4000))
    assert np.all(noise[:, :2] == 0)
    empirical = np.cov(noise[:, 2].T)
    assert np.allclose(empirical, structured_covariance(8, 2.0), atol=0.15)


def test_structured_noise_gives_smaller_accelerations_than_diagonal_of_same_variance():
    t, y = planing_stroke()
    dmp = fit_dmp(t, y, 14)
    n = dmp.n_kernels
    structured = structured_covariance(n, 1.0)
    variance = np.trace(structured) / n  # same mean per-weight variance for both
    diag = Exploration(2, n, {1: variance * np.eye(n)}, seed=1)
    smooth = Exploration(2, n, {1: structured}, seed=1)
    dt = t[1] - t[0]
    nominal = dmp.rollout(dt).accelerations[:, 1]

    def mean_square_extra_acceleration(exploration):
        weights = dmp.weights + 200.0 * exploration.sample(200)
        rolled = dmp.rollout(dt, weights=weights).accelerations[:, :, 1]
        return np.mean((rolled - nominal) ** 2)

    ratio = mean_square_extra_acceleration(smooth) / mean_square_extra_acceleration(diag)
    assert ratio < 0.5, ratio


def test_schedules_and_state_round_trip():
    assert GeometricSchedule(2.0, 0.5).factor(3, None) == pytest.approx(0.25)
    thesis = InverseSquaredReturnSchedule(scale=1.0, floor=1e-3, ceiling=10.0)
    assert thesis.factor(1, np.array([1.0, 2.0])) == pytest.approx(0.2)
    exploration = Exploration.structured(2, 5, [0, 1], 1.0, schedule=GeometricSchedule(1.0, 0.8), seed=9)
    exploration.sample(3)
    exploration.advance([1.0, 2.0])
    restored = Exploration.from_dict(json.loads(json.dumps(exploration.to_dict())))
    assert restored.current_factor() == pytest.approx(0.8)
    assert np.array_equal(restored.sample(2), exploration.sample(2))


def test_bad_covariances_are_rejected():
    with pytest.raises(LearningError, match="positive semi-definite"):
        Exploration(1, 2, {0: np.array([[1.0, 0.0], [0.0, -1.0]])})
    with pytest.raises(LearningError, match="outside"):
        Exploration(1, 2, {3: np.eye(2)})
    with pytest.raises(LearningError, match="must be"):
        Exploration(1, 2, {0: np.eye(3)})
