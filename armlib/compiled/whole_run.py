"""The whole assimilation of an arm in one compiled call per batch member: all T steps.

``assimilate_whole`` is the "numba" backend's whole run (``backends.whole_run``): for the
two-link arm's ``arm.ArmTransition`` and for an n-link ``chain.ChainTransition`` evaluated by
the compiled RK4 (``Scenario.transition_on("numba")``'s) it runs every step (process and
observation noise, RK4 forecast, finiteness checks, analysis, mean and spread) inside
``run_member``, which draws the noise from the member's own ``numpy.random.Generator`` in
compiled code. The two-link arm's forecast is the fused step's (``stepper.one_ensemble``'s
RK4, armlib.arm's closed form); a chain's is ``armlib.chain.rk4_into`` member by member, the
very loop of ``armlib.compiled.chain.rk4_chain``, then ``+ w``, as the per-step path adds it.
numba's normal draws are NumPy's, bit for bit, and they come in ``assimilation.NoiseStream``'s
order: per member, per chunk of ``assimilation.NOISE_CHUNK`` steps, first the chunk's process-
noise normals (k, N, q), then its observation normals (k, N, r). So the results (and the
Generators' states after the run) are the per-step path's to the last bit.

The step itself is ``stepper.one_ensemble``, the fused step's body, and the noise is
``draws @ factor.T`` as numpy's ``matmul`` gives it. That product is exact, whatever the order
of the sums, when every row of the factor has at most one non-zero (a diagonal Q or R:
``assimilation.noise_factor`` of a diagonal matrix is such a factor); for any other factor, or
Generators shared between members, ``assimilate_whole`` declines (returns None) and
``assimilate`` runs its per-step loop (or, with ``whole_run=True``, says so).

Threads: a batch of at least ``threads.PARALLEL_ROWS`` rows (a chain's: ``PARALLEL_MEMBERS``,
its member step costing ~40 x the arm's) is split by whole members (each
member's Generator is used by one thread only), so the results do not depend on the count.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import numpy as np
from numba import njit, typeof, types

from armlib import chain as chain_maths
from armlib.analysis import FilterError
from armlib.arm import ArmTransition
from armlib.assimilation import NOISE_CHUNK, Method
from armlib.chain import ChainTransition
from armlib.compiled import analysis, threads
from armlib.compiled.analysis import OK
from armlib.compiled.arm import cached_parameters
from armlib.compiled.chain import PARALLEL_MEMBERS, chain_parameters
from armlib.compiled.chain import rk4_chain as compiled_rk4_chain
from armlib.compiled.jit import compiled
from armlib.compiled.stepper import (
    CHECK_FORECAST,
    KERNELS,
    RK4_FORECAST,
    compiled_method,
    one_ensemble,
    one_status,
    owned,
)
from armlib.compiled.stepper import prepare as prepare_stepper

__all__ = ["RUN_SIG", "assimilate_whole", "exact_product", "prepare", "run_member",
           "scaled_noise", "sparse_rows"]


@njit(cache=True, inline="always", error_model="numpy")
def _draw(g, out, k):
    """out[:k] (k, N, q) <- standard normals from g, in C order (``standard_normal(out=)``)."""
    for i in range(k):
        for j in range(out.shape[1]):
            for q in range(out.shape[2]):
                out[i, j, q] = g.standard_normal()


@njit(cache=True, inline="always", error_model="numpy")
def scaled_noise(d, column, scale, out):
    """out (N, n) <- d (N, q) @ factor.T for an exact-product factor (n, q), given as the
    column of each row's one non-zero (-1: none) and its value: ``0.0 + d * value``, the
    bits of the full sum from 0.0 (the other terms are zeros)."""
    for i in range(d.shape[0]):
        for j in range(out.shape[1]):
            c = column[j]
            out[i, j] = 0.0 + d[i, c] * scale[j] if c >= 0 else 0.0


@njit(cache=True, inline="always", error_model="numpy")
def chain_forecast(m, L, Lg, I, B, gravity, x, w, tau, dt, work, theta, omega):  # noqa: E741
    """x <- rk4(x) + w for a chain's members x (N, 2n), in place: ``armlib.chain.rk4_into``
    member by member (m, L, Lg, I (n,), B (n, n) the chain's; tau (3, n) stage torques; work:
    ``rk4_work``'s scratch; theta, omega (n,) scratch: a member's state, contiguous), then the
    process noise w (N, 2n)."""
    n = theta.shape[0]
    for i in range(x.shape[0]):
        for j in range(n):
            theta[j] = x[i, j]
            omega[j] = x[i, n + j]
        chain_maths.rk4_into(m, L, Lg, I, B, gravity, theta, omega, tau, dt, work, theta, omega)
        for j in range(n):
            x[i, j] = theta[j] + w[i, j]
            x[i, n + j] = omega[j] + w[i, n + j]


@njit(cache=True, nogil=True, error_model="numpy")
def run_member(g, x, z, q_column, q_scale, r_column, r_scale, H, R, taus, prm, m, L, Lg, I,  # noqa: E741
               B, gravity, dt, sr, exact, mean, spread, kept, keep, draw_w, draw_v, w, v, fault):
    """All T steps of one ensemble x (N, n), in place. Returns a status (OK or the fault's).

    g: the member's Generator; z: (T, m) observations; q_column, q_scale (n,) and r_column,
    r_scale (m,): the noise factors Q = L L^T (n, q) and R's (m, r) as ``sparse_rows`` gives them;
    taus: (T, 3, j) stage torques of the j joints, or (1, 3, j) zeros for a free arm
    (tau_stages None). The model: a chain's m, L, Lg, I (j,), B (j, j) and gravity; or, if
    they are empty (j = 0), the two-link arm of prm (7,) (arm_parameters). mean, spread:
    (T, n) out; kept: (T, N, n) out if ``keep``. Scratch: draw_w (chunk, N, q), draw_v
    (chunk, N, r), w (N, n), v (N, m). fault: (1,) <- the step of a fault; the run stops there
    (the Generator has drawn that step's chunk).
    """
    steps, chunk = z.shape[0], draw_w.shape[0]
    flags = np.zeros(3, dtype=np.int64)
    joints = m.shape[0]
    is_chain = joints > 0
    work = chain_maths.rk4_work(np.zeros(joints))
    theta, omega = np.empty(joints), np.empty(joints)
    for start in range(0, steps, chunk):
        k = min(chunk, steps - start)
        _draw(g, draw_w, k)  # assimilation.NoiseStream's order: the chunk's w, then its v
        _draw(g, draw_v, k)
        for i in range(k):
            step = start + i
            scaled_noise(draw_w[i], q_column, q_scale, w)
            scaled_noise(draw_v[i], r_column, r_scale, v)
            tau = taus[step] if taus.shape[0] == steps else taus[0]
            if is_chain:
                chain_forecast(m, L, Lg, I, B, gravity, x, w, tau, dt, work, theta, omega)
            one_ensemble(x, w, v, z[step], H, R, tau, prm, dt,
                         CHECK_FORECAST if is_chain else RK4_FORECAST, sr, exact, mean[step],
                         spread[step], flags)
            status = one_status(flags)
            if status != OK:
                fault[0] = step
                return status
            if keep:
                kept[step] = x
    return OK


def _signature():
    """run_member's one signature: the Generator type, then arrays of layout 'A'."""
    a1, a2, a3 = (types.Array(types.float64, d, "A") for d in (1, 2, 3))
    c1, c2 = types.Array(types.float64, 1, "C"), types.Array(types.float64, 2, "C")
    i1 = types.Array(types.int64, 1, "A")
    gen = typeof(np.random.default_rng(0))
    return types.int64(gen, a2, a2, i1, a1, i1, a1, a2, a2, a3, a1, c1, c1, c1, c1, c2,
                       types.float64, types.float64, types.boolean, types.boolean, a2, a2, a3,
                       types.boolean, a3, a3, a2, a2, i1)


RUN_SIG = _signature()


def exact_product(factor: np.ndarray) -> bool:
    """Whether draws @ factor.T is exact in any summation order: at most one non-zero a row."""
    return bool(np.all(np.count_nonzero(factor, axis=1) <= 1))


def sparse_rows(factor: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """An exact-product factor (n, q) as (column of each row's non-zero or -1 (n,), value (n,))."""
    if factor.shape[1] == 0:  # a zero covariance: no draws, zero noise
        return np.full(len(factor), -1, dtype=np.int64), np.zeros(len(factor))
    column = np.where(factor.any(axis=1), np.argmax(factor != 0, axis=1), -1).astype(np.int64)
    return column, np.where(column >= 0, factor[np.arange(len(factor)), column], 0.0)


def _distinct(rngs: Sequence[np.random.Generator]) -> bool:
    """Whether no two members share a Generator (or its bit generator)."""
    return len({id(g.bit_generator) for g in rngs}) == len(rngs)


def _redraw(rngs, states, fault_step: int, steps: int, shapes) -> None:
    """The Generators as the per-step path leaves them after a fault at ``fault_step``: from
    their ``states`` before the run, every chunk up to the fault's drawn again."""
    for g, state in zip(rngs, states, strict=True):
        g.bit_generator.state = state
        for start in range(0, fault_step + 1, NOISE_CHUNK):
            k = min(NOISE_CHUNK, steps - start)
            for shape in shapes:
                g.standard_normal((k, *shape))


class _Model(NamedTuple):
    """run_member's model arguments: stage torques taus (T or 1, 3, joints), the arm's prm
    (7,), a chain's links (m, L, Lg, I (joints,), B (joints, joints); empty for the arm), its
    gravity, and dt."""

    taus: np.ndarray
    prm: np.ndarray
    links: tuple[np.ndarray, ...]
    gravity: float
    dt: float

    @property
    def is_chain(self) -> bool:
        return self.links[0].size > 0

    @property
    def parallel_rows(self) -> int:
        """From how many rows on a batch is split over the threads: a chain's member step
        costs ~40 x the arm's."""
        return PARALLEL_MEMBERS if self.is_chain else threads.PARALLEL_ROWS


_NO_LINKS = (*(np.zeros(0) for _ in range(4)), np.zeros((0, 0)))


def _model(transition, n: int) -> _Model | None:
    """run_member's model for ``transition`` on states (..., n), or None if the whole run does
    not apply to it: an ``arm.ArmTransition`` (n = 4), or a ``chain.ChainTransition`` whose
    RK4 is the compiled one (the per-step path calls that very RK4, so the two give the same
    bits; a numpy RK4 is the per-step path's)."""
    if isinstance(transition, ArmTransition) and n == 4:
        joints, prm = 2, cached_parameters(transition.arm)
        links, gravity = _NO_LINKS, 0.0
    elif (isinstance(transition, ChainTransition) and transition.rk4 is compiled_rk4_chain
          and n == 2 * transition.chain.n):
        joints, prm = transition.chain.n, np.zeros(7)
        links, gravity = chain_parameters(transition.chain), float(transition.chain.gravity)
    else:
        return None
    taus = np.zeros((1, 3, joints)) if transition.tau_stages is None else owned(
        transition.tau_stages)
    return _Model(taus, prm, links, gravity, float(transition.dt))


def _rows_in_threads(model: _Model, n_batch: int, n_members: int) -> bool:
    """Whether the per-step path is the faster for this chain problem: a batch too small to
    split over the threads (the whole run splits it by members), ensembles large enough that
    the compiled ``rk4_chain`` splits their rows (0.7 x the whole run's time on 2 cores)."""
    return (model.is_chain and threads.THREADS > 1 and n_batch < threads.THREADS
            and n_members >= PARALLEL_MEMBERS)


def assimilate_whole(method: Method, transition, H: np.ndarray, R: np.ndarray,
                     q_factor: np.ndarray, r_factor: np.ndarray, ensemble: np.ndarray,
                     observations: np.ndarray, rngs: Sequence[np.random.Generator], *,
                     keep_ensembles: bool = False, exact_obs_cov: bool = False,
                     required: bool = False):
    """``filters.assimilate``'s run in one compiled call per member, or None if it does not apply.

    method: a registry entry; transition: applies if an arm.ArmTransition (n = 4) or a
    chain.ChainTransition with the compiled RK4 (n = 2 x its links);
    H (m, n), R (m, m); q_factor (n, q), r_factor (m, r): assimilation.noise_factor of Q and R;
    ensemble (..., N, n), observations (..., T, m); rngs: one Generator per batch member.
    required: False (``whole_run=None``) also declines a chain whose per-step path is faster
    (``_rows_in_threads``: the same numbers, its RK4 in threads); True (``whole_run=True``)
    runs it whenever it applies.
    Returns (mean, spread, ensembles or None) shaped as an ``assimilation.Assimilation``'s. Raises
    FilterError at the first faulty step (the lowest cause code among the members there).
    """
    model = _model(transition, H.shape[1])
    if (method.kernel not in KERNELS or model is None or not exact_product(q_factor)
            or not exact_product(r_factor) or not _distinct(rngs)):
        return None
    if not required and _rows_in_threads(model, len(rngs), ensemble.shape[-2]):
        return None  # the per-step path, its chain RK4 split over the threads by members
    spec = compiled_method(method)
    *batch, n_members, n = ensemble.shape
    batch, steps, m = tuple(batch), observations.shape[-2], H.shape[0]
    n_batch = len(rngs)
    x = owned(ensemble.reshape(n_batch, n_members, n))
    z = owned(observations.reshape(n_batch, steps, m))
    (q_column, q_scale), (r_column, r_scale) = sparse_rows(q_factor), sparse_rows(r_factor)
    q, r = q_factor.shape[1], r_factor.shape[1]
    H, R = owned(H), owned(R)
    sr, exact = KERNELS[spec.kernel], bool(exact_obs_cov)
    mean, spread = np.empty((n_batch, steps, n)), np.empty((n_batch, steps, n))
    kept = np.empty((n_batch, steps, n_members, n)) if keep_ensembles else None
    no_kept = np.empty((1, 1, n))
    states = [g.bit_generator.state for g in rngs]
    kernel = compiled(run_member, RUN_SIG)
    chunk = max(1, min(NOISE_CHUNK, steps))

    def part(lo: int, hi: int) -> list[tuple[int, int]]:
        """Members lo..hi-1 in turn, with this thread's scratch: [(status, fault step)]."""
        draw_w, draw_v = np.empty((chunk, n_members, q)), np.empty((chunk, n_members, r))
        w, v, fault = np.empty((n_members, n)), np.empty((n_members, m)), np.zeros(1, np.int64)
        out = []
        for b in range(lo, hi):
            status = kernel(rngs[b], x[b], z[b], q_column, q_scale, r_column, r_scale, H, R,
                            model.taus, model.prm, *model.links, model.gravity, model.dt, sr,
                            exact, mean[b], spread[b],
                            no_kept if kept is None else kept[b],
                            kept is not None, draw_w, draw_v, w, v, fault)
            out.append((status, int(fault[0])))
        return out

    parts = threads.parts(n_batch, n_batch * n_members, model.parallel_rows)
    results = [r for rs in threads.in_threads(part, parts) for r in rs]
    faults = [(step, status) for status, step in results if status != OK]
    if faults:
        step, status = min(faults)  # the earliest step, then the numpy path's precedence
        _redraw(rngs, states, step, steps, ((n_members, q), (n_members, r)))
        raise FilterError(spec.name, step, analysis.cause(status))
    out = batch + (steps, n)
    return (mean.reshape(out), spread.reshape(out),
            None if kept is None else kept.reshape(batch + (steps, n_members, n)))


def prepare() -> None:
    """Compile (or load from the on-disk cache) every kernel now, so that no timed region
    ever includes it: the whole run's, the fused step's and the arm's RK4 over member rows."""
    prepare_stepper()
    compiled(run_member, RUN_SIG)
