import numpy as np
import pytest

from appliance.learning import LearningError
from appliance.learning.empirical_bayes import structured_prior_scale
from appliance.learning.gpdmp import TaskNormaliser, fit_gpdmp, polynomial_features
from appliance.learning.incremental import IncrementalLearner, SkillDatabase
from appliance.learning.model_selection import (DEFAULT_CRITERION, fit_selected_gpdmp,
                                                leave_one_out_error, order_scores, select_order,
                                                select_orders)
from appliance.learning.order_study import RANGE_CM, run_cell, synthetic_database
from appliance.learning.tasks import PolynomialSkillTask


def noisy_block(seed, k, order, noise=0.02, n_w=20, lengths=None):
    rng = np.random.default_rng(seed)
    lengths = np.sort(rng.uniform(29, 43, k)) if lengths is None else lengths
    x = TaskNormaliser.fit(lengths)(lengths)
    v = rng.normal(size=(order, n_w))
    return lengths, polynomial_features(x, order) @ v + noise * rng.normal(size=(k, n_w))


def test_bm_is_eq_5_16_as_printed():
    lengths, w = noisy_block(0, 6, 2)
    x = (lengths - (lengths.max() + lengths.min()) / 2) / ((lengths.max() - lengths.min()) / 2)
    linear = np.column_stack([np.ones(6), x])
    r_linear = w - linear @ np.linalg.lstsq(linear, w, rcond=None)[0]
    s = np.linalg.eigvalsh(r_linear.T @ r_linear / 6).max()   # ML covariance: divide by K
    expected = {}
    for j in range(1, 7):
        phi = np.vander(x, j, increasing=True)
        r = w - phi @ np.linalg.lstsq(phi, w, rcond=None)[0]
        expected[j] = np.trace(r.T @ r / s) + j * np.log(6)
    scores = order_scores(lengths, w, "bm")
    assert scores.keys() == expected.keys()
    for j in expected:
        assert scores[j] == pytest.approx(expected[j], rel=1e-8, abs=1e-8)


@pytest.mark.parametrize("k", [5, 8, 12])
def test_bm_climbs_to_the_interpolating_polynomial_on_a_constant_plus_noise_block(k):
    """The trap of LEARNING.md 6: the default finds the constant, the thesis' B_M picks J = K."""
    bm, default = [], []
    for seed in range(10):
        lengths, w = noisy_block(seed, k, order=1)
        bm.append(select_order(lengths, w, "bm"))
        default.append(select_order(lengths, w))
    assert bm.count(k) >= 9, bm
    assert default == [1] * 10


def test_leave_one_out_closed_form_equals_refitting_without_each_sample():
    lengths, w = noisy_block(3, 7, 3, noise=0.3)
    lengths = np.append(lengths, lengths[2])                    # a duplicated task parameter
    w = np.vstack([w, w[2] + 0.1])
    x = TaskNormaliser.fit(lengths)(lengths)
    for order in (1, 2, 3, 5):
        errors = []
        for held_out in range(len(lengths)):
            keep = np.arange(len(lengths)) != held_out
            phi = polynomial_features(x[keep], order)
            v = np.linalg.lstsq(phi, w[keep], rcond=None)[0]
            errors.append(np.sum((polynomial_features(x[[held_out]], order) @ v - w[held_out]) ** 2))
        assert leave_one_out_error(x, w, order) == pytest.approx(np.mean(errors), rel=1e-8)


def test_leave_one_out_is_infinite_where_a_left_out_fit_is_undetermined():
    x = np.array([[-1.0], [-1.0], [0.0], [1.0]])
    w = np.arange(8.0).reshape(4, 2) ** 2
    assert np.isfinite(leave_one_out_error(x, w, 2))
    assert leave_one_out_error(x, w, 3) == np.inf    # without x = 0: two distinct points left
    assert leave_one_out_error(x, w, 4) == np.inf    # more terms than K - 1
    assert select_order(np.array([3.0]), np.ones((1, 5))) == 1   # one sample: nothing to score


def test_orders_are_chosen_per_block():
    lengths, quadratic = noisy_block(1, 6, 3)
    _, constant = noisy_block(2, 6, 1, lengths=lengths)
    _, linear = noisy_block(4, 6, 2, lengths=lengths)
    weights = np.hstack([quadratic, constant, linear])
    assert select_orders(lengths, weights, blocks=[20, 20, 20]) == (3, 1, 2)
    model = fit_selected_gpdmp(lengths, weights, blocks=[20, 20, 20])
    assert model.orders == (3, 1, 2)
    assert np.abs(model.predict(lengths) - weights).max() < 0.1


def test_synthetic_database_has_the_orders_it_claims():
    db = synthetic_database(8, 0.0, np.random.default_rng(0))
    assert db.orders == (1, 2, 3, 4) and db.weights.shape == (8, 80)
    assert np.all(np.diff(db.parameters) > 0) and RANGE_CM[0] <= db.parameters.min()
    grid = np.linspace(*RANGE_CM, 30)
    truth = db.truth(grid)
    assert np.allclose(np.sqrt(np.mean(truth.reshape(30, 4, 20) ** 2, axis=(0, 2))), db.signal_rms, rtol=0.1)
    for b, order in enumerate(db.orders):
        part = slice(20 * b, 20 * (b + 1))
        exact = fit_gpdmp(db.parameters, db.weights[:, part], order)
        assert np.allclose(exact.predict(grid), truth[:, part], atol=1e-9)
        if order > 1:   # one order fewer cannot fit it
            lower = fit_gpdmp(db.parameters, db.weights[:, part], order - 1)
            assert np.abs(lower.predict(grid) - truth[:, part]).max() > 0.1


@pytest.mark.parametrize("k, noise", [(5, 0.03), (12, 0.05)])
def test_default_recovers_the_true_orders_where_bm_does_not(k, noise):
    cell = run_cell(k, noise, n_draws=15, criteria=("bm", "default"))
    assert cell.recovery("default") >= 0.95
    assert cell.recovery("bm") <= 0.5
    assert np.median(cell.errors["default"]) < np.median(cell.errors["bm"])


def test_default_criterion_is_used_by_the_incremental_learner():
    assert DEFAULT_CRITERION == "loo"
    task = PolynomialSkillTask(np.array([[0.0] * 4, [1.0, 0.5, 0.2, 0.1]]), centre=5.0, scale=5.0)
    database = SkillDatabase()
    database.add(5.0, task.ideal_weights(5.0))
    learner = IncrementalLearner(task, database, structured_prior_scale(4, 1, 0.3))
    assert learner.criterion == DEFAULT_CRITERION


def test_unknown_criterion_and_bad_weights_raise_learning_error():
    lengths, w = noisy_block(0, 4, 2)
    with pytest.raises(LearningError, match="criterion must be one of"):
        select_order(lengths, w, "cv")
    with pytest.raises(LearningError, match="NaN"):
        select_order(lengths, np.where(w > 0, np.nan, w))
    with pytest.raises(LearningError, match="max_order"):
        select_order(lengths, w, max_order=0)
