"""EKF and UKF: equal to the exact Kalman filter on a linear model, to filterpy on the arm."""

import numpy as np
import pytest
from filterpy.kalman import ExtendedKalmanFilter, MerweScaledSigmaPoints, UnscentedKalmanFilter

from armlib.experiment import generators
from armlib.filters import kalman_filter, noise_factor
from armlib.kalman import (
    complex_step_jacobian,
    extended_kalman_filter,
    finite_difference_jacobian,
    prior_from_ensemble,
    prior_from_guess,
    run_ekf,
    run_ukf,
    unscented_kalman_filter,
)
from armlib.scenario import Noise, first_guess, make_free, simulate

# A linear model with a full (non-diagonal) Q and two observed components of three.
F = np.array([[1.0, 0.1, 0.0], [-0.05, 0.98, 0.1], [0.0, -0.1, 0.95]])
H = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
Q = np.array([[1e-4, 2e-5, 0.0], [2e-5, 4e-4, 1e-5], [0.0, 1e-5, 2e-4]])
R = np.diag([0.05**2, 0.08**2])
M0, P0 = np.array([0.5, -0.2, 1.0]), np.diag([0.3, 0.6, 0.2]) ** 2


def _linear(x, _k):
    return x @ F.T


def _observations(steps, seed):
    rng = np.random.default_rng(seed)
    x, zs = M0 + noise_factor(P0) @ rng.standard_normal(3), []
    for _ in range(steps):
        x = F @ x + noise_factor(Q) @ rng.standard_normal(3)
        zs.append(H @ x + noise_factor(R) @ rng.standard_normal(2))
    return np.array(zs)


def _close(a, b, rel):
    """Means (T, n): |a - b| within rel of b's largest magnitude, per state component."""
    scale = np.abs(b).max(0)
    assert np.all(np.abs(a - b) <= rel * scale), (np.abs(a - b) / scale).max(0)


def _close_cov(a, b, rel):
    """Covariances (T, n, n): |a_ij - b_ij| within rel of max over time of sqrt(b_ii b_jj)."""
    sd = np.sqrt(np.diagonal(b, 0, -2, -1))
    scale = (sd[:, :, None] * sd[:, None, :]).max(0)
    assert np.all(np.abs(a - b) <= rel * scale), (np.abs(a - b) / scale).max(0)


@pytest.mark.parametrize("which", ["ekf", "ekf_analytic", "ukf", "ukf_scaled"])
def test_linear_model_equals_exact_kalman(which):
    z = _observations(60, seed=1)
    km, kc = kalman_filter(F, H, Q, R, M0, P0, z)
    if which == "ekf":
        res = extended_kalman_filter(_linear, H, Q, R, M0, P0, z)
    elif which == "ekf_analytic":
        res = extended_kalman_filter(_linear, H, Q, R, M0, P0, z,
                                     jacobian=lambda x, _k: np.broadcast_to(F, x.shape + (3,)))
    elif which == "ukf":
        res = unscented_kalman_filter(_linear, H, Q, R, M0, P0, z)
    else:
        res = unscented_kalman_filter(_linear, H, Q, R, M0, P0, z, alpha=0.3, kappa=0.0)
    np.testing.assert_allclose(res.mean, km, rtol=0, atol=1e-10)
    _close_cov(res.cov, kc, 1e-10)
    np.testing.assert_allclose(res.spread, np.sqrt(np.diagonal(kc, 0, -2, -1)), atol=1e-10)


@pytest.mark.parametrize("estimator", [extended_kalman_filter, unscented_kalman_filter])
def test_batch_equals_single_runs(estimator):
    z = np.stack([_observations(20, seed=s) for s in (2, 3)])
    m0 = np.stack([M0, M0 + 0.1])
    batch = estimator(_linear, H, Q, R, m0, P0, z)
    for b in range(2):
        single = estimator(_linear, H, Q, R, m0[b], P0, z[b])
        np.testing.assert_allclose(batch.mean[b], single.mean, rtol=1e-13, atol=1e-15)
        np.testing.assert_allclose(batch.cov[b], single.cov, rtol=1e-13, atol=1e-18)


# The arm, as in tests/conftest.py, free from (pi/4, pi/2) with (1, -1) rad/s, 100 steps.
STEPS = 100


@pytest.fixture(scope="module")
def problem(arm):
    scenario = make_free(arm, (np.pi / 4, np.pi / 2), (1.0, -1.0), 0.01, STEPS * 0.01)
    noise = Noise()
    truth = simulate(scenario, noise, generators(1000)[0])
    mean0, cov0 = prior_from_guess(truth.z[0], noise)
    return scenario.transition, noise, mean0, cov0, truth.z[1:]


def _filterpy_ekf(f, jac, noise, mean0, cov0, z):
    class Ekf(ExtendedKalmanFilter):
        def predict_x(self, u=0):
            self.x = f(self.x[None, :, 0], self.k)[0][:, None]

    ekf = Ekf(4, 2)
    ekf.x, ekf.P, ekf.Q, ekf.R = mean0[:, None].copy(), cov0.copy(), noise.Q, noise.R
    out = []
    for k, zk in enumerate(z):  # filterpy: F set before predict, then update with z_k
        ekf.k, ekf.F = k, jac(ekf.x[:, 0], k)
        ekf.predict()
        ekf.update(zk[:, None], lambda _x: noise.H, lambda x: noise.H @ x)
        out.append((ekf.x[:, 0].copy(), ekf.P.copy()))
    return np.array([o[0] for o in out]), np.array([o[1] for o in out])


@pytest.mark.parametrize("jacobian", ["finite_difference", "complex_step"])
def test_ekf_equals_filterpy_on_the_arm(problem, jacobian):
    f, noise, mean0, cov0, z = problem
    if jacobian == "finite_difference":
        def jac(x, k):
            return finite_difference_jacobian(f, x, k)
        ours = extended_kalman_filter(f, noise.H, noise.Q, noise.R, mean0, cov0, z)
    else:
        def jac(x, k):
            return complex_step_jacobian(f, x, k)
        ours = extended_kalman_filter(f, noise.H, noise.Q, noise.R, mean0, cov0, z,
                                      jacobian=jac)
    means, covs = _filterpy_ekf(f, jac, noise, mean0, cov0, z)
    _close(ours.mean, means, 1e-10)
    # A central difference's rounding, eps |f| / h ~ 4e-11, changes with any 1-ulp change of
    # x (filterpy inverts S, we solve): its covariances agree to ~2e-10, the exact
    # (complex-step) Jacobian's to 1e-10.
    _close_cov(ours.cov, covs, 1e-9 if jacobian == "finite_difference" else 1e-10)


@pytest.mark.parametrize(("alpha", "beta", "kappa"), [(1.0, 2.0, 0.0), (0.5, 2.0, -1.0)])
def test_ukf_equals_filterpy_on_the_arm(problem, alpha, beta, kappa):
    f, noise, mean0, cov0, z = problem
    step = {"k": 0}
    points = MerweScaledSigmaPoints(4, alpha=alpha, beta=beta, kappa=kappa)
    ukf = UnscentedKalmanFilter(4, 2, 0.01, hx=lambda x: noise.H @ x,
                                fx=lambda x, _dt: f(x[None], step["k"])[0], points=points)
    ukf.x, ukf.P, ukf.Q, ukf.R = mean0.copy(), cov0.copy(), noise.Q, noise.R
    means, covs = [], []
    for k, zk in enumerate(z):
        step["k"] = k
        ukf.predict()
        ukf.update(zk)
        means.append(ukf.x.copy())
        covs.append(ukf.P.copy())
    ours = unscented_kalman_filter(f, noise.H, noise.Q, noise.R, mean0, cov0, z,
                                   alpha=alpha, beta=beta, kappa=kappa)
    _close(ours.mean, np.array(means), 1e-10)
    _close_cov(ours.cov, np.array(covs), 1e-10)


def test_jacobians_agree_on_the_arm(problem):
    f, _, _, _, _ = problem
    x = np.array([[0.8, 1.5, 1.0, -1.0], [0.1, -0.4, -2.0, 3.0]])
    exact = complex_step_jacobian(f, x, 0)
    np.testing.assert_allclose(finite_difference_jacobian(f, x, 0), exact, rtol=0, atol=1e-9)
    for b in range(2):  # batch rows equal single calls
        np.testing.assert_allclose(complex_step_jacobian(f, x[b], 0), exact[b], rtol=1e-15)


def test_prior_from_guess_is_the_first_guess_distribution():
    noise = Noise()
    z0 = np.array([0.7, 1.6])
    mean, cov = prior_from_guess(z0, noise)
    np.testing.assert_array_equal(mean, [0.7, 1.6, 0.0, 0.0])
    np.testing.assert_array_equal(cov, np.diag(noise.guess_sigma**2))
    ens = first_guess(z0, noise, 20_000, np.random.default_rng(0))
    m, c = prior_from_ensemble(ens)
    assert np.all(np.abs(m - mean) < 4 * noise.guess_sigma / np.sqrt(20_000))
    np.testing.assert_allclose(c, cov, atol=0.03)
    batch_mean, batch_cov = prior_from_guess(np.stack([z0, z0 + 1]), noise)
    assert batch_mean.shape == (2, 4) and batch_cov.shape == (2, 4, 4)


@pytest.mark.parametrize(("adapter", "estimator"), [(run_ekf, extended_kalman_filter),
                                                    (run_ukf, unscented_kalman_filter)])
def test_adapters_start_from_the_ensemble_moments(adapter, estimator):
    z = _observations(15, seed=4)
    ens = M0 + np.random.default_rng(5).standard_normal((40, 3)) @ noise_factor(P0).T
    a = adapter(_linear, H, Q, R, ens, z, np.random.default_rng(0))
    m0, c0 = prior_from_ensemble(ens)
    b = estimator(_linear, H, Q, R, m0, c0, z)
    np.testing.assert_array_equal(a.mean, b.mean)
    assert a.mean.shape == (15, 3)
