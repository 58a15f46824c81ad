"""Every estimator by name: the paper's two ensemble filters and the reference estimators.

This is the one place a method is added: ``filters.METHODS`` holds the ensemble filters
(``enkf``, ``enkf_sr``), and this module registers the references beside them, each as a
whole-run function with ``assimilate``'s arguments:

- ``pf``: a bootstrap particle filter (``armlib.particle``), the ensemble size as its particle
  count, with roughening (the arm's process noise is too small to keep resampled particles
  apart without it);
- ``ekf``, ``ukf``: the extended and unscented Kalman filters (``armlib.kalman``), started from
  the first-guess ensemble's mean and covariance;
- ``baseline``: no filter: the velocities differentiated from the measured angles by a causal
  Savitzky-Golay filter (``armlib.baseline``), what the filters must beat.

Import ``METHODS`` from here (``armlib.experiment`` does): it is ``filters.METHODS`` with every
method registered. Tables and figures take each method's ``label``.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from armlib import baseline, kalman, particle
from armlib.filters import METHODS, Assimilation, Method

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


METHODS.register(Method("pf", "PF", run=_pf))
METHODS.register(Method("ekf", "EKF", run=_ekf))
METHODS.register(Method("ukf", "UKF", run=_ukf))
METHODS.register(Method("baseline", "no filter", run=_baseline))

#: The paper's methods (ensemble analyses) and the references, by name.
ENSEMBLE_METHODS = tuple(name for name, m in METHODS.items() if m.analysis is not None)
REFERENCE_METHODS = tuple(name for name, m in METHODS.items() if m.run is not None)
