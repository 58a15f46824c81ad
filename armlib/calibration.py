"""Calibrating the set-up's unstated parameters to published RMSE values.

The paper gives its filters' RMSE but not the noise levels that produced them. ``fit`` finds
parameter values (e.g. the measurement and process noise sd) at which a Monte Carlo mean of our
filter's RMSE equals given targets: ``scipy.optimize.least_squares`` on the logarithms of the
parameters, the residuals relative to the targets. The objective is deterministic: every
evaluation runs the same seeds (common random numbers), so it is a smooth function of the
parameters, not a noisy one. The Monte Carlo standard error of the means is propagated through
the Jacobian at the optimum into an uncertainty of the fitted values.

``noise_variant`` derives the noise model of one parameter point; ``monte_carlo_means`` is the
usual objective (mean RMSE of chosen states over seeds, with its standard error).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from scipy import optimize

from armlib import experiment
from armlib.scenario import Noise

__all__ = ["PARAMETERS", "Fit", "fit", "monte_carlo_means", "noise_variant"]

#: The parameters a calibration (or a study) may vary: the angles' measurement noise sd (rad),
#: the velocities' process noise sd per step (rad/s), the velocities' first-guess spread (rad/s).
PARAMETERS = ("r_sd", "q_sd", "guess_omega_sd")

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
    (model - target) / target; jacobian: (m, k) d model / d log(value) at the optimum;
    at_bound: (k,) whether a value ended on its bound; evaluations: Monte Carlo runs made.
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
    at_bound: np.ndarray
    evaluations: int
    success: bool
    message: str

    @property
    def max_relative_deviation(self) -> float:
        """The largest |model - target| / target at the optimum."""
        return float(np.abs(self.residual).max())

    def as_dict(self) -> dict:
        """JSON-ready: every field as plain lists and numbers."""
        out = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        return {k: (v.tolist() if isinstance(v, np.ndarray) else list(v) if isinstance(v, tuple)
                    else v) for k, v in out.items()} | {
            "max_relative_deviation": self.max_relative_deviation}


def fit(evaluate: Evaluate, targets: Sequence[float], start: Sequence[float],
        names: Sequence[str], *, lower: Sequence[float] | None = None,
        upper: Sequence[float] | None = None, diff_step: float = 0.03,
        max_evaluations: int = 60, tolerance: float = 1e-4) -> Fit:
    """Parameter values (k,) at which ``evaluate`` (values -> (means (m,), sems (m,))) matches
    ``targets`` (m,), from ``start`` (k,), all values positive.

    least_squares on log(values) with residuals (mean - target) / target, optionally within
    [lower, upper] (k,) each; a 2-point Jacobian with relative step ``diff_step`` in log space
    (larger than the Monte Carlo's roundoff, smaller than the curvature). Evaluations are
    cached: least_squares never pays twice for one point.
    """
    targets = np.asarray(targets, float)
    start = np.asarray(start, float)
    if np.any(start <= 0) or np.any(targets <= 0):
        raise ValueError("start values and targets must be positive")
    lo = np.full(start.shape, -np.inf) if lower is None else np.log(np.asarray(lower, float))
    hi = np.full(start.shape, np.inf) if upper is None else np.log(np.asarray(upper, float))
    cache: dict[tuple[float, ...], tuple[np.ndarray, np.ndarray]] = {}

    def model(logs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        key = tuple(np.round(logs, 12))
        if key not in cache:
            mean, sem = evaluate(np.exp(logs))
            cache[key] = (np.asarray(mean, float), np.asarray(sem, float))
        return cache[key]

    def residual(logs: np.ndarray) -> np.ndarray:
        return (model(logs)[0] - targets) / targets

    x0 = np.clip(np.log(start), lo + 1e-9, hi - 1e-9)
    res = optimize.least_squares(residual, x0, bounds=(lo, hi), diff_step=diff_step,
                                 x_scale=1.0, max_nfev=max_evaluations, xtol=tolerance,
                                 ftol=tolerance, gtol=tolerance)
    mean, sem = model(res.x)
    jac = res.jac * targets[:, None]  # d model / d log(value): the residuals' Jacobian unscaled
    pinv = np.linalg.pinv(jac)
    log_cov = pinv @ np.diag(sem**2) @ pinv.T
    values = np.exp(res.x)
    at_bound = (np.abs(res.x - lo) < 1e-3) | (np.abs(res.x - hi) < 1e-3)
    return Fit(tuple(names), values, values * np.sqrt(np.diag(log_cov)), log_cov, targets,
               mean, sem, (mean - targets) / targets, jac, at_bound, len(cache),
               bool(res.success), str(res.message))
