"""Every estimator by name: the paper's two ensemble filters and the reference estimators.

This is the one place a method is added: ``METHODS`` is written here, complete, once: the
ensemble filters (``armlib.analysis``'s analyses, run step by step by ``filters.assimilate``):

- ``enkf``: the stochastic EnKF with perturbed observations (eqs. 7-16);
- ``enkf_sr``: Evensen's symmetric square-root EnKF (eqs. 17-34, corrected);

and the references, each a whole-run function with ``assimilate``'s arguments and its per-step
form (``online``: the same steps one observation at a time, for ``armlib.online``; the whole
run is a loop over those steps, except the baseline's, vectorized in time to the same bits):

- ``pf``: a bootstrap particle filter (``armlib.particle``), the ensemble size as its particle
  count, with roughening (the arm's process noise is too small to keep resampled particles
  apart without it); its particles' forecast by the backend's RK4 (``many_states``);
- ``ekf``, ``ukf``: the extended and unscented Kalman filters (``armlib.kalman``), started from
  the first-guess ensemble's mean and covariance;
- ``baseline``: no filter: the velocities differentiated from the measured angles by a causal
  Savitzky-Golay filter (``armlib.baseline``), what the filters must beat.

Nothing is registered anywhere else, nor on import: ``filters.METHODS`` is this very dict.
Tables and figures take each method's ``label``.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from armlib import baseline, kalman, particle
from armlib.analysis import analysis_enkf, analysis_enkf_sr
from armlib.assimilation import Assimilation, Method, Registry

__all__ = ["ENSEMBLE_METHODS", "METHODS", "PF_ROUGHENING", "REFERENCE_METHODS"]

#: Roughening constant K of the particle filter (Gordon et al. 1993): after resampling each
#: particle moves by N(0, (K E P^(-1/d))^2), E the particles' range per state.
PF_ROUGHENING = 0.2

Generators = np.random.Generator | Sequence[np.random.Generator]


def _pf(transition, H, Q, R, ensemble, observations, rng: Generators, *,
        keep_ensembles: bool = False, **_: Any) -> Assimilation:
    return particle.particle_filter(transition, H, Q, R, ensemble, observations, rng,
                                    roughening=PF_ROUGHENING, keep_ensembles=keep_ensembles)


def _ekf(transition, H, Q, R, ensemble, observations, rng: Generators, **_: Any) -> Assimilation:
    return kalman.run_ekf(transition, H, Q, R, ensemble, observations, rng)


def _ukf(transition, H, Q, R, ensemble, observations, rng: Generators, **_: Any) -> Assimilation:
    return kalman.run_ukf(transition, H, Q, R, ensemble, observations, rng)


def _baseline(transition, H, Q, R, ensemble, observations, rng: Generators,
              **_: Any) -> Assimilation:
    return baseline.run(transition, H, Q, R, ensemble, observations, rng)


class _ParticlesOnline:
    """pf one observation at a time: ``particle.ParticleStep`` as ``_pf`` runs it."""

    draws = True  # roughening and resampling

    def __init__(self, transition, H, Q, R, ensemble, rng: np.random.Generator):
        self.particles = np.array(ensemble, dtype=float)[None]        # (1, P, n)
        self.step = particle.ParticleStep(np.asarray(H, dtype=float), np.asarray(Q, float),
                                          np.asarray(R, dtype=float), [rng],
                                          self.particles.shape[1], roughening=PF_ROUGHENING)

    def start(self) -> tuple:
        return self.particles.copy(), self.step.initial_log_weights()

    def __call__(self, state, transition, k, z):
        flat, log_w, mean, spread = self.step(transition, state[0], state[1], k, z[None])
        return (flat, log_w), mean[0], spread[0]

    def members(self, state) -> np.ndarray:
        return state[0][0]


class _KalmanOnline:
    """ekf or ukf one observation at a time: its step (``kalman.ExtendedStep`` or
    ``kalman.UnscentedStep``) from the first guess's mean and covariance, as ``_ekf`` and
    ``_ukf`` run it."""

    draws = False

    def __init__(self, step, transition, H, Q, R, ensemble, rng=None):
        H, Q, R = (np.asarray(a, dtype=float) for a in (H, Q, R))
        self.step = step(H, Q, R)
        self.prior = kalman.prior_from_ensemble(ensemble)

    def start(self) -> tuple:
        return tuple(np.array(a) for a in self.prior)

    def __call__(self, state, transition, k, z):
        x, p = self.step(transition, state[0], state[1], k, z)
        return (x, p), x, kalman.spread_of(p)

    def members(self, state) -> None:
        return None


class _BaselineOnline:
    """baseline one measurement at a time: ``baseline.BaselineStep`` on the last window of
    measurements, as ``_baseline`` runs it (dt: the transition's)."""

    draws = False

    def __init__(self, transition, H, Q, R, ensemble, rng=None):
        dt = getattr(transition, "dt", None)
        if dt is None:
            raise ValueError("the baseline needs a transition with a .dt (an ArmTransition)")
        self.step = baseline.BaselineStep(H, R, float(dt))
        self.m = self.step.m

    def start(self) -> tuple:
        return (np.empty((0, self.m)),)

    def __call__(self, state, transition, k, z):
        recent = np.concatenate([state[0][1 - self.step.window:] if self.step.window > 1
                                 else state[0][:0], z[None]])
        mean, spread = self.step(recent, k)
        return (recent,), mean, spread

    def members(self, state) -> None:
        return None


def _ekf_online(*args: Any) -> _KalmanOnline:
    return _KalmanOnline(kalman.ExtendedStep, *args)


def _ukf_online(*args: Any) -> _KalmanOnline:
    return _KalmanOnline(kalman.UnscentedStep, *args)


#: Every estimator, by name, in the tables' order: the paper's two first.
METHODS = Registry([
    Method("enkf", "EnKF", analysis_enkf, "stochastic"),
    Method("enkf_sr", "EnKF-SR", analysis_enkf_sr, "square_root"),
    Method("pf", "PF", run=_pf, online=_ParticlesOnline, many_states=True),
    Method("ekf", "EKF", run=_ekf, online=_ekf_online),
    Method("ukf", "UKF", run=_ukf, online=_ukf_online),
    Method("baseline", "no filter", run=_baseline, online=_BaselineOnline),
])

#: The paper's methods (ensemble analyses) and the references, by name.
ENSEMBLE_METHODS = tuple(name for name, m in METHODS.items() if m.analysis is not None)
REFERENCE_METHODS = tuple(name for name, m in METHODS.items() if m.run is not None)
