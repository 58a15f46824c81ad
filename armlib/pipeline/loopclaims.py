"""The closed loop's results, each computed once: per cell (a velocity source with the exact or
the wrong model) the means over seeds of its scores with their 95 % intervals, and the paired
verdicts between loops on the same seeds (common random numbers: the same process and
measurement noise), on the hand's RMS distance from the planned path (mm):

* "EnKF-SR's loop tracks better than EnKF's" at each ensemble size: EnKF-SR − EnKF < 0;
* "each source tracks better than the finite difference": source − finite difference < 0
  (by how much: its mean and interval);
* "the model error worsens each source's tracking": wrong model − exact model > 0.

A diverged seed's scores are NaN (``control.scores``): a paired difference is over the seeds
both loops ran, and says how many were left out; with fewer than two left there is no
verdict. The report's closed-loop section (``loopreport``) and report.json use these.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from armlib.metrics import mean_interval, verdict
from armlib.pipeline.claims import SeedMismatch
from armlib.pipeline.results import ClosedLoop, LoopCell

__all__ = ["FD", "NO_VERDICT", "Estimate", "LoopSummary", "LoopVerdict", "fd_verdicts",
           "model_error_verdicts", "paired", "sr_verdicts", "summaries", "verdicts"]

#: The finite difference's source name (the yardstick of the filters' claims)
FD = "finite_difference"
#: The verdict of a comparison with fewer than two seeds both loops ran
NO_VERDICT = "no verdict: fewer than 2 seeds without divergence"


class Estimate(NamedTuple):
    """A mean over seeds and its 95 % interval (NaN where fewer than 2 seeds remain)."""

    mean: float
    low: float
    high: float


def _estimate(x: np.ndarray) -> Estimate:
    """The mean and interval of the finite values of x (S,)."""
    x = np.asarray(x, dtype=float)
    x = x[np.isfinite(x)]
    if len(x) < 2:
        return Estimate(float(x[0]) if len(x) else float("nan"), float("nan"), float("nan"))
    mean, low, high = mean_interval(x)
    return Estimate(float(mean), float(low), float(high))


@dataclass(frozen=True)
class LoopSummary:
    """One cell's means over the seeds that did not diverge, with 95 % intervals: the hand's
    RMS tracking error (mm), per joint the RMS joint error (rad), the RMS torque (N m), the
    chatter (N m/s) and the velocity estimate's RMSE (rad/s); the seeds and how many
    diverged; the batch's CPU seconds."""

    source: str
    ensemble_size: int
    model_error: float
    label: str
    hand_rms_mm: Estimate
    joint_rms: tuple[Estimate, Estimate]
    effort: tuple[Estimate, Estimate]
    chatter: tuple[Estimate, Estimate]
    velocity_rmse: tuple[Estimate, Estimate]
    seeds: int
    diverged: int
    seconds: float


def summaries(loop: ClosedLoop) -> list[LoopSummary]:
    """Every cell of ``loop`` summarized, in its order."""
    out = []
    for c in loop.cells:
        s = c.scores

        def joints(key: str, s=s) -> tuple[Estimate, Estimate]:
            x = np.asarray(s[key], dtype=float)
            return _estimate(x[:, 0]), _estimate(x[:, 1])

        out.append(LoopSummary(c.source, c.ensemble_size, c.model_error, c.label,
                               _estimate(s["hand_rms_mm"]), joints("joint_rms"),
                               joints("effort"), joints("chatter"), joints("velocity_rmse"),
                               len(c.seeds), int(np.sum(s["diverged"])), c.seconds))
    return out


@dataclass(frozen=True)
class LoopVerdict:
    """A paired difference a − b of the hand's RMS tracking error (mm) over the seeds both
    loops ran (``n``; ``left_out`` diverged in either): its mean and 95 % interval, the claim
    ("negative": a tracks better; "positive": a tracks worse), the verdict, and what is
    compared (``kind``: 'sr_vs_enkf', 'vs_fd' or 'model_error'; the cells' sources, sizes
    and model factors; their labels)."""

    kind: str
    a: str
    b: str
    a_size: int
    b_size: int
    a_model: float
    b_model: float
    a_label: str
    b_label: str
    claim: str
    mean: float
    low: float
    high: float
    n: int
    left_out: int
    verdict: str


def paired(a: LoopCell, b: LoopCell, score: str = "hand_rms_mm") -> tuple[np.ndarray, int]:
    """a's minus b's per-seed ``score`` (S',) over the seeds both loops ran (a finite score),
    and how many seeds were left out. Raises SeedMismatch if their seeds differ."""
    if not np.array_equal(np.asarray(a.seeds), np.asarray(b.seeds)):
        raise SeedMismatch(f"closed loop: {a.label} (model x{a.model_error:g}) and {b.label} "
                           f"(model x{b.model_error:g}) were not run on the same seeds")
    diff = np.asarray(a.scores[score], dtype=float) - np.asarray(b.scores[score], dtype=float)
    keep = np.isfinite(diff)
    return diff[keep], int(np.sum(~keep))


def _verdict(kind: str, a: LoopCell, b: LoopCell, claim: str) -> LoopVerdict:
    diff, left_out = paired(a, b)
    if len(diff) < 2:
        mean, low, high, said = float(np.mean(diff)) if len(diff) else float("nan"), \
            float("nan"), float("nan"), NO_VERDICT
    else:
        m, lo, hi = mean_interval(diff)
        mean, low, high, said = float(m), float(lo), float(hi), verdict(lo, hi, claim)
    return LoopVerdict(kind, a.source, b.source, a.ensemble_size, b.ensemble_size,
                       a.model_error, b.model_error, a.label, b.label, claim, mean, low, high,
                       len(diff), left_out, said)


def sr_verdicts(loop: ClosedLoop, model_error: float = 1.0,
                methods: tuple[str, str] = ("enkf", "enkf_sr")) -> list[LoopVerdict]:
    """At each ensemble size both ensemble filters ran (``methods``: the EnKF, then EnKF-SR)
    with the model of factor ``model_error``: EnKF-SR − EnKF, claimed negative."""
    out = []
    cells = loop.cells.select(model_error=model_error)
    for size in sorted({c.ensemble_size for c in cells.select(source=methods[1])}):
        base = cells.get(source=methods[0], ensemble_size=size)
        mod = cells.get(source=methods[1], ensemble_size=size)
        if base is not None and mod is not None:
            out.append(_verdict("sr_vs_enkf", mod, base, "negative"))
    return out


def fd_verdicts(loop: ClosedLoop, model_error: float = 1.0) -> list[LoopVerdict]:
    """Every source but the finite difference against it (model of factor ``model_error``):
    source − finite difference, claimed negative (the source tracks better); none without a
    finite-difference cell."""
    cells = loop.cells.select(model_error=model_error)
    fd = cells.get(source=FD)
    if fd is None:
        return []
    return [_verdict("vs_fd", c, fd, "negative") for c in cells if c.source != FD]


def model_error_verdicts(loop: ClosedLoop) -> list[LoopVerdict]:
    """Every source with the wrong model against itself with the exact one: wrong − exact,
    claimed positive (the model error worsens the tracking)."""
    out = []
    for c in loop.cells.select(model_error=loop.model_error):
        exact = loop.cells.get(source=c.source, ensemble_size=c.ensemble_size, model_error=1.0)
        if exact is not None:
            out.append(_verdict("model_error", c, exact, "positive"))
    return out


def verdicts(loop: ClosedLoop) -> list[LoopVerdict]:
    """Every verdict of the closed loop: EnKF-SR − EnKF (the exact model, then the wrong
    one), each source − the finite difference (exact model), wrong − exact model."""
    return [*sr_verdicts(loop), *sr_verdicts(loop, loop.model_error), *fd_verdicts(loop),
            *model_error_verdicts(loop)]
