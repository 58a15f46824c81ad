"""The planar two-link arm of the paper's section 2: dynamics and the discrete transition (eq. 4).

State ``x = [theta1, theta2, omega1, omega2]`` (rad, rad/s). Every function accepts any leading
batch shape (ensemble members, Monte Carlo seeds, ...) and never loops over it in Python.

    M(theta) omega_dot + C(theta, omega) omega + B omega = tau                          (eq. 1)
    M = [[alpha + 2 beta cos theta2, delta + beta cos theta2], [delta + beta cos theta2, delta]]
    C = [[-beta omega2 sin theta2, -beta (omega1 + omega2) sin theta2], [beta omega1 sin theta2, 0]]
    alpha = I1 + I2 + m1 Lg1^2 + m2 (L1^2 + Lg2^2),  beta = m2 L1 Lg2,  delta = I2 + m2 Lg2^2

The paper's closed form for omega_dot drops a minus sign (design.md, erratum 1); ``omega_dot``
implements the corrected ``M^-1 (tau - C omega - B omega)`` and ``omega_dot_as_printed`` the
paper's version, kept only to demonstrate the erratum.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

__all__ = [
    "Arm",
    "coriolis_matrix",
    "inverse_mass_matrix",
    "kinetic_energy",
    "mass_matrix",
    "omega_dot",
    "omega_dot_as_printed",
    "rk4_step",
    "state_derivative",
]


@dataclass(frozen=True)
class Arm:
    """Physical parameters of the two-link arm (SI units).

    ``I1``, ``I2`` are inertias about each link's centre of mass, ``Lg1``, ``Lg2`` the distances
    from each joint to its link's centre of mass, ``B`` the 2x2 joint viscosity (N m s/rad).
    """

    m1: float
    m2: float
    L1: float
    L2: float
    Lg1: float
    Lg2: float
    I1: float
    I2: float
    B: tuple[tuple[float, float], tuple[float, float]] = field(
        default=((0.05, 0.025), (0.025, 0.05))
    )

    @property
    def alpha(self) -> float:
        """alpha = I1 + I2 + m1 Lg1^2 + m2 (L1^2 + Lg2^2)  (kg m^2, section 2)."""
        return self.I1 + self.I2 + self.m1 * self.Lg1**2 + self.m2 * (self.L1**2 + self.Lg2**2)

    @property
    def beta(self) -> float:
        """beta = m2 L1 Lg2  (kg m^2, section 2)."""
        return self.m2 * self.L1 * self.Lg2

    @property
    def delta(self) -> float:
        """delta = I2 + m2 Lg2^2  (kg m^2, section 2)."""
        return self.I2 + self.m2 * self.Lg2**2

    @property
    def B_matrix(self) -> np.ndarray:
        """The viscosity matrix B as a (2, 2) array."""
        return np.asarray(self.B, dtype=float)


def mass_matrix(arm: Arm, theta2: np.ndarray) -> np.ndarray:
    """M(theta) of eq. 1. theta2: (...,) elbow angle. Returns (..., 2, 2)."""
    c = np.cos(theta2)
    m11 = arm.alpha + 2.0 * arm.beta * c
    m12 = arm.delta + arm.beta * c
    m22 = np.full_like(c, arm.delta)
    return np.stack([np.stack([m11, m12], -1), np.stack([m12, m22], -1)], -2)


def inverse_mass_matrix(arm: Arm, theta2: np.ndarray) -> np.ndarray:
    """M(theta)^-1 in closed form, [[d, -b], [-b, a]] / (a d - b^2). Returns (..., 2, 2)."""
    c = np.cos(theta2)
    a = arm.alpha + 2.0 * arm.beta * c
    b = arm.delta + arm.beta * c
    d = np.full_like(c, arm.delta)
    det = a * d - b * b
    return np.stack([np.stack([d, -b], -1), np.stack([-b, a], -1)], -2) / det[..., None, None]


def coriolis_matrix(arm: Arm, theta2: np.ndarray, omega: np.ndarray) -> np.ndarray:
    """C(theta, omega) of eq. 1. theta2: (...,), omega: (..., 2). Returns (..., 2, 2)."""
    bs = arm.beta * np.sin(theta2)
    w1, w2 = omega[..., 0], omega[..., 1]
    zero = np.zeros_like(bs)
    return np.stack(
        [np.stack([-bs * w2, -bs * (w1 + w2)], -1), np.stack([bs * w1, zero], -1)], -2
    )


def _omega_dot(arm: Arm, theta2, w1, w2, rhs_sign, tau1, tau2):
    """Shared closed form: M^-1 (tau + rhs_sign (C omega + B omega)), all (...,) arrays."""
    c, s = np.cos(theta2), np.sin(theta2)
    a = arm.alpha + 2.0 * arm.beta * c
    b = arm.delta + arm.beta * c
    d = arm.delta
    (b11, b12), (b21, b22) = arm.B
    bs = arm.beta * s
    # C omega + B omega, written out (eqs. 2 and 3).
    h1 = -bs * (2.0 * w1 * w2 + w2 * w2) + b11 * w1 + b12 * w2
    h2 = bs * w1 * w1 + b21 * w1 + b22 * w2
    r1 = tau1 + rhs_sign * h1
    r2 = tau2 + rhs_sign * h2
    inv_det = 1.0 / (a * d - b * b)
    return (d * r1 - b * r2) * inv_det, (a * r2 - b * r1) * inv_det


def omega_dot(
    arm: Arm, theta: np.ndarray, omega: np.ndarray, tau: np.ndarray | None = None
) -> np.ndarray:
    """Joint accelerations ``M^-1 (tau - C omega - B omega)`` (eq. 1 solved, erratum 1 fixed).

    theta, omega: (..., 2); tau: (..., 2) or None for the free arm (eq. 2). Returns (..., 2).
    """
    t1, t2 = (0.0, 0.0) if tau is None else (tau[..., 0], tau[..., 1])
    a1, a2 = _omega_dot(arm, theta[..., 1], omega[..., 0], omega[..., 1], -1.0, t1, t2)
    return np.stack([a1, a2], -1)


def omega_dot_as_printed(arm: Arm, theta: np.ndarray, omega: np.ndarray) -> np.ndarray:
    """The paper's printed ``M^-1 (C omega + B omega)`` with tau = 0 (wrong sign; erratum 1).

    Kept only to demonstrate the erratum: with it the damping pumps energy in.
    """
    a1, a2 = _omega_dot(arm, theta[..., 1], omega[..., 0], omega[..., 1], +1.0, 0.0, 0.0)
    return np.stack([a1, a2], -1)


def state_derivative(arm: Arm, x: np.ndarray, tau: np.ndarray | None = None) -> np.ndarray:
    """d/dt [theta, omega] = [omega, omega_dot]. x: (..., 4); tau: (..., 2) or None. (..., 4)."""
    return np.concatenate([x[..., 2:], omega_dot(arm, x[..., :2], x[..., 2:], tau)], -1)


def kinetic_energy(arm: Arm, x: np.ndarray) -> np.ndarray:
    """Kinetic energy 0.5 omega^T M(theta) omega (J). x: (..., 4). Returns (...,)."""
    omega = x[..., 2:]
    m = mass_matrix(arm, x[..., 1])
    return 0.5 * np.einsum("...i,...ij,...j->...", omega, m, omega)


def rk4_step(
    f: Callable[[np.ndarray, float], np.ndarray], x: np.ndarray, t: float, dt: float
) -> np.ndarray:
    """One classical fourth-order Runge-Kutta step of dx/dt = f(x, t). x: (..., n). (..., n)."""
    k1 = f(x, t)
    k2 = f(x + 0.5 * dt * k1, t + 0.5 * dt)
    k3 = f(x + 0.5 * dt * k2, t + 0.5 * dt)
    k4 = f(x + dt * k3, t + dt)
    return x + (dt / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
