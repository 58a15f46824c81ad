"""The analyses' m x m algebra, written once for the numpy analyses and the compiled kernels.

Every function here works on "batch-last" arrays: a matrix is (r, q, ...) and a vector (r, ...),
the batch of ensembles (if any) on the trailing axes. The equations are written once, as
products of two primitives, ``matmul`` and ``matvec``, and elementwise operations:

- numpy (``armlib.filters``) calls them on arrays with a batch; each primitive is one
  ``np.einsum`` (array code in C, O(m^3) for an m x m product);
- ``armlib.compiled`` compiles these very functions (numba's ``register_jitable``) for one
  ensemble (``armlib.compiled.jit`` overloads the primitives): ``matvec`` is a loop that sums
  in order; ``matmul`` too where its inner size, m, is at most
  ``armlib.compiled.linalg.JACOBI_MAX`` (8: the arm's m = 2 and the multi-DOF study's sizes,
  where a loop costs no call), and BLAS's dgemm (np.dot) above it (an m x m product took
  0.96 us as loops and 0.38 us by BLAS at m = 16, 14.5 us and 2.9 us at m = 40).

The two paths agree to rounding, not to the bit: einsum and BLAS may sum in another order.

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

__all__ = ["analysed_mean", "enkf_gain", "innovation", "matmul", "matvec", "shrink_weight",
           "sr_weights", "sr_whitened"]


def matmul(a, b):
    """a @ b (r, j, ...) for a (r, q, ...), b (q, j, ...): a matrix product per batch member."""
    return np.einsum("rq...,qj...->rj...", a, b)


def matvec(a, x):
    """a x (r, ...) for a (r, q, ...), x (q, ...): a matrix-vector product per batch member."""
    return np.einsum("rq...,q...->r...", a, x)


def innovation(z, H, xbar):
    """d = z - H xbar (eq. 29's innovation). z: (m, ...), H: (m, n), xbar: (n, ...). (m, ...)."""
    return z - matvec(H, xbar)


def analysed_mean(xbar, cinv, d, sta):
    """xbar + (C^-1 d)^T S^T A (eq. 29). xbar (n, ...), cinv (m, m, ...), d (m, ...),
    sta (m, n, ...). Returns (n, ...)."""
    return xbar + matvec(np.swapaxes(sta, 0, 1), matvec(cinv, d))


def enkf_gain(sta, cinv, n_members: int):
    """K = P H^T C^-1 (eq. 13) with P H^T = (S^T A)^T / (N - 1). sta (m, n, ...),
    cinv (m, m, ...). Returns K (n, m, ...)."""
    return matmul(np.swapaxes(sta, 0, 1), cinv) / (n_members - 1)


def sr_whitened(lam, u, sts):
    """L = U Lambda^-1/2 (eq. 30) and G = L^T S^T S L = X2 X2^T (eqs. 31-32, erratum 2).

    lam (m, ...) ascending eigenvalues and u (m, m, ...) eigenvectors (columns) of C;
    sts = S^T S (m, m, ...). Returns (L, G), both (m, m, ...); two m x m products.
    """
    ell = u / np.sqrt(lam)[None]
    return ell, matmul(np.swapaxes(ell, 0, 1), matmul(sts, ell))


def shrink_weight(g):
    """f(g) = (1 - sqrt(1 - g)) / g without cancellation: 1 / (1 + sqrt(1 - g)); 1 / g for
    g >= 1 (where 1 - g is clipped at 0). Elementwise on scalars or arrays."""
    return 1.0 / np.maximum(g, 1.0 + np.sqrt(np.maximum(1.0 - g, 0.0)))


def sr_weights(ell, sig2, u2):
    """W = (L U2) diag(f(sigma^2)) (L U2)^T (eq. 33 corrected, errata 3-5).

    ell = L (m, m, ...); sig2 (m, ...), u2 (m, m, ...) the eigenpairs of G. Returns W (m, m, ...).
    """
    lu2 = matmul(ell, u2)
    return matmul(lu2 * shrink_weight(sig2)[None], np.swapaxes(lu2, 0, 1))
