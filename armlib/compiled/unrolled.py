"""Member passes hand-unrolled for the arm's sizes, n = 4 states and m = 2 observations.

Every accumulator is a scalar (the generic loops over tiny runtime sizes keep reloading them
from memory). Same sums in the same order as armlib.compiled.analysis's generic passes, so the
same bits. They matter: with the generic passes instead, a step of the arm (N = 300) took
~60 us instead of ~37 us single-run and ~50-57 us instead of ~33-35 us per run-step batched
(the same results to the bit), so they stay.
"""

from __future__ import annotations

import math

from numba import njit

from armlib.compiled import _cache  # noqa: F401  (the maths-aware cache locator)

__all__ = ["enkf_members42", "gather42", "mean_spread4", "sr_members42"]


@njit(cache=True, inline="always", error_model="numpy")
def _mean4(x):
    """The mean of the 4 columns of x (N, 4), sequential sums as numpy's."""
    n_members = x.shape[0]
    m0 = m1 = m2 = m3 = 0.0
    for i in range(n_members):
        m0 += x[i, 0]
        m1 += x[i, 1]
        m2 += x[i, 2]
        m3 += x[i, 3]
    return m0 / n_members, m1 / n_members, m2 / n_members, m3 / n_members


@njit(cache=True, error_model="numpy")
def gather42(x, v, H, R, sr, exact, xbar, sta, sts, c):
    """analysis.gather for n = 4, m = 2."""
    n_members = x.shape[0]
    m0, m1, m2, m3 = _mean4(x)
    h00, h01, h02, h03 = H[0, 0], H[0, 1], H[0, 2], H[0, 3]
    h10, h11, h12, h13 = H[1, 0], H[1, 1], H[1, 2], H[1, 3]
    p00 = p01 = p11 = 0.0
    t00 = t01 = t02 = t03 = t10 = t11 = t12 = t13 = 0.0
    for i in range(n_members):
        a0, a1, a2, a3 = x[i, 0] - m0, x[i, 1] - m1, x[i, 2] - m2, x[i, 3] - m3
        s0 = h00 * a0 + h01 * a1 + h02 * a2 + h03 * a3
        s1 = h10 * a0 + h11 * a1 + h12 * a2 + h13 * a3
        p00 += s0 * s0
        p01 += s0 * s1
        p11 += s1 * s1
        t00 += s0 * a0
        t01 += s0 * a1
        t02 += s0 * a2
        t03 += s0 * a3
        t10 += s1 * a0
        t11 += s1 * a1
        t12 += s1 * a2
        t13 += s1 * a3
    xbar[0], xbar[1], xbar[2], xbar[3] = m0, m1, m2, m3
    sta[0, 0], sta[0, 1], sta[0, 2], sta[0, 3] = t00, t01, t02, t03
    sta[1, 0], sta[1, 1], sta[1, 2], sta[1, 3] = t10, t11, t12, t13
    sts[0, 0], sts[0, 1], sts[1, 0], sts[1, 1] = p00, p01, p01, p11
    if not sr:
        for r in range(2):
            for q in range(2):
                c[r, q] = sts[r, q] / (n_members - 1) + R[r, q]
    elif exact:
        for r in range(2):
            for q in range(2):
                c[r, q] = sts[r, q] + (n_members - 1) * R[r, q]
    else:
        v0 = v1 = 0.0
        for i in range(n_members):
            v0 += v[i, 0]
            v1 += v[i, 1]
        v0 /= n_members
        v1 /= n_members
        e00 = e01 = e11 = 0.0
        for i in range(n_members):
            d0, d1 = v[i, 0] - v0, v[i, 1] - v1
            e00 += d0 * d0
            e01 += d0 * d1
            e11 += d1 * d1
        c[0, 0], c[0, 1], c[1, 0], c[1, 1] = e00 + p00, e01 + p01, e01 + p01, e11 + p11


@njit(cache=True, error_model="numpy")
def enkf_members42(x, v, z, H, gain):
    """x_i <- x_i + K (z + v_i - H x_i) for n = 4, m = 2; gain K (4, 2)."""
    h00, h01, h02, h03 = H[0, 0], H[0, 1], H[0, 2], H[0, 3]
    h10, h11, h12, h13 = H[1, 0], H[1, 1], H[1, 2], H[1, 3]
    g00, g01, g10, g11 = gain[0, 0], gain[0, 1], gain[1, 0], gain[1, 1]
    g20, g21, g30, g31 = gain[2, 0], gain[2, 1], gain[3, 0], gain[3, 1]
    z0, z1 = z[0], z[1]
    for i in range(x.shape[0]):
        x0, x1, x2, x3 = x[i, 0], x[i, 1], x[i, 2], x[i, 3]
        d0 = z0 + v[i, 0] - (h00 * x0 + h01 * x1 + h02 * x2 + h03 * x3)
        d1 = z1 + v[i, 1] - (h10 * x0 + h11 * x1 + h12 * x2 + h13 * x3)
        x[i, 0] = x0 + (g00 * d0 + g01 * d1)
        x[i, 1] = x1 + (g10 * d0 + g11 * d1)
        x[i, 2] = x2 + (g20 * d0 + g21 * d1)
        x[i, 3] = x3 + (g30 * d0 + g31 * d1)


@njit(cache=True, error_model="numpy")
def sr_members42(x, H, xbar, new_mean, tmat):
    """x_i <- mean' + (a_i - (H a_i)^T T), a_i = x_i - mean, for n = 4, m = 2; T (2, 4)."""
    h00, h01, h02, h03 = H[0, 0], H[0, 1], H[0, 2], H[0, 3]
    h10, h11, h12, h13 = H[1, 0], H[1, 1], H[1, 2], H[1, 3]
    m0, m1, m2, m3 = xbar[0], xbar[1], xbar[2], xbar[3]
    n0, n1, n2, n3 = new_mean[0], new_mean[1], new_mean[2], new_mean[3]
    t00, t01, t02, t03 = tmat[0, 0], tmat[0, 1], tmat[0, 2], tmat[0, 3]
    t10, t11, t12, t13 = tmat[1, 0], tmat[1, 1], tmat[1, 2], tmat[1, 3]
    for i in range(x.shape[0]):
        a0, a1, a2, a3 = x[i, 0] - m0, x[i, 1] - m1, x[i, 2] - m2, x[i, 3] - m3
        s0 = h00 * a0 + h01 * a1 + h02 * a2 + h03 * a3
        s1 = h10 * a0 + h11 * a1 + h12 * a2 + h13 * a3
        x[i, 0] = n0 + (a0 - (s0 * t00 + s1 * t10))
        x[i, 1] = n1 + (a1 - (s0 * t01 + s1 * t11))
        x[i, 2] = n2 + (a2 - (s0 * t02 + s1 * t12))
        x[i, 3] = n3 + (a3 - (s0 * t03 + s1 * t13))


@njit(cache=True, error_model="numpy")
def mean_spread4(x, mean, spread):
    """analysis.mean_spread for n = 4 (without the finiteness check)."""
    n_members = x.shape[0]
    m0, m1, m2, m3 = _mean4(x)
    q0 = q1 = q2 = q3 = 0.0
    for i in range(n_members):
        d0, d1, d2, d3 = x[i, 0] - m0, x[i, 1] - m1, x[i, 2] - m2, x[i, 3] - m3
        q0 += d0 * d0
        q1 += d1 * d1
        q2 += d2 * d2
        q3 += d3 * d3
    mean[0], mean[1], mean[2], mean[3] = m0, m1, m2, m3
    dof = n_members - 1
    spread[0], spread[1] = math.sqrt(q0 / dof), math.sqrt(q1 / dof)
    spread[2], spread[3] = math.sqrt(q2 / dof), math.sqrt(q3 / dof)
