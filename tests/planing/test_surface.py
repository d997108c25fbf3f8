"""The surface evolves: what the blade removed shows in the map, and the next stroke meets it."""
import numpy as np
import pytest

from sim.planing import begin_stroke, cut_stroke, make_board, preset, typical_demo_stroke


def run(board, name="A", seed=0, across=0.0):
    s = typical_demo_stroke(name)
    return cut_stroke(board, s.time_s, s.along_m, s.across_m + across, s.speed_m_s, s.normal_force_n,
                      preset(name).blade_projection_mm, seed=seed)


def test_the_removed_height_shows_in_the_map_where_the_blade_went():
    board = make_board("A", seed=2)
    result = run(board, across=0.05)
    removed = board.removed_depth_mm()
    cell_area = (board.cell_along_m * 1000) * (np.diff(board.row_edges_m)[:, None] * 1000)
    assert np.sum(removed * cell_area) == pytest.approx(result.removed_volume_mm3, rel=1e-12)
    rows = np.flatnonzero(removed.max(axis=1) > 0)
    row_centres = (board.row_edges_m[:-1] + board.row_edges_m[1:]) / 2
    assert np.all(np.abs(row_centres[rows] - 0.05) < 0.025)
    cells = np.flatnonzero(removed.max(axis=0) > 0)
    s = typical_demo_stroke("A")
    assert cells.min() * board.cell_along_m >= s.along_m[0] - board.cell_along_m
    assert (cells.max() + 1) * board.cell_along_m <= s.along_m[-1] + board.cell_along_m
    assert result.cut_length_m == pytest.approx(cells.size * board.cell_along_m, abs=0.01)
    lane_mean = removed[rows].mean(axis=0)
    assert lane_mean.max() < 1.5 * preset("A").blade_projection_mm


def test_a_second_identical_stroke_meets_the_new_surface_and_never_adds_material():
    board = make_board("C", seed=4)
    run(board, "C", seed=1)
    after_one = board.surface_mm.copy()
    removed_one = board.removed_depth_mm()
    run(board, "C", seed=1)
    assert np.all(board.surface_mm <= after_one)
    removed_two = board.removed_depth_mm()
    middle = slice(100, 200)
    lane = removed_one.max(axis=1) > 0
    ratio = removed_two[lane][:, middle].mean() / removed_one[lane][:, middle].mean()
    assert ratio == pytest.approx(2.0, rel=0.15)


def test_a_proud_bump_is_shaved_deeper_than_the_surface_around_it():
    board = make_board("A", seed=5)
    board.surface_mm[:, 140:145] += 0.05  # a 10 mm long ridge, 0.05 mm proud
    board.initial_surface_mm = board.surface_mm.copy()
    run(board, seed=3)
    removed = board.removed_depth_mm()
    lane = removed.max(axis=1) > 0
    bump = removed[lane][:, 140:145].mean()
    around = np.concatenate([removed[lane][:, 120:135], removed[lane][:, 150:165]], axis=1).mean()
    assert bump > around + 0.02


def test_the_ledge_a_stall_leaves_is_met_by_the_next_stroke():
    name = "A"
    board = make_board(name, seed=6)
    s = typical_demo_stroke(name)
    stalled = cut_stroke(board, s.time_s, s.along_m, s.across_m, s.speed_m_s, 2.5 * s.normal_force_n,
                         preset(name).blade_projection_mm, seed=0)
    assert stalled.stalled
    ledge = int(stalled.stall_position_m / board.cell_along_m)
    stroke = begin_stroke(board, preset(name).blade_projection_mm, seed=1)
    assert stroke.gap_mm[ledge - 8:ledge].max() > 0.0 > stroke.gap_mm[ledge:ledge + 8].min()
