"""A linear-Gaussian test problem shared by the filters' tests: a damped oscillator observed in
position, x = [position, velocity], with the exact Kalman filter as its reference."""

import numpy as np

from armlib.filters import noise_factor

DT = 0.1
F = np.array([[1.0, DT], [-0.4 * DT, 1.0 - 0.1 * DT]])
H = np.array([[1.0, 0.0]])
Q = np.diag([0.0, 0.02**2])  # singular, like the arm's (no noise on the angle)
R = np.array([[0.1**2]])
M0, P0 = np.array([1.0, 0.0]), np.diag([0.2**2, 0.5**2])


def linear(x: np.ndarray, _k: int) -> np.ndarray:
    """The transition x -> F x for (..., n) states."""
    return x @ F.T


def observations(steps: int, seed: int) -> np.ndarray:
    """Measurements (steps, 1) of one truth drawn from the prior, with its own seed."""
    rng = np.random.default_rng(seed)
    x, zs = M0 + rng.standard_normal(2) @ noise_factor(P0).T, []
    for _ in range(steps):
        x = F @ x + noise_factor(Q) @ rng.standard_normal(1)
        zs.append(H @ x + 0.1 * rng.standard_normal(1))
    return np.array(zs)
