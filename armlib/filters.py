"""Ensemble Kalman filters (the paper's sections 3 and 4) and the exact Kalman filter.

Conventions (as in DAPPER): an ensemble is an array (..., N, n), members in rows, with any
leading batch shape (e.g. Monte Carlo seeds); H is (m, n), Q (n, n), R (m, m).

Public entry point::

    result = assimilate(method, transition, H, Q, R, ensemble, observations, rng)

``method`` names an entry of ``METHODS``: ``"enkf"`` (stochastic EnKF, eqs. 7-16) or
``"enkf_sr"`` (Evensen's square-root analysis, eqs. 17-34 as corrected in design.md section 2).
Each step k = 0 .. T-1 is the time update (eqs. 9 / 23) ``x_i <- transition(x, k)_i + w_i``
with ``w_i ~ N(0, Q)``, then the measurement update with ``observations[..., k, :]``.

The step is a backend's (``BACKENDS``): "numpy", this module's ``NumpyStep``, always there;
"numba", armlib.compiled's fused step, registered when ``armlib.compiled`` is imported (this
module never imports it). A backend may also run all the steps in one call (``WHOLE_RUNS``:
armlib.compiled does for the arm), with this module's noise in its order. The m x m algebra
of both is ``armlib.algebra``'s.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from armlib import algebra

__all__ = [
    "BACKENDS",
    "CAUSES",
    "METHODS",
    "Assimilation",
    "FilterError",
    "Method",
    "NumpyStep",
    "Registry",
    "WHOLE_RUNS",
    "analysis_enkf",
    "analysis_enkf_sr",
    "assimilate",
    "innovation_singular",
    "kalman_filter",
    "noise_factor",
]

# The faults a filter step reports (FilterError.cause), in the order the step checks them.
FORECAST_NOT_FINITE = "forecast ensemble is not finite (NaN or inf)"
COV_NOT_FINITE = "innovation covariance is not finite"
COV_SINGULAR = "innovation covariance is singular"
ANALYSED_NOT_FINITE = "analysed ensemble is not finite (NaN or inf)"
CAUSES = (FORECAST_NOT_FINITE, COV_NOT_FINITE, COV_SINGULAR, ANALYSED_NOT_FINITE)
#: C is singular if its smallest eigenvalue is below this fraction of its largest ...
EIG_FLOOR = 1e-13
#: ... or an innovation standard deviation below this fraction of 1 + |z|_max.
SD_FLOOR = 1e-8

#: Noise is drawn this many steps at a time (the draws do not depend on it being chunked, only
#: on its value, which is fixed so that a seed always gives the same numbers).
NOISE_CHUNK = 64

Transition = Callable[[np.ndarray, int], np.ndarray]


class FilterError(RuntimeError):
    """A numerical fault in a filter: names the method, the step and the cause."""

    def __init__(self, method: str, step: int, cause: str):
        self.method, self.step, self.cause = method, step, cause
        super().__init__(f"{method}: step {step}: {cause}")


@dataclass(frozen=True)
class Assimilation:
    """What ``assimilate`` returns. Shapes for a batch (...), T analyses, N members, n states.

    mean: (..., T, n) ensemble mean after each analysis;
    spread: (..., T, n) ensemble standard deviation (ddof=1) after each analysis;
    ensembles: (..., T, N, n) the analysed ensembles, or None unless ``keep_ensembles``.
    """

    method: str
    mean: np.ndarray
    spread: np.ndarray
    ensembles: np.ndarray | None = None


def noise_factor(cov: np.ndarray) -> np.ndarray:
    """A factor L (n, r) with L L^T = cov for a symmetric PSD cov (n, n), r = rank (may be 0).

    Zero eigenvalues are dropped, so a singular (or zero) Q costs no random draws.
    """
    cov = np.asarray(cov, dtype=float)
    if cov.ndim != 2 or cov.shape[0] != cov.shape[1]:
        raise ValueError(f"covariance must be square, got shape {cov.shape}")
    if not np.allclose(cov, cov.T, rtol=0, atol=1e-12 * max(1.0, np.abs(cov).max())):
        raise ValueError("covariance must be symmetric")
    if not np.any(cov):
        return np.zeros((cov.shape[0], 0))
    if np.count_nonzero(cov - np.diag(np.diag(cov))) == 0:  # diagonal: exact, no eigh rounding
        d = np.diag(cov)
        if np.any(d < 0):
            raise ValueError("covariance must be positive semidefinite")
        keep = np.flatnonzero(d > 0)
        factor = np.zeros((cov.shape[0], keep.size))
        factor[keep, np.arange(keep.size)] = np.sqrt(d[keep])
        return factor
    lam, vec = np.linalg.eigh(cov)
    tol = 1e-12 * lam.max()
    if lam.min() < -tol:
        raise ValueError("covariance must be positive semidefinite")
    keep = lam > tol
    return vec[:, keep] * np.sqrt(lam[keep])


def _anomalies(ensemble: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Ensemble mean (..., 1, n) and anomalies A = x (I - 1_N) (..., N, n) (eqs. 21-22, 24-26)."""
    mean = ensemble.mean(axis=-2, keepdims=True)
    return mean, ensemble - mean


def innovation_singular(lam_min, lam_max, z_max, scale):
    """Whether an innovation covariance C is singular, from its extreme eigenvalues.

    Singular: lam_min below EIG_FLOOR of |lam_max|, or an innovation standard deviation below
    SD_FLOOR of the observation's magnitude 1 + z_max (``scale`` is the factor C carries, 1 or
    N - 1). Scalars or arrays (...,); armlib.compiled compiles this same function.
    """
    floor = scale * (SD_FLOOR * (1.0 + z_max)) ** 2
    return (lam_min <= EIG_FLOOR * abs(lam_max)) | (lam_min <= floor)


def _check_innovation_cov(c: np.ndarray, lam: np.ndarray, z: np.ndarray, scale: float,
                          method: str, step: int) -> None:
    """Raise FilterError if any innovation covariance c (..., m, m) with eigenvalues lam
    (..., m), ascending, is not finite or singular (``innovation_singular``). z: (..., m)."""
    if not np.all(np.isfinite(c)):
        raise FilterError(method, step, COV_NOT_FINITE)
    if np.any(innovation_singular(lam[..., 0], lam[..., -1], np.abs(z).max(axis=-1), scale)):
        raise FilterError(method, step, COV_SINGULAR)


def _eigh(c: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Eigenvalues (..., m) and eigenvectors (..., m, m) of c, or NaNs if c is not finite."""
    if not np.all(np.isfinite(c)):
        return np.full(c.shape[:-1], np.nan), np.full(c.shape, np.nan)
    return np.linalg.eigh(c)


def _last(a: np.ndarray, k: int) -> np.ndarray:
    """a (..., *core) with its k core axes moved first: algebra's batch-last layout."""
    return np.moveaxis(a, tuple(range(-k, 0)), tuple(range(k)))


def _first(a: np.ndarray, k: int) -> np.ndarray:
    """The inverse of ``_last``: the k leading core axes moved back to the end."""
    return np.moveaxis(a, tuple(range(k)), tuple(range(-k, 0)))


def _gathered(ensemble: np.ndarray, H: np.ndarray):
    """Mean (..., 1, n), anomalies A, S = A H^T (..., N, m), S^T S (..., m, m), S^T A (m, n)."""
    mean, a = _anomalies(ensemble)
    s = a @ H.T
    st = np.swapaxes(s, -1, -2)
    return mean, a, s, st @ s, st @ a


def analysis_enkf(
    ensemble: np.ndarray,
    H: np.ndarray,
    R: np.ndarray,
    z: np.ndarray,
    perturbations: np.ndarray,
    *,
    exact_obs_cov: bool = False,
    step: int = 0,
) -> np.ndarray:
    """Stochastic EnKF analysis with perturbed observations (eqs. 11-14).

    ensemble: (..., N, n) forecast; H: (m, n); R: (m, m); z: (..., m) the observation;
    perturbations: (..., N, m) draws v_i ~ N(0, R). Returns the analysed ensemble (..., N, n).
    exact_obs_cov is accepted for a common signature with analysis_enkf_sr and has no effect
    (this C carries R itself).

        P = A^T A / (N - 1)                       (eq. 11, A the anomalies)
        K = P H^T (H P H^T + R)^-1                (eq. 13, algebra.enkf_gain)
        x_i <- x_i + K (z + v_i - H x_i)          (eqs. 12, 14)
    """
    n_members = ensemble.shape[-2]
    _, _, _, sts, sta = _gathered(ensemble, H)
    c = sts / (n_members - 1) + R                         # H P H^T + R   (..., m, m)
    _check_innovation_cov(c, _eigh(c)[0], z, 1.0, "enkf", step)
    gain = _first(algebra.enkf_gain(_last(sta, 2), _last(np.linalg.inv(c), 2), n_members), 2)
    d = z[..., None, :] + perturbations - ensemble @ H.T  # innovations   (..., N, m)
    return ensemble + d @ np.swapaxes(gain, -1, -2)


def analysis_enkf_sr(
    ensemble: np.ndarray,
    H: np.ndarray,
    R: np.ndarray,
    z: np.ndarray,
    perturbations: np.ndarray | None = None,
    *,
    exact_obs_cov: bool = False,
    step: int = 0,
) -> np.ndarray:
    """Evensen's square-root analysis, symmetric and mean-preserving (eqs. 24-34, corrected).

    ensemble: (..., N, n); H: (m, n); R: (m, m); z: (..., m); perturbations: (..., N, m) draws
    v_i ~ N(0, R), used only for C = S S^T + E E^T (eq. 28; their sample mean is removed, as S's
    is). With ``exact_obs_cov`` C = S S^T + (N - 1) R instead and perturbations are not needed.
    Returns the analysed ensemble (..., N, n). In members-in-rows form, with A the anomalies,
    in the m x m form of armlib.algebra (the compiled kernel's algorithm):

        S = A H^T                       (eq. 28: S_k = H x~, here (N, m))
        x_mean <- x_mean + (z - H x_mean) C^-1 S^T A            (eq. 29)
        C = U Lambda U^T                                        (eq. 30)
        X2 X2^T = Lambda^-1/2 U^T S^T S U Lambda^-1/2 = U2 Sigma^2 U2^T   (eqs. 31-32)
        A <- A - S (W S^T A),  W = (U Lambda^-1/2 U2) f(Sigma^2) (...)^T  (eq. 33, errata 3-5)

    the symmetric transform A V2 sqrt(I - Sigma2^T Sigma2) V2^T without an SVD: O(n N m) work,
    no N x N matrix. Its posterior covariance is exactly A^T (I - S C^-1 S^T) A / (N - 1), the
    Kalman update of the ensemble's own covariance.
    """
    n_members = ensemble.shape[-2]
    mean, a, s, sts, sta = _gathered(ensemble, H)
    if exact_obs_cov:
        c = sts + (n_members - 1) * R
    else:
        if perturbations is None:
            raise ValueError("enkf_sr with C = S S^T + E E^T needs the perturbations E")
        e = perturbations - perturbations.mean(axis=-2, keepdims=True)
        c = sts + np.swapaxes(e, -1, -2) @ e                       # eq. 28
    lam, u = _eigh(c)                                              # eq. 30
    _check_innovation_cov(c, lam, z, n_members - 1.0, "enkf_sr", step)
    xbar, sta_l = _last(mean[..., 0, :], 1), _last(sta, 2)
    d = algebra.innovation(_last(z, 1), H, xbar)
    new_mean = _first(algebra.analysed_mean(xbar, _last(np.linalg.inv(c), 2), d, sta_l), 1)
    ell, g = algebra.sr_whitened(_last(lam, 1), _last(u, 2), _last(sts, 2))  # eqs. 31-32
    sig2, u2 = np.linalg.eigh(_first(g, 2))
    w = algebra.sr_weights(ell, _last(sig2, 1), _last(u2, 2))
    tmat = _first(algebra.matmul(w, sta_l), 2)                  # W S^T A   (..., m, n)
    return new_mean[..., None, :] + (a - s @ tmat)                 # eqs. 33-34


Analysis = Callable[..., np.ndarray]


@dataclass(frozen=True)
class Method:
    """A filter of the registry ``METHODS``: add a method by adding one entry there.

    name: the key (params files, recordings); label: for tables and figures. An ensemble
    analysis method gives ``analysis(ensemble, H, R, z, perturbations, *, exact_obs_cov, step)``
    -> analysed ensemble (..., N, n), run by ``assimilate``'s loop, and ``kernel``, the name of
    the compiled step kernel's analysis ("stochastic" or "square_root"; None: numpy only).
    Any other estimator gives ``run(transition, H, Q, R, ensemble, observations, rng,
    **options) -> Assimilation`` (mean, spread (..., T, n)) for a whole run instead; options
    are assimilate's keyword arguments (keep_ensembles, exact_obs_cov, backend).
    """

    name: str
    label: str
    analysis: Analysis | None = None
    kernel: str | None = None
    run: Callable[..., Assimilation] | None = None


class Registry(dict[str, Method]):
    """name -> Method, in the order of registration; ``index`` as a tuple of names has it."""

    def register(self, method: Method) -> Method:
        """Add a method (its name must be new). Returns it."""
        if method.name in self:
            raise ValueError(f"method {method.name!r} is registered already")
        if (method.analysis is None) == (method.run is None):
            raise ValueError("a Method gives either an analysis or a whole-run function")
        self[method.name] = method
        return method

    def index(self, name: str) -> int:
        """The position of ``name`` among the registered methods."""
        return list(self).index(name)


#: The filters, by name. ``tuple(METHODS)`` are the names, ``name in METHODS`` works.
METHODS = Registry()
METHODS.register(Method("enkf", "EnKF", analysis_enkf, "stochastic"))
METHODS.register(Method("enkf_sr", "EnKF-SR", analysis_enkf_sr, "square_root"))


def _as_generators(rng, batch: tuple[int, ...]) -> list[np.random.Generator]:
    n = int(np.prod(batch)) if batch else 1
    if isinstance(rng, np.random.Generator):
        if n != 1:
            raise ValueError(f"a batch of {n} ensembles needs a sequence of {n} Generators")
        return [rng]
    rngs = list(rng)
    if len(rngs) != n or not all(isinstance(g, np.random.Generator) for g in rngs):
        raise ValueError(f"rng must be a Generator or a sequence of {n} numpy Generators")
    return rngs


class _NoiseStream:
    """Process and observation noise for every batch member, drawn NOISE_CHUNK steps at a time.

    Each batch member draws only from its own Generator, in a fixed order, so a batch gives
    exactly the numbers of the single runs with the same Generators.
    """

    def __init__(self, rngs, batch, n_members, q_factor, r_factor, steps):
        self.rngs, self.batch, self.n_members = rngs, batch, n_members
        self.q_factor, self.r_factor, self.steps = q_factor, r_factor, steps
        self.start, self.w, self.v = 0, None, None
        self._buffers = None

    def _draw(self, start: int) -> None:
        # The buffers are reused chunk after chunk (a large ensemble's chunk is hundreds of
        # MB: fresh ones cost more in page faults than the draws). Same draws, same order.
        k = min(NOISE_CHUNK, self.steps - start)
        n, m = self.q_factor.shape[0], self.r_factor.shape[0]
        if self._buffers is None or self._buffers[0].shape[1] != k:
            self._buffers = (
                np.empty((len(self.rngs), k, self.n_members, n)),
                np.empty((len(self.rngs), k, self.n_members, m)),
                np.empty((k, self.n_members, self.q_factor.shape[1])),
                np.empty((k, self.n_members, self.r_factor.shape[1])),
            )
        w, v, draw_w, draw_v = self._buffers
        for b, g in enumerate(self.rngs):  # a loop over seeds, never over members
            np.matmul(g.standard_normal(out=draw_w), self.q_factor.T, out=w[b])
            np.matmul(g.standard_normal(out=draw_v), self.r_factor.T, out=v[b])
        self.start = start
        self.w = w.reshape(self.batch + (k, self.n_members, n))
        self.v = v.reshape(self.batch + (k, self.n_members, m))

    def at(self, step: int) -> tuple[np.ndarray, np.ndarray]:
        if self.w is None or step >= self.start + self.w.shape[-3]:
            self._draw(step)
        i = step - self.start
        return self.w[..., i, :, :], self.v[..., i, :, :]


class NumpyStep:
    """One assimilation step in numpy: transition + w, checks, analysis, mean and spread.

    ``step = NumpyStep(method, transition, H, R, exact_obs_cov=...)``, then for each step k
    ``ensemble, mean, spread = step(ensemble, k, w, v, z)`` with ensemble, w (..., N, n),
    v (..., N, m), z (..., m); mean and spread (..., n). Raises FilterError. A backend's
    step (``BACKENDS``) has this interface.
    """

    def __init__(self, method: Method, transition: Transition, H: np.ndarray, R: np.ndarray,
                 *, exact_obs_cov: bool = False):
        self.method, self.transition, self.H, self.R = method, transition, H, R
        self.exact_obs_cov = exact_obs_cov

    def __call__(self, ensemble: np.ndarray, k: int, w: np.ndarray, v: np.ndarray,
                 z: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        name = self.method.name
        ensemble = self.transition(ensemble, k) + w                    # eqs. 9 / 23
        if not np.all(np.isfinite(ensemble)):
            raise FilterError(name, k, FORECAST_NOT_FINITE)
        ensemble = self.method.analysis(ensemble, self.H, self.R, z, v,
                                        exact_obs_cov=self.exact_obs_cov, step=k)
        if not np.all(np.isfinite(ensemble)):
            raise FilterError(name, k, ANALYSED_NOT_FINITE)
        return ensemble, ensemble.mean(axis=-2), ensemble.std(axis=-2, ddof=1)  # eqs. 15 / 34


#: Backend name -> step factory ``(method, transition, H, R, *, exact_obs_cov) -> step``.
#: "numba" is added by ``import armlib.compiled`` (the same maths compiled, one fused call per
#: step, the same results to ~1e-15 and the same errors).
BACKENDS: dict[str, Callable[..., Callable]] = {"numpy": NumpyStep}

#: Backend name -> its whole-run function, for a backend that can run all T steps in one call:
#: ``(method, transition, H, R, q_factor, r_factor, ensemble (..., N, n), observations
#: (..., T, m), rngs, *, keep_ensembles, exact_obs_cov) -> (mean, spread, ensembles or None)``
#: shaped as an Assimilation's, with this module's noise (``_NoiseStream``'s draws, in its
#: order) and errors; or None where it does not apply, and the step loop runs. "numba" is
#: added by ``import armlib.compiled`` (for the arm's transition).
WHOLE_RUNS: dict[str, Callable[..., tuple | None]] = {}


def assimilate(
    method: str,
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
) -> Assimilation:
    """Run a filter of ``METHODS`` over T observations.

    method: a name in METHODS ("enkf", "enkf_sr"); transition(ensemble (..., N, n), k) ->
    (..., N, n), the deterministic model f of eq. 4 from step k to k + 1 (the filter adds
    w ~ N(0, Q)); H: (m, n); Q: (n, n) PSD, may be singular or zero; R: (m, m) SPD;
    ensemble: (..., N, n) the first guess (eq. 7); observations: (..., T, m), one analysis after
    each transition; rng: a numpy Generator, or one Generator per batch member for a batch.
    keep_ensembles: also return every analysed ensemble; exact_obs_cov: enkf_sr with
    C = S S^T + (N - 1) R instead of S S^T + E E^T. backend: a name in BACKENDS, "numpy" (this
    module's analyses) or "numba" (armlib.compiled, once imported: for a scenario.ArmTransition
    the whole run, noise included, in one compiled call per batch member (``WHOLE_RUNS``);
    otherwise one compiled call per step; same noise, same results). A method with a whole-run
    function is handed everything.
    Returns an Assimilation (mean and spread (..., T, n)). Raises FilterError on a NaN or
    infinite ensemble or a singular innovation covariance, naming the step.
    """
    spec = METHODS.get(method)
    if spec is None:
        raise ValueError(f"unknown method {method!r}; expected one of {', '.join(METHODS)}")
    if backend not in BACKENDS:
        hint = " (import armlib.compiled to register it)" if backend == "numba" else ""
        raise ValueError(f"unknown backend {backend!r}{hint}; expected one of "
                         f"{', '.join(BACKENDS)}")
    if spec.run is not None:
        return spec.run(transition, H, Q, R, ensemble, observations, rng,
                        keep_ensembles=keep_ensembles, exact_obs_cov=exact_obs_cov,
                        backend=backend)
    ensemble = np.array(ensemble, dtype=float)  # a copy: the caller's array is never touched
    observations = np.asarray(observations, dtype=float)
    H, Q, R = (np.asarray(a, dtype=float) for a in (H, Q, R))
    *batch, n_members, n = ensemble.shape
    batch = tuple(batch)
    m = H.shape[0]
    if n_members < 2:
        raise ValueError(f"an ensemble needs at least 2 members, got {n_members}")
    if H.shape != (m, n) or Q.shape != (n, n) or R.shape != (m, m):
        raise ValueError(
            f"shapes do not fit: ensemble (..., N, {n}), H {H.shape}, Q {Q.shape}, R {R.shape}"
        )
    if observations.shape[:-2] != batch or observations.shape[-1] != m:
        raise ValueError(
            f"observations must be {batch + ('T', m)}, got {observations.shape}"
        )
    steps = observations.shape[-2]
    rngs, q_factor, r_factor = _as_generators(rng, batch), noise_factor(Q), noise_factor(R)
    whole = WHOLE_RUNS.get(backend)
    if whole is not None:
        out = whole(spec, transition, H, R, q_factor, r_factor, ensemble, observations, rngs,
                    keep_ensembles=keep_ensembles, exact_obs_cov=exact_obs_cov)
        if out is not None:
            mean, spread, kept = out
            return Assimilation(method=method, mean=mean, spread=spread, ensembles=kept)
    noise = _NoiseStream(rngs, batch, n_members, q_factor, r_factor, steps)
    mean = np.empty(batch + (steps, n))
    spread = np.empty(batch + (steps, n))
    kept = np.empty(batch + (steps, n_members, n)) if keep_ensembles else None
    step = BACKENDS[backend](spec, transition, H, R, exact_obs_cov=exact_obs_cov)
    for k in range(steps):
        w, v = noise.at(k)
        ensemble, mean[..., k, :], spread[..., k, :] = step(ensemble, k, w, v,
                                                            observations[..., k, :])
        if kept is not None:
            kept[..., k, :, :] = ensemble
    return Assimilation(method=method, mean=mean, spread=spread, ensembles=kept)


def kalman_filter(
    F: np.ndarray,
    H: np.ndarray,
    Q: np.ndarray,
    R: np.ndarray,
    mean0: np.ndarray,
    cov0: np.ndarray,
    observations: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Exact Kalman filter for x_{k+1} = F x_k + w, z = H x + v: the reference for the tests.

    F, Q: (n, n); H: (m, n); R: (m, m); mean0 (n,), cov0 (n, n) the prior before step 0;
    observations (T, m). Same order as ``assimilate``: predict, then update with z_k.
    Returns the filtered means (T, n) and covariances (T, n, n).
    """
    x, p = np.asarray(mean0, dtype=float), np.asarray(cov0, dtype=float)
    steps, n = observations.shape[0], x.shape[0]
    means, covs = np.empty((steps, n)), np.empty((steps, n, n))
    for k, z in enumerate(observations):
        x, p = F @ x, F @ p @ F.T + Q
        s = H @ p @ H.T + R
        gain = np.linalg.solve(s, H @ p).T
        x = x + gain @ (z - H @ x)
        p = p - gain @ s @ gain.T
        p = 0.5 * (p + p.T)
        means[k], covs[k] = x, p
    return means, covs
