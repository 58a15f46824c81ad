"""The calibration recovers known noise levels from synthetic "paper" numbers made with them."""

import numpy as np
import pytest

from armlib import calibration
from armlib.pipeline import params

SEEDS = list(range(1000, 1008))


@pytest.fixture(scope="module")
def base():
    return params.load()


def _evaluate(base, names):
    def evaluate(values):
        point = params.variant(base, **dict(zip(names, map(float, values), strict=True)))
        return calibration.monte_carlo_means(point, method="enkf", ensemble_size=50,
                                             seeds=SEEDS, duration=2.0)
    return evaluate


def test_fit_recovers_known_noise_levels(base):
    names = ("r_sd", "q_sd")
    known = np.array([0.01, 0.004])
    evaluate = _evaluate(base, names)
    targets, _ = evaluate(known)  # the synthetic paper: our Monte Carlo at known levels
    fit = calibration.fit(evaluate, targets, [0.004, 0.0012], names, lower=[1e-4, 1e-5],
                          upper=[0.2, 0.05], max_evaluations=40)
    assert fit.success, fit.message
    assert fit.max_relative_deviation < 1e-3
    assert np.all(np.abs(fit.values - known) <= np.maximum(3 * fit.sd, 0.03 * known)), (
        fit.values, fit.sd)
    assert np.all(np.abs(fit.values / known - 1) < 0.05)
    assert np.all(fit.sd > 0) and fit.jacobian.shape == (2, 2)
    assert fit.as_dict()["names"] == ["r_sd", "q_sd"]


def test_noise_variant_sets_levels_and_keeps_the_rest(base):
    n = calibration.noise_variant(base.noise, r_sd=0.01, q_sd=0.002, guess_omega_sd=0.3)
    np.testing.assert_allclose(n.R, 1e-4 * np.eye(2))
    np.testing.assert_allclose(np.diag(n.Q), [0, 0, 4e-6, 4e-6])
    np.testing.assert_allclose(n.guess_sigma, [0.05, 0.05, 0.3, 0.3])
    assert n.H is base.noise.H
    same = calibration.noise_variant(base.noise)
    np.testing.assert_array_equal(same.R, base.noise.R)


def test_fit_refuses_nonpositive_start():
    with pytest.raises(ValueError, match="positive"):
        calibration.fit(lambda v: (v, v), [1.0], [0.0], ["x"])
