"""The backend "numba" (armlib.compiled) against the pure-numpy reference, on the same seeds."""

import ast
from pathlib import Path

import numpy as np
import pytest
from helpers import arm_problem

from armlib import compiled, filters
from armlib.analysis import innovation_shift, innovation_singular
from armlib.assimilation import NoiseStream
from armlib.compiled import _cache
from armlib.compiled.linalg import positive_definite
from armlib.filters import FilterError
from armlib.scenario import ArmTransition

RTOL = 1e-10


def _close(actual, desired, rtol=RTOL):
    """Agreement to rtol relative to the array's magnitude (entries near 0 are no exception)."""
    desired = np.asarray(desired)
    np.testing.assert_allclose(actual, desired, rtol=rtol, atol=rtol * np.abs(desired).max())


def assimilate_numba(*args, **kwargs):
    """A run through the compiled path: filters.assimilate(backend="numba")."""
    return filters.assimilate(*args, backend="numba", **kwargs)


# ---------------------------------------------------------------------------------- the arm


@pytest.mark.parametrize("shape", [(4,), (300, 4), (3, 5000, 4)])
def test_rk4_matches_numpy_free(arm, shape):
    x = np.random.default_rng(0).standard_normal(shape) * [1.0, 1.0, 3.0, 3.0]
    desired = ArmTransition(arm, 0.01)(x, 0)
    actual = compiled.rk4_arm(x, arm, 0.01)
    assert actual.shape == shape
    _close(actual, desired, 1e-12)


def test_rk4_far_angles_and_nan(arm):
    # Angles beyond the vectorized sin/cos range fall back to libm's, block by block.
    x = np.random.default_rng(2).standard_normal((200, 4))
    x[70, 1], x[150, 1] = 3e5, -1e9
    np.testing.assert_allclose(compiled.rk4_arm(x, arm, 0.01), ArmTransition(arm, 0.01)(x, 0),
                               rtol=1e-12, atol=1e-12)
    x[3, 0] = np.nan
    with np.errstate(invalid="ignore"):
        desired = ArmTransition(arm, 0.01)(x, 0)
    actual = compiled.rk4_arm(x, arm, 0.01)
    np.testing.assert_array_equal(np.isnan(actual), np.isnan(desired))


def test_rk4_matches_numpy_with_torque(setup):
    sc = setup.scenario("reach", 2.0)
    x = sc.x0 + np.random.default_rng(1).standard_normal((200, 4)) * 0.1
    for k in (0, 57, sc.steps - 1):
        _close(compiled.rk4_arm(x, sc.arm, sc.dt, sc.tau_stages[k]), sc.transition(x, k), 1e-12)


# ------------------------------------------------------------------------------ the analyses


def _problem(m, n, batch, n_members=40, seed=0):
    rng = np.random.default_rng(seed)
    H = rng.standard_normal((m, n))
    a = rng.standard_normal((m, m))
    R = a @ a.T + m * np.eye(m)
    x = rng.standard_normal(batch + (n_members, n)) * 2.0 + 1.0
    z = rng.standard_normal(batch + (m,))
    v = rng.standard_normal(batch + (n_members, m)) @ np.linalg.cholesky(R).T
    return x, H, R, z, v


@pytest.mark.parametrize("batch", [(), (3,), (2, 2)])
@pytest.mark.parametrize("m", [1, 2, 3, 12])  # closed form, Jacobi, LAPACK (m > JACOBI_MAX)
def test_analyses_match_numpy(m, batch):
    x, H, R, z, v = _problem(m, 4, batch)
    x0 = x.copy()
    _close(compiled.analysis_enkf(x, H, R, z, v, step=3), filters.analysis_enkf(x, H, R, z, v))
    for exact in (False, True):
        _close(compiled.analysis_enkf_sr(x, H, R, z, v, exact_obs_cov=exact),
               filters.analysis_enkf_sr(x, H, R, z, v, exact_obs_cov=exact))
    _close(compiled.analysis_enkf_sr(x, H, R, z, exact_obs_cov=True),
           filters.analysis_enkf_sr(x, H, R, z, exact_obs_cov=True))
    np.testing.assert_array_equal(x, x0)  # inputs untouched


def test_analyses_match_numpy_arm_sizes(setup):
    # The paper's problem: n = 4, H = [I 0], tiny R, N = 300.
    n_ = setup.noise
    rng = np.random.default_rng(5)
    x = rng.standard_normal((300, 4)) * [0.05, 0.05, 1.0, 1.0]
    v = rng.standard_normal((300, 2)) * 0.005
    z = np.array([0.01, -0.02])
    _close(compiled.analysis_enkf(x, n_.H, n_.R, z, v), filters.analysis_enkf(x, n_.H, n_.R, z, v))
    _close(compiled.analysis_enkf_sr(x, n_.H, n_.R, z, v),
           filters.analysis_enkf_sr(x, n_.H, n_.R, z, v))
    # Fewer members than observations: rank(S) = 3 < m = 5, Sigma has zeros. (Not with the
    # sampled E E^T: its null space gives sigma = 1, where sqrt(1 - sigma^2) is ill-conditioned
    # for any implementation.)
    xs, H, R, zs, _ = _problem(5, 3, (), n_members=4)
    _close(compiled.analysis_enkf_sr(xs, H, R, zs, exact_obs_cov=True),
           filters.analysis_enkf_sr(xs, H, R, zs, exact_obs_cov=True))


def test_analyses_match_numpy_with_every_variable_of_forty_observed():
    # the size where the m x m algebra used to be O(m^4) and the eigensolver Jacobi's
    x, H, R, z, v = _problem(40, 40, (), n_members=60)
    H = np.eye(40)
    _close(compiled.analysis_enkf(x, H, R, z, v), filters.analysis_enkf(x, H, R, z, v))
    for exact in (False, True):
        _close(compiled.analysis_enkf_sr(x, H, R, z, v, exact_obs_cov=exact),
               filters.analysis_enkf_sr(x, H, R, z, v, exact_obs_cov=exact))


@pytest.mark.parametrize("batch", [(), (2,)])
@pytest.mark.parametrize("m", [9, 16, 40])  # above JACOBI_MAX: BLAS products, LAPACK
def test_analyses_match_numpy_beyond_the_loop_forms(m, batch):
    # N = 2 m members: the sampled C = S^T S + E^T E well conditioned (with N = m its
    # sqrt(1 - sigma^2) is ill-conditioned for any implementation: ~1e-9 apart)
    x, H, R, z, v = _problem(m, m, batch, n_members=2 * m, seed=m)
    _close(compiled.analysis_enkf(x, H, R, z, v), filters.analysis_enkf(x, H, R, z, v), 1e-12)
    for exact in (False, True):
        _close(compiled.analysis_enkf_sr(x, H, R, z, v, exact_obs_cov=exact),
               filters.analysis_enkf_sr(x, H, R, z, v, exact_obs_cov=exact), 1e-12)


def _conditioned(m, cond, seed=0):
    """A symmetric positive definite (m, m) with eigenvalues from 1 down to 1 / cond."""
    q, _ = np.linalg.qr(np.random.default_rng(seed).standard_normal((m, m)))
    c = (q * np.geomspace(1.0, 1.0 / cond, m)) @ q.T
    return 0.5 * (c + c.T)


@pytest.mark.parametrize("m", [16, 40])
def test_singularity_decisions_beyond_the_loop_forms_match_numpy(m):
    # A collapsed ensemble (integers: its mean exact, S = 0): enkf's C is R itself. Around the
    # rule's EIG_FLOOR (1e-13): at 1e10 the Cholesky shortcut decides (regular), at 1e12 it
    # cannot and the eigenvalues do (regular), at 1e14 they find C singular.
    rng = np.random.default_rng(m)
    x = np.tile(rng.integers(-4, 5, m).astype(float), (20, 1))
    H, z, v = np.eye(m), rng.standard_normal(m), np.zeros((20, m))
    for cond, shortcut, singular in ((1e10, True, False), (1e12, False, False),
                                     (1e14, False, True)):
        R = _conditioned(m, cond, seed=m)
        t = innovation_shift(np.abs(R).sum(axis=1).max(), np.abs(z).max(), 1.0, m)
        assert positive_definite(R - t * np.eye(m)) == shortcut
        for name, r, kwargs in (("analysis_enkf", R, {}),
                                ("analysis_enkf_sr", R / 19, {"exact_obs_cov": True})):
            if singular:
                numpy_msg = _message(getattr(filters, name), x, H, r, z, v, step=3, **kwargs)
                assert _message(getattr(compiled, name), x, H, r, z, v, step=3,
                                **kwargs) == numpy_msg
                assert numpy_msg.endswith("step 3: innovation covariance is singular")
            else:  # S = 0: nothing to update, but no error
                np.testing.assert_array_equal(getattr(compiled, name)(x, H, r, z, v, **kwargs), x)
                np.testing.assert_array_equal(getattr(filters, name)(x, H, r, z, v, **kwargs), x)


def test_singularity_shortcut_implies_the_rule():
    # Whenever C - t I has a Cholesky factor (t = innovation_shift), the eigenvalue rule finds
    # C regular: random C's from well conditioned to singular, around both of its thresholds.
    rng = np.random.default_rng(7)
    passed = failed = 0
    for trial in range(300):
        m = int(rng.choice([9, 16, 40]))
        c = _conditioned(m, 10.0 ** rng.uniform(8, 16), seed=trial) * 10.0 ** rng.uniform(-20, 4)
        z_max = 10.0 ** rng.uniform(-2, 3)
        t = innovation_shift(np.abs(c).sum(axis=1).max(), z_max, 1.0, m)
        try:
            np.linalg.cholesky(c - t * np.eye(m))
        except np.linalg.LinAlgError:
            failed += 1
            continue
        lam = np.linalg.eigvalsh(c)
        assert not innovation_singular(lam[0], lam[-1], z_max, 1.0)
        passed += 1
    assert passed > 30 and failed > 30  # both outcomes drawn


def _message(fn, *args, **kwargs):
    with pytest.raises(FilterError) as info:
        fn(*args, **kwargs)
    return str(info.value)


@pytest.mark.parametrize("m", [1, 2, 3, 16])
def test_fault_messages_match_numpy(m):
    x, H, R, z, v = _problem(m, 4, (3,))
    bad = x.copy()
    bad[1, 7, 2] = np.nan
    singular = x.copy()
    singular[2] = singular[2, :1]        # one batch member collapsed: S = 0
    for ens, r in ((bad, R), (singular, 0.0 * R)):
        for name in ("analysis_enkf", "analysis_enkf_sr"):
            kwargs = {"step": 7}
            numpy_msg = _message(getattr(filters, name), ens, H, r, z, v * (r.any()), **kwargs)
            numba_msg = _message(getattr(compiled, name), ens, H, r, z, v * (r.any()), **kwargs)
            assert numba_msg == numpy_msg
    assert "not finite" in _message(compiled.analysis_enkf, bad, H, R, z, v)
    assert "singular" in _message(compiled.analysis_enkf_sr, singular, H, 0.0 * R, z, 0.0 * v)


# ------------------------------------------------------------------------------- whole runs




@pytest.mark.slow
@pytest.mark.parametrize("method", ["enkf", "enkf_sr"])
def test_whole_run_matches_numpy_single(setup, method):
    sc, obs, ens, rngs = arm_problem(setup, "free", 300, [1], 10.0)  # the paper's 1000 steps
    n_ = setup.noise
    args = (method, sc.transition, n_.H, n_.Q, n_.R, ens[0], obs[0])
    ref = filters.assimilate(*args, rngs()[0])
    got = assimilate_numba(*args, rngs()[0])
    _close(got.mean, ref.mean)
    _close(got.spread, ref.spread)


@pytest.mark.parametrize("method", ["enkf", "enkf_sr"])
def test_whole_run_matches_numpy_batched_reach(setup, method):
    sc, obs, ens, rngs = arm_problem(setup, "reach", 60, [3, 4, 5], 1.5)
    n_ = setup.noise
    for exact in (False, True):
        args = (method, sc.transition, n_.H, n_.Q, n_.R, ens, obs)
        ref = filters.assimilate(*args, rngs(), keep_ensembles=True, exact_obs_cov=exact)
        got = assimilate_numba(*args, rngs(), keep_ensembles=True, exact_obs_cov=exact)
        _close(got.ensembles, ref.ensembles)
        _close(got.mean, ref.mean)
        _close(got.spread, ref.spread)
        one = assimilate_numba(method, sc.transition, n_.H, n_.Q, n_.R, ens[1], obs[1],
                              rngs()[1], exact_obs_cov=exact)
        np.testing.assert_array_equal(one.mean, got.mean[1])  # batch = the single runs


def test_batch_is_thread_count_independent(setup, monkeypatch):
    # Each ensemble is computed by one thread in a fixed order: splitting the batch over
    # threads (or not) gives the same bits.
    sc, obs, ens, rngs = arm_problem(setup, "free", 1100, [1, 2, 3, 4], 0.05)
    n_ = setup.noise
    outs = []
    for threads in (1, 2, 3):
        monkeypatch.setattr(compiled.threads, "THREADS", threads)
        outs.append(assimilate_numba("enkf_sr", sc.transition, n_.H, n_.Q, n_.R, ens, obs,
                                    rngs(), keep_ensembles=True).ensembles)
        outs.append(assimilate_numba("enkf", sc.transition, n_.H, n_.Q, n_.R, ens[0], obs[0],
                                    rngs()[0], keep_ensembles=True).ensembles)
    for a, b in zip(outs[:2], outs[2:4], strict=True):
        np.testing.assert_array_equal(a, b)
    for a, b in zip(outs[:2], outs[4:], strict=True):
        np.testing.assert_array_equal(a, b)
    # one large ensemble: its RK4 split by rows over the threads
    big_n = compiled.threads.PARALLEL_ROWS + 100
    sc, obs, ens, rngs = arm_problem(setup, "free", big_n, [7], 0.03)
    args = ("enkf", sc.transition, n_.H, n_.Q, n_.R, ens[0], obs[0])
    big = []
    for threads in (1, 2):
        monkeypatch.setattr(compiled.threads, "THREADS", threads)
        big.append(assimilate_numba(*args, rngs()[0], keep_ensembles=True).ensembles)
    np.testing.assert_array_equal(big[0], big[1])
    _close(big[1], filters.assimilate(*args, rngs()[0], keep_ensembles=True).ensembles)


def test_generic_transition_matches_numpy():
    # A transition that is not the arm: called from Python, the rest compiled.
    F = np.array([[1.0, 0.1], [-0.04, 0.99]])
    H, Q, R = np.array([[1.0, 0.0]]), np.diag([0.0, 4e-4]), np.array([[0.01]])
    rng = np.random.default_rng(2)
    obs = rng.standard_normal((50, 1)) * 0.1
    ens = rng.standard_normal((30, 2)) * 0.3
    for method in ("enkf", "enkf_sr"):
        args = (method, lambda x, _k: x @ F.T, H, Q, R, ens, obs)
        ref = filters.assimilate(*args, np.random.default_rng(3), keep_ensembles=True)
        got = assimilate_numba(*args, np.random.default_rng(3), keep_ensembles=True)
        _close(got.ensembles, ref.ensembles)


def test_per_step_path_draws_numpys_noise(monkeypatch):
    # The per-step path of backend "numba" draws with compiled.normal_draws: the numpy path's
    # normals to the bit (a linear model, whose transition is called from Python, over 100
    # steps: two noise chunks), its Generators left in the same state.
    from armlib import assimilation

    seen = []
    monkeypatch.setattr(assimilation, "NoiseStream", lambda *a, **k: seen.append(k["draws"])
                        or NoiseStream(*a, **k))
    m, steps = 3, 100
    rng = np.random.default_rng(4)
    F, H = np.eye(m) * 0.9, np.eye(m)
    obs, ens = rng.standard_normal((2, steps, m)), rng.standard_normal((2, 20, m))
    for backend in ("numpy", "numba"):
        rngs = [np.random.default_rng(s) for s in (5, 6)]
        out = filters.assimilate("enkf", lambda x, _k: x @ F.T, H, 0.01 * np.eye(m),
                                 0.1 * np.eye(m), ens, obs, rngs, backend=backend,
                                 whole_run=False, keep_ensembles=True)
        states = [g.bit_generator.state for g in rngs]
        if backend == "numpy":
            ref, ref_states = out, states
    assert seen[0] is None and len(seen[1]) == 2  # numpy's own draws, then compiled ones
    _close(out.ensembles, ref.ensembles, 1e-12)
    assert states == ref_states


@pytest.mark.filterwarnings("ignore:invalid value:RuntimeWarning")  # numpy's RK4 on inf
@pytest.mark.parametrize("method", ["enkf", "enkf_sr"])
def test_run_faults_match_numpy(setup, method):
    sc, obs, ens, rngs = arm_problem(setup, "free", 30, [1, 2], 0.2)
    n_ = setup.noise
    bad = ens.copy()
    bad[1, 4, 3] = np.inf
    singular = ens.copy()
    singular[0] = singular[0, :1]
    for e, Q, R in ((bad, n_.Q, n_.R), (singular, 0.0 * n_.Q, 0.0 * n_.R)):
        args = (method, sc.transition, n_.H, Q, R, e, obs)
        assert _message(assimilate_numba, *args, rngs()) == _message(filters.assimilate, *args,
                                                                     rngs())


# ------------------------------------------------------------------------------- the draws


def _same_state(a, b):
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(_same_state(a[k], b[k]) for k in a)
    return np.array_equal(a, b)


@pytest.mark.parametrize("bit_generator", [np.random.PCG64, np.random.Philox, np.random.SFC64,
                                           np.random.MT19937])
def test_normal_draws_are_numpys_to_the_bit(bit_generator):
    g, h = np.random.Generator(bit_generator(7)), np.random.Generator(bit_generator(7))
    draw = compiled.normal_draws(h)
    for n in (0, 1, 5, 1200, 20_000):  # the ziggurat's rare branches within 20000
        a, b = np.empty(n), np.empty(n)
        g.standard_normal(out=a)
        draw(b)
        assert a.tobytes() == b.tobytes()
        assert _same_state(g.bit_generator.state, h.bit_generator.state)
    g.random(3), h.random(3)  # mixed with numpy's own use of the Generator
    a, b = np.empty(99), np.empty(99)
    g.standard_normal(out=a)
    draw(b[:])
    assert a.tobytes() == b.tobytes()
    assert _same_state(g.bit_generator.state, h.bit_generator.state)


def test_every_kernel_is_stamped_with_the_maths_it_imports():
    # A kernel that compiles a function of armlib.arm, algebra, analysis or chain (the modules
    # armlib.compiled.jit makes callable from kernels) must be recompiled when that file
    # changes: its cache stamp must name the file (the whole run steps a chain, for one).
    package = Path(compiled.__file__).parent
    maths = {"arm", "algebra", "analysis", "chain"}
    checked = 0
    for py in sorted(package.glob("*.py")):
        imported = set()
        for node in ast.walk(ast.parse(py.read_text())):
            if isinstance(node, ast.ImportFrom) and node.module == "armlib":
                imported |= {a.name for a in node.names} & maths
            elif isinstance(node, ast.ImportFrom) and node.module:
                parts = node.module.split(".")
                if parts[0] == "armlib" and len(parts) == 2 and parts[1] in maths:
                    imported.add(parts[1])
        stamped = {f.stem for f in _cache.sources(py) if f.parent == package.parent}
        assert imported <= stamped, (py.name, imported - stamped)
        checked += bool(imported)
    assert checked >= 5
    assert package.parent / "chain.py" in _cache.sources(package / "whole_run.py")
