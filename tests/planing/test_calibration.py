"""Calibration against the thesis' Table 3.1: imitated-policy chips, and room for PI2 to improve."""
import numpy as np
import pytest
from scipy import stats

from sim.planing import cut_stroke, demo_spec, make_board, preset, typical_demo_stroke

THESIS_IP_MEAN_G = {"A": 0.87, "B": 0.25, "C": 0.41, "D": 0.21}


def session(name, force, strokes=30, board_seed=0):
    s = typical_demo_stroke(name)
    board = make_board(name, seed=board_seed)
    results = [cut_stroke(board, s.time_s, s.along_m, s.across_m, s.speed_m_s, force,
                          preset(name).blade_projection_mm, seed=i) for i in range(strokes)]
    return np.array([r.chips_mass_g for r in results]), np.array([r.stalled for r in results])


def middle_boost(name, gain):
    s = typical_demo_stroke(name)
    u = s.time_s / demo_spec(name).duration_s
    return s.normal_force_n * (1.0 + gain * np.exp(-((u - 0.5) / 0.2) ** 2))


@pytest.mark.parametrize("name", ["A", "B", "C", "D"])
def test_the_demonstrated_stroke_removes_chips_of_the_thesis_order(name):
    chips, stalled = session(name, typical_demo_stroke(name).normal_force_n)
    assert chips.mean() == pytest.approx(THESIS_IP_MEAN_G[name], rel=0.30)
    assert stalled.sum() <= 1


def test_more_force_in_the_middle_beats_the_demonstration_on_at_least_three_boards():
    better = []
    for name in "ABCD":
        demo, _ = session(name, typical_demo_stroke(name).normal_force_n)
        boosted, _ = session(name, middle_boost(name, 0.2))
        p_value = stats.mannwhitneyu(boosted, demo, alternative="greater").pvalue
        better.append(p_value < 0.01 and boosted.mean() > demo.mean())
    assert sum(better) >= 3, better


@pytest.mark.parametrize("name", ["A", "B", "C"])
def test_chips_have_an_interior_optimum_in_the_force_scale(name):
    base = typical_demo_stroke(name).normal_force_n
    means, stall_rates = {}, {}
    for scale in (1.0, 1.2, 2.0):
        chips, stalled = session(name, scale * base, strokes=12)
        means[scale], stall_rates[scale] = chips.mean(), stalled.mean()
    assert means[1.2] > 1.05 * means[1.0]
    assert means[2.0] < 0.8 * means[1.0]
    assert stall_rates[2.0] >= 0.75 and stall_rates[1.0] == 0.0
