"""The fused assimilation step: forecast, checks, analysis, mean and spread in one call.

``Stepper`` is the "numba" backend's step of ``filters.assimilate``'s per-step path
(``backends.step_factory``): the loop body of ``assimilation.NumpyStep`` compiled, the arm's
RK4 inside it when the transition is an ``arm.ArmTransition``. ``analysis_enkf`` /
``analysis_enkf_sr`` are drop-in compiled replacements of ``armlib.analysis``'s. Same results
(to ~1e-15) and the same FilterErrors. The step's body for one ensemble, ``one_ensemble``, is
also each step of ``whole_run``'s.

Kernels compile on first use for one signature each and are cached on disk (``cache=True``);
a large batch of ensembles (or one large ensemble's RK4) runs in ``threads``. ``error_model=
"numpy"``: a division by zero gives inf or NaN (caught by the finiteness checks, as in numpy).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from armlib import analysis as maths
from armlib.arm import ArmTransition
from armlib.assimilation import Method
from armlib.compiled import analysis, threads, unrolled
from armlib.compiled.analysis import ANALYSED, COV_NOT_FINITE, COV_SINGULAR, FORECAST, OK
from armlib.compiled.arm import RK4_SIG, arm_parameters, rk4_rows
from armlib.compiled.jit import compiled
from armlib.methods import METHODS

__all__ = ["CHECK_FORECAST", "KERNELS", "RK4_FORECAST", "Stepper", "analysis_enkf",
           "analysis_enkf_sr", "compiled_method", "one_ensemble", "one_status", "owned", "prepare"]

# Forecast modes of the step kernel.
NO_FORECAST, CHECK_FORECAST, RK4_FORECAST = 0, 1, 2
#: Method.kernel -> the step kernel's ``sr`` flag.
KERNELS = {"stochastic": False, "square_root": True}


@njit(cache=True, error_model="numpy")
def one_ensemble(x, w, v, z, H, R, tau, prm, dt, forecast, sr, exact, mean, spread, flags):
    """Forecast (if asked) and analysis of one ensemble x (N, n) in place, its mean, spread.

    flags (3,) <- [forecast not finite, innovation covariance status, analysed not finite].
    """
    if forecast == RK4_FORECAST:
        rk4_rows(x, x, w, 0, x.shape[0], dt, tau, prm, True)
    if forecast != NO_FORECAST and not analysis.all_finite(x):
        flags[0] = 1
        return
    flags[1] = analysis.analyse(x, v, z, H, R, sr, exact)
    if flags[1] != OK:
        return
    if x.shape[1] == 4:
        unrolled.mean_spread4(x, mean, spread)
        # A non-finite member makes its column's mean non-finite: finite means spare the pass
        # over x (only finite members whose sum overflows need it).
        finite = (np.isfinite(mean[0]) and np.isfinite(mean[1]) and np.isfinite(mean[2])
                  and np.isfinite(mean[3])) or analysis.all_finite(x)
    else:
        finite = analysis.mean_spread(x, mean, spread)
    if not finite:
        flags[2] = 1


@njit(cache=True, inline="always", error_model="numpy")
def one_status(flags):
    """The status of one ensemble's step from ``one_ensemble``'s flags (3,): the first failing
    check in the numpy path's order (OK if none)."""
    return FORECAST if flags[0] else flags[1] if flags[1] != OK else ANALYSED if flags[2] else OK


@njit(cache=True, nogil=True, error_model="numpy")
def _step(x, w, v, z, H, R, tau, prm, dt, forecast, sr, exact, mean, spread):
    """One assimilation step for a batch of ensembles x (B, N, n), in place. Returns a status.

    forecast: RK4_FORECAST  x <- rk4(x) + w, then check finiteness;
              CHECK_FORECAST  x is already the forecast, check finiteness;
              NO_FORECAST  x is the forecast, no check (a bare analysis).
    Then each ensemble's analysis (v (B, N, m), z (B, m)) and the analysed ensembles' mean and
    spread (B, n). The status is the first failing check in the numpy path's order: any
    forecast, then any innovation covariance, then any analysed ensemble (the lowest code).
    """
    n_batch = x.shape[0]
    flags = np.zeros((n_batch, 3), dtype=np.int64)
    for b in range(n_batch):
        one_ensemble(x[b], w[b], v[b], z[b], H, R, tau, prm, dt, forecast, sr, exact, mean[b],
                      spread[b], flags[b])
    for b in range(n_batch):
        if flags[b, 0] != 0:
            return FORECAST
    for code in (COV_NOT_FINITE, COV_SINGULAR):
        for b in range(n_batch):
            if flags[b, 1] == code:
                return code
    for b in range(n_batch):
        if flags[b, 2] != 0:
            return ANALYSED
    return OK


# One signature, every array of layout 'A': C-contiguous arrays and strided views (the noise
# of a batch is one) both fit it, so no call ever triggers a second compilation.
_A3, _A2, _A1 = "float64[:, :, :]", "float64[:, :]", "float64[:]"
_STEP_SIG = (f"int64({_A3}, {_A3}, {_A3}, {_A2}, {_A2}, {_A2}, {_A2}, {_A1}, float64, int64, "
             f"boolean, boolean, {_A2}, {_A2})")


def _first_failure(statuses) -> int:
    """The status of the whole batch from its parts' statuses (the lowest non-zero code)."""
    failed = [s for s in statuses if s != OK]
    return min(failed) if failed else OK


def owned(a) -> np.ndarray:
    """A writeable C-contiguous float copy."""
    return np.array(a, dtype=float, order="C", copy=True)


def _writeable(a) -> np.ndarray:
    """a as a writeable float array (the kernels' signature), copied only if it is not one."""
    a = np.asarray(a, dtype=float)
    return a if a.flags.writeable else a.copy()


_ZERO_TAU, _ZERO_PRM = np.zeros((3, 2)), np.zeros(7)


def compiled_method(method: str | Method) -> Method:
    """The registry entry of a method (by name or itself); it must have a compiled kernel."""
    spec = METHODS[method] if isinstance(method, str) else method
    if spec.kernel not in KERNELS:
        raise ValueError(f"method {spec.name!r} has no compiled kernel")
    return spec


def _analysis(method, ensemble, H, R, z, perturbations, exact_obs_cov, step):
    sr = KERNELS[compiled_method(method).kernel]
    exact_obs_cov = exact_obs_cov and sr
    ensemble = np.asarray(ensemble, dtype=float)
    H, R = owned(H), owned(R)
    *batch, n_members, n = ensemble.shape
    batch = tuple(batch)
    m = H.shape[0]
    if H.shape != (m, n) or R.shape != (m, m):
        raise ValueError(f"shapes do not fit: ensemble (..., N, {n}), H {H.shape}, R {R.shape}")
    n_batch = int(np.prod(batch)) if batch else 1
    x = owned(ensemble.reshape(n_batch, n_members, n))
    z = owned(np.broadcast_to(np.asarray(z, dtype=float), batch + (m,)).reshape(n_batch, m))
    if sr and exact_obs_cov:
        v = np.zeros((n_batch, 1, m))
    else:
        if perturbations is None:
            raise ValueError("enkf_sr with C = S S^T + E E^T needs the perturbations E")
        v = np.broadcast_to(np.asarray(perturbations, dtype=float), batch + (n_members, m))
        v = owned(v.reshape(n_batch, n_members, m))
    stats = np.empty((n_batch, n))
    status = compiled(_step, _STEP_SIG)(x, x, v, z, H, R, _ZERO_TAU, _ZERO_PRM, 0.0,
                                        NO_FORECAST, sr, bool(exact_obs_cov), stats, stats)
    if status in (COV_NOT_FINITE, COV_SINGULAR):  # numpy's analyses check nothing else
        raise maths.FilterError(method, step, analysis.cause(status))
    return x.reshape(ensemble.shape)


def _drop_in(name: str, reference: maths.Analysis) -> maths.Analysis:
    """The compiled drop-in replacement of the analysis ``reference`` of the method ``name``."""

    def analysis(ensemble: np.ndarray, H: np.ndarray, R: np.ndarray, z: np.ndarray,
                 perturbations: np.ndarray | None = None, *, exact_obs_cov: bool = False,
                 step: int = 0) -> np.ndarray:
        return _analysis(name, ensemble, H, R, z, perturbations, exact_obs_cov, step)

    analysis.__name__ = analysis.__qualname__ = reference.__name__
    analysis.__doc__ = (f"``armlib.analysis.{reference.__name__}``, compiled: the same arguments "
                        "(ensemble (..., N, n), H (m, n), R (m, m), z (..., m), perturbations "
                        "(..., N, m)), results (the analysed (..., N, n)) and errors.")
    return analysis


#: Compiled ``analysis.analysis_enkf`` (eqs. 11-14) and ``analysis.analysis_enkf_sr`` (24-34).
analysis_enkf = _drop_in("enkf", maths.analysis_enkf)
analysis_enkf_sr = _drop_in("enkf_sr", maths.analysis_enkf_sr)


class Stepper:
    """The per-step path's step of ``filters.assimilate``: transition + w, checks, analysis,
    mean and spread.

    ``step = Stepper(method, transition, H, R, exact_obs_cov=...)``, then for each step k
    ``ensemble, mean, spread = step(ensemble, k, w, v, z)`` with w (..., N, n), v (..., N, m),
    z (..., m) as ``assimilate`` has them; method: a name or entry of methods.METHODS with a
    compiled kernel. If ``transition`` is an ``arm.ArmTransition`` its RK4 runs inside the
    compiled step; any other transition is called from Python, as in the numpy loop. Raises
    ``FilterError`` with the numpy loop's messages. The returned arrays are buffers that the
    next call overwrites: copy them to keep them.
    """

    def __init__(self, method: str | Method, transition, H, R, *, exact_obs_cov: bool = False):
        spec = compiled_method(method)
        self.method, self.transition = spec.name, transition
        self.H, self.R = owned(H), owned(R)
        self.sr, self.exact = KERNELS[spec.kernel], bool(exact_obs_cov)
        self.fused = isinstance(transition, ArmTransition) and self.H.shape[1] == 4
        self.prm, self.dt, self.taus = _ZERO_PRM, 0.0, None
        if self.fused:
            self.prm, self.dt = arm_parameters(transition.arm), float(transition.dt)
            if transition.tau_stages is not None:
                self.taus = owned(transition.tau_stages)
        self.step = compiled(_step, _STEP_SIG)
        self.buf = None

    def __call__(self, ensemble: np.ndarray, k: int, w: np.ndarray, v: np.ndarray,
                 z: np.ndarray, tau: np.ndarray | None = None,
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Step k: ensemble (..., N, n) -> (analysed ensemble, mean (..., n), spread (..., n)).

        tau: (3, 2) stage torques of this step instead of the transition's tau_stages[k]
        (``assimilation.NumpyStep``'s argument), or None."""
        given = tau
        *batch, n_members, n = ensemble.shape
        n_batch = int(np.prod(batch)) if batch else 1
        m = self.H.shape[0]
        if self.buf is None or self.buf.shape != (n_batch, n_members, n):
            self.buf = np.empty((n_batch, n_members, n))
            self.view = self.buf.reshape(ensemble.shape)
            self.mean, self.spread = np.empty((n_batch, n)), np.empty((n_batch, n))
        x, mean, spread = self.buf, self.mean, self.spread
        w3 = _writeable(w).reshape(n_batch, n_members, n)
        v3 = _writeable(v).reshape(n_batch, n_members, m)
        z2 = _writeable(z).reshape(n_batch, m)
        mode, tau = CHECK_FORECAST, _ZERO_TAU
        big = n_batch * n_members >= threads.PARALLEL_ROWS
        if self.fused:
            if ensemble is not self.view:
                self.view[...] = ensemble
            mode = RK4_FORECAST
            if given is not None:
                tau = _writeable(given)
            elif self.taus is not None:
                tau = self.taus[k]
            if n_batch == 1 and big:  # one large ensemble: the RK4 by rows in threads
                rk4, rows, wr = compiled(rk4_rows, RK4_SIG), x[0], w3[0]
                threads.in_threads(lambda lo, hi: rk4(rows, rows, wr, lo, hi, self.dt, tau,
                                                      self.prm, True), threads.split(n_members))
                mode = CHECK_FORECAST
        else:
            forecast = (self.transition(ensemble, k) if given is None
                        else self.transition(ensemble, k, tau=given))
            np.add(forecast, w, out=self.view)
        step, prm, dt, sr, exact, H, R = (self.step, self.prm, self.dt, self.sr, self.exact,
                                          self.H, self.R)

        if big:
            def part(lo, hi):
                return step(x[lo:hi], w3[lo:hi], v3[lo:hi], z2[lo:hi], H, R, tau, prm, dt,
                            mode, sr, exact, mean[lo:hi], spread[lo:hi])

            status = _first_failure(threads.in_threads(part, threads.split(n_batch)))
        else:  # one part, in this thread: no hand-over (the online estimator's latency)
            status = step(x, w3, v3, z2, H, R, tau, prm, dt, mode, sr, exact, mean, spread)
        if status != OK:
            raise maths.FilterError(self.method, k, analysis.cause(status))
        out = tuple(batch) + (n,)
        return self.view, mean.reshape(out), spread.reshape(out)


def prepare() -> None:
    """Compile (or load from the on-disk cache) every kernel now, so that no timed region
    ever includes it: the fused step and the arm's RK4 over member rows."""
    compiled(_step, _STEP_SIG)
    compiled(rk4_rows, RK4_SIG)
