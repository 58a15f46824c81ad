"""Inverse kinematics of an n-link planar chain (armlib.chain): damped least squares.

One iteration, for the hand error e = target - hand(theta) (2,) and the hand Jacobian J (2, n):

    J# = J^T (J J^T + lambda^2 I)^-1,   lambda^2 = |e|^2 / 10 + damping^2  (Levenberg-Marquardt)
    theta <- theta + J# e + (I - J# J) gain (posture - theta)

The damping shrinks with the error, so that the last steps are Gauss-Newton's (quadratic
convergence) and the steps stay bounded near singular postures; the posture term moves the
arm only in the Jacobian's null space (n > 2: redundant arms), pulling it toward ``posture``
without moving the hand (to first order). The chain's workspace is the annulus
max(0, 2 max L - sum L) <= r <= sum L; a target outside it raises armlib.kinematics'
``UnreachableError``, as the two-link ``armlib.kinematics.inverse`` does. For n = 2, started
near one elbow branch, it finds that branch (``armlib.kinematics.inverse``'s numbers).
"""

from __future__ import annotations

import numpy as np

from armlib.chain import Chain, hand_jacobian, joint_positions
from armlib.kinematics import UnreachableError

__all__ = ["NotConvergedError", "inverse", "workspace"]


class NotConvergedError(RuntimeError):
    """Inverse kinematics that did not reach its tolerance within its iterations."""


def workspace(chain: Chain) -> tuple[float, float]:
    """The reachable annulus (r_min, r_max) of the hand (m): r_max = sum L, r_min =
    max(0, 2 max L - sum L) (the longest link folded back on all the others)."""
    total, longest = float(sum(chain.L)), float(max(chain.L))
    return max(0.0, 2.0 * longest - total), total


def inverse(
    chain: Chain,
    target: np.ndarray,
    posture: np.ndarray | None = None,
    *,
    start: np.ndarray | None = None,
    gain: float = 0.5,
    damping: float = 1e-6,
    tol: float = 1e-9,
    max_iter: int = 2000,
    restarts: int = 20,
) -> np.ndarray:
    """Joint angles that put the hand at ``target`` (..., 2) m. Returns theta (..., n) rad.

    posture: (n,) or (..., n) rad, the preferred angles pursued in the null space (None: no
    posture term); start: (n,) or (..., n), the first iterate (None: ``posture``, or every
    joint at 0.5 rad); gain: the posture term's gain per iteration (0 < gain <= 1); damping
    (m): the damping's floor; tol: the hand error (m) and null-space step (rad) to reach;
    max_iter: iterations at most, restarts included; restarts: how many times a member stuck
    far from its target (a local minimum of the hand error, J^T e = 0 at a singular posture)
    may start again from random angles (a fixed seed: the same call gives the same result).
    The angles are not wrapped: they continue from ``start``. Raises UnreachableError for a
    target outside ``workspace(chain)``, NotConvergedError when some target is not reached
    within max_iter (e.g. one on the workspace's boundary).
    """
    n = chain.n
    target = np.asarray(target, dtype=float)
    if target.ndim == 0 or target.shape[-1] != 2:
        raise ValueError(f"target must be (..., 2) (m), got shape {target.shape}")
    if not 0.0 < gain <= 1.0:
        raise ValueError(f"gain must be in (0, 1], got {gain}")
    lo, hi = workspace(chain)
    r = np.hypot(target[..., 0], target[..., 1])
    slack = 1e-12 * hi
    bad = ~((r >= lo - slack) & (r <= hi + slack))
    if np.any(bad):
        p = target.reshape(-1, 2)[int(np.flatnonzero(bad.ravel())[0])]
        raise UnreachableError(
            f"hand position ({p[0]:.4g}, {p[1]:.4g}) m is at r = {np.hypot(*p):.4g} m, "
            f"outside the reachable annulus [{lo:.4g}, {hi:.4g}] m"
        )
    batch = target.shape[:-1]
    if start is None:
        start = np.full(n, 0.5) if posture is None else posture
    theta = np.array(np.broadcast_to(np.asarray(start, dtype=float), batch + (n,)))
    if posture is not None:
        posture = np.broadcast_to(np.asarray(posture, dtype=float), batch + (n,))
    eye = np.eye(n)
    active = np.ones(batch, dtype=bool)
    best, since = np.full(batch, np.inf), np.zeros(batch, dtype=int)
    left = np.full(batch, restarts)
    rng = np.random.default_rng(0)
    for _ in range(max_iter):
        e = target - joint_positions(chain, theta)[..., -1, :]
        J = hand_jacobian(chain, theta)
        lam2 = 0.1 * np.einsum("...i,...i->...", e, e) + damping**2
        JJt = np.einsum("...ik,...jk->...ij", J, J) + lam2[..., None, None] * np.eye(2)
        Jpinv = np.einsum("...ki,...kj->...ij", J, np.linalg.inv(JJt))  # (..., n, 2)
        step = np.einsum("...ij,...j->...i", Jpinv, e)
        if posture is not None:
            project = eye - np.einsum("...ik,...kj->...ij", Jpinv, J)
            step = step + np.einsum("...ij,...j->...i", project, gain * (posture - theta))
            null_done = np.max(np.abs(step - np.einsum("...ij,...j->...i", Jpinv, e)),
                               axis=-1) <= tol
        else:
            null_done = True
        err = np.sqrt(np.einsum("...i,...i->...", e, e))
        active = active & ~((err <= tol) & null_done)
        if not np.any(active):
            return theta
        # a member far from its target that stopped improving starts again elsewhere
        improved = err < 0.99 * best
        best, since = np.where(improved, err, best), np.where(improved, 0, since + 1)
        stuck = active & (since >= 25) & (err > 1e-6 * hi) & (left > 0)
        new = theta + step
        if np.any(stuck):
            new = np.where(stuck[..., None], rng.uniform(-np.pi, np.pi, batch + (n,)), new)
            left, best = left - stuck, np.where(stuck, np.inf, best)
            since = np.where(stuck, 0, since)
        theta = np.where(active[..., None], new, theta)
    e = target - joint_positions(chain, theta)[..., -1, :]
    worst = float(np.max(np.hypot(e[..., 0], e[..., 1])))
    raise NotConvergedError(f"inverse kinematics did not converge in {max_iter} iterations "
                            f"(hand error up to {worst:.3g} m, tol {tol:g} m)")
