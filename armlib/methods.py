"""Every estimator by name: the paper's two ensemble filters and the reference estimators.

This is the one place a method is added: ``METHODS`` is written here, complete, once: the
ensemble filters (``armlib.analysis``'s analyses, run step by step by ``filters.assimilate``):

- ``enkf``: the stochastic EnKF with perturbed observations (eqs. 7-16);
- ``enkf_sr``: Evensen's symmetric square-root EnKF (eqs. 17-34, corrected);

and the references, each a whole-run function with ``assimilate``'s arguments:

- ``pf``: a bootstrap particle filter (``armlib.particle``), the ensemble size as its particle
  count, with roughening (the arm's process noise is too small to keep resampled particles
  apart without it);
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


#: Every estimator, by name, in the tables' order: the paper's two first.
METHODS = Registry([
    Method("enkf", "EnKF", analysis_enkf, "stochastic"),
    Method("enkf_sr", "EnKF-SR", analysis_enkf_sr, "square_root"),
    Method("pf", "PF", run=_pf),
    Method("ekf", "EKF", run=_ekf),
    Method("ukf", "UKF", run=_ukf),
    Method("baseline", "no filter", run=_baseline),
])

#: The paper's methods (ensemble analyses) and the references, by name.
ENSEMBLE_METHODS = tuple(name for name, m in METHODS.items() if m.analysis is not None)
REFERENCE_METHODS = tuple(name for name, m in METHODS.items() if m.run is not None)
