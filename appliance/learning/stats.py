"""One-sided Mann-Whitney U tests and the Table 3.1-style report (thesis 3.5, LEARNING.md 11).

Table 3.1 compares the chip weight (grams) of the imitated policy IP with the updated
policies UP1, UP2: mean per policy and p-values of "first < second" at the 1 % level.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping, Sequence

import numpy as np
import scipy.stats

from .errors import LearningError

SIGNIFICANCE_LEVEL = 0.01


def mann_whitney_less(first, second) -> float:
    """p-value of the one-sided Mann-Whitney U test that `first` tends to be smaller than
    `second` (alternative 'less'; exact for small samples without ties, asymptotic otherwise,
    scipy's default choice)."""
    a = np.asarray(first, dtype=float).reshape(-1)
    b = np.asarray(second, dtype=float).reshape(-1)
    if a.size < 1 or b.size < 1 or not (np.all(np.isfinite(a)) and np.all(np.isfinite(b))):
        raise LearningError("Mann-Whitney U needs two non-empty finite samples")
    return float(scipy.stats.mannwhitneyu(a, b, alternative="less").pvalue)


@dataclass(frozen=True)
class Comparison:
    first: str
    second: str
    p_value: float
    significant: bool


@dataclass(frozen=True)
class PolicyReport:
    """One board's row: means per policy and the pairwise one-sided comparisons."""
    label: str
    means: dict[str, float]
    counts: dict[str, int]
    comparisons: tuple[Comparison, ...]

    def format(self) -> str:
        """A text row like Table 3.1: label, means, then p(first<second) with * if < 1 %."""
        means = " ".join(f"{name}={value:.2f}(n={self.counts[name]})" for name, value in self.means.items())
        tests = " ".join(f"p({c.first}<{c.second})={c.p_value:.2g}{'*' if c.significant else ''}"
                         for c in self.comparisons)
        return f"{self.label}: {means} {tests}"


def policy_report(label: str, samples: Mapping[str, Sequence[float]],
                  comparisons: Sequence[tuple[str, str]] | None = None,
                  level: float = SIGNIFICANCE_LEVEL) -> PolicyReport:
    """Means of each policy's samples and one-sided tests for each (first, second) pair
    (default: every earlier policy against every later one, in the mapping's order)."""
    names = list(samples)
    if len(names) < 2:
        raise LearningError("a policy report needs at least two policies")
    pairs = comparisons or [(names[i], names[j]) for i in range(len(names)) for j in range(i + 1, len(names))]
    for first, second in pairs:
        if first not in samples or second not in samples:
            raise LearningError(f"comparison ({first}, {second}) names an unknown policy")
    tests = tuple(Comparison(first, second, p, p < level)
                  for first, second in pairs
                  for p in [mann_whitney_less(samples[first], samples[second])])
    return PolicyReport(label, {n: float(np.mean(samples[n])) for n in names},
                        {n: len(samples[n]) for n in names}, tests)
