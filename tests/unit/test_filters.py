"""The ensemble filters against the exact Kalman filter on linear-Gaussian models."""

import ast
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from oscillator import DT, M0, P0, F, H, Q, R  # noqa: E402, F401
from oscillator import linear as _linear  # noqa: E402
from oscillator import observations as _observations  # noqa: E402
from scipy import stats

from armlib.filters import (
    METHODS,
    Assimilation,
    FilterError,
    Method,
    Registry,
    analysis_enkf,
    analysis_enkf_sr,
    assimilate,
    kalman_filter,
    noise_factor,
)


def _exact_moments(ensemble, mean, cov):
    """Shift and linearly transform an ensemble so its sample mean and covariance are exact."""
    a = ensemble - ensemble.mean(0)
    sample = a.T @ a / (len(a) - 1)
    t = np.linalg.cholesky(cov) @ np.linalg.inv(np.linalg.cholesky(sample))
    return mean + a @ t.T


def test_sr_equals_kalman_exactly_without_process_noise():
    # With Q = 0, a linear model and C = S S^T + (N-1) R, the square-root filter propagates
    # exactly the Kalman mean and covariance of its first guess: no sampling at all.
    z = _observations(40, seed=1)
    ens = _exact_moments(np.random.default_rng(2).standard_normal((30, 2)), M0, P0)
    res = assimilate("enkf_sr", _linear, H, np.zeros((2, 2)), R, ens, z,
                     np.random.default_rng(3), keep_ensembles=True, exact_obs_cov=True)
    means, covs = kalman_filter(F, H, np.zeros((2, 2)), R, M0, P0, z)
    np.testing.assert_allclose(res.mean, means, rtol=0, atol=1e-10)
    a = res.ensembles - res.ensembles.mean(-2, keepdims=True)
    np.testing.assert_allclose(np.swapaxes(a, -1, -2) @ a / 29, covs, rtol=0, atol=1e-10)
    np.testing.assert_allclose(res.spread, np.sqrt(np.diagonal(covs, 0, -2, -1)), atol=1e-10)


@pytest.mark.parametrize("method", ["enkf", "enkf_sr"])
def test_mean_matches_kalman_within_monte_carlo_error(method):
    # M independent filters with N members; the tolerance on their average deviation from the
    # Kalman mean is the Monte Carlo error measured from their own scatter (a t-test at
    # 99.9 %), plus a check that each filter's error has the size sqrt(P / N) predicts.
    steps, n_members, reps = 30, 3000, 8
    z = _observations(steps, seed=4)
    kf_mean, kf_cov = kalman_filter(F, H, Q, R, M0, P0, z)
    dev = []
    for r in range(reps):
        rng = np.random.default_rng(100 + r)
        ens = M0 + rng.standard_normal((n_members, 2)) @ noise_factor(P0).T
        dev.append(assimilate(method, _linear, H, Q, R, ens, z, rng).mean - kf_mean)
    per_rep = np.array(dev).mean(axis=1)                      # (reps, 2) time-averaged
    t_stat = per_rep.mean(0) / (per_rep.std(0, ddof=1) / np.sqrt(reps))
    assert np.all(np.abs(t_stat) < stats.t.ppf(0.9995, reps - 1)), t_stat
    scale = np.sqrt(np.diagonal(kf_cov, 0, -2, -1) / n_members)  # (steps, 2)
    normalized = np.sqrt(np.mean((np.array(dev) / scale) ** 2))
    assert 0.2 < normalized < 3.0, normalized


def _prior(n_members, seed):
    rng = np.random.default_rng(seed)
    mix = np.array([[1.0, 0.3, 0.0], [0.2, 0.8, 0.1], [0.0, 0.5, 1.2]])
    return rng.standard_normal((n_members, 3)) @ mix.T + np.array([0.5, -1.0, 2.0])


H3 = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
R3 = np.array([[0.3, 0.05], [0.05, 0.2]])
Z3 = np.array([0.9, 1.4])


def _kalman_of_ensemble(x, r):
    a = x - x.mean(0)
    p = a.T @ a / (len(x) - 1)
    k = p @ H3.T @ np.linalg.inv(H3 @ p @ H3.T + r)
    return x.mean(0) + k @ (Z3 - H3 @ x.mean(0)), (np.eye(3) - k @ H3) @ p


@pytest.mark.parametrize("exact", [True, False])
def test_sr_analysis_gives_exact_posterior_of_its_own_prior(exact):
    x = _prior(80, seed=5)
    v = np.random.default_rng(6).standard_normal((80, 2)) @ noise_factor(R3).T
    xa = analysis_enkf_sr(x, H3, R3, Z3, v, exact_obs_cov=exact)
    if exact:
        r = R3
    else:  # eq. 28: E E^T / (N - 1) takes the place of R
        e = v - v.mean(0)
        r = e.T @ e / 79
    mean, cov = _kalman_of_ensemble(x, r)
    aa = xa - xa.mean(0)
    np.testing.assert_allclose(aa.T @ aa / 79, cov, rtol=0, atol=1e-10)
    np.testing.assert_allclose(xa.mean(0), mean, rtol=0, atol=1e-10)
    # The transform keeps the anomalies summing to zero around the analysed mean (eq. 29).
    assert np.abs((xa - mean).sum(0)).max() < 1e-12 * 80


def test_sr_analysis_never_builds_an_n_by_n_matrix():
    # 10^5 members: an N x N matrix would need 80 GB; the thin form takes a moment.
    x = np.random.default_rng(7).standard_normal((100_000, 3))
    xa = analysis_enkf_sr(x, H3, R3, Z3, exact_obs_cov=True)
    assert xa.shape == x.shape and np.all(np.isfinite(xa))


def test_enkf_analysis_covariance_matches_statistically():
    n_members = 40_000
    x = _prior(n_members, seed=8)
    v = np.random.default_rng(9).standard_normal((n_members, 2)) @ noise_factor(R3).T
    xa = analysis_enkf(x, H3, R3, Z3, v)
    mean, cov = _kalman_of_ensemble(x, R3)
    aa = xa - xa.mean(0)
    sample = aa.T @ aa / (n_members - 1)
    # Standard error of a sample covariance entry: sqrt((P_ii P_jj + P_ij^2) / N).
    se = np.sqrt((np.outer(np.diag(cov), np.diag(cov)) + cov**2) / n_members)
    assert np.all(np.abs(sample - cov) < 5 * se), (sample - cov) / se
    assert np.all(np.abs(xa.mean(0) - mean) < 5 * np.sqrt(np.diag(cov) / n_members))
    # and it is not the square-root filter: the draws differ from the exact covariance
    assert np.abs(sample - cov).max() > 1e-6


def test_batch_equals_single_runs():
    z = np.stack([_observations(15, seed=s) for s in (10, 11)])
    ens = np.stack([_prior(25, s)[:, :2] for s in (12, 13)])
    for method in ("enkf", "enkf_sr"):
        batch = assimilate(method, _linear, H, Q, R, ens, z,
                           [np.random.default_rng(s) for s in (1, 2)])
        for b, s in enumerate((1, 2)):
            single = assimilate(method, _linear, H, Q, R, ens[b], z[b], np.random.default_rng(s))
            np.testing.assert_array_equal(batch.mean[b], single.mean)
            np.testing.assert_array_equal(batch.spread[b], single.spread)


def test_same_seed_same_bytes_different_seed_different_draws():
    z = _observations(20, seed=14)
    ens = _prior(30, 15)[:, :2]
    runs = [assimilate("enkf", _linear, H, Q, R, ens, z, np.random.default_rng(s)).mean
            for s in (1, 1, 2)]
    assert runs[0].tobytes() == runs[1].tobytes()
    assert not np.array_equal(runs[0], runs[2])


def test_input_ensemble_is_not_modified():
    ens = _prior(10, 16)[:, :2]
    before = ens.copy()
    assimilate("enkf_sr", _linear, H, Q, R, ens, _observations(5, 17), np.random.default_rng(0))
    np.testing.assert_array_equal(ens, before)


def test_nan_ensemble_is_a_named_error():
    def blows_up(x, k):
        return x * (np.inf if k == 3 else 1.0)

    with pytest.raises(FilterError, match=r"enkf_sr: step 3: forecast ensemble is not finite"):
        assimilate("enkf_sr", blows_up, H, Q, R, _prior(10, 18)[:, :2], _observations(6, 19),
                   np.random.default_rng(0))


def test_singular_innovation_covariance_is_a_named_error():
    collapsed = np.ones((10, 2))  # no spread: H P H^T = 0, and R = 0
    with pytest.raises(FilterError, match=r"enkf: step 0: innovation covariance is singular"):
        assimilate("enkf", _linear, H, np.zeros((2, 2)), np.zeros((1, 1)), collapsed,
                   _observations(3, 20), np.random.default_rng(0))


@pytest.mark.parametrize("backend", ["numpy", "numba"])
def test_too_few_members_for_the_sampled_square_root_form_is_one_line(backend):
    # m = 6 observations of 6 states: the sampled C = S S^T + E E^T has rank <= 2 (N - 1)
    n, m, rng = 6, 6, np.random.default_rng(0)
    args = (lambda x, k: x, np.eye(m, n), 0.01 * np.eye(n), 0.1 * np.eye(m))
    z = rng.standard_normal((5, m))
    with pytest.raises(ValueError, match=r"^enkf_sr with the sampled C = S S\^T \+ E E\^T "
                       r"\(eq. 28\): 3 members give it rank at most 2 \(N - 1\) = 4 < 6 "
                       r"observations, so it is singular; use at least 4 members or "
                       r"exact_obs_cov=True \(C = S S\^T \+ \(N - 1\) R\)$"):
        assimilate("enkf_sr", *args, rng.standard_normal((3, n)), z, np.random.default_rng(1),
                   backend=backend)
    # the exact form runs with 3 members, the sampled one from 4 (C then full rank)
    for ensemble, exact in ((rng.standard_normal((3, n)), True),
                            (rng.standard_normal((4, n)), False)):
        out = assimilate("enkf_sr", *args, ensemble, z, np.random.default_rng(1),
                         backend=backend, exact_obs_cov=exact)
        assert np.all(np.isfinite(out.mean))


def test_bad_arguments_are_clear_errors():
    ens, z = _prior(10, 21)[:, :2], _observations(3, 22)
    with pytest.raises(ValueError, match="unknown method 'enkf_x'"):
        assimilate("enkf_x", _linear, H, Q, R, ens, z, np.random.default_rng(0))
    with pytest.raises(ValueError, match="at least 2 members"):
        assimilate("enkf", _linear, H, Q, R, ens[:1], z, np.random.default_rng(0))
    with pytest.raises(ValueError, match="shapes do not fit"):
        assimilate("enkf", _linear, np.eye(2, 3), Q, R, ens, z, np.random.default_rng(0))


def test_method_registry_names_labels_and_order():
    # the paper's two first, the references after them
    assert tuple(METHODS)[:2] == ("enkf", "enkf_sr")
    assert "enkf_sr" in METHODS and METHODS.index("enkf_sr") == 1
    assert [m.label for m in METHODS.values()][:2] == ["EnKF", "EnKF-SR"]
    assert METHODS["enkf"].analysis is analysis_enkf
    assert METHODS["enkf_sr"].kernel == "square_root"


def test_whole_run_method_is_dispatched(monkeypatch):
    # A method that is not an ensemble analysis: assimilate hands it the whole run.
    seen = {}

    def run(transition, H, Q, R, ensemble, observations, rng, **options):
        seen.update(options)
        mean = np.cumsum(observations, axis=-2) @ H
        return Assimilation("mean_of_z", mean, np.ones_like(mean))

    mean_of_z = Method("mean_of_z", "running sum", run=run)
    obs = np.array([[1.0], [2.0], [4.0]])
    args = (None, np.array([[1.0, 0.0]]), np.eye(2), np.eye(1), np.zeros((5, 2)), obs,
            np.random.default_rng(0))
    out = assimilate(mean_of_z, *args, exact_obs_cov=True)  # a Method outside the registry
    np.testing.assert_array_equal(out.mean, [[1.0, 0.0], [3.0, 0.0], [7.0, 0.0]])
    assert seen == {"keep_ensembles": False, "exact_obs_cov": True, "backend": "numpy"}
    assert assimilate(mean_of_z, *args, whole_run=True).mean.shape == (3, 2)
    with pytest.raises(ValueError, match="runs only as a whole run"):
        assimilate(mean_of_z, *args, whole_run=False)
    with pytest.raises(ValueError, match="unknown method 'mean_of_z'; expected one of enkf, "):
        assimilate("mean_of_z", *args)
    with pytest.raises(ValueError, match="either an analysis or a whole-run"):
        Method("neither", "x")
    with pytest.raises(ValueError, match="'enkf' is in the registry twice"):
        Registry([METHODS["enkf"], Method("enkf", "EnKF", analysis_enkf)])
    assert tuple(Registry([mean_of_z, METHODS["enkf"]])) == ("mean_of_z", "enkf")


@pytest.mark.slow
def test_the_core_and_the_dispatcher_import_no_numba():
    # Nothing below armlib.compiled in the import map imports it (test_layers checks that);
    # armlib.filters and armlib.scenario load it only when backend="numba" is asked for.
    root = Path(__file__).resolve().parents[2]
    code = ("import sys, armlib.filters, armlib.scenario, armlib.experiment; "
            "print(sorted(m for m in sys.modules if m.startswith(('armlib.compiled', 'numba'))))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, cwd=root).stdout
    assert out.strip() == "[]"


@pytest.mark.slow
def test_every_method_is_registered_in_one_place():
    from armlib import methods

    assert tuple(methods.METHODS) == ("enkf", "enkf_sr", "pf", "ekf", "ukf", "baseline")
    assert methods.ENSEMBLE_METHODS == ("enkf", "enkf_sr")
    assert methods.REFERENCE_METHODS == ("pf", "ekf", "ukf", "baseline")
    assert methods.METHODS is METHODS
    # written in one place: no module adds to a registry or to a table of backends
    root = Path(__file__).resolve().parents[2] / "armlib"
    for path in root.rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Subscript) and isinstance(node.ctx, ast.Store):
                target = ast.unparse(node.value)
                assert not target.endswith(("METHODS", "BACKENDS", "WHOLE_RUNS")), (path, target)
