"""One experiment of the paper: simulate the truth, run a filter, score it.

A run is a pure function of (setup, scenario, method, ensemble size, seed). The seed makes two
independent streams: the truth's (process and measurement noise), shared by every method and
ensemble size, so comparisons are paired on common random numbers; and the filter's (first
guess and the filter's own noise), shared by both methods at the same ensemble size.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from armlib import backends, metrics
from armlib.arm import STATE_NAMES
from armlib.filters import Assimilation, FilterError, assimilate
from armlib.scenario import Noise, Scenario, Truth, first_guess, simulate

__all__ = ["STATE_NAMES", "Outcome", "Setup", "generators", "monte_carlo", "run", "run_batch",
           "score"]


class FilterChoice(Protocol):
    """The filter's options of a set-up: sr_obs_cov, "sampled" or "exact"."""

    sr_obs_cov: str


class Setup(Protocol):
    """What a run needs of its set-up (``armlib.pipeline.params.Setup`` is one, read from YAML).

    noise: the noise model; filter.sr_obs_cov: "sampled" or "exact";
    scenario(name, duration): the named scenario, optionally with another horizon (s).
    """

    noise: Noise
    filter: FilterChoice

    def scenario(self, name: str, duration: float | None = None) -> Scenario: ...

#: The experiments' backend: "numba" (armlib.compiled). backend="numpy" runs the reference code.
BACKEND = "numba"


def generators(seed: int) -> tuple[np.random.Generator, np.random.Generator]:
    """The truth's and the filter's Generators of a seed (independent streams)."""
    truth_seq, filter_seq = np.random.SeedSequence(seed).spawn(2)
    return np.random.default_rng(truth_seq), np.random.default_rng(filter_seq)


@dataclass(frozen=True, eq=False)
class Outcome:
    """A run (or a batch of runs, leading axis S): truth, filter result, scores, wall time.

    scores: name -> (..., n) per state (n = 4 for the paper's arm); filter_seconds: wall time
    around ``assimilate`` alone; filter_cpu_seconds: this process's CPU time over the same
    span (what the filter itself cost, less disturbed than wall time by other work on the
    machine).
    """

    scenario: Scenario
    truth: Truth
    result: Assimilation
    scores: dict[str, np.ndarray]
    filter_seconds: float
    filter_cpu_seconds: float = float("nan")


def score(truth: Truth, result: Assimilation, burn_in_steps: int = 0) -> dict[str, np.ndarray]:
    """RMSE, accuracy, spread and consistency ratio per state, (..., n) each, over the analysis
    steps burn_in_steps + 1 .. T (default: every analysis step 1..T).

    truth.x: (..., T + 1, n); result.mean, result.spread: (..., T, n) (n = 4 for the paper's
    arm, 2 x links for a chain).
    """
    steps = result.mean.shape[-2]
    if not 0 <= burn_in_steps < steps:
        raise ValueError(f"burn_in_steps must be in [0, {steps}) for {steps} analysis steps, "
                         f"got {burn_in_steps}")
    x = truth.x[..., 1 + burn_in_steps:, :]
    mean = result.mean[..., burn_in_steps:, :]
    spread = result.spread[..., burn_in_steps:, :]
    return {
        "rmse": metrics.rmse(mean, x),
        "rms_truth": metrics.rms(x),
        "accuracy": metrics.accuracy(mean, x),
        "spread": metrics.mean_spread(spread),
        "consistency": metrics.consistency_ratio(mean, x, spread),
    }


def _scores(truth: Truth, result: Assimilation, burn_in_steps: int) -> dict[str, np.ndarray]:
    """Scores over every step; with burn_in_steps > 0 also over the steps after the burn-in,
    as NAME_burn_in."""
    out = score(truth, result)
    if burn_in_steps:
        out |= {f"{k}_burn_in": v for k, v in score(truth, result, burn_in_steps).items()}
    return out


def _filtered(setup: Setup, sc: Scenario, method: str, truth: Truth, ensemble: np.ndarray,
              rng, *, keep_ensembles: bool, backend: str, burn_in_steps: int,
              inflation: float = 1.0) -> Outcome:
    """The filter over the truth's measurements after z_0 from ``ensemble`` (the first guess),
    timed, and scored. ``inflation`` > 1 inflates the ensemble filters' analysed anomalies
    (``filters.assimilate``)."""
    noise = setup.noise
    backends.prepare(backend)  # compiled or loaded from the cache now: never inside the timing
    start, cpu = time.perf_counter(), time.process_time()
    options = {"inflation": inflation} if inflation != 1.0 else {}
    result = assimilate(method, sc.transition_on(backend), noise.H, noise.Q, noise.R, ensemble,
                        truth.z[..., 1:, :], rng, keep_ensembles=keep_ensembles,
                        backend=backend,
                        exact_obs_cov=setup.filter.sr_obs_cov == "exact", **options)
    seconds, cpu = time.perf_counter() - start, time.process_time() - cpu
    return Outcome(sc, truth, result, _scores(truth, result, burn_in_steps), seconds, cpu)


def run(setup: Setup, scenario: str, method: str, ensemble_size: int, seed: int, *,
        duration: float | None = None, keep_ensembles: bool = False, backend: str = BACKEND,
        burn_in_steps: int = 0, inflation: float = 1.0) -> Outcome:
    """One run: the truth of ``seed``, the first guess (N = ensemble_size) and the filter.

    The keyword options are the same as ``run_batch``'s: duration overrides the scenario's
    horizon (s), e.g. for quick tests; keep_ensembles keeps every analysed ensemble
    (result.ensembles (T, N, 4)); backend: "numba" (armlib.compiled) or "numpy" (the reference
    code), for the truth's RK4 and the filter, the same numbers (to ~1e-15); burn_in_steps > 0
    adds the scores after that many analysis steps as NAME_burn_in (see ``score``);
    inflation >= 1: the ensemble filters' multiplicative inflation (1: none, the paper's).
    """
    sc = setup.scenario(scenario, duration)
    truth_rng, filter_rng = generators(seed)
    truth = simulate(sc, setup.noise, truth_rng, backend=backend)
    ensemble = first_guess(truth.z[0], setup.noise, ensemble_size, filter_rng)
    return _filtered(setup, sc, method, truth, ensemble, filter_rng,
                     keep_ensembles=keep_ensembles, backend=backend,
                     burn_in_steps=burn_in_steps, inflation=inflation)


def run_batch(setup: Setup, scenario: str, method: str, ensemble_size: int,
              seeds: Sequence[int], *, duration: float | None = None,
              keep_ensembles: bool = False, backend: str = BACKEND,
              burn_in_steps: int = 0, inflation: float = 1.0) -> Outcome:
    """Many seeds at once, as one leading array axis (S,) through the filter.

    Seed by seed, the numbers equal those of ``run`` with that seed. The keyword options are
    ``run``'s (with keep_ensembles, result.ensembles is (S, T, N, 4)).
    """
    sc = setup.scenario(scenario, duration)
    pairs = [generators(s) for s in seeds]
    truth = simulate(sc, setup.noise, [p[0] for p in pairs], backend=backend)
    ensemble = np.stack([first_guess(truth.z[i, 0], setup.noise, ensemble_size, p[1])
                         for i, p in enumerate(pairs)])
    return _filtered(setup, sc, method, truth, ensemble, [p[1] for p in pairs],
                     keep_ensembles=keep_ensembles, backend=backend,
                     burn_in_steps=burn_in_steps, inflation=inflation)


def monte_carlo(setup: Setup, scenario: str, method: str, ensemble_size: int,
                seeds: Sequence[int], *, duration: float | None = None,
                max_members: int = 60_000, backend: str = BACKEND,
                burn_in_steps: int = 0, inflation: float = 1.0,
                faults: str = "raise") -> tuple[dict[str, np.ndarray], float]:
    """Scores of many seeds, run in batches of at most ``max_members`` members in all.

    Returns (scores: name -> (S, n) per seed, filter seconds of all batches together);
    burn_in_steps > 0 adds the scores after the burn-in as NAME_burn_in (see ``score``);
    inflation: ``run_batch``'s. faults: "raise" (a FilterError stops the Monte Carlo) or "nan"
    (a batch that raises is run again seed by seed, and a seed whose filter fails scores NaN
    everywhere; its seconds are not counted).
    """
    if faults not in ("raise", "nan"):
        raise ValueError(f"faults must be 'raise' or 'nan', got {faults!r}")
    per_batch = max(1, max_members // ensemble_size)
    options = {"duration": duration, "backend": backend, "burn_in_steps": burn_in_steps,
               "inflation": inflation}
    parts, seconds = [], 0.0
    for i in range(0, len(seeds), per_batch):
        batch = list(seeds[i:i + per_batch])
        try:
            out = run_batch(setup, scenario, method, ensemble_size, batch, **options)
        except FilterError:
            if faults == "raise":
                raise
            part, secs = _seed_by_seed(setup, scenario, method, ensemble_size, batch, options)
            parts.append(part)
            seconds += secs
            continue
        parts.append(out.scores)
        seconds += out.filter_seconds
    return {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}, seconds


def _seed_by_seed(setup: Setup, scenario: str, method: str, ensemble_size: int,
                  seeds: list[int], options: dict) -> tuple[dict[str, np.ndarray], float]:
    """``run_batch`` of one seed at a time; a seed whose filter raises FilterError scores NaN
    (the scores of a seed that ran give the shapes: at least one must run, else it raises)."""
    found: dict[int, dict[str, np.ndarray]] = {}
    seconds, last = 0.0, None
    for s in seeds:
        try:
            out = run_batch(setup, scenario, method, ensemble_size, [s], **options)
        except FilterError as err:
            last = err
            continue
        found[s] = out.scores
        seconds += out.filter_seconds
    if not found:
        raise last  # type: ignore[misc]  # every seed failed: the last seed's fault
    shapes = next(iter(found.values()))
    nan = {k: np.full_like(v, np.nan) for k, v in shapes.items()}
    return {k: np.concatenate([found.get(s, nan)[k] for s in seeds]) for k in shapes}, seconds
