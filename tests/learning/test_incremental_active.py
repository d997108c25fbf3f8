import json

import numpy as np
import pytest
from scipy.stats import mannwhitneyu

from appliance.learning import LearningError
from appliance.learning.active import (LearningRateModel, RewardModel, active_incremental_learning,
                                       eisp_scores, fit_learning_rate_model)
from appliance.learning.empirical_bayes import structured_prior_scale
from appliance.learning.incremental import (IncrementalLearner, SkillDatabase,
                                            generalisation_capability, power_search)
from appliance.learning.stats import mann_whitney_less, policy_report
from appliance.learning.tasks import PolynomialSkillTask

LINEAR = np.array([[0.0] * 6, [1.0, 0.8, 0.6, 0.4, 0.2, 0.1]])


def linear_task():
    return PolynomialSkillTask(LINEAR, centre=5.0, scale=5.0, width=1.0, tolerance=0.3)


def learner(task, seed=0, replace_within=None):
    database = SkillDatabase()
    database.add(5.0, task.ideal_weights(5.0))
    return IncrementalLearner(task, database, structured_prior_scale(6, 1, 0.3), max_rollouts=200,
                              replace_within=replace_within, seed=seed)


def test_database_keeps_most_recent_sample_per_region_and_round_trips():
    db = SkillDatabase()
    db.add(1.0, [1, 2])
    db.add(5.0, [3, 4])
    db.add(1.2, [5, 6], replace_within=0.5)
    params, weights = db.arrays()
    assert params.ravel().tolist() == [5.0, 1.2]
    assert weights.tolist() == [[3, 4], [5, 6]]
    assert SkillDatabase.from_dict(json.loads(json.dumps(db.to_dict()))).arrays()[1].tolist() == weights.tolist()
    with pytest.raises(LearningError, match="2 entries"):
        db.add(2.0, [1, 2, 3])


def test_incremental_learning_widens_generalisation_to_the_whole_range():
    task = linear_task()
    model = learner(task)
    grid = np.arange(0.0, 11.0)
    before = generalisation_capability(model.predict, task, grid)
    assert before.capability < 5
    for parameter in (8.0, 2.0, 10.0, 0.0):
        report = model.learn(parameter)
        assert report.predicted_success or report.search_success
    after = generalisation_capability(model.predict, task, grid)
    assert after.capability == pytest.approx(11.0)
    assert after.longest_run == pytest.approx(11.0)
    assert model.model.orders == (2,)  # the linear truth is recovered by model selection


def test_power_search_returns_the_initial_policy_when_it_already_succeeds():
    task = linear_task()
    result = power_search(task, 5.0, task.ideal_weights(5.0), 0.1 * np.eye(6), max_rollouts=10)
    assert result.success and result.rollouts == 1


def test_learning_rate_model_fit_and_inverse():
    truth = LearningRateModel(a=-0.3, b=1.0, c=0.9)
    fitted = fit_learning_rate_model(truth(np.arange(20)))
    assert (fitted.a, fitted.b, fitted.c) == pytest.approx((-0.3, 1.0, 0.9), rel=1e-4)
    assert truth.inverse(truth(7.5)) == pytest.approx(7.5)
    assert np.isinf(truth.inverse(0.95))
    assert truth(10) > truth(2)  # rises toward c


def test_eisp_prefers_a_central_low_reward_candidate():
    grid = np.arange(0.0, 11.0)
    rate = LearningRateModel(a=-0.3, b=0.0, c=1.0)
    rewards = np.zeros(11)
    rewards[5] = 0.99  # already learned
    scores = eisp_scores(grid, rewards, rate, delta=2, c_d=-0.1)
    gain = rate(2.0) - 0.0
    expected_4 = np.mean(gain * np.exp(-0.1 * (grid - 4.0) ** 2))
    assert scores[4] == pytest.approx(expected_4)
    assert int(np.argmax(scores)) in (4, 6)
    assert scores[5] < scores[4] and scores[0] < scores[4]


def test_reward_model_interpolates_its_data():
    grid = np.arange(0.0, 11.0)
    rewards = np.exp(-0.1 * (grid - 4) ** 2)
    model = RewardModel(length_scale=2.0, noise=1e-8).fit(grid, rewards)
    assert np.allclose(model.predict(grid), rewards, atol=1e-5)


def test_active_loop_runs_and_records_progress():
    task = linear_task()
    model = learner(task, replace_within=0.5)
    history = active_incremental_learning(model, task, np.arange(0.0, 11.0),
                                          LearningRateModel(-0.15, 0.0, 1.0), n_iterations=3,
                                          delta=2, rollouts_per_update=10)
    assert len(history) == 3
    assert history[-1].total_rollouts == 3 * 21
    assert all(0.0 <= step.success_fraction <= 1.0 for step in history)
    with pytest.raises(LearningError, match="selection"):
        active_incremental_learning(model, task, np.arange(0.0, 11.0), LearningRateModel(-0.1, 0, 1), 1,
                                    selection="greedy")


def test_mann_whitney_one_sided_and_table_report():
    low, high = [0.21, 0.25, 0.22, 0.30, 0.27], [0.31, 0.35, 0.29, 0.40, 0.38]
    p = mann_whitney_less(low, high)
    assert p == pytest.approx(mannwhitneyu(low, high, alternative="less").pvalue)
    assert p < 0.05 < mann_whitney_less(high, low)
    report = policy_report("board B", {"IP": low, "UP1": high, "UP2": high})
    assert [(c.first, c.second) for c in report.comparisons] == [("IP", "UP1"), ("IP", "UP2"), ("UP1", "UP2")]
    assert report.means["IP"] == pytest.approx(np.mean(low))
    assert report.comparisons[0].significant == (p < 0.01)
    assert "p(IP<UP1)=" in report.format()
    with pytest.raises(LearningError, match="unknown policy"):
        policy_report("x", {"IP": low, "UP1": high}, [("IP", "UP9")])
