"""What every estimator shares: its result, its registry entry, its noise and the step loop.

- ``Assimilation``: a run's result (mean, spread (..., T, n), the ensembles if kept);
- ``Method`` and ``Registry``: an estimator by name (armlib.methods writes the registry);
- ``noise_factor``: a factor of a PSD covariance (singular ones cost no draws);
- ``NoiseStream``: the process and observation noise of every batch member, drawn
  ``NOISE_CHUNK`` steps at a time in a fixed order (the order armlib.compiled's whole run
  draws in too, so both give the same numbers);
- ``NumpyStep``: one assimilation step in numpy (transition + w, checks, analysis, mean and
  spread), and ``step_loop``, the per-step path that runs a step over T observations.

``armlib.filters.assimilate`` puts these together (with a backend chosen by name).
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from armlib.analysis import ANALYSED_NOT_FINITE, FORECAST_NOT_FINITE, Analysis, FilterError

__all__ = [
    "NOISE_CHUNK",
    "Assimilation",
    "Method",
    "NoiseStream",
    "NumpyStep",
    "Online",
    "Problem",
    "Registry",
    "Step",
    "Transition",
    "as_generators",
    "checked_problem",
    "noise_factor",
    "step_loop",
]

#: Noise is drawn this many steps at a time (the draws do not depend on it being chunked, only
#: on its value, which is fixed so that a seed always gives the same numbers).
NOISE_CHUNK = 64

#: The deterministic model f of eq. 4: ``transition(ensemble (..., N, n), k) -> (..., N, n)``.
Transition = Callable[[np.ndarray, int], np.ndarray]


@dataclass(frozen=True)
class Assimilation:
    """What ``filters.assimilate`` returns. Shapes: a batch (...), T analyses, N members, n states.

    mean: (..., T, n) ensemble mean after each analysis;
    spread: (..., T, n) ensemble standard deviation (ddof=1) after each analysis;
    ensembles: (..., T, N, n) the analysed ensembles, or None unless ``keep_ensembles``.
    """

    method: str
    mean: np.ndarray
    spread: np.ndarray
    ensembles: np.ndarray | None = None


def noise_factor(cov: np.ndarray) -> np.ndarray:
    """A factor L (n, r) with L L^T = cov for a symmetric PSD cov (n, n), r = rank (may be 0).

    Zero eigenvalues are dropped, so a singular (or zero) Q costs no random draws.
    """
    cov = np.asarray(cov, dtype=float)
    if cov.ndim != 2 or cov.shape[0] != cov.shape[1]:
        raise ValueError(f"covariance must be square, got shape {cov.shape}")
    if not np.allclose(cov, cov.T, rtol=0, atol=1e-12 * max(1.0, np.abs(cov).max())):
        raise ValueError("covariance must be symmetric")
    if not np.any(cov):
        return np.zeros((cov.shape[0], 0))
    if np.count_nonzero(cov - np.diag(np.diag(cov))) == 0:  # diagonal: exact, no eigh rounding
        d = np.diag(cov)
        if np.any(d < 0):
            raise ValueError("covariance must be positive semidefinite")
        keep = np.flatnonzero(d > 0)
        factor = np.zeros((cov.shape[0], keep.size))
        factor[keep, np.arange(keep.size)] = np.sqrt(d[keep])
        return factor
    lam, vec = np.linalg.eigh(cov)
    tol = 1e-12 * lam.max()
    if lam.min() < -tol:
        raise ValueError("covariance must be positive semidefinite")
    keep = lam > tol
    return vec[:, keep] * np.sqrt(lam[keep])


@dataclass(frozen=True)
class Method:
    """An estimator of the registry ``armlib.methods.METHODS``: a method is one entry there.

    name: the key (params files, recordings); label: for tables and figures. An ensemble
    analysis method gives ``analysis(ensemble, H, R, z, perturbations, *, exact_obs_cov, step)``
    -> analysed ensemble (..., N, n), run step by step by ``filters.assimilate``, and
    ``kernel``, the name of the compiled step kernel's analysis ("stochastic" or
    "square_root"; None: numpy only). Any other estimator gives ``run(transition, H, Q, R,
    ensemble, observations, rng, **options) -> Assimilation`` (mean, spread (..., T, n)) for a
    whole run instead; options are assimilate's keyword arguments (keep_ensembles,
    exact_obs_cov, backend); and ``online(transition, H, Q, R, ensemble (N, n), rng)`` ->
    an ``Online``, the same estimator one observation at a time (``armlib.online``), giving
    the whole run's numbers step by step; None: it has no per-step form. many_states: the
    estimator evaluates the transition on many states each step (the particle filter's
    particles), so ``filters.assimilate`` and ``online.Estimator`` hand it the transition
    evaluated by the backend's RK4 (``backends.transition``).
    """

    name: str
    label: str
    analysis: Analysis | None = None
    kernel: str | None = None
    run: Callable[..., Assimilation] | None = None
    online: Callable[..., Online] | None = None
    many_states: bool = False

    def __post_init__(self) -> None:
        if (self.analysis is None) == (self.run is None):
            raise ValueError(f"method {self.name!r}: a Method gives either an analysis or a "
                             "whole-run function")
        if self.online is not None and self.run is None:
            raise ValueError(f"method {self.name!r}: a per-step form (online) belongs to a "
                             "whole-run function; an analysis runs online as it is")


class Online(Protocol):
    """A reference estimator one observation at a time, for a single run (``Method.online``).

    ``state = online.start()`` is its state before step 0 (a tuple of arrays that no step
    changes in place); ``state, mean, spread = online(state, transition, k, z)`` is step k with
    z (m,), mean and spread (n,) (what its whole run gives at step k); ``members(state)`` its
    ensemble (N, n) (particles) or None. A step may draw from the estimator's Generator if
    ``draws`` is True (the estimator then saves the Generator's state before each step, to
    restore it if the step fails); an Online without the attribute is taken to draw.
    """

    draws: bool

    def start(self) -> tuple: ...

    def __call__(self, state: tuple, transition: Transition, k: int, z: np.ndarray,
                 ) -> tuple[tuple, np.ndarray, np.ndarray]: ...

    def members(self, state: tuple) -> np.ndarray | None: ...


class Registry(dict[str, Method]):
    """name -> Method, in the order given: ``Registry([Method(...), ...])``, written once.

    ``tuple(registry)`` are the names, ``name in registry`` works; ``index`` is a name's
    position. Names must be unique.
    """

    def __init__(self, methods: Sequence[Method] = ()):
        super().__init__()
        for method in methods:
            if method.name in self:
                raise ValueError(f"method {method.name!r} is in the registry twice")
            self[method.name] = method

    def index(self, name: str) -> int:
        """The position of ``name`` among the methods."""
        return list(self).index(name)


def as_generators(rng: np.random.Generator | Sequence[np.random.Generator],
                  batch: tuple[int, ...]) -> list[np.random.Generator]:
    """One Generator per member of the batch shape ``batch`` (a single one for ``()``)."""
    n = int(np.prod(batch)) if batch else 1
    if isinstance(rng, np.random.Generator):
        if n != 1:
            raise ValueError(f"a batch of {n} ensembles needs a sequence of {n} Generators")
        return [rng]
    rngs = list(rng)
    if len(rngs) != n or not all(isinstance(g, np.random.Generator) for g in rngs):
        raise ValueError(f"rng must be a Generator or a sequence of {n} numpy Generators")
    return rngs


@dataclass(frozen=True, eq=False)
class Problem:
    """An assimilation problem checked and in float arrays (``checked_problem``).

    ensemble: (..., N, n) a private copy of the first guess; observations (..., T, m);
    H (m, n), Q (n, n), R (m, m); rngs: one Generator per batch member; q_factor (n, q),
    r_factor (m, r): ``noise_factor`` of Q and R.
    """

    ensemble: np.ndarray
    observations: np.ndarray
    H: np.ndarray
    Q: np.ndarray
    R: np.ndarray
    rngs: list[np.random.Generator]
    q_factor: np.ndarray
    r_factor: np.ndarray

    @property
    def batch(self) -> tuple[int, ...]:
        """The leading batch shape of the ensemble."""
        return self.ensemble.shape[:-2]


def checked_problem(ensemble: np.ndarray, observations: np.ndarray, H: np.ndarray,
                    Q: np.ndarray, R: np.ndarray,
                    rng: np.random.Generator | Sequence[np.random.Generator]) -> Problem:
    """The arguments of an ensemble filter run, checked: shapes as ``Problem``'s. Raises
    ValueError naming what does not fit."""
    ensemble = np.array(ensemble, dtype=float)  # a copy: the caller's array is never touched
    observations = np.asarray(observations, dtype=float)
    H, Q, R = (np.asarray(a, dtype=float) for a in (H, Q, R))
    *batch, n_members, n = ensemble.shape
    batch = tuple(batch)
    m = H.shape[0]
    if n_members < 2:
        raise ValueError(f"an ensemble needs at least 2 members, got {n_members}")
    if H.shape != (m, n) or Q.shape != (n, n) or R.shape != (m, m):
        raise ValueError(
            f"shapes do not fit: ensemble (..., N, {n}), H {H.shape}, Q {Q.shape}, R {R.shape}"
        )
    if observations.shape[:-2] != batch or observations.shape[-1] != m:
        raise ValueError(
            f"observations must be {batch + ('T', m)}, got {observations.shape}"
        )
    rngs = as_generators(rng, batch)
    return Problem(ensemble, observations, H, Q, R, rngs, noise_factor(Q), noise_factor(R))


def _standard_normals(g: np.random.Generator, out: np.ndarray) -> None:
    """out (L,) <- g's next L standard normals (``NoiseStream``'s draw of numpy)."""
    g.standard_normal(out=out)


class NoiseStream:
    """Process and observation noise for every batch member, drawn NOISE_CHUNK steps at a time.

    ``NoiseStream(rngs, batch, n_members, q_factor, r_factor, steps).at(k)`` -> (w (..., N, n),
    v (..., N, m)) of step k. Each batch member draws only from its own Generator, in a fixed
    order (per chunk of ``chunk_size(start)`` steps: its (k, N, q) process normals, then its
    (k, N, r) observation normals, one row of k N (q + r) normals, ``_fill``), so a batch gives
    exactly the numbers of the single runs with the same Generators. This order is the one
    definition of the ensemble filters' noise: ``filters.assimilate``'s per-step path,
    armlib.compiled's whole run and ``armlib.online.Estimator`` all draw it.

    steps: the horizon T, the last chunk is cut to it (min(NOISE_CHUNK, T - start) steps);
    None for a stream of unknown length, chunks of NOISE_CHUNK forever (the same draws as a
    horizon T whenever T is a multiple of NOISE_CHUNK).

    ahead: when the draws happen, never what they are. False (``assimilate``): a chunk is
    drawn whole at its first step, and scaled whole. True (the online estimator, for an even
    latency per step): the first chunk is drawn now, and each step of a chunk draws its share
    of the next chunk's normals (the Generators' streams in the same order, in pieces) once it
    is done (``done(k)``; or before it, between steps: ``draw_ahead(k)``); the Generators then
    run up to one chunk ahead of the steps taken. An ahead stream's ``normals(k)`` are step k's
    raw normals and ``at(k)`` them scaled for that step alone; neither draws (at a chunk's
    first step they make the next chunk current, as any step would), so a step that fails
    before its ``done`` leaves the stream and its Generators as they were. A caller may draw
    a step's share itself where ``share(k)`` says, then ``done(k, drawn=True)`` (the compiled
    online step does, after the step has succeeded).

    draws: one function per Generator, ``draw(out)`` filling a 1-D array with its next
    standard normals exactly as ``g.standard_normal(out=out)`` does (armlib.compiled's
    ``normal_draws``: the same numbers, faster); None: ``g.standard_normal`` itself.
    """

    def __init__(self, rngs: Sequence[np.random.Generator], batch: tuple[int, ...],
                 n_members: int, q_factor: np.ndarray, r_factor: np.ndarray,
                 steps: int | None, *, ahead: bool = False,
                 draws: Sequence[Callable[[np.ndarray], object]] | None = None):
        self.rngs, self.batch, self.n_members = rngs, batch, n_members
        self._draws = ([functools.partial(_standard_normals, g) for g in rngs] if draws is None
                       else list(draws))
        self.q_factor, self.r_factor, self.steps = q_factor, r_factor, steps
        self.ahead = ahead
        self.start, self.w, self.v = 0, None, None
        self._buffers, self._cur = None, None
        if ahead:
            n, m = q_factor.shape[0], r_factor.shape[0]
            self._out = (np.empty((len(rngs), n_members, n)),
                         np.empty((len(rngs), n_members, m)))
            self._shared = -1
            first = self._chunk(0, len(rngs))
            self._fill(first, first[1].shape[1], self._draws)
            self._make_current(first)

    def chunk_size(self, start: int) -> int:
        """The number of steps of the chunk that starts at step ``start`` (0: past the horizon)."""
        if self.steps is None:
            return NOISE_CHUNK
        return max(0, min(NOISE_CHUNK, self.steps - start))

    # ------------------------------------------------------------ the one draw path
    def _chunk(self, start: int, rows: int, reuse: list | None = None) -> list:
        """[start, raw normals (rows, L), how many of each row are drawn, its steps' views]: a
        chunk to fill, its L = k N (q + r) normals per Generator in the order drawn (the k N q
        process normals first); an ahead stream's views are ``_split``'s per step, [(w (rows,
        N, q), v (rows, N, r))] * k, made once per buffer. ``reuse``: a chunk whose normals are
        no longer needed, its buffer (and views) used if it fits."""
        k = self.chunk_size(start)
        size = k * self.n_members * (self.q_factor.shape[1] + self.r_factor.shape[1])
        if reuse is not None and reuse[1].shape == (rows, size):
            return [start, reuse[1], 0, reuse[3]]
        raw, views = np.empty((rows, size)), None
        if self.ahead:
            w, v = self._split(raw, k)
            views = [(w[:, i], v[:, i]) for i in range(k)]
        return [start, raw, 0, views]

    @staticmethod
    def _fill(chunk: list, count: int, draws: Sequence[Callable[[np.ndarray], object]]) -> None:
        """Draw the next ``count`` normals of each row of ``chunk`` (row i with draws[i], its
        Generator's; fewer if it is complete)."""
        raw, done = chunk[1], chunk[2]
        stop = min(raw.shape[1], done + count)
        if stop > done:
            for b, draw in enumerate(draws):  # a loop over seeds, never over members
                draw(raw[b, done:stop])
            chunk[2] = stop

    def _split(self, raw: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
        """A chunk's raw normals (rows, L) as (rows, k, N, q) process and (rows, k, N, r)
        observation normals (views)."""
        q, r = self.q_factor.shape[1], self.r_factor.shape[1]
        split = k * self.n_members * q
        return (raw[:, :split].reshape(len(raw), k, self.n_members, q),
                raw[:, split:].reshape(len(raw), k, self.n_members, r))

    def _draw(self, start: int) -> None:
        # The buffers are reused chunk after chunk (a large ensemble's chunk is hundreds of
        # MB: fresh ones cost more in page faults than the draws). Same draws, same order.
        k = self.chunk_size(start)
        n, m = self.q_factor.shape[0], self.r_factor.shape[0]
        if self._buffers is None or self._buffers[0].shape[1] != k:
            self._buffers = (np.empty((len(self.rngs), k, self.n_members, n)),
                             np.empty((len(self.rngs), k, self.n_members, m)))
        w, v = self._buffers
        for b, draw in enumerate(self._draws):  # a loop over seeds, never over members
            self._cur = chunk = self._chunk(start, 1, self._cur)
            self._fill(chunk, chunk[1].shape[1], (draw,))
            draw_w, draw_v = self._split(chunk[1], k)
            np.matmul(draw_w[0], self.q_factor.T, out=w[b])
            np.matmul(draw_v[0], self.r_factor.T, out=v[b])
        self.start = start
        self.w = w.reshape(self.batch + (k, self.n_members, n))
        self.v = v.reshape(self.batch + (k, self.n_members, m))

    # ---------------------------------------------------------------- drawing ahead
    def _make_current(self, chunk: list, reuse: list | None = None) -> None:
        """Make the (complete) ``chunk`` the current one, and start an empty next one (in
        ``reuse``, the chunk before: steps come in order, its normals are never used again)."""
        self._cur = chunk
        start, k = chunk[0], self.chunk_size(chunk[0])
        self.start, self._size, self._views = start, k, chunk[3]
        self._next = self._chunk(start + k, len(self.rngs), reuse)
        self._share = -(-self._next[1].shape[1] // k) if k else 0  # ceil: done in k steps

    def _current(self, step: int) -> int:
        """``step``'s index in the current chunk; at the first step of the next chunk (complete
        once the steps before are done) that chunk is made current first. Draws nothing."""
        i = step - self.start
        if i == self._size and self._next[2] == self._next[1].shape[1]:
            self._make_current(self._next, self._cur)  # steps come in order: the old is done
            i = 0
        if not 0 <= i < self._size:
            raise ValueError(f"the noise stream is at step {self.start} .. "
                             f"{self.start + self._size - 1} (horizon {self.steps}), not {step}")
        return i

    def normals(self, step: int) -> tuple[np.ndarray, np.ndarray]:
        """An ahead stream's raw normals of ``step`` (the current one, or the first of the
        next chunk): (B, N, q) process and (B, N, r) observation normals (views; B = the
        number of Generators). Draws nothing."""
        i = self._current(step)  # first: it may swap the chunks (and so the views)
        return self._views[i]

    def draw_ahead(self, step: int) -> None:
        """Draw ``step``'s share of the next chunk's normals now, before ``step`` is done (an
        ahead stream; in a control loop's idle time between steps, where the swap to a new
        chunk happens too): the same normals in the same order, and ``done(step)`` then draws
        nothing. Drawn once per step."""
        if self.ahead and self._shared != step:
            self._current(step)
            self._fill(self._next, self._share, self._draws)
            self._shared = step

    def share(self, step: int) -> tuple[np.ndarray, int, int]:
        """Where ``step``'s share of the next chunk's normals goes, for a caller that draws it
        itself (a stream of one Generator; then ``done(step, drawn=True)``): (the chunk's
        normals (L,), lo, hi), to be filled in [lo, hi) with the Generator's next normals, as
        ``draws[0]`` would; lo == hi once ``draw_ahead`` has drawn them."""
        self._current(step)
        chunk = self._next
        lo = chunk[2]
        hi = lo if self._shared == step else min(chunk[1].shape[1], lo + self._share)
        return chunk[1][0], lo, hi

    def done(self, step: int, drawn: bool = False) -> None:
        """Step ``step`` (the current one) is done: its share drawn (if ``draw_ahead`` has not;
        drawn: the caller has, as ``share`` says; after a chunk's last step the next chunk is
        complete, made current at its first)."""
        if drawn and self._shared != step:  # share(step)'s [lo, hi) is drawn
            chunk = self._next
            chunk[2], self._shared = min(chunk[1].shape[1], chunk[2] + self._share), step
        self.draw_ahead(step)

    def _at_ahead(self, step: int) -> tuple[np.ndarray, np.ndarray]:
        raw_w, raw_v = self.normals(step)
        w, v = self._out
        for b in range(len(self.rngs)):  # a loop over seeds, never over members
            np.matmul(raw_w[b], self.q_factor.T, out=w[b])
            np.matmul(raw_v[b], self.r_factor.T, out=v[b])
        shape = self.batch + (self.n_members,)
        return w.reshape(shape + w.shape[-1:]), v.reshape(shape + v.shape[-1:])

    def at(self, step: int) -> tuple[np.ndarray, np.ndarray]:
        """The noise (w (..., N, n), v (..., N, m)) of ``step`` (steps come in order; an ahead
        stream's: the current step, drawing nothing).

        An ahead stream's arrays are buffers that the next call overwrites."""
        if self.ahead:
            return self._at_ahead(step)
        if self.w is None or step >= self.start + self.w.shape[-3]:
            self._draw(step)
        i = step - self.start
        return self.w[..., i, :, :], self.v[..., i, :, :]


#: A backend's step: ``step(ensemble (..., N, n), k, w (..., N, n), v (..., N, m), z (..., m),
#: tau=None) -> (analysed ensemble, mean (..., n), spread (..., n))`` (tau: the arm's stage
#: torques (3, 2) of this step instead of its transition's), made by a factory
#: ``(method, transition, H, R, *, exact_obs_cov) -> step`` (``NumpyStep`` is one).
Step = Callable[[np.ndarray, int, np.ndarray, np.ndarray, np.ndarray],
                tuple[np.ndarray, np.ndarray, np.ndarray]]


class NumpyStep:
    """One assimilation step in numpy: transition + w, checks, analysis, mean and spread.

    ``step = NumpyStep(method, transition, H, R, exact_obs_cov=...)``, then for each step k
    ``ensemble, mean, spread = step(ensemble, k, w, v, z)`` with ensemble, w (..., N, n),
    v (..., N, m), z (..., m); mean and spread (..., n). Raises FilterError. The "numpy"
    backend's step (armlib.compiled's ``Stepper`` has the same interface).
    """

    def __init__(self, method: Method, transition: Transition, H: np.ndarray, R: np.ndarray,
                 *, exact_obs_cov: bool = False):
        self.method, self.transition, self.H, self.R = method, transition, H, R
        self.exact_obs_cov = exact_obs_cov

    def __call__(self, ensemble: np.ndarray, k: int, w: np.ndarray, v: np.ndarray,
                 z: np.ndarray, tau: np.ndarray | None = None,
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Step k: ensemble (..., N, n) -> (analysed ensemble, mean (..., n), spread (..., n)).

        tau: the stage torques (3, 2) of this step, handed to the transition
        (``transition(ensemble, k, tau=tau)``, an ``arm.ArmTransition``); None: not passed."""
        name = self.method.name
        forecast = (self.transition(ensemble, k) if tau is None
                    else self.transition(ensemble, k, tau=tau))
        ensemble = forecast + w                                        # eqs. 9 / 23
        if not np.all(np.isfinite(ensemble)):
            raise FilterError(name, k, FORECAST_NOT_FINITE)
        ensemble = self.method.analysis(ensemble, self.H, self.R, z, v,
                                        exact_obs_cov=self.exact_obs_cov, step=k)
        if not np.all(np.isfinite(ensemble)):
            raise FilterError(name, k, ANALYSED_NOT_FINITE)
        return ensemble, ensemble.mean(axis=-2), ensemble.std(axis=-2, ddof=1)  # eqs. 15 / 34


def step_loop(method: Method, step: Step, problem: Problem, *, keep_ensembles: bool = False,
              post: Callable[[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]] | None
              = None, draws: Sequence[Callable[[np.ndarray], object]] | None = None,
              ) -> Assimilation:
    """The per-step path: ``step`` over the problem's T observations, noise from
    ``NoiseStream``; ``post(ensemble, spread) -> (ensemble, spread)`` after each analysis, if
    given (``armlib.inflation.PostAnalysis``); draws: the stream's draw functions, one per
    Generator (``NoiseStream``'s; None: numpy's own). Returns an Assimilation (mean, spread
    (..., T, n); the ensembles (..., T, N, n) if ``keep_ensembles``). Raises FilterError (from
    the step)."""
    ensemble, observations = problem.ensemble, problem.observations
    batch = problem.batch
    n_members, n = ensemble.shape[-2:]
    steps = observations.shape[-2]
    noise = NoiseStream(problem.rngs, batch, n_members, problem.q_factor, problem.r_factor,
                        steps, draws=draws)
    mean = np.empty(batch + (steps, n))
    spread = np.empty(batch + (steps, n))
    kept = np.empty(batch + (steps, n_members, n)) if keep_ensembles else None
    for k in range(steps):
        w, v = noise.at(k)
        ensemble, mean[..., k, :], spread[..., k, :] = step(ensemble, k, w, v,
                                                            observations[..., k, :])
        if post is not None:
            ensemble, spread[..., k, :] = post(ensemble, spread[..., k, :])
        if kept is not None:
            kept[..., k, :, :] = ensemble
    return Assimilation(method=method.name, mean=mean, spread=spread, ensembles=kept)
