"""Seeded percentile-bootstrap intervals of a mean: the one resampling routine of the evaluation
(per-method means and paired differences both use it).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from prophec_sim.evaluation.problems import EvaluationError

#: Bootstrap resamples per confidence interval, and the interval's coverage.
BOOTSTRAP_RESAMPLES = 2000


CONFIDENCE_LEVEL = 0.95


@dataclass(frozen=True)
class Estimate:
    """A mean with its percentile-bootstrap confidence interval (NaN when there are no values)."""

    mean: float
    low: float
    high: float
    n: int

    def text(self, digits: int = 2, scale: float = 1.0) -> str:
        if self.n == 0 or not math.isfinite(self.mean):
            return "n/a"
        m, lo, hi = (scale * v for v in (self.mean, self.low, self.high))
        return f"{m:.{digits}f} [{lo:.{digits}f}, {hi:.{digits}f}]"


def bootstrap_mean(
    values: Sequence[float] | np.ndarray,
    rng: np.random.Generator,
    resamples: int = BOOTSTRAP_RESAMPLES,
    level: float = CONFIDENCE_LEVEL,
) -> Estimate:
    """Mean and percentile-bootstrap interval of the finite values (resamples drawn from ``rng``)."""
    if not isinstance(resamples, int) or resamples < 1:
        raise EvaluationError(f"bootstrap resamples: {resamples!r} must be a whole number >= 1")
    if not 0 < level < 1:
        raise EvaluationError(f"confidence level: {level!r} must be in (0, 1)")
    x = np.asarray(values, dtype=float)
    x = x[np.isfinite(x)]
    if x.size == 0:
        return Estimate(math.nan, math.nan, math.nan, 0)
    means = x[rng.integers(0, x.size, size=(resamples, x.size))].mean(axis=1)
    tail = 100.0 * (1.0 - level) / 2.0
    low, high = np.percentile(means, [tail, 100.0 - tail])
    return Estimate(float(x.mean()), float(low), float(high), int(x.size))
