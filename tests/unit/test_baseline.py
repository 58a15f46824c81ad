"""The no-filter baseline: a causal Savitzky-Golay derivative of the measured angles."""

import numpy as np
import pytest

from armlib.arm import Arm
from armlib.baseline import ORDER, WINDOW, causal_savgol, derivative_baseline, run
from armlib.scenario import Noise, make_free

DT, SIGMA = 0.01, 0.005
T = np.arange(1, 501) * DT
OMEGA, AMP = 2 * np.pi * 0.5, 0.5   # 0.5 Hz, 0.5 rad: peak rate 1.57 rad/s
ANGLES = np.stack([AMP * np.sin(OMEGA * T), AMP * np.cos(OMEGA * T)], -1)
RATES = np.stack([AMP * OMEGA * np.cos(OMEGA * T), -AMP * OMEGA * np.sin(OMEGA * T)], -1)
H, R = np.eye(2, 4), SIGMA**2 * np.eye(2)


def test_polynomials_of_the_fit_degree_are_exact():
    q = (1.0 + 2.0 * T + 3.0 * T**2)[:, None]
    rate, _ = causal_savgol(q, DT)
    np.testing.assert_allclose(rate[ORDER:, 0], (2.0 + 6.0 * T)[ORDER:], rtol=1e-9)
    value, _ = causal_savgol(q, DT, deriv=0)
    np.testing.assert_allclose(value[:, 0], q[:, 0], rtol=1e-12)


def test_noise_free_sine_rate_is_close():
    res = derivative_baseline(H, R, ANGLES, DT)
    np.testing.assert_array_equal(res.mean[:, :2], ANGLES)  # raw angles
    error = np.abs(res.mean[WINDOW:, 2:] - RATES[WINDOW:])
    assert error.max() < 0.05 * AMP * OMEGA, error.max()   # the jerk's bias: ~4 % here


def test_noisy_sine_error_is_bounded_and_spread_is_the_noise_part():
    rng = np.random.default_rng(0)
    z = ANGLES + SIGMA * rng.standard_normal((20,) + ANGLES.shape)   # a batch of 20
    res = derivative_baseline(H, R, z, DT)
    assert res.mean.shape == res.spread.shape == (20, 500, 4)
    error = res.mean[:, WINDOW:, 2:] - RATES[WINDOW:]
    assert np.sqrt(np.mean(error**2)) < 0.1
    # the error's scatter over seeds is the stated spread (noise gain x sigma)
    scatter = error.std(axis=0, ddof=1).mean()
    assert abs(scatter / res.spread[0, -1, 2] - 1.0) < 0.1
    assert res.spread[0, -1, 2] < 0.1 * SIGMA * np.sqrt(2) / DT  # >10x below a plain difference
    assert np.isnan(res.spread[0, 0, 2]) and np.all(np.isfinite(res.spread[:, 1:]))


def test_causal_future_measurements_do_not_change_the_past():
    rng = np.random.default_rng(1)
    z = ANGLES + SIGMA * rng.standard_normal(ANGLES.shape)
    changed = z.copy()
    changed[200:] += rng.standard_normal(changed[200:].shape)
    for smooth in (False, True):
        a = derivative_baseline(H, R, z, DT, smooth_angles=smooth)
        b = derivative_baseline(H, R, changed, DT, smooth_angles=smooth)
        assert a.mean[:200].tobytes() == b.mean[:200].tobytes()
        assert not np.array_equal(a.mean[200], b.mean[200])


def test_batch_equals_single_runs():
    z = ANGLES + SIGMA * np.random.default_rng(2).standard_normal((3,) + ANGLES.shape)
    batch = derivative_baseline(H, R, z, DT)
    for b in range(3):
        np.testing.assert_allclose(batch.mean[b], derivative_baseline(H, R, z[b], DT).mean,
                                   rtol=1e-14, atol=1e-14)


def test_adapter_takes_dt_from_the_transition(arm: Arm):
    f = make_free(arm, (0.0, 1.0), (0.0, 0.0), DT, 1.0).transition
    noise = Noise()
    a = run(f, noise.H, noise.Q, noise.R, np.zeros((5, 4)), ANGLES, None)
    b = derivative_baseline(noise.H, noise.R, ANGLES, DT)
    np.testing.assert_array_equal(a.mean, b.mean)
    assert a.method == "baseline"
    with pytest.raises(ValueError, match="needs dt"):
        run(lambda x, k: x, noise.H, noise.Q, noise.R, np.zeros((5, 4)), ANGLES, None)
    with pytest.raises(ValueError, match=r"H = \[I, 0\]"):
        derivative_baseline(np.eye(2, 4)[::-1], noise.R, ANGLES, DT)
