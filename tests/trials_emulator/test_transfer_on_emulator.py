"""Transfer trials with target "emulator": target rollouts executed on the lockstep emulator in its
own process over real FRI/UDP and the CAN bus (socketcand), through the checked motions, scored by
the emulator's task ball (sim/task_emulation.py)."""
import dataclasses
import re
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from appliance.config import Config
from appliance.service import Appliance
from appliance.trials.operator_outcome import parse_outcome
from appliance.trials.robot_rollout import RobotRollouts, joint_trajectory
from appliance.trials.skill_tasks import RolloutRequest, demonstration_dmp, run_rollout
from appliance.trials.trial_service import TrialService
from appliance.trials.trial_session import make_settings, run_trial
from appliance.trials.trial_store import TrialStore
from drivers.fri.codec import ControlMode, frame_to_matrix
from drivers.fri.trajectory import point_to_point

ROOT = Path(__file__).resolve().parents[2]
TASK = "ball-in-a-cup"
#: Target rollouts stream joints (the LWR 4+'s own axis limits by default); a loaded host gets time.
FAST_LIMITS = dict(link_loss_timeout_s=1.0, watchdog_timeout_s=0.5)


@pytest.fixture(scope="module")
def app(tmp_path_factory):
    cfg = Config()
    cfg.robot.listen_port = 0
    cfg.emulator.control_port = 0
    cfg.emulator.scene = TASK
    cfg.limits = dataclasses.replace(cfg.limits, **FAST_LIMITS)
    with Appliance(cfg, tmp_path_factory.mktemp("appliance"), lockstep=True, hold_clock=True) as appliance:
        appliance.set_mode("hold")
        appliance.wait_connected(30.0)
        yield appliance


def _demonstrated_swing(seed: int = 3) -> RolloutRequest:
    # The imitated swing itself: every axis within the LWR's speeds (A2 at 75 %, A3 at 65 %)
    return RolloutRequest(TASK, demonstration_dmp(TASK).weights, 37.0, 1, seed)


def _over_the_limits(seed: int = 0) -> RolloutRequest:
    # 1.6 times the demonstration's forcing bends the elbow past A3's 120 deg range
    return RolloutRequest(TASK, demonstration_dmp(TASK).weights * 1.6, 37.0, 1, seed)


def test_a_target_rollout_runs_over_fri_and_the_emulator_scores_the_ball(app):
    rollouts = RobotRollouts(app, "emulator")
    request = _demonstrated_swing()
    started = time.perf_counter()
    result = rollouts(request, 0, "target walk")
    elapsed = time.perf_counter() - started
    assert "refused" not in result.info and "aborted" not in result.info, result.info
    assert result.info["emulator_cycles"] == len(joint_trajectory(request)) - 1  # the ball steps a cycle behind
    # The ball as the in-process task has it: the same joint motion under the same joint position law
    in_process = run_rollout(request)
    print("emulated vs in-process ball:", {k: (result.info[k], in_process.info[k]) for k in
                                          ("max_height_above_rim_m", "final_height_m", "final_radial_m")})
    assert result.success == in_process.success
    assert in_process.info["max_height_above_rim_m"] > 0.05          # the swing brings the ball over the rim
    assert result.info["max_height_above_rim_m"] == pytest.approx(in_process.info["max_height_above_rim_m"], abs=0.01)
    assert result.info["final_height_m"] == pytest.approx(in_process.info["final_height_m"], abs=0.01)
    assert result.info["max_string_stretch"] < 0.01
    # the arm ended where the rollout's last pose puts the cup (forward kinematics + the measured TCP offset)
    q_end = app.recent_samples(0.01)["msr_jnt_pos"][-1]
    assert np.allclose(q_end[[1, 3, 5]], joint_trajectory(request)[-1][[1, 3, 5]], atol=0.05)
    print(f"one target rollout on the emulator: {elapsed:.2f} s (bench/bench_emulated_target.py measures the rate)")
    # the link holds the joints after it; the next Cartesian motion switches back to Cartesian impedance
    assert app.client.status().control == ControlMode.POSITION
    here = app.client.status().msr_cart_pos
    there = here.copy()
    there[11] += 0.01
    assert app.execute(point_to_point(here, there, 0.5)).control == ControlMode.CART_IMP


def test_with_target_operator_the_rollout_runs_after_the_confirmation_and_the_operator_judges_it(app):
    events = []
    request = _demonstrated_swing(seed=5)

    def confirm(request, seq, phase):
        events.append(("confirm", seq, app.client.status().trajectory_state.name))

    def ask(request, seq, phase):
        events.append(("ask", seq, app.client.status().trajectory_state.name))
        return parse_outcome("n 12", request.task)

    result = RobotRollouts(app, "operator", confirm=confirm, ask=ask)(request, 7, "target walk")
    assert [e[:2] for e in events] == [("confirm", 7), ("ask", 7)]
    assert events[1][2] == "DONE"            # asked once the motion had run to its end
    assert events[0][2] != "RUNNING"          # confirmed before anything moved
    assert not result.success and result.info["miss_distance_cm"] == 12.0
    refused = RobotRollouts(app, "operator", confirm=confirm, ask=ask)(_over_the_limits(), 8, "target walk")
    assert "joint A3 max" in refused.info["refused"] and len(events) == 2  # nobody asked: nothing ran


def test_a_rollout_the_limits_refuse_fails_with_the_refusal_and_nothing_moves(app):
    before = frame_to_matrix(app.client.status().msr_cart_pos)
    request = _over_the_limits()
    result = RobotRollouts(app, "emulator")(request, 1, "target walk")
    assert not result.success and result.reward == 0.0
    assert "motion refused" in result.info["refused"]
    assert "joint A3 max" in result.info["refused"] and "limit 120 deg" in result.info["refused"]
    assert result.info["refused"] == run_rollout(request).info["refused"]  # refused in-process in the same words
    after = frame_to_matrix(app.client.status().msr_cart_pos)
    assert np.linalg.norm(after[:3, 3] - before[:3, 3]) < 1e-3


def test_a_short_transfer_trial_with_target_emulator_stores_every_target_rollout_from_the_emulator(app, tmp_path):
    settings = make_settings("transfer", task=TASK, grid=(36.0, 37.0), target="emulator", source_environment=2,
                             target_environment=1, target_samples=1, budget=2, initial_budget=10, seed=4)
    rollouts = RobotRollouts(app, "emulator")
    outcome = run_trial(tmp_path, "transfer", settings, operator=lambda context: rollouts)
    assert outcome.status == "complete"
    with TrialStore(tmp_path) as store:
        stored = store.rollouts(outcome.trial_id)
    target = [r for r in stored if r.phase.startswith("target")]
    assert target and all(r.source == "emulator" for r in target)
    assert all(r.source == "simulation" for r in stored if not r.phase.startswith("target"))
    # each target rollout either ran (the emulator's score) or was refused before it moved, naming the
    # axis (exploration can push a rollout beyond an axis's limits, in-process as on the target)
    assert all("emulator_cycles" in r.info or re.search(r"motion refused: .*joint (speed )?[AE]\d",
                                                        r.info.get("refused", "")) for r in target)
    assert any("emulator_cycles" in r.info for r in target)
    assert outcome.result["settings"]["target"] == "emulator"
    print(f"target rollouts {len(target)}, ran {sum('emulator_cycles' in r.info for r in target)}, "
          f"{rollouts.executed_s:.1f} s on the emulator")


@pytest.mark.slow  # about 48 s: its target rollouts run on the emulator; the run_trial test above covers the path
def test_the_panel_service_runs_target_emulator_rollouts_on_its_appliance(app, tmp_path):
    service = TrialService(tmp_path, app=app)
    service.start("transfer", TASK, {"grid_range": (36, 37), "target": "emulator", "source_environment": 2,
                                     "target_environment": 1, "target_samples": 1, "budget": 2, "initial_budget": 10,
                                     "seed": 4})
    status = service.wait(300.0)
    assert status.state == "complete", status
    assert service.pending_outcome() is None  # nobody was asked: the emulator judged every target rollout
    with TrialStore(tmp_path) as store:
        target = [r for r in store.rollouts(status.trial_id) if r.phase.startswith("target")]
    assert target and all(r.source == "emulator" for r in target)


@pytest.mark.slow  # 25 s (a fresh interpreter, the emulator's start, the source model): the run_trial tests above cover the path
def test_appliance_trial_transfer_target_emulator_from_the_command_line(tmp_path):
    config = tmp_path / "appliance.toml"
    config.write_text("[robot]\nlisten_port = 0\n[emulator]\ncontrol_port = 0\n[panel]\nport = 0\n")
    data_dir = tmp_path / "data"
    run = subprocess.run([sys.executable, "-m", "appliance.cli", "--config", str(config), "--data-dir", str(data_dir),
                          "trial", "transfer", "--task", TASK, "--target", "emulator", "--range", "36", "37",
                          "--budget", "2", "--initial-budget", "30", "--target-samples", "1", "--seed", "4"],
                         capture_output=True, text=True, cwd=ROOT, timeout=600)
    assert run.returncode == 0, run.stderr[-3000:]
    # the demonstration is within the LWR's axis limits: no warning, and the target rollouts run
    assert "warning: the safety limits refuse" not in run.stderr
    assert Path(run.stdout.strip().splitlines()[-1]).is_file()
    with TrialStore(data_dir) as store:
        (trial,) = store.trials()
        target = [r for r in store.rollouts(trial.id) if r.phase.startswith("target")]
    # each ran on the emulator, or was refused before it moved naming an axis's limit
    assert target and all(r.source == "emulator" for r in target)
    assert all("emulator_cycles" in r.info or re.search(r"joint (speed )?[AE]\d", r.info["refused"]) for r in target)
    assert any("emulator_cycles" in r.info for r in target)


def test_the_panel_service_asks_to_run_a_target_rollout_then_for_its_outcome(app, tmp_path):
    import threading
    from types import SimpleNamespace

    from appliance.errors import UserError
    from appliance.trials.trial_runner import TrialControl

    service = TrialService(tmp_path, app=app)
    with TrialStore(tmp_path) as store:
        trial = store.create_trial("transfer", TASK, {"target": "operator"})
    context = SimpleNamespace(trial=trial, control=TrialControl())
    rollouts = RobotRollouts(app, "operator", confirm=service._confirm(context),
                             ask=service._operator(context, executed=True))
    results = []
    worker = threading.Thread(target=lambda: results.append(rollouts(_demonstrated_swing(seed=6), 3, "target walk")))
    worker.start()
    try:
        deadline = time.monotonic() + 120
        while (service.pending_outcome() is None or service.pending_outcome().stage != "confirm") \
                and time.monotonic() < deadline:
            time.sleep(0.05)
        assert service.pending_outcome().stage == "confirm" and service.pending_outcome().seq == 3
        with pytest.raises(UserError, match="has not run yet"):
            service.enter_outcome("y")
        service.confirm_rollout()
        while (service.pending_outcome() is None or service.pending_outcome().stage != "outcome") \
                and time.monotonic() < deadline:
            time.sleep(0.05)
        assert app.client.status().trajectory_state.name == "DONE"  # asked after the motion ran
        service.enter_outcome("y")
    finally:
        service.stop()
        worker.join(60)
    assert results and results[0].success


def _fresh_rollout(data_dir) -> dict:
    cfg = Config()
    cfg.robot.listen_port = 0
    cfg.emulator.control_port = 0
    cfg.emulator.scene = TASK
    cfg.limits = dataclasses.replace(cfg.limits, **FAST_LIMITS)
    with Appliance(cfg, data_dir, lockstep=True, hold_clock=True) as appliance:
        appliance.set_mode("hold")
        appliance.wait_connected(30.0)
        return RobotRollouts(appliance, "emulator")(_demonstrated_swing(), 0, "target walk").info


@pytest.mark.slow  # two fresh appliances and emulators: 25 s
def test_the_emulated_target_rollout_is_reproducible_bit_for_bit(tmp_path):
    # The appliance holds the lockstep clock: the same rollout from a fresh start gives the same ball.
    first, second = _fresh_rollout(tmp_path / "a"), _fresh_rollout(tmp_path / "b")
    assert "refused" not in first and first == second
