"""Forward and inverse kinematics of the planar two-link arm, and the hand Jacobian.

    elbow = L1 (cos theta1, sin theta1)
    hand  = elbow + L2 (cos(theta1 + theta2), sin(theta1 + theta2))

Inverse kinematics has two branches: ``elbow="positive"`` (theta2 >= 0, the human arm's flexed
elbow) and ``elbow="negative"``; a hand point outside the annulus |L1 - L2| <= r <= L1 + L2 is
unreachable and raises ``UnreachableError``.
"""

from __future__ import annotations

from typing import Literal

import numpy as np

from armlib.arm import Arm

__all__ = [
    "UnreachableError",
    "forward",
    "hand_acceleration",
    "hand_velocity",
    "inverse",
    "jacobian",
]


class UnreachableError(ValueError):
    """A hand position outside the arm's workspace annulus."""


def forward(arm: Arm, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Elbow and hand positions (m). theta: (..., 2). Returns (elbow, hand), each (..., 2)."""
    t1 = theta[..., 0]
    t12 = t1 + theta[..., 1]
    elbow = arm.L1 * np.stack([np.cos(t1), np.sin(t1)], -1)
    hand = elbow + arm.L2 * np.stack([np.cos(t12), np.sin(t12)], -1)
    return elbow, hand


def inverse(
    arm: Arm, hand: np.ndarray, elbow: Literal["positive", "negative"] = "positive"
) -> np.ndarray:
    """Joint angles that put the hand at ``hand`` (..., 2) m. Returns theta (..., 2) rad.

    Raises UnreachableError if any point lies outside |L1 - L2| <= r <= L1 + L2.
    """
    if elbow not in ("positive", "negative"):
        raise ValueError(f"elbow must be 'positive' or 'negative', got {elbow!r}")
    hand = np.asarray(hand, dtype=float)
    x, y = hand[..., 0], hand[..., 1]
    r2 = x * x + y * y
    lo, hi = abs(arm.L1 - arm.L2), arm.L1 + arm.L2
    r = np.sqrt(r2)
    tol = 1e-12 * hi
    bad = (r < lo - tol) | (r > hi + tol)
    if np.any(bad):
        where = np.argwhere(np.atleast_1d(bad))[0]
        flat = np.ravel_multi_index(where, np.atleast_1d(bad).shape)
        p = np.atleast_2d(hand.reshape(-1, 2))[flat]
        raise UnreachableError(
            f"hand position ({p[0]:.4g}, {p[1]:.4g}) m is at r = {np.hypot(*p):.4g} m, "
            f"outside the reachable annulus [{lo:.4g}, {hi:.4g}] m"
        )
    c2 = np.clip((r2 - arm.L1**2 - arm.L2**2) / (2.0 * arm.L1 * arm.L2), -1.0, 1.0)
    theta2 = np.arccos(c2) * (1.0 if elbow == "positive" else -1.0)
    theta1 = np.arctan2(y, x) - np.arctan2(arm.L2 * np.sin(theta2),
                                           arm.L1 + arm.L2 * np.cos(theta2))
    return np.stack([theta1, theta2], -1)


def jacobian(arm: Arm, theta: np.ndarray) -> np.ndarray:
    """Hand Jacobian d(hand)/d(theta). theta: (..., 2). Returns (..., 2, 2)."""
    t1 = theta[..., 0]
    t12 = t1 + theta[..., 1]
    s1, c1, s12, c12 = np.sin(t1), np.cos(t1), np.sin(t12), np.cos(t12)
    row_x = np.stack([-arm.L1 * s1 - arm.L2 * s12, -arm.L2 * s12], -1)
    row_y = np.stack([arm.L1 * c1 + arm.L2 * c12, arm.L2 * c12], -1)
    return np.stack([row_x, row_y], -2)


def hand_velocity(arm: Arm, theta: np.ndarray, omega: np.ndarray) -> np.ndarray:
    """Hand velocity J(theta) omega (m/s). theta, omega: (..., 2). Returns (..., 2)."""
    return np.einsum("...ij,...j->...i", jacobian(arm, theta), omega)


def hand_acceleration(
    arm: Arm, theta: np.ndarray, omega: np.ndarray, omega_dot: np.ndarray
) -> np.ndarray:
    """Hand acceleration J omega_dot + J_dot omega (m/s^2). Inputs (..., 2). Returns (..., 2)."""
    t1 = theta[..., 0]
    t12 = t1 + theta[..., 1]
    w1, w12 = omega[..., 0], omega[..., 0] + omega[..., 1]
    # J_dot omega: the centripetal terms of both links.
    jdot_w = np.stack(
        [
            -arm.L1 * np.cos(t1) * w1**2 - arm.L2 * np.cos(t12) * w12**2,
            -arm.L1 * np.sin(t1) * w1**2 - arm.L2 * np.sin(t12) * w12**2,
        ],
        -1,
    )
    return hand_velocity(arm, theta, omega_dot) + jdot_w
