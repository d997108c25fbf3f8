"""Exploration samples a motion check refuses are drawn again before they are spent
(AdmissibleDraws): the same rule for PoWER's samples and CMA-ES's candidates."""
import numpy as np
import pytest

from appliance.learning import AdmissibleDraws, CMABaseline, LearningError, Outcome, PoWER, power_search
from appliance.learning.exploration import Exploration


def first_weight_positive(weights) -> bool:
    """A stand-in limit check: about half of the samples around zero are refused."""
    return float(np.ravel(weights)[0]) > 0.0


class CheckedTask:
    """A task whose rollouts must never get a refused motion; reward grows towards w = 1."""

    exploration_draws: AdmissibleDraws

    def __init__(self, max_redraws=20):
        self.exploration_draws = AdmissibleDraws(first_weight_positive, max_redraws)
        self.run = []

    def rollout(self, weights, task_parameter) -> Outcome:
        self.run.append(np.array(weights, dtype=float))
        return Outcome(float(np.exp(-np.sum((np.ravel(weights) - 1.0) ** 2))), False)


def power(seed=3, max_redraws=20):
    exploration = Exploration.joint(np.eye(4), 2, 2, seed=seed)
    draws = AdmissibleDraws(first_weight_positive, max_redraws)
    return PoWER(np.zeros((2, 2)), exploration, n_best=5, draws=draws), draws


def test_power_hands_out_only_samples_the_check_admits_and_counts_every_draw():
    optimiser, draws = power()
    spent = []
    for _ in range(40):
        rollout = optimiser.ask()
        spent.append(rollout.weights)
        optimiser.tell(rollout, 0.5)
    assert all(first_weight_positive(w) for w in spent)
    assert draws.spent == 40 and draws.spent_refused == 0
    assert draws.redrawn > 5                                  # about half the draws were refused and redrawn
    assert draws.drawn == draws.spent + draws.redrawn
    assert draws.to_dict()["executed"] == 40


def test_redraws_are_bounded_and_an_exhausted_sample_is_spent_refused():
    exploration = Exploration.joint(np.eye(2), 1, 2, seed=0)
    calls = []
    draws = AdmissibleDraws(lambda w: calls.append(w.copy()) and False, max_redraws=3)   # refuses everything
    optimiser = PoWER(np.zeros((1, 2)), exploration, draws=draws)
    rollout = optimiser.ask()
    assert len(calls) == 4 and draws.drawn == 4 and draws.redrawn == 3
    assert draws.spent == 1 and draws.spent_refused == 1 and draws.to_dict()["executed"] == 0
    np.testing.assert_array_equal(rollout.weights, calls[-1])   # the last draw, refused, goes to the task
    with pytest.raises(LearningError):
        AdmissibleDraws(first_weight_positive, max_redraws=-1)


def test_redraws_are_deterministic_given_the_seed():
    runs = []
    for _ in range(2):
        optimiser, draws = power(seed=11)
        weights = []
        for k in range(15):
            rollout = optimiser.ask()
            weights.append(rollout.weights)
            optimiser.tell(rollout, 0.1 * k)
        runs.append((np.stack(weights), draws.to_dict()))
    np.testing.assert_array_equal(runs[0][0], runs[1][0])
    assert runs[0][1] == runs[1][1]
    other, _ = power(seed=12)
    assert not np.array_equal(other.ask().weights, runs[0][0][0])


def test_without_a_check_power_draws_as_before():
    plain = PoWER(np.zeros((2, 2)), Exploration.joint(np.eye(4), 2, 2, seed=5))
    everything = AdmissibleDraws(lambda w: True)
    checked = PoWER(np.zeros((2, 2)), Exploration.joint(np.eye(4), 2, 2, seed=5), draws=everything)
    np.testing.assert_array_equal(plain.ask().weights, checked.ask().weights)
    assert everything.redrawn == 0


def test_power_search_never_runs_a_refused_sample_of_the_tasks_check():
    task = CheckedTask()
    result = power_search(task, 0.0, np.zeros(4), 0.5 * np.eye(4), 30, weights_shape=(2, 2), seed=2,
                          initial_return=0.1)
    assert result.rollouts == 30 and len(task.run) == 30
    assert all(first_weight_positive(w) for w in task.run)
    draws = task.exploration_draws
    assert draws.spent == 30 and draws.redrawn > 0 and draws.drawn == 30 + draws.redrawn


def test_cma_replaces_refused_candidates_from_the_same_generation():
    def generations(seed):
        draws = AdmissibleDraws(first_weight_positive)
        strategy = CMABaseline(np.zeros((2, 3)), explored=[0, 1], sigma0=1.0, popsize=6, seed=seed)
        seen = []
        for _ in range(4):
            candidates = strategy.ask(draws)
            assert candidates.shape == (6, 2, 3)
            seen.append(candidates)
            strategy.tell([float(np.sum((c - 1.0) ** 2)) for c in candidates])
        return np.stack(seen), draws

    seen, draws = generations(4)
    assert all(first_weight_positive(c) for generation in seen for c in generation)
    assert draws.spent == 24 and draws.redrawn > 0 and draws.drawn == 24 + draws.redrawn
    again, again_draws = generations(4)
    np.testing.assert_array_equal(seen, again)
    assert again_draws.to_dict() == draws.to_dict()
