"""Dataset statistics as LeRobot 0.6.1 computes them (``lerobot/datasets/compute_stats.py``).

Per episode and feature (values (N, D); a 1-D feature is one column):

- ``min``, ``max``, ``mean``; ``std = sqrt(max(0, mean(x^2) - mean(x)^2))``
  (population, from moments); ``count = [N]``; arithmetic in the dtype
  ``result_type(dtype, float32)`` (float32 features stay float32);
- quantiles ``q01 q10 q50 q90 q99`` from a 5000-bin histogram per column
  with edges ``linspace(min - 1e-10, max + 1e-10, 5001)``: the first bin
  whose cumulative count reaches ``q N``, linearly interpolated inside that
  bin by the count still missing (the lower edge if the bin is empty; the
  first / last edge at the ends). These are not the exact sample quantiles:
  they are what LeRobot's normalisers see, within a bin width of them;
- fewer than 2 frames: ``std`` from ``np.std`` and every quantile = ``mean``.

Across episodes (``meta/stats.json``) LeRobot folds each new episode into
the running statistics: min of mins, max of maxes, count-weighted mean,
the parallel-algorithm variance ``sum(n (std^2 + (mean - total_mean)^2)) / N``,
and each quantile as the COUNT-WEIGHTED MEAN of the episodes' quantiles
(not a quantile of the pooled frames). :func:`aggregate_stats` folds the
same way, episode by episode.

LeRobot computes these over the values it buffers while recording:
features as stored (float32 vectors), ``timestamp`` as the float64
``frame_index / fps``, indices as int64, flags as bool.
"""
from __future__ import annotations

from functools import reduce

import numpy as np

QUANTILES = (0.01, 0.10, 0.50, 0.90, 0.99)
QUANTILE_KEYS = tuple(f"q{int(q * 100):02d}" for q in QUANTILES)
QUANTILE_BINS = 5000
STAT_KEYS = ("min", "max", "mean", "std", "count", *QUANTILE_KEYS)
_EDGE_PAD = 1e-10


def _histogram_quantiles(column: np.ndarray, low, high) -> list:
    """The QUANTILES of one column from its 5000-bin histogram (see the module docstring)."""
    edges = np.linspace(low - _EDGE_PAD, high + _EDGE_PAD, QUANTILE_BINS + 1)
    cumulative = np.cumsum(np.histogram(column, bins=edges)[0].astype(np.float64))
    out = []
    for q in QUANTILES:
        target = q * len(column)
        i = int(np.searchsorted(cumulative, target))
        if i == 0:
            out.append(edges[0])
        elif i >= len(cumulative):
            out.append(edges[-1])
        elif cumulative[i] == cumulative[i - 1]:
            out.append(edges[i])
        else:
            below = cumulative[i - 1]
            out.append(edges[i] + (target - below) / (cumulative[i] - below) * (edges[i + 1] - edges[i]))
    return out


def feature_stats(values: np.ndarray) -> dict[str, np.ndarray]:
    """Statistics of one feature over one episode: each (D,) (``count`` (1,)); a 1-D feature gives (1,)."""
    x = np.asarray(values)
    n = x.shape[0]
    x = x.reshape(n, -1)
    x = x.astype(np.result_type(x.dtype, np.float32), copy=False)
    if n < 2:
        mean = np.mean(x, axis=0)
        stats = {"min": np.min(x, axis=0), "max": np.max(x, axis=0), "mean": mean, "std": np.std(x, axis=0)}
        stats.update({key: mean.copy() for key in QUANTILE_KEYS})
    else:
        low, high = np.min(x, axis=0), np.max(x, axis=0)
        mean, mean_of_squares = np.mean(x, axis=0), np.mean(x**2, axis=0)
        stats = {"min": low, "max": high, "mean": mean, "std": np.sqrt(np.maximum(0, mean_of_squares - mean**2))}
        per_column = [_histogram_quantiles(x[:, j], low[j], high[j]) for j in range(x.shape[1])]
        for k, key in enumerate(QUANTILE_KEYS):
            stats[key] = np.array([quantiles[k] for quantiles in per_column])
    stats["count"] = np.array([n])
    return {key: stats[key] for key in STAT_KEYS}


def episode_stats(columns: dict[str, np.ndarray]) -> dict[str, dict[str, np.ndarray]]:
    return {name: feature_stats(values) for name, values in columns.items()}


def _merge_feature(a: dict[str, np.ndarray], b: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    means = np.stack([a["mean"], b["mean"]])
    variances = np.stack([a["std"] ** 2, b["std"] ** 2])
    counts = np.stack([a["count"], b["count"]])
    total = counts.sum(axis=0)
    while counts.ndim < means.ndim:
        counts = np.expand_dims(counts, axis=-1)
    mean = (means * counts).sum(axis=0) / total
    variance = ((variances + (means - mean) ** 2) * counts).sum(axis=0) / total
    merged = {
        "min": np.min(np.stack([a["min"], b["min"]]), axis=0),
        "max": np.max(np.stack([a["max"], b["max"]]), axis=0),
        "mean": mean,
        "std": np.sqrt(variance),
        "count": total,
    }
    for key in QUANTILE_KEYS:
        merged[key] = (np.stack([a[key], b[key]]) * counts).sum(axis=0) / total
    return merged


def _merge(a: dict[str, dict], b: dict[str, dict]) -> dict[str, dict]:
    return {name: _merge_feature(a[name], b[name]) if name in a and name in b else (a.get(name) or b[name])
            for name in {**a, **b}}


def aggregate_stats(per_episode: list[dict[str, dict[str, np.ndarray]]]) -> dict[str, dict[str, np.ndarray]]:
    """The dataset's statistics from its episodes', folded in episode order as LeRobot does."""
    if not per_episode:
        raise ValueError("no episode statistics to aggregate")
    return reduce(_merge, per_episode)


def as_json(stats: dict[str, dict[str, np.ndarray]]) -> dict:
    return {name: {key: np.asarray(value).tolist() for key, value in feature.items()} for name, feature in stats.items()}
