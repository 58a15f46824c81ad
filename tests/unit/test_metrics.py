"""Error measures and the Monte Carlo statistics."""

import numpy as np
import pytest

from armlib import metrics


def test_rmse_accuracy_consistency_known_values():
    truth = np.array([[3.0], [-3.0], [3.0], [-3.0]])
    estimate = truth + np.array([[1.0], [-1.0], [1.0], [-1.0]])
    assert metrics.rmse(estimate, truth) == pytest.approx([1.0])
    assert metrics.accuracy(estimate, truth) == pytest.approx([100 * (1 - 1 / 3)])
    spread = np.full((4, 1), 2.0)
    assert metrics.consistency_ratio(estimate, truth, spread) == pytest.approx([0.25])
    assert metrics.mean_spread(spread) == pytest.approx([2.0])


def test_confidence_interval_covers_the_true_mean_95_percent():
    rng = np.random.default_rng(0)
    reps, n = 4000, 12
    x = rng.normal(loc=3.0, scale=2.0, size=(n, reps))
    _, low, high = metrics.mean_interval(x, axis=0)
    coverage = np.mean((low < 3.0) & (3.0 < high))
    # binomial standard error of the coverage over 4000 repetitions is 0.0034
    assert coverage == pytest.approx(0.95, abs=0.012)
    # and a 50 % interval is narrower and covers half as often
    _, low50, high50 = metrics.mean_interval(x, level=0.5, axis=0)
    assert np.mean((low50 < 3.0) & (3.0 < high50)) == pytest.approx(0.5, abs=0.025)


def test_interval_needs_two_samples():
    with pytest.raises(ValueError, match="at least 2 samples"):
        metrics.mean_interval(np.ones(1))


@pytest.mark.parametrize(
    ("shift", "claim", "expected"),
    [(-1.0, "negative", "supported"), (1.0, "negative", "contradicted"),
     (0.0, "negative", "not resolved at this number of seeds"),
     (1.0, "positive", "supported"), (-1.0, "positive", "contradicted"),
     (0.0, "positive", "not resolved at this number of seeds")],
)
def test_verdict_on_planted_differences(shift, claim, expected):
    rng = np.random.default_rng(1)
    diffs = shift + 0.5 * rng.standard_normal(200)
    diffs -= diffs.mean() - shift  # plant the mean exactly
    _, low, high = metrics.mean_interval(diffs)
    assert metrics.verdict(low, high, claim) == expected
