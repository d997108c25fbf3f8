"""The emulated lab scale: resolution, noise and refusals."""
import numpy as np
import pytest

from sim.planing import EmulatedScale, PlaningInputError, cut_stroke, make_board, typical_demo_stroke


def test_noiseless_reading_is_the_mass_rounded_to_the_resolution():
    scale = EmulatedScale(resolution_g=0.01, noise_g=0.0)
    assert scale.weigh(0.8649) == 0.86
    assert scale.weigh(0.8651) == 0.87
    assert scale.weigh(0.0) == 0.0
    assert EmulatedScale(resolution_g=0.1, noise_g=0.0).weigh(0.26) == 0.3


def test_readings_sit_on_the_resolution_grid_and_scatter_with_the_stated_noise():
    scale = EmulatedScale(resolution_g=0.01, noise_g=0.02, seed=3)
    readings = np.array([scale.weigh(0.5) for _ in range(4000)])
    np.testing.assert_allclose(readings * 100, np.round(readings * 100), atol=1e-9)
    assert readings.mean() == pytest.approx(0.5, abs=0.002)
    assert readings.std() == pytest.approx(np.sqrt(0.02**2 + 0.01**2 / 12), rel=0.06)
    assert scale.last_reading_g == readings[-1]


def test_same_seed_same_readings_and_never_negative():
    a, b = EmulatedScale(noise_g=0.05, seed=1), EmulatedScale(noise_g=0.05, seed=1)
    assert [a.weigh(0.01) for _ in range(50)] == [b.weigh(0.01) for _ in range(50)]
    assert min(a.weigh(0.0) for _ in range(200)) == 0.0


def test_weighs_the_chips_of_a_stroke_result():
    s = typical_demo_stroke("D")
    result = cut_stroke(make_board("D"), s.time_s, s.along_m, s.across_m, s.speed_m_s, s.normal_force_n,
                        0.029, seed=0)
    assert EmulatedScale(noise_g=0.0).weigh(result) == round(result.chips_mass_g, 2)


@pytest.mark.parametrize("mass, word", [(-0.1, ">= 0"), (float("nan"), ">= 0"), (500.0, "capacity")])
def test_bad_loads_are_refused(mass, word):
    with pytest.raises(PlaningInputError, match=word):
        EmulatedScale().weigh(mass)


def test_reading_an_empty_pan_and_bad_settings_are_refused():
    scale = EmulatedScale()
    with pytest.raises(PlaningInputError, match="nothing on the scale"):
        scale.read_g()
    scale.weigh(0.3)
    scale.clear()
    with pytest.raises(PlaningInputError, match="nothing on the scale"):
        scale.read_g()
    with pytest.raises(PlaningInputError, match="resolution_g"):
        EmulatedScale(resolution_g=0.0)
    with pytest.raises(PlaningInputError, match="noise_g"):
        EmulatedScale(noise_g=-1.0)
