import json

import numpy as np
import pytest

from appliance.learning import LearningError
from appliance.learning.ask_tell import softmax_over_rollouts
from appliance.learning.dmp import fit_dmp
from appliance.learning.exploration import Exploration, structured_precision
from appliance.learning.pi2 import PI2, EpisodicPI2
from appliance.learning.power import PoWER
from appliance.learning.via_point_study import run_via_point_study

from .demos import planing_stroke


def small_dmp():
    t, y = planing_stroke(duration_s=1.0, n_samples=51)
    return fit_dmp(t, y, 6), t[1] - t[0]


def reference_pi2_update(opt: PI2, noise, terminal, steps):
    """Algorithm 1 with explicit M_j matrices and loops."""
    basis = opt.dmp.basis(opt.dt_s, n_steps=opt.n_steps)
    z = np.exp(-opt.dmp.alpha_z * np.arange(opt.n_steps) * opt.dt_s / opt.dmp.duration_s)
    centres = np.exp(-opt.dmp.alpha_z * np.linspace(0, 1, opt.dmp.n_kernels))
    widths = np.append(1 / (0.55 * np.diff(centres)) ** 2, 1 / (0.55 * np.diff(centres)[-1]) ** 2)
    psi = np.exp(-widths * (z[:, None] - centres) ** 2)
    r = opt.control_precision
    r_inv = np.linalg.inv(r)
    n_steps, k_count = basis.shape[0], len(terminal)
    w = opt.weights
    s = np.zeros((n_steps, k_count))
    m = [r_inv @ np.outer(g, g) / (g @ r_inv @ g) for g in basis]
    for k in range(k_count):
        for i in range(n_steps):
            total = terminal[k] + steps[k, i:].sum()
            for j in range(i, n_steps):
                for d in range(w.shape[0]):
                    v = w[d] + m[j] @ noise[k, d]
                    total += 0.5 * opt.control_cost_weight * v @ r @ v
            s[i, k] = total
    dw = np.zeros_like(w)
    numerator = np.zeros_like(w)
    denominator = np.zeros(w.shape[1])
    for i in range(n_steps):
        p = np.exp(-opt.c * (s[i] - s[i].min()) / (s[i].max() - s[i].min()))
        p /= p.sum()
        step = sum(p[k] * np.stack([m[i] @ noise[k, d] for d in range(w.shape[0])]) for k in range(k_count))
        numerator += (n_steps - i) * psi[i] * step
        denominator += (n_steps - i) * psi[i]
    return numerator / denominator


def test_pi2_update_matches_explicit_algorithm_1():
    dmp, dt = small_dmp()
    exploration = Exploration.structured(2, 6, [0, 1], 1.0, seed=2)
    opt = PI2(dmp, dt, exploration, n_rollouts=4, control_precision=structured_precision(6),
              control_cost_weight=1e-4)
    rng = np.random.default_rng(0)
    noise = exploration.sample(4)
    terminal = rng.uniform(0, 1, 4)
    steps = rng.uniform(0, 0.1, (4, opt.n_steps))
    expected = reference_pi2_update(opt, noise, terminal, steps)
    assert np.allclose(opt.compute_update(noise, terminal, steps), expected, rtol=1e-9, atol=1e-12)


def test_equal_costs_give_uniform_weights_and_unexplored_dimension_is_untouched():
    assert np.allclose(softmax_over_rollouts(np.full((3, 5), 2.0), 12.0), 0.2)
    dmp, dt = small_dmp()
    opt = PI2(dmp, dt, Exploration.structured(2, 6, [1], 1.0, seed=0), n_rollouts=5)
    opt.run_update(lambda w: (1.0, None))
    assert np.array_equal(opt.weights[0], dmp.weights[0])
    assert np.all(np.isfinite(opt.weights))
    assert not np.allclose(opt.weights[1], dmp.weights[1])


def test_pi2_ask_tell_resumes_from_stored_state_identically():
    dmp, dt = small_dmp()

    def cost(weights):
        return float(np.sum((weights[1] - 50.0) ** 2)), None

    def fresh():
        return PI2(dmp, dt, Exploration.structured(2, 6, [1], 100.0, seed=4), n_rollouts=4)

    straight = fresh()
    for _ in range(3):
        straight.run_update(cost)
    interrupted = fresh()
    told = 0
    while interrupted.update_index < 3 or interrupted.awaiting_evaluation:
        rollout = interrupted.ask()
        interrupted.tell(rollout, cost(rollout.weights)[0])
        told += 1
        if told % 3 == 0:  # the session stops and a new process resumes
            interrupted = PI2.from_dict(json.loads(json.dumps(interrupted.to_dict())))
    assert np.array_equal(interrupted.weights, straight.weights)
    assert interrupted.history == straight.history


def test_tell_rejects_a_stale_rollout():
    dmp, dt = small_dmp()
    opt = EpisodicPI2(dmp.weights, Exploration.structured(2, 6, [1], 1.0), n_rollouts=2,
                      evaluate_noiseless=False)
    first = opt.ask()
    opt.tell(first, 1.0)
    with pytest.raises(LearningError, match="not pending"):
        opt.tell(first, 1.0)


def test_episodic_pi2_moves_toward_the_best_rollout():
    weights = np.zeros((1, 4))
    exploration = Exploration(1, 4, {0: np.eye(4)}, seed=0)
    opt = EpisodicPI2(weights, exploration, n_rollouts=6, c=50.0, evaluate_noiseless=False)
    rollouts = opt.ask_batch()
    costs = [float(np.sum((r.weights - 1.0) ** 2)) for r in rollouts]
    noise = opt.noise.copy()
    for r, c in zip(rollouts, costs):
        opt.tell(r, c)
    p = np.exp(-50.0 * (np.array(costs) - min(costs)) / (max(costs) - min(costs)))
    assert np.allclose(opt.weights, np.einsum("k,kdn->dn", p / p.sum(), noise))


def test_a_baseline_better_than_every_exploration_keeps_the_policy_near():
    weights = np.zeros((1, 4))
    exploration = Exploration(1, 4, {0: np.eye(4)}, seed=0)
    opt = EpisodicPI2(weights, exploration, n_rollouts=2, c=12.0, evaluate_noiseless=False)
    opt.set_baseline_cost(0.0)
    opt = EpisodicPI2.from_dict(json.loads(json.dumps(opt.to_dict())))  # the baseline is state too
    rollouts = opt.ask_batch()
    noise = opt.noise.copy()
    opt.tell(rollouts[0], 1.0)
    opt.tell(rollouts[1], 2.0)
    # scaled costs (0.5, 1, 0) for (eps_1, eps_2, zero noise)
    p = np.exp(-12.0 * np.array([0.5, 1.0, 0.0]))
    p /= p.sum()
    assert np.allclose(opt.weights, p[0] * noise[0] + p[1] * noise[1])
    assert np.linalg.norm(opt.weights) < 0.01 * np.linalg.norm(noise[0])


def test_power_update_is_return_weighted_mean_of_best_rollouts():
    exploration = Exploration(1, 3, {0: np.eye(3)}, seed=1)
    opt = PoWER(np.zeros((1, 3)), exploration, n_best=2)
    returns = [0.1, 0.5, 0.3]
    ran = []
    for value in returns:
        before = opt.weights.copy()
        rollout = opt.ask()
        ran.append(rollout.weights)
        opt.tell(rollout, value)
    # memory after the third rollout: returns 0.5 (rollout 1) and 0.3 (rollout 2)
    expected = before + (0.5 * (ran[1] - before) + 0.3 * (ran[2] - before)) / 0.8
    assert np.allclose(opt.weights, expected)
    with pytest.raises(LearningError, match="non-negative"):
        opt.tell(opt.ask(), -0.1)
    restored = PoWER.from_dict(json.loads(json.dumps(opt.to_dict())))
    assert np.array_equal(restored.ask().weights, opt.ask().weights)


def test_power_per_step_rewards_weight_kernels_by_activation():
    exploration = Exploration(1, 2, {0: np.eye(2)}, seed=3)
    activations = np.array([[1.0, 0.0], [0.0, 1.0]])
    opt = PoWER(np.zeros((1, 2)), exploration, n_best=5, activations=activations)
    first = opt.ask()
    opt.tell(first, 0.0, step_rewards=[0.0, 1.0])
    # kernel 0 sees reward-to-go 1 at t0, kernel 1 sees 1 at t1: both move fully to rollout 1
    assert np.allclose(opt.weights, first.weights)


@pytest.mark.parametrize("method", ["pi2", "power"])
def test_via_point_cost_below_threshold_within_25_updates_over_10_seeds(method):
    result = run_via_point_study(method, seeds=range(10), n_updates=25)
    assert np.all(result.costs[:, 0] > 40.0)  # the imitated line misses the via point by 22 cm
    assert np.all(result.costs[:, -1] < 0.1), result.costs[:, -1]
    assert np.all(result.via_distances_m[:, -1] < 0.01)


def test_power_shrinks_noise_with_the_thesis_schedule():
    from appliance.learning.exploration import InverseSquaredReturnSchedule
    exploration = Exploration(1, 2, {0: np.eye(2)}, schedule=InverseSquaredReturnSchedule(scale=0.5), seed=0)
    opt = PoWER(np.zeros((1, 2)), exploration, n_best=3)
    assert exploration.current_factor() == pytest.approx(0.5)
    for value in (1.0, 2.0):
        opt.tell(opt.ask(), value)
    assert exploration.current_factor() == pytest.approx(0.5 / (1.0 + 4.0))
