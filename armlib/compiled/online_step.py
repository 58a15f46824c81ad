"""The online estimator's step of the arm in one compiled call: noise, RK4, checks, analysis.

``fused_online_step`` is the "numba" backend's online step (``backends.online_step``), what
``armlib.online.Estimator`` runs per measurement where it applies (an ``arm.ArmTransition``,
n = 4, a method with a compiled kernel, exact-product noise factors: ``whole_run``'s
conditions). One call does what ``whole_run.run_member`` does for one step, with the same
functions: the step's normals scaled by the factors (``whole_run.scaled_noise``), the RK4
forecast + w (``arm.rk4_arm_scalar`` over the rows), the finiteness checks, the analysis and
the mean and spread (``stepper.one_ensemble``). So it gives the whole run's numbers to the bit.
Then, if the step succeeded, it draws the step's share of the noise stream's next chunk
(``normals.draw_normals``, numpy's normals).

The forecast is written into a second buffer: the ensemble the step starts from is never
changed, so a failed step leaves it as it was (the estimator swaps the buffers on success).
"""

from __future__ import annotations

import functools
from collections.abc import Callable

import numpy as np
from numba import njit

from armlib import analysis as maths
from armlib.arm import ArmTransition
from armlib.assimilation import Method
from armlib.compiled import analysis
from armlib.compiled.analysis import OK
from armlib.compiled.arm import cached_parameters, rk4_rows
from armlib.compiled.jit import compiled
from armlib.compiled.normals import draw_normals, generator_addresses
from armlib.compiled.normals import prepare as prepare_normals
from armlib.compiled.stepper import CHECK_FORECAST, KERNELS, one_ensemble, one_status, owned
from armlib.compiled.whole_run import exact_product, scaled_noise, sparse_rows
from armlib.compiled.whole_run import prepare as prepare_whole_run

__all__ = ["ONLINE_SIG", "OnlineStep", "fused_online_step", "online_kernel"]


@njit(cache=True, nogil=True, error_model="numpy")
def online_kernel(q_column, q_scale, r_column, r_scale, H, R, prm, dt, sr, exact, state,
                  next_uint64, next_double, x, out, raw_w, raw_v, z, tau, stats, share, lo, hi):
    """One step of one ensemble: out (N, n) <- the analysed rk4(x) + w; x is not changed.

    Constants first (bound once): the factors as ``whole_run.sparse_rows`` gives them (q_column,
    q_scale (n,), r_column, r_scale (m,)), H (m, n), R (m, m), prm (7,), dt, sr, exact, and the
    Generator's addresses (``normals.generator_addresses``). Then x (N, n), out (N, n), raw_w
    (N, q) and raw_v (N, r) the step's normals, z (m,), tau (3, 2) stage torques, stats (2, n)
    <- [mean, spread]; and, once the step has succeeded, share[lo:hi] <- the Generator's next
    normals (the step's share of the noise stream's next chunk). Returns a status
    (``analysis.OK`` or a fault's code; then nothing is drawn).
    """
    n_members = x.shape[0]
    w, v = np.empty((n_members, x.shape[1])), np.empty((n_members, H.shape[0]))
    scaled_noise(raw_w, q_column, q_scale, w)
    scaled_noise(raw_v, r_column, r_scale, v)
    rk4_rows(x, out, w, 0, n_members, dt, tau, prm, True)
    flags = np.zeros(3, dtype=np.int64)
    one_ensemble(out, w, v, z, H, R, tau, prm, dt, CHECK_FORECAST, sr, exact, stats[0],
                 stats[1], flags)
    status = one_status(flags)
    if status == OK:
        draw_normals(state, next_uint64, next_double, share, lo, hi)
    return status


_A2, _A1, _I1 = "float64[:, :]", "float64[:]", "int64[:]"
ONLINE_SIG = (f"int64({_I1}, {_A1}, {_I1}, {_A1}, {_A2}, {_A2}, {_A1}, float64, boolean, "
              f"boolean, int64, int64, int64, {_A2}, {_A2}, {_A2}, {_A2}, {_A1}, {_A2}, {_A2}, "
              f"{_A1}, int64, int64)")


class OnlineStep:
    """``step(x, out, raw_w, raw_v, z, tau, stats, k, share, lo, hi)``: the fused step of
    ``online_kernel`` with its constants bound (and rng's addresses, the Generator the share's
    normals come from); raises ``FilterError`` (the per-step path's) at a fault.

    x, out (N, n) (C-contiguous float, distinct), raw_w (N, q), raw_v (N, r), z (m,), tau
    (3, 2) or None (the transition's tau_stages[k], or zeros), stats (2, n) <- [mean, spread];
    share (L,), lo, hi: where the step's share of the next chunk's normals goes (lo == hi:
    none). The arguments are not checked (the estimator makes them): the caller's shapes must
    be right.
    """

    def __init__(self, method: Method, transition: ArmTransition, H: np.ndarray,
                 R: np.ndarray, q_factor: np.ndarray, r_factor: np.ndarray,
                 rng: np.random.Generator, *, exact_obs_cov: bool = False):
        self.method, self.generator = method.name, rng  # the addresses point into rng
        (q_column, q_scale), (r_column, r_scale) = sparse_rows(q_factor), sparse_rows(r_factor)
        self.kernel = functools.partial(
            compiled(online_kernel, ONLINE_SIG), q_column, q_scale, r_column, r_scale,
            owned(H), owned(R), cached_parameters(transition.arm), float(transition.dt),
            KERNELS[method.kernel], bool(exact_obs_cov), *generator_addresses(rng))
        self.taus = None if transition.tau_stages is None else owned(transition.tau_stages)
        self.zero_tau = np.zeros((3, 2))

    def __call__(self, x: np.ndarray, out: np.ndarray, raw_w: np.ndarray, raw_v: np.ndarray,
                 z: np.ndarray, tau: np.ndarray | None, stats: np.ndarray, k: int,
                 share: np.ndarray, lo: int, hi: int) -> None:
        """Step k (class docstring)."""
        if tau is None:
            tau = self.zero_tau if self.taus is None else self.taus[k]
        status = self.kernel(x, out, raw_w, raw_v, z, tau, stats, share, lo, hi)
        if status:
            raise maths.FilterError(self.method, k, analysis.cause(status))


def fused_online_step(method: Method, transition, H: np.ndarray, R: np.ndarray,
                      q_factor: np.ndarray, r_factor: np.ndarray, rng: np.random.Generator, *,
                      exact_obs_cov: bool = False) -> Callable | None:
    """The fused online step (``OnlineStep``) for this problem, or None where it does not
    apply (then the estimator runs the backend's ``Stepper`` with numpy's noise scaling).

    method: a registry entry; transition: an arm.ArmTransition (n = 4); H (m, n), R (m, m);
    q_factor (n, q), r_factor (m, r): ``assimilation.noise_factor`` of Q and R; rng: the
    Generator of the noise.
    """
    if (method.kernel not in KERNELS or not isinstance(transition, ArmTransition)
            or H.shape[1] != 4 or not exact_product(q_factor) or not exact_product(r_factor)):
        return None
    return OnlineStep(method, transition, H, R, q_factor, r_factor, rng,
                      exact_obs_cov=exact_obs_cov)


def prepare() -> None:
    """Compile (or load from the on-disk cache) every kernel now, so that no timed region
    ever includes it: the online step's and its draws', the whole run's, the fused step's,
    the RK4's."""
    prepare_whole_run()
    prepare_normals()
    compiled(online_kernel, ONLINE_SIG)
