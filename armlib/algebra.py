"""The analyses' m x m algebra, written once for the numpy analyses and the compiled kernels.

Every function here works on "batch-last" arrays: a matrix is (r, q, ...) and a vector (r, ...),
the batch of ensembles (if any) on the trailing axes. numpy (``armlib.filters``) calls them on
arrays with a batch, so ``a[r, q]`` is a whole batch and each line is one vectorized operation;
``armlib.compiled`` compiles these very functions (numba's ``register_jitable``) for one
ensemble, where ``a[r, q]`` is a scalar. The loops run over the m observations and n states
only, never over members, and sum in a fixed order, so both paths do the same arithmetic.

Notation (members in rows, A the (N, n) anomalies, S = A H^T (N, m)): the caller gathers the
mean, S^T S (m, m), S^T A (m, n) and the innovation covariance C; these functions take it from
there. The square-root transform (design.md section 2, errata 2-5): with C = U Lambda U^T and
X2 = Lambda^-1/2 U^T S^T = U2 Sigma V2^T (thin SVD), V2 = X2^T U2 Sigma^-1 on the non-zero
singular values, so

    V2 (I - sqrt(I - Sigma^2)) V2^T = X2^T U2 diag(f(sigma^2)) U2^T X2 = S W S^T,
    W = (U Lambda^-1/2 U2) diag(f(sigma^2)) (U Lambda^-1/2 U2)^T                (m x m),
    f(g) = (1 - sqrt(1 - g)) / g = 1 / (1 + sqrt(1 - g))   (g <= 1;  1 / g for g > 1),

where U2, sigma^2 are the eigenpairs of X2 X2^T = Lambda^-1/2 U^T (S^T S) U Lambda^-1/2 (m x m).
The update is A <- A - S T with T = W S^T A = matmul(W, S^T A): no SVD of an m x N matrix, no
N x N matrix, no cancellation in f, and directions with sigma = 0 drop out as in the SVD form
(X2^T u = 0).
"""

from __future__ import annotations

import numpy as np

__all__ = ["analysed_mean", "enkf_gain", "innovation", "matmul", "shrink_weight", "sr_weights",
           "sr_whitened"]


def matmul(a, b):
    """a @ b (r, j, ...) for a (r, q, ...), b (q, j, ...), summed in order of q."""
    rows, inner, cols = a.shape[0], b.shape[0], b.shape[1]
    out = np.empty((rows, cols) + b.shape[2:])
    for r in range(rows):
        for j in range(cols):
            acc = 0.0
            for q in range(inner):
                acc += a[r, q] * b[q, j]
            out[r, j] = acc
    return out


def innovation(z, H, xbar):
    """d = z - H xbar (eq. 29's innovation). z: (m, ...), H: (m, n), xbar: (n, ...). (m, ...)."""
    m, n = H.shape
    d = np.empty_like(z)
    for r in range(m):
        hx = 0.0
        for j in range(n):
            hx += H[r, j] * xbar[j]
        d[r] = z[r] - hx
    return d


def analysed_mean(xbar, cinv, d, sta):
    """xbar + (C^-1 d)^T S^T A (eq. 29). xbar (n, ...), cinv (m, m, ...), d (m, ...),
    sta (m, n, ...). Returns (n, ...)."""
    m, n = sta.shape[0], sta.shape[1]
    out = np.empty_like(xbar)
    for j in range(n):
        acc = 0.0
        for r in range(m):
            y_r = 0.0
            for q in range(m):
                y_r += cinv[r, q] * d[q]
            acc += y_r * sta[r, j]
        out[j] = xbar[j] + acc
    return out


def enkf_gain(sta, cinv, n_members: int):
    """K = P H^T C^-1 (eq. 13) with P H^T = (S^T A)^T / (N - 1). sta (m, n, ...),
    cinv (m, m, ...). Returns K (n, m, ...)."""
    return matmul(np.swapaxes(sta, 0, 1), cinv) / (n_members - 1)


def sr_whitened(lam, u, sts):
    """L = U Lambda^-1/2 (eq. 30) and G = L^T S^T S L = X2 X2^T (eqs. 31-32, erratum 2).

    lam (m, ...) ascending eigenvalues and u (m, m, ...) eigenvectors (columns) of C;
    sts = S^T S (m, m, ...). Returns (L, G), both (m, m, ...).
    """
    m = lam.shape[0]
    ell = np.empty_like(u)
    for r in range(m):
        for q in range(m):
            ell[r, q] = u[r, q] / np.sqrt(lam[q])
    g = np.empty_like(u)
    for r in range(m):
        for q in range(m):
            acc = 0.0
            for p in range(m):
                for t in range(m):
                    acc += ell[p, r] * sts[p, t] * ell[t, q]
            g[r, q] = acc
    return ell, g


def shrink_weight(g):
    """f(g) = (1 - sqrt(1 - g)) / g without cancellation: 1 / (1 + sqrt(1 - g)); 1 / g for
    g >= 1 (where 1 - g is clipped at 0). Elementwise on scalars or arrays."""
    return 1.0 / np.maximum(g, 1.0 + np.sqrt(np.maximum(1.0 - g, 0.0)))


def sr_weights(ell, sig2, u2):
    """W = (L U2) diag(f(sigma^2)) (L U2)^T (eq. 33 corrected, errata 3-5).

    ell = L (m, m, ...); sig2 (m, ...), u2 (m, m, ...) the eigenpairs of G. Returns W (m, m, ...).
    """
    m = sig2.shape[0]
    lu2 = matmul(ell, u2)
    w = np.empty_like(ell)
    for r in range(m):
        for t in range(m):
            acc = 0.0
            for q in range(m):
                acc += lu2[r, q] * shrink_weight(sig2[q]) * lu2[t, q]
            w[r, t] = acc
    return w
