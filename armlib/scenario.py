"""Scenarios: the truth trajectory with process noise (eq. 4) and the measurements (eq. 5).

``free``:  the paper's eq. 2 as written, tau = 0: the arm released with some velocity.
``reach``: the paper's title: minimum-jerk hand paths (Flash & Hogan 1985) out to targets and
           back, joint angles by inverse kinematics, tau(t) by inverse dynamics, then the same
           simulation driven by that torque.

Both are vectorized over a leading batch of seeds: ``simulate`` with a sequence of Generators.
``Scenario.transition`` is the scenario's ``ArmTransition`` (``armlib.arm``'s, also importable
from here), f of eq. 4; ``simulate``'s ``backend`` names the RK4 of the truth
(``armlib.backends``: "numpy" or "numba", the same truth to ~1e-16).

Both also run the n-link arm (an ``armlib.chain.Chain`` as the scenario's arm: its transition
is a ``ChainTransition``, its state (2n,)); ``Noise.for_joints(n)`` is the default noise for
n joints with their n angles measured. A redundant arm's reach follows its hand path by the
damped-least-squares inverse kinematics (``armlib.chain_ik``) with the start posture as the
null-space posture (see ``joint_plan``).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from armlib import backends, chain_ik, kinematics
from armlib.arm import Arm, ArmTransition, coriolis_matrix, mass_matrix
from armlib.assimilation import noise_factor
from armlib.chain import Chain, ChainTransition, joint_positions
from armlib.chain import inverse_dynamics as chain_inverse_dynamics

__all__ = [
    "ArmTransition",
    "Noise",
    "Scenario",
    "Truth",
    "first_guess",
    "inverse_dynamics",
    "joint_plan",
    "make_free",
    "make_reach",
    "minimum_jerk",
    "reach_path",
    "simulate",
    "truth_noise",
]


@dataclass(frozen=True, eq=False)
class Noise:
    """Noise model of eqs. 4-6 and the spread of the first guess of eq. 7.

    H: (m, n) observation operator; Q: (n, n) per-step process noise covariance (PSD, may be
    singular); R: (m, m) measurement noise covariance (SPD); guess_sigma: (n,) first-guess spread.
    Defaults: design.md section 3 (angles measured with 0.005 rad, 0.001 rad/s on velocities).
    """

    H: np.ndarray = field(default_factory=lambda: np.eye(2, 4))
    Q: np.ndarray = field(default_factory=lambda: np.diag([0.0, 0.0, 1e-6, 1e-6]))
    R: np.ndarray = field(default_factory=lambda: np.diag([2.5e-5, 2.5e-5]))
    guess_sigma: np.ndarray = field(default_factory=lambda: np.array([0.05, 0.05, 1.0, 1.0]))

    @classmethod
    def for_joints(cls, n: int, r_sd: float = 0.005, q_sd: float = 0.001,
                   theta_sd: float = 0.05, omega_sd: float = 1.0) -> Noise:
        """The noise of an arm of n joints, state (2n,): its n angles measured (H = [I 0],
        R = r_sd^2 I, rad), Q = q_sd^2 on the velocities only ((rad/s)^2 per step), the first
        guess' spread theta_sd (rad) and omega_sd (rad/s). The defaults are noise.yaml's:
        ``Noise.for_joints(2)`` equals ``Noise()``."""
        if not isinstance(n, int) or n < 1:
            raise ValueError(f"Noise.for_joints: n must be a positive int, got {n!r}")
        zeros, ones = np.zeros(n), np.ones(n)
        return cls(np.eye(n, 2 * n), np.diag(np.r_[zeros, q_sd**2 * ones]), r_sd**2 * np.eye(n),
                   np.r_[theta_sd * ones, omega_sd * ones])


@dataclass(frozen=True, eq=False)
class Scenario:
    """A deterministic arm experiment: the model, the time grid, the start and the torque.

    arm: the paper's two-link ``Arm``, or an n-link ``Chain``. x0: (4,) (a chain's: (2n,))
    initial state; tau_stages: (steps, 3, 2) ((steps, 3, n)) torque at t_k, t_k + dt/2,
    t_k + dt for each RK4 step, or None for tau = 0; desired_hand: (steps + 1, 2) planned hand
    path (reach).
    """

    name: str
    arm: Arm | Chain
    dt: float
    steps: int
    x0: np.ndarray
    tau_stages: np.ndarray | None = None
    desired_hand: np.ndarray | None = None

    @property
    def t(self) -> np.ndarray:
        """Times (steps + 1,) of the states x_0 .. x_T (s)."""
        return np.arange(self.steps + 1) * self.dt

    @property
    def transition(self) -> ArmTransition | ChainTransition:
        """The deterministic transition f of eq. 4 for this scenario (a ChainTransition for a
        Chain)."""
        if isinstance(self.arm, Chain):
            return ChainTransition(self.arm, self.dt, self.tau_stages)
        return ArmTransition(self.arm, self.dt, self.tau_stages)

    def transition_on(self, backend: str) -> ArmTransition | ChainTransition:
        """``transition`` as the filters of ``backend`` run it: a chain's with the backend's
        RK4 (``backends.chain_rk4``: the compiled one for "numba", the same to rounding); the
        two-link arm's as it is (each backend's filter step recognizes an ArmTransition)."""
        if isinstance(self.arm, Chain):
            return ChainTransition(self.arm, self.dt, self.tau_stages,
                                   rk4=backends.chain_rk4(backend))
        return self.transition


def make_free(arm: Arm | Chain, theta0: Sequence[float], omega0: Sequence[float], dt: float,
              duration: float) -> Scenario:
    """The free arm (tau = 0, eq. 2) from theta0 (n,) rad with omega0 (n,) rad/s; n = 2 for the
    paper's Arm, a Chain's n for it."""
    n = arm.n if isinstance(arm, Chain) else 2
    x0 = np.array([*theta0, *omega0], dtype=float)
    if x0.shape != (2 * n,) or len(theta0) != n:
        raise ValueError(f"make_free: theta0 and omega0 need {n} values each for this "
                         f"{n}-joint arm, got {len(theta0)} and {len(omega0)}")
    steps = int(round(duration / dt))
    return Scenario("free", arm, float(dt), steps, x0)


def minimum_jerk(s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Minimum-jerk profile and its first two derivatives in s in [0, 1] (Flash & Hogan 1985).

    Returns (g, g', g'') with g = 10 s^3 - 15 s^4 + 6 s^5.
    """
    s = np.clip(s, 0.0, 1.0)
    g = s**3 * (10.0 - 15.0 * s + 6.0 * s * s)
    dg = 30.0 * s**2 * (1.0 - s) ** 2
    ddg = 60.0 * s * (1.0 - s) * (1.0 - 2.0 * s)
    return g, dg, ddg


def reach_path(
    start: np.ndarray, targets: np.ndarray, move_time: float, hold_time: float, t: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Hand position, velocity, acceleration (..., 2) at times t (...,) for out-and-back reaches.

    start: (2,) hand position (m); targets: (K, 2) hand displacements from start (m). The plan:
    hold, then for each target a minimum-jerk move out, hold, back, hold; then rest at start.
    """
    start, targets = np.asarray(start, float), np.asarray(targets, float).reshape(-1, 2)
    t = np.asarray(t, float)
    p = np.broadcast_to(start, t.shape + (2,)).copy()
    v, a = np.zeros_like(p), np.zeros_like(p)
    period = 2.0 * (move_time + hold_time)
    for j, d in enumerate(targets):  # a loop over the few targets, not over time or members
        t_out = hold_time + j * period
        for t0, sign in ((t_out, 1.0), (t_out + move_time + hold_time, -1.0)):
            # g is 0 before the move and 1 after it (s is clipped), g' and g'' vanish outside.
            g, dg, ddg = minimum_jerk((t - t0) / move_time)
            p += (sign * g)[..., None] * d
            v += (sign * dg / move_time)[..., None] * d
            a += (sign * ddg / move_time**2)[..., None] * d
    return p, v, a


def _hand(arm: Arm | Chain, theta: np.ndarray) -> np.ndarray:
    """The hand's position (..., 2) m at the angles theta (..., n)."""
    if isinstance(arm, Chain):
        return joint_positions(arm, theta)[..., -1, :]
    return kinematics.forward(arm, theta)[1]


def joint_plan(
    arm: Arm | Chain, theta0: Sequence[float], targets: Sequence[Sequence[float]],
    move_time: float, hold_time: float, t: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The reach's planned joint motion at times t (...,) s: (theta, omega, omega_dot, hand),
    each (..., n) but hand (..., 2) (rad, rad/s, rad/s^2, m), from the minimum-jerk hand path of
    ``reach_path``. For the paper's Arm: inverse kinematics (the elbow branch of theta0) and
    the hand Jacobian, in closed form. For a Chain: ``_chain_joint_plan``.

    Raises kinematics.UnreachableError if the planned path leaves the workspace or passes
    through a singular posture.
    """
    if isinstance(arm, Chain):
        return _chain_joint_plan(arm, theta0, targets, move_time, hold_time, t)
    theta0 = np.asarray(theta0, float)
    elbow_sign = "positive" if theta0[1] >= 0 else "negative"
    _, start = kinematics.forward(arm, theta0)
    p, v, a = reach_path(start, np.asarray(targets, float), move_time, hold_time, t)
    theta = kinematics.inverse(arm, p, elbow=elbow_sign)
    jac = kinematics.jacobian(arm, theta)
    if np.any(np.abs(np.linalg.det(jac)) < 1e-6):
        raise kinematics.UnreachableError("the planned hand path passes through a singular posture")
    omega = np.linalg.solve(jac, v[..., None])[..., 0]
    jdot_omega = kinematics.hand_acceleration(arm, theta, omega, np.zeros_like(omega))
    omega_d = np.linalg.solve(jac, (a - jdot_omega)[..., None])[..., 0]
    return theta, omega, omega_d, p


#: The time step (s) of the central differences of a chain's planned angles, and the
#: inverse kinematics' tolerance (m and rad) they are taken on.
PLAN_STEP, PLAN_TOL = 1e-4, 1e-13


def _chain_joint_plan(
    chain: Chain, theta0: Sequence[float], targets: Sequence[Sequence[float]],
    move_time: float, hold_time: float, t: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``joint_plan`` of an n-link chain: at each time the angles that put the hand on the
    path and are nearest the start posture theta0 in the Jacobian's null space
    (``chain_ik.inverse`` from theta0 with theta0 as posture, to PLAN_TOL); omega and omega_dot
    by central differences over PLAN_STEP. The differences are exact to about 1e-8 rad/s and
    1e-3 rad/s^2 except across the instants where a move starts or stops, where the
    minimum-jerk profile's jerk jumps (an O(PLAN_STEP) error there: for the paper's arm the
    torque within 2e-4 N m of the closed form's, 0.03 % of its peak). It is a torque plan:
    the truth then follows it under its own dynamics."""
    theta0 = np.asarray(theta0, float)
    if theta0.shape != (chain.n,):
        raise ValueError(f"joint_plan: theta0 needs {chain.n} angles for this {chain.n}-link "
                         f"arm, got shape {theta0.shape}")
    start = _hand(chain, theta0)
    t = np.asarray(t, float)
    times = t[None] + np.array([-PLAN_STEP, 0.0, PLAN_STEP]).reshape((3,) + (1,) * t.ndim)
    p = reach_path(start, np.asarray(targets, float), move_time, hold_time, times)[0]
    try:
        theta = chain_ik.inverse(chain, p, theta0, start=theta0, tol=PLAN_TOL, damping=1e-9,
                                 restarts=0)
    except chain_ik.NotConvergedError as exc:
        raise kinematics.UnreachableError(f"the planned hand path passes through a singular "
                                          f"posture ({exc})") from None
    omega = (theta[2] - theta[0]) / (2.0 * PLAN_STEP)
    omega_dot = (theta[2] - 2.0 * theta[1] + theta[0]) / PLAN_STEP**2
    return theta[1], omega, omega_dot, p[1]


def inverse_dynamics(arm: Arm | Chain, theta: np.ndarray, omega: np.ndarray,
                     omega_dot: np.ndarray) -> np.ndarray:
    """The torque of eq. 1, tau = M omega_dot + C omega + B omega (..., n) N m, for theta,
    omega, omega_dot (..., n): the paper's closed form for an Arm (n = 2), RNEA plus the
    viscous term for a Chain."""
    if isinstance(arm, Chain):
        return chain_inverse_dynamics(arm, theta, omega, omega_dot) + omega @ arm.B_matrix.T
    return (
        np.einsum("...ij,...j->...i", mass_matrix(arm, theta[..., 1]), omega_dot)
        + np.einsum("...ij,...j->...i", coriolis_matrix(arm, theta[..., 1], omega), omega)
        + omega @ arm.B_matrix.T
    )


def make_reach(
    arm: Arm | Chain,
    theta0: Sequence[float],
    targets: Sequence[Sequence[float]],
    move_time: float,
    hold_time: float,
    dt: float,
    duration: float,
) -> Scenario:
    """The reaching arm: out-and-back minimum-jerk reaches from the posture theta0 (n,) rad.

    targets: (K, 2) hand displacements (m) from the start hand position. The torque comes from
    inverse kinematics and inverse dynamics, tau = M theta_dd + C theta_d + B theta_d (eq. 1).
    Raises kinematics.UnreachableError if the planned path leaves the workspace.
    """
    steps = int(round(duration / dt))
    t_stage = (np.arange(steps)[:, None] + np.array([0.0, 0.5, 1.0])) * dt   # (steps, 3)
    t_all = np.concatenate([t_stage.ravel(), [0.0]])
    theta, omega, omega_d, p = joint_plan(arm, theta0, targets, move_time, hold_time, t_all)
    tau = inverse_dynamics(arm, theta, omega, omega_d)
    start = _hand(arm, np.asarray(theta0, float))
    x0 = np.concatenate([theta[-1], omega[-1]])                  # t_all[-1] = 0
    desired = np.concatenate([start[None], p[:-1].reshape(steps, 3, 2)[:, 2]])
    n = tau.shape[-1]
    return Scenario("reach", arm, float(dt), steps, x0, tau[:-1].reshape(steps, 3, n), desired)


@dataclass(frozen=True)
class Truth:
    """A simulated truth: t (T + 1,), x (..., T + 1, 4), z (..., T + 1, m) measurements."""

    t: np.ndarray
    x: np.ndarray
    z: np.ndarray


def truth_noise(noise: Noise, rngs: Sequence[np.random.Generator], steps: int
                ) -> tuple[np.ndarray, np.ndarray]:
    """The truth's noise over ``steps`` steps, each Generator drawing its own: w (B, T, n)
    ~ N(0, Q) of eq. 4 and v (B, T + 1, m) ~ N(0, R) of eq. 5 (all w of every Generator,
    then all v: the one order of the truth's draws, of ``simulate`` and the closed loop)."""
    q_factor, r_factor = noise_factor(noise.Q), noise_factor(noise.R)
    w = np.stack([g.standard_normal((steps, q_factor.shape[1])) for g in rngs]) @ q_factor.T
    v = np.stack([g.standard_normal((steps + 1, r_factor.shape[1])) for g in rngs]) @ r_factor.T
    return w, v


def simulate(
    scenario: Scenario, noise: Noise, rng: np.random.Generator | Sequence[np.random.Generator],
    *, backend: str = "numpy",
) -> Truth:
    """Truth x_{k+1} = f(x_k) + w_k (eq. 4) and measurements z_k = H x_k + v_k (eq. 5).

    rng: one Generator, or a sequence of B Generators for a batch (leading axis B). Each batch
    member draws from its own Generator only, so a batch equals the single runs seed by seed.
    backend: the RK4 of the truth by name, "numpy" or "numba" (``backends.rk4``; the same
    truth to ~1e-16).
    """
    single = isinstance(rng, np.random.Generator)
    rngs = [rng] if single else list(rng)
    steps, n = scenario.steps, scenario.x0.size
    w, v = truth_noise(noise, rngs, steps)
    rk4 = backends.chain_rk4 if isinstance(scenario.arm, Chain) else backends.rk4
    f = dataclasses.replace(scenario.transition, rk4=rk4(backend))
    x = np.empty((len(rngs), steps + 1, n))
    x[:, 0] = scenario.x0
    for k in range(steps):  # a loop over time; the batch is vectorized
        x[:, k + 1] = f(x[:, k], k) + w[:, k]
    z = x @ noise.H.T + v
    if single:
        x, z = x[0], z[0]
    return Truth(scenario.t, x, z)


def first_guess(
    z0: np.ndarray, noise: Noise, n_members: int, rng: np.random.Generator
) -> np.ndarray:
    """First-guess ensemble (N, n) of eq. 7 around the state that fits the first measurement.

    z0: (m,). The centre is the least-norm solution of H x = z0 (for the default H: the measured
    angles, velocities 0), plus N(0, diag(guess_sigma^2)) spread.
    """
    center = np.linalg.pinv(noise.H) @ np.asarray(z0, dtype=float)
    return center + rng.standard_normal((n_members, center.size)) * noise.guess_sigma
