"""Scenarios, and the filters on the arm itself."""

import numpy as np
import pytest

from armlib import experiment, kinematics
from armlib.scenario import minimum_jerk, simulate


def test_minimum_jerk_profile_boundaries():
    g, dg, ddg = minimum_jerk(np.array([-1.0, 0.0, 0.5, 1.0, 2.0]))
    np.testing.assert_allclose(g, [0, 0, 0.5, 1, 1])
    np.testing.assert_allclose(dg, [0, 0, 1.875, 0, 0])
    np.testing.assert_allclose(ddg, [0, 0, 0, 0, 0], atol=1e-12)


def test_reach_inverse_dynamics_follow_the_planned_path(setup):
    # Without noise, the torque from inverse dynamics drives the arm along the minimum-jerk
    # hand path: the only error left is RK4's.
    sc = setup.scenario("reach")
    x = np.empty((sc.steps + 1, 4))
    x[0] = sc.x0
    for k in range(sc.steps):
        x[k + 1] = sc.transition(x[k], k)
    _, hand = kinematics.forward(sc.arm, x[:, :2])
    assert np.abs(hand - sc.desired_hand).max() < 1e-5
    # the reaches move the hand 15 cm and come back, with human-like joint speeds
    assert np.linalg.norm(sc.desired_hand - sc.desired_hand[0], axis=1).max() == pytest.approx(
        0.15, abs=1e-3)
    assert 1.0 < np.abs(x[:, 2:]).max() < 3.5


def test_free_scenario_has_zero_torque_and_the_paper_start(setup):
    sc = setup.scenario("free")
    assert sc.tau_stages is None and sc.steps == 1000
    np.testing.assert_allclose(sc.x0, [np.pi / 4, np.pi / 2, 1.0, -1.0])


def test_simulated_measurements_have_the_stated_noise(setup):
    sc = setup.scenario("free")
    truth = simulate(sc, setup.noise, np.random.default_rng(0))
    residual = truth.z - truth.x[:, :2]
    np.testing.assert_allclose(residual.std(0), 0.005, rtol=0.1)
    assert np.all(np.diff(truth.x[:, :2], axis=0) != 0)


def test_simulate_batch_equals_single(setup):
    sc = setup.scenario("reach", duration=0.5)
    gens = [np.random.default_rng(s) for s in (3, 4)]
    batch = simulate(sc, setup.noise, gens)
    single = simulate(sc, setup.noise, np.random.default_rng(4))
    np.testing.assert_array_equal(batch.x[1], single.x)
    np.testing.assert_array_equal(batch.z[1], single.z)


@pytest.mark.slow
@pytest.mark.parametrize("method", ["enkf", "enkf_sr"])
def test_filters_on_the_free_arm_with_300_members(setup, method):
    out = experiment.run(setup, "free", method, 300, seed=1)
    rmse, rms = out.scores["rmse"], out.scores["rms_truth"]
    assert np.all(rmse[2:] < 0.25 * rms[2:]), (rmse, rms)
    assert np.all(rmse[2:] < 0.1)              # rad/s: the paper's order of magnitude
    # One run's ratio scatters (0.55 to 2.3 over seeds: its errors are correlated in time), so
    # the consistency of the spread is judged pooled over 12 seeds, where it must be near 1.
    batch = experiment.run_batch(setup, "free", method, 300, list(range(1, 13)))
    pooled = np.mean(batch.scores["rmse"] ** 2, 0) / np.mean(batch.scores["spread"] ** 2, 0)
    assert np.all((pooled > 0.75) & (pooled < 1.33)), pooled
    single = out.scores["consistency"][2:]
    assert np.all((single > 0.5) & (single < 2.5)), single


def test_run_batch_equals_single_runs_seed_by_seed(setup):
    seeds = [5, 6, 7]
    batch = experiment.run_batch(setup, "free", "enkf_sr", 20, seeds, duration=0.3)
    for i, s in enumerate(seeds):
        single = experiment.run(setup, "free", "enkf_sr", 20, s, duration=0.3)
        np.testing.assert_array_equal(batch.result.mean[i], single.result.mean)
        np.testing.assert_array_equal(batch.scores["rmse"][i], single.scores["rmse"])


def test_same_seed_same_bytes_paired_truth(setup):
    a = experiment.run(setup, "free", "enkf", 30, seed=9, duration=0.5)
    b = experiment.run(setup, "free", "enkf", 30, seed=9, duration=0.5)
    c = experiment.run(setup, "free", "enkf_sr", 30, seed=9, duration=0.5)
    d = experiment.run(setup, "free", "enkf", 30, seed=10, duration=0.5)
    assert a.result.mean.tobytes() == b.result.mean.tobytes()
    # common random numbers: another method sees the same truth and measurements
    assert a.truth.z.tobytes() == c.truth.z.tobytes()
    assert not np.array_equal(a.truth.z, d.truth.z)
    assert not np.array_equal(a.result.mean, d.result.mean)
