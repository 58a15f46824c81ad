"""The parameter study's grid: its points (the set-up parameters the paper leaves unstated: the
noise levels, the first-guess spread, the time step and the free arm's initial state) and the
set-up of a point.

``study_points(setup)`` lists the grid of study.yaml's ``study`` section, ``default_point`` is
the point of noise.yaml and scenario.yaml, ``variant`` the set-up at another point.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from armlib.calibration import noise_variant
from armlib.pipeline.schema import check_duration

if TYPE_CHECKING:
    from armlib.pipeline.params import Setup

__all__ = ["Point", "default_point", "study_points", "variant"]


@dataclass(frozen=True)
class Point:
    """One grid point of the study: the unstated parameters of a set-up (the free scenario's
    initial angles theta0_1, theta0_2 in rad and velocities omega0_1, omega0_2 in rad/s)."""

    r_sd: float
    q_sd: float
    guess_omega_sd: float
    dt: float
    omega0_1: float
    omega0_2: float
    theta0_1: float
    theta0_2: float

    @property
    def name(self) -> str:
        """A short stable name, e.g. 'r0.005-q0.001-g1-dt0.01-w1,-1-th0.785,1.57'."""
        return (f"r{self.r_sd:g}-q{self.q_sd:g}-g{self.guess_omega_sd:g}-dt{self.dt:g}"
                f"-w{self.omega0_1:g},{self.omega0_2:g}"
                f"-th{self.theta0_1:.3g},{self.theta0_2:.3g}")

    def as_dict(self) -> dict[str, float]:
        """The point as {field: value} in the fields' order (a notebook's parameters)."""
        return dataclasses.asdict(self)


def default_point(setup: Setup) -> Point:
    """The point of noise.yaml and scenario.yaml (R, Q's velocity block, the velocities' guess
    spread as their root-mean-square diagonal values; the free scenario's initial state)."""
    n = setup.noise
    free = setup.scenario_args["free"]
    (t1, t2), (w1, w2) = map(float, free["theta0"]), map(float, free["omega0"])
    return Point(_rms(np.sqrt(np.diag(n.R))), _rms(np.sqrt(np.diag(n.Q)[2:])),
                 _rms(n.guess_sigma[2:]), float(setup.dt), w1, w2, t1, t2)


def _rms(x: np.ndarray) -> float:
    """sqrt(mean(x^2)) of x (k,) >= 0, scaled by its largest value so that no square
    overflows (a spread of 1e200 is valid input: the filter, not this, reports it)."""
    x = np.abs(np.asarray(x, dtype=float))
    top = float(x.max())
    return top * float(np.sqrt(np.mean((x / top) ** 2))) if 0.0 < top < np.inf else top


def study_points(setup: Setup) -> list[Point]:
    """The study's grid points in a stable order, each once.

    'maps': R sd x Q sd and R sd x guess spread at the default of the rest, the dt scan, the
    map omega0_1 x omega0_2 and the scans of theta0_1 and of theta0_2, each at the default of
    the rest; 'full': every combination of the lists.
    """
    st = setup.study_grid
    d = default_point(setup)
    if st.grid == "full":
        pts = [Point(r, q, g, dt, w1, w2, t1, t2) for dt in st.dt for r in st.r_sd
               for q in st.q_sd for g in st.guess_omega_sd for w1 in st.omega0_1
               for w2 in st.omega0_2 for t1 in st.theta0_1 for t2 in st.theta0_2]
    else:
        at = dataclasses.replace
        pts = ([at(d, r_sd=r, q_sd=q) for r in st.r_sd for q in st.q_sd]
               + [at(d, r_sd=r, guess_omega_sd=g) for r in st.r_sd for g in st.guess_omega_sd]
               + [at(d, dt=dt) for dt in st.dt]
               + [at(d, omega0_1=w1, omega0_2=w2) for w1 in st.omega0_1 for w2 in st.omega0_2]
               + [at(d, theta0_1=t) for t in st.theta0_1]
               + [at(d, theta0_2=t) for t in st.theta0_2])
    return list(dict.fromkeys(pts))


def variant(setup: Setup, *, r_sd: float | None = None, q_sd: float | None = None,
            guess_omega_sd: float | None = None, dt: float | None = None,
            omega0_1: float | None = None, omega0_2: float | None = None,
            theta0_1: float | None = None, theta0_2: float | None = None) -> Setup:
    """``setup`` with other noise levels (``calibration.noise_variant``), time step and free
    scenario's initial state (theta0_j rad, omega0_j rad/s per joint).

    A new dt rebuilds every scenario on it (same horizon); None keeps a parameter.
    """
    noise = noise_variant(setup.noise, r_sd=r_sd, q_sd=q_sd, guess_omega_sd=guess_omega_sd)
    new_dt = setup.dt if dt is None else float(dt)
    if dt is not None:
        check_duration(setup.duration, new_dt, "variant: dt")
    free = dict(setup.scenario_args["free"])
    for key, values in (("theta0", (theta0_1, theta0_2)), ("omega0", (omega0_1, omega0_2))):
        free[key] = [float(old) if new is None else float(new)
                     for old, new in zip(free[key], values, strict=True)]
    args = setup.scenario_args | {"free": free}
    return dataclasses.replace(setup, noise=noise, dt=new_dt, scenario_args=args, _built={})
