"""The calibration recovers known noise levels and initial velocities from synthetic "paper"
numbers made with them."""

import numpy as np
import pytest

from armlib import calibration
from armlib.pipeline import params

SEEDS = list(range(1000, 1008))


@pytest.fixture(scope="module")
def base():
    return params.load()


def _evaluate(base, names, duration=2.0, ensemble_size=50):
    def evaluate(values):
        point = params.variant(base, **dict(zip(names, map(float, values), strict=True)))
        return calibration.monte_carlo_means(point, method="enkf", ensemble_size=ensemble_size,
                                             seeds=SEEDS, duration=duration)
    return evaluate


@pytest.mark.slow
def test_fit_recovers_planted_initial_velocities(base):
    # the synthetic paper: our Monte Carlo at known initial velocities (one of them negative)
    names = ("omega0_1", "omega0_2")
    known = np.array([0.4, -1.3])
    evaluate = _evaluate(base, names, duration=1.0, ensemble_size=30)
    targets, _ = evaluate(known)
    fit = calibration.fit(evaluate, targets, [1.0, -0.7], names, lower=[0.02, -5.0],
                          upper=[5.0, -0.02], max_evaluations=30)
    assert fit.success, fit.message
    assert fit.max_relative_deviation < 1e-3
    assert np.all(np.sign(fit.values) == np.sign(known))
    assert np.all(np.abs(fit.values / known - 1) < 0.02), fit.values
    assert np.all(np.abs(fit.values - known) <= np.maximum(3 * fit.sd, 0.01 * np.abs(known)))
    assert not fit.at_bound.any() and not fit.near_singular
    assert 1.0 <= fit.condition < calibration.NEAR_SINGULAR
    assert fit.as_dict()["near_singular"] is False


def test_fit_flags_a_bound_and_a_singular_jacobian():
    # one target, two parameters of which only the first matters: the second cannot be told
    # apart (singular Jacobian); a target beyond the first's bound leaves it there
    def evaluate(v):
        return np.array([v[0] ** 2]), np.array([1e-3])

    fit = calibration.fit(evaluate, [4.0], [1.0, -1.0], ["a", "b"], lower=[0.1, -3.0],
                          upper=[1.5, -0.1])
    assert fit.at_bound[0] and fit.values[0] == pytest.approx(1.5)
    assert fit.condition == np.inf and fit.near_singular
    assert fit.values[1] == pytest.approx(-1.0)


@pytest.mark.slow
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


def test_fit_refuses_a_zero_start_and_bounds_of_the_other_sign():
    with pytest.raises(ValueError, match="nonzero"):
        calibration.fit(lambda v: (v, v), [1.0], [0.0], ["x"])
    with pytest.raises(ValueError, match="sign"):
        calibration.fit(lambda v: (v, v), [1.0], [-1.0], ["x"], lower=[-2.0], upper=[0.5])


def test_condition_number():
    assert calibration.condition_number(np.diag([2.0, 0.5])) == pytest.approx(4.0)
    assert calibration.condition_number(np.ones((1, 2))) == np.inf
    assert calibration.condition_number(np.zeros((2, 2))) == np.inf
