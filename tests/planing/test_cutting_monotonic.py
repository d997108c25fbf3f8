"""Monotonic properties of the chip model: force, depth, density, ride-over, stall."""
import numpy as np
import pytest

from sim.planing import Board, Species, cut_stroke, make_board, preset, typical_demo_stroke
from sim.planing.demo_profile import demo_spec


def stroke(board, name, force_scale=1.0, blade=None, seed=0, force=None):
    s = typical_demo_stroke(name)
    f = s.normal_force_n * force_scale if force is None else force
    blade = preset(name).blade_projection_mm if blade is None else blade
    return cut_stroke(board, s.time_s, s.along_m, s.across_m, s.speed_m_s, f, blade, seed=seed)


@pytest.mark.parametrize("name", ["A", "D"])
def test_zero_force_rides_over_and_cuts_nothing(name):
    board = make_board(name)
    result = stroke(board, name, force_scale=0.0)
    assert result.outcome == "rode_over"
    assert result.chips_mass_g == 0.0 and result.cut_length_m == 0.0
    assert np.all(board.removed_depth_mm() == 0.0)
    assert np.all(result.resistance_profile_n == 0.0)


def test_a_light_touch_below_the_ride_over_force_also_cuts_nothing():
    board = make_board("B")
    result = stroke(board, "B", force=np.full(typical_demo_stroke("B").time_s.size, 1.0))
    assert result.rode_over and result.chips_mass_g == 0.0


def test_more_normal_force_engages_deeper_until_the_stall_regime():
    name = "A"
    fresh = make_board(name, seed=1)
    results = [stroke(fresh.copy(), name, force_scale=k, seed=3) for k in (0.25, 0.5, 0.75, 1.0, 1.2)]
    depths = [r.mean_depth_mm for r in results]
    chips = [r.chips_mass_g for r in results]
    assert all(not r.stalled for r in results)
    assert np.all(np.diff(depths) > 0) and np.all(np.diff(chips) > 0)
    assert np.all(np.diff([r.engaged_fraction for r in results]) >= 0)
    pushed = [stroke(fresh.copy(), name, force_scale=2.5, seed=s) for s in range(5)]
    assert all(r.stalled for r in pushed)
    assert max(r.chips_mass_g for r in pushed) < chips[-1]


def test_deeper_blade_setting_gives_more_chips_until_the_plane_stalls():
    name = "A"
    fresh = make_board(name, seed=2)
    blades = [0.06, 0.09, 0.12, 0.2, 0.3]
    results = [stroke(fresh.copy(), name, blade=b, seed=7) for b in blades]
    assert all(not r.stalled for r in results)
    assert np.all(np.diff([r.chips_mass_g for r in results]) > 0)
    too_deep = stroke(fresh.copy(), name, blade=0.8, force_scale=1.5, seed=7)
    assert too_deep.stalled and too_deep.chips_mass_g < results[-1].chips_mass_g
    assert np.max(too_deep.resistance_profile_n) > 240.0


def test_denser_species_gives_heavier_chips_at_equal_volume():
    light = Board(Species("light", 400.0, 8.0), 0.5, 0.2, seed=5)
    heavy = Board(Species("heavy", 600.0, 8.0), 0.5, 0.2, seed=5)
    r_light = stroke(light, "A", seed=11, blade=0.1)
    r_heavy = stroke(heavy, "A", seed=11, blade=0.1)
    assert r_light.removed_volume_mm3 == pytest.approx(r_heavy.removed_volume_mm3, rel=1e-12)
    assert r_heavy.chips_mass_g / r_light.chips_mass_g == pytest.approx(600.0 / 400.0, rel=1e-12)


def test_harder_wood_needs_more_force_for_the_same_depth():
    soft = Board(Species("soft", 500.0, 6.0), 0.58, 0.26, seed=5)
    hard = Board(Species("hard", 500.0, 12.0), 0.58, 0.26, seed=5)
    assert stroke(hard, "A", seed=1).mean_depth_mm < stroke(soft, "A", seed=1).mean_depth_mm


def test_pressing_hard_at_the_start_digs_and_stalls_more_than_the_demonstration():
    name = "C"
    s = typical_demo_stroke(name)
    u = s.time_s / demo_spec(name).duration_s
    early = s.normal_force_n + 2.0 * s.normal_force_n.max() * np.exp(-((u - 0.15) / 0.08) ** 2)
    fresh = make_board(name, seed=3)
    demo = [stroke(fresh.copy(), name, seed=i) for i in range(10)]
    heavy = [stroke(fresh.copy(), name, force=early, seed=i) for i in range(10)]
    assert sum(r.stalled for r in heavy) >= 8 > sum(r.stalled for r in demo)
    assert np.mean([r.chips_mass_g for r in heavy]) < np.mean([r.chips_mass_g for r in demo])
    assert all(r.stall_position_m < s.along_m[np.searchsorted(u, 0.35)] for r in heavy if r.stalled)
