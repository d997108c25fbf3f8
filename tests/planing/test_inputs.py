"""Bad stroke inputs are refused with a message that names the problem."""
import numpy as np
import pytest

from sim.planing import (PlaningInputError, begin_stroke, cut_stroke, make_board, typical_demo_force_profile,
                         typical_demo_stroke)


def arrays():
    s = typical_demo_stroke("B")
    return [s.time_s, s.along_m, s.across_m, s.speed_m_s, s.normal_force_n]


def broken(index, value):
    a = [x.copy() for x in arrays()]
    a[index] = value(a[index])
    return a


@pytest.mark.parametrize("args, word", [
    (broken(1, lambda x: x[:-1]), "differ in length"),
    (broken(4, lambda x: np.where(np.arange(x.size) == 5, np.nan, x)), "normal_force_n contains NaN"),
    (broken(0, lambda x: x[::-1].copy()), "increase strictly"),
    (broken(4, lambda x: x - 100.0), ">= 0"),
    (broken(3, lambda x: x.reshape(1, -1)), "1-D"),
    ([np.array([0.0])] * 5, "at least 2 samples"),
])
def test_bad_stroke_arrays_are_refused(args, word):
    with pytest.raises(PlaningInputError, match=word):
        cut_stroke(make_board("B"), *args, 0.057, seed=0)


@pytest.mark.parametrize("blade", [0.0, -0.1, 2.0, float("nan")])
def test_bad_blade_projection_is_refused(blade):
    with pytest.raises(PlaningInputError, match="blade projection"):
        begin_stroke(make_board("B"), blade)


def test_lane_off_the_board_and_finishing_twice_are_refused():
    with pytest.raises(PlaningInputError, match="off the board"):
        begin_stroke(make_board("D"), 0.03, lane_across_m=0.2)
    stroke = begin_stroke(make_board("B"), 0.057, seed=0)
    stroke.finish(*arrays())
    with pytest.raises(PlaningInputError, match="already finished"):
        stroke.finish(*arrays())


def test_demo_profile_is_a_smooth_bump_and_refuses_bad_input():
    t = np.linspace(-0.2, 1.6, 500)
    force = typical_demo_force_profile("B", t)
    assert force[0] == 0.0 and force[-1] == 0.0 and 20.0 <= force.max() <= 40.0
    with pytest.raises(PlaningInputError, match="finite"):
        typical_demo_force_profile("B", np.array([np.nan]))
    with pytest.raises(PlaningInputError, match="rate_hz"):
        typical_demo_stroke("B", rate_hz=10.0)
    with pytest.raises(PlaningInputError, match="samples"):
        typical_demo_stroke("B", normal_force_n=np.zeros(3))
