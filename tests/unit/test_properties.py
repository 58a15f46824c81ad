"""Property-based tests of the square-root analysis (hypothesis): random SPD R, random H and
random ensembles; the posterior covariance identity and the mean update hold every time."""

import numpy as np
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
    np.testing.assert_allclose(aa.T @ aa / (len(x) - 1), cov, rtol=0, atol=1e-9 * scale)
    # 1e-8: the m x m eigen form (C and X2 X2^T eigen-decomposed) loses up to ~1e-9 relative
    # on ill-conditioned random problems (N = 4 members, m = 3 observations)
    np.testing.assert_allclose(xa.mean(0), mean, rtol=0, atol=1e-8 * np.sqrt(scale))
    # anomalies sum to zero about the analysed mean: the transform preserves the mean
    assert np.abs((xa - mean).sum(0)).max() <= 1e-9 * np.sqrt(scale) * len(x)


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
