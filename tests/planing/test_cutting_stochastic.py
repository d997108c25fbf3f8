"""Stochastic properties: seeded reproducibility and the scatter of one policy's reenactments."""
import numpy as np
import pytest

from sim.planing import cut_stroke, make_board, preset, typical_demo_stroke


def reenact(board, name, seed):
    s = typical_demo_stroke(name)
    return cut_stroke(board, s.time_s, s.along_m, s.across_m, s.speed_m_s, s.normal_force_n,
                      preset(name).blade_projection_mm, seed=seed)


def test_same_seed_same_result_on_the_same_board_state():
    board = make_board("A", seed=1)
    twin = board.copy()
    first, second = reenact(board, "A", 42), reenact(twin, "A", 42)
    assert first.chips_mass_g == second.chips_mass_g
    np.testing.assert_array_equal(first.resistance_profile_n, second.resistance_profile_n)
    np.testing.assert_array_equal(board.surface_mm, twin.surface_mm)


def test_the_boards_own_generator_makes_a_session_reproducible():
    runs = []
    for _ in range(2):
        board = make_board("B", seed=7)
        runs.append([reenact(board, "B", None).chips_mass_g for _ in range(5)])
    assert runs[0] == runs[1]
    assert len(set(runs[0])) == 5


def test_different_seeds_give_different_chips():
    board = make_board("C", seed=1)
    masses = {reenact(board.copy(), "C", seed).chips_mass_g for seed in range(6)}
    assert len(masses) == 6


@pytest.mark.parametrize("name", ["A", "B", "C", "D"])
def test_reenactments_of_one_policy_scatter_with_a_cv_between_2_and_15_percent(name):
    board = make_board(name, seed=11)
    masses = np.array([reenact(board, name, 100 + i).chips_mass_g for i in range(30)])
    cv = masses.std(ddof=1) / masses.mean()
    assert 0.02 < cv < 0.15, cv


def test_a_long_session_on_one_board_stays_stationary():
    # 90 strokes dig a trough; the chips of the last 30 stay within 10 % of the first 30.
    board = make_board("A", seed=3)
    masses = np.array([reenact(board, "A", i).chips_mass_g for i in range(90)])
    assert board.removed_depth_mm().max() > 5.0
    assert masses[-30:].mean() == pytest.approx(masses[:30].mean(), rel=0.10)
