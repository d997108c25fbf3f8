"""The transfer trials end to end with small budgets: incremental (Alg. 3 + exploration
comparison), active (Alg. 4 vs random), transfer (Alg. 5 + baselines) and domain
randomisation; storage, reports, the operator's outcome path, and kill + resume."""
from __future__ import annotations

import json
import os
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from appliance.errors import UserError
from appliance.store import SessionStore
from appliance.trials.operator_outcome import parse_outcome, record_outcome
from appliance.trials.trial_runner import TrialReplayError
from appliance.trials.trial_session import make_settings, run_trial
from appliance.trials.trial_store import TrialStore

ROOT = Path(__file__).resolve().parents[2]
SMALL_GRID = (35.0, 36.0, 37.0, 38.0, 39.0)


def _check_report(outcome, kind, figures):
    assert outcome.status == "complete" and outcome.report_path.is_file()
    report = json.loads(outcome.report_path.read_text())
    assert report["kind"] == kind and report["rollouts"] == outcome.executed
    for name in ["rewards"] + figures:
        assert (outcome.report_path.parent / f"{name}.svg").is_file()
        assert (outcome.report_path.parent / f"{name}.png").stat().st_size > 1000
    return report


def _stored(data_dir, trial_id):
    with TrialStore(data_dir) as store:
        return store.rollouts(trial_id), store.samples(trial_id), store.trial(trial_id)


def test_incremental_trial_with_the_exploration_comparison(tmp_path):
    settings = make_settings("incremental", task="ball-in-a-cup", grid=SMALL_GRID, budget=12, initial_budget=40,
                             compare_repeats=1, compare_budget=3, seed=1)
    lines = []
    outcome = run_trial(tmp_path, "incremental", settings, progress=lines.append)
    report = _check_report(outcome, "incremental", ["generalisation"])
    rollouts, samples, trial = _stored(tmp_path, outcome.trial_id)
    assert trial.status == "complete" and [r.seq for r in rollouts] == list(range(len(rollouts)))
    assert report["initial_success"] and samples[0]["parameter"] == [37.0]
    assert len(samples) == len(report["database"]["parameters"])          # every DB entry stored
    assert {r.phase.split()[0] for r in rollouts} >= {"initial", "evaluate"}
    assert report["generalisation"][0]["grid"] == list(SMALL_GRID)
    if report["exploration_comparison"]:
        assert set(report["exploration_comparison"]["first_success"]) == {"EB", "UN", "PN", "CMA"}
    assert any("g =" in line for line in lines)
    _check_draws(report, rollouts)
    assert any(line.startswith("exploration samples: ") and "refused by the limits and drawn again" in line
               for line in lines)


def _check_draws(report, rollouts):
    """Every exploration sample the LWR's limits refuse is drawn again before it is spent; a
    spent one is refused (and stored so) only when the redraws ran out."""
    draws = report["exploration_draws"]
    total = draws["total"]
    assert total["drawn"] == total["spent"] + total["redrawn"] and total["executed"] == total["spent"] - total["spent_refused"]
    assert total["redrawn"] > 0                            # the limits do refuse exploration samples here
    for phase, counts in draws["phases"].items():
        assert counts["drawn"] <= counts["spent"] * (counts["max_redraws"] + 1)
        in_phase = [r for r in rollouts if r.phase == phase]
        assert len(in_phase) >= counts["spent"]            # a phase may also run its prediction
        if phase.startswith("compare ") and phase != "compare prediction":   # exploration rollouts only
            assert len(in_phase) == counts["spent"]
            assert sum("refused" in r.info for r in in_phase) == counts["spent_refused"]


def test_active_trial_against_random_order(tmp_path):
    settings = make_settings("active", task="ball-in-a-cup", grid=(36.0, 37.0, 38.0), runs=1, updates=1, delta=1,
                             rollouts_per_update=2, initial_budget=40, seed=2)
    outcome = run_trial(tmp_path, "active", settings)
    report = _check_report(outcome, "active", ["skill_performance"])
    for selection in ("active", "random"):
        (run,) = report["runs"][selection]
        assert 1 <= len(run["success_fraction"]) <= 2
        assert all(p in (36.0, 37.0, 38.0) for p in run["chosen"])
    assert report["learning_rate_model"]["a"] < 0


def test_transfer_trial_with_direct_use_and_target_only_baselines(tmp_path):
    settings = make_settings("transfer", task="ball-in-a-cup", grid=SMALL_GRID, source_environment=1,
                             target_environment=5, target_samples=1, budget=12, initial_budget=40, seed=3)
    outcome = run_trial(tmp_path, "transfer", settings)
    report = _check_report(outcome, "transfer", ["transfer"])
    rollouts, samples, _ = _stored(tmp_path, outcome.trial_id)
    assert {r.environment for r in rollouts} == {1, 5}
    assert all(r.environment == 5 for r in rollouts if r.phase.startswith("target"))
    assert "0" in report["transferred"]
    if report["target_database"]:
        assert report["target_only"]["samples"] == len(report["target_database"])
        assert [s["database"] for s in samples].count("target") == len(report["target_database"])


def test_domain_randomisation_trial_tests_the_policy_in_all_five_environments(tmp_path):
    settings = make_settings("dr", task="basketball", parameters=(180.0,), budget=4, replications=1, seed=4)
    outcome = run_trial(tmp_path, "dr", settings)
    report = _check_report(outcome, "dr", ["domain_randomisation"])
    rollouts, _, _ = _stored(tmp_path, outcome.trial_id)
    search = [r for r in rollouts if r.phase.startswith("dr search")]
    assert len(search) == 4 and all(1.2 <= r.density_kg_m3 <= 7.0 for r in search)
    assert sorted(r.environment for r in rollouts if r.phase.startswith("dr test")) == [1, 2, 3, 4, 5]
    assert report["solved_counts"][0] == len(report["results"][0]["environments_solved"])


def test_operator_outcomes_of_robot_target_rollouts_are_parsed_and_stored(tmp_path):
    assert parse_outcome("y", "ball-in-a-cup").success
    miss = parse_outcome("n 10", "ball-in-a-cup")
    assert not miss.success and miss.reward == pytest.approx(np.exp(-100 * 0.1 ** 2))
    assert parse_outcome("m", "basketball").reward == 0.0
    for bad in ("", "maybe", "y 3", "n ten", "n -4", "n 1 2"):
        with pytest.raises(UserError):
            parse_outcome(bad, "ball-in-a-cup")
    answers = iter(["n 12", "y"] * 500)
    asked = []

    def operator(context):
        def ask(request, seq, phase):
            asked.append((seq, phase, request.environment))
            result = parse_outcome(next(answers), request.task)
            with SessionStore(tmp_path) as store:
                record_outcome(store, context.trial.session_id, context.trial.id, seq, result)
            return result
        return ask

    settings = make_settings("transfer", task="ball-in-a-cup", grid=(36.0, 37.0, 38.0), target="operator",
                             source_environment=1, target_environment=1, target_samples=1, budget=3,
                             initial_budget=40, seed=5)
    outcome = run_trial(tmp_path, "transfer", settings, operator=operator)
    assert outcome.status == "complete" and asked
    rollouts, _, trial = _stored(tmp_path, outcome.trial_id)
    by_operator = [r for r in rollouts if r.source == "operator"]
    assert [r.seq for r in by_operator] == [seq for seq, _, _ in asked]
    assert all(r.phase.startswith("target") for r in by_operator)
    with SessionStore(tmp_path) as store:
        entries = store.current_operator_entries(kind="trial_outcome")
        distances = store.current_operator_entries(kind="trial_miss_distance")
    assert len(entries) == len(asked) and all(e.session_id == trial.session_id for e in entries)
    assert {d.value for d in distances} == {12.0} and all(d.unit == "cm" for d in distances)


def _trial_command(data_dir):
    return [sys.executable, "-m", "appliance.cli", "trial", "incremental", "--task", "ball-in-a-cup",
            "--range", "36", "38", "--budget", "10", "--initial-budget", "40", "--repeats", "0", "--seed", "6",
            "--data-dir", str(data_dir)]


def _stored_count(data_dir) -> int:
    try:
        with sqlite3.connect(Path(data_dir) / "appliance.sqlite", timeout=5) as conn:
            return conn.execute("SELECT COUNT(*) FROM trial_rollouts").fetchone()[0]
    except sqlite3.OperationalError:
        return 0


def test_a_killed_trial_resumes_with_the_same_command_and_ends_as_an_uninterrupted_one(tmp_path):
    whole = subprocess.Popen(_trial_command(tmp_path / "whole"), stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                             text=True, cwd=ROOT)          # the uninterrupted run, side by side
    first = subprocess.Popen(_trial_command(tmp_path / "killed"), stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                             text=True, cwd=ROOT)
    deadline = time.monotonic() + 200
    while _stored_count(tmp_path / "killed") < 15 and time.monotonic() < deadline and first.poll() is None:
        time.sleep(0.05)
    os.kill(first.pid, signal.SIGKILL)
    first.wait()
    stored = _stored_count(tmp_path / "killed")
    out, err = whole.communicate(timeout=300)
    assert whole.returncode == 0, err
    expected = json.loads(Path(out.strip()).read_text())
    assert 15 <= stored < expected["rollouts"]
    second = subprocess.run(_trial_command(tmp_path / "killed"), capture_output=True, text=True, cwd=ROOT, timeout=300)
    assert second.returncode == 0, second.stderr
    assert f"resuming, {stored} rollouts stored" in second.stderr
    assert f"({stored} replayed from the store)" in second.stderr
    resumed = json.loads(Path(second.stdout.strip()).read_text())
    for key in ("rollouts", "successes", "steps", "generalisation", "orders", "database"):
        assert resumed[key] == expected[key], key
    with TrialStore(tmp_path / "killed") as store:
        assert [t.status for t in store.trials()] == ["complete"]


def test_a_trial_whose_stored_rollouts_do_not_replay_is_refused(tmp_path):
    settings = make_settings("dr", task="ball-in-a-cup", parameters=(37.0,), budget=3, replications=1, seed=7)
    with TrialStore(tmp_path) as store:
        trial = store.create_trial("dr", settings.task, settings.to_dict())
        store.add_rollout(trial.id, 0, "dr search 37", 37.0, 1, 2.0, 7_000_021, np.zeros(40), 0.5, False, {})
    with pytest.raises(TrialReplayError, match="does not replay at rollout 0"):
        run_trial(tmp_path, "dr", settings)


def test_cli_refuses_bad_trial_options_with_a_message(tmp_path, capsys):
    from appliance.cli import main

    for argv, message in ((["transfer", "--task", "basketball", "--source-env", "2", "--target-env", "2"], "same"),
                          (["incremental", "--task", "basketball", "--env", "9"], "environment must be 1-5"),
                          (["incremental", "--task", "ball-in-a-cup", "--start", "50"], "not on the grid"),
                          (["dr", "--task", "ball-in-a-cup", "--range", "30", "35"], "not a range"),
                          (["incremental", "--task", "ball-in-a-cup", "--seed", "-1"], "non-negative"),
                          (["transfer", "--task", "ball-in-a-cup", "--env", "3"], "no option environment"),
                          (["dr", "--task", "basketball", "--parameters", "1000"], "outside 120..240"),
                          (["active", "--task", "basketball", "--runs", "0"], "runs must be >= 1")):
        assert main(["trial", *argv, "--data-dir", str(tmp_path)]) == 2
        err = capsys.readouterr().err
        assert message in err and "Traceback" not in err


def test_the_trial_service_pauses_resumes_and_takes_the_operators_outcomes(tmp_path):
    from appliance.trials.trial_service import TrialService

    service = TrialService(tmp_path)
    with pytest.raises(UserError, match="no trial is running"):
        service.pause()
    with pytest.raises(UserError, match="no target rollout"):
        service.enter_outcome("y")
    service.start("transfer", "ball-in-a-cup", {"grid_range": (36, 38), "target": "operator", "source_environment": 1,
                                                "target_environment": 1, "budget": 3, "initial_budget": 40, "seed": 8})
    with pytest.raises(UserError, match="still running"):
        service.start("dr", "basketball", {"budget": 2})
    service.pause()
    assert service.status().state == "paused"
    paused_at = service.status().rollouts
    time.sleep(0.5)
    assert service.status().rollouts <= paused_at + 1
    service.resume()
    answered = []
    deadline = time.monotonic() + 240
    while service.status().state not in ("complete", "failed") and time.monotonic() < deadline:
        pending = service.pending_outcome()
        if pending is None:
            time.sleep(0.02)
            continue
        with pytest.raises(UserError, match="not understood"):
            service.enter_outcome("perhaps")
        service.enter_outcome("n 5" if not answered else "y")
        answered.append(pending.seq)
        while service.pending_outcome() is not None and service.pending_outcome().seq == pending.seq:
            time.sleep(0.01)
    status = service.wait(10)
    assert status.state == "complete", status.message
    assert len(answered) >= 6 and Path(status.report_path).is_file()
    points = service.rewards()
    assert [p.seq for p in points] == list(range(status.rollouts))
    assert service.latest_rollout() is not None and service.latest_evaluation()["grid"]
    replay = service.replay(service.latest_rollout())
    assert replay.q.shape == (4000, 7) and replay.ball_position.shape == (4000, 3)   # the 4 s swing
    assert service.trials()[0]["status"] == "complete"
