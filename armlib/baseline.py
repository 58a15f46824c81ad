"""No-filter baseline: velocities differentiated from the measured angles, causally.

What an engineer without a model would do: take the encoder angles as they come and
differentiate them with a causal Savitzky-Golay filter (Savitzky & Golay 1964; the end-point,
"real-time" form, e.g. Schafer 2011, "What is a Savitzky-Golay filter?", IEEE SP Mag.):
at each step k fit a polynomial of degree p by least squares to the last W measurements
z_{k-W+1} .. z_k and take its derivative at t_k. That is an FIR filter,

    omega_hat_k = sum_{j=0}^{W-1} c_j z_{k-j},   c = scipy.signal.savgol_coeffs(W, p,
                  deriv=1, delta=dt, pos=W-1, use="conv"),

applied with ``scipy.signal.lfilter`` along time: causal by construction (omega_hat_k depends
on z_0 .. z_k only). For the first W - 1 steps the window is the samples so far (degree
min(p, k)); at k = 0 there is no derivative, the estimate is 0.

Defaults p = 2, W = 21 (0.2 s at dt = 0.01 s). White angle noise sigma gives a velocity noise
sigma sqrt(sum c_j^2): with sigma = 0.005 rad that is 0.069 rad/s for (2, 21), against
sigma sqrt(2) / dt = 0.71 rad/s for a plain finite difference. A quadratic is exact under
constant angular acceleration, so the error left is from the jerk over the window; a longer
window or a line (p = 1) lowers the noise but lags: on the free arm (slow, damped) (1, 31)
and (2, 51) reach ~0.02 rad/s, on the reaching arm (0.7 s moves) they give 0.3-0.5 rad/s,
while (2, 21) gives ~0.07 (free) and ~0.1-0.14 rad/s (reach). (2, 21) is the compromise.

The result has the shape of ``assimilation.Assimilation``: mean (..., T, n) is [angles, velocities],
the angles being the measurements themselves (or, with ``smooth_angles``, the end-point value
of the same fit). spread is the measurement-noise part of the error only, sqrt(diag R) for
raw angles and sqrt(sum c_j^2) sqrt(R_ii) for the fitted values: an honest lower bound that
leaves out the model (lag) bias; NaN for the velocities at k = 0, where nothing is known.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from armlib.assimilation import Assimilation, Transition

__all__ = ["ORDER", "WINDOW", "BaselineStep", "SavgolStep", "causal_savgol",
           "derivative_baseline", "run"]

#: Default fit: degree 2 over the last 21 samples (0.2 s at dt = 0.01 s); module docstring.
WINDOW, ORDER = 21, 2

METHOD = "baseline"


def _coefficients(length: int, order: int, dt: float, deriv: int) -> np.ndarray:
    """FIR taps c (length,), y_k = sum_j c_j z_{k-j}: the end-point fit over `length` samples."""
    # scipy.signal is imported where it is used: it takes half a second to import, and every
    # process that reads the method registry (a no-op build, too) imports this module.
    from scipy.signal import savgol_coeffs

    if length == 1:
        return np.array([1.0 if deriv == 0 else 0.0])
    return savgol_coeffs(length, min(order, length - 1), deriv=deriv, delta=dt,
                         pos=length - 1, use="conv")


class SavgolStep:
    """The causal Savitzky-Golay value (deriv = 0) or derivative (deriv = 1) at one step k from
    the samples so far: the loop body of ``causal_savgol``.

    ``step = SavgolStep(dt, window=..., order=..., deriv=...)``, then ``estimate, gain =
    step(recent, k)`` with recent (..., j, m) the samples z_{k-j+1} .. z_k, j = min(k + 1,
    window), estimate (..., m) and gain = sqrt(sum c_j^2) of the taps used. A full window is
    ``np.convolve``'s full-overlap value (the sum ``scipy.signal.lfilter`` computes for these
    taps, what this module computed before its step form); the first window - 1 steps use the
    shorter fits of the samples so far.
    """

    def __init__(self, dt: float, *, window: int = WINDOW, order: int = ORDER, deriv: int = 1):
        if window < 1 or order < 0 or (window > 1 and order >= window):
            raise ValueError(f"need window >= 1 and 0 <= order < window, got {window}, {order}")
        if deriv not in (0, 1):
            raise ValueError(f"deriv must be 0 or 1, got {deriv}")
        self.window = window
        self.taps = _coefficients(window, order, dt, deriv)
        start = [_coefficients(k + 1, order, dt, deriv) for k in range(window - 1)]
        self.start_taps = [c[::-1] for c in start]   # c_j pairs with z_{k-j}
        self.gains = [float(np.sqrt(np.sum(c**2))) for c in start]
        self.gain = float(np.sqrt(np.sum(self.taps**2)))

    def __call__(self, recent: np.ndarray, k: int) -> tuple[np.ndarray, float]:
        """Step k: recent (..., min(k + 1, window), m) -> (estimate (..., m), gain)."""
        if k < self.window - 1:  # start-up: the samples seen so far
            return np.einsum("j,...jm->...m", self.start_taps[k], recent), self.gains[k]
        rows = np.moveaxis(recent, -2, -1)                          # (..., m, window)
        flat = rows.reshape(-1, self.window)
        taps = self.taps
        out = np.array([np.convolve(row, taps, "valid")[0] for row in flat])  # per channel
        return out.reshape(rows.shape[:-1]), self.gain


def causal_savgol(signal: np.ndarray, dt: float, *, window: int = WINDOW, order: int = ORDER,
                  deriv: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """Causal Savitzky-Golay value (deriv = 0) or derivative (deriv = 1) of signal (..., T, m).

    Returns (estimate (..., T, m), gain (T,)): gain_k = sqrt(sum c_j^2) of the taps used at k,
    the factor from white noise on the signal to noise on the estimate (0 at k = 0 for
    deriv = 1, where the estimate is 0). Vectorized over the batch, the m channels and time
    (one ``scipy.signal.lfilter`` over the full windows: a whole run is not a Python loop
    over ``SavgolStep``, which is two hundred times slower); the loop is over the first
    window - 1 (start-up) steps only, ``SavgolStep``'s. ``SavgolStep``'s full-window sum is
    the same to the bit (tests/unit/test_online.py), except for a horizon of exactly
    ``window`` steps, where lfilter sums its last value in the opposite order.
    """
    step = SavgolStep(dt, window=window, order=order, deriv=deriv)
    z = np.asarray(signal, dtype=float)
    steps = z.shape[-2]
    from scipy.signal import lfilter  # see _coefficients

    out = lfilter(step.taps, 1.0, z, axis=-2)
    gain = np.full(steps, step.gain)
    for k in range(min(window - 1, steps)):  # start-up: the samples seen so far
        out[..., k, :], gain[k] = step(z[..., : k + 1, :], k)
    return out, gain


class BaselineStep:
    """One step of the no-filter estimate: the loop body of ``derivative_baseline``.

    ``step = BaselineStep(H, R, dt, window=..., order=..., smooth_angles=...)``, then ``mean,
    spread = step(recent, k)`` with recent (..., j, m) the measurements z_{k-j+1} .. z_k,
    j = min(k + 1, window); mean, spread (..., 2m) as ``derivative_baseline``'s at step k.
    """

    def __init__(self, H: np.ndarray, R: np.ndarray, dt: float, *, window: int = WINDOW,
                 order: int = ORDER, smooth_angles: bool = False):
        H, R = np.asarray(H, dtype=float), np.asarray(R, dtype=float)
        m = H.shape[0]
        if H.shape != (m, 2 * m) or not np.array_equal(H, np.eye(m, 2 * m)):
            raise ValueError(f"the baseline needs H = [I, 0] of shape ({m}, {2 * m}), state "
                             "[measured, their rates]")
        if R.shape != (m, m):
            raise ValueError(f"R ({m}, {m}) expected, got {R.shape}")
        self.m, self.window = m, window
        self.sigma = np.sqrt(np.diag(R))
        self.rate = SavgolStep(dt, window=window, order=order, deriv=1)
        self.angle = SavgolStep(dt, window=window, order=order, deriv=0) if smooth_angles \
            else None

    def __call__(self, recent: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
        """Step k: recent (..., min(k + 1, window), m) -> (mean (..., 2m), spread (..., 2m))."""
        rates, rate_gain = self.rate(recent, k)
        if self.angle is None:
            angles, angle_gain = recent[..., -1, :].copy(), 1.0
        else:
            angles, angle_gain = self.angle(recent, k)
        rate_sd = rate_gain * self.sigma
        if k == 0:
            rate_sd = np.full(self.m, np.nan)
        mean = np.concatenate([angles, rates], axis=-1)
        spread = np.concatenate([angle_gain * self.sigma, rate_sd], axis=-1)
        return mean, np.array(np.broadcast_to(spread, mean.shape))


def derivative_baseline(
    H: np.ndarray,
    R: np.ndarray,
    observations: np.ndarray,
    dt: float,
    *,
    window: int = WINDOW,
    order: int = ORDER,
    smooth_angles: bool = False,
) -> Assimilation:
    """The no-filter estimate of x = [q, dq/dt] from z = q + v (module docstring):
    ``BaselineStep``'s numbers for every step at once.

    H: (m, 2m), must be [I, 0] (the measured components are the first m, their rates the
    last m); R: (m, m); observations (..., T, m); dt: the sampling step (s).
    Returns an Assimilation("baseline"): mean (..., T, 2m), spread (..., T, 2m) (noise part).
    """
    # BaselineStep checks H and R
    step = BaselineStep(H, R, dt, window=window, order=order, smooth_angles=smooth_angles)
    z = np.asarray(observations, dtype=float)
    m = step.m
    if z.shape[-1] != m:
        raise ValueError(f"observations (..., T, {m}) expected, got {z.shape}")
    # BaselineStep's formulas over the whole run at once (causal_savgol: vectorized in time)
    rates, rate_gain = causal_savgol(z, dt, window=window, order=order, deriv=1)
    if smooth_angles:
        angles, angle_gain = causal_savgol(z, dt, window=window, order=order, deriv=0)
    else:
        angles, angle_gain = z.copy(), np.ones(z.shape[-2])
    rate_sd = rate_gain[:, None] * step.sigma
    rate_sd[0] = np.nan
    spread = np.concatenate([angle_gain[:, None] * step.sigma, rate_sd], axis=-1)
    mean = np.concatenate([angles, rates], axis=-1)
    return Assimilation(method=METHOD, mean=mean,
                        spread=np.array(np.broadcast_to(spread, mean.shape)))


def run(transition: Transition, H: np.ndarray, Q: np.ndarray, R: np.ndarray,
        ensemble: np.ndarray, observations: np.ndarray,
        rng: np.random.Generator | Sequence[np.random.Generator] | None = None, *,
        dt: float | None = None, **options) -> Assimilation:
    """Registry adapter: the baseline ignores the model, Q, the first guess and rng.

    dt defaults to ``transition.dt`` (an ``ArmTransition``'s step); options go to
    ``derivative_baseline`` (window, order, smooth_angles).
    """
    if dt is None:
        dt = getattr(transition, "dt", None)
        if dt is None:
            raise ValueError("the baseline needs dt: pass dt= or a transition with a .dt")
    return derivative_baseline(H, R, observations, float(dt), **options)
