"""Forward and inverse kinematics, and the hand Jacobian."""

import numpy as np
import pytest

from armlib import kinematics


def _reachable_points(arm, n=200, seed=0):
    rng = np.random.default_rng(seed)
    r = rng.uniform(abs(arm.L1 - arm.L2) + 1e-3, arm.L1 + arm.L2 - 1e-3, n)
    phi = rng.uniform(-np.pi, np.pi, n)
    return np.stack([r * np.cos(phi), r * np.sin(phi)], -1)


@pytest.mark.parametrize("elbow", ["positive", "negative"])
def test_forward_of_inverse_is_identity(arm, elbow):
    p = _reachable_points(arm)
    theta = kinematics.inverse(arm, p, elbow=elbow)
    assert np.all(theta[:, 1] >= 0) if elbow == "positive" else np.all(theta[:, 1] <= 0)
    _, hand = kinematics.forward(arm, theta)
    np.testing.assert_allclose(hand, p, atol=1e-12)


def test_inverse_of_forward_recovers_angles(arm):
    theta = np.array([[np.pi / 4, np.pi / 2], [0.3, 2.0], [-1.0, 0.5]])
    _, hand = kinematics.forward(arm, theta)
    np.testing.assert_allclose(kinematics.inverse(arm, hand), theta, atol=1e-12)


def test_forward_elbow_has_upper_arm_length(arm):
    elbow, hand = kinematics.forward(arm, np.array([[0.4, 1.1]]))
    assert np.linalg.norm(elbow) == pytest.approx(arm.L1)
    assert np.linalg.norm(hand - elbow) == pytest.approx(arm.L2)


@pytest.mark.parametrize("point", [(0.7, 0.0), (0.0, 0.01), (0.5, 0.5)])
def test_unreachable_point_raises(arm, point):
    with pytest.raises(kinematics.UnreachableError, match="outside the reachable annulus"):
        kinematics.inverse(arm, np.array(point))


def test_jacobian_matches_finite_differences(arm):
    theta = np.random.default_rng(3).uniform(-2, 2, (20, 2))
    h = 1e-6
    fd = np.stack([(kinematics.forward(arm, theta + h * e)[1]
                    - kinematics.forward(arm, theta - h * e)[1]) / (2 * h)
                   for e in np.eye(2)], -1)
    np.testing.assert_allclose(kinematics.jacobian(arm, theta), fd, atol=1e-9)


def test_hand_acceleration_matches_finite_differences(arm):
    rng = np.random.default_rng(4)
    theta, omega, acc = rng.normal(size=(3, 10, 2))
    h = 1e-5

    def velocity(s):  # along theta(s) = theta + omega s + acc s^2 / 2
        return kinematics.hand_velocity(arm, theta + omega * s + 0.5 * acc * s * s, omega + acc * s)

    fd = (velocity(h) - velocity(-h)) / (2 * h)
    np.testing.assert_allclose(kinematics.hand_acceleration(arm, theta, omega, acc), fd, atol=1e-7)
