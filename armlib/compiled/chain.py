"""The n-link arm's dynamics (armlib.chain's link-first functions) compiled, for one state.

For a control loop written in numba, or called from Python where numpy's per-call overhead
dominates at small n: the kernels are armlib.chain's very functions (``LINK_FORMS``, made
callable from kernels in armlib.compiled.jit), compiled once into numba's cache and keyed to
armlib/chain.py's source (an edit recompiles them). Every array is float64 and one member's:
theta, omega, tau (n,), B (n, n); the Python wrappers take a ``Chain`` and make them so.
``rk4_chain`` steps the rows (members) of an ensemble (N, 2n), a loop over them in the kernel.

Cost: the kernel makes its scratch once per call (``rk4_work``) and steps every row with the
link-first functions' ``*_into`` forms, which make no arrays. Measured on the bench's machine (2
cores, N = 300, bench/bench.py's chain section): one thread 508 us a step at n = 2 and 722 us at
n = 7 (1.7 and 2.4 us a member), the members split over the 2 threads (``PARALLEL_MEMBERS``) 344
and 491 us; faster than numpy's batch at every n measured but n = 2 on one thread, and a Python
loop over the members calling pinocchio's ``aba`` took 5.7 ms at n = 7: 11.7 x with the threads,
8.0 x on one. What is left is less the arithmetic than numba's reference counting of the arrays
each call is passed: at n = 2 a forward dynamics costs 322 ns where its frames, CRBA, RNEA and
Cholesky solve take 70 ns together; inlining the stage's functions
(``register_jitable(inline='always')``) gained 1.2 x at n = 7 and doubled the kernels' compile
time (68 to 148 s), so they stay calls. A one-state call from Python costs 7 to 15 us, mostly
numba's dispatch.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from armlib import chain as maths
from armlib.chain import Chain
from armlib.compiled import (
    jit,  # noqa: F401  (registers armlib.chain's link-first functions)
    threads,
)

__all__ = ["chain_parameters", "coriolis_matrix", "energies", "forward_dynamics", "hand_jacobian",
           "inverse_dynamics", "mass_matrix", "rk4_chain"]


@njit(cache=True, nogil=True, error_model="numpy")
def _forward_dynamics(m, L, Lg, I, B, gravity, theta, omega, tau):  # noqa: E741
    return maths.forward_dynamics_links(m, L, Lg, I, B, gravity, theta, omega, tau)


@njit(cache=True, nogil=True, error_model="numpy")
def _mass_matrix(m, L, Lg, I, theta):  # noqa: E741
    return maths.crba_links(m, L, Lg, I, theta)


@njit(cache=True, nogil=True, error_model="numpy")
def _coriolis_matrix(m, L, Lg, theta, omega):
    return maths.coriolis_links(m, L, Lg, theta, omega)


@njit(cache=True, nogil=True, error_model="numpy")
def _inverse_dynamics(m, L, Lg, I, gravity, theta, omega, omega_dot):  # noqa: E741
    return maths.rnea_links(m, L, Lg, I, gravity, theta, omega, omega_dot)


@njit(cache=True, nogil=True, error_model="numpy")
def _energies(m, L, Lg, I, gravity, theta, omega):  # noqa: E741
    return (maths.kinetic_energy_links(m, L, Lg, I, theta, omega),
            maths.potential_energy_links(m, L, Lg, gravity, theta))


@njit(cache=True, nogil=True, error_model="numpy")
def _hand_jacobian(L, theta):
    jx, jy = maths.hand_jacobian_links(L, theta)
    out = np.empty((2, theta.shape[0]))
    out[0], out[1] = jx, jy
    return out


#: From this many members on, ``rk4_chain`` steps them in ``threads`` (split by members, so
#: the numbers do not depend on the count): a member's step costs 2-5 us (n = 2..16), so the
#: hand-over pays from a few dozen members (the arm's 0.05 us step waits for PARALLEL_ROWS).
PARALLEL_MEMBERS = 64


@njit(cache=True, nogil=True, error_model="numpy")
def _rk4_rows(m, L, Lg, I, B, gravity, x, tau, dt, out, lo, hi):  # noqa: E741
    """Rows lo..hi-1 of x (N, 2n) one RK4 step on, into out's rows (nogil: a thread each)."""
    n = x.shape[1] // 2
    work = maths.rk4_work(np.zeros(n))  # the scratch, made once for all the rows
    for r in range(lo, hi):
        maths.rk4_into(m, L, Lg, I, B, gravity, x[r, :n], x[r, n:], tau, dt, work, out[r, :n],
                       out[r, n:])


_PARAMETERS: dict[Chain, tuple[np.ndarray, ...]] = {}


def chain_parameters(chain: Chain) -> tuple[np.ndarray, ...]:
    """(m, L, Lg, I, B) of the chain as the kernels take them, made once per chain (a Chain is
    frozen); never modified."""
    prm = _PARAMETERS.get(chain)
    if prm is None:
        prm = _PARAMETERS.setdefault(chain, (*chain.arrays(), chain.B_matrix))
    return prm


def rk4_chain(x: np.ndarray, chain: Chain, dt: float, tau: np.ndarray | None = None) -> np.ndarray:
    """One RK4 step of the chain for real states x (..., 2n); tau (3, n) stage torques or None.

    ``armlib.chain.rk4_chain`` compiled, member by member (the same numbers to rounding), in
    ``threads`` from PARALLEL_MEMBERS members on. Returns a new (..., 2n) array.
    """
    n = chain.n
    x = np.asarray(x)
    if np.iscomplexobj(x):
        raise ValueError("the compiled rk4_chain takes real states; armlib.chain.rk4_chain "
                         "takes complex ones (complex-step derivatives)")
    stages = maths.rk4_arguments(chain, x, tau)
    rows = np.ascontiguousarray(x.reshape(-1, 2 * n), dtype=float)
    out = np.empty(rows.shape)
    prm, gravity, dt = chain_parameters(chain), float(chain.gravity), float(dt)
    n_rows = rows.shape[0]
    threads.in_threads(lambda lo, hi: _rk4_rows(*prm, gravity, rows, stages, dt, out, lo, hi),
                       threads.parts(n_rows, n_rows, PARALLEL_MEMBERS))
    return out.reshape(x.shape)


def _vector(chain: Chain, name: str, value: np.ndarray) -> np.ndarray:
    """``value`` as a C-contiguous float64 (n,) array, or a one-line error naming it."""
    a = np.ascontiguousarray(value, dtype=float)
    if a.shape != (chain.n,):
        raise ValueError(f"{name} must be ({chain.n},) for this {chain.n}-link arm, got {a.shape}")
    return a


def forward_dynamics(chain: Chain, theta: np.ndarray, omega: np.ndarray,
                     tau: np.ndarray) -> np.ndarray:
    """omega_dot = M^-1 (tau - h - B omega) (n,) of one state: ``armlib.chain.forward_dynamics``."""
    return _forward_dynamics(*chain_parameters(chain), float(chain.gravity),
                             _vector(chain, "theta", theta), _vector(chain, "omega", omega),
                             _vector(chain, "tau", tau))


def mass_matrix(chain: Chain, theta: np.ndarray) -> np.ndarray:
    """M(theta) (n, n) by the composite rigid body algorithm: ``armlib.chain.mass_matrix``."""
    return _mass_matrix(*chain_parameters(chain)[:4], _vector(chain, "theta", theta))


def coriolis_matrix(chain: Chain, theta: np.ndarray, omega: np.ndarray) -> np.ndarray:
    """C(theta, omega) (n, n), Christoffel form: ``armlib.chain.coriolis_matrix``."""
    return _coriolis_matrix(*chain_parameters(chain)[:3], _vector(chain, "theta", theta),
                            _vector(chain, "omega", omega))


def inverse_dynamics(chain: Chain, theta: np.ndarray, omega: np.ndarray,
                     omega_dot: np.ndarray) -> np.ndarray:
    """M omega_dot + h (n,) by recursive Newton-Euler: ``armlib.chain.inverse_dynamics``."""
    return _inverse_dynamics(*chain_parameters(chain)[:4], float(chain.gravity),
                             _vector(chain, "theta", theta), _vector(chain, "omega", omega),
                             _vector(chain, "omega_dot", omega_dot))


def energies(chain: Chain, theta: np.ndarray, omega: np.ndarray) -> tuple[float, float]:
    """(kinetic, potential) energy of one state (J): ``armlib.chain.kinetic_energy`` and
    ``potential_energy``."""
    return _energies(*chain_parameters(chain)[:4], float(chain.gravity),
                     _vector(chain, "theta", theta), _vector(chain, "omega", omega))


def hand_jacobian(chain: Chain, theta: np.ndarray) -> np.ndarray:
    """d(hand)/d(theta) (2, n), rows x and y: ``armlib.chain.hand_jacobian``."""
    return _hand_jacobian(chain_parameters(chain)[1], _vector(chain, "theta", theta))
