"""The compiled whole run (armlib.compiled.whole_run) against the compiled per-step path.

Both draw the same normals from the same Generators in the same order, so every number, and
the Generators' states after the run, must be equal to the last bit.
"""

import dataclasses

import numpy as np
import pytest
from helpers import arm_problem

from armlib import chain, compiled, filters
from armlib.compiled import whole_run
from armlib.filters import FilterError
from armlib.pipeline import dofgrid


def _one(g):
    return g if len(g) > 1 else g[0]


def _both(*args, rngs, **kwargs):
    """(whole run, per-step run) of filters.assimilate(backend="numba"), and their Generators;
    and the default path's (the whole run's) numbers."""
    g_whole, g_step, g_default = rngs(), rngs(), rngs()
    whole = filters.assimilate(*args, _one(g_whole), backend="numba", whole_run=True, **kwargs)
    step = filters.assimilate(*args, _one(g_step), backend="numba", whole_run=False, **kwargs)
    default = filters.assimilate(*args, _one(g_default), backend="numba", **kwargs)
    np.testing.assert_array_equal(default.mean, whole.mean)
    _same_states(g_default, g_whole)
    return whole, step, g_whole, g_step


def _same_states(a, b):
    assert [g.bit_generator.state for g in a] == [g.bit_generator.state for g in b]


@pytest.mark.parametrize("method", ["enkf", "enkf_sr"])
@pytest.mark.parametrize("exact", [False, True])
def test_whole_run_is_the_step_path_to_the_bit(setup, method, exact):
    # 150 steps: two full noise chunks and a partial one; the free arm and the reach (torque).
    for scenario, seeds, n_members in (("free", [1], 300), ("reach", [3, 4, 5], 40)):
        sc, obs, ens, rngs = arm_problem(setup, scenario, n_members, seeds, 1.5)
        n_ = setup.noise
        single = len(seeds) == 1
        args = (method, sc.transition, n_.H, n_.Q, n_.R, ens[0] if single else ens,
                obs[0] if single else obs)
        whole, step, g_whole, g_step = _both(*args, rngs=rngs, keep_ensembles=True,
                                             exact_obs_cov=exact)
        np.testing.assert_array_equal(whole.mean, step.mean)
        np.testing.assert_array_equal(whole.spread, step.spread)
        np.testing.assert_array_equal(whole.ensembles, step.ensembles)
        _same_states(g_whole, g_step)


def test_whole_run_batch_is_threads_independent(setup, monkeypatch):
    # A batch big enough to be split over the threads, member by member.
    sc, obs, ens, rngs = arm_problem(setup, "free", 1100, [1, 2, 3, 4], 0.7)
    n_ = setup.noise
    outs = []
    for n_threads in (1, 2, 3):
        monkeypatch.setattr(compiled.threads, "THREADS", n_threads)
        g = rngs()
        outs.append((filters.assimilate("enkf", sc.transition, n_.H, n_.Q, n_.R, ens, obs, g,
                                        backend="numba").mean, g))
    for mean, g in outs[1:]:
        np.testing.assert_array_equal(mean, outs[0][0])
        _same_states(g, outs[0][1])


@pytest.mark.filterwarnings("ignore:invalid value:RuntimeWarning")
@pytest.mark.parametrize("method", ["enkf", "enkf_sr"])
def test_whole_run_faults_are_the_step_path_s(setup, method):
    # A fault at a step of the second noise chunk: the same message (method, step, cause) and
    # the Generators left as the per-step path leaves them.
    sc, obs, ens, rngs = arm_problem(setup, "free", 30, [1, 2, 3], 1.0)
    n_ = setup.noise
    bad_obs = obs.copy()
    bad_obs[2, 70] = np.inf                  # member 2: C fine, analysed ensemble not finite
    bad_obs[1, 90] = np.nan                  # a later fault of member 1 must not win
    singular = ens.copy()
    singular[0] = singular[0, :1]            # member 0 collapsed, no noise: C singular at 0
    cases = ((ens, bad_obs, n_.Q, n_.R, "step 70"), (singular, obs, 0.0 * n_.Q, 0.0 * n_.R,
                                                     "step 0"))
    for e, o, Q, R, where in cases:
        messages, states = [], []
        for whole in (True, False):
            g = rngs()
            with pytest.raises(FilterError) as info:
                filters.assimilate(method, sc.transition, n_.H, Q, R, e, o, g, backend="numba",
                                   whole_run=whole)
            messages.append(str(info.value))
            states.append([x.bit_generator.state for x in g])
        assert messages[0] == messages[1]
        assert f"{method}: {where}:" in messages[0]
        assert states[0] == states[1]


def test_whole_run_declines_what_it_cannot_do_exactly(setup):
    n_ = setup.noise
    assert whole_run.exact_product(filters.noise_factor(n_.Q))
    assert whole_run.exact_product(filters.noise_factor(n_.R))
    full = np.array([[2.0, 0.5], [0.5, 1.0]])
    assert not whole_run.exact_product(filters.noise_factor(full))
    sc, obs, ens, _ = arm_problem(setup, "free", 20, [1, 2], 0.1)
    method = filters.METHODS["enkf"]
    qf, rf = filters.noise_factor(n_.Q), filters.noise_factor(n_.R)
    g = np.random.default_rng(0)
    shared = [g, np.random.Generator(g.bit_generator)]
    assert whole_run.assimilate_whole(method, sc.transition, n_.H, n_.R, qf, rf, ens, obs,
                                      shared) is None
    assert whole_run.assimilate_whole(method, sc.transition, n_.H, n_.R, qf,
                                      filters.noise_factor(full), ens, obs,
                                      [np.random.default_rng(i) for i in range(2)]) is None
    assert whole_run.assimilate_whole(method, lambda x, k: x, n_.H, n_.R, qf, rf, ens, obs,
                                      [np.random.default_rng(i) for i in range(2)]) is None
    # ... and the per-step path then runs, with the numpy path's numbers; whole_run=True says
    # in one line that there is no whole run
    args = ("enkf", sc.transition, n_.H, n_.Q, full, ens, obs)
    with pytest.raises(ValueError, match="whole_run=True: backend 'numba' has no whole run"):
        filters.assimilate(*args, [np.random.default_rng(i) for i in range(2)],
                           backend="numba", whole_run=True)
    got = filters.assimilate(*args, [np.random.default_rng(i) for i in range(2)],
                             backend="numba")
    ref = filters.assimilate(*args, [np.random.default_rng(i) for i in range(2)])
    np.testing.assert_allclose(got.mean, ref.mean, rtol=1e-10, atol=1e-12)


def _chain_problem(setup, links, n_members, seeds, duration, driven):
    """The multi-DOF study's free chain at ``links`` links (dofgrid.dof_setup), as arm_problem
    gives the arm's; ``driven``: with random stage torques (T, 3, n) in its transition."""
    point = dofgrid.dof_setup(setup, links)
    sc, obs, ens, rngs = arm_problem(point, "free", n_members, seeds, duration)
    transition = sc.transition_on("numba")
    if driven:
        taus = np.random.default_rng(7).normal(0.0, 0.5, (sc.steps, 3, links))
        transition = dataclasses.replace(transition, tau_stages=taus)
    return transition, point.noise, obs, ens, rngs


@pytest.mark.parametrize("method", ["enkf", "enkf_sr"])
@pytest.mark.parametrize("exact", [False, True])
def test_a_chain_s_whole_run_is_the_step_path_to_the_bit(setup, method, exact):
    # three links free, one seed; four links driven, a batch of two; 120 steps (two chunks)
    for links, seeds, driven in ((3, [1], False), (4, [2, 3], True)):
        transition, n_, obs, ens, rngs = _chain_problem(setup, links, 12, seeds, 1.2, driven)
        single = len(seeds) == 1
        args = (method, transition, n_.H, n_.Q, n_.R, ens[0] if single else ens,
                obs[0] if single else obs)
        whole, step, g_whole, g_step = _both(*args, rngs=rngs, keep_ensembles=True,
                                             exact_obs_cov=exact)
        assert whole.mean.shape[-1] == 2 * links
        np.testing.assert_array_equal(whole.mean, step.mean)
        np.testing.assert_array_equal(whole.spread, step.spread)
        np.testing.assert_array_equal(whole.ensembles, step.ensembles)
        _same_states(g_whole, g_step)
        # and it is the filter: the numpy path's numbers to rounding (grown over 120 steps)
        ref = filters.assimilate(*args, _one(rngs()), exact_obs_cov=exact)
        np.testing.assert_allclose(whole.mean, ref.mean, rtol=1e-7, atol=1e-7)


def test_a_chain_s_whole_run_declines_the_numpy_rk4(setup):
    transition, n_, obs, ens, rngs = _chain_problem(setup, 3, 8, [1], 0.2, False)
    numpy_rk4 = dataclasses.replace(transition, rk4=chain.rk4_chain)
    qf, rf = filters.noise_factor(n_.Q), filters.noise_factor(n_.R)
    method = filters.METHODS["enkf"]
    assert whole_run.assimilate_whole(method, numpy_rk4, n_.H, n_.R, qf, rf, ens, obs,
                                      rngs()) is None
    assert whole_run.assimilate_whole(method, transition, n_.H[:, :4], n_.R, qf, rf, ens, obs,
                                      rngs()) is None  # states that are not the chain's
    args = ("enkf", numpy_rk4, n_.H, n_.Q, n_.R, ens[0], obs[0])
    with pytest.raises(ValueError, match="whole_run=True: backend 'numba' has no whole run"):
        filters.assimilate(*args, rngs()[0], backend="numba", whole_run=True)
    got = filters.assimilate(*args, rngs()[0], backend="numba")  # the per-step path
    step = filters.assimilate(*args, rngs()[0], backend="numba", whole_run=False)
    np.testing.assert_array_equal(got.mean, step.mean)


def test_a_chain_s_rk4_in_threads_is_the_one_thread_numbers(monkeypatch):
    from armlib.compiled import chain as fast

    c = chain.Chain(m=[1.0, 0.8, 0.5], L=[0.3, 0.25, 0.2], Lg=[0.15, 0.12, 0.1],
                    I=[0.0075, 0.004, 0.002], B=0.05 * np.eye(3), gravity=9.81)
    x = np.random.default_rng(3).normal(size=(5, 41, 6))  # 205 members: split from 64 on
    tau = np.random.default_rng(4).normal(size=(3, 3))
    outs = []
    for n_threads in (1, 2, 3):
        monkeypatch.setattr(compiled.threads, "THREADS", n_threads)
        outs.append(fast.rk4_chain(x, c, 0.01, tau))
    for out in outs[1:]:
        np.testing.assert_array_equal(out, outs[0])
    np.testing.assert_allclose(outs[0], chain.rk4_chain(x, c, 0.01, tau), rtol=1e-13,
                               atol=1e-13)


def test_one_large_chain_ensemble_runs_the_per_step_path_unless_told(setup, monkeypatch):
    # same numbers either way; by default the faster path: one ensemble of 64 or more members
    # on two threads or more is the per-step loop (its RK4 split by members)
    monkeypatch.setattr(compiled.threads, "THREADS", 2)
    transition, n_, obs, ens, rngs = _chain_problem(setup, 3, 64, [1], 0.1, False)
    qf, rf = filters.noise_factor(n_.Q), filters.noise_factor(n_.R)
    method = filters.METHODS["enkf"]
    args = (method, transition, n_.H, n_.R, qf, rf, ens[0], obs[0])
    assert whole_run.assimilate_whole(*args, rngs()) is None
    assert whole_run.assimilate_whole(*args, rngs(), required=True) is not None
    assert whole_run.assimilate_whole(method, transition, n_.H, n_.R, qf, rf, ens[0, :63],
                                      obs[0], rngs()) is not None
    monkeypatch.setattr(compiled.threads, "THREADS", 1)
    assert whole_run.assimilate_whole(*args, rngs()) is not None
