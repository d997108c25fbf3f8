"""Ray local mode end to end (ray.init(num_cpus=2), one Ray instance for the module): the same PI2
update as in-process, bit for bit; results streamed; a dead actor's rollout rerun."""
import numpy as np
import pytest

from appliance.executor import InProcessExecutor, RolloutRequest, requests_for, rollout_seeds, run_batch_update
from appliance.learning import Exploration
from appliance.learning.pi2 import EpisodicPI2
from appliance.trials.simulated_planing import planing_task_spec
from tests.executor.helper_tasks import faulty_spec

ray = pytest.importorskip("ray")


@pytest.fixture(scope="module")
def ray_executor():
    from appliance.executor.ray_backend import RayExecutor

    executor = RayExecutor("local", num_cpus=2, rollout_timeout_s=60)
    yield executor
    executor.close()
    assert not ray.is_initialized()


def test_a_pi2_update_through_ray_equals_in_process(ray_executor):
    spec, w0 = planing_task_spec("B", "cutting", seed=2)
    updates = []
    for executor in (InProcessExecutor(), ray_executor):
        optimiser = EpisodicPI2(w0, Exploration.diagonal(w0, [0], 0.4, seed=4), n_rollouts=8)
        run_batch_update(optimiser, executor, spec, seed=4)
        updates.append(optimiser.weights)
    assert ray_executor.workers == 2
    assert np.array_equal(updates[0], updates[1]) and not np.array_equal(updates[0], w0)


def test_ray_streams_results_as_they_finish(ray_executor):
    slow, fast = faulty_spec(sleep_s=1.0), faulty_spec()
    requests = [RolloutRequest(0, slow, np.zeros(2)), RolloutRequest(1, fast, np.ones(2)),
                RolloutRequest(2, fast, np.full(2, 2.0))]
    results = list(ray_executor.results(requests))
    assert results[-1].index == 0 and {r.worker for r in results} <= {"ray actor 1", "ray actor 2"}


def test_a_dead_actors_rollout_is_rerun(ray_executor, tmp_path):
    weights = [np.array([float(k), 1.0]) for k in range(4)]
    seeds = rollout_seeds(9, 0, 4)
    spec = faulty_spec(fault="kill_me_once", marker_dir=tmp_path, target=1.0)
    # the actor that takes rollout 1 sleeps in it; killing its process is a dying worker
    import os
    import signal
    import threading
    import time

    def kill():
        deadline = time.monotonic() + 60
        while not (tmp_path / "pid").exists() and time.monotonic() < deadline:
            time.sleep(0.02)
        os.kill(int((tmp_path / "pid").read_text()), signal.SIGKILL)

    threading.Thread(target=kill, daemon=True).start()
    ray_executor.incidents.clear()
    results = ray_executor.map(requests_for(spec, weights, seeds=seeds))
    reference = InProcessExecutor().map(requests_for(faulty_spec(), weights, seeds=seeds))
    assert [r.outcome.cost for r in results] == [r.outcome.cost for r in reference]
    (incident,) = ray_executor.incidents
    assert incident.index == 1 and incident.reason == "died" and results[1].attempt == 2
