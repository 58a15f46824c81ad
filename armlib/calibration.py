"""Calibrating the set-up's unstated parameters to published RMSE values.

The paper gives its filters' RMSE but not the set-up that produced them (noise levels, the
truth's initial state). ``fit`` finds parameter values (e.g. the truth's initial velocities) at
which a Monte Carlo mean of our filter's RMSE equals given targets:
``scipy.optimize.least_squares`` on the logarithms of the parameters' magnitudes (each keeps the
sign of its start: an initial velocity may be negative), the residuals relative to the targets.
The objective is deterministic: every evaluation runs the same seeds (common random numbers), so
it is a smooth function of the parameters, not a noisy one. The Monte Carlo standard error of
the means is propagated through the Jacobian at the optimum into an uncertainty of the fitted
values; the Jacobian's condition number says whether the targets tell the parameters apart
(``NEAR_SINGULAR``), ``at_bound`` whether a value ended on its bound.

``noise_variant`` derives the noise model of one parameter point; ``monte_carlo_means`` is the
usual objective (mean RMSE of chosen states over seeds, with its standard error).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from armlib import experiment
from armlib.scenario import Noise

__all__ = ["INITIAL_STATE", "NEAR_SINGULAR", "NOISE_PARAMETERS", "PARAMETERS", "Fit",
           "condition_number", "fit", "monte_carlo_means", "noise_variant"]

#: The noise model's parameters a calibration (or a study) may vary: the angles' measurement
#: noise sd (rad), the velocities' process noise sd per step (rad/s), the velocities'
#: first-guess spread (rad/s).
NOISE_PARAMETERS = ("r_sd", "q_sd", "guess_omega_sd")
#: The free scenario's initial state per joint: the truth's angles theta0_1, theta0_2 (rad) and
#: velocities omega0_1, omega0_2 (rad/s) at t = 0.
INITIAL_STATE = ("theta0_1", "theta0_2", "omega0_1", "omega0_2")
#: Every parameter a calibration (or a study) may vary.
PARAMETERS = NOISE_PARAMETERS + INITIAL_STATE
#: A Jacobian (relative residuals by log values) with a larger condition number (largest over
#: smallest singular value) is near-singular: the targets hardly tell some combination of the
#: parameters apart (a relative Monte Carlo error of 1e-2 becomes one of order 1 there).
NEAR_SINGULAR = 100.0

#: (values (k,)) -> (model means (m,), their standard errors (m,))
Evaluate = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]


def noise_variant(noise: Noise, *, r_sd: float | None = None, q_sd: float | None = None,
                  guess_omega_sd: float | None = None) -> Noise:
    """``noise`` with some of its levels replaced (None keeps the level of ``noise``).

    r_sd: R = r_sd^2 I (m, m); q_sd: the velocities' block of Q (n, n) = q_sd^2 I, the angles'
    entries kept; guess_omega_sd: the first-guess spread of both velocities.
    """
    R, Q, guess = noise.R, noise.Q, noise.guess_sigma
    if r_sd is not None:
        R = r_sd**2 * np.eye(R.shape[0])
    if q_sd is not None:
        Q = Q.copy()
        Q[2:, :] = 0.0
        Q[:, 2:] = 0.0
        Q[2:, 2:] = q_sd**2 * np.eye(Q.shape[0] - 2)
    if guess_omega_sd is not None:
        guess = guess.copy()
        guess[2:] = guess_omega_sd
    return dataclasses.replace(noise, R=R, Q=Q, guess_sigma=guess)


def monte_carlo_means(setup: experiment.Setup, *, method: str, ensemble_size: int,
                      seeds: Sequence[int], scenario: str = "free",
                      states: Sequence[int] = (2, 3), burn_in_steps: int = 0,
                      duration: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Mean RMSE over ``seeds`` of ``states`` (default omega1, omega2) and its standard error.

    Returns (means (len(states),), standard errors (len(states),)); with burn_in_steps, over
    the steps after the burn-in.
    """
    scores, _ = experiment.monte_carlo(setup, scenario, method, ensemble_size, list(seeds),
                                       duration=duration, burn_in_steps=burn_in_steps)
    rmse = scores["rmse_burn_in" if burn_in_steps else "rmse"][:, list(states)]
    return rmse.mean(0), rmse.std(0, ddof=1) / np.sqrt(len(rmse))


@dataclass(frozen=True)
class Fit:
    """A calibration's result.

    names, values, sd: the k fitted parameters, their values and standard uncertainties (from
    the Monte Carlo standard errors through the Jacobian, delta method on the logarithms);
    log_cov: (k, k) covariance of their natural logarithms; targets, model, model_sem: (m,)
    the targets, the model's means at the optimum and their standard errors; residual: (m,)
    (model - target) / target; jacobian: (m, k) d model / d log|value| at the optimum;
    condition: the condition number of the relative residuals' Jacobian (m, k) at the optimum
    (inf when it has fewer rows than columns or is singular); at_bound: (k,) whether a value
    ended on its bound; evaluations: Monte Carlo runs made.
    """

    names: tuple[str, ...]
    values: np.ndarray
    sd: np.ndarray
    log_cov: np.ndarray
    targets: np.ndarray
    model: np.ndarray
    model_sem: np.ndarray
    residual: np.ndarray
    jacobian: np.ndarray
    condition: float
    at_bound: np.ndarray
    evaluations: int
    success: bool
    message: str

    @property
    def max_relative_deviation(self) -> float:
        """The largest |model - target| / target at the optimum."""
        return float(np.abs(self.residual).max())

    @property
    def near_singular(self) -> bool:
        """Whether the Jacobian's condition number exceeds NEAR_SINGULAR."""
        return not self.condition <= NEAR_SINGULAR

    def as_dict(self) -> dict:
        """JSON-ready: every field as plain lists and numbers."""
        out = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        return {k: (v.tolist() if isinstance(v, np.ndarray) else list(v) if isinstance(v, tuple)
                    else v) for k, v in out.items()} | {
            "max_relative_deviation": self.max_relative_deviation,
            "near_singular": self.near_singular}


def condition_number(jacobian: np.ndarray) -> float:
    """Largest over smallest singular value of ``jacobian`` (m, k); inf when m < k or when it
    is singular."""
    jacobian = np.asarray(jacobian, float)
    if jacobian.shape[0] < jacobian.shape[1]:
        return float("inf")
    s = np.linalg.svd(jacobian, compute_uv=False)
    return float(s[0] / s[-1]) if s[-1] > 0 else float("inf")


def fit(evaluate: Evaluate, targets: Sequence[float], start: Sequence[float],
        names: Sequence[str], *, lower: Sequence[float] | None = None,
        upper: Sequence[float] | None = None, diff_step: float = 0.03,
        max_evaluations: int = 60, tolerance: float = 1e-4) -> Fit:
    """Parameter values (k,) at which ``evaluate`` (values -> (means (m,), sems (m,))) matches
    ``targets`` (m,), from ``start`` (k,), each value nonzero and of its start's sign.

    least_squares on log|values| with residuals (mean - target) / target, optionally within
    [lower, upper] (k,) each (of the start's sign); a 2-point Jacobian with relative step
    ``diff_step`` in log space (larger than the Monte Carlo's roundoff, smaller than the
    curvature). Evaluations are cached: least_squares never pays twice for one point.
    """
    targets = np.asarray(targets, float)
    start = np.asarray(start, float)
    if np.any(start == 0) or not np.all(np.isfinite(start)) or np.any(targets <= 0):
        raise ValueError("start values must be nonzero and targets positive")
    sign = np.sign(start)
    lo = np.full(start.shape, -np.inf)
    hi = np.full(start.shape, np.inf)
    for bound in (lower, upper):
        if bound is None:
            continue
        b = np.asarray(bound, float) * sign  # the magnitude's bound, > 0 when of the sign
        if np.any(b <= 0):
            raise ValueError("bounds must have the sign of their start values")
        # of a negative parameter, ``lower`` bounds the magnitude from above
        lo = np.where(b < np.abs(start), np.log(b), lo)
        hi = np.where(b > np.abs(start), np.log(b), hi)
    cache: dict[tuple[float, ...], tuple[np.ndarray, np.ndarray]] = {}

    def model(logs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        key = tuple(np.round(logs, 12))
        if key not in cache:
            mean, sem = evaluate(sign * np.exp(logs))
            cache[key] = (np.asarray(mean, float), np.asarray(sem, float))
        return cache[key]

    def residual(logs: np.ndarray) -> np.ndarray:
        return (model(logs)[0] - targets) / targets

    # scipy.optimize is imported here, where it is used: the pipeline imports this module for
    # noise_variant on every build, and a build with nothing to do would pay 0.5 s for it
    from scipy.optimize import least_squares

    x0 = np.clip(np.log(np.abs(start)), lo + 1e-9, hi - 1e-9)
    res = least_squares(residual, x0, bounds=(lo, hi), diff_step=diff_step, x_scale=1.0,
                        max_nfev=max_evaluations, xtol=tolerance, ftol=tolerance,
                        gtol=tolerance)
    mean, sem = model(res.x)
    jac = res.jac * targets[:, None]  # d model / d log|value|: the residuals' Jacobian unscaled
    pinv = np.linalg.pinv(jac)
    log_cov = pinv @ np.diag(sem**2) @ pinv.T
    magnitude = np.exp(res.x)
    at_bound = (np.abs(res.x - lo) < 1e-3) | (np.abs(res.x - hi) < 1e-3)
    return Fit(tuple(names), sign * magnitude, magnitude * np.sqrt(np.diag(log_cov)), log_cov,
               targets, mean, sem, (mean - targets) / targets, jac,
               condition_number(res.jac), at_bound, len(cache), bool(res.success),
               str(res.message))
