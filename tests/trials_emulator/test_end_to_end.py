"""End to end in the lockstep emulator over the real FRI/CAN path: the scripted demonstrator's taught stroke
as the link records it, and one emulated stroke through EmulatorStrokeRunner with the scale's reading."""
import dataclasses

import numpy as np
import pytest

from appliance.config import Config
from appliance.service import Appliance
from appliance.trials.emulator_runner import EmulatorStrokeRunner, rollout_from_samples
from sim.demonstrator import ScriptedDemonstrator
from sim.planing import preset, typical_demo_stroke


def typical_rollout(board: str) -> dict:
    """The board's typical stroke along the scene's board (its grain along +y, top face at z = 0.03 m)."""
    stroke = typical_demo_stroke(board)
    n = stroke.time_s.size
    return {"t_s": stroke.time_s,
            "position_m": np.column_stack([np.full(n, 0.55), -preset(board).length_m / 2 + stroke.along_m,
                                           np.full(n, 0.03)]),
            "quaternion_wxyz": np.tile([1.0, 0.0, 0.0, 0.0], (n, 1)),
            "normal_force_n": stroke.normal_force_n}


@pytest.fixture(scope="module")
def app(tmp_path_factory):
    cfg = Config()
    cfg.robot.listen_port = 0
    cfg.emulator.control_port = 0
    # a shared, loaded test machine: tolerate scheduling gaps of the processes
    cfg.limits = dataclasses.replace(cfg.limits, link_loss_timeout_s=1.0, watchdog_timeout_s=0.5)
    with Appliance(cfg, tmp_path_factory.mktemp("appliance"), lockstep=True) as appliance:
        appliance.set_mode("hold")
        appliance.wait_connected(30.0)
        yield appliance


def test_the_taught_demonstration_has_a_planing_force_profile_along_the_grain(app):
    app.set_mode("teach")
    reader = app.client.samples()
    recording = hasattr(app, "start_recording")
    if recording:
        app.start_recording("scripted demonstration", "planing", "B", kind="demonstration")
    try:
        summary = ScriptedDemonstrator(app.emulator_control(), "B", seed=2).run()
    finally:
        if recording:
            app.stop_recording()
        app.set_mode("hold")
    samples = reader.read()
    t = samples["krc_time_s"]
    stroke = samples[(t >= summary["stroke_start_sim_s"]) & (t <= summary["stroke_end_sim_s"])]
    demo = rollout_from_samples(stroke)
    assert 1.0 <= demo["t_s"][-1] <= 2.0
    # the lockstep emulator serves the planner's requests every cycle (it once got 17 in a demonstration)
    assert summary["updates"] > 300
    # the pressing force as the emulator's cutting model saw it (contact less the blade's pull-in)
    assert 20.0 <= summary["stroke"]["peak_normal_force_n"] <= 45.0
    assert 20.0 <= summary["peak_contact_force_n"] <= 45.0
    travel = demo["position_m"][-1] - demo["position_m"][0]
    assert travel[1] > 0.25 and abs(travel[0]) < 0.01  # forward along the grain (+y), on its line
    assert np.ptp(demo["position_m"][:, 2]) < 0.003
    assert 0.1 <= summary["stroke"]["chips_mass_g"] <= 1.5


def test_one_emulated_stroke_removes_chips_and_the_scale_reads_them(app):
    board = "A"
    stroke = typical_demo_stroke(board)
    rollout = typical_rollout(board)
    runner = EmulatorStrokeRunner(app, board, seed=7)
    outcome = runner.run_stroke(rollout)
    details = outcome.details
    assert details["aborted"] is None
    assert 0.1 <= details["chips_mass_true_g"] <= 1.5
    assert outcome.scale_reading_g == pytest.approx(details["chips_mass_true_g"], abs=0.03)
    measured = outcome.measured
    assert measured["t_s"][-1] == pytest.approx(stroke.time_s[-1], abs=0.05)  # the KRC's clock
    assert np.ptp(measured["position_m"][:, 1]) == pytest.approx(stroke.along_m[-1] - stroke.along_m[0], abs=0.03)
    assert app.emulator_control().call("board_state")["strokes_cut"] == 1  # the board A of seed 7 is planed once


def test_the_demonstrator_lets_go_when_the_arm_leaves_teach_mode(app):
    import threading
    import time

    from appliance.errors import UserError

    outcome = {}

    def demonstrate():
        try:
            app.run_scripted_demonstrator("B", seed=3)
        except UserError as exc:
            outcome["error"] = str(exc)

    worker = threading.Thread(target=demonstrate)
    worker.start()
    deadline = time.monotonic() + 20.0
    while app.link_status().mode != "teach" and time.monotonic() < deadline:
        time.sleep(0.01)
    time.sleep(0.5)  # carrying the plane
    app.set_mode("hold")  # e.g. the controlling client went away
    worker.join(20.0)
    assert not worker.is_alive()
    assert "left teach mode" in outcome.get("error", "")
    assert app.link_status().mode == "hold"
    held = np.asarray(app.emulator_control().truth()["tcp_pose"])[:3, 3]
    time.sleep(0.5)
    assert np.linalg.norm(np.asarray(app.emulator_control().truth()["tcp_pose"])[:3, 3] - held) < 0.002


def test_a_crash_between_a_stroke_and_its_row_reruns_the_stroke_on_the_board_as_it_was(app, tmp_path):
    """The board is saved after a stroke, the appliance dies before the stroke's row is stored: the
    resumed session's runner puts the board back to the snapshot the store agrees with."""
    board = "A"
    rollout = typical_rollout(board)
    state_dir = tmp_path / "session-1"
    control = app.emulator_control()
    first = EmulatorStrokeRunner(app, board, seed=11, state_dir=state_dir)
    first.run_stroke(rollout, stroke_index=0)  # stored in the session
    first.run_stroke(rollout, stroke_index=1)  # board saved ... and the appliance dies before the row
    assert control.call("board_state")["strokes_cut"] == 2
    assert sorted(p.name for p in state_dir.iterdir()) == ["board-after-1.npz", "board-after-2.npz"]
    resumed = EmulatorStrokeRunner(app, board, seed=11, state_dir=state_dir)  # the store holds 1 stroke
    resumed.run_stroke(rollout, stroke_index=1)
    assert control.call("board_state")["strokes_cut"] == 2  # the store's count: not cut a third time
