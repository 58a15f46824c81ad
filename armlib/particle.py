"""Bootstrap particle filter: the non-Gaussian reference for the ensemble Kalman filters.

The sequential importance resampling filter of Gordon, Salmond & Smith (1993, "Novel approach
to nonlinear/non-Gaussian Bayesian state estimation", IEE Proc. F 140(2)) with the transition
density as proposal. Same conventions as ``armlib.filters``: particles (..., P, n) in rows,
any leading batch shape (Monte Carlo seeds), one analysis after each transition. At step k:

    x_i <- f(x_i, k) + w_i,   w_i ~ N(0, Q)                          (proposal = prior)
    log W_i <- log W_i - 1/2 |L^-1 (z_k - H x_i)|^2,   R = L L^T     (Gaussian likelihood)
    W_i <- exp(log W_i - max log W) / sum(...)                      (normalised, stable)
    mean = sum W_i x_i,   sd = sqrt(sum W_i (x_i - mean)^2)          (reported estimate)
    ESS = 1 / sum W_i^2;  if ESS < threshold * P: systematic resampling, W_i <- 1/P

Systematic resampling (Kitagawa 1996; Carpenter, Clifford & Fearnhead 1999): one uniform
u ~ U[0, 1) per batch member, positions (u + j) / P, j = 0 .. P-1, and particle i is chosen
as often as positions fall in [c_{i-1}, c_i) of the cumulative weights c. For a whole batch
at once the cumulative weights are searched as complex numbers b + i c (numpy orders complex
numbers by real, then imaginary part), so batch member b's positions only ever meet its own
weights: no float offset, hence a batch gives the single runs' numbers bit for bit.

A singular Q (here: no noise on the angles) means resampled copies share their angles; they
separate again at the next step through their velocities, theta <- theta + dt omega, so the
angle spread does not collapse for good. The velocities are the weak point: with the arm's
tiny process noise (0.001 rad/s per step against a first-guess spread of 1 rad/s) resampled
copies separate by sqrt(Q) only, the cloud impoverishes, and the plain filter converges very
slowly in P (on the free arm, 10 seeds, omega RMSE after 1 s: 0.032 / 0.020 rad/s at
P = 10^4 against 0.0057 / 0.0036 for the EKF, UKF and EnKF). Roughening (Gordon et al. 1993,
section 4) cures that: ``roughening=K`` adds after each resampling a jitter N(0, s_j^2) with
s_j = K E_j P^(-1/n) per component j, E_j the component's range over the resampled particles;
with Gordon's K = 0.2 the PF reaches the EKF's RMSE from P ~ 3000 on. It is off by default
(K = 0: the textbook bootstrap filter, which converges to the exact posterior as P grows;
roughening adds a little spread of its own and is a tuning choice).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from armlib.analysis import FilterError
from armlib.assimilation import Assimilation, Transition, noise_factor

__all__ = ["ParticleStep", "particle_filter", "run", "systematic_resample"]

METHOD = "pf"


def _generators(rng, batch: tuple[int, ...]) -> list[np.random.Generator]:
    """One Generator per batch member (a single Generator for an unbatched run)."""
    count = int(np.prod(batch)) if batch else 1
    if isinstance(rng, np.random.Generator):
        if count != 1:
            raise ValueError(f"a batch of {count} particle sets needs a sequence of {count} "
                             "Generators")
        return [rng]
    rngs = list(rng)
    if len(rngs) != count or not all(isinstance(g, np.random.Generator) for g in rngs):
        raise ValueError(f"rng must be a Generator or a sequence of {count} numpy Generators")
    return rngs


def systematic_resample(weights: np.ndarray, uniforms: np.ndarray) -> np.ndarray:
    """Indices (B, P) of systematic resampling of normalised weights (B, P), one u (B,) each.

    Positions (u_b + j) / P are located in the cumulative weights of their own row with one
    ``searchsorted`` for all rows: row b's cumulative weights c become the complex keys
    b + i c (sorted lexicographically), exact for any number of rows.
    """
    rows, count = weights.shape
    cum = np.cumsum(weights, axis=-1)
    cum[:, -1] = 1.0  # the last bin closes at 1 whatever the rounding of the sum
    row = np.arange(rows, dtype=float)[:, None]
    keys = (row + 1j * cum).ravel()
    positions = (row + 1j * ((uniforms[:, None] + np.arange(count)) / count)).ravel()
    flat = np.searchsorted(keys, positions, side="right").reshape(rows, count)
    return np.minimum(flat - np.arange(rows)[:, None] * count, count - 1)


class ParticleStep:
    """One step of the bootstrap particle filter, the loop body of ``particle_filter``.

    ``step = ParticleStep(H, Q, R, rngs, count, resample_threshold=..., roughening=...)``,
    then for each step k ``particles, log_w, mean, spread = step(transition, particles, log_w,
    k, z)`` with particles (B, P, n) and log weights (B, P) of the B batch members (one
    Generator each in ``rngs``), z (B, m); mean and spread (B, n) the weighted posterior
    mean and standard deviation before resampling. ``transition(x (*batch, P, n), k)`` is
    called on the particles in the batch shape ``batch``. The arguments are never changed in
    place (new arrays are returned); the Generators draw as ``particle_filter`` says. Raises
    FilterError (the arguments untouched, the Generators advanced by the step's draws).
    """

    def __init__(self, H: np.ndarray, Q: np.ndarray, R: np.ndarray,
                 rngs: Sequence[np.random.Generator], count: int, *,
                 batch: tuple[int, ...] = (), resample_threshold: float = 0.5,
                 roughening: float = 0.0):
        if not 0.0 <= resample_threshold <= 1.0:
            raise ValueError(f"resample_threshold must be in [0, 1], got {resample_threshold}")
        self.H, self.rngs, self.count, self.batch = H, list(rngs), count, batch
        self.resample_threshold, self.roughening = resample_threshold, roughening
        self.q_factor = noise_factor(Q)
        self.r_inv_factor = np.linalg.inv(np.linalg.cholesky(R))    # L^-1, R = L L^T
        self.draws = np.empty((len(self.rngs), count, self.q_factor.shape[1]))
        self.uniforms = np.empty(len(self.rngs))

    def initial_log_weights(self) -> np.ndarray:
        """Equal weights (B, P) in logs: the first guess's."""
        return np.full((len(self.rngs), self.count), -np.log(self.count))

    def __call__(self, transition: Transition, particles: np.ndarray, log_w: np.ndarray,
                 k: int, z: np.ndarray,
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Step k: (particles (B, P, n), log_w (B, P)) with z (B, m) -> (particles, log_w,
        mean (B, n), spread (B, n))."""
        rngs, count, draws, uniforms = self.rngs, self.count, self.draws, self.uniforms
        rows, _, n = particles.shape
        for b, g in enumerate(rngs):  # a loop over seeds for the draws only
            g.standard_normal(out=draws[b])
            uniforms[b] = g.random()
        forecast = transition(particles.reshape(self.batch + (count, n)), k).reshape(
            rows, count, n)
        flat = forecast + draws @ self.q_factor.T
        if not np.all(np.isfinite(flat)):
            raise FilterError(METHOD, k, "forecast particles are not finite (NaN or inf)")
        y = (z[:, None, :] - flat @ self.H.T) @ self.r_inv_factor.T   # L^-1 (z - H x_i)
        with np.errstate(over="ignore"):  # an overflow is -inf: caught just below
            log_w = log_w - 0.5 * np.sum(y * y, axis=-1)
        top = log_w.max(axis=-1, keepdims=True)
        if not np.all(np.isfinite(top)):
            raise FilterError(METHOD, k, "all particle weights vanished (likelihood underflow)")
        w = np.exp(log_w - top)
        w /= w.sum(axis=-1, keepdims=True)
        with np.errstate(divide="ignore"):  # a weight that underflowed is log 0 = -inf
            log_w = np.log(w)
        mu = np.sum(w[..., None] * flat, axis=-2)
        sd = np.sqrt(np.sum(w[..., None] * (flat - mu[:, None, :]) ** 2, axis=-2))
        ess = 1.0 / np.sum(w * w, axis=-1)
        redo = np.flatnonzero(ess < self.resample_threshold * count)
        if redo.size:
            idx = systematic_resample(w[redo], uniforms[redo])
            chosen = np.take_along_axis(flat[redo], idx[..., None], axis=-2)
            if self.roughening > 0.0:
                width = chosen.max(axis=-2, keepdims=True) - chosen.min(axis=-2, keepdims=True)
                jitter = np.stack([rngs[b].standard_normal((count, n)) for b in redo])
                chosen = chosen + self.roughening * width * count ** (-1.0 / n) * jitter
            flat[redo] = chosen
            log_w[redo] = -np.log(count)
        return flat, log_w, mu, sd


def particle_filter(
    transition: Transition,
    H: np.ndarray,
    Q: np.ndarray,
    R: np.ndarray,
    ensemble: np.ndarray,
    observations: np.ndarray,
    rng: np.random.Generator | Sequence[np.random.Generator],
    *,
    resample_threshold: float = 0.5,
    roughening: float = 0.0,
    keep_ensembles: bool = False,
) -> Assimilation:
    """Bootstrap particle filter over T observations: ``ParticleStep`` step after step.

    transition(x (..., P, n), k) -> (..., P, n) deterministic (the filter adds w ~ N(0, Q));
    H: (m, n); Q: (n, n) PSD, may be singular (``filters.noise_factor``); R: (m, m) SPD;
    ensemble: (..., P, n) the initial particles (the first guess), equally weighted;
    observations: (..., T, m); rng: a Generator, or one Generator per batch member.
    resample_threshold: resample when ESS < threshold * P (0: never, 1: every step).
    roughening: K of Gordon et al.'s roughening after resampling (0: none, the default).
    keep_ensembles: also return the particles after each step (resampled or not; their weights
    are not returned).

    Random numbers, per step and batch member, from that member's Generator only and in this
    order: P x rank(Q) standard normals, one uniform (drawn whether or not the member
    resamples), then, with roughening and resampling, P x n standard normals.

    Returns an Assimilation("pf"): mean and spread (..., T, n) are the weighted posterior mean
    and standard deviation after each analysis, before resampling. Raises FilterError on a
    non-finite forecast or when every weight underflows (no particle explains z_k).
    """
    particles = np.array(ensemble, dtype=float)
    observations = np.asarray(observations, dtype=float)
    H, Q, R = (np.asarray(a, dtype=float) for a in (H, Q, R))
    *batch, count, n = particles.shape
    batch = tuple(batch)
    m = H.shape[0]
    if count < 1:
        raise ValueError("a particle filter needs at least one particle")
    if H.shape != (m, n) or Q.shape != (n, n) or R.shape != (m, m):
        raise ValueError(
            f"shapes do not fit: particles (..., P, {n}), H {H.shape}, Q {Q.shape}, R {R.shape}"
        )
    if observations.shape[:-2] != batch or observations.shape[-1] != m:
        raise ValueError(f"observations must be {batch + ('T', m)}, got {observations.shape}")
    rngs = _generators(rng, batch)
    step = ParticleStep(H, Q, R, rngs, count, batch=batch,
                        resample_threshold=resample_threshold, roughening=roughening)
    rows = len(rngs)
    steps = observations.shape[-2]
    flat = particles.reshape(rows, count, n)
    z_flat = observations.reshape(rows, steps, m)
    log_w = step.initial_log_weights()
    mean = np.empty((rows, steps, n))
    spread = np.empty((rows, steps, n))
    kept = np.empty((rows, steps, count, n)) if keep_ensembles else None
    for k in range(steps):  # a loop over time
        flat, log_w, mean[:, k], spread[:, k] = step(transition, flat, log_w, k, z_flat[:, k])
        if kept is not None:
            kept[:, k] = flat
    shape = batch + (steps, n)
    return Assimilation(
        method=METHOD,
        mean=mean.reshape(shape),
        spread=spread.reshape(shape),
        ensembles=None if kept is None else kept.reshape(batch + (steps, count, n)),
    )


def run(transition: Transition, H: np.ndarray, Q: np.ndarray, R: np.ndarray,
        ensemble: np.ndarray, observations: np.ndarray,
        rng: np.random.Generator | Sequence[np.random.Generator], **options) -> Assimilation:
    """Registry adapter: ``particle_filter`` with the first-guess ensemble as particles."""
    return particle_filter(transition, H, Q, R, ensemble, observations, rng, **options)
