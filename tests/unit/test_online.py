"""armlib.online.Estimator: the same numbers as filters.assimilate, bit for bit, one step at a
time; bad input refused without a trace; reset starts over."""

import dataclasses

import numpy as np
import pytest

from armlib import filters
from armlib.arm import ArmTransition
from armlib.experiment import generators
from armlib.filters import FilterError
from armlib.online import Estimator
from armlib.scenario import first_guess, simulate

N = 20
STEPS = 130  # two full noise chunks of 64 and a partial one


def _problem(setup, scenario, steps=STEPS, seed=5):
    sc = setup.scenario(scenario, steps * 0.01)
    truth_rng, filter_rng = generators(seed)
    truth = simulate(sc, setup.noise, truth_rng)
    return sc, truth, filter_rng.bit_generator.state


def _rng(state):
    g = np.random.default_rng()
    g.bit_generator.state = state
    return g


def _run(est, truth, taus=None, steps=None):
    outs = [est.step(truth.z[k + 1], None if taus is None else taus[k])
            for k in range(steps or len(truth.z) - 1)]
    return np.array([o.mean for o in outs]), np.array([o.spread for o in outs])


def _same_bits(a, b):
    assert a.shape == b.shape and a.tobytes() == b.tobytes()


@pytest.mark.parametrize("backend", ["numpy", "numba"])
@pytest.mark.parametrize("method", list(filters.METHODS))
@pytest.mark.parametrize("scenario", ["free", "reach"])
def test_online_is_assimilate_to_the_bit(setup, scenario, method, backend):
    sc, truth, state = _problem(setup, scenario)
    n_ = setup.noise
    g = _rng(state)
    ens = first_guess(truth.z[0], n_, N, g)
    ref = filters.assimilate(method, sc.transition, n_.H, n_.Q, n_.R, ens, truth.z[1:], g,
                             backend=backend)
    # the scenario's own torque schedule (tau=None), with the horizon: every step equal
    est = Estimator(method, sc.transition, n_, N, _rng(state), truth.z[0], backend=backend,
                    horizon=sc.steps)
    mean, spread = _run(est, truth)
    _same_bits(mean, ref.mean)
    _same_bits(spread, ref.spread)
    assert est.k == sc.steps
    with pytest.raises(ValueError, match="horizon of 130 steps is used up"):
        est.step(truth.z[-1])
    # an arm without a schedule, fed each step's torque; no horizon: chunks of 64 forever,
    # equal over the full chunks (and everywhere for the references, which draw no chunks)
    bare = ArmTransition(sc.arm, sc.dt)
    est = Estimator(method, bare, n_, N, _rng(state), truth.z[0], backend=backend)
    mean, spread = _run(est, truth, sc.tau_stages)
    _same_bits(mean[:128], ref.mean[:128])
    _same_bits(spread[:128], ref.spread[:128])
    if method not in ("enkf", "enkf_sr"):
        _same_bits(mean, ref.mean)


@pytest.mark.parametrize("method", ["enkf", "enkf_sr"])
def test_no_horizon_equals_assimilate_over_a_multiple_of_the_chunk(setup, method):
    sc, truth, state = _problem(setup, "free", 128)
    n_ = setup.noise
    g = _rng(state)
    ens = first_guess(truth.z[0], n_, N, g)
    ref = filters.assimilate(method, sc.transition, n_.H, n_.Q, n_.R, ens, truth.z[1:], g,
                             backend="numba")
    mean, spread = _run(Estimator(method, sc.transition, n_, N, _rng(state), truth.z[0],
                                  backend="numba"), truth)
    _same_bits(mean, ref.mean)
    _same_bits(spread, ref.spread)


@pytest.mark.parametrize("backend", ["numpy", "numba"])
def test_idle_draws_ahead_without_changing_the_numbers(setup, backend):
    sc, truth, state = _problem(setup, "free", 130)
    n_ = setup.noise
    plain = Estimator("enkf_sr", sc.transition, n_, N, _rng(state), truth.z[0],
                      backend=backend, horizon=130)
    eager = Estimator("enkf_sr", sc.transition, n_, N, _rng(state), truth.z[0],
                      backend=backend, horizon=130)
    for k in range(130):
        eager.idle()
        if k % 7 == 0:
            eager.idle()  # twice: the share is drawn once
        if k in (10, 64):  # a failed step after idle() is rewound to after it
            with np.errstate(all="ignore"), pytest.raises(FilterError):
                eager.step(truth.z[k + 1], np.full(2, 1e300))
        _same_bits(eager.step(truth.z[k + 1]).mean, plain.step(truth.z[k + 1]).mean)
    eager.idle()  # past the horizon: nothing
    assert eager.rng.bit_generator.state == plain.rng.bit_generator.state


def test_a_torque_held_over_the_interval_is_three_equal_stages(setup):
    sc, truth, state = _problem(setup, "free", 20)
    bare, n_ = ArmTransition(sc.arm, sc.dt), setup.noise
    tau = np.array([0.3, -0.1])
    for backend in ("numpy", "numba"):
        held = Estimator("enkf", bare, n_, N, _rng(state), truth.z[0], backend=backend)
        staged = Estimator("enkf", bare, n_, N, _rng(state), truth.z[0], backend=backend)
        for k in range(20):
            a = held.step(truth.z[k + 1], tau)
            b = staged.step(truth.z[k + 1], np.tile(tau, (3, 1)))
            _same_bits(a.mean, b.mean)
        free = Estimator("enkf", bare, n_, N, _rng(state), truth.z[0], backend=backend)
        assert not np.array_equal(free.step(truth.z[1]).mean, held.reset() or
                                  held.step(truth.z[1], tau).mean)


def _bad_calls(m=2):
    return [
        ((np.array([np.nan, 0.1]),), "z must be finite"),
        ((np.array([0.1, np.inf]),), "z must be finite"),
        ((np.zeros(3),), r"z must be one measurement of shape \(2,\)"),
        ((np.zeros((1, 2)),), r"z must be one measurement of shape \(2,\)"),
        (("ab",), "z must be an array of numbers"),
        ((np.zeros(2), np.zeros(3)), r"tau must be \(2,\)"),
        ((np.zeros(2), np.array([0.0, np.nan])), "tau must be finite"),
    ]


@pytest.mark.parametrize("backend", ["numpy", "numba"])
@pytest.mark.parametrize("method", list(filters.METHODS))
def test_bad_input_leaves_the_state_as_it_was(setup, method, backend):
    sc, truth, state = _problem(setup, "free", 70)
    n_ = setup.noise
    bare = ArmTransition(sc.arm, sc.dt)
    seen = Estimator(method, bare, n_, N, _rng(state), truth.z[0], backend=backend)
    clean = Estimator(method, bare, n_, N, _rng(state), truth.z[0], backend=backend)
    for k in range(70):
        if k in (0, 5, 63, 64):  # the first step and at a chunk's end and start
            for args, message in _bad_calls():
                with pytest.raises(ValueError, match=message):
                    seen.step(*args)
            assert seen.k == clean.k == k
            a, b = seen.ensemble, clean.ensemble
            assert (a is None) == (b is None)
            if a is not None:
                _same_bits(a, b)
        _same_bits(seen.step(truth.z[k + 1]).mean, clean.step(truth.z[k + 1]).mean)
    assert seen.rng.bit_generator.state == clean.rng.bit_generator.state


@pytest.mark.parametrize("backend", ["numpy", "numba"])
@pytest.mark.parametrize("method", [m for m in filters.METHODS if m != "baseline"])
def test_a_failed_step_leaves_the_state_as_it_was(setup, method, backend):
    # A huge torque makes the forecast overflow (FilterError); the step after it, with the
    # right torque, is the step of an estimator that never saw the failed call. (The
    # baseline has no model and no failing step.)
    sc, truth, state = _problem(setup, "reach", 70)
    n_ = setup.noise
    bare = ArmTransition(sc.arm, sc.dt)
    seen = Estimator(method, bare, n_, N, _rng(state), truth.z[0], backend=backend,
                     horizon=70)
    clean = Estimator(method, bare, n_, N, _rng(state), truth.z[0], backend=backend,
                      horizon=70)
    failed = 0
    for k in range(70):
        if k in (3, 64):  # inside a chunk and at a chunk's first step (a fresh draw)
            with np.errstate(all="ignore"):
                try:
                    seen.step(truth.z[k + 1], np.full(2, 1e300))
                except FilterError as exc:
                    failed += 1
                    assert exc.step == k
            assert seen.k == k
        _same_bits(seen.step(truth.z[k + 1], sc.tau_stages[k]).mean,
                   clean.step(truth.z[k + 1], sc.tau_stages[k]).mean)
        if seen.ensemble is not None:
            _same_bits(seen.ensemble, clean.ensemble)
    assert seen.rng.bit_generator.state == clean.rng.bit_generator.state
    assert failed == 2


@pytest.mark.parametrize("method", list(filters.METHODS))
def test_reset_reproduces_the_first_run(setup, method):
    sc, truth, state = _problem(setup, "reach", 70)
    est = Estimator(method, sc.transition, setup.noise, N, _rng(state), truth.z[0],
                    backend="numba")
    first_guess_ = est.ensemble
    first = _run(est, truth)
    est.reset()
    assert est.k == 0
    if first_guess_ is not None:
        _same_bits(est.ensemble, first_guess_)
    second = _run(est, truth)
    _same_bits(first[0], second[0])
    _same_bits(first[1], second[1])


def test_the_ensemble_is_a_copy_and_the_choices_are_checked(setup):
    sc, truth, state = _problem(setup, "reach", 3)
    n_ = setup.noise
    est = Estimator("enkf", sc.transition, n_, N, _rng(state), truth.z[0])
    ens = est.ensemble
    ens[...] = 0.0
    assert np.any(est.ensemble != 0.0) and est.ensemble.shape == (N, 4)
    with pytest.raises(ValueError, match="unknown method"):
        Estimator("kf", sc.transition, n_, N, _rng(state), truth.z[0])
    with pytest.raises(ValueError, match="unknown backend"):
        Estimator("enkf", sc.transition, n_, N, _rng(state), truth.z[0], backend="jax")
    with pytest.raises(ValueError, match="z0 .* or a first-guess ensemble"):
        Estimator("enkf", sc.transition, n_, N, _rng(state))
    with pytest.raises(ValueError, match="horizon must be"):
        Estimator("enkf", sc.transition, n_, N, _rng(state), truth.z[0], horizon=0)
    with pytest.raises(ValueError, match="torque schedule has 3 steps"):
        for _ in range(4):
            est.step(truth.z[1])
    assert est.k == 3
    ens = first_guess(truth.z[0], n_, N, _rng(state))
    own = Estimator("enkf", sc.transition, n_, N, _rng(state), ensemble=ens)
    _same_bits(own.ensemble, ens)


@pytest.mark.parametrize("method", ["enkf", "enkf_sr"])
@pytest.mark.parametrize("full_q", [False, True])
def test_the_unfused_numba_step_is_assimilate_to_the_bit(setup, method, full_q):
    # The fused online step (armlib.compiled.online_step) takes the arm with diagonal Q and R;
    # a transition of another kind, or a Q whose factor is not an exact product, runs the
    # backend's Stepper with the noise scaled in numpy: the same numbers as assimilate's too.
    sc, truth, state = _problem(setup, "reach", 70)
    n_ = setup.noise
    if full_q:
        q = np.diag([1e-6, 2e-6, 3e-6, 4e-6])
        q[0, 1] = q[1, 0] = 5e-7
        n_ = dataclasses.replace(n_, Q=q)
        transition = sc.transition
    else:
        def transition(x, k, tau=None):
            return sc.transition(x, k) if tau is None else sc.transition(x, k, tau=tau)
    g = _rng(state)
    ens = first_guess(truth.z[0], n_, N, g)
    ref = filters.assimilate(method, transition, n_.H, n_.Q, n_.R, ens, truth.z[1:], g,
                             backend="numba")
    est = Estimator(method, transition, n_, N, _rng(state), truth.z[0], backend="numba",
                    horizon=70)
    assert est._fused is None
    mean, spread = _run(est, truth)
    _same_bits(mean, ref.mean)
    _same_bits(spread, ref.spread)
    assert est.rng.bit_generator.state == g.bit_generator.state
