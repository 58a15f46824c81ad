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

The transition (eq. 4), one classical RK4 step: ``rk4_arm_scalar`` in scalar form, the only
copy of its maths (numpy runs it on arrays of components, armlib.compiled compiles it on one
member's scalars); ``rk4_arm``, the vectorized numpy step of states (..., 4); ``ArmTransition``,
the ``f(x, k)`` the filters call (the stage torques of step k, an RK4 of choice).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

__all__ = [
    "STATE_NAMES",
    "Arm",
    "ArmRK4",
    "ArmTransition",
    "accelerations",
    "arm_constants",
    "arm_derivative",
    "coriolis_matrix",
    "inverse_mass_matrix",
    "kinetic_energy",
    "mass_matrix",
    "omega_dot",
    "omega_dot_as_printed",
    "numpy_sincos",
    "rk4_arm",
    "rk4_arm_scalar",
    "rk4_step",
    "stage_torques",
    "state_derivative",
]

#: The arm's state x = (theta1, theta2, omega1, omega2) (rad, rad, rad/s, rad/s): its
#: components' names, in state-vector order, wherever they are named.
STATE_NAMES: tuple[str, str, str, str] = ("theta1", "theta2", "omega1", "omega2")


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


#: The arm's constants in the order the scalar-form functions take them (see arm_constants).
ArmConstants = tuple[float, float, float, float, float, float, float]
#: Stage torques of one RK4 step: (tau1, tau2) at t, t + dt/2 and t + dt.
StageTorques = tuple[tuple[float, float], tuple[float, float], tuple[float, float]]
#: theta -> (sin theta, cos theta), elementwise: numpy's on arrays, a compiled one on scalars.
SinCos = Callable[[Any], tuple[Any, Any]]


def arm_constants(arm: Arm) -> ArmConstants:
    """(alpha, beta, delta, B11, B12, B21, B22), the constants of ``accelerations``."""
    (b11, b12), (b21, b22) = arm.B
    return (arm.alpha, arm.beta, arm.delta, b11, b12, b21, b22)


def accelerations(s, c, w1, w2, tau1, tau2, p: ArmConstants, sign: float = -1.0):
    """omega_dot = M^-1 (tau + sign (C omega + B omega)) in scalar form (eq. 1 solved).

    s, c: sin and cos of theta2; w1, w2: omega; tau1, tau2: torque; all scalars or arrays of
    one shape (...,). p: arm_constants. sign -1 is the corrected eq. 1 (erratum 1), +1 the
    paper's printed form. Pure arithmetic: numpy runs it on arrays, armlib.compiled compiles
    this very function for its kernels. Returns (omega1_dot, omega2_dot).
    """
    alpha, beta, delta, b11, b12, b21, b22 = p
    a = alpha + 2.0 * beta * c
    b = delta + beta * c
    bs = beta * s
    # C omega + B omega, written out (eqs. 2 and 3).
    h1 = -bs * (2.0 * w1 * w2 + w2 * w2) + b11 * w1 + b12 * w2
    h2 = bs * w1 * w1 + b21 * w1 + b22 * w2
    r1 = tau1 + sign * h1
    r2 = tau2 + sign * h2
    inv_det = 1.0 / (a * delta - b * b)
    return (delta * r1 - b * r2) * inv_det, (a * r2 - b * r1) * inv_det


def numpy_sincos(theta):
    """(np.sin(theta), np.cos(theta)): the SinCos of the numpy path."""
    return np.sin(theta), np.cos(theta)


def arm_derivative(th2, w1, w2, tau, p: ArmConstants, sincos: SinCos):
    """d/dt (theta1, theta2, omega1, omega2) in scalar form; tau = (tau1, tau2). Eqs. 1-3."""
    s, c = sincos(th2)
    a1, a2 = accelerations(s, c, w1, w2, tau[0], tau[1], p)
    return w1, w2, a1, a2


def rk4_arm_scalar(x, dt: float, tau: StageTorques, p: ArmConstants, sincos: SinCos):
    """One classical RK4 step of the arm (f of eq. 4) in scalar form, the only copy of it.

    x = (theta1, theta2, omega1, omega2), scalars or arrays (...,); tau: the stage torques
    (zeros for the free arm, eq. 2); p: arm_constants; sincos: see SinCos. Used by numpy on
    arrays of components (``rk4_arm``) and compiled on one member's scalars. Returns the
    4-tuple of the new state's components.
    """
    th1, th2, w1, w2 = x
    half = 0.5 * dt
    k1 = arm_derivative(th2, w1, w2, tau[0], p, sincos)
    k2 = arm_derivative(th2 + half * k1[1], w1 + half * k1[2], w2 + half * k1[3], tau[1], p,
                        sincos)
    k3 = arm_derivative(th2 + half * k2[1], w1 + half * k2[2], w2 + half * k2[3], tau[1], p,
                        sincos)
    k4 = arm_derivative(th2 + dt * k3[1], w1 + dt * k3[2], w2 + dt * k3[3], tau[2], p, sincos)
    sixth = dt / 6.0
    return (th1 + sixth * (k1[0] + 2.0 * k2[0] + 2.0 * k3[0] + k4[0]),
            th2 + sixth * (k1[1] + 2.0 * k2[1] + 2.0 * k3[1] + k4[1]),
            w1 + sixth * (k1[2] + 2.0 * k2[2] + 2.0 * k3[2] + k4[2]),
            w2 + sixth * (k1[3] + 2.0 * k2[3] + 2.0 * k3[3] + k4[3]))


def stage_torques(tau: np.ndarray | None) -> StageTorques:
    """A (3, 2) array of stage torques (or None: tau = 0) as the StageTorques tuple."""
    if tau is None:
        return ((0.0, 0.0), (0.0, 0.0), (0.0, 0.0))
    tau = np.asarray(tau, dtype=float)
    if tau.shape != (3, 2):
        raise ValueError(f"tau must be (3, 2) (the RK4 stage torques), got {tau.shape}")
    return tuple((float(t1), float(t2)) for t1, t2 in tau)


def rk4_arm(x: np.ndarray, arm: Arm, dt: float, tau: np.ndarray | None = None) -> np.ndarray:
    """One RK4 step of the arm for states x (..., 4), numpy; tau (3, 2) stage torques or None.

    ``rk4_arm_scalar`` on the arrays of components, vectorized over the batch. Returns a new
    (..., 4) array, complex for a complex x (so that complex-step derivatives of the transition
    work).
    """
    x = np.asarray(x, dtype=complex if np.iscomplexobj(x) else float)
    if x.shape[-1:] != (4,):
        raise ValueError(f"the arm's state is (..., 4), got {x.shape}")
    out = rk4_arm_scalar(tuple(np.moveaxis(x, -1, 0)), float(dt), stage_torques(tau),
                         arm_constants(arm), numpy_sincos)
    return np.stack(out, -1)


#: The arm's RK4 over a batch: ``rk4(x (..., 4), arm, dt, tau (3, 2) or None) -> (..., 4)``:
#: ``rk4_arm`` (numpy) or armlib.compiled's ``rk4_arm`` (the same numbers to ~1e-16).
ArmRK4 = Callable[..., np.ndarray]


@dataclass(frozen=True, eq=False)
class ArmTransition:
    """f of eq. 4: one RK4 step of the arm, x_k -> x_{k+1}, for any batch (..., 4).

    Called as ``transition(x, k)``; k selects the stage torques (3, 2) of step k in
    tau_stages (steps, 3, 2) (None means tau = 0); ``transition(x, k, tau=...)`` takes the
    step's stage torques (3, 2) given instead (the torque applied over that one interval, as
    ``armlib.online.Estimator.step`` has it). rk4: the RK4 that evaluates it (``rk4_arm``,
    numpy, by default; ``scenario.simulate(backend=...)`` chooses it by name).
    ``filters.assimilate(..., backend="numba")`` fuses any ArmTransition into its compiled
    step, whatever its rk4.
    """

    arm: Arm
    dt: float
    tau_stages: np.ndarray | None = None
    rk4: ArmRK4 = rk4_arm

    def __call__(self, x: np.ndarray, k: int, tau: np.ndarray | None = None) -> np.ndarray:
        """x (..., 4) at step k -> (..., 4) at step k + 1; tau: (3, 2) stage torques of this
        step instead of tau_stages[k], or None."""
        if tau is None and self.tau_stages is not None:
            tau = self.tau_stages[k]
        return self.rk4(x, self.arm, self.dt, tau)


def omega_dot(
    arm: Arm, theta: np.ndarray, omega: np.ndarray, tau: np.ndarray | None = None
) -> np.ndarray:
    """Joint accelerations ``M^-1 (tau - C omega - B omega)`` (eq. 1 solved, erratum 1 fixed).

    theta, omega: (..., 2); tau: (..., 2) or None for the free arm (eq. 2). Returns (..., 2).
    """
    t1, t2 = (0.0, 0.0) if tau is None else (tau[..., 0], tau[..., 1])
    s, c = numpy_sincos(theta[..., 1])
    a1, a2 = accelerations(s, c, omega[..., 0], omega[..., 1], t1, t2, arm_constants(arm))
    return np.stack([a1, a2], -1)


def omega_dot_as_printed(arm: Arm, theta: np.ndarray, omega: np.ndarray) -> np.ndarray:
    """The paper's printed ``M^-1 (C omega + B omega)`` with tau = 0 (wrong sign; erratum 1).

    theta, omega: (..., 2). Returns (..., 2). Kept only to demonstrate the erratum: with it the
    damping pumps energy in.
    """
    s, c = numpy_sincos(theta[..., 1])
    a1, a2 = accelerations(s, c, omega[..., 0], omega[..., 1], 0.0, 0.0, arm_constants(arm),
                           +1.0)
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
    """One classical fourth-order Runge-Kutta step of any dx/dt = f(x, t). x: (..., n). (..., n).

    General ODEs only (the report's erratum demonstration integrates the printed omega_dot with
    it); the arm's transition is ``ArmTransition`` (``rk4_arm``).
    """
    k1 = f(x, t)
    k2 = f(x + 0.5 * dt * k1, t + 0.5 * dt)
    k3 = f(x + 0.5 * dt * k2, t + 0.5 * dt)
    k4 = f(x + dt * k3, t + dt)
    return x + (dt / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
