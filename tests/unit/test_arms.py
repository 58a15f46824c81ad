"""The arms built from descriptions (armlib.arms): the chain family's viscosity scaling keeps
RK4 stable as n grows, as docs/setup.md says, and a fixed viscosity would not."""

import numpy as np
import pytest

from armlib.arms import ChainFamily, from_segment_table
from armlib.chain import mass_matrix

DT = 0.01
RK4_BOUND = 2.785  # RK4's stability interval on the negative real axis


def _fastest_rate(chain, rng) -> float:
    """The largest real part of M^-1 B's eigenvalues over a few postures (1/s)."""
    postures = [np.zeros(chain.n), *rng.uniform(-2.5, 2.5, (4, chain.n))]
    return max(np.linalg.eigvals(np.linalg.solve(mass_matrix(chain, th), chain.B_matrix)).real
               .max() for th in postures)


def test_the_scaled_viscosity_keeps_rk4_stable_for_every_n():
    family, rng = ChainFamily(2.4, 0.63, 0.05), np.random.default_rng(0)
    rates = {n: DT * _fastest_rate(family.chain(n), rng) for n in (2, 4, 8, 12, 16, 20)}
    assert 0.05 < rates[2] < 0.08 and all(r < 0.25 for r in rates.values()), rates
    # a viscosity not scaled with the links' inertia: unstable at dt from 8 links
    fixed = DT * _fastest_rate(ChainFamily(2.4, 0.63, 0.05 * (8 / 2) ** 3).chain(8), rng)
    assert fixed > RK4_BOUND, fixed


def test_a_segment_table_gives_masses_lengths_and_inertias():
    c = from_segment_table(80.0, 2.0, [0.5, 0.25], [0.25, 0.5], [0.5, 0.25], [0.5, 0.1],
                           [[0.1, 0.0], [0.0, 0.1]])
    assert c.m == (40.0, 20.0) and c.L == (0.5, 1.0) and c.Lg == (0.25, 0.25)
    assert c.I == pytest.approx((40.0 * 0.25**2, 20.0 * 0.1**2), rel=1e-15)


def test_a_bad_family_member_is_one_line():
    with pytest.raises(ValueError, match=r"ChainFamily.chain: n: expected an integer >= 1, got 0"):
        ChainFamily(2.4, 0.63, 0.05).chain(0)
