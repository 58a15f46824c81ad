"""What an ensemble filter may do to its ensemble after each analysis: multiplicative inflation
and, for the square-root filter, a random mean-preserving rotation.

The paper's filters do neither (both are off by default). Where the ensemble is not much
larger than the state, no ensemble filter works without inflation: the analysis underestimates
its own error, the spread collapses and the filter stops listening to the observations.

- inflation ``rho`` >= 1: the anomalies about the mean are scaled, x_i <- xbar + rho (x_i - xbar)
  (Anderson & Anderson 1999), so the covariance grows by rho^2 and the mean is unchanged;
- rotation: the anomalies are mixed by a random orthogonal N x N matrix Omega with
  Omega 1 = 1, which keeps the mean and the covariance and spreads the square-root filter's
  analysis over the members instead of leaving it in a few (Sakov & Oke 2008, Evensen 2004).

As DAPPER's ``post_process``: x <- xbar + rho Omega A, A the anomalies (N, n) of each ensemble.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence

import numpy as np

__all__ = ["PostAnalysis", "mean_preserving_rotation"]


@functools.cache
def _helmert(n_members: int) -> np.ndarray:
    """V (N - 1, N): the Helmert rows, orthonormal and orthogonal to 1 (scipy's), made once."""
    from scipy.linalg import helmert

    return helmert(n_members)


def _haar(n_members: int, rng: np.random.Generator) -> np.ndarray:
    """A Haar-random orthogonal Q (N - 1, N - 1) (scipy's ortho_group; a random sign for N = 2)."""
    if n_members == 2:
        return np.array([[rng.choice([-1.0, 1.0])]])
    from scipy.stats import ortho_group  # scipy.stats costs a second to import: only when used

    return ortho_group.rvs(n_members - 1, random_state=rng)


def mean_preserving_rotation(n_members: int, rng: np.random.Generator) -> np.ndarray:
    """A random orthogonal Omega (N, N) with Omega 1 = 1, uniformly (Haar) distributed among
    them: Omega = 1 1^T / N + V^T Q V, V (N - 1, N) the Helmert rows (orthonormal and
    orthogonal to 1) and Q a Haar-random orthogonal (N - 1, N - 1)."""
    v = _helmert(n_members)
    return np.full((n_members, n_members), 1.0 / n_members) + v.T @ _haar(n_members, rng) @ v


class PostAnalysis:
    """Inflation and rotation of analysed ensembles (..., N, n), one rotation per batch member.

    ``PostAnalysis(inflation, rotation_rngs)``: ``rotation_rngs`` one Generator per batch
    member (flattened batch order) for the rotations, or None for none. Calling it on an
    analysed ensemble and its spread returns both after the treatment. The rotation is applied
    as V^T (Q (V A)) (the anomalies A sum to zero over the members, so 1 1^T A / N = 0): no
    N x N matrix is formed beyond Q.
    """

    def __init__(self, inflation: float = 1.0,
                 rotation_rngs: Sequence[np.random.Generator] | None = None):
        self.inflation, self.rotation_rngs = float(inflation), rotation_rngs

    def __call__(self, ensemble: np.ndarray, spread: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray]:
        """ensemble (..., N, n), spread (..., n) -> (xbar + rho Omega A, rho spread)."""
        mean = ensemble.mean(axis=-2, keepdims=True)
        anomalies = self.inflation * (ensemble - mean)
        if self.rotation_rngs is not None:
            n_members, n = ensemble.shape[-2:]
            v = _helmert(n_members)
            flat = anomalies.reshape(-1, n_members, n)
            q = np.stack([_haar(n_members, g) for g in self.rotation_rngs])
            anomalies = (v.T @ (q @ (v @ flat))).reshape(anomalies.shape)
        return mean + anomalies, self.inflation * spread
