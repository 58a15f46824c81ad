"""Arms built from descriptions: a human arm from an anthropometric segment table, and the
uniform chains of the multi-DOF study.

- ``from_segment_table``: each segment's mass, length, centre of mass and inertia as fractions
  of the body's mass and height, as published anthropometric tables give them (e.g. Winter,
  *Biomechanics and Motor Control of Human Movement*, 4th ed. 2009, Table 4.1, from Dempster's
  cadaver data): m = f_m M, L = f_L H, Lg = f_c L, I = m (f_g L)^2 about the centre of mass.
- ``ChainFamily``: n uniform links (thin rods) of one total mass and one total length, for
  any n. The total length and mass are fixed rather than each link's, so that the reach,
  the inertia about the shoulder (M L^2 / 3) and hence the scale of the velocities and
  torques stay the same as n grows: the study changes the number of joints and nothing else
  (with fixed links, a 16-link arm would be 8 times longer and heavier than a 2-link one).
  Each joint's viscosity is ``viscosity (2 / n)^3``: a link's inertia about its joint falls
  as n^-3, and so must its damping, or the fastest rate of M^-1 B grows as n^3 and RK4 at
  dt = 0.01 s becomes unstable from about 8 links. With the scaling, dt times that rate stays
  between 0.06 (n = 2) and 0.2 (n = 20) for the default family, far inside RK4's bound of 2.78.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from armlib.chain import Chain

__all__ = ["ChainFamily", "from_segment_table"]


def from_segment_table(body_mass: float, height: float, mass_fraction, length_fraction,
                       com_fraction, gyration_fraction, B, gravity: float = 0.0) -> Chain:
    """The chain of segments given as fractions of the body (each fraction (n,)).

    body_mass M (kg), height H (m); mass_fraction m / M, length_fraction L / H, com_fraction
    Lg / L (from the proximal joint), gyration_fraction the radius of gyration about the
    centre of mass over L; B (n, n) joint viscosity (N m s/rad). Returns the Chain with
    m = f_m M, L = f_L H, Lg = f_c L, I = m (f_g L)^2.
    """
    fm, fl, fc, fg = (np.asarray(f, dtype=float) for f in
                      (mass_fraction, length_fraction, com_fraction, gyration_fraction))
    m, length = fm * body_mass, fl * height
    return Chain(m=tuple(m), L=tuple(length), Lg=tuple(fc * length),
                 I=tuple(m * (fg * length) ** 2), B=B, gravity=gravity)


@dataclass(frozen=True)
class ChainFamily:
    """n uniform links of ``total_mass`` (kg) and ``total_length`` (m) for any n; each joint's
    viscosity ``viscosity (2 / n)^3`` (N m s/rad, ``viscosity`` being the 2-link chain's), no
    coupling between joints; ``gravity`` as in Chain."""

    total_mass: float
    total_length: float
    viscosity: float
    gravity: float = 0.0

    def chain(self, n: int) -> Chain:
        """The n-link member of the family: per link m = M / n, L = L_total / n, Lg = L / 2,
        I = m L^2 / 12 (a thin rod about its centre), B = viscosity (2 / n)^3 I_n."""
        if isinstance(n, bool) or not isinstance(n, int | np.integer) or n < 1:
            raise ValueError(f"ChainFamily.chain: n: expected an integer >= 1, got {n!r}")
        m, length = self.total_mass / n, self.total_length / n
        b = self.viscosity * (2.0 / n) ** 3
        return Chain(m=(m,) * n, L=(length,) * n, Lg=(length / 2,) * n,
                     I=(m * length**2 / 12,) * n, B=tuple(map(tuple, b * np.eye(n))),
                     gravity=self.gravity)
