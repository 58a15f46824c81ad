"""The multi-DOF study's results, each computed once: per point the velocities' RMSE, the
spread/RMSE consistency, the divergence rate and the cost per step; the inflation the tuning
chooses; the headline (per method, the smallest N within a margin of the reference's RMSE, at
each n); and the paired verdict "EnKF-SR lower than EnKF" over the (n, N) plane. The notebook
(the tuning's choice), the report's tables and figures and the summary use these.

A run's velocity RMSE is the root mean square over its n joints of each joint's RMSE (over the
steps after the burn-in, or over every step): sqrt(mean_j rmse_j^2), rad/s. A run diverged when
its filter raised a FilterError (its scores are NaN) or that RMSE after the burn-in exceeds the
study's bound.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from armlib.metrics import mean_interval, verdict
from armlib.pipeline.results import Dof, DofCell, Records

__all__ = ["PointSummary", "SrVerdict", "best_inflation", "diverged", "headline",
           "point_summaries", "sr_verdicts", "velocity_rmse"]


def velocity_rmse(cell: DofCell, score: str = "rmse_burn_in") -> np.ndarray:
    """Per seed (S,), the velocities' RMSE: sqrt of the mean over the n joints of
    scores[score][:, n:]^2 (rad/s; NaN for a seed whose filter failed)."""
    x = np.asarray(cell.scores[score], dtype=float)[:, cell.links:]
    return np.sqrt(np.mean(x**2, axis=1))


def diverged(cell: DofCell, bound: float) -> np.ndarray:
    """Per seed (S,), whether the run diverged: a FilterError (NaN) or a velocity RMSE after
    the burn-in above ``bound`` (rad/s)."""
    e = velocity_rmse(cell)
    return ~np.isfinite(e) | (e > bound)


def best_inflation(tuning: Sequence[DofCell], bound: float) -> float:
    """The inflation of the tuning cells (one method and point, one per factor) with the lowest
    mean velocity RMSE after the burn-in over the tuning seeds, a diverged seed counted as
    infinite; ties and an all-diverged tuning go to the smallest factor."""
    if not tuning:
        raise ValueError("best_inflation: no tuning cells")
    scored = []
    for c in sorted(tuning, key=lambda c: c.inflation):
        e = np.where(diverged(c, bound), np.inf, velocity_rmse(c))
        scored.append((float(np.mean(e)), c.inflation))
    best = min(scored, key=lambda x: x[0])
    return best[1] if np.isfinite(best[0]) else scored[0][1]


@dataclass(frozen=True)
class PointSummary:
    """One method at one point and stage: the mean velocity RMSE after the burn-in and over
    every step (rad/s, over the seeds whose filter ran), the velocities' spread over their
    RMSE after the burn-in (sqrt(sum_j spread_j^2 / sum_j rmse_j^2) per seed, from the scores'
    consistency ratios rmse_j^2 / spread_j^2; 1: consistent, below: overconfident), its mean
    over the seeds that ran, the share of diverged seeds, the filter's
    wall seconds per step of one run, the inflation and the number of seeds."""

    links: int
    method: str
    ensemble_size: int
    stage: str
    inflation: float
    rmse_burn_in: float
    rmse: float
    spread_ratio: float
    divergence_rate: float
    seconds_per_step: float
    seeds: int


def _summary(cell: DofCell, steps: int, bound: float) -> PointSummary:
    after, every = velocity_rmse(cell), velocity_rmse(cell, "rmse")
    ran = np.isfinite(after)
    mse = np.asarray(cell.scores["rmse_burn_in"], float)[:, cell.links:] ** 2
    ratio = np.asarray(cell.scores["consistency_burn_in"], float)[:, cell.links:]  # e^2 / s^2
    spread_ratio = np.sqrt(np.sum(mse / ratio, axis=1) / np.sum(mse, axis=1))

    def mean(x: np.ndarray) -> float:  # over the seeds whose filter ran
        return float(np.mean(x[ran])) if ran.any() else float("nan")

    return PointSummary(cell.links, cell.method, cell.ensemble_size, cell.stage, cell.inflation,
                        mean(after), mean(every), mean(spread_ratio),
                        float(np.mean(diverged(cell, bound))),
                        cell.seconds / max(1, int(ran.sum()) * steps), len(after))


def point_summaries(dofs: Records[Dof], stages: Sequence[str] = ("untuned", "tuned")
                    ) -> list[PointSummary]:
    """Every test cell of the executions ``dofs`` summarized, in their order."""
    return [_summary(c, d.steps, d.divergence) for d in dofs for c in d.cells
            if c.stage in stages]


def headline(dofs: Records[Dof], method: str, stage: str, reference: str, within: float
             ) -> dict[int, int | None]:
    """n -> the smallest N at which ``method``'s mean velocity RMSE after the burn-in (stage
    ``stage``, no seed diverged) is at most (1 + within) times the reference's over the same
    seeds (the first of the reference's); None where no N of the grid gets there (n without a
    reference: left out). Raises ValueError if a cell's seeds are not the reference's first."""
    out: dict[int, int | None] = {}
    for d in dofs:
        ref = d.cells.get(method=reference, stage="untuned")
        if ref is None:
            continue
        out[d.links] = None
        for c in sorted(d.cells.select(method=method, stage=stage),
                        key=lambda c: c.ensemble_size):
            k = len(c.seeds)
            if not np.array_equal(ref.seeds[:k], c.seeds):
                raise ValueError(f"n = {d.links}, {c.method} N = {c.ensemble_size}: its seeds "
                                 f"are not the first of the {reference}'s")
            if diverged(c, d.divergence).any():
                continue
            if np.mean(velocity_rmse(c)) <= (1.0 + within) * np.mean(velocity_rmse(ref)[:k]):
                out[d.links] = c.ensemble_size
                break
    return out


@dataclass(frozen=True)
class SrVerdict:
    """The paired difference EnKF-SR − EnKF of the velocity RMSE after the burn-in at one point
    and stage (rad/s): its mean, 95 % interval over the n seeds both filters ran, the verdict
    on the claim that it is negative, and the share of those seeds on which either filter
    diverged (``diverged``: past the bound; a verdict there compares failures)."""

    links: int
    ensemble_size: int
    stage: str
    mean: float
    low: float
    high: float
    n: int
    verdict: str
    diverged: float


def sr_verdicts(dofs: Records[Dof], stage: str, methods: tuple[str, str] = ("enkf", "enkf_sr")
                ) -> list[SrVerdict]:
    """The verdict at every point with both methods (``methods``: the EnKF, then EnKF-SR) at
    ``stage``; seeds where either filter raised are left out (at least 2 must remain).
    Raises ValueError if the two cells' seeds differ."""
    out = []
    for d in dofs:
        for size in sorted({c.ensemble_size for c in d.cells}):
            base = d.cells.get(method=methods[0], ensemble_size=size, stage=stage)
            mod = d.cells.get(method=methods[1], ensemble_size=size, stage=stage)
            if base is None or mod is None:
                continue
            if not np.array_equal(base.seeds, mod.seeds):
                raise ValueError(f"n = {d.links}, N = {size}, {stage}: the two methods were "
                                 "not run on the same seeds")
            diff = velocity_rmse(mod) - velocity_rmse(base)
            ran = np.isfinite(diff)
            if ran.sum() < 2:
                continue
            mean, low, high = mean_interval(diff[ran])
            either = (diverged(mod, d.divergence) | diverged(base, d.divergence))[ran]
            out.append(SrVerdict(d.links, size, stage, float(mean), float(low), float(high),
                                 int(ran.sum()), verdict(low, high, "negative"),
                                 float(np.mean(either))))
    return out
