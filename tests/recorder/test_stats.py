"""The export's dataset statistics follow LeRobot 0.6.1's definitions (recorder/export/stats.py), checked
with numpy against closed forms: histogram quantiles, moments, and the fold across episodes."""
import numpy as np
import pytest

from recorder.export.stats import QUANTILE_BINS, STAT_KEYS, aggregate_stats, feature_stats


def test_quantiles_come_from_a_5000_bin_histogram_not_the_exact_sample_quantiles():
    # Fifty zeros and fifty ones: bin 0 holds every zero, the last bin every one.
    x = np.array([0.0] * 50 + [1.0] * 50)
    stats = feature_stats(x)
    low, high = 0.0 - 1e-10, 1.0 + 1e-10
    width = (high - low) / QUANTILE_BINS
    # q01, q10 and q50: the cumulative count reaches q*N inside the first bin, whose lower edge is returned.
    for key in ("q01", "q10", "q50"):
        assert stats[key] == pytest.approx([low], abs=1e-15)
    # q90: 40 of the 50 counts still missing in the last bin: 80 % of the way through it.
    assert stats["q90"] == pytest.approx([high - width + 0.8 * width], abs=1e-12)
    assert stats["q99"] == pytest.approx([high - width + 0.98 * width], abs=1e-12)
    assert np.median(x) == 0.5  # what an exact quantile would say instead


def test_quantiles_lie_within_one_bin_of_the_order_statistic():
    rng = np.random.default_rng(3)
    x = np.column_stack((rng.normal(2.0, 3.0, 20_000), rng.exponential(1.0, 20_000)))
    stats = feature_stats(x)
    width = (x.max(axis=0) - x.min(axis=0)) / QUANTILE_BINS
    for key, q in (("q01", 0.01), ("q10", 0.10), ("q50", 0.50), ("q90", 0.90), ("q99", 0.99)):
        order = np.quantile(x, q, axis=0, method="inverted_cdf")
        assert np.all(np.abs(stats[key] - order) <= width + 1e-12), key


def test_moments_dtypes_and_shapes():
    rng = np.random.default_rng(4)
    state = rng.normal(0.0, 1.0, (1000, 13)).astype(np.float32)
    stats = feature_stats(state)
    assert list(stats) == list(STAT_KEYS)
    assert stats["mean"].dtype == np.float32 and stats["std"].dtype == np.float32  # float32 stays float32
    np.testing.assert_array_equal(stats["mean"], np.mean(state, axis=0))
    np.testing.assert_array_equal(stats["std"], np.sqrt(np.maximum(0, np.mean(state**2, axis=0) - np.mean(state, axis=0) ** 2)))
    np.testing.assert_allclose(stats["std"], state.std(axis=0), rtol=1e-4)  # population std
    np.testing.assert_array_equal(stats["min"], state.min(axis=0))
    assert stats["count"].tolist() == [1000] and stats["q50"].shape == (13,)
    index = feature_stats(np.arange(7, dtype=np.int64))  # a 1-D feature is one column, computed in float64
    assert index["mean"].shape == (1,) and index["mean"].dtype == np.float64 and index["mean"][0] == 3.0
    flags = feature_stats(np.array([True, False, False, False]))
    assert flags["mean"][0] == 0.25 and flags["max"][0] == 1.0
    single = feature_stats(np.array([[1.0, 2.0]]))  # fewer than 2 frames: quantiles are the mean
    assert single["q01"].tolist() == single["q99"].tolist() == [1.0, 2.0] and single["std"].tolist() == [0.0, 0.0]


def test_episodes_fold_into_the_dataset_statistics_as_lerobot_does():
    rng = np.random.default_rng(5)
    a, b, c = rng.normal(0, 1, (300, 3)), rng.normal(5, 2, (700, 3)), rng.normal(-1, 0.5, (50, 3))
    episodes = [{"action": feature_stats(x)} for x in (a, b, c)]
    total = aggregate_stats(episodes)["action"]
    pooled = np.concatenate((a, b, c))
    np.testing.assert_allclose(total["mean"], pooled.mean(axis=0), rtol=1e-12)
    np.testing.assert_allclose(total["std"], pooled.std(axis=0), rtol=1e-12)  # the parallel algorithm is exact
    np.testing.assert_array_equal(total["min"], pooled.min(axis=0))
    assert total["count"].tolist() == [1050]
    # Quantiles: the count-weighted mean of the episodes' quantiles, not a quantile of the pooled frames.
    weighted = (300 * episodes[0]["action"]["q99"] + 700 * episodes[1]["action"]["q99"] + 50 * episodes[2]["action"]["q99"]) / 1050
    np.testing.assert_allclose(total["q99"], weighted, rtol=1e-12)
    assert not np.allclose(total["q99"], feature_stats(pooled)["q99"], rtol=1e-3)
