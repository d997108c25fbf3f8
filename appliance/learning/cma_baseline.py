"""CMA-ES baseline for the policy-search comparisons, through the `cma` package.

Only the explored dimensions' weights are searched; the others stay at their initial value.
Batch ask/tell on costs (lower is better).
"""
from __future__ import annotations

from typing import Sequence

import numpy as np

from .errors import LearningError
from .exploration import AdmissibleDraws


class CMABaseline:
    """CMA-ES on (D, N) weights. sigma0: initial step size (weight units); popsize: rollouts
    per generation; seed: cma's seed (must be positive for reproducibility)."""

    def __init__(self, weights: np.ndarray, explored: Sequence[int], sigma0: float,
                 popsize: int = 10, seed: int = 1):
        try:
            import cma
        except ImportError:  # test-only dependency
            raise LearningError("the CMA-ES baseline needs the 'cma' package "
                                "(pip install cma)") from None
        self.initial = np.asarray(weights, dtype=float).copy()
        self.explored = tuple(sorted(int(d) for d in explored))
        if not self.explored or max(self.explored) >= self.initial.shape[0]:
            raise LearningError(f"explored dimensions {self.explored} do not fit weights "
                                f"of shape {self.initial.shape}")
        start = self.initial[list(self.explored)].reshape(-1)
        self._strategy = cma.CMAEvolutionStrategy(
            start, sigma0, {"popsize": int(popsize), "seed": int(seed) + 1, "verbose": -9})
        self._candidates: list[np.ndarray] | None = None

    @property
    def weights(self) -> np.ndarray:
        """Current mean (D, N)."""
        return self._expand(self._strategy.mean)

    def ask(self, draws: AdmissibleDraws | None = None, number: int | None = None) -> np.ndarray:
        """Candidate weights (popsize, D, N), or the first `number` of them (the last batch of
        a budget; it cannot be told). With draws, a candidate the check refuses is replaced by
        a new one from the same generation's distribution (cma's ask(1))."""
        self._candidates = list(self._strategy.ask())[:number]
        if draws is not None:
            self._candidates = [draws.draw(lambda: self._strategy.ask(1)[0], first=c, weights_of=self._expand)
                                for c in self._candidates]
        return np.stack([self._expand(c) for c in self._candidates])

    def tell(self, costs) -> None:
        if self._candidates is None:
            raise LearningError("call ask() before tell()")
        values = np.asarray(costs, dtype=float).reshape(-1)
        if values.shape[0] != len(self._candidates):
            raise LearningError(f"tell needs {len(self._candidates)} costs, got {values.shape[0]}")
        self._strategy.tell(self._candidates, values.tolist())
        self._candidates = None

    def _expand(self, flat: np.ndarray) -> np.ndarray:
        weights = self.initial.copy()
        weights[list(self.explored)] = np.asarray(flat).reshape(len(self.explored), -1)
        return weights
