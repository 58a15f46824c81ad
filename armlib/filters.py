"""Run any estimator of the registry by name: ``assimilate``, the library's one entry point.

Conventions (as in DAPPER): an ensemble is an array (..., N, n), members in rows, with any
leading batch shape (e.g. Monte Carlo seeds); H is (m, n), Q (n, n), R (m, m)::

    result = assimilate(method, transition, H, Q, R, ensemble, observations, rng)

``method`` names an entry of ``armlib.methods.METHODS`` (all six, whatever else was imported):
the ensemble filters ``"enkf"`` (stochastic EnKF, eqs. 7-16) and ``"enkf_sr"`` (Evensen's
square-root analysis, eqs. 17-34 as corrected in design.md section 2), and the references
``"pf"``, ``"ekf"``, ``"ukf"``, ``"baseline"``. For an ensemble filter each step k = 0 .. T-1
is the time update (eqs. 9 / 23) ``x_i <- transition(x, k)_i + w_i`` with ``w_i ~ N(0, Q)``,
then the measurement update with ``observations[..., k, :]``.

The arguments choose how it runs: ``backend`` names the backend (``armlib.backends``:
"numpy", or "numba", armlib.compiled, imported here on first use); ``whole_run`` the path
(all T steps in one call of the backend, or the per-step loop). This module also gives the
names the application imports from it: the analyses (``armlib.analysis``), the results, the
noise and the per-step path (``armlib.assimilation``) and the exact ``kalman_filter``
(``armlib.kalman``).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from armlib import backends
from armlib.analysis import (
    CAUSES,
    FilterError,
    analysis_enkf,
    analysis_enkf_sr,
    check_sampled_rank,
    innovation_singular,
)
from armlib.assimilation import (
    NOISE_CHUNK,
    Assimilation,
    Method,
    NumpyStep,
    Registry,
    Transition,
    checked_problem,
    noise_factor,
    step_loop,
)
from armlib.inflation import PostAnalysis
from armlib.kalman import kalman_filter
from armlib.methods import METHODS

__all__ = [
    "CAUSES",
    "METHODS",
    "NOISE_CHUNK",
    "Assimilation",
    "FilterError",
    "Method",
    "NumpyStep",
    "Registry",
    "analysis_enkf",
    "analysis_enkf_sr",
    "assimilate",
    "innovation_singular",
    "kalman_filter",
    "method_entry",
    "noise_factor",
]


def method_entry(method: str | Method) -> Method:
    """The registry entry ``METHODS[method]`` of a name, or the Method itself (one that is not
    in the registry runs as well). Raises a one-line ValueError naming the choices."""
    if isinstance(method, Method):
        return method
    spec = METHODS.get(method)
    if spec is None:
        raise ValueError(f"unknown method {method!r}; expected one of {', '.join(METHODS)}")
    return spec


def assimilate(
    method: str | Method,
    transition: Transition,
    H: np.ndarray,
    Q: np.ndarray,
    R: np.ndarray,
    ensemble: np.ndarray,
    observations: np.ndarray,
    rng: np.random.Generator | Sequence[np.random.Generator],
    *,
    keep_ensembles: bool = False,
    exact_obs_cov: bool = False,
    backend: str = "numpy",
    whole_run: bool | None = None,
    inflation: float = 1.0,
    rotate: bool = False,
) -> Assimilation:
    """Run an estimator of ``METHODS`` over T observations.

    method: a name in METHODS ("enkf", "enkf_sr", "pf", "ekf", "ukf", "baseline") or a Method;
    transition(ensemble (..., N, n), k) -> (..., N, n), the deterministic model f of eq. 4
    from step k to k + 1 (the filter adds w ~ N(0, Q)); H: (m, n); Q: (n, n) PSD, may be
    singular or zero; R: (m, m) SPD; ensemble: (..., N, n) the first guess (eq. 7);
    observations: (..., T, m), one analysis after each transition; rng: a numpy Generator, or
    one Generator per batch member for a batch. keep_ensembles: also return every analysed
    ensemble; exact_obs_cov: enkf_sr with C = S S^T + (N - 1) R instead of S S^T + E E^T.

    backend: "numpy" (``armlib.analysis``'s analyses) or "numba" (armlib.compiled, the same
    algorithm compiled; a one-line ImportError if numba is not installed). whole_run, for the
    ensemble filters: None (default) runs the backend's whole run (all T steps, noise included,
    in one compiled call per batch member) where it has one for this problem ("numba" with a
    ``scenario.ArmTransition`` or a ``chain.ChainTransition`` whose rk4 is the compiled one,
    ``Scenario.transition_on("numba")``'s; diagonal Q and R; distinct Generators), else the
    per-step loop (also where that is the faster: a chain's ensembles too few to split over the
    threads, large enough for its compiled RK4 to split their members); False always runs the
    per-step loop (one step call per step, ``step_loop``); True requires the whole run (a
    one-line ValueError where there is none). Both paths draw the same noise in the same order
    and give the same numbers to the bit ("numba" draws numpy's normals in compiled code on
    both, ``backends.normals``). A reference method (one with a whole-run function of its own)
    is handed everything (one with ``many_states``, the particle filter, its transition
    evaluated by the backend's RK4: ``backends.transition``); it runs whole, so whole_run=False
    is a ValueError for it.

    inflation (>= 1) and rotate, for the ensemble filters: after each analysis the anomalies
    are scaled by ``inflation`` and, for enkf_sr with ``rotate``, mixed by a random
    mean-preserving rotation (``armlib.inflation``; each batch member's rotations drawn from a
    Generator spawned from its own, so the filter's noise is the same with or without). Both
    are off by default, as in the paper; either runs the per-step loop.

    Returns an Assimilation (mean and spread (..., T, n)). Raises FilterError on a NaN or
    infinite ensemble or a singular innovation covariance, naming the step.
    """
    spec = method_entry(method)
    backends.check(backend)
    if whole_run not in (None, False, True):
        raise ValueError(f"whole_run must be None, False or True, got {whole_run!r}")
    post_analysis = _check_post_analysis(spec, inflation, rotate)
    if spec.run is not None:
        if post_analysis:
            raise ValueError(f"inflation and rotate apply to the ensemble filters, not to "
                             f"{spec.name!r}")
        if whole_run is False:
            raise ValueError(f"method {spec.name!r} runs only as a whole run of its own; "
                             "whole_run=False applies to the ensemble filters")
        if spec.many_states:
            transition = backends.transition(transition, backend)
        return spec.run(transition, H, Q, R, ensemble, observations, rng,
                        keep_ensembles=keep_ensembles, exact_obs_cov=exact_obs_cov,
                        backend=backend)
    problem = checked_problem(ensemble, observations, H, Q, R, rng)
    check_sampled_rank(spec.analysis, problem.ensemble.shape[-2], problem.H.shape[0],
                       exact_obs_cov)
    post = None
    if post_analysis:
        if whole_run:
            raise ValueError("whole_run=True: inflation and rotate run on the per-step loop")
        whole_run = False
        post = PostAnalysis(inflation, [g.spawn(1)[0] for g in problem.rngs] if rotate else None)
    if whole_run is not False:
        whole = backends.whole_run(backend)
        out = None if whole is None else whole(
            spec, transition, problem.H, problem.R, problem.q_factor, problem.r_factor,
            problem.ensemble, problem.observations, problem.rngs,
            keep_ensembles=keep_ensembles, exact_obs_cov=exact_obs_cov, required=bool(whole_run))
        if out is not None:
            mean, spread, kept = out
            return Assimilation(method=spec.name, mean=mean, spread=spread, ensembles=kept)
        if whole_run:
            raise ValueError(
                f"whole_run=True: backend {backend!r} has no whole run for this problem "
                "(backend 'numba' has one for a scenario.ArmTransition or a ChainTransition "
                "with the compiled RK4, a method with a compiled kernel, diagonal Q and R "
                "and one Generator per batch member)")
    step = backends.step_factory(backend)(spec, transition, problem.H, problem.R,
                                          exact_obs_cov=exact_obs_cov)
    normals = backends.normals(backend)  # numpy's normals, drawn faster in numba
    draws = None if normals is None else [normals(g) for g in problem.rngs]
    return step_loop(spec, step, problem, keep_ensembles=keep_ensembles, post=post, draws=draws)


def _check_post_analysis(spec: Method, inflation: float, rotate: bool) -> bool:
    """Whether inflation or rotation is asked for, the options checked (a one-line ValueError
    if they do not fit)."""
    if isinstance(inflation, bool) or not isinstance(inflation, int | float | np.floating) \
            or not np.isfinite(inflation) or inflation < 1.0:
        raise ValueError(f"inflation must be a finite number >= 1 (1: none), got {inflation!r}")
    if rotate not in (False, True):
        raise ValueError(f"rotate must be False or True, got {rotate!r}")
    if rotate and spec.analysis is not analysis_enkf_sr:
        raise ValueError(f"rotate applies to enkf_sr (the square-root filter), not to "
                         f"{spec.name!r}")
    return inflation != 1.0 or rotate
