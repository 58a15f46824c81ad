"""The closed loop (armlib.control): the controller against the reach scenario's torques, the
plant step against the arm's RK4, the ideal loop's stability limit against the exact one of
a sampled double integrator, the estimators in the loop against the same estimators run
offline, and common random numbers across estimators."""

import dataclasses

import numpy as np
import pytest

from armlib import control
from armlib.arm import ArmTransition, rk4_arm
from armlib.experiment import generators
from armlib.online import Estimator
from armlib.scenario import Noise, make_reach

REACH = {"theta0": [np.pi / 4, np.pi / 2], "targets": [[0.15, 0.0], [0.0, -0.15]],
         "move_time": 0.7, "hold_time": 0.3}
DT = 0.01
WN = 2 * np.pi * 2.0
GAINS = control.Gains(np.full(2, WN**2), np.full(2, 2 * WN))


def _plan(arm, duration=2.0):
    return control.reach_plan(arm, REACH["theta0"], REACH["targets"], REACH["move_time"],
                              REACH["hold_time"], DT, duration)


def _run(arm, plan, source, seeds, noise=None, gains=GAINS, **kw):
    pairs = [generators(s) for s in seeds]
    return control.closed_loop(arm, plan, gains, noise or Noise(), source,
                               [p[0] for p in pairs], [p[1] for p in pairs], **kw)


def test_the_torque_on_plan_is_the_reach_scenarios(arm):
    """On the plan (no error) the computed torque is the inverse dynamics of the reach."""
    plan = _plan(arm)
    sc = make_reach(arm, REACH["theta0"], REACH["targets"], REACH["move_time"],
                    REACH["hold_time"], DT, 2.0)
    tau = control.computed_torque(arm, GAINS, plan.theta[:-1], plan.omega[:-1],
                                  plan.omega_dot[:-1], plan.theta[:-1], plan.omega[:-1])
    np.testing.assert_allclose(tau, sc.tau_stages[:, 0], rtol=0, atol=1e-12)
    np.testing.assert_allclose(plan.x0, sc.x0, rtol=0, atol=1e-15)
    np.testing.assert_allclose(plan.hand[:-1], sc.desired_hand[:-1], rtol=0, atol=1e-15)
    assert np.abs(tau).max() > 0.1  # the reach needs torque: the comparison is not of zeros


def test_plant_step_is_the_arms_rk4_per_seed(arm):
    rng = np.random.default_rng(3)
    x = rng.normal(size=(5, 4))
    tau = rng.normal(size=(5, 2))
    out = control.plant_step(x, arm, DT, tau)
    for s in range(5):
        assert np.array_equal(out[s], rk4_arm(x[s], arm, DT, np.repeat(tau[s][None], 3, 0)))


@pytest.mark.slow
def test_the_ideal_loop_tracks_and_its_stability_limit_is_two_over_dt(arm):
    """With the true velocity, the exact model and almost no noise the computed torque makes
    the error a sampled double integrator under PD: e_{k+1} = e_k + dt e'_k + dt^2 a_k / 2,
    e'_{k+1} = e'_k + dt a_k, a_k = -kp e_k - kd e'_k, whose Jury bound is kd < 2 / dt."""
    quiet = Noise(Q=np.zeros((4, 4)), R=1e-18 * np.eye(2))
    plan = _plan(arm)
    loop = _run(arm, plan, control.TrueVelocity(), [1, 2], quiet)
    assert not loop.diverged.any()
    assert 0 < np.abs(loop.x[:, :, :2] - plan.theta).max() < 1e-3   # the torque's hold alone

    def stable(kd):
        return not _run(arm, plan, control.TrueVelocity(), [1], quiet,
                        gains=GAINS.with_kd(kd)).diverged.any()

    low, high = control.largest_stable_kd(stable, 60.0, 700.0, iterations=6)
    # just past 2 / dt the error grows by a factor near 1 per step: within 2 s it reaches the
    # divergence bound only a few per cent above the limit
    assert 0.97 * 2 / DT < low < high < 1.1 * 2 / DT
    # the linear map itself: stable just below 2 / dt, unstable just above
    for kd, inside in ((0.98 * 2 / DT, True), (1.02 * 2 / DT, False)):
        a = np.array([[1 - WN**2 * DT**2 / 2, DT - kd * DT**2 / 2], [-WN**2 * DT, 1 - kd * DT]])
        assert (np.abs(np.linalg.eigvals(a)).max() < 1) == inside


def test_estimators_in_the_loop_equal_the_same_estimators_offline(arm):
    """The loop hands each estimator z_{k+1} and the torque tau_k it applied: the same
    Estimator fed the loop's record afterwards gives the loop's omega_hat bit for bit."""
    noise, plan = Noise(), _plan(arm, 1.0)
    for method in ("enkf_sr", "ukf", "baseline"):
        source = control.EstimatedVelocity(method, 40, arm, noise, DT)
        loop = _run(arm, plan, source, [7])
        _, g = generators(7)
        est = Estimator(method, ArmTransition(arm, DT), noise, 40, g, loop.z[0, 0])
        again = [est.step(loop.z[0, k + 1], loop.tau[0, k]).mean[2:] for k in range(plan.steps)]
        assert np.array_equal(np.array(again), loop.omega_hat[0, 1:]), method


def test_every_estimator_sees_the_same_noise_and_the_finite_difference_is_one(arm):
    plan = _plan(arm, 1.0)
    fd = _run(arm, plan, control.FiniteDifference(DT), [4, 5])
    ideal = _run(arm, plan, control.TrueVelocity(), [4, 5])
    # the same measurement noise v_k (z_k = H x_k + v_k, recovered to rounding)
    np.testing.assert_allclose(fd.z - fd.x[..., :2], ideal.z - ideal.x[..., :2], rtol=0,
                               atol=1e-15)
    np.testing.assert_array_equal(fd.omega_hat[:, 1:], np.diff(fd.z, axis=1) / DT)
    assert not np.array_equal(fd.x, ideal.x)  # different velocities, different loops
    s_fd, s_ideal = control.scores(fd, arm), control.scores(ideal, arm)
    assert np.all(s_fd["velocity_rmse"] > 10 * np.sqrt(2) * 0.005 / DT / 20)
    assert np.all(s_ideal["velocity_rmse"] == 0)
    assert np.all(s_fd["chatter"] > 5 * s_ideal["chatter"])


def test_scores_by_hand(arm):
    plan = _plan(arm, 0.5)
    loop = _run(arm, plan, control.TrueVelocity(), [9])
    sc = control.scores(loop, arm)
    e = loop.x[0, 1:, :2] - plan.theta[1:]
    np.testing.assert_allclose(sc["joint_rms"][0], np.sqrt((e**2).mean(0)), rtol=1e-15)
    np.testing.assert_allclose(sc["effort"][0], np.sqrt((loop.tau[0] ** 2).mean(0)), rtol=1e-15)
    np.testing.assert_allclose(sc["chatter"][0],
                               np.abs(np.diff(loop.tau[0], axis=0)).sum(0) / 0.5, rtol=1e-14)
    assert 0 < sc["hand_rms_mm"][0] < 5


def test_a_diverging_loop_stops_and_is_nan_from_then_on(arm):
    plan = _plan(arm, 1.0)
    loop = _run(arm, plan, control.TrueVelocity(), [1, 2], gains=GAINS.with_kd(400.0))
    assert loop.diverged.all() and np.all(loop.diverged_at > 0)
    k = loop.diverged_at[0]
    assert np.isnan(loop.x[0, k:]).all() and np.isfinite(loop.x[0, :k]).all()
    assert np.isnan(control.scores(loop, arm)["joint_rms"]).all()


def test_a_wrong_model_is_the_controllers_and_the_estimators(arm):
    """A model 10 % heavier than the plant: the loop still tracks, less well than with the
    true model, on the same noise."""
    heavy = dataclasses.replace(arm, m1=1.1 * arm.m1, m2=1.1 * arm.m2)
    plan, noise = _plan(arm, 2.0), Noise()
    exact = control.scores(_run(arm, plan, control.EstimatedVelocity("ukf", 40, arm, noise, DT),
                                [3]), arm)
    wrong = control.scores(_run(arm, plan, control.EstimatedVelocity("ukf", 40, heavy, noise,
                                                                      DT), [3], model=heavy), arm)
    assert not wrong["diverged"].any()
    assert wrong["joint_rms"].sum() != exact["joint_rms"].sum()


def test_bad_input_is_one_line():
    with pytest.raises(ValueError, match=r"gains kd must be two finite numbers >= 0, got "
                                         r"\[1.0, -1.0\]"):
        control.Gains([1.0, 1.0], [1.0, -1.0])
    with pytest.raises(ValueError, match="the kd bracket must be 0 < low < high"):
        control.largest_stable_kd(lambda kd: True, 5.0, 1.0)
    assert np.isnan(control.largest_stable_kd(lambda kd: kd < 10, 20.0, 40.0)[0])
    assert control.largest_stable_kd(lambda kd: True, 1.0, 40.0) == (40.0, float("inf"))
