"""The simulated stroke runner: rollout validation, seeded reproducibility, board kept across instances."""
import numpy as np
import pytest

from appliance.trials.imitation import imitate
from appliance.trials.stroke_runner import (MAX_COMMANDED_FORCE_N, SimulatedStrokeRunner, StrokeRunnerError,
                                            simulated_demonstration)
from sim.planing import cut_stroke, make_board, preset, typical_demo_stroke


def test_a_stroke_is_the_cutting_model_applied_to_the_commanded_force():
    demo = simulated_demonstration("A", seed=0)
    runner = SimulatedStrokeRunner("A", seed=3)
    outcome = runner.run_stroke(demo)
    board = make_board("A", seed=3)
    s = typical_demo_stroke("A")
    expected = cut_stroke(board, s.time_s, s.along_m, demo["position_m"][:, 1], np.gradient(s.along_m, s.time_s),
                          demo["normal_force_n"], preset("A").blade_projection_mm,
                          seed=np.random.default_rng([3, 1, 0]))
    assert outcome.details["chips_mass_true_g"] == pytest.approx(expected.chips_mass_g, rel=1e-9)
    assert abs(outcome.scale_reading_g - expected.chips_mass_g) < 0.05
    assert np.array_equal(runner.board.surface_mm, board.surface_mm)
    assert outcome.episode_id is None and set(outcome.measured) >= {"t_s", "position_m", "normal_force_n"}


def test_same_seed_same_strokes_and_the_board_survives_a_new_runner(tmp_path):
    rollout = imitate(simulated_demonstration("D", seed=2))[0].rollout()
    one = SimulatedStrokeRunner("D", seed=4)
    readings = [one.run_stroke(rollout).scale_reading_g for _ in range(4)]
    path = tmp_path / "board.npz"
    first = SimulatedStrokeRunner("D", seed=4, state_path=path)
    resumed = [first.run_stroke(rollout).scale_reading_g for _ in range(2)]
    second = SimulatedStrokeRunner("D", seed=4, state_path=path)
    assert second.strokes_done == 2 and np.array_equal(second.board.surface_mm, first.board.surface_mm)
    resumed += [second.run_stroke(rollout).scale_reading_g for _ in range(2)]
    assert resumed == readings
    assert len(set(readings)) > 1  # one policy, scattered outcomes
    with pytest.raises(StrokeRunnerError, match="not board A"):
        SimulatedStrokeRunner("A", seed=4, state_path=path)


@pytest.mark.parametrize("change, message", [
    (lambda r: r.pop("normal_force_n"), "lacks normal_force_n"),
    (lambda r: r.update(position_m=r["position_m"][:, :2]), "position_m has shape"),
    (lambda r: r["normal_force_n"].__setitem__(3, np.nan), "NaN"),
    (lambda r: r.update(t_s=r["t_s"][::-1].copy()), "increase"),
    (lambda r: r.update(quaternion_wxyz=2 * r["quaternion_wxyz"]), "unit norm"),
    (lambda r: r.update(normal_force_n=r["normal_force_n"] + MAX_COMMANDED_FORCE_N), "limit"),
])
def test_malformed_or_unsafe_rollouts_are_refused(change, message):
    rollout = {k: np.array(v) for k, v in simulated_demonstration("B").items()}
    change(rollout)
    runner = SimulatedStrokeRunner("B")
    with pytest.raises(StrokeRunnerError, match=message):
        runner.run_stroke(rollout)
    assert runner.strokes_done == 0
