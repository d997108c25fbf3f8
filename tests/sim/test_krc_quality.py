"""Link-quality grading of the emulated KRC, on a fake clock."""
import math

import pytest

from drivers.fri.codec import FriQuality
from sim.krc_quality import GradeThresholds, LinkQualityGrader, QualityConfig, QualityConfigError

CYCLE = 0.001


def run(grader, latencies_s, t0=0.0):
    """One measurement per cycle; latency None = never answered. Returns the stats after each."""
    out = []
    t = t0
    for i, lat in enumerate(latencies_s):
        grader.on_sent(i % 65536, t)
        if lat is not None:
            grader.on_answer(i % 65536, t + lat)
        t += CYCLE
        s = grader.grade(t)
        out.append((s.quality, s.answer_rate, s.latency_s, s.jitter_s, s.miss_rate, s.miss_counter))
    return out


def test_unacceptable_until_window_shown_then_perfect():
    grader = LinkQualityGrader(QualityConfig.for_cycle(CYCLE))
    stats = run(grader, [100e-6] * 120)
    assert [q for q, *_ in stats[:99]] == [FriQuality.UNACCEPTABLE] * 99
    assert stats[99][0] == FriQuality.PERFECT
    quality, answer, latency, jitter, miss, counter = stats[-1]
    assert answer == 1.0 and miss == 0.0 and counter == 0
    assert latency == pytest.approx(100e-6) and jitter == pytest.approx(0.0, abs=1e-9)


def test_latency_and_jitter_are_mean_and_std_over_the_window():
    grader = LinkQualityGrader(QualityConfig.for_cycle(CYCLE))
    stats = run(grader, [100e-6, 300e-6] * 100)
    _, _, latency, jitter, _, _ = stats[-1]
    assert latency == pytest.approx(200e-6, rel=1e-6)
    assert jitter == pytest.approx(100e-6, rel=1e-6)
    assert stats[-1][0] == FriQuality.PERFECT  # 0.2 ms mean, 0.1 ms std: within 0.3 / 0.2 cycle


def test_slow_answers_grade_ok_not_perfect():
    grader = LinkQualityGrader(QualityConfig.for_cycle(CYCLE))
    stats = run(grader, [500e-6] * 150)
    assert stats[-1][0] == FriQuality.OK


def test_ten_percent_unanswered_degrades_to_bad():
    grader = LinkQualityGrader(QualityConfig.for_cycle(CYCLE))
    pattern = ([100e-6] * 9 + [None]) * 20
    stats = run(grader, pattern)
    quality, answer, _, _, miss, counter = stats[-1]
    assert answer == pytest.approx(0.9) and miss == pytest.approx(0.1)
    assert counter == 20
    assert quality == FriQuality.BAD


def test_late_answer_counts_as_answered_but_missed():
    grader = LinkQualityGrader(QualityConfig.for_cycle(CYCLE))
    stats = run(grader, [2.5e-3] * 100)  # each answer arrives 2.5 cycles late
    _, answer, latency, _, miss, counter = stats[-1]
    assert miss == pytest.approx(1.0)
    assert latency == pytest.approx(2.5e-3)
    assert answer == 1.0
    assert counter == 100
    assert stats[-1][0] == FriQuality.UNACCEPTABLE


def test_duplicate_answers_count_once():
    grader = LinkQualityGrader(QualityConfig.for_cycle(CYCLE, min_samples=1))
    grader.on_sent(7, 0.0)
    grader.on_answer(7, 100e-6)
    grader.on_answer(7, 900e-6)
    s = grader.grade(0.001)
    assert s.latency_s == pytest.approx(100e-6) and s.answer_rate == 1.0


def test_answers_to_unknown_sequence_numbers_are_ignored():
    grader = LinkQualityGrader(QualityConfig.for_cycle(CYCLE, min_samples=1))
    grader.on_sent(1, 0.0)
    grader.on_answer(999, 50e-6)
    s = grader.grade(0.002)
    assert s.answer_rate == 0.0 and s.miss_rate == 1.0 and s.miss_counter == 1


def test_window_forgets_old_losses():
    grader = LinkQualityGrader(QualityConfig.for_cycle(CYCLE))
    stats = run(grader, [None] * 50 + [100e-6] * 200)
    assert stats[120][0] == FriQuality.BAD  # 29 losses still in the window: answer rate 0.71
    assert stats[-1][0] == FriQuality.PERFECT and stats[-1][5] == 50


def test_thresholds_are_configurable():
    strict = GradeThresholds(min_answer_rate=1.0, max_latency_s=50e-6, max_jitter_s=10e-6, max_miss_rate=0.0)
    config = QualityConfig.for_cycle(CYCLE, perfect=strict)
    grader = LinkQualityGrader(config)
    assert run(grader, [100e-6] * 120)[-1][0] == FriQuality.OK


def test_bad_settings_raise_clear_errors():
    with pytest.raises(QualityConfigError, match="min_answer_rate"):
        GradeThresholds(1.5, 1e-3, 1e-3, 0.0)
    with pytest.raises(QualityConfigError, match="max_latency_s"):
        GradeThresholds(0.9, 0.0, 1e-3, 0.0)
    with pytest.raises(QualityConfigError, match="min_samples"):
        QualityConfig.for_cycle(CYCLE, min_samples=500)
    with pytest.raises(QualityConfigError, match="cycle"):
        QualityConfig.for_cycle(0.0)
    assert math.isclose(QualityConfig.for_cycle(0.004).ok.max_latency_s, 0.6 * 0.004)
