"""The back ends give identical results and identical updates for the same seeds, whatever the
number of workers; results stream back as they finish; progress counts them."""
import numpy as np
import pytest

from appliance.executor import (InProcessExecutor, RolloutRequest, TaskSpec, make_executor, requests_for,
                                rollout_seeds, run_batch_update, run_cma_generation, run_grid)
from appliance.executor.processes import ProcessExecutor
from appliance.learning import CMABaseline, Exploration, PolynomialSkillTask, generalisation_capability
from appliance.learning.pi2 import EpisodicPI2
from appliance.trials.simulated_planing import planing_task_spec
from tests.executor.helper_tasks import faulty_spec


@pytest.fixture(scope="module")
def pool():
    with ProcessExecutor(2, rollout_timeout_s=60) as executor:
        yield executor


@pytest.fixture(scope="module")
def planing():
    return planing_task_spec("A", "cutting", seed=3)


def _pi2_round(executor, spec, w0, seed=11):
    exploration = Exploration.diagonal(w0, [0], 0.4, seed=seed)
    optimiser = EpisodicPI2(w0, exploration, n_rollouts=10)
    run_batch_update(optimiser, executor, spec, seed=seed)
    return optimiser


def test_rollout_seeds_are_derived_per_rollout_and_reproducible():
    seeds = rollout_seeds(5, (0,), 10)
    assert len(set(seeds)) == 10 and seeds == rollout_seeds(5, (0,), 10)
    assert rollout_seeds(5, (0,), 4) == seeds[:4]  # a rollout's seed does not depend on the batch size
    assert set(seeds).isdisjoint(rollout_seeds(5, (1,), 10)) and set(seeds).isdisjoint(rollout_seeds(6, (0,), 10))


def test_a_pi2_update_on_the_planing_task_is_bit_identical_on_every_back_end(pool, planing):
    spec, w0 = planing
    reference = _pi2_round(InProcessExecutor(), spec, w0)
    assert not np.array_equal(reference.weights, w0)
    costs = reference.history[-1]["rollout_costs"]
    assert len(set(costs)) > 1  # per-rollout seeds: the strokes differ
    two = _pi2_round(pool, spec, w0)  # 2 workers against in-process's 1 (Ray: test_ray.py)
    assert np.array_equal(two.weights, reference.weights)
    assert two.history[-1]["rollout_costs"] == costs


def test_the_pool_spreads_a_batch_and_keeps_each_workers_task_loaded(pool, planing):
    spec, w0 = planing
    requests = requests_for(spec, [w0] * 8, seeds=rollout_seeds(1, 0, 8))
    seen = []
    results = pool.map(requests, progress=lambda p: seen.append((p.done, p.total, p.rollouts_per_s)))
    assert [r.index for r in results] == list(range(8))
    assert len({r.worker for r in results}) == 2
    assert [d for d, _, _ in seen] == list(range(1, 9)) and all(t == 8 and rate > 0 for _, t, rate in seen)
    reference = InProcessExecutor().map(requests)
    assert [r.outcome.info for r in results] == [r.outcome.info for r in reference]


def test_results_stream_back_as_they_finish(pool):
    slow, fast = faulty_spec(sleep_s=1.0), faulty_spec()
    requests = [RolloutRequest(0, slow, np.zeros(2)), RolloutRequest(1, fast, np.ones(2)),
                RolloutRequest(2, fast, np.ones(2) * 2)]
    order = [r.index for r in pool.results(requests)]
    assert order[-1] == 0 and sorted(order) == [0, 1, 2]


def test_a_cma_generation_and_an_evaluation_grid_match_in_process(pool):
    task = PolynomialSkillTask([[0.2, -0.4, 0.1], [0.5, 0.0, -0.3]], width=0.8)
    costs = []
    for executor in (InProcessExecutor(), pool):
        cma = CMABaseline(np.zeros((1, 3)), [0], 0.3, popsize=6, seed=2)
        costs.append(run_cma_generation(cma, executor, task, task_parameter=0.5))
        costs.append(cma.weights)
    assert np.array_equal(costs[0], costs[2]) and np.array_equal(costs[1], costs[3])
    grid = np.linspace(-1, 1, 5)
    weights = [task.ideal_weights(p) + 0.1 for p in grid]
    a = run_grid(InProcessExecutor(), task, weights, grid, replications=2)
    b = run_grid(pool, task, weights, grid, replications=2)
    assert [[r.outcome.reward for r in row] for row in a] == [[r.outcome.reward for r in row] for row in b]
    sequential = generalisation_capability(task.ideal_weights, task, grid, n_replications=3)
    batched = generalisation_capability(task.ideal_weights, task, grid, n_replications=3, executor=pool)
    assert np.array_equal(sequential.successes, batched.successes) and sequential.capability == batched.capability


def test_auto_picks_in_process_for_a_batch_of_one_and_honours_workers():
    assert make_executor(batch_size=1).backend == "in-process"
    assert make_executor(workers=1).backend == "in-process"
    with make_executor(workers=2) as executor:
        assert executor.backend == "processes" and executor.workers == 2


def test_a_task_spec_names_its_problem():
    from appliance.executor import ExecutorError

    with pytest.raises(ExecutorError, match="package.module:callable"):
        TaskSpec("no_colon_here")
    with pytest.raises(ExecutorError, match="not found"):
        InProcessExecutor().map([RolloutRequest(0, TaskSpec("appliance.executor:NoSuchTask"), np.zeros(1))])
    with pytest.raises(ExecutorError, match="cannot be sent"):
        TaskSpec.of(lambda: None)
