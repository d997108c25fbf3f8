"""The per-time-step force function agrees with the whole-stroke evaluation and behaves at rest and at a jam."""
import math

import numpy as np
import pytest

from sim.planing import begin_stroke, make_board, preset, typical_demo_stroke


@pytest.mark.parametrize("name, scale", [("A", 1.0), ("B", 1.3), ("D", 2.0)])
def test_step_forces_match_the_stroke_resistance_profile(name, scale):
    board = make_board(name, seed=8)
    s = typical_demo_stroke(name)
    force = scale * s.normal_force_n
    stroke = begin_stroke(board, preset(name).blade_projection_mm, seed=2)
    steps = np.array([stroke.cutting_force_n(x, n, v) for x, n, v in zip(s.along_m, force, s.speed_m_s)])
    twin = begin_stroke(make_board(name, seed=8), preset(name).blade_projection_mm, seed=2)
    result = twin.finish(s.time_s, s.along_m, s.across_m, s.speed_m_s, force)
    np.testing.assert_allclose(steps[:, 0], result.resistance_profile_n, rtol=1e-9, atol=1e-9)
    assert np.all(steps[:, 1] >= 0.0)
    assert (stroke.online_stall_position_m is not None) == result.stalled


def test_no_force_at_rest_backwards_or_off_the_board():
    stroke = begin_stroke(make_board("A"), 0.12, seed=0)
    assert stroke.cutting_force_n(0.3, 40.0, 0.0) == (0.0, 0.0)
    assert stroke.cutting_force_n(-0.05, 40.0, 0.4) == (0.0, 0.0)
    assert stroke.cutting_force_n(0.7, 40.0, 0.4) == (0.0, 0.0)
    resistance, pull_in = stroke.cutting_force_n(0.3, 40.0, 0.4)
    assert resistance > 50.0 and pull_in > 0.0
    assert stroke.cutting_force_n(0.29, 40.0, -0.1) == (0.0, 0.0)  # going back cuts nothing


def test_resistance_follows_fc_equals_k_b_sqrt_h_on_a_flat_fresh_cut():
    board = make_board("B", seed=1)
    stroke = begin_stroke(board, 0.06, seed=0)
    x, force, speed = 0.2, 30.0, 0.4
    _, depth, resistance = stroke.sample_terms(np.array([x]), np.array([force]), np.array([speed]))
    ix = int(x / board.cell_along_m)
    expected = stroke.k_cells[ix] * stroke.cut_width_mm * math.sqrt(depth[0])
    assert resistance[0] == pytest.approx(expected)
    assert stroke.cut_width_mm == pytest.approx(50.0)
    assert stroke.cutting_force_n(x, force, speed)[0] == pytest.approx(expected * math.tanh(speed / 0.005))


def test_a_jam_holds_the_plane_until_it_is_lifted_then_cuts_no_more():
    stroke = begin_stroke(make_board("A"), 0.12, seed=0)
    held, _ = stroke.cutting_force_n(0.3, 200.0, 0.4)
    assert stroke.online_jammed and stroke.online_stall_position_m == 0.3
    assert stroke.cutting_force_n(0.3, 200.0, 0.001)[0] == pytest.approx(held * math.tanh(0.2))
    assert stroke.cutting_force_n(0.3, 200.0, 0.0)[0] == 0.0
    assert stroke.cutting_force_n(0.3, 0.5, 0.2) == (0.0, 0.0)  # lifted: freed
    assert not stroke.online_jammed
    assert stroke.cutting_force_n(0.31, 40.0, 0.4) == (0.0, 0.0)
