"""Board presets, material and the surface bookkeeping."""
import numpy as np
import pytest

from sim.planing import BOARD_PRESETS, Board, PlaningInputError, Species, make_board, preset
from sim.planing.board import DOUGLAS_FIR, PINE


def test_presets_have_the_thesis_sizes_and_species():
    expected = {"A": (0.58, 0.26, DOUGLAS_FIR), "B": (0.38, 0.20, PINE),
                "C": (0.58, 0.25, DOUGLAS_FIR), "D": (0.49, 0.10, PINE)}
    for name, (length, width, species) in expected.items():
        board = make_board(name)
        assert (board.length_m, board.width_m, board.species) == (length, width, species)
        assert board.surface_mm.shape == (round(width / 0.005), round(length / 0.002))
    assert set(BOARD_PRESETS) == set(expected)


def test_unknown_preset_is_refused_with_its_name():
    with pytest.raises(PlaningInputError, match="'E'"):
        preset("E")


def test_density_follows_moisture_and_the_cutting_force_softens_when_wet():
    dry = Board(PINE, 0.4, 0.1, moisture_pct=8.0)
    wet = Board(PINE, 0.4, 0.1, moisture_pct=16.0)
    assert dry.density_kg_m3 == pytest.approx(500.0 * 1.08 / 1.12)
    assert wet.density_kg_m3 == pytest.approx(500.0 * 1.16 / 1.12)
    assert wet.cutting_force_k == pytest.approx(7.5 * 0.96)
    assert dry.cutting_force_k == pytest.approx(7.5 * 1.04)


@pytest.mark.parametrize("kwargs, word", [
    ({"length_m": 0.0}, "length_m"), ({"width_m": float("nan")}, "width_m"),
    ({"moisture_pct": 45.0}, "moisture_pct"), ({"grain_noise": -0.1}, "grain_noise"),
])
def test_bad_board_dimensions_are_refused(kwargs, word):
    args = {"length_m": 0.4, "width_m": 0.1} | kwargs
    with pytest.raises(PlaningInputError, match=word):
        Board(PINE, args.pop("length_m"), args.pop("width_m"), **args)


def test_removal_lowers_the_map_by_exactly_the_amount_and_reports_the_volume():
    board = make_board("D", seed=4)
    before = board.surface_mm.copy()
    removal = np.zeros_like(before)
    removal[3:7, 100:150] = 0.02
    volume = board.remove(removal)
    np.testing.assert_allclose(before - board.surface_mm, removal, atol=1e-15)
    assert volume == pytest.approx(0.02 * (4 * 5.0) * (50 * 2.0))  # mm * mm across * mm along
    np.testing.assert_allclose(board.removed_depth_mm(), removal, atol=1e-15)


def test_material_is_never_added_and_cuts_stop_at_the_bottom_face():
    board = make_board("B")
    with pytest.raises(PlaningInputError, match="never added"):
        board.remove(-0.01 * np.ones_like(board.surface_mm))
    with pytest.raises(PlaningInputError, match="shape"):
        board.remove(np.zeros((2, 2)))
    board.remove(np.full_like(board.surface_mm, 1000.0))
    assert np.all(board.surface_mm >= -board.thickness_m * 1000.0 - 1e-12)


def test_hardness_field_has_the_stated_spread_and_changes_with_depth():
    board = make_board("A", seed=2)
    field = board.hardness_factor()
    assert field.mean() == pytest.approx(1.0, abs=0.02)
    assert field.std() == pytest.approx(board.grain_noise, rel=0.15)
    board.remove(np.full_like(board.surface_mm, 0.125))  # a quarter of the grain period deeper
    deeper = board.hardness_factor()
    assert abs(np.corrcoef(field.ravel(), deeper.ravel())[0, 1]) < 0.3


def test_copy_is_independent_and_continues_the_same_stroke_generator():
    board = make_board("C", seed=9)
    twin = board.copy()
    twin.remove(np.full_like(twin.surface_mm, 0.01))
    assert np.all(board.removed_depth_mm() == 0.0)
    assert board.stroke_rng.random() == twin.stroke_rng.random()
    assert Species("x", 400.0, 7.0).name == "x"
