"""A worker that dies or hangs is reported and its rollout rerun once on a fresh worker; lost twice,
the batch stops; a task's own error is not rerun; Ctrl-C ends every worker."""
import os
import signal
import subprocess
import sys
import textwrap
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from appliance.executor import InProcessExecutor, RolloutFailed, RolloutLost, requests_for
from appliance.executor.processes import ProcessExecutor
from tests.executor.helper_tasks import faulty_spec

REPO = Path(__file__).resolve().parents[2]
WEIGHTS = [np.array([float(k), 0.5]) for k in range(6)]
SEEDS = list(range(100, 106))


@pytest.fixture(scope="module")
def shared_pool():
    with ProcessExecutor(2, rollout_timeout_s=60) as executor:
        yield executor


@pytest.fixture
def pool(shared_pool):
    shared_pool.incidents.clear()
    shared_pool.rollout_timeout_s = 60
    return shared_pool


def _reference():
    return [r.outcome.cost for r in InProcessExecutor().map(requests_for(faulty_spec(), WEIGHTS, seeds=SEEDS))]


def test_a_killed_workers_rollout_is_rerun_and_the_batch_is_complete(tmp_path, pool):
    spec = faulty_spec(fault="kill_me_once", marker_dir=tmp_path, target=2.0)
    pid_file = tmp_path / "pid"
    killed = []

    def kill_when_started():
        deadline = time.monotonic() + 60
        while not pid_file.exists() and time.monotonic() < deadline:
            time.sleep(0.02)
        pid = int(pid_file.read_text())
        os.kill(pid, signal.SIGKILL)
        killed.append(pid)

    killer = threading.Thread(target=kill_when_started, daemon=True)
    killer.start()
    reports = []
    executor = pool
    results = executor.map(requests_for(spec, WEIGHTS, seeds=SEEDS), progress=reports.append)
    assert killed[0] not in executor.worker_pids() and len(executor.worker_pids()) == 2
    killer.join(5)
    assert [r.outcome.cost for r in results] == _reference()
    rerun = results[2]
    assert rerun.attempt == 2 and rerun.outcome.info["pid"] != killed[0]
    (incident,) = executor.incidents
    assert incident.index == 2 and incident.reason == "died" and "SIGKILL" in incident.detail and incident.rerun
    assert any(p.incidents for p in reports) and reports[-1].done == 6


def test_a_hung_rollout_times_out_and_is_rerun(tmp_path, pool):
    spec = faulty_spec(fault="hang_once", marker_dir=tmp_path, target=4.0)
    executor = pool
    executor.rollout_timeout_s = 3.0
    results = executor.map(requests_for(spec, WEIGHTS, seeds=SEEDS))
    assert [r.outcome.cost for r in results] == _reference()
    (incident,) = executor.incidents
    assert incident.index == 4 and incident.reason == "hung" and results[4].attempt == 2


def test_a_rollout_lost_twice_stops_the_batch(tmp_path, pool):
    spec = faulty_spec(fault="exit_always", marker_dir=tmp_path, target=1.0)
    executor = pool
    with pytest.raises(RolloutLost, match="rollout 1 was lost twice"):
        executor.map(requests_for(spec, WEIGHTS, seeds=SEEDS))
    assert [i.rerun for i in executor.incidents] == [True, False]
    assert "exit status 3" in executor.incidents[0].detail
    # the executor stays usable: the broken workers were replaced
    assert [r.outcome.cost for r in executor.map(requests_for(faulty_spec(), WEIGHTS, seeds=SEEDS))] == _reference()


def test_a_task_error_is_reported_with_its_traceback_and_not_rerun(tmp_path, pool):
    spec = faulty_spec(fault="raise", marker_dir=tmp_path, target=3.0)
    executor = pool
    with pytest.raises(RolloutFailed, match="rollout 3 failed in process .*ValueError: the task refuses") as info:
        executor.map(requests_for(spec, WEIGHTS, seeds=SEEDS))
    assert "helper_tasks.py" in info.value.remote_traceback and executor.incidents == []


def test_ctrl_c_ends_every_worker(tmp_path):
    """A real SIGINT to the process group of a script that runs a batch: it stops at once and
    leaves no worker behind."""
    script = tmp_path / "batch.py"
    script.write_text(textwrap.dedent(f"""
        import sys, numpy as np
        sys.path.insert(0, {str(REPO)!r})
        from appliance.executor import requests_for
        from appliance.executor.processes import ProcessExecutor
        from tests.executor.helper_tasks import faulty_spec

        if __name__ == "__main__":
            executor = ProcessExecutor(2)
            executor.start()
            print(" ".join(map(str, executor.worker_pids())), flush=True)
            try:
                executor.map(requests_for(faulty_spec(sleep_s=60), [np.zeros(1)] * 4))
            except KeyboardInterrupt:
                print("interrupted", flush=True)
                sys.exit(130)
    """))
    proc = subprocess.Popen([sys.executable, str(script)], stdout=subprocess.PIPE, text=True,
                            start_new_session=True)
    pids = [int(p) for p in proc.stdout.readline().split()]
    assert len(pids) == 2
    time.sleep(1.0)
    os.killpg(proc.pid, signal.SIGINT)
    out, _ = proc.communicate(timeout=30)
    assert proc.returncode == 130 and "interrupted" in out
    for pid in pids:
        with pytest.raises(ProcessLookupError):
            os.kill(pid, 0)
