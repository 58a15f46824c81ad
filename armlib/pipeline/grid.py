"""The parameter study's grid: its points (the four set-up parameters the paper leaves unstated)
and the set-up of a point.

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
    """One grid point of the study: the four unstated parameters of a set-up."""

    r_sd: float
    q_sd: float
    guess_omega_sd: float
    dt: float

    @property
    def name(self) -> str:
        """A short stable name, e.g. 'r0.005-q0.001-g1-dt0.01'."""
        return (f"r{self.r_sd:g}-q{self.q_sd:g}-g{self.guess_omega_sd:g}-dt{self.dt:g}")

    def as_dict(self) -> dict[str, float]:
        """The point as {r_sd, q_sd, guess_omega_sd, dt} (a notebook's parameters)."""
        return {"r_sd": self.r_sd, "q_sd": self.q_sd, "guess_omega_sd": self.guess_omega_sd,
                "dt": self.dt}


def default_point(setup: Setup) -> Point:
    """The point of noise.yaml and scenario.yaml (R, Q's velocity block, the velocities' guess
    spread as their root-mean-square diagonal values)."""
    n = setup.noise
    return Point(_rms(np.sqrt(np.diag(n.R))), _rms(np.sqrt(np.diag(n.Q)[2:])),
                 _rms(n.guess_sigma[2:]), float(setup.dt))


def _rms(x: np.ndarray) -> float:
    """sqrt(mean(x^2)) of x (k,) >= 0, scaled by its largest value so that no square
    overflows (a spread of 1e200 is valid input: the filter, not this, reports it)."""
    x = np.abs(np.asarray(x, dtype=float))
    top = float(x.max())
    return top * float(np.sqrt(np.mean((x / top) ** 2))) if 0.0 < top < np.inf else top


def study_points(setup: Setup) -> list[Point]:
    """The study's grid points in a stable order, each once.

    'maps': R sd x Q sd and R sd x guess spread at the default of the rest, and the dt scan at
    the default point; 'full': every combination of the four lists.
    """
    st = setup.study_grid
    d = default_point(setup)
    if st.grid == "full":
        pts = [Point(r, q, g, dt) for dt in st.dt for r in st.r_sd for q in st.q_sd
               for g in st.guess_omega_sd]
    else:
        pts = ([Point(r, q, d.guess_omega_sd, d.dt) for r in st.r_sd for q in st.q_sd]
               + [Point(r, d.q_sd, g, d.dt) for r in st.r_sd for g in st.guess_omega_sd]
               + [Point(d.r_sd, d.q_sd, d.guess_omega_sd, dt) for dt in st.dt])
    return list(dict.fromkeys(pts))


def variant(setup: Setup, *, r_sd: float | None = None, q_sd: float | None = None,
            guess_omega_sd: float | None = None, dt: float | None = None) -> Setup:
    """``setup`` with other noise levels (``calibration.noise_variant``) and time step.

    A new dt rebuilds every scenario on it (same horizon); None keeps a parameter.
    """
    noise = noise_variant(setup.noise, r_sd=r_sd, q_sd=q_sd, guess_omega_sd=guess_omega_sd)
    new_dt = setup.dt if dt is None else float(dt)
    if dt is not None:
        check_duration(setup.duration, new_dt, "variant: dt")
    return dataclasses.replace(setup, noise=noise, dt=new_dt, _built={})
