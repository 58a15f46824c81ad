"""The kernels' m x m symmetric linear algebra, and the BLAS operand they hand to np.dot.

Up to ``JACOBI_MAX`` (8: the arm's m = 2, the multi-DOF study's sizes) everything is loops and
closed forms (no call overhead); above it LAPACK and BLAS, through numba's numpy.linalg and
np.dot (times below in a kernel, N = 40 members, this machine):

- ``sym_eig``: eigenvalues ascending and eigenvectors, closed form for m = 1, 2 (LAPACK's
  dlaev2, stably), cyclic Jacobi rotations up to JACOBI_MAX (at m = 4 a tenth of LAPACK's
  time), LAPACK's ``syevd`` (numpy.linalg.eigh) above it (Jacobi is O(m^3) a sweep and needs
  several: at m = 40 it took 2.2 ms; eigh 85 us, 15 us at m = 16);
- ``sym_inv``: the inverse from the eigen-decomposition, U Lambda^-1 U^T: closed form for
  m <= 2, loops up to JACOBI_MAX, one dgemm above (enkf_sr, which has the decomposition);
- ``lu_inverse``: LAPACK's LU inverse (numpy.linalg.inv, as the numpy path inverts C: 12 us at
  m = 40, 2.1 us at m = 16): enkf's C^-1 above JACOBI_MAX, which needs no eigenvectors;
- ``positive_definite``: whether LAPACK's Cholesky factorization completes (2.8 us at m = 40,
  0.4 us at m = 16): enkf's singularity test's shortcut above JACOBI_MAX
  (``armlib.analysis.innovation_shift``; the eigenvalues alone, eigvalsh, took 39 us and
  7.2 us);
- ``contiguous``: an array as np.dot takes it without a copy or a warning.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numba.extending import overload

from armlib.compiled import _cache  # noqa: F401  (the maths-aware cache locator)

__all__ = ["JACOBI_MAX", "contiguous", "lu_inverse", "positive_definite", "sym_eig", "sym_inv"]

#: The largest m of the kernels' loop forms: up to it the eigen-decomposition is done by
#: Jacobi rotations and the m x m products and member passes are scalar loops; above it by
#: LAPACK and BLAS.
JACOBI_MAX = 8


def contiguous(a: np.ndarray) -> np.ndarray:
    """a as BLAS takes it in a kernel (numba's np.dot): itself if its type is C- or
    F-contiguous; an 'A'-layout array itself if it is C-contiguous at run time, else a C
    copy (a kernel's arguments and views are 'A': np.dot would copy them with a warning)."""
    return np.ascontiguousarray(a)


@overload(contiguous, inline="always")
def _contiguous(a):
    if a.layout in "CF":
        return lambda a: a
    return lambda a: np.ascontiguousarray(a)


@njit(cache=True, error_model="numpy")
def _eig2(a, b, d):
    """Eigen-decomposition of the symmetric [[a, b], [b, d]] (LAPACK's dlaev2, stably).

    Returns (rt1, rt2, cs, sn): rt1 the eigenvalue of larger absolute value, (cs, sn) its unit
    eigenvector; (-sn, cs) is rt2's.
    """
    sm = a + d
    df = a - d
    adf = abs(df)
    tb = b + b
    ab = abs(tb)
    if abs(a) > abs(d):
        acmx, acmn = a, d
    else:
        acmx, acmn = d, a
    if adf > ab:
        rt = adf * math.sqrt(1.0 + (ab / adf) ** 2)
    elif adf < ab:
        rt = ab * math.sqrt(1.0 + (adf / ab) ** 2)
    else:
        rt = ab * math.sqrt(2.0)
    if sm < 0.0:
        rt1 = 0.5 * (sm - rt)
        sgn1 = -1
        rt2 = (acmx / rt1) * acmn - (b / rt1) * b
    elif sm > 0.0:
        rt1 = 0.5 * (sm + rt)
        sgn1 = 1
        rt2 = (acmx / rt1) * acmn - (b / rt1) * b
    else:
        rt1 = 0.5 * rt
        rt2 = -0.5 * rt
        sgn1 = 1
    if df >= 0.0:
        cs = df + rt
        sgn2 = 1
    else:
        cs = df - rt
        sgn2 = -1
    if abs(cs) > ab:
        ct = -tb / cs
        sn1 = 1.0 / math.sqrt(1.0 + ct * ct)
        cs1 = ct * sn1
    elif ab == 0.0:
        cs1, sn1 = 1.0, 0.0
    else:
        tn = -cs / tb
        cs1 = 1.0 / math.sqrt(1.0 + tn * tn)
        sn1 = tn * cs1
    if sgn1 == sgn2:
        cs1, sn1 = -sn1, cs1
    return rt1, rt2, cs1, sn1


@njit(cache=True, error_model="numpy")
def _jacobi_eig(c, lam, u):
    """Cyclic Jacobi eigen-decomposition of a small symmetric c (m, m): lam (m,), u (m, m).

    Unsorted. Converges quadratically; at most 50 sweeps (a NaN input ends there).
    """
    m = c.shape[0]
    a = c.copy()
    for p in range(m):
        for q in range(m):
            u[p, q] = 1.0 if p == q else 0.0
    for _ in range(50):
        off, diag = 0.0, 0.0
        for p in range(m):
            diag += a[p, p] * a[p, p]
            for q in range(p + 1, m):
                off += a[p, q] * a[p, q]
        if off <= 1e-36 * diag or off == 0.0:
            break
        for p in range(m - 1):
            for q in range(p + 1, m):
                apq = a[p, q]
                if apq == 0.0:
                    continue
                theta = (a[q, q] - a[p, p]) / (2.0 * apq)
                t = 1.0 / (abs(theta) + math.sqrt(1.0 + theta * theta))
                if theta < 0.0:
                    t = -t
                cs = 1.0 / math.sqrt(1.0 + t * t)
                sn = t * cs
                for r in range(m):  # a <- a J
                    arp, arq = a[r, p], a[r, q]
                    a[r, p] = cs * arp - sn * arq
                    a[r, q] = sn * arp + cs * arq
                for r in range(m):  # a <- J^T a
                    apr, aqr = a[p, r], a[q, r]
                    a[p, r] = cs * apr - sn * aqr
                    a[q, r] = sn * apr + cs * aqr
                a[p, q] = 0.0
                a[q, p] = 0.0
                for r in range(m):  # u <- u J
                    urp, urq = u[r, p], u[r, q]
                    u[r, p] = cs * urp - sn * urq
                    u[r, q] = sn * urp + cs * urq
    for p in range(m):
        lam[p] = a[p, p]


@njit(cache=True, error_model="numpy")
def sym_eig(c, lam, u):
    """Eigenvalues lam (m,) ascending and eigenvectors u (m, m) (columns) of a symmetric c.

    Closed form for m = 1, 2; Jacobi rotations up to JACOBI_MAX; LAPACK above (a c that is
    not finite gives NaN, as the other forms do, instead of LAPACK's error).
    """
    m = c.shape[0]
    if m == 1:
        lam[0] = c[0, 0]
        u[0, 0] = 1.0
    elif m == 2:
        rt1, rt2, cs, sn = _eig2(c[0, 0], 0.5 * (c[0, 1] + c[1, 0]), c[1, 1])
        if rt1 >= rt2:  # columns: (-sn, cs) for rt2, (cs, sn) for rt1
            lam[0], lam[1] = rt2, rt1
            u[0, 0], u[1, 0], u[0, 1], u[1, 1] = -sn, cs, cs, sn
        else:
            lam[0], lam[1] = rt1, rt2
            u[0, 0], u[1, 0], u[0, 1], u[1, 1] = cs, sn, -sn, cs
    elif m > JACOBI_MAX:
        if np.all(np.isfinite(c)):
            w, v = np.linalg.eigh(np.ascontiguousarray(c))
            lam[:] = w
            u[:, :] = v
        else:
            lam[:] = np.nan
            u[:, :] = np.nan
    else:
        _jacobi_eig(c, lam, u)
        for p in range(1, m):  # insertion sort, ascending, with the columns
            q = p
            while q > 0 and lam[q - 1] > lam[q]:
                lam[q - 1], lam[q] = lam[q], lam[q - 1]
                for r in range(m):
                    u[r, q - 1], u[r, q] = u[r, q], u[r, q - 1]
                q -= 1


@njit(cache=True, error_model="numpy")
def sym_inv(c, lam, u, out):
    """out = c^-1 (m, m) for a symmetric c with eigen-decomposition (lam (m,), u (m, m)):
    closed form for m <= 2, U Lambda^-1 U^T by loops up to JACOBI_MAX, by BLAS above."""
    m = c.shape[0]
    if m > JACOBI_MAX:
        out[:, :] = np.dot(contiguous(u) / lam, contiguous(u).T)
    elif m == 1:
        out[0, 0] = 1.0 / c[0, 0]
    elif m == 2:
        b = 0.5 * (c[0, 1] + c[1, 0])
        inv_det = 1.0 / (c[0, 0] * c[1, 1] - b * b)
        out[0, 0] = c[1, 1] * inv_det
        out[1, 1] = c[0, 0] * inv_det
        out[0, 1] = -b * inv_det
        out[1, 0] = out[0, 1]
    else:
        for r in range(m):
            for q in range(m):
                acc = 0.0
                for t in range(m):
                    acc += u[r, t] * u[q, t] / lam[t]
                out[r, q] = acc


@njit(cache=True, error_model="numpy")
def positive_definite(c):
    """Whether LAPACK's Cholesky factorization (potrf) of a symmetric c (m, m) completes."""
    try:
        np.linalg.cholesky(c)
    except Exception:  # noqa: BLE001 (numba's LinAlgError: not positive definite)
        return False
    return True


@njit(cache=True, error_model="numpy")
def lu_inverse(c, out):
    """out = c^-1 (m, m) by LAPACK's LU (getrf, getri: numpy.linalg.inv, as the numpy path
    inverts C). False, out untouched, where the factorization meets an exactly zero pivot."""
    try:
        inv = np.linalg.inv(c)
    except Exception:  # noqa: BLE001 (numba's LinAlgError: singular to machine precision)
        return False
    out[:, :] = inv
    return True
