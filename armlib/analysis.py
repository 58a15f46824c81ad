"""The ensemble analyses (the paper's measurement updates) and the faults a filter reports.

Conventions (as in DAPPER): an ensemble is an array (..., N, n), members in rows, with any
leading batch shape (e.g. Monte Carlo seeds); H is (m, n), R (m, m), z (..., m).

- ``analysis_enkf``: the stochastic EnKF with perturbed observations (eqs. 11-16);
- ``analysis_enkf_sr``: Evensen's symmetric square-root analysis (eqs. 17-34 as corrected in
  design.md section 2), in the m x m form of ``armlib.algebra`` (no N x N matrix);
- ``FilterError`` and its causes (``CAUSES``, in the order a step checks them), and
  ``innovation_singular``, the one test of a singular innovation covariance (armlib.compiled
  compiles this same function).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from armlib import algebra

__all__ = [
    "ANALYSED_NOT_FINITE",
    "CAUSES",
    "COV_NOT_FINITE",
    "COV_SINGULAR",
    "EIG_FLOOR",
    "FORECAST_NOT_FINITE",
    "SD_FLOOR",
    "Analysis",
    "FilterError",
    "analysis_enkf",
    "analysis_enkf_sr",
    "check_sampled_rank",
    "innovation_floor",
    "innovation_shift",
    "innovation_singular",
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


class FilterError(RuntimeError):
    """A numerical fault in a filter: names the method, the step and the cause."""

    def __init__(self, method: str, step: int, cause: str):
        self.method, self.step, self.cause = method, step, cause
        super().__init__(f"{method}: step {step}: {cause}")


def _anomalies(ensemble: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Ensemble mean (..., 1, n) and anomalies A = x (I - 1_N) (..., N, n) (eqs. 21-22, 24-26)."""
    mean = ensemble.mean(axis=-2, keepdims=True)
    return mean, ensemble - mean


def innovation_floor(z_max, scale):
    """The least innovation variance, scale (SD_FLOOR (1 + z_max))^2: an innovation standard
    deviation below SD_FLOOR of the observation's magnitude 1 + z_max (``scale``: the factor C
    carries, 1 or N - 1). Scalars or arrays (...,)."""
    return scale * (SD_FLOOR * (1.0 + z_max)) ** 2


def innovation_singular(lam_min, lam_max, z_max, scale):
    """Whether an innovation covariance C is singular, from its extreme eigenvalues.

    Singular: lam_min below EIG_FLOOR of |lam_max|, or below ``innovation_floor(z_max,
    scale)``. Scalars or arrays (...,); armlib.compiled compiles this same function.
    """
    return (lam_min <= EIG_FLOOR * abs(lam_max)) | (lam_min <= innovation_floor(z_max, scale))


def innovation_shift(c_norm, z_max, scale, m):
    """The shift t of the singularity test's shortcut: if C - t I is positive definite (its
    Cholesky factorization completes), ``innovation_singular`` is False for C's eigenvalues.

    c_norm: ||C||_inf (the largest row sum of |C|, at least |lam_max|); z_max, scale as for
    ``innovation_singular``; m: C's size. Scalars (armlib.compiled compiles it; its enkf
    kernel for m > 8 skips the eigenvalues whenever the factorization completes).

    t = 2 max(EIG_FLOOR c_norm, floor) + 4 e c_norm, e = 4 m (3 m + 1) u (u = 2^-53): a
    generous bound of the relative backward error of a Cholesky factorization that completes
    and of a symmetric eigensolver (both ~m^2 u at worst). A factorization of C - t I that
    completes gives lam_min(C) >= t - e (c_norm + t) (up to u), so the computed lam_min >=
    t - e (c_norm + t) - e c_norm > max(EIG_FLOOR |lam_max| (1 + e), floor): the test would
    find C regular. Where the factorization fails the test decides from the eigenvalues as
    before; so the decisions are exactly the eigenvalues'. A C with lam_min above about
    (2 EIG_FLOOR + 5 e) c_norm (1.1e-11 c_norm at m = 40) always passes the shortcut.
    """
    e = 4.0 * m * (3.0 * m + 1.0) * 2.0 ** -53
    return (2.0 * np.maximum(EIG_FLOOR * c_norm, innovation_floor(z_max, scale))
            + 4.0 * e * c_norm)


def _check_innovation_cov(c: np.ndarray, z: np.ndarray, scale: float, method: str, step: int,
                          lam: np.ndarray | None = None) -> None:
    """Raise FilterError if any innovation covariance c (..., m, m) is not finite or singular
    (``innovation_singular``). z: (..., m); lam: c's eigenvalues (..., m), ascending, if they
    are at hand (enkf_sr's eigh), else ``np.linalg.eigvalsh``'s (eigenvalues only)."""
    if not np.all(np.isfinite(c)):
        raise FilterError(method, step, COV_NOT_FINITE)
    if lam is None:
        lam = np.linalg.eigvalsh(c)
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
    _check_innovation_cov(c, z, 1.0, "enkf", step)        # eigenvalues only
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
    _check_innovation_cov(c, z, n_members - 1.0, "enkf_sr", step, lam)
    xbar, sta_l = _last(mean[..., 0, :], 1), _last(sta, 2)
    d = algebra.innovation(_last(z, 1), H, xbar)
    new_mean = _first(algebra.analysed_mean(xbar, _last(np.linalg.inv(c), 2), d, sta_l), 1)
    ell, g = algebra.sr_whitened(_last(lam, 1), _last(u, 2), _last(sts, 2))  # eqs. 31-32
    sig2, u2 = np.linalg.eigh(_first(g, 2))
    w = algebra.sr_weights(ell, _last(sig2, 1), _last(u2, 2))
    tmat = _first(algebra.matmul(w, sta_l), 2)                  # W S^T A   (..., m, n)
    return new_mean[..., None, :] + (a - s @ tmat)                 # eqs. 33-34


def check_sampled_rank(analysis: Analysis, n_members: int, m: int, exact_obs_cov: bool) -> None:
    """For enkf_sr with the sampled C = S S^T + E E^T (eq. 28, E the perturbations): C has
    rank at most 2 (N - 1), so with fewer than ceil(m / 2) + 1 members it is singular at every
    step. Raises a one-line ValueError saying so and naming the exact form; we do not truncate
    C's inverse (as Evensen 2004 does), which would change the paper's filter where it fails.
    Any other ``analysis``, or the exact form, passes."""
    if analysis is analysis_enkf_sr and not exact_obs_cov and 2 * (n_members - 1) < m:
        raise ValueError(
            f"enkf_sr with the sampled C = S S^T + E E^T (eq. 28): {n_members} members give it "
            f"rank at most 2 (N - 1) = {2 * (n_members - 1)} < {m} observations, so it is "
            f"singular; use at least {-(-m // 2) + 1} members or exact_obs_cov=True "
            "(C = S S^T + (N - 1) R)")


#: An ensemble analysis: ``(ensemble (..., N, n), H, R, z (..., m), perturbations (..., N, m),
#: *, exact_obs_cov, step) -> the analysed ensemble (..., N, n)``.
Analysis = Callable[..., np.ndarray]
