"""The backends by name: "numpy", always there, and "numba", armlib.compiled, loaded on first use.

A backend is chosen by the ``backend`` argument of ``filters.assimilate``, ``scenario.simulate``
and ``armlib.experiment``'s runs, never by what happened to be imported: this module resolves
the name, importing armlib.compiled (and so numba) inside ``compiled`` only when "numba" is
asked for. Without numba, asking for it is a one-line ImportError that says so; "numpy" needs
nothing but numpy and scipy. Both backends give the same numbers (to ~1e-15).

What a name gives:

- ``step_factory``: the per-step path's step, ``(method, transition, H, R, *, exact_obs_cov)
  -> step`` (``assimilation.NumpyStep``; armlib.compiled's fused ``Stepper``);
- ``whole_run``: the backend's whole-run function, or None if it has none (numpy): all T steps
  in one call, the per-step path's noise and numbers (armlib.compiled's ``assimilate_whole``,
  for the arm's transition);
- ``online_step``: the backend's fused step of the online estimator, or None (numpy: the
  per-step path's step with the noise scaled in numpy); armlib.compiled's for the arm;
- ``normals``: ``(g) -> draw``, a Generator's standard normals as the backend draws them
  (``draw(out)``, ``g.standard_normal(out=out)``'s numbers), or None (numpy's own);
- ``rk4``: the arm's RK4 over a batch (``arm.rk4_arm``; armlib.compiled's ``rk4_arm``);
- ``chain_rk4``: the n-link arm's (``chain.rk4_chain``; armlib.compiled's ``rk4_chain``);
- ``transition``: an arm's transition evaluated by the backend's RK4 (for a method that runs
  it on many states, the particle filter);
- ``prepare``: compile (or load from the cache) the backend's kernels now.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from types import ModuleType

from armlib.arm import ArmRK4, ArmTransition, rk4_arm
from armlib.assimilation import NumpyStep
from armlib.chain import rk4_chain

__all__ = ["BACKENDS", "chain_rk4", "check", "compiled", "normals", "online_step", "prepare",
           "rk4", "step_factory", "transition", "whole_run"]

#: The backends' names.
BACKENDS = ("numpy", "numba")
#: The packages the "numba" backend needs (a failed import of one of them means: not installed).
_NUMBA_PACKAGES = ("numba", "llvmlite")


def check(backend: str) -> str:
    """``backend`` if it names a backend, else a one-line ValueError naming the choices."""
    if backend not in BACKENDS:
        raise ValueError(f"unknown backend {backend!r}; expected one of {', '.join(BACKENDS)}")
    return backend


def compiled() -> ModuleType:
    """armlib.compiled, imported now if it was not. Raises a one-line ImportError if numba
    (or its llvmlite) is not installed; any other failure of the import propagates."""
    try:
        # a plain import statement: the layer test and the runs' code hash see it
        from armlib import compiled as module
    except ImportError as exc:
        missing = (exc.name or "").split(".")[0]
        if missing not in _NUMBA_PACKAGES:
            raise
        raise ImportError(f'backend="numba" needs the package {missing}, which cannot be '
                          f'imported ({exc}); install numba, or pass backend="numpy", which '
                          "works without it") from None
    return module


def step_factory(backend: str) -> Callable[..., Callable]:
    """The backend's step factory ``(method, transition, H, R, *, exact_obs_cov) -> step``."""
    if check(backend) == "numpy":
        return NumpyStep
    return compiled().Stepper


def whole_run(backend: str) -> Callable[..., tuple | None] | None:
    """The backend's whole-run function, or None for a backend without one ("numpy").

    ``(method, transition, H, R, q_factor, r_factor, ensemble (..., N, n), observations
    (..., T, m), rngs, *, keep_ensembles, exact_obs_cov, required) -> (mean, spread, ensembles
    or None)`` shaped as an Assimilation's, or None where it does not apply to the problem (or,
    unless ``required``, where the per-step path is faster).
    """
    if check(backend) == "numpy":
        return None
    return compiled().assimilate_whole


def online_step(backend: str) -> Callable[..., Callable | None] | None:
    """The backend's fused online step factory, or None for a backend without one ("numpy").

    ``(method, transition, H, R, q_factor, r_factor, rng, *, exact_obs_cov) -> step or None``
    (None where it does not apply to the problem); ``step(x, out, raw_w, raw_v, z, tau,
    stats, k, share, lo, hi)`` is one step from the step's raw normals, which then draws its
    share of the next chunk from rng (armlib.compiled's ``OnlineStep``).
    """
    if check(backend) == "numpy":
        return None
    return compiled().fused_online_step


def normals(backend: str) -> Callable[..., Callable] | None:
    """The backend's standard normals of a Generator, ``(g) -> draw`` with ``draw(out)``
    filling a 1-D array exactly as ``g.standard_normal(out=out)`` does; None for numpy
    (``g.standard_normal`` itself)."""
    if check(backend) == "numpy":
        return None
    return compiled().normal_draws


def rk4(backend: str) -> ArmRK4:
    """The backend's RK4 of the arm, ``(x (..., 4), arm, dt, tau (3, 2) or None) -> (..., 4)``."""
    if check(backend) == "numpy":
        return rk4_arm
    return compiled().rk4_arm


def chain_rk4(backend: str) -> Callable[..., object]:
    """The backend's RK4 of the n-link arm, ``(x (..., 2n), chain, dt, tau (3, n) or None) ->
    (..., 2n)``."""
    if check(backend) == "numpy":
        return rk4_chain
    return compiled().rk4_chain


def transition(transition: Callable, backend: str) -> Callable:
    """``transition`` evaluated by the backend's RK4: an ``arm.ArmTransition`` with its rk4
    replaced by ``rk4(backend)`` (the same numbers to ~1e-16 per step); any other transition
    (a chain's from ``Scenario.transition_on`` has its backend's already) as it is."""
    if isinstance(transition, ArmTransition):
        return dataclasses.replace(transition, rk4=rk4(backend))
    return transition


def prepare(backend: str) -> None:
    """Compile (or load from numba's cache) the backend's kernels now, so that no timed region
    includes it. Nothing to do for "numpy"."""
    if check(backend) == "numba":
        compiled().prepare()
