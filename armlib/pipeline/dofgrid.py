"""The multi-DOF study's grid: its points (n links x N members, N > n) and the set-up of an
n-link point, as ``armlib.experiment`` runs it.

The arm is arm.yaml's chain family at n links (``ChainFamily.chain(n)``), released free
(tau = 0) from scenario.yaml's free start spread over the links: the shoulder at
free.theta0[0], the n - 1 other joints sharing free.theta0[1] evenly (the arm's overall bend
stays that of the two-link start), and the joints' initial velocities free.omega0[0],
free.omega0[1], free.omega0[0], ... in turn (n = 2: the free scenario's own start). Its n angles
are measured with noise.yaml's levels (``grid.default_point``: R's and Q's velocity sd, the
first guess' spreads), ``Noise.for_joints``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from armlib.chain import Chain
from armlib.pipeline.grid import default_point
from armlib.scenario import Noise, Scenario, make_free

if TYPE_CHECKING:
    from armlib.pipeline.params import FilterOptions, Setup

__all__ = ["ChainSetup", "dof_points", "dof_setup", "free_start", "point_seeds"]

#: The tuning seeds start this far after runs.yaml's first_seed: never a test seed.
TUNING_OFFSET = 100_000


@dataclass(frozen=True, eq=False)
class ChainSetup:
    """One multi-DOF point's set-up (``experiment.Setup``): the chain, its start (theta0,
    omega0 (n,) rad, rad/s), time step dt (s) and horizon duration (s), the noise of its n
    measured angles and the filter options."""

    chain: Chain
    theta0: np.ndarray
    omega0: np.ndarray
    dt: float
    duration: float
    noise: Noise
    filter: FilterOptions

    def scenario(self, name: str, duration: float | None = None) -> Scenario:
        """The free chain (``name`` must be 'free'), optionally over another horizon (s)."""
        if name != "free":
            raise ValueError(f"the multi-DOF study runs the 'free' scenario, not {name!r}")
        return make_free(self.chain, self.theta0, self.omega0, self.dt,
                         self.duration if duration is None else duration)


def free_start(theta0: np.ndarray, omega0: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """The two-link start (theta0, omega0 (2,)) spread over n links: (theta (n,), omega (n,))."""
    if n < 1:
        raise ValueError(f"free_start: n must be >= 1, got {n}")
    theta = np.r_[theta0[0], np.full(n - 1, theta0[1] / max(n - 1, 1))]
    omega = np.where(np.arange(n) % 2 == 0, omega0[0], omega0[1]).astype(float)
    return theta, omega


def dof_setup(setup: Setup, n: int, duration: float | None = None) -> ChainSetup:
    """The set-up of the study's points at n links; duration (s) overrides the study's."""
    p = default_point(setup)
    free = setup.scenario_args["free"]
    theta, omega = free_start(np.asarray(free["theta0"], float),
                              np.asarray(free["omega0"], float), n)
    guess = setup.noise.guess_sigma
    noise = Noise.for_joints(n, r_sd=p.r_sd, q_sd=p.q_sd,
                             theta_sd=float(np.sqrt(np.mean(guess[:2] ** 2))),
                             omega_sd=p.guess_omega_sd)
    horizon = setup.dof.duration if duration is None else min(duration, setup.dof.duration)
    return ChainSetup(setup.chain_family.chain(n), theta, omega, float(setup.dt),
                      float(horizon), noise, setup.filter)


def dof_points(setup: Setup) -> list[tuple[int, int]]:
    """Every (n links, N members) of the study, N > n, in the order of study.yaml's lists."""
    d = setup.dof
    return [(n, size) for n in d.links for size in d.sizes(n)]


def point_seeds(setup: Setup, n: int) -> tuple[list[list[int]], list[list[int]]]:
    """The test seeds and the tuning seeds of each ensemble size run at n links (in the order
    of ``setup.dof.sizes(n)``): runs.yaml's first_seed on, and TUNING_OFFSET after it; each
    list the first of the longest, so every cell's seeds are the reference's first."""
    d = setup.dof
    first = setup.monte_carlo_options.first_seed
    counts = dict(zip(d.ensemble_sizes, zip(d.seeds, d.tuning_seeds, strict=True),
                      strict=True))
    test = [list(range(first, first + counts[size][0])) for size in d.sizes(n)]
    tune = [list(range(first + TUNING_OFFSET, first + TUNING_OFFSET + counts[size][1]))
            for size in d.sizes(n)]
    return test, tune
