"""Physics of the arm model (paper section 2)."""

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from armlib.arm import (
    coriolis_matrix,
    inverse_mass_matrix,
    kinetic_energy,
    mass_matrix,
    omega_dot,
    omega_dot_as_printed,
    rk4_step,
    state_derivative,
)

THETA2 = np.linspace(-np.pi, np.pi, 721)


def test_derived_constants_match_design(arm):
    # design.md section 1: alpha = 0.160, beta = 0.048, delta = 0.045 kg m^2
    assert arm.alpha == pytest.approx(0.160, abs=5e-4)
    assert arm.beta == pytest.approx(0.048, abs=1e-12)
    assert arm.delta == pytest.approx(0.045, abs=5e-5)


def test_mass_matrix_symmetric_positive_definite(arm):
    m = mass_matrix(arm, THETA2)
    assert m.shape == (THETA2.size, 2, 2)
    np.testing.assert_array_equal(m, np.swapaxes(m, -1, -2))
    assert np.linalg.eigvalsh(m).min() > 0.0


def test_closed_form_inverse_equals_numpy(arm):
    np.testing.assert_allclose(inverse_mass_matrix(arm, THETA2),
                               np.linalg.inv(mass_matrix(arm, THETA2)), rtol=1e-13, atol=1e-12)


def test_omega_dot_solves_the_equation_of_motion(arm):
    rng = np.random.default_rng(0)
    theta, omega, tau = rng.normal(size=(3, 50, 2))
    acc = omega_dot(arm, theta, omega, tau)
    m = mass_matrix(arm, theta[:, 1])
    c = coriolis_matrix(arm, theta[:, 1], omega)
    residual = (np.einsum("kij,kj->ki", m, acc) + np.einsum("kij,kj->ki", c, omega)
                + omega @ arm.B_matrix.T - tau)
    np.testing.assert_allclose(residual, 0.0, atol=1e-12)


def test_mdot_minus_2c_is_skew_symmetric(arm):
    # The Lagrangian structure that makes the damping the only source of energy change.
    rng = np.random.default_rng(1)
    theta, omega = rng.normal(size=(2, 20, 2))
    mdot = -2 * arm.beta * np.sin(theta[:, 1])[:, None, None] * omega[:, 1, None, None] * (
        np.array([[1.0, 0.5], [0.5, 0.0]]))
    n = mdot - 2 * coriolis_matrix(arm, theta[:, 1], omega)
    np.testing.assert_allclose(n, -np.swapaxes(n, -1, -2), atol=1e-14)


def _integrate(f, x0, dt, steps):
    xs = [x0]
    for _ in range(steps):
        xs.append(rk4_step(f, xs[-1], 0.0, dt))
    return np.array(xs)


def test_free_arm_loses_energy_and_printed_sign_gains_it(arm):
    x0 = np.array([np.pi / 4, np.pi / 2, 1.0, -1.0])
    correct = _integrate(lambda x, _t: state_derivative(arm, x), x0, 0.01, 500)
    energy = kinetic_energy(arm, correct)
    assert np.all(np.diff(energy) <= 1e-15)
    assert energy[-1] < 0.5 * energy[0]

    def printed(x, _t):
        return np.concatenate([x[2:], omega_dot_as_printed(arm, x[:2], x[2:])])

    wrong = _integrate(printed, x0, 0.01, 500)
    assert kinetic_energy(arm, wrong)[-1] > 2.0 * energy[0]


def test_rk4_converges_at_fourth_order(arm):
    x0 = np.array([np.pi / 4, np.pi / 2, 1.0, -1.0])
    reference = solve_ivp(lambda _t, x: state_derivative(arm, x), (0.0, 1.0), x0,
                          method="DOP853", rtol=1e-13, atol=1e-13).y[:, -1]
    errors = []
    for dt in (0.05, 0.025, 0.0125):
        x = _integrate(lambda y, _t: state_derivative(arm, y), x0, dt, int(round(1.0 / dt)))[-1]
        errors.append(np.abs(x - reference).max())
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert np.all((orders > 3.7) & (orders < 4.3)), orders


def test_batch_shapes_are_vectorized(arm):
    x = np.random.default_rng(2).normal(size=(3, 5, 4))
    d = state_derivative(arm, x)
    assert d.shape == (3, 5, 4)
    np.testing.assert_allclose(d[1, 2], state_derivative(arm, x[1, 2]), rtol=1e-15)
