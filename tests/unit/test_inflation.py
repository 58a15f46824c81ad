"""Inflation and the random mean-preserving rotation (armlib.inflation) against the published
scores of the standard benchmark for them: Lorenz-96 with 40 variables, all observed, as in
Sakov & Oke (2008), Table 1 (the scores as DAPPER's mods/Lorenz96/sakov2008.py lists them:
perturbed-observation EnKF, N = 40, inflation 1.06: analysis RMSE 0.22; square-root EnKF,
N = 24, inflation 1.013 and rotation: 0.18; climatology 3.6)."""

import numpy as np
import pytest
from scipy.stats import ortho_group  # noqa: F401  (its import cost, once, outside the runs)

from armlib.filters import assimilate
from armlib.inflation import PostAnalysis, mean_preserving_rotation

NX, FORCING, DT = 40, 8.0, 0.05
STEPS, BURN_IN = 1000, 400  # 50 time units, the first 20 not scored (DAPPER's settings)


def _tendency(x):
    return (np.roll(x, -1, -1) - np.roll(x, 2, -1)) * np.roll(x, 1, -1) - x + FORCING


def lorenz96(x, k=0):
    """One RK4 step of dt = 0.05 of Lorenz-96 for states (..., 40)."""
    k1 = _tendency(x)
    k2 = _tendency(x + DT / 2 * k1)
    k3 = _tendency(x + DT / 2 * k2)
    return x + DT / 6 * (k1 + 2 * k2 + 2 * k3 + _tendency(x + DT * k3))


def _rmse(method, n_members, inflation, rotate, seed=3, steps=STEPS, burn_in=BURN_IN):
    """The mean analysis RMSE (over the variables, then the scored steps) of one run."""
    rng = np.random.default_rng(seed)
    x = FORCING + rng.standard_normal(NX)
    for _ in range(2000):  # onto the attractor
        x = lorenz96(x)
    truth = np.empty((steps + 1, NX))
    truth[0] = x
    for k in range(steps):
        truth[k + 1] = lorenz96(truth[k])
    observations = truth[1:] + rng.standard_normal((steps, NX))  # R = I
    first_guess = truth[0] + rng.standard_normal((n_members, NX))
    out = assimilate(method, lorenz96, np.eye(NX), np.zeros((NX, NX)), np.eye(NX), first_guess,
                     observations, np.random.default_rng(seed + 1), backend="numba",
                     exact_obs_cov=True, inflation=inflation, rotate=rotate)
    return np.sqrt(np.mean((out.mean - truth[1:]) ** 2, axis=-1))[burn_in:].mean()


@pytest.mark.slow
def test_the_published_lorenz96_scores_with_inflation_and_rotation():
    enkf = _rmse("enkf", 40, 1.06, False)
    sr = _rmse("enkf_sr", 24, 1.013, True)
    assert 0.20 < enkf < 0.24, enkf  # published 0.22
    assert 0.16 < sr < 0.20, sr      # published 0.18, with fewer members
    assert sr < enkf
    # without inflation the same EnKF loses the truth: an error of the climatology's order
    assert _rmse("enkf", 40, 1.0, False, steps=400, burn_in=200) > 2.0


def test_a_rotation_keeps_the_mean_and_the_covariance():
    rng = np.random.default_rng(0)
    for n_members in (2, 3, 30):
        omega = mean_preserving_rotation(n_members, rng)
        np.testing.assert_allclose(omega @ omega.T, np.eye(n_members), atol=1e-13)
        np.testing.assert_allclose(omega @ np.ones(n_members), np.ones(n_members), atol=1e-13)
    ensemble = rng.standard_normal((2, 30, 5)) + 3.0
    spread = ensemble.std(axis=-2, ddof=1)
    out, out_spread = PostAnalysis(1.1, [np.random.default_rng(1), np.random.default_rng(2)])(
        ensemble, spread)
    np.testing.assert_allclose(out.mean(axis=-2), ensemble.mean(axis=-2), atol=1e-13)
    a, b = (e - e.mean(axis=-2, keepdims=True) for e in (ensemble, out))
    np.testing.assert_allclose(np.swapaxes(b, -1, -2) @ b, 1.1**2 * np.swapaxes(a, -1, -2) @ a,
                               rtol=1e-12)
    np.testing.assert_allclose(out_spread, out.std(axis=-2, ddof=1), rtol=1e-12)
    assert not np.allclose(b, 1.1 * a)  # the members were mixed


@pytest.mark.slow
def test_the_options_leave_the_filters_noise_alone_and_are_checked():
    rng = np.random.default_rng(5)
    truth = rng.standard_normal((30, NX))
    args = (lorenz96, np.eye(NX), 0.01 * np.eye(NX), np.eye(NX), rng.standard_normal((20, NX)),
            truth)
    plain = assimilate("enkf_sr", *args, np.random.default_rng(1), exact_obs_cov=True)
    rotated = assimilate("enkf_sr", *args, np.random.default_rng(1), exact_obs_cov=True,
                         inflation=1.0, rotate=True)
    # one step: a rotation keeps the analysed mean; later steps differ (the members differ)
    np.testing.assert_allclose(rotated.mean[0], plain.mean[0], rtol=1e-12)
    assert not np.allclose(rotated.mean[5:], plain.mean[5:])
    for options, message in (({"inflation": 0.9}, "inflation must be a finite number >= 1"),
                             ({"rotate": True}, "rotate applies to enkf_sr"),
                             ({"inflation": 1.1, "whole_run": True}, "per-step loop")):
        with pytest.raises(ValueError, match=message):
            assimilate("enkf" if "rotate" in options else "enkf_sr", *args,
                       np.random.default_rng(1), exact_obs_cov=True, **options)
    with pytest.raises(ValueError, match="apply to the ensemble filters, not to 'ukf'"):
        assimilate("ukf", *args, np.random.default_rng(1), inflation=1.1)
