"""Property-based tests of the square-root analysis (hypothesis): random SPD R, random H and
random ensembles; the posterior covariance identity and the mean update hold every time."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from armlib.filters import analysis_enkf_sr, assimilate, noise_factor


@st.composite
def problems(draw):
    n = draw(st.integers(1, 5))
    m = draw(st.integers(1, 3))
    n_members = draw(st.integers(max(m, 2) + 1, 60))
    seed = draw(st.integers(0, 2**32 - 1))
    scale = draw(st.floats(1e-3, 1e3))
    rng = np.random.default_rng(seed)
    x = rng.standard_normal((n_members, n)) @ rng.standard_normal((n, n)) * scale
    x += rng.standard_normal(n) * scale
    h = rng.standard_normal((m, n))
    a = rng.standard_normal((m, m))
    r = a @ a.T + 0.1 * np.eye(m) * draw(st.floats(1e-2, 1e2))
    z = h @ x.mean(0) + rng.standard_normal(m) * scale
    v = rng.standard_normal((n_members, m)) @ noise_factor(r).T
    return x, h, r, z, v


def _kalman(x, h, r, z):
    a = x - x.mean(0)
    p = a.T @ a / (len(x) - 1)
    k = p @ h.T @ np.linalg.inv(h @ p @ h.T + r)
    return x.mean(0) + k @ (z - h @ x.mean(0)), p - k @ h @ p


@pytest.mark.slow
@settings(max_examples=200, deadline=None)
@given(problems(), st.booleans())
def test_sr_posterior_is_the_kalman_update_of_its_prior(problem, exact):
    x, h, r, z, v = problem
    xa = analysis_enkf_sr(x, h, r, z, v, exact_obs_cov=exact)
    if not exact:  # eq. 28: the centred E E^T / (N - 1) stands for R
        e = v - v.mean(0)
        r = e.T @ e / (len(x) - 1)
    mean, cov = _kalman(x, h, r, z)
    aa = xa - xa.mean(0)
    scale = max(1.0, np.abs(cov).max(), np.abs(x).max() ** 2)
    # Rounding grows with the condition number of the innovation covariance C = H P H^T + R
    # (the m x m eigen form solves with it): over 3000 random problems the errors stayed
    # below 1e-14 cond(C) of the scales below. 1e-12 cond(C), and never looser than 1e-6
    # relative, which a wrong analysis (errors of order 1) cannot pass.
    a = x - x.mean(0)
    c = h @ (a.T @ a / (len(x) - 1)) @ h.T + r
    tol = min(1e-6, 1e-12 * np.linalg.cond(c))
    np.testing.assert_allclose(aa.T @ aa / (len(x) - 1), cov, rtol=0, atol=tol * scale)
    # the mean's scale: the prior's, plus how far the analysis moves it
    reach = np.sqrt(scale) + np.abs(mean - x.mean(0)).max()
    np.testing.assert_allclose(xa.mean(0), mean, rtol=0, atol=tol * reach)
    # anomalies sum to zero about the analysed mean: the transform preserves the mean
    assert np.abs((xa - mean).sum(0)).max() <= tol * reach * len(x)


@settings(max_examples=50, deadline=None)
@given(problems())
def test_sr_with_identity_model_never_increases_variance(problem):
    x, h, r, z, _ = problem
    xa = analysis_enkf_sr(x, h, r, z, exact_obs_cov=True)
    before = np.var(x, axis=0, ddof=1)
    after = np.var(xa, axis=0, ddof=1)
    assert np.all(after <= before * (1 + 1e-9) + 1e-12)


@settings(max_examples=30, deadline=None)
@given(problems(), st.sampled_from(["enkf", "enkf_sr"]))
def test_assimilate_output_is_finite_and_shaped(problem, method):
    x, h, r, z, _ = problem
    obs = np.stack([z, z, z])
    res = assimilate(method, lambda e, _k: e, h, np.zeros((x.shape[1],) * 2), r, x, obs,
                     np.random.default_rng(0))
    assert res.mean.shape == (3, x.shape[1]) and np.all(np.isfinite(res.mean))
    assert np.all(res.spread >= 0)
