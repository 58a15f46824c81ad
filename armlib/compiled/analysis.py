"""The two analyses' member passes for one ensemble x (N, n), members in rows, and their glue.

A first pass (``gather``) collects the mean, S^T S, S^T A (and E^T E) and the innovation
covariance C; the m x m algebra in between is armlib.algebra's (compiled) and ``linalg``'s; a
second pass updates the members (``enkf_members``, ``sr_members``); a last one gives the mean
and spread. O(N n m) work and memory, no N x N matrix. ``analyse`` is one ensemble's analysis
and returns a status: OK or the code of an ``armlib.analysis.CAUSES`` entry (``cause``).

The arm's sizes, n = 4 states and m = 2 observations, have hand-unrolled member passes
(``unrolled``); same sums in the same order as the generic ones here.

Up to m = ``linalg.JACOBI_MAX`` (8) the passes are loops over the members (one member's
products of m and n terms: no call is worth it). Above it (``analyse_products``) they are BLAS
products of the whole ensemble, as the numpy path writes them (``gather_products``: A, S =
A H^T, S^T S, S^T A, each one dgemm; ``enkf_members_products``, ``sr_members_products``), the
m x m algebra's products are BLAS's too (armlib.compiled.jit's matmul), and enkf needs no
eigenvectors: its C's singularity test is a Cholesky factorization where C is far from
singular, eigvalsh's eigenvalues where not (``cov_status_eigvals``; the same decisions), its
inverse LAPACK's LU (the numpy path's). The loops summed every product in order, O(m^3)
scalar work a product, and enkf computed C's eigenvectors only for its inverse: at N = 40
every variable observed the analysis kernel took 34 us (enkf) and 54 us (enkf_sr) at m = 16,
224 us and 368 us at m = 40; now 11 us and 42 us, 41 us and 214 us (enkf_sr's two
eigen-decompositions, 2 x 85 us, most of it). Same results to rounding (~1e-15 relative to
the numpy path's, as before), not to the bit: for m > 8 they changed at the rounding level.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from armlib import algebra
from armlib import analysis as maths
from armlib.compiled import jit, unrolled  # noqa: F401  (jit: the maths made callable)
from armlib.compiled.linalg import (
    JACOBI_MAX,
    contiguous,
    lu_inverse,
    positive_definite,
    sym_eig,
    sym_inv,
)

__all__ = ["ANALYSED", "COV_NOT_FINITE", "COV_SINGULAR", "FORECAST", "OK", "all_finite",
           "analyse", "cause", "mean_spread"]

# Status codes of the kernels: 0 or 1 + the index of the fault in maths.CAUSES (the order in
# which the numpy step checks them, so the lowest code of a batch is the numpy path's error).
OK, FORECAST, COV_NOT_FINITE, COV_SINGULAR, ANALYSED = 0, 1, 2, 3, 4
assert maths.CAUSES[COV_SINGULAR - 1] == maths.COV_SINGULAR


def cause(code: int) -> str:
    """The FilterError cause of a non-zero status code."""
    return maths.CAUSES[code - 1]


@njit(cache=True, error_model="numpy")
def fill(a, value):
    for r in range(a.shape[0]):
        for q in range(a.shape[1]):
            a[r, q] = value


@njit(cache=True, inline="always", error_model="numpy")
def column_mean(x, xbar):
    """xbar (n,) <- the mean of x (N, n)'s rows: sequential sums, in numpy's order."""
    n_members, n = x.shape
    for j in range(n):
        xbar[j] = 0.0
    for i in range(n_members):
        for j in range(n):
            xbar[j] += x[i, j]
    for j in range(n):
        xbar[j] /= n_members


@njit(cache=True, inline="always", error_model="numpy")
def anomaly_row(x, i, xbar, H, ai, s):
    """Member i's anomaly ai = x_i - mean (n,) and its projection s = H ai (m,), in place."""
    for j in range(x.shape[1]):
        ai[j] = x[i, j] - xbar[j]
    for r in range(H.shape[0]):
        acc = 0.0
        for j in range(x.shape[1]):
            acc += H[r, j] * ai[j]
        s[r] = acc


@njit(cache=True, inline="always", error_model="numpy")
def cov_from_sts(sts, R, n_members, sr, c):
    """C (m, m) into c from S^T S (m, m) and R: enkf's S^T S / (N - 1) + R (H P H^T + R,
    eq. 13), or enkf_sr's exact form S^T S + (N - 1) R."""
    m = sts.shape[0]
    for r in range(m):
        for q in range(m):
            if sr:
                c[r, q] = sts[r, q] + (n_members - 1) * R[r, q]
            else:
                c[r, q] = sts[r, q] / (n_members - 1) + R[r, q]


@njit(cache=True, error_model="numpy")
def gather(x, v, H, R, sr, exact, xbar, sta, sts, c):
    """First pass over one ensemble x (N, n): the mean, S^T A (m, n), S^T S (m, m) and C.

    S = A H^T with A the anomalies. enkf: C = S^T S / (N - 1) + R; enkf_sr: C = S^T S + E^T E
    (E the perturbations v less their mean) or, with ``exact``, S^T S + (N - 1) R.
    """
    n_members, n = x.shape
    m = H.shape[0]
    column_mean(x, xbar)
    fill(sta, 0.0)
    fill(sts, 0.0)
    s = np.empty(m)
    ai = np.empty(n)
    for i in range(n_members):
        anomaly_row(x, i, xbar, H, ai, s)
        for r in range(m):
            s_r = s[r]
            for q in range(m):
                sts[r, q] += s_r * s[q]
            for j in range(n):
                sta[r, j] += s_r * ai[j]
    if not sr or exact:
        cov_from_sts(sts, R, n_members, sr, c)
    else:
        vbar = np.empty(m)
        column_mean(v, vbar)
        fill(c, 0.0)
        e = np.empty(m)
        for i in range(n_members):
            for r in range(m):
                e[r] = v[i, r] - vbar[r]
            for r in range(m):
                for q in range(m):
                    c[r, q] += e[r] * e[q]
        for r in range(m):
            for q in range(m):
                c[r, q] += sts[r, q]


@njit(cache=True, error_model="numpy")
def enkf_members(x, v, z, H, gain):
    """x_i <- x_i + K (z + v_i - H x_i) (eqs. 12, 14)."""
    n_members, n = x.shape
    m = H.shape[0]
    d = np.empty(m)
    for i in range(n_members):
        for r in range(m):
            hx = 0.0
            for j in range(n):
                hx += H[r, j] * x[i, j]
            d[r] = z[r] + v[i, r] - hx
        for j in range(n):
            acc = 0.0
            for r in range(m):
                acc += gain[j, r] * d[r]
            x[i, j] += acc


@njit(cache=True, error_model="numpy")
def sr_members(x, H, xbar, new_mean, tmat):
    """A <- A - S (W S^T A); x <- mean + A (eqs. 33-34), member by member."""
    n_members, n = x.shape
    m = H.shape[0]
    s = np.empty(m)
    ai = np.empty(n)
    for i in range(n_members):
        anomaly_row(x, i, xbar, H, ai, s)
        for j in range(n):
            acc = 0.0
            for r in range(m):
                acc += s[r] * tmat[r, j]
            x[i, j] = new_mean[j] + (ai[j] - acc)


@njit(cache=True, inline="always", error_model="numpy")
def mirror_lower(a):
    """a (m, m) <- exactly symmetric: its lower triangle copied to the upper (BLAS need not
    sum a product's (r, q) and (q, r) entries alike; LAPACK reads the lower one)."""
    for r in range(a.shape[0]):
        for q in range(r + 1, a.shape[0]):
            a[r, q] = a[q, r]


@njit(cache=True, error_model="numpy")
def gather_products(x, v, H, R, sr, exact, xbar, c):
    """``gather`` by BLAS products, for m > JACOBI_MAX: xbar (n,) and C (m, m) in place;
    returns A (N, n), S = A H^T (N, m), S^T S (m, m) and S^T A (m, n) (A and S are kept for
    the member pass, ``sr_members_products``). Each product one dgemm (np.dot)."""
    n_members, n = x.shape
    m = H.shape[0]
    column_mean(x, xbar)
    a = np.empty((n_members, n))
    for i in range(n_members):
        for j in range(n):
            a[i, j] = x[i, j] - xbar[j]
    s = np.dot(a, contiguous(H).T)
    sts = np.dot(s.T, s)
    mirror_lower(sts)
    sta = np.dot(s.T, a)
    if not sr or exact:
        cov_from_sts(sts, R, n_members, sr, c)
    else:
        vbar = np.empty(m)
        column_mean(v, vbar)
        e = np.empty((n_members, m))
        for i in range(n_members):
            for r in range(m):
                e[i, r] = v[i, r] - vbar[r]
        ete = np.dot(e.T, e)
        mirror_lower(ete)
        for r in range(m):
            for q in range(m):
                c[r, q] = sts[r, q] + ete[r, q]
    return a, s, sts, sta


@njit(cache=True, error_model="numpy")
def enkf_members_products(x, v, z, H, gain):
    """``enkf_members`` by BLAS products (m > JACOBI_MAX): D = z + V - X H^T (N, m), then
    X <- X + D K^T, as the numpy path writes it."""
    n_members, n = x.shape
    m = H.shape[0]
    d = np.dot(contiguous(x), contiguous(H).T)
    for i in range(n_members):
        for r in range(m):
            d[i, r] = z[r] + v[i, r] - d[i, r]
    update = np.dot(d, gain.T)
    for i in range(n_members):
        for j in range(n):
            x[i, j] += update[i, j]


@njit(cache=True, error_model="numpy")
def sr_members_products(x, a, s, new_mean, tmat):
    """``sr_members`` by a BLAS product (m > JACOBI_MAX): x <- mean + (A - S T), A (N, n) and
    S (N, m) as ``gather_products`` made them, T = W S^T A (m, n)."""
    update = np.dot(s, tmat)
    for i in range(x.shape[0]):
        for j in range(x.shape[1]):
            x[i, j] = new_mean[j] + (a[i, j] - update[i, j])


@njit(cache=True, error_model="numpy")
def mean_spread(x, mean, spread):
    """x.mean(axis=0), x.std(axis=0, ddof=1) as numpy computes them; False if x not finite."""
    n_members, n = x.shape
    finite = True
    for j in range(n):
        mean[j] = 0.0
        spread[j] = 0.0
    for i in range(n_members):
        for j in range(n):
            xv = x[i, j]
            if not np.isfinite(xv):
                finite = False
            mean[j] += xv
    for j in range(n):
        mean[j] /= n_members
    for i in range(n_members):
        for j in range(n):
            dv = x[i, j] - mean[j]
            spread[j] += dv * dv
    for j in range(n):
        spread[j] = math.sqrt(spread[j] / (n_members - 1))
    return finite


@njit(cache=True, error_model="numpy")
def all_finite(x):
    for i in range(x.shape[0]):
        for j in range(x.shape[1]):
            if not np.isfinite(x[i, j]):
                return False
    return True


@njit(cache=True, inline="always", error_model="numpy")
def abs_max(z):
    """max |z_r| of z (m,) (0 for m = 0)."""
    z_max = 0.0
    for r in range(z.shape[0]):
        z_max = max(z_max, abs(z[r]))
    return z_max


@njit(cache=True, error_model="numpy")
def cov_status(c, lam, z, scale):
    """armlib.analysis._check_innovation_cov for one C (m, m) with eigenvalues lam (ascending)."""
    m = c.shape[0]
    for r in range(m):
        for q in range(m):
            if not np.isfinite(c[r, q]):
                return COV_NOT_FINITE
    if maths.innovation_singular(lam[0], lam[m - 1], abs_max(z), scale):
        return COV_SINGULAR
    return OK


@njit(cache=True, error_model="numpy")
def cov_status_eigvals(c, z, scale):
    """``cov_status`` for one C (m, m) without its eigenvectors (enkf for m > JACOBI_MAX).

    C certainly regular if C - t I is positive definite, t = ``maths.innovation_shift`` (a
    Cholesky factorization, ~2.8 us at m = 40); else ``maths.innovation_singular`` on
    LAPACK's eigenvalues alone (np.linalg.eigvalsh, 39 us at m = 40; eigh took 85 us): the
    decisions are the eigenvalues' (see innovation_shift), only cheaper where C is far from
    singular.
    """
    m = c.shape[0]
    if not all_finite(c):
        return COV_NOT_FINITE
    z_max = abs_max(z)
    c_norm = 0.0
    for r in range(m):
        row = 0.0
        for q in range(m):
            row += abs(c[r, q])
        c_norm = max(c_norm, row)
    shifted = c.copy()
    shift = maths.innovation_shift(c_norm, z_max, scale, m)
    for r in range(m):
        shifted[r, r] -= shift
    if positive_definite(shifted):
        return OK
    lam = np.linalg.eigvalsh(c)
    if maths.innovation_singular(lam[0], lam[m - 1], z_max, scale):
        return COV_SINGULAR
    return OK


@njit(cache=True, error_model="numpy")
def analyse(x, v, z, H, R, sr, exact):
    """One ensemble's analysis in place: x (N, n), v (N, m) perturbations, z (m,).

    sr: the square-root analysis (eqs. 24-34; with ``exact`` C = S^T S + (N - 1) R), else the
    stochastic EnKF (eqs. 11-14). Returns OK, COV_NOT_FINITE or COV_SINGULAR. Above
    m = JACOBI_MAX: ``analyse_products``.
    """
    n_members, n = x.shape
    m = H.shape[0]
    if m > JACOBI_MAX:
        return analyse_products(x, v, z, H, R, sr, exact)
    arm_sized = n == 4 and m == 2
    xbar, sta = np.empty(n), np.empty((m, n))
    sts, c = np.empty((m, m)), np.empty((m, m))
    if arm_sized:
        unrolled.gather42(x, v, H, R, sr, exact, xbar, sta, sts, c)
    else:
        gather(x, v, H, R, sr, exact, xbar, sta, sts, c)
    lam, u, cinv = np.empty(m), np.empty((m, m)), np.empty((m, m))
    sym_eig(c, lam, u)                                                     # eq. 30
    status = cov_status(c, lam, z, (n_members - 1.0) if sr else 1.0)
    if status != OK:
        return status
    sym_inv(c, lam, u, cinv)
    if sr:
        new_mean, tmat = sr_transform(z, H, xbar, sts, sta, lam, u, cinv)
        if arm_sized:
            unrolled.sr_members42(x, H, xbar, new_mean, tmat)
        else:
            sr_members(x, H, xbar, new_mean, tmat)
    else:
        gain = algebra.enkf_gain(sta, cinv, n_members)                     # eq. 13
        if arm_sized:
            unrolled.enkf_members42(x, v, z, H, gain)
        else:
            enkf_members(x, v, z, H, gain)
    return OK


@njit(cache=True, inline="always", error_model="numpy")
def sr_transform(z, H, xbar, sts, sta, lam, u, cinv):
    """The square-root analysis' m x m algebra (armlib.algebra) from C's eigen-decomposition
    (lam, u) and inverse: the analysed mean (n,) (eq. 29) and T = W S^T A (m, n) (eqs. 30-33)."""
    new_mean = algebra.analysed_mean(xbar, cinv, algebra.innovation(z, H, xbar), sta)
    ell, g = algebra.sr_whitened(lam, u, sts)                          # eqs. 31-32
    m = lam.shape[0]
    sig2, u2 = np.empty(m), np.empty((m, m))
    sym_eig(g, sig2, u2)
    return new_mean, algebra.matmul(algebra.sr_weights(ell, sig2, u2), sta)  # eq. 33


@njit(cache=True, error_model="numpy")
def analyse_products(x, v, z, H, R, sr, exact):
    """``analyse`` for m > JACOBI_MAX: the member passes as BLAS products, the m x m algebra
    with BLAS (armlib.algebra's matmul) and LAPACK. enkf: its C's check without eigenvectors
    (``cov_status_eigvals``) and LAPACK's LU inverse (as the numpy path's); enkf_sr: C's
    eigen-decomposition (LAPACK), its inverse from it."""
    n_members, n = x.shape
    m = H.shape[0]
    xbar, c, cinv = np.empty(n), np.empty((m, m)), np.empty((m, m))
    a, s, sts, sta = gather_products(x, v, H, R, sr, exact, xbar, c)
    lam, u = np.empty(m), np.empty((m, m))
    if sr:
        sym_eig(c, lam, u)                                                 # eq. 30
        status = cov_status(c, lam, z, n_members - 1.0)
    else:
        status = cov_status_eigvals(c, z, 1.0)
    if status != OK:
        return status
    if sr:
        sym_inv(c, lam, u, cinv)
        new_mean, tmat = sr_transform(z, H, xbar, sts, sta, lam, u, cinv)
        sr_members_products(x, a, s, new_mean, tmat)
        return OK
    if not lu_inverse(c, cinv):  # an exact zero pivot in a C the test found regular:
        sym_eig(c, lam, u)       # its inverse as before, from the eigen-decomposition
        sym_inv(c, lam, u, cinv)
    enkf_members_products(x, v, z, H, algebra.enkf_gain(sta, cinv, n_members))  # eq. 13
    return OK
