import numpy as np
import pytest
from scipy.special import expit

from calibration.clock_alignment import (
    align_to_cycles,
    estimate_clock_offset,
    estimate_delay,
    force_magnitude,
)
from calibration.errors import ClockAlignmentError


def _contact_signal(t):
    """A non-periodic force profile (N): two pushes, a 5 ms tap, then strokes
    starting with a 10 ms onset (contact through a compliant tool)."""
    onset = expit((t - 2.5) / 0.0025)
    return (
        20.0 * np.exp(-(((t - 0.7) / 0.15) ** 2))
        + 35.0 * np.exp(-(((t - 1.9) / 0.3) ** 2))
        + 15.0 * np.exp(-(((t - 1.2) / 0.005) ** 2))
        + (10.0 + 10.0 * np.sin(2 * np.pi * 1.3 * t) ** 2) * onset
    )


@pytest.mark.parametrize("true_delay_s", [0.0073, -0.0021, 0.0, 0.0188])
def test_cross_correlation_recovers_an_injected_delay(true_delay_s):
    rng = np.random.default_rng(1)
    # FRI cycles at 1 kHz; F/T stamps at 1 kHz with 0.2 ms jitter and a phase offset.
    t_fri = np.arange(0.0, 4.0, 0.001)
    t_ft = np.sort(np.arange(0.0003, 4.0, 0.001) + rng.normal(0, 0.0002, 4000))
    est_ext = _contact_signal(t_fri) + rng.normal(0, 0.5, t_fri.size)  # the KRC estimate is noisy
    ft = 1.1 * _contact_signal(t_ft - true_delay_s) + 2.0 + rng.normal(0, 0.05, t_ft.size)
    estimate = estimate_delay(t_fri, est_ext, t_ft, ft, max_delay_s=0.05)
    assert estimate.delay_s == pytest.approx(true_delay_s, abs=0.0002)
    assert estimate.correlation > 0.95
    assert estimate.resolution_s == pytest.approx(0.0001)


def test_delay_beyond_the_search_window_is_reported():
    t = np.arange(0.0, 4.0, 0.001)
    with pytest.raises(ClockAlignmentError, match="search limit"):
        estimate_delay(t, _contact_signal(t), t, _contact_signal(t - 0.08), max_delay_s=0.02)


def test_unrelated_or_flat_signals_are_refused():
    rng = np.random.default_rng(2)
    t = np.arange(0.0, 4.0, 0.001)
    with pytest.raises(ClockAlignmentError, match="does not vary"):
        estimate_delay(t, _contact_signal(t), t, np.full(t.size, 3.0), max_delay_s=0.05)
    with pytest.raises(ClockAlignmentError, match="(correlate only|search limit)"):
        estimate_delay(t, _contact_signal(t), t, rng.normal(size=t.size), max_delay_s=0.05)


def test_too_short_overlap_is_refused():
    t = np.arange(0.0, 0.05, 0.001)
    with pytest.raises(ClockAlignmentError, match="too short"):
        estimate_delay(t, _contact_signal(t), t + 0.04, _contact_signal(t), max_delay_s=0.02)


def test_force_magnitude_of_wrenches():
    np.testing.assert_allclose(force_magnitude([[3, 4, 0, 9, 9, 9], [0, 0, -2, 0, 0, 0]]), [5, 2])


def test_clock_offset_and_drift_from_stamps():
    rng = np.random.default_rng(3)
    remote = 1000.0 + np.arange(20000) * 0.001  # KRC clock, s
    offset, drift = 52.125, 40e-6  # host is ahead by 52.125 s and runs 40 ppm fast
    latency = 0.0002 + rng.exponential(0.0003, remote.size)  # one-way latency >= 0.2 ms
    host = remote + offset + drift * (remote - remote[0]) + latency
    fit = estimate_clock_offset(remote, host)
    assert fit.offset_s == pytest.approx(offset + 0.0002, abs=5e-5)
    assert fit.drift_ppm == pytest.approx(40.0, abs=2.0)
    assert fit.jitter_s == pytest.approx(0.0003, rel=0.1)
    np.testing.assert_allclose(fit.to_host(remote) - host, -(latency - 0.0002), atol=1e-4)


def test_nearest_alignment_picks_the_closest_sample_within_the_gap():
    t = np.array([0.0, 1.0, 2.0, 5.0])
    values = np.array([[0.0], [10.0], [20.0], [50.0]])
    aligned = align_to_cycles(t, values, [0.4, 0.6, 1.9, 3.5, 5.2], max_gap_s=0.5)
    np.testing.assert_array_equal(aligned.valid, [True, True, True, False, True])
    np.testing.assert_array_equal(aligned.values[aligned.valid, 0], [0.0, 10.0, 20.0, 50.0])
    assert np.isnan(aligned.values[3, 0]) and aligned.missing_count == 1


def test_linear_alignment_is_exact_on_a_linear_signal():
    t = np.sort(np.random.default_rng(4).uniform(0.0, 1.0, 900))
    wrenches = np.outer(t, [1.0, 2.0, 3.0, 4.0, 5.0, 6.0]) + [0, 0, 0, 1, 1, 1]
    cycles = np.arange(0.1, 0.9, 0.001)
    aligned = align_to_cycles(t, wrenches, cycles, max_gap_s=0.01, method="linear")
    assert aligned.valid.all()
    np.testing.assert_allclose(aligned.values, np.outer(cycles, [1, 2, 3, 4, 5, 6]) + [0, 0, 0, 1, 1, 1], atol=1e-12)


def test_linear_alignment_marks_gaps_and_outside_cycles():
    t = np.array([0.0, 0.001, 0.002, 0.010, 0.011])
    aligned = align_to_cycles(t, t * 100, [-0.001, 0.0015, 0.006, 0.0105, 0.02], max_gap_s=0.002, method="linear")
    np.testing.assert_array_equal(aligned.valid, [False, True, False, True, False])
    np.testing.assert_allclose(aligned.values[aligned.valid], [0.15, 1.05])


def test_bad_alignment_input_is_refused():
    with pytest.raises(ClockAlignmentError, match="strictly increasing"):
        align_to_cycles([0.0, 0.0, 1.0], np.zeros(3), [0.5], max_gap_s=1.0)
    with pytest.raises(ClockAlignmentError, match="method"):
        align_to_cycles([0.0, 1.0], np.zeros(2), [0.5], max_gap_s=1.0, method="cubic")
    with pytest.raises(ClockAlignmentError, match="one value per time"):
        align_to_cycles([0.0, 1.0], np.zeros(3), [0.5], max_gap_s=1.0)
