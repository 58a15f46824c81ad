"""Error measures of a run, and the statistics of a Monte Carlo over seeds.

All functions take arrays whose second-to-last axis is time, (..., T, n), and reduce over it.
"Accuracy" is the paper's undefined "96 %"; we define it (docs/setup.md, "Metrics") as
``100 (1 - RMSE / RMS(true value))`` per state.
"""

from __future__ import annotations

import numpy as np
from scipy import special

__all__ = [
    "accuracy",
    "consistency_ratio",
    "mean_interval",
    "mean_spread",
    "rms",
    "rmse",
    "verdict",
]


def rmse(estimate: np.ndarray, truth: np.ndarray) -> np.ndarray:
    """Root-mean-square error over every analysis step. (..., T, n) -> (..., n)."""
    return np.sqrt(np.mean((estimate - truth) ** 2, axis=-2))


def rms(x: np.ndarray) -> np.ndarray:
    """Root-mean-square value over time. (..., T, n) -> (..., n)."""
    return np.sqrt(np.mean(x**2, axis=-2))


def accuracy(estimate: np.ndarray, truth: np.ndarray) -> np.ndarray:
    """Accuracy in percent, 100 (1 - RMSE / RMS(truth)). (..., T, n) -> (..., n)."""
    return 100.0 * (1.0 - rmse(estimate, truth) / rms(truth))


def mean_spread(spread: np.ndarray) -> np.ndarray:
    """Root-mean-square ensemble spread over time. (..., T, n) -> (..., n)."""
    return rms(spread)


def consistency_ratio(estimate: np.ndarray, truth: np.ndarray, spread: np.ndarray) -> np.ndarray:
    """mean(error^2) / mean(spread^2): near 1 for a filter whose spread matches its error.

    (..., T, n) each -> (..., n).
    """
    return np.mean((estimate - truth) ** 2, axis=-2) / np.mean(spread**2, axis=-2)


def mean_interval(samples: np.ndarray, level: float = 0.95, axis: int = 0
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mean and Student-t confidence interval of the mean along ``axis``.

    samples: (..., S, ...) with S >= 2 independent samples. Returns (mean, low, high).
    """
    x = np.asarray(samples, dtype=float)
    n = x.shape[axis]
    if n < 2:
        raise ValueError(f"a confidence interval needs at least 2 samples, got {n}")
    mean = x.mean(axis=axis)
    half = special.stdtrit(n - 1, 0.5 + level / 2.0) * x.std(axis=axis, ddof=1) / np.sqrt(n)
    return mean, mean - half, mean + half


def verdict(low: float, high: float, claim: str = "negative") -> str:
    """Verdict on a claimed sign of a paired difference from its confidence interval.

    claim "negative": the paper says the difference is below zero (e.g. RMSE of EnKF-SR minus
    RMSE of EnKF); "positive": above zero. Returns "supported", "contradicted" or
    "not resolved at this number of seeds".
    """
    if claim not in ("negative", "positive"):
        raise ValueError(f"claim must be 'negative' or 'positive', got {claim!r}")
    below, above = high < 0.0, low > 0.0
    if claim == "positive":
        below, above = above, below
    if below:
        return "supported"
    if above:
        return "contradicted"
    return "not resolved at this number of seeds"
