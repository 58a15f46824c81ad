"""The loop closed on an estimator: a computed-torque controller fed by each velocity estimate.

The plant is the simulated arm with process noise (eq. 4, the torque held over each step); the
controller tracks the reach scenario's planned joint motion (``scenario.joint_plan``) with the
computed torque

    tau_k = M(z_k) (omega_dot_d + Kp (theta_d - z_k) + Kd (omega_d - omega_hat_k))
            + C(z_k, omega_hat_k) omega_hat_k + B omega_hat_k,

M, C, B those of the controller's model of the arm (eq. 1), which may differ from the plant's
(a real exoskeleton never knows its patient's arm exactly). The angle fed back is the measured
one, z_k (eq. 5), for every estimator alike, so that the loops differ only in the velocity
omega_hat_k: the truth (the ideal), an online estimator of the registry
(``online.Estimator``: EnKF, EnKF-SR, UKF, EKF, the no-filter derivative), or a plain finite
difference of the measured angles. Each step: tau_k from (z_k, omega_hat_k); the plant moves to
x_{k+1} = f(x_k, tau_k) + w_k; z_{k+1} = H x_{k+1} + v_{k+1}; the estimator takes (z_{k+1},
tau_k) and gives omega_hat_{k+1}.

Common random numbers: a seed's process and measurement noise come from its truth Generator
(``experiment.generators``), drawn before the loop, the same for every estimator; the filter's
Generator goes to the estimator. A loop whose joint error passes ``bound`` (or that turns
non-finite, or whose filter fails) has diverged: it stops there and its scores are NaN.

``closed_loop`` runs a batch of seeds (the plant and the controller vectorized over them, a
Python loop over time and over the seeds' estimators, never over members); ``scores`` gives
the tracking and effort metrics; ``largest_stable_kd`` bisects the derivative gain.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from armlib import kinematics, metrics
from armlib.analysis import FilterError
from armlib.arm import Arm, ArmTransition, arm_constants, numpy_sincos, rk4_arm_scalar
from armlib.online import Estimator
from armlib.scenario import Noise, inverse_dynamics, joint_plan, truth_noise

__all__ = ["DIVERGED_BOUND", "EstimatedVelocity", "FiniteDifference", "Gains", "Loop", "Plan",
           "TrueVelocity", "VelocitySource", "closed_loop", "computed_torque",
           "largest_stable_kd", "plant_step", "reach_plan", "scores"]

#: A loop has diverged once a joint's tracking error passes this (rad).
DIVERGED_BOUND = 0.5


@dataclass(frozen=True)
class Gains:
    """The PD gains of the computed torque: kp (2,) 1/s^2, kd (2,) 1/s (per joint)."""

    kp: np.ndarray
    kd: np.ndarray

    def __post_init__(self):
        for name in ("kp", "kd"):
            value = np.asarray(getattr(self, name), dtype=float)
            if value.shape != (2,) or not np.all(np.isfinite(value)) or np.any(value < 0):
                raise ValueError(f"gains {name} must be two finite numbers >= 0, got "
                                 f"{value.tolist()}")
            object.__setattr__(self, name, value)

    def with_kd(self, kd: float | np.ndarray) -> Gains:
        """These gains with kd replaced (a number: both joints)."""
        return Gains(self.kp, np.broadcast_to(np.asarray(kd, dtype=float), (2,)).copy())


@dataclass(frozen=True, eq=False)
class Plan:
    """The planned motion at the step times t_k = k dt, k = 0..T: theta, omega, omega_dot
    (T + 1, 2) (rad, rad/s, rad/s^2) and the hand (T + 1, 2) m."""

    dt: float
    theta: np.ndarray
    omega: np.ndarray
    omega_dot: np.ndarray
    hand: np.ndarray

    @property
    def steps(self) -> int:
        """T, the number of control steps."""
        return self.theta.shape[0] - 1

    @property
    def x0(self) -> np.ndarray:
        """The planned start (4,): theta, omega at t = 0."""
        return np.concatenate([self.theta[0], self.omega[0]])


def reach_plan(arm: Arm, theta0: Sequence[float], targets: Sequence[Sequence[float]],
               move_time: float, hold_time: float, dt: float, duration: float) -> Plan:
    """The reach scenario's planned joint motion (``scenario.joint_plan``) at the T + 1 step
    times of ``duration`` s."""
    steps = int(round(duration / dt))
    theta, omega, omega_dot, hand = joint_plan(arm, theta0, targets, move_time, hold_time,
                                               np.arange(steps + 1) * dt)
    return Plan(float(dt), theta, omega, omega_dot, hand)


def computed_torque(model: Arm, gains: Gains, theta_d: np.ndarray, omega_d: np.ndarray,
                    omega_dot_d: np.ndarray, theta: np.ndarray, omega: np.ndarray
                    ) -> np.ndarray:
    """The computed torque (module docstring) (..., 2) N m: the plan's theta_d, omega_d,
    omega_dot_d (2,) or (..., 2) at this step, the fed-back theta, omega (..., 2), the
    controller's arm ``model``."""
    reference = omega_dot_d + gains.kp * (theta_d - theta) + gains.kd * (omega_d - omega)
    return inverse_dynamics(model, theta, omega, reference)


class VelocitySource(Protocol):
    """Where the loop's velocity comes from: ``start`` gives omega_hat_0 (S, 2) from z_0
    (S, m), the true x_0 (S, 4) and the filters' Generators (S,); ``step`` gives
    omega_hat_{k+1} (S, 2) from z_{k+1} (S, m), the torque tau_k (S, 2) held over the step
    and the true x_{k+1} (S, 4). A seed whose estimate fails gives NaN."""

    name: str

    def start(self, z0: np.ndarray, x0: np.ndarray, rngs: Sequence[np.random.Generator]
              ) -> np.ndarray: ...

    def step(self, z: np.ndarray, tau: np.ndarray, x: np.ndarray) -> np.ndarray: ...


class TrueVelocity:
    """The ideal: the plant's own velocity."""

    name = "truth"

    def start(self, z0, x0, rngs):
        return x0[:, 2:].copy()

    def step(self, z, tau, x):
        return x[:, 2:].copy()


class FiniteDifference:
    """(z_{k+1} - z_k) / dt of the measured angles (0 at the start: no earlier measurement)."""

    name = "finite difference"

    def __init__(self, dt: float):
        self.dt = float(dt)

    def start(self, z0, x0, rngs):
        self.previous = np.array(z0, dtype=float)
        return np.zeros_like(self.previous)

    def step(self, z, tau, x):
        out = (z - self.previous) / self.dt
        self.previous = np.array(z, dtype=float)
        return out


class EstimatedVelocity:
    """An online estimator of the registry per seed (``online.Estimator``, its first guess
    from z_0 as in ``experiment.run``), on the controller's model of the arm; its analysis
    mean's velocities. A FilterError ends that seed's estimates (NaN from then on).
    exact_obs_cov: EnKF-SR's innovation covariance (N-1) R instead of the sampled one."""

    def __init__(self, method: str, n_members: int, model: Arm, noise: Noise, dt: float, *,
                 backend: str = "numpy", label: str | None = None, exact_obs_cov: bool = False):
        self.method, self.n_members, self.noise = method, n_members, noise
        self.transition = ArmTransition(model, float(dt))
        self.backend, self.exact_obs_cov = backend, exact_obs_cov
        self.name = label or f"{method}-{n_members}"

    def start(self, z0, x0, rngs):
        self.estimators = [Estimator(self.method, self.transition, self.noise, self.n_members,
                                     g, z, backend=self.backend,
                                     exact_obs_cov=self.exact_obs_cov)
                           for z, g in zip(z0, rngs, strict=True)]
        self.failed = np.zeros(len(rngs), dtype=bool)
        guess = np.stack([e.ensemble.mean(0) if e.ensemble is not None
                          else np.linalg.pinv(self.noise.H) @ z
                          for e, z in zip(self.estimators, z0, strict=True)])
        return guess[:, 2:]

    def step(self, z, tau, x):
        out = np.full((len(self.estimators), 2), np.nan)
        for s, est in enumerate(self.estimators):  # a loop over seeds, never over members
            if self.failed[s] or not (np.all(np.isfinite(z[s])) and np.all(np.isfinite(tau[s]))):
                continue  # a seed that failed or diverged (the loop stops it)
            try:
                out[s] = est.step(z[s], tau[s]).mean[2:]
            except FilterError:
                self.failed[s] = True
        return out


@dataclass(frozen=True, eq=False)
class Loop:
    """A closed-loop batch: x (S, T + 1, 4) the plant, z (S, T + 1, m), omega_hat (S, T + 1, 2),
    tau (S, T, 2) the applied torque, diverged (S,) bool and the step it happened (-1: never);
    after a divergence a seed's arrays hold NaN."""

    plan: Plan
    x: np.ndarray
    z: np.ndarray
    omega_hat: np.ndarray
    tau: np.ndarray
    diverged: np.ndarray
    diverged_at: np.ndarray


def plant_step(x: np.ndarray, arm: Arm, dt: float, tau: np.ndarray) -> np.ndarray:
    """One RK4 step (eq. 4, ``arm.rk4_arm_scalar``) of states x (S, 4) under torques tau (S, 2),
    each seed its own, held over the step. Returns (S, 4)."""
    held = (tau[:, 0], tau[:, 1])
    out = rk4_arm_scalar(tuple(x.T), float(dt), (held, held, held), arm_constants(arm),
                         numpy_sincos)
    return np.stack(out, -1)


def closed_loop(plant: Arm, plan: Plan, gains: Gains, noise: Noise, source: VelocitySource,
                truth_rngs: Sequence[np.random.Generator],
                filter_rngs: Sequence[np.random.Generator], *, model: Arm | None = None,
                bound: float = DIVERGED_BOUND) -> Loop:
    """The loop of the module docstring for S seeds (one truth and one filter Generator each).

    plant: the simulated arm; model: the controller's arm (None: the plant's); noise: Q and R
    of the plant (the estimators use the same) and H, which must measure the two angles.
    Returns the Loop.
    """
    H = np.asarray(noise.H, dtype=float)
    if H.shape != (2, 4) or not np.array_equal(H, np.eye(2, 4)):
        raise ValueError("the closed loop feeds back the measured angles: noise.H must be "
                         f"eye(2, 4), got {H.tolist()}")
    model = plant if model is None else model
    count, steps = len(truth_rngs), plan.steps
    w, v = truth_noise(noise, truth_rngs, steps)
    x = np.full((count, steps + 1, 4), np.nan)
    z = np.full((count, steps + 1, 2), np.nan)
    omega_hat = np.full((count, steps + 1, 2), np.nan)
    tau = np.full((count, steps, 2), np.nan)
    x[:, 0] = plan.x0
    z[:, 0] = x[:, 0] @ H.T + v[:, 0]
    omega_hat[:, 0] = source.start(z[:, 0], x[:, 0], list(filter_rngs))
    diverged_at = np.full(count, -1)
    live = np.ones(count, dtype=bool)
    for k in range(steps):  # a loop over time; seeds vectorized (their estimators: a loop)
        with np.errstate(all="ignore"):  # a diverging seed may overflow: it is stopped below
            tau[:, k] = computed_torque(model, gains, plan.theta[k], plan.omega[k],
                                        plan.omega_dot[k], z[:, k], omega_hat[:, k])
            x[:, k + 1] = plant_step(x[:, k], plant, plan.dt, tau[:, k]) + w[:, k]
            z[:, k + 1] = x[:, k + 1] @ H.T + v[:, k + 1]
            error = np.abs(x[:, k + 1, :2] - plan.theta[k + 1]).max(-1)
        omega_hat[:, k + 1] = source.step(z[:, k + 1], tau[:, k], x[:, k + 1])
        bad = live & ~(np.isfinite(omega_hat[:, k + 1]).all(-1) & (error <= bound))
        diverged_at[bad] = k + 1
        live &= ~bad
        # a stopped seed is NaN from its divergence on (what follows from NaN stays NaN)
        tau[bad, k] = np.nan
        for a in (x, z, omega_hat):
            a[~live, k + 1] = np.nan
    return Loop(plan, x, z, omega_hat, tau, diverged_at >= 0, diverged_at)


def scores(loop: Loop, plant: Arm) -> dict[str, np.ndarray]:
    """Per-seed closed-loop metrics over steps 1..T (NaN for a diverged seed):

    joint_rms (S, 2) rad, the RMS joint tracking error theta - theta_d; hand_rms_mm (S,), the
    RMS distance of the hand from the planned hand path, in mm; effort (S, 2) N m, the RMS
    torque; chatter (S, 2) N m/s, the torque's total variation per second of the run;
    velocity_rmse (S, 2) rad/s, the velocity estimate's RMSE; diverged (S,) bool.
    """
    plan, x = loop.plan, loop.x
    duration = plan.steps * plan.dt
    error = x[:, 1:, :2] - plan.theta[1:]
    _, hand = kinematics.forward(plant, x[:, 1:, :2])
    return {
        "joint_rms": metrics.rms(error),
        "hand_rms_mm": 1e3 * np.sqrt(np.mean(np.sum((hand - plan.hand[1:]) ** 2, -1), axis=1)),
        "effort": metrics.rms(loop.tau),
        "chatter": np.sum(np.abs(np.diff(loop.tau, axis=1)), axis=1) / duration,
        "velocity_rmse": metrics.rmse(loop.omega_hat[:, 1:], x[:, 1:, 2:]),
        "diverged": loop.diverged.copy(),
    }


def largest_stable_kd(stable: Callable[[float], bool], low: float, high: float,
                      iterations: int = 8) -> tuple[float, float]:
    """Bisection, on a log scale, of the derivative gain kd (1/s, both joints) between low and
    high: ``stable(kd)`` runs the loop with that gain and says whether no seed diverged.
    Returns (the largest kd found stable, the smallest found unstable): (nan, low) if low is
    not stable, (high, inf) if high is."""
    if not 0 < low < high:
        raise ValueError(f"the kd bracket must be 0 < low < high, got {low}, {high}")
    if not stable(low):
        return float("nan"), float(low)
    if stable(high):
        return float(high), float("inf")
    for _ in range(iterations):
        mid = float(np.sqrt(low * high))
        low, high = (mid, high) if stable(mid) else (low, mid)
    return float(low), float(high)
