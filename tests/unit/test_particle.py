"""The bootstrap particle filter against the exact Kalman filter on a linear-Gaussian model."""

import numpy as np
import pytest
from oscillator import DT, M0, P0, F, H, Q, R  # noqa: E402, F401
from oscillator import linear as _linear  # noqa: E402
from oscillator import observations as _observations  # noqa: E402

from armlib.filters import FilterError, kalman_filter, noise_factor
from armlib.particle import particle_filter, run, systematic_resample


def _prior(count, rngs):
    return np.stack([M0 + g.standard_normal((count, 2)) @ noise_factor(P0).T for g in rngs])


def test_mean_converges_to_kalman_as_particles_grow():
    # Four seeds in one batch; the error is measured in units of the Kalman sd. Monte Carlo
    # theory: ~10x smaller for 100x particles; asked: at least 3x, and small at P = 10^4.
    steps, seeds = 30, (1, 2, 3, 4)
    z = _observations(steps, seed=4)
    km, kc = kalman_filter(F, H, Q, R, M0, P0, z)
    sd = np.sqrt(np.diagonal(kc, 0, -2, -1))
    errors = {}
    for count in (100, 10_000):
        rngs = [np.random.default_rng(s) for s in seeds]
        res = particle_filter(_linear, H, Q, R, _prior(count, rngs),
                              np.broadcast_to(z, (len(seeds),) + z.shape), rngs)
        errors[count] = np.sqrt(np.mean(((res.mean - km) / sd) ** 2))
        spread_error = np.sqrt(np.mean(((res.spread - sd) / sd) ** 2))
    assert errors[100] / errors[10_000] > 3.0, errors
    assert errors[10_000] < 0.08, errors
    assert spread_error < 0.05, spread_error


def test_batch_equals_single_runs_bitwise():
    z = np.stack([_observations(25, seed=s) for s in (10, 11, 12)])
    seeds = (5, 6, 7)
    ens = _prior(300, [np.random.default_rng(s + 50) for s in seeds])
    for options in ({}, {"resample_threshold": 1.0, "roughening": 0.2}):
        batch = particle_filter(_linear, H, Q, R, ens, z,
                                [np.random.default_rng(s) for s in seeds],
                                keep_ensembles=True, **options)
        if not options:  # it did resample (threshold 0.5): duplicated particles appear
            assert min(len(np.unique(e[:, 1])) for e in batch.ensembles[0]) < 300
        for b, s in enumerate(seeds):
            single = particle_filter(_linear, H, Q, R, ens[b], z[b], np.random.default_rng(s),
                                     keep_ensembles=True, **options)
            assert batch.mean[b].tobytes() == single.mean.tobytes()
            assert batch.spread[b].tobytes() == single.spread.tobytes()
            assert batch.ensembles[b].tobytes() == single.ensembles.tobytes()


def test_same_seed_same_bytes_different_seed_different_draws():
    z = _observations(20, seed=14)
    ens = _prior(100, [np.random.default_rng(0)])[0]
    runs = [particle_filter(_linear, H, Q, R, ens, z, np.random.default_rng(s)).mean
            for s in (1, 1, 2)]
    assert runs[0].tobytes() == runs[1].tobytes()
    assert not np.array_equal(runs[0], runs[2])


def test_adapter_is_the_filter_and_input_is_not_modified():
    z = _observations(10, seed=15)
    ens = _prior(50, [np.random.default_rng(0)])[0]
    before = ens.copy()
    a = run(_linear, H, Q, R, ens, z, np.random.default_rng(3), resample_threshold=0.3)
    b = particle_filter(_linear, H, Q, R, ens, z, np.random.default_rng(3),
                        resample_threshold=0.3)
    np.testing.assert_array_equal(a.mean, b.mean)
    np.testing.assert_array_equal(ens, before)
    assert a.method == "pf" and a.mean.shape == (10, 2)


def test_systematic_resampling_counts():
    # Systematic resampling picks particle i floor(P w_i) or ceil(P w_i) times, row by row.
    rng = np.random.default_rng(8)
    w = rng.random((5, 37)) ** 4
    w[2, 5:] = 0.0
    w /= w.sum(-1, keepdims=True)
    idx = systematic_resample(w, rng.random(5))
    counts = np.stack([np.bincount(row, minlength=37) for row in idx])
    assert np.all(counts >= np.floor(37 * w) - 1e-9) and np.all(counts <= np.ceil(37 * w) + 1e-9)
    assert np.all(idx[2] < 5)
    assert np.all(np.diff(idx, axis=-1) >= 0)


def test_impossible_observation_is_a_named_error():
    z = _observations(5, seed=16)
    z[3] = 1e200  # every weight underflows to exp(-inf)
    with pytest.raises(FilterError, match=r"pf: step 3: all particle weights vanished"):
        particle_filter(_linear, H, Q, R, _prior(20, [np.random.default_rng(0)])[0], z,
                        np.random.default_rng(1))
