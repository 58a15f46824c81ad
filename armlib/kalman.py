"""The Kalman filters: the exact linear one and the extended and unscented references.

``kalman_filter`` is the exact Kalman filter of a linear-Gaussian model (the tests' reference
for the ensemble filters); the EKF and the UKF are the Gaussian, linearising references.

Model as in ``armlib.filters``: x_{k+1} = f(x_k, k) + w_k, w ~ N(0, Q); z_k = H x_k + v_k,
v ~ N(0, R), with a linear observation operator H. One predict, then one update with z_k, per
step k = 0 .. T-1 (the order of ``filters.assimilate`` and of ``kalman_filter``). Both
nonlinear filters are vectorized over a leading batch (Monte Carlo seeds): mean0 (..., n), cov0
(..., n, n), observations (..., T, m). The transition is called on stacks (..., K, n) of
states, K = 2n + 1 (the EKF's point and its finite-difference perturbations, or the UKF's
sigma points, as "members"), so ``scenario.ArmTransition`` works unchanged.

EKF (e.g. Jazwinski 1970; Simon 2006, ch. 13):

    x <- f(x),   F = df/dx at the previous x,   P <- F P F^T + Q
    S = H P H^T + R,   K = P H^T S^-1,   x <- x + K (z - H x)
    P <- (I - K H) P (I - K H)^T + K R K^T                           (Joseph form)

The Jacobian is by central differences, column j = (f(x + h_j e_j) - f(x - h_j e_j)) / (2 h_j)
with h_j = eps^(1/3) max(1, |x_j|) (eps the double-precision epsilon, h ~ 6e-6: the step that
balances the O(h^2) truncation error against the O(eps / h) rounding error), all 2n perturbed
states and x itself in one transition call; or an analytic ``jacobian(x (..., n), k)``, e.g.
``complex_step_jacobian`` (exact to rounding for the arm).

UKF (Julier & Uhlmann 1997, 2004) with van der Merwe's scaled sigma points (Wan & van der
Merwe 2000; van der Merwe 2004, thesis ch. 3), lambda = alpha^2 (n + kappa) - n:

    X_0 = x,   X_{+-i} = x +- [sqrt((n + lambda) P)]_i   (columns of the Cholesky factor)
    Wm_0 = lambda / (n + lambda),   Wc_0 = Wm_0 + 1 - alpha^2 + beta,
    Wm_i = Wc_i = 1 / (2 (n + lambda))
    x <- sum Wm_i f(X_i),   P <- sum Wc_i (f(X_i) - x)(f(X_i) - x)^T + Q

The update is the Kalman update above with the predicted (x, P): for a linear H the unscented
update with sigma points redrawn from the predicted (x, P) (as filterpy's UKF does) is exactly
that, so no sigma points are needed for it.

Defaults alpha = 1, beta = 2, kappa = 0: beta = 2 is optimal for a Gaussian prior; alpha = 1
spreads the points over sqrt(n) standard deviations. The often quoted alpha = 1e-3 gives
weights Wm_0 ~ -1e6 in double precision; the weighted sums then lose ~6 digits (here they are
taken relative to X_0, which helps the mean but not the covariance's Wc_0 term).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from armlib.analysis import FilterError
from armlib.assimilation import Assimilation, Transition

if TYPE_CHECKING:  # scenario is a layer above this module
    from armlib.scenario import Noise

__all__ = [
    "ExtendedStep",
    "KalmanResult",
    "UnscentedStep",
    "complex_step_jacobian",
    "extended_kalman_filter",
    "finite_difference_jacobian",
    "merwe_weights",
    "prior_from_ensemble",
    "prior_from_guess",
    "from_ensemble",
    "kalman_filter",
    "run_ekf",
    "run_ukf",
    "spread_of",
    "unscented_kalman_filter",
]

Jacobian = Callable[[np.ndarray, int], np.ndarray]

#: Relative step of the central differences: eps^(1/3).
FD_STEP = float(np.finfo(float).eps ** (1.0 / 3.0))


@dataclass(frozen=True)
class KalmanResult(Assimilation):
    """An Assimilation with the filter's covariances: cov (..., T, n, n) after each update.

    spread = sqrt(diag cov) (..., T, n); ensembles is None.
    """

    cov: np.ndarray | None = None


def _check(H, Q, R, mean0, cov0, observations):
    H, Q, R = (np.asarray(a, dtype=float) for a in (H, Q, R))
    x = np.array(mean0, dtype=float)
    n = x.shape[-1]
    p = np.array(np.broadcast_to(np.asarray(cov0, dtype=float), x.shape + (n,)))
    z = np.asarray(observations, dtype=float)
    m = H.shape[0]
    if H.shape != (m, n) or Q.shape != (n, n) or R.shape != (m, m):
        raise ValueError(f"shapes do not fit: mean0 (..., {n}), H {H.shape}, Q {Q.shape}, "
                         f"R {R.shape}")
    if z.shape[:-2] != x.shape[:-1] or z.shape[-1] != m:
        raise ValueError(f"observations must be {x.shape[:-1] + ('T', m)}, got {z.shape}")
    return H, Q, R, x, p, z


def _kalman_update(x, p, z, H, R, method, step):
    """Kalman update of (x (..., n), P (..., n, n)) with z (..., m); Joseph form for P."""
    pht = p @ H.T                                                   # (..., n, m)
    s = H @ pht + R                                                 # (..., m, m)
    if not np.all(np.isfinite(s)):
        raise FilterError(method, step, "innovation covariance is not finite")
    gain = np.swapaxes(np.linalg.solve(s, np.swapaxes(pht, -1, -2)), -1, -2)   # P H^T S^-1
    innovation = z - x @ H.T
    x = x + np.einsum("...ij,...j->...i", gain, innovation)
    i_kh = np.eye(x.shape[-1]) - gain @ H
    p = i_kh @ p @ np.swapaxes(i_kh, -1, -2) + gain @ R @ np.swapaxes(gain, -1, -2)
    return x, 0.5 * (p + np.swapaxes(p, -1, -2))


def _steps(h: np.ndarray) -> np.ndarray:
    """Central-difference steps h_j = FD_STEP max(1, |x_j|) for x (..., n)."""
    return FD_STEP * np.maximum(1.0, np.abs(h))


def finite_difference_jacobian(transition: Transition, x: np.ndarray, k: int) -> np.ndarray:
    """df/dx (..., n, n) at x (..., n) by central differences, in one transition call."""
    fx, jac = _value_and_jacobian(transition, np.asarray(x, dtype=float), k)
    return jac


def complex_step_jacobian(transition: Transition, x: np.ndarray, k: int, *,
                          step: float = 1e-30) -> np.ndarray:
    """df/dx (..., n, n) at x (..., n) by the complex step, column j = Im f(x + i h e_j) / h.

    Exact to rounding (no subtraction; Squire & Trapp 1998) for a transition that is analytic
    and written with complex-safe numpy (``ArmTransition`` with the numpy backend is; the
    numba backend is not). One transition call on (..., n, n) complex states.
    """
    x = np.asarray(x, dtype=float)
    n = x.shape[-1]
    out = transition(x[..., None, :] + 1j * step * np.eye(n), k)
    return np.swapaxes(np.imag(out), -1, -2) / step


def _value_and_jacobian(transition, x, k):
    """f(x) (..., n) and its central-difference Jacobian (..., n, n): one call on 2n + 1 states.

    The steps are the representable differences (x + h) - x, so the division is by the step
    actually taken.
    """
    n = x.shape[-1]
    h = _steps(x)
    eye = np.eye(n)
    plus = x[..., None, :] + h[..., None, :] * eye                  # row j: x + h_j e_j
    minus = x[..., None, :] - h[..., None, :] * eye
    taken = np.diagonal(plus - minus, 0, -2, -1)                    # 2 h_j as represented
    out = transition(np.concatenate([x[..., None, :], plus, minus], axis=-2), k)
    jac = np.swapaxes(out[..., 1:n + 1, :] - out[..., n + 1:, :], -1, -2) / taken[..., None, :]
    return out[..., 0, :], jac


class ExtendedStep:
    """One EKF step, the loop body of ``extended_kalman_filter``: predict, then update.

    ``step = ExtendedStep(H, Q, R, jacobian=None)``, then for each step k ``x, p =
    step(transition, x, p, k, z)`` with x (..., n), p (..., n, n), z (..., m). The arguments
    are never changed in place. Raises FilterError.
    """

    def __init__(self, H: np.ndarray, Q: np.ndarray, R: np.ndarray, *,
                 jacobian: Jacobian | None = None):
        self.H, self.Q, self.R, self.jacobian = H, Q, R, jacobian

    def __call__(self, transition: Transition, x: np.ndarray, p: np.ndarray, k: int,
                 z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Step k: (x (..., n), P (..., n, n)) with z (..., m) -> the updated (x, P)."""
        if self.jacobian is None:
            fx, jac = _value_and_jacobian(transition, x, k)
        else:
            fx, jac = transition(x[..., None, :], k)[..., 0, :], np.asarray(self.jacobian(x, k))
        x, p = fx, jac @ p @ np.swapaxes(jac, -1, -2) + self.Q
        if not (np.all(np.isfinite(x)) and np.all(np.isfinite(p))):
            raise FilterError("ekf", k, "forecast is not finite (NaN or inf)")
        return _kalman_update(x, p, z, self.H, self.R, "ekf", k)


def spread_of(cov: np.ndarray) -> np.ndarray:
    """The standard deviations sqrt(diag P) (..., n) of covariances (..., n, n) (negative
    rounding clipped to 0)."""
    return np.sqrt(np.clip(np.diagonal(cov, 0, -2, -1), 0.0, None))


def _kalman_run(method: str, step, transition: Transition, x: np.ndarray, p: np.ndarray,
                z: np.ndarray) -> KalmanResult:
    """``step`` (an ExtendedStep or UnscentedStep) over the T observations z (..., T, m)."""
    steps, n = z.shape[-2], x.shape[-1]
    means = np.empty(x.shape[:-1] + (steps, n))
    covs = np.empty(x.shape[:-1] + (steps, n, n))
    for k in range(steps):
        x, p = step(transition, x, p, k, z[..., k, :])
        means[..., k, :], covs[..., k, :, :] = x, p
    return KalmanResult(method=method, mean=means, spread=spread_of(covs), cov=covs)


def extended_kalman_filter(
    transition: Transition,
    H: np.ndarray,
    Q: np.ndarray,
    R: np.ndarray,
    mean0: np.ndarray,
    cov0: np.ndarray,
    observations: np.ndarray,
    *,
    jacobian: Jacobian | None = None,
) -> KalmanResult:
    """Extended Kalman filter over T observations (module docstring for the maths):
    ``ExtendedStep`` step after step.

    transition(x (..., K, n), k) -> (..., K, n); H: (m, n); Q: (n, n) PSD; R: (m, m) SPD;
    mean0: (..., n), cov0: (..., n, n) or (n, n) the prior before step 0; observations:
    (..., T, m). jacobian(x (..., n), k) -> (..., n, n) analytic df/dx, or None for central
    differences (one transition call per step on (..., 2n + 1, n)).
    Returns a KalmanResult("ekf"): mean, spread (..., T, n), cov (..., T, n, n).
    """
    H, Q, R, x, p, z = _check(H, Q, R, mean0, cov0, observations)
    return _kalman_run("ekf", ExtendedStep(H, Q, R, jacobian=jacobian), transition, x, p, z)


def merwe_weights(n: int, alpha: float, beta: float, kappa: float):
    """(lambda, Wm (2n + 1,), Wc (2n + 1,)) of van der Merwe's scaled sigma points."""
    lam = alpha**2 * (n + kappa) - n
    wm = np.full(2 * n + 1, 0.5 / (n + lam))
    wc = wm.copy()
    wm[0] = lam / (n + lam)
    wc[0] = wm[0] + 1.0 - alpha**2 + beta
    return lam, wm, wc


class UnscentedStep:
    """One UKF step, the loop body of ``unscented_kalman_filter``: sigma points, predict,
    update.

    ``step = UnscentedStep(H, Q, R, alpha=1.0, beta=2.0, kappa=0.0)``, then for each step k
    ``x, p = step(transition, x, p, k, z)`` with x (..., n), p (..., n, n), z (..., m). The
    arguments are never changed in place. Raises ValueError (n + lambda not positive) when
    made, FilterError when stepped.
    """

    def __init__(self, H: np.ndarray, Q: np.ndarray, R: np.ndarray, *, alpha: float = 1.0,
                 beta: float = 2.0, kappa: float = 0.0):
        n = Q.shape[0]
        self.H, self.Q, self.R = H, Q, R
        self.lam, self.wm, self.wc = merwe_weights(n, alpha, beta, kappa)
        if n + self.lam <= 0:
            raise ValueError(f"n + lambda = {n + self.lam} must be positive (alpha, kappa)")

    def __call__(self, transition: Transition, x: np.ndarray, p: np.ndarray, k: int,
                 z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Step k: (x (..., n), P (..., n, n)) with z (..., m) -> the updated (x, P)."""
        n, lam, wm, wc = x.shape[-1], self.lam, self.wm, self.wc
        try:
            root = np.linalg.cholesky((n + lam) * p)                 # L, L L^T = (n + lambda) P
        except np.linalg.LinAlgError:
            raise FilterError("ukf", k, "covariance is not positive definite") from None
        offsets = np.swapaxes(root, -1, -2)                          # row i: column i of L
        sigma = np.concatenate([x[..., None, :], x[..., None, :] + offsets,
                                x[..., None, :] - offsets], axis=-2)
        fs = transition(sigma, k)                                    # (..., 2n + 1, n)
        if not np.all(np.isfinite(fs)):
            raise FilterError("ukf", k, "forecast sigma points are not finite (NaN or inf)")
        rel = fs - fs[..., :1, :]                                    # relative to f(X_0)
        x = fs[..., 0, :] + np.einsum("i,...ij->...j", wm, rel)
        d = fs - x[..., None, :]
        p = np.swapaxes(d, -1, -2) @ (wc[:, None] * d) + self.Q
        return _kalman_update(x, 0.5 * (p + np.swapaxes(p, -1, -2)), z, self.H, self.R,
                              "ukf", k)


def unscented_kalman_filter(
    transition: Transition,
    H: np.ndarray,
    Q: np.ndarray,
    R: np.ndarray,
    mean0: np.ndarray,
    cov0: np.ndarray,
    observations: np.ndarray,
    *,
    alpha: float = 1.0,
    beta: float = 2.0,
    kappa: float = 0.0,
) -> KalmanResult:
    """Unscented Kalman filter over T observations (module docstring for the maths):
    ``UnscentedStep`` step after step.

    Shapes as ``extended_kalman_filter``; the transition is called once per step on the
    2n + 1 sigma points (..., 2n + 1, n), ordered X_0, X_+1 .. X_+n, X_-1 .. X_-n (filterpy's
    order). alpha, beta, kappa: van der Merwe's scaling (n + lambda must be positive).
    Returns a KalmanResult("ukf"): mean, spread (..., T, n), cov (..., T, n, n).
    """
    H, Q, R, x, p, z = _check(H, Q, R, mean0, cov0, observations)
    step = UnscentedStep(H, Q, R, alpha=alpha, beta=beta, kappa=kappa)
    return _kalman_run("ukf", step, transition, x, p, z)


def prior_from_guess(z0: np.ndarray, noise: Noise) -> tuple[np.ndarray, np.ndarray]:
    """Mean (..., n) and covariance (..., n, n) of ``scenario.first_guess``'s distribution.

    z0: (..., m) the first measurement. Mean pinv(H) z0 (the measured angles, velocities 0),
    covariance diag(guess_sigma^2): the exact distribution the first-guess ensemble samples.
    """
    z0 = np.asarray(z0, dtype=float)
    mean = z0 @ np.linalg.pinv(noise.H).T
    sigma = np.asarray(noise.guess_sigma, dtype=float)
    cov = np.broadcast_to(np.diag(sigma**2), mean.shape + (sigma.size,)).copy()
    return mean, cov


def prior_from_ensemble(ensemble: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Sample mean (..., n) and covariance (..., n, n) (ddof = 1) of an ensemble (..., N, n)."""
    ensemble = np.asarray(ensemble, dtype=float)
    mean = ensemble.mean(axis=-2)
    a = ensemble - mean[..., None, :]
    return mean, np.swapaxes(a, -1, -2) @ a / (ensemble.shape[-2] - 1)


def from_ensemble(estimator: Callable[..., KalmanResult]) -> Callable[..., KalmanResult]:
    """A registry adapter for ``estimator`` (the EKF or the UKF): the whole-run signature
    ``run(transition, H, Q, R, ensemble, observations, rng=None, **options)``, started from the
    first-guess ensemble's mean and covariance. rng is not used (these filters draw nothing);
    options go to ``estimator``."""

    def run(transition: Transition, H: np.ndarray, Q: np.ndarray, R: np.ndarray,
            ensemble: np.ndarray, observations: np.ndarray,
            rng: np.random.Generator | Sequence[np.random.Generator] | None = None,
            **options) -> KalmanResult:
        mean0, cov0 = prior_from_ensemble(ensemble)
        return estimator(transition, H, Q, R, mean0, cov0, observations, **options)

    return run


#: The EKF and the UKF as whole runs from a first-guess ensemble (see ``from_ensemble``).
run_ekf = from_ensemble(extended_kalman_filter)
run_ukf = from_ensemble(unscented_kalman_filter)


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
