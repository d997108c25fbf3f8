import json

import numpy as np
import pytest

from appliance.learning import LearningError
from appliance.learning.gpdmp import GPDMP, TaskNormaliser, fit_gpdmp, polynomial_features
from appliance.learning.transfer import transfer_coefficients, transfer_gpdmp


def test_gpdmp_recovers_polynomial_in_raw_units_per_block():
    lengths = np.array([29.0, 33.0, 37.0, 40.0, 43.0])
    x = (lengths - 36.0) / 7.0
    block_a = np.column_stack([1 + 2 * x - 3 * x ** 2, -x ** 2])  # quadratic
    block_b = np.column_stack([np.full(5, 4.0)] * 3)               # constant
    model = fit_gpdmp(lengths, np.hstack([block_a, block_b]), orders=[3, 1], blocks=[2, 3])
    assert np.allclose(model.normaliser.centre, 36.0) and np.allclose(model.normaliser.scale, 7.0)
    new = 31.5
    xn = (new - 36.0) / 7.0
    assert np.allclose(model.predict(new), [1 + 2 * xn - 3 * xn ** 2, -xn ** 2, 4, 4, 4])
    assert model.predict(lengths).shape == (5, 5)
    again = GPDMP.from_dict(json.loads(json.dumps(model.to_dict())))
    assert np.allclose(again.predict(new), model.predict(new))
    with pytest.raises(LearningError, match="needs at least 4 samples"):
        fit_gpdmp(lengths[:3], block_a[:3], orders=4)


def test_vector_task_parameters_use_total_degree_monomials():
    rng = np.random.default_rng(0)
    params = rng.uniform(0, 10, (8, 2))
    norm = TaskNormaliser.fit(params)
    x = norm(params)
    truth = 1 + 2 * x[:, 0] - x[:, 1] + 0.5 * x[:, 0] * x[:, 1] + x[:, 1] ** 2
    model = fit_gpdmp(params, truth[:, None], orders=3)
    assert polynomial_features(x, 3).shape[1] == 6
    assert model.predict(params[0]).shape == (1,)
    assert np.allclose(model.predict(params)[:, 0], truth)


def source_and_target(offset):
    """Source: a cubic in l; target: the same plus a constant offset."""
    grid = np.linspace(10.0, 20.0, 11)
    x = (grid - 15.0) / 5.0
    v_true = np.array([[1.0, -2.0], [0.5, 1.0], [-1.0, 0.3], [0.8, -0.6]])
    source_w = polynomial_features(x[:, None], 4) @ v_true
    source = fit_gpdmp(grid, source_w, orders=4)
    return grid, source, source_w + offset


def test_transfer_reproduces_every_target_sample_exactly():
    grid, source, target_w = source_and_target(np.array([0.7, -0.4]))
    rng = np.random.default_rng(4)
    for k_t in (1, 2, 3):
        picked = rng.choice(len(grid), k_t, replace=False)
        noisy = target_w[picked] + rng.normal(0, 0.2, (k_t, 2))
        model = transfer_gpdmp(source, grid[picked], noisy, c_y=5.0)
        assert np.allclose(model.predict(grid[picked]), noisy, atol=1e-10)


def test_error_away_from_one_target_sample_shrinks_as_c_y_grows():
    grid, source, target_w = source_and_target(np.array([0.7, -0.4]))
    errors = []
    for c_y in (1.0, 2.0, 10.0, 100.0):
        model = transfer_gpdmp(source, grid[[3]], target_w[[3]], c_y=c_y)
        errors.append(np.abs(model.predict(grid) - target_w).max())
    assert np.all(np.diff(errors) < 0), errors
    assert errors[-1] < 0.05 * errors[0]


def test_with_as_many_target_samples_as_source_order_it_is_target_only_least_squares():
    grid, source, target_w = source_and_target(np.array([0.7, -0.4]))
    picked = [0, 4, 7, 10]
    noisy = target_w[picked] + np.random.default_rng(5).normal(0, 0.3, (4, 2))
    model = transfer_gpdmp(source, grid[picked], noisy, c_y=10.0)
    target_only = fit_gpdmp(grid[picked], noisy, orders=4, normaliser=source.normaliser)
    assert np.allclose(model.coefficients[0], target_only.coefficients[0])
    with pytest.raises(LearningError, match="shapes do not fit"):
        transfer_coefficients(np.zeros((3, 2)), np.zeros((1, 2)), np.zeros((1, 2)))


def test_incremental_transfer_needs_one_target_sample_for_an_offset_environment():
    from appliance.learning.tasks import PolynomialSkillTask
    from appliance.learning.transfer import incremental_transfer
    coefficients = np.array([[0.0, 0.0, 0.0], [1.0, 0.5, -0.5], [0.4, -0.3, 0.2]])
    simulation = PolynomialSkillTask(coefficients, centre=5.0, scale=5.0, tolerance=0.3)
    real = PolynomialSkillTask(coefficients, centre=5.0, scale=5.0, tolerance=0.3,
                               offset=np.array([0.5, -0.3, 0.4]))
    grid = np.arange(0.0, 11.0)
    source = fit_gpdmp(grid, np.stack([simulation.ideal_weights(l) for l in grid]), orders=3)
    from appliance.learning.incremental import generalisation_capability
    direct = generalisation_capability(source.predict, real, grid).capability
    walk = [5.0, 6.0, 4.0, 7.0, 3.0, 8.0, 2.0, 9.0, 1.0, 10.0, 0.0]
    result = incremental_transfer(source, real, walk, 0.05 * np.eye(3), c_y=10.0, max_rollouts=300,
                                  grid=grid, target_capability=11.0, n_replications=1)
    assert direct == 0.0
    assert len(result.database) == 1
    assert result.steps[-1].capability == pytest.approx(11.0)
