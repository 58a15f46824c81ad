"""The n-link chain (armlib.chain) against independent implementations: pinocchio (CRBA, RNEA,
the Coriolis matrix, generalized gravity, ABA) for n = 2..20, a symbolic Lagrangian derivation
of the 3-link arm with sympy.physics.mechanics, and numba compiling its link-first maths."""

import numpy as np
import pytest
from helpers import bench_module
from test_chain import random_chain

from armlib import chain as ch

pin = pytest.importorskip("pinocchio")


#: The chain built in pinocchio joint by joint (revolute about z, no URDF): bench/nlink.py's
#: builder, the one the bench times, so that the bench's chain is the one checked here.
pinocchio_model = bench_module("nlink").pinocchio_model


def error(a, b) -> float:
    """max |a - b| / max(1, max |b|): absolute for entries up to 1, relative above."""
    return float(np.max(np.abs(np.asarray(a) - b)) / max(1.0, float(np.max(np.abs(b)))))


def pinocchio_errors(n: int, gravity: float, states: int = 8) -> dict[str, float]:
    """The largest error of each quantity over random chains and states, against pinocchio."""
    rng = np.random.default_rng(100 * n + int(gravity))
    worst: dict[str, float] = {}
    for _ in range(states):
        chain = random_chain(n, rng, gravity)
        model = pinocchio_model(chain)
        data = model.createData()
        q, v = rng.uniform(-np.pi, np.pi, n), rng.uniform(-3.0, 3.0, n)
        a, tau = rng.normal(size=n), rng.normal(size=n)
        upper = pin.crba(model, data, q).copy()  # only the upper triangle is filled
        pairs = {
            "M": (ch.mass_matrix(chain, q), np.triu(upper) + np.triu(upper, 1).T),
            "rnea": (ch.inverse_dynamics(chain, q, v, a), pin.rnea(model, data, q, v, a)),
            "h": (ch.bias_forces(chain, q, v), pin.nonLinearEffects(model, data, q, v)),
            "C": (ch.coriolis_matrix(chain, q, v),
                  pin.computeCoriolisMatrix(model, data, q, v).copy()),
            "g": (ch.gravity_forces(chain, q), pin.computeGeneralizedGravity(model, data, q)),
            # B is not in pinocchio: its ABA on tau - B omega
            "aba": (ch.forward_dynamics(chain, q, v, tau),
                    pin.aba(model, data, q, v, tau - chain.B_matrix @ v)),
        }
        for name, (ours, theirs) in pairs.items():
            worst[name] = max(worst.get(name, 0.0), error(ours, theirs))
    return worst


@pytest.mark.parametrize("gravity", [0.0, 9.81])
@pytest.mark.parametrize("n", range(2, 21))
def test_the_chain_agrees_with_pinocchio(n, gravity):
    worst = pinocchio_errors(n, gravity)
    assert max(worst.values()) < 1e-10, worst


def test_the_pinocchio_check_sees_a_wrong_chain():
    """A chain with one inertia changed by 1 % is far outside the tolerance."""
    rng = np.random.default_rng(1)
    chain = random_chain(4, rng)
    model, q = pinocchio_model(chain), rng.uniform(-np.pi, np.pi, 4)
    wrong = ch.Chain(chain.m, chain.L, chain.Lg, (*chain.I[:3], 1.01 * chain.I[3]), chain.B)
    upper = pin.crba(model, model.createData(), q)
    assert error(ch.mass_matrix(wrong, q), np.triu(upper) + np.triu(upper, 1).T) > 1e-5


# --- sympy: the 3-link arm's Lagrangian -------------------------------------------------------


def sympy_three_links():
    """M(q) and the forcing (= -(C omega + g), tau = 0, B = 0) of the planar 3-link arm,
    derived with sympy.physics.mechanics' LagrangesMethod (centres of mass on the links,
    rotational inertias about them, gravity along -y), as functions of (q, u, m, L, Lg, I, g)."""
    sm = pytest.importorskip("sympy")
    me = pytest.importorskip("sympy.physics.mechanics")
    q = me.dynamicsymbols("q1:4")
    u = me.dynamicsymbols("q1:4", 1)
    m, L, Lg, inertia = (sm.symbols(f"{s}1:4") for s in ("m", "L", "Lg", "I"))
    g = sm.symbols("g")
    N = me.ReferenceFrame("N")
    base = joint = me.Point("O")
    base.set_vel(N, 0)
    frame, bodies = N, []
    for i in range(3):
        frame = frame.orientnew(f"A{i + 1}", "Axis", (q[i], frame.z))
        frame.set_ang_vel(N, sum(u[: i + 1]) * N.z)
        com = joint.locatenew(f"G{i + 1}", Lg[i] * frame.x)
        com.v2pt_theory(joint, N, frame)
        body = me.RigidBody(f"B{i + 1}", com, frame, m[i],
                            (me.inertia(frame, 0, 0, inertia[i]), com))
        body.potential_energy = m[i] * g * com.pos_from(base).dot(N.y)
        bodies.append(body)
        nxt = joint.locatenew(f"P{i + 2}", L[i] * frame.x)
        nxt.v2pt_theory(joint, N, frame)
        joint = nxt
    lagrangian = me.Lagrangian(N, *bodies)
    lm = me.LagrangesMethod(lagrangian, q)
    lm.form_lagranges_equations()
    args = (q, u, m, L, Lg, inertia, g)
    return (sm.lambdify(args, lm.mass_matrix, "numpy"), sm.lambdify(args, lm.forcing, "numpy"))


@pytest.mark.slow
def test_the_chain_agrees_with_a_symbolic_derivation_of_three_links():
    mass, forcing = sympy_three_links()
    rng = np.random.default_rng(3)
    worst_m = worst_f = 0.0
    for gravity in (0.0, 9.81):
        for _ in range(20):
            chain = random_chain(3, rng, gravity)
            theta, omega = rng.uniform(-np.pi, np.pi, 3), rng.uniform(-3.0, 3.0, 3)
            args = (theta, omega, chain.m, chain.L, chain.Lg, chain.I, gravity)
            worst_m = max(worst_m, error(ch.mass_matrix(chain, theta),
                                         np.array(mass(*args), dtype=float)))
            worst_f = max(worst_f, error(-ch.bias_forces(chain, theta, omega),
                                         np.array(forcing(*args), dtype=float).ravel()))
    assert worst_m < 1e-10 and worst_f < 1e-10, (worst_m, worst_f)


# --- numba compiles the same functions -----------------------------------------------------------


@pytest.mark.parametrize("gravity", [0.0, 9.81])
def test_numba_compiles_the_link_first_maths_to_the_same_numbers(gravity):
    pytest.importorskip("numba")
    from armlib.compiled import chain as fast

    rng = np.random.default_rng(4)
    chain = random_chain(6, rng, gravity)
    theta, omega, tau = (rng.uniform(-np.pi, np.pi, 6), rng.uniform(-3, 3, 6),
                         rng.normal(size=6))
    pairs = [(fast.forward_dynamics(chain, theta, omega, tau),
              ch.forward_dynamics(chain, theta, omega, tau)),
             (fast.mass_matrix(chain, theta), ch.mass_matrix(chain, theta)),
             (fast.coriolis_matrix(chain, theta, omega), ch.coriolis_matrix(chain, theta, omega)),
             (fast.inverse_dynamics(chain, theta, omega, tau),
              ch.inverse_dynamics(chain, theta, omega, tau)),
             (np.array(fast.energies(chain, theta, omega)),
              np.array([ch.kinetic_energy(chain, theta, omega),
                        ch.potential_energy(chain, theta)])),
             (fast.hand_jacobian(chain, theta), ch.hand_jacobian(chain, theta))]
    for ours, theirs in pairs:
        assert ours.shape == theirs.shape
        assert error(ours, theirs) < 1e-14
    assert (fast.energies(chain, theta, omega)[1] == 0.0) == (gravity == 0.0)
    with pytest.raises(ValueError, match=r"theta must be \(6,\) for this 6-link arm, got \(5,\)"):
        fast.mass_matrix(chain, theta[:5])
