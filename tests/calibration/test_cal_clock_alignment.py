import numpy as np
import pytest

from calibration.clock_alignment import align_to_cycles, estimate_clock_offset
from calibration.errors import ClockAlignmentError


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
