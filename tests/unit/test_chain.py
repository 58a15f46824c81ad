"""The n-link chain (armlib.chain, armlib.chain_ik): the paper's two-link closed form for n = 2,
its own identities (energy, skew symmetry, the RNEA/CRBA consistency), inverse kinematics, bad
input. The cross-checks against pinocchio and sympy are in test_chain_reference.py."""

import numpy as np
import pytest

from armlib import arm as arm2
from armlib import chain as ch
from armlib import chain_ik as ik
from armlib import kinematics

ARM = arm2.Arm(m1=1.4, m2=1.0, L1=0.30, L2=0.33, Lg1=0.11, Lg2=0.16, I1=0.00806, I2=0.0194)
TWO = ch.Chain.from_arm(ARM)


def random_chain(n: int, rng: np.random.Generator, gravity: float = 0.0) -> ch.Chain:
    """A chain of n links of random constants, B symmetric positive definite."""
    L = rng.uniform(0.1, 0.5, n)
    a = rng.normal(size=(n, n))
    return ch.Chain(m=rng.uniform(0.2, 2.0, n), L=L, Lg=L * rng.uniform(0.0, 1.0, n),
                    I=rng.uniform(0.001, 0.05, n), B=0.02 * (a @ a.T) / n, gravity=gravity)


def state(n: int, rng: np.random.Generator, batch: tuple[int, ...] = (64,)):
    """Random theta, omega, a third (..., n) array."""
    return (rng.uniform(-np.pi, np.pi, batch + (n,)), rng.uniform(-3, 3, batch + (n,)),
            rng.normal(size=batch + (n,)))


def close(a, b) -> float:
    """max |a - b| / max(1, max |b|): absolute for entries up to 1, relative above."""
    return float(np.max(np.abs(np.asarray(a) - b)) / max(1.0, float(np.max(np.abs(b)))))


# --- n = 2 is the paper's arm ---


def test_two_links_reproduce_the_closed_form_of_the_paper():
    rng = np.random.default_rng(0)
    theta, omega, tau = state(2, rng, (500,))
    c_ref = arm2.coriolis_matrix(ARM, theta[:, 1], omega)
    assert np.max(np.abs(ch.mass_matrix(TWO, theta) - arm2.mass_matrix(ARM, theta[:, 1]))) < 1e-12
    assert np.max(np.abs(ch.coriolis_matrix(TWO, theta, omega) - c_ref)) < 1e-12
    assert np.max(np.abs(ch.bias_forces(TWO, theta, omega)
                         - np.einsum("...ij,...j->...i", c_ref, omega))) < 1e-12
    assert close(ch.forward_dynamics(TWO, theta, omega, tau),
                 arm2.omega_dot(ARM, theta, omega, tau)) < 1e-12
    x = np.concatenate([theta, omega], -1)
    assert np.max(np.abs(ch.kinetic_energy(TWO, theta, omega)
                         - arm2.kinetic_energy(ARM, x))) < 1e-12
    elbow, hand = kinematics.forward(ARM, theta)
    p = ch.joint_positions(TWO, theta)
    assert p.shape == (500, 3, 2)
    assert np.max(np.abs(p[:, 0])) == 0.0
    assert np.max(np.abs(p[:, 1] - elbow)) < 1e-12 and np.max(np.abs(p[:, 2] - hand)) < 1e-12
    assert np.max(np.abs(ch.hand_jacobian(TWO, theta) - kinematics.jacobian(ARM, theta))) < 1e-12


def test_the_chain_of_the_arm_and_its_state_names():
    assert TWO.n == 2 and TWO.m == (1.4, 1.0) and TWO.I == (0.00806, 0.0194)
    assert TWO.B == ARM.B and TWO.gravity == 0.0
    assert TWO.state_names == arm2.STATE_NAMES
    assert ch.Chain(m=[1] * 3, L=[1] * 3, Lg=[0.5] * 3, I=[1] * 3).state_names == (
        "theta1", "theta2", "theta3", "omega1", "omega2", "omega3")
    hash(TWO)  # frozen, of tuples: usable as a cache key


# --- the chain's own identities, n up to 12 ---


@pytest.mark.parametrize("n", [1, 3, 7, 12])
def test_rnea_crba_and_the_coriolis_matrix_agree(n):
    rng = np.random.default_rng(n)
    chain = random_chain(n, rng, gravity=9.81)
    theta, omega, wd = state(n, rng, (16,))
    m = ch.mass_matrix(chain, theta)
    assert np.max(np.abs(m - np.swapaxes(m, -1, -2))) == 0.0
    assert np.min(np.linalg.eigvalsh(m)) > 0.0
    h = ch.bias_forces(chain, theta, omega)
    g = ch.gravity_forces(chain, theta)
    tau = ch.inverse_dynamics(chain, theta, omega, wd)
    assert close(tau, np.einsum("...ij,...j->...i", m, wd) + h) < 1e-13
    cw = np.einsum("...ij,...j->...i", ch.coriolis_matrix(chain, theta, omega), omega)
    assert close(cw + g, h) < 1e-13
    # M's columns by RNEA at unit accelerations, omega = 0, gravity off
    flat = ch.Chain(chain.m, chain.L, chain.Lg, chain.I, chain.B, 0.0)
    cols = [ch.inverse_dynamics(flat, theta, 0 * omega, np.broadcast_to(e, theta.shape))
            for e in np.eye(n)]
    assert close(np.stack(cols, -1), m) < 1e-13
    # forward dynamics inverts inverse dynamics with B
    wd2 = ch.forward_dynamics(chain, theta, omega, tau + omega @ chain.B_matrix.T)
    assert close(wd2, wd) < 1e-11
    assert close(ch.kinetic_energy(chain, theta, omega),
                 0.5 * np.einsum("...i,...ij,...j->...", omega, m, omega)) < 1e-13


@pytest.mark.parametrize("n", [2, 5, 10])
def test_the_coriolis_matrix_makes_mdot_minus_2c_skew(n):
    """dM/dt along omega by complex step (exact to rounding), then M_dot - 2C skew and
    M_dot = C + C^T (the Christoffel C)."""
    rng = np.random.default_rng(10 + n)
    chain = random_chain(n, rng)
    theta, omega, _ = state(n, rng, (16,))
    step = 1e-30
    mdot = ch.mass_matrix(chain, theta + 1j * step * omega).imag / step
    c = ch.coriolis_matrix(chain, theta, omega)
    s = mdot - 2.0 * c
    assert np.max(np.abs(mdot)) > 0.1  # a real test: M changes along omega
    assert close(s, -np.swapaxes(s, -1, -2)) < 1e-13
    assert close(c + np.swapaxes(c, -1, -2), mdot) < 1e-13


def test_any_batch_shape_and_broadcasting():
    rng = np.random.default_rng(3)
    chain = random_chain(4, rng, gravity=9.81)
    theta, omega, tau = state(4, rng, (3, 5))
    out = ch.forward_dynamics(chain, theta, omega, tau)
    assert out.shape == (3, 5, 4)
    one = ch.forward_dynamics(chain, theta[1, 2], omega[1, 2], tau[1, 2])
    assert one.shape == (4,) and np.max(np.abs(one - out[1, 2])) < 1e-14
    assert ch.mass_matrix(chain, theta).shape == (3, 5, 4, 4)
    assert ch.hand_jacobian(chain, theta).shape == (3, 5, 2, 4)
    assert ch.joint_positions(chain, theta).shape == (3, 5, 5, 2)
    assert ch.kinetic_energy(chain, theta, omega).shape == (3, 5)
    # one theta (4,) with a batch of omega (3, 5, 4)
    b = ch.bias_forces(chain, theta[0, 0], omega)
    assert b.shape == (3, 5, 4)
    assert np.max(np.abs(b[2, 1] - ch.bias_forces(chain, theta[0, 0], omega[2, 1]))) < 1e-14
    with pytest.raises(ValueError, match=r"expected arrays \(\.\.\., 4\)"):
        ch.mass_matrix(chain, np.zeros(3))


def test_hand_jacobian_is_the_derivative_of_the_hand():
    rng = np.random.default_rng(4)
    chain = random_chain(6, rng)
    theta = rng.uniform(-np.pi, np.pi, (8, 6))
    step = 1e-30
    num = np.stack([ch.joint_positions(chain, theta + 1j * step * e)[..., -1, :].imag / step
                    for e in np.eye(6)], -1)
    assert np.max(np.abs(ch.hand_jacobian(chain, theta) - num)) < 1e-14


# --- energy ---


def _rk4_drift(chain: ch.Chain, x0: np.ndarray, duration: float, dt: float) -> np.ndarray:
    """max over the run of |E(t) - E(0)| (kinetic + potential) per state, stepping the chain's
    transition (tau = 0), compiled (equal to numpy's: test_rk4_chain_compiled_equals_numpy)."""
    from armlib.compiled.chain import rk4_chain

    n = chain.n

    def energy(x):
        return (ch.kinetic_energy(chain, x[..., :n], x[..., n:])
                + ch.potential_energy(chain, x[..., :n]))

    x, e0, worst = x0, energy(x0), np.zeros(x0.shape[:-1])
    for _ in range(round(duration / dt)):
        x = rk4_chain(x, chain, dt)
        worst = np.maximum(worst, np.abs(energy(x) - e0))
    return worst


#: Four rods (I = m L^2 / 12 about the centre), B = 0.
RODS = dict(m=[1.0, 0.8, 0.6, 0.4], L=[0.4, 0.35, 0.3, 0.25], Lg=[0.2, 0.17, 0.15, 0.12],
            I=[0.013, 0.008, 0.0045, 0.002])


@pytest.mark.parametrize("gravity", [0.0, 9.81])
def test_energy_is_conserved_to_rk4s_order_without_damping(gravity):
    """The energy's drift over 0.5 s falls by about 2^4 = 16 per halving of dt, state by
    state (RK4's global error is O(dt^4))."""
    chain = ch.Chain(**RODS, gravity=gravity)
    rng = np.random.default_rng(5)
    x0 = np.concatenate([rng.uniform(-2, 2, (6, 4)), rng.uniform(-1, 1, (6, 4))], -1)
    drifts = np.array([_rk4_drift(chain, x0, 0.5, dt) for dt in (0.01, 0.005, 0.0025)])
    ratios = drifts[:-1] / drifts[1:]
    assert np.all((ratios > 11.0) & (ratios < 26.0)), (drifts, ratios)
    assert np.max(drifts[-1]) < (1e-4 if gravity else 1e-8)


def test_damping_removes_energy_at_omega_b_omega():
    """dT/dt = omega^T M omega_dot + 0.5 omega^T M_dot omega = omega^T (tau - B omega)."""
    rng = np.random.default_rng(6)
    chain = random_chain(5, rng)
    theta, omega, tau = state(5, rng, (32,))
    b = chain.B_matrix
    step = 1e-30
    mdot = ch.mass_matrix(chain, theta + 1j * step * omega).imag / step
    m = ch.mass_matrix(chain, theta)
    for t in (0.0 * tau, tau):
        wd = ch.forward_dynamics(chain, theta, omega, t)
        dTdt = (np.einsum("...i,...ij,...j->...", omega, m, wd)
                + 0.5 * np.einsum("...i,...ij,...j->...", omega, mdot, omega))
        power = np.einsum("...i,...i->...", omega, t) - np.einsum("...i,ij,...j->...", omega, b,
                                                                    omega)
        assert np.max(np.abs(power)) > 1e-3
        assert close(dTdt, power) < 1e-12


# --- inverse kinematics ---


def _wrap(a):
    return (a + np.pi) % (2.0 * np.pi) - np.pi


def test_inverse_kinematics_finds_the_two_link_branch_it_starts_near():
    rng = np.random.default_rng(7)
    lo, hi = abs(ARM.L1 - ARM.L2), ARM.L1 + ARM.L2
    r = rng.uniform(lo + 0.01, hi - 0.01, 200)
    a = rng.uniform(-np.pi, np.pi, 200)
    target = np.stack([r * np.cos(a), r * np.sin(a)], -1)
    for branch in ("positive", "negative"):
        ref = kinematics.inverse(ARM, target, elbow=branch)
        start = ref + rng.uniform(-0.3, 0.3, ref.shape)
        theta = ik.inverse(TWO, target, start=start, tol=1e-12)
        assert np.max(np.abs(_wrap(theta - ref))) < 1e-9
        assert np.all(np.sign(_wrap(theta[:, 1])) == (1 if branch == "positive" else -1))


@pytest.mark.parametrize("n", [3, 6, 12])
def test_inverse_kinematics_of_a_redundant_chain_reaches_to_1e9(n):
    rng = np.random.default_rng(20 + n)
    chain = random_chain(n, rng)
    lo, hi = ik.workspace(chain)
    r = rng.uniform(lo + 0.02 * hi, 0.95 * hi, 40)
    a = rng.uniform(-np.pi, np.pi, 40)
    target = np.stack([r * np.cos(a), r * np.sin(a)], -1)
    for posture in (None, np.full(n, 0.3)):
        theta = ik.inverse(chain, target, posture)
        hand = ch.joint_positions(chain, theta)[..., -1, :]
        assert np.max(np.hypot(*(hand - target).T)) < 1e-9


def test_the_posture_term_moves_only_in_the_null_space():
    """With a posture the hand is where it should be and the arm is nearer the posture than
    without, and at the solution the posture's pull is orthogonal to the null space."""
    rng = np.random.default_rng(8)
    chain = ch.Chain(m=[1.0] * 4, L=[0.3] * 4, Lg=[0.15] * 4, I=[0.01] * 4)
    target = np.array([[0.5, 0.3], [-0.2, 0.6], [0.1, -0.4]])
    posture = np.array([0.8, 0.4, 0.2, 0.1])
    start = posture + rng.uniform(-1, 1, (3, 4))
    free = ik.inverse(chain, target, start=start)
    held = ik.inverse(chain, target, posture, start=start)
    for theta in (free, held):
        assert np.max(np.abs(ch.joint_positions(chain, theta)[..., -1, :] - target)) < 1e-9
    assert np.all(np.linalg.norm(held - posture, axis=-1) < np.linalg.norm(free - posture, axis=-1))
    J = ch.hand_jacobian(chain, held)
    null = np.eye(4) - np.linalg.pinv(J) @ J
    assert np.max(np.abs(np.einsum("...ij,...j->...i", null, posture - held))) < 1e-8


def test_inverse_kinematics_outside_the_workspace_is_unreachable():
    chain = ch.Chain(m=[1.0] * 3, L=[1.0, 0.3, 0.2], Lg=[0.5, 0.15, 0.1], I=[0.01] * 3)
    assert ik.workspace(chain) == pytest.approx((0.5, 1.5))
    three = ch.Chain(m=[1.0] * 3, L=[0.3] * 3, Lg=[0.1] * 3, I=[0.1] * 3)
    assert ik.workspace(three) == pytest.approx((0.0, 0.9))
    for bad in ([1.6, 0.0], [0.0, 0.49], [[0.7, 0.0], [0.0, 0.3]]):
        with pytest.raises(kinematics.UnreachableError, match="outside the reachable annulus"):
            ik.inverse(chain, np.array(bad))
    theta = ik.inverse(chain, np.array([0.0, 0.6]))
    assert np.hypot(*(ch.joint_positions(chain, theta)[-1] - [0.0, 0.6])) < 1e-9
    with pytest.raises(ik.NotConvergedError, match="did not converge in 3 iterations"):
        ik.inverse(chain, np.array([0.0, 0.6]), max_iter=3)


# --- bad input ---

GOOD = dict(m=[1.0, 1.0], L=[0.3, 0.3], Lg=[0.1, 0.1], I=[0.01, 0.01])


@pytest.mark.parametrize("change, message", [
    (dict(m=[1.0, 0.0]), r"^Chain\.m: expected positive masses \(kg\), got m\[1\] = 0\.0$"),
    (dict(m=[1.0, -1.0]), r"^Chain\.m: expected positive masses"),
    (dict(L=[0.3, -0.3]), r"^Chain\.L: expected positive lengths \(m\), got L\[1\] = -0\.3$"),
    (dict(I=[0.0, 0.01]), r"^Chain\.I: expected positive inertias \(kg m\^2\), got I\[0\] = 0\.0$"),
    (dict(Lg=[0.1, 0.4]), r"^Chain\.Lg: expected 0 <= Lg <= L per link, got Lg\[1\] = 0\.4 with "
                          r"L\[1\] = 0\.3$"),
    (dict(Lg=[-0.1, 0.1]), r"^Chain\.Lg: expected 0 <= Lg <= L per link, got Lg\[0\] = -0\.1"),
    (dict(m=[1.0, 1.0, 1.0]), r"^Chain: m, L, Lg, I need one value per link each, got lengths "
                              r"m 3, L 2, Lg 2, I 2$"),
    (dict(m=[], L=[], Lg=[], I=[]), r"^Chain\.m: expected 1 to 64 links, got 0$"),
    (dict(m=[1.0] * 65, L=[1.0] * 65, Lg=[0.5] * 65, I=[1.0] * 65),
     r"^Chain\.m: expected 1 to 64 links, got 65$"),
    (dict(m=[[1.0, 1.0]]), r"^Chain\.m: expected a 1-D list \(one value per link\), got shape"),
    (dict(m=["a", 1.0]), r"^Chain\.m: expected a list of numbers, got \['a', 1\.0\]$"),
    (dict(L=[0.3, np.nan]), r"^Chain\.L: expected finite values"),
    (dict(B=[[1.0, 0.0]]), r"^Chain\.B: expected shape \(2, 2\) \(links x links\), got shape "
                          r"\(1, 2\)$"),
    (dict(B=[[1.0, 0.2], [0.1, 1.0]]), r"^Chain\.B: expected a symmetric matrix, got B\[0\]\[1\] "
                                      r"= 0\.2 != B\[1\]\[0\] = 0\.1$"),
    (dict(B=[[1.0, 2.0], [2.0, 1.0]]), r"^Chain\.B: expected positive semi-definite, got an "
                                      r"eigenvalue -1 < 0$"),
    (dict(B=[[1.0, 0.0], [0.0, np.inf]]), r"^Chain\.B: expected finite values"),
    (dict(gravity=np.nan), r"^Chain\.gravity: expected a finite number \(m/s\^2\), got nan$"),
    (dict(gravity="down"), r"^Chain\.gravity: expected a number \(m/s\^2\), got 'down'$"),
])
def test_a_bad_chain_is_one_line_naming_the_field(change, message):
    with pytest.raises(ValueError, match=message) as info:
        ch.Chain(**{**GOOD, **change})
    assert "\n" not in str(info.value)


def test_a_good_chain_keeps_its_values_as_tuples():
    c = ch.Chain(**GOOD, B=np.zeros((2, 2)), gravity=9.81)
    assert c.m == (1.0, 1.0) and c.B == ((0.0, 0.0), (0.0, 0.0)) and c.gravity == 9.81
    assert ch.Chain(**GOOD).B == ((0.0, 0.0), (0.0, 0.0))
    ch.Chain(**{**GOOD, "Lg": [0.0, 0.3]}, B=[[1.0, 1.0], [1.0, 1.0]])  # the bounds and PSD pass


# --- the transition: RK4 of eq. 1, numpy and compiled, and the filters on it ---


def test_rk4_chain_of_two_links_is_the_closed_forms_rk4():
    rng = np.random.default_rng(11)
    theta, omega, _ = state(2, rng, (200,))
    x = np.concatenate([theta, omega], -1)
    tau = rng.normal(size=(3, 2))
    for stages in (None, tau):
        want = arm2.rk4_arm(x, ARM, 0.01, stages)
        assert close(ch.rk4_chain(x, TWO, 0.01, stages), want) < 1e-13
    # complex in, complex out: the complex-step derivative of the transition is its Jacobian
    h, dx = 1e-30, rng.normal(size=4)
    jac = ch.rk4_chain(x[0] + 1j * h * dx, TWO, 0.01).imag / h
    assert close(jac, arm2.rk4_arm(x[0] + 1j * h * dx, ARM, 0.01).imag / h) < 1e-12
    with pytest.raises(ValueError, match=r"the 2-link chain's state is \(\.\.\., 4\), got \(3,\)"):
        ch.rk4_chain(np.zeros(3), TWO, 0.01)
    with pytest.raises(ValueError, match=r"tau must be \(3, 2\) \(the RK4 stage torques\)"):
        ch.rk4_chain(x, TWO, 0.01, np.zeros((3, 3)))


@pytest.mark.parametrize("gravity", [0.0, 9.81])
def test_rk4_chain_compiled_equals_numpy(gravity):
    from armlib.compiled.chain import rk4_chain

    rng = np.random.default_rng(12)
    chain = random_chain(6, rng, gravity)
    theta, omega, _ = state(6, rng, (5, 8))
    x, tau = np.concatenate([theta, omega], -1), rng.normal(size=(3, 6))
    got = rk4_chain(x, chain, 0.01, tau)
    assert got.shape == (5, 8, 12)
    assert close(got, ch.rk4_chain(x, chain, 0.01, tau)) < 1e-14
    assert close(rk4_chain(x[0, 0], chain, 0.01), ch.rk4_chain(x[0, 0], chain, 0.01)) < 1e-14
    with pytest.raises(ValueError, match="the compiled rk4_chain takes real states"):
        rk4_chain(x + 0j, chain, 0.01)


def _chain_problem(n: int, steps: int, members: int):
    """A damped n-link arm released at rest at a tilt (the free scenario), its n angles measured
    (``Noise.for_joints``: sigma 5 mrad): (transition, H, Q, R, first-guess ensemble,
    z (steps, n), truth (steps + 1, 2n))."""
    from armlib import scenario

    chain = ch.Chain(m=np.full(n, 1.0), L=np.full(n, 0.3), Lg=np.full(n, 0.15),
                     I=np.full(n, 0.0075), B=0.05 * np.eye(n), gravity=9.81)
    sc = scenario.make_free(chain, np.full(n, 0.4), np.zeros(n), 0.01, steps * 0.01)
    noise = scenario.Noise.for_joints(n)
    truth = scenario.simulate(sc, noise, np.random.default_rng(13))
    ens = scenario.first_guess(truth.z[0], noise, members, np.random.default_rng(14))
    return sc.transition, noise.H, noise.Q, noise.R, ens, truth.z[1:], truth.x


@pytest.mark.slow
def test_the_filters_run_on_a_three_link_arm_with_its_angles_observed():
    from armlib import filters
    from armlib.compiled.chain import rk4_chain

    transition, H, Q, R, ens, z, truth = _chain_problem(3, 80, 40)
    fast = ch.ChainTransition(transition.chain, transition.dt, rk4=rk4_chain)
    args = (H, Q, R, ens, z)
    rmse = {}
    for method in filters.METHODS:
        mean = filters.assimilate(method, transition, *args, np.random.default_rng(3)).mean
        assert mean.shape == (80, 6)
        rmse[method] = np.sqrt(np.mean((mean[30:, 3:] - truth[31:, 3:]) ** 2))
        if method in ("enkf", "enkf_sr"):  # the compiled step on the compiled transition
            compiled = filters.assimilate(method, fast, *args, np.random.default_rng(3),
                                          backend="numba").mean
            np.testing.assert_allclose(compiled, mean, rtol=1e-10, atol=1e-10)
    # the velocities (never measured; up to 24 rad/s in this swing) after the first 30 steps:
    # the four filters within 0.05 rad/s (measured: 0.020 to 0.028), the derivative of the
    # measured angles far behind (6.8); the 40-particle filter only runs (11)
    assert max(rmse[m] for m in ("enkf", "enkf_sr", "ekf", "ukf")) < 0.05, rmse
    assert rmse["baseline"] > 1.0, rmse


def test_the_free_scenario_and_the_truth_of_a_chain():
    from armlib import scenario

    default, two = scenario.Noise(), scenario.Noise.for_joints(2)
    for name in ("H", "Q", "R", "guess_sigma"):
        np.testing.assert_array_equal(getattr(two, name), getattr(default, name))
    chain = ch.Chain(m=(2.0, 1.4, 1.0), L=(0.3, 0.3, 0.2), Lg=(0.15, 0.12, 0.1),
                     I=(0.02, 0.01, 0.005), B=0.05 * np.eye(3), gravity=9.81)
    sc = scenario.make_free(chain, (0.3, 0.5, -0.2), (1.0, -1.0, 0.5), 0.01, 0.5)
    assert isinstance(sc.transition, ch.ChainTransition) and sc.x0.shape == (6,)
    noise = scenario.Noise.for_joints(3)
    rngs = [np.random.default_rng(s) for s in (1, 2)]
    truth = scenario.simulate(sc, noise, rngs)
    assert truth.x.shape == (2, 51, 6) and truth.z.shape == (2, 51, 3)
    single = scenario.simulate(sc, noise, np.random.default_rng(2))
    np.testing.assert_array_equal(single.x, truth.x[1])  # a batch is its single runs
    fast = scenario.simulate(sc, noise, np.random.default_rng(2), backend="numba")
    assert close(fast.x, single.x) < 1e-13
    # the paper's arm as a chain: the two-link truth, to rounding
    arm_sc = scenario.make_free(ARM, (0.7, 1.2), (1.0, -1.0), 0.01, 0.5)
    as_chain = scenario.make_free(TWO, (0.7, 1.2), (1.0, -1.0), 0.01, 0.5)
    want = scenario.simulate(arm_sc, default, np.random.default_rng(3)).x
    assert close(scenario.simulate(as_chain, two, np.random.default_rng(3)).x, want) < 1e-12
    with pytest.raises(ValueError, match="theta0 and omega0 need 3 values each for this "
                                         "3-joint arm, got 2 and 2"):
        scenario.make_free(chain, (0.3, 0.5), (1.0, -1.0), 0.01, 0.5)


@pytest.mark.slow
def test_the_reach_scenario_of_a_chain():
    from armlib import scenario

    theta0, targets = (0.7853981633974483, 1.5707963267948966), [[0.15, 0.0]]
    closed = scenario.make_reach(ARM, theta0, targets, 0.7, 0.3, 0.01, 2.0)
    chained = scenario.make_reach(TWO, theta0, targets, 0.7, 0.3, 0.01, 2.0)
    assert chained.tau_stages.shape == closed.tau_stages.shape == (200, 3, 2)
    np.testing.assert_allclose(chained.x0, closed.x0, rtol=0, atol=1e-12)
    np.testing.assert_allclose(chained.desired_hand, closed.desired_hand, rtol=0, atol=1e-12)
    # the planned torque: the closed form's to 2e-4 N m (peak 0.65 N m), the differences'
    # error where a move starts or stops
    error = np.abs(chained.tau_stages - closed.tau_stages)
    assert 1e-6 < error.max() < 2e-4 and np.abs(closed.tau_stages).max() > 0.6
    # three links, two reaches: the noise-free truth driven by the plan keeps the hand on the
    # planned path, and the redundant arm comes back to its start posture
    arm3 = ch.Chain(m=(2.0, 1.4, 0.5), L=(0.3, 0.27, 0.18), Lg=(0.13, 0.12, 0.09),
                    I=(0.02, 0.01, 0.002), B=0.05 * np.eye(3))
    start = (0.6, 1.2, 0.4)
    sc = scenario.make_reach(arm3, start, [[0.15, 0.0], [0.0, 0.12]], 0.7, 0.3, 0.01, 4.0)
    assert sc.tau_stages.shape == (400, 3, 3) and isinstance(sc.transition, ch.ChainTransition)
    exact = scenario.Noise.for_joints(3)
    exact = scenario.Noise(exact.H, np.zeros((6, 6)), exact.R, exact.guess_sigma)
    truth = scenario.simulate(sc, exact, np.random.default_rng(0))
    hand = ch.joint_positions(arm3, truth.x[:, :3])[:, -1]
    moved = np.abs(sc.desired_hand - sc.desired_hand[0]).max(axis=-1)
    assert moved.max() > 0.14  # it reaches out
    assert np.abs(hand - sc.desired_hand).max() < 1e-5
    np.testing.assert_allclose(truth.x[-1, :3], start, atol=1e-5)
    with pytest.raises(kinematics.UnreachableError, match="outside the reachable annulus"):
        scenario.make_reach(arm3, start, [[1.0, 0.0]], 0.7, 0.3, 0.01, 2.0)
