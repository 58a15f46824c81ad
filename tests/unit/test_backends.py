"""The library's API chosen by argument: every method and both backends work after
``from armlib import filters`` alone, in a fresh process, with the numbers of a process that
imported everything; without numba, backend="numba" is a one-line error."""

import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from armlib import filters
from armlib.arm import Arm, ArmTransition

ROOT = Path(__file__).resolve().parents[2]

# The problem, written once: run here (everything imported) and in the fresh processes.
PROBLEM = """
import numpy as np
from armlib.arm import Arm, ArmTransition


def problem(batch):
    arm = Arm(m1=1.4, m2=1.0, L1=0.30, L2=0.33, Lg1=0.11, Lg2=0.16, I1=0.00806, I2=0.0194)
    transition = ArmTransition(arm, 0.01)
    H, Q, R = np.eye(2, 4), np.diag([0.0, 0.0, 1e-6, 1e-6]), np.diag([2.5e-5, 2.5e-5])
    g = np.random.default_rng(7)
    x = np.empty((batch, 41, 4))
    x[:, 0] = [0.6, -0.4, 1.0, -0.5]
    for k in range(40):
        x[:, k + 1] = transition(x[:, k], k)
    z = x[:, 1:, :2] + 0.005 * g.standard_normal((batch, 40, 2))
    ens = x[:, :1] + g.standard_normal((batch, 30, 4)) * [0.05, 0.05, 1.0, 1.0]
    return transition, H, Q, R, ens, z


def run(method, backend, batch=2, **options):
    transition, H, Q, R, ens, z = problem(batch)
    rngs = [np.random.default_rng(100 + b) for b in range(batch)]
    return filters.assimilate(method, transition, H, Q, R, ens, z, rngs, backend=backend,
                              **options).mean
"""


def _fresh(code: str, *, check: bool = True) -> subprocess.CompletedProcess:
    """``code`` run by a fresh interpreter in the checkout."""
    out = subprocess.run([sys.executable, "-c", textwrap.dedent(code)], capture_output=True,
                         text=True, cwd=ROOT, timeout=600)
    if check and out.returncode != 0:
        raise AssertionError(out.stderr)
    return out


def _here():
    namespace = {"filters": filters}
    exec(PROBLEM, namespace)  # noqa: S102 (the same text the fresh processes run)
    return namespace["run"]


@pytest.mark.slow
def test_every_method_and_backend_after_importing_filters_alone(tmp_path):
    methods = tuple(filters.METHODS)  # every method of the registry, in one fresh process
    assert len(methods) == 6
    out = tmp_path / "means.npz"
    _fresh("import sys\n"
           "from armlib import filters\n"
           "loaded = {m for m in sys.modules if m.startswith('armlib')}\n"
           + PROBLEM +
           "assert {m for m in sys.modules if m.startswith('armlib')} == loaded  # nothing new\n"
           f"means = {{f'{{m}}-{{b}}': run(m, b) for m in {methods!r} "
           "for b in ('numpy', 'numba')}\n"
           f"np.savez({str(out)!r}, **means)\n")
    got = dict(np.load(out))
    run = _here()
    for method in methods:
        here = run(method, "numpy")
        np.testing.assert_array_equal(got[f"{method}-numpy"], here)  # the same bits
        if method in ("enkf", "enkf_sr") or filters.METHODS[method].many_states:
            # compiled analyses, or (pf) the particles' forecast by the compiled RK4
            np.testing.assert_allclose(got[f"{method}-numba"], here, rtol=1e-12, atol=1e-12)
            if method == "pf":
                assert not np.array_equal(got[f"{method}-numba"], here)  # the RK4 did change
        else:  # the other references run their own numpy code whatever the backend
            np.testing.assert_array_equal(got[f"{method}-numba"], here)


@pytest.mark.slow
def test_without_numba_backend_numba_is_a_one_line_error():
    out = _fresh("""
        import sys
        sys.modules["numba"] = None  # `import numba` fails, as where it is not installed
        import numpy as np
        from armlib import filters, scenario
        from armlib.arm import Arm
        arm = Arm(m1=1.4, m2=1.0, L1=0.30, L2=0.33, Lg1=0.11, Lg2=0.16, I1=0.00806, I2=0.0194)
        sc = scenario.make_free(arm, [0.6, -0.4], [1.0, -0.5], 0.01, 0.2)
        noise = scenario.Noise()
        truth = scenario.simulate(sc, noise, np.random.default_rng(0))  # numpy: fine
        ens = scenario.first_guess(truth.z[0], noise, 20, np.random.default_rng(1))
        args = (sc.transition, noise.H, noise.Q, noise.R, ens, truth.z[1:])
        ok = filters.assimilate("enkf_sr", *args, np.random.default_rng(2))
        print("numpy", ok.mean.shape)
        for call in (lambda: filters.assimilate("enkf", *args, np.random.default_rng(2),
                                                backend="numba"),
                     lambda: scenario.simulate(sc, noise, np.random.default_rng(0),
                                               backend="numba")):
            try:
                call()
            except ImportError as exc:
                print("error", repr(str(exc)))
        """)
    lines = out.stdout.splitlines()
    assert lines[0] == "numpy (20, 4)"
    errors = [eval(line.split(" ", 1)[1]) for line in lines[1:]]  # noqa: S307 (our repr)
    assert len(errors) == 2
    for message in errors:
        assert "\n" not in message
        assert 'backend="numba" needs the package numba' in message
        assert 'backend="numpy", which works without it' in message


@pytest.mark.slow
def test_whole_run_argument():
    run = _here()
    # the default is the whole run where there is one; False the per-step loop: the same bits
    default = run("enkf_sr", "numba")
    np.testing.assert_array_equal(run("enkf_sr", "numba", whole_run=False), default)
    np.testing.assert_array_equal(run("enkf_sr", "numba", whole_run=True), default)
    np.testing.assert_array_equal(run("enkf", "numpy", whole_run=False), run("enkf", "numpy"))
    with pytest.raises(ValueError, match="whole_run=True: backend 'numpy' has no whole run"):
        run("enkf", "numpy", whole_run=True)
    with pytest.raises(ValueError, match="whole_run must be None, False or True, got 'yes'"):
        run("enkf", "numba", whole_run="yes")
    with pytest.raises(ValueError, match="'pf' runs only as a whole run of its own"):
        run("pf", "numpy", whole_run=False)
    with pytest.raises(ValueError, match="unknown backend 'fast'; expected one of numpy, numba"):
        run("enkf", "fast")


def test_the_transition_s_rk4_is_an_argument():
    from armlib import backends, compiled

    arm = Arm(m1=1.4, m2=1.0, L1=0.30, L2=0.33, Lg1=0.11, Lg2=0.16, I1=0.00806, I2=0.0194)
    x = np.random.default_rng(3).standard_normal((50, 4))
    numpy_f = ArmTransition(arm, 0.01)
    numba_f = ArmTransition(arm, 0.01, rk4=backends.rk4("numba"))
    assert backends.rk4("numba") is compiled.rk4_arm
    np.testing.assert_allclose(numba_f(x, 0), numpy_f(x, 0), rtol=1e-12, atol=1e-14)
    with pytest.raises(ValueError, match="unknown backend 'cuda'"):
        backends.rk4("cuda")


def test_run_and_run_batch_take_the_same_options(setup):
    import inspect

    from armlib import experiment

    def options(fn):
        return {name: p.default for name, p in inspect.signature(fn).parameters.items()
                if p.kind is p.KEYWORD_ONLY}

    assert options(experiment.run) == options(experiment.run_batch) == {
        "duration": None, "keep_ensembles": False, "backend": "numba", "burn_in_steps": 0,
        "inflation": 1.0}
    kw = {"duration": 0.2, "keep_ensembles": True, "backend": "numpy", "burn_in_steps": 5}
    one = experiment.run(setup, "free", "enkf", 10, 4, **kw)
    batch = experiment.run_batch(setup, "free", "enkf", 10, [3, 4], **kw)
    assert one.result.ensembles.shape == (20, 10, 4)
    assert batch.result.ensembles.shape == (2, 20, 10, 4)
    np.testing.assert_allclose(batch.result.ensembles[1], one.result.ensembles, rtol=1e-13)
    assert set(one.scores) == set(batch.scores) and "rmse_burn_in" in one.scores
    np.testing.assert_allclose(batch.scores["rmse_burn_in"][1], one.scores["rmse_burn_in"],
                               rtol=1e-13)
