"""The paper's claims, each computed once: paired differences, their 95 % intervals, verdicts
and the paper's own difference, for the report's claim tables, the study's maps, the dt table
and the summary.

A claim compares two Monte Carlo cells seed by seed (common random numbers): the paper's
modified EnKF against its EnKF at each of its ensemble sizes, and its largest size against its
smallest for each method, in RMSE (omega1, omega2) and in filter time. Our cells stand for the
paper's through a ``Pairing``: the methods of runs.yaml's (or study.yaml's) list, and our
ensemble sizes for the paper's (the sizes of paper.yaml's Table 1 cells).
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from armlib.metrics import mean_interval, verdict
from armlib.pipeline.results import METHOD_LABELS, Cell, Cells, PaperCell, Records, paper_cells

__all__ = ["PF_PLATEAU", "REPRODUCED_WITHIN", "STATES", "TIME", "WINDOWS", "Comparison",
           "Outcome", "Pairing", "PfConvergence", "Prediction", "SeedMismatch", "best_match",
           "comparisons", "evaluate", "max_deviation", "paired", "pairing", "paper_difference",
           "pf_convergence", "pf_ratio", "predictions", "sr_advantage"]

#: RMSE window -> score key: every analysis step, or after study.yaml's burn-in
WINDOWS = {"all steps": "rmse", "after the burn-in": "rmse_burn_in"}
#: The compared states: (state column, symbol)
STATES = ((2, "ω1"), (3, "ω2"))
#: The quantity of a time comparison (else a state column)
TIME = "time"
#: A mean RMSE "reproduces" the paper's value within this relative deviation
REPRODUCED_WITHIN = 0.05
#: The particle filter's mean RMSE has reached its plateau when going from its second-largest
#: particle count to its largest changes it by at most this fraction (each state, each window)
PF_PLATEAU = 0.05


class SeedMismatch(ValueError):
    """Two cells compared seed by seed were not run on the same seeds."""


@dataclass(frozen=True)
class Pairing:
    """Our cells standing for the paper's. methods: (the paper's EnKF, its modified EnKF);
    sizes: the paper's ensemble size -> ours standing for it (ascending)."""

    methods: tuple[str, str]
    sizes: Mapping[int, int]

    @property
    def ours(self) -> list[int]:
        """Our sizes, in the order of the paper's."""
        return list(self.sizes.values())


def pairing(methods: Sequence[str], ensemble_sizes: Sequence[int],
            paper: Mapping[str, Any]) -> Pairing:
    """The pairing of our ``methods`` (the paper's EnKF first, then its modification) and
    ``ensemble_sizes`` with the paper's Table 1 (``Setup.paper``): the paper's own sizes when
    ours include them, else our largest ones in ascending order."""
    theirs = sorted({c.ensemble_size for c in paper_cells(paper)})
    ours = sorted(set(ensemble_sizes))
    if len(methods) < 2:
        raise ValueError(f"methods {list(methods)}: expected the paper's EnKF and its "
                         "modification")
    if set(theirs) <= set(ours):
        sizes = {n: n for n in theirs}
    elif len(ours) >= len(theirs):
        sizes = dict(zip(theirs, ours[-len(theirs):], strict=True))
    else:
        raise ValueError(f"ensemble sizes {ours}: expected at least {len(theirs)} to stand for "
                         f"the paper's {theirs}")
    return Pairing((methods[0], methods[1]), sizes)


@dataclass(frozen=True)
class Comparison:
    """One claim as a paired difference a − b: our cells a, b and the paper's (method, N);
    quantity: a state column (RMSE) or TIME; sign: the claimed sign ('negative',
    'positive'); text: the claim with our sizes; label: short, with the paper's sizes."""

    text: str
    label: str
    group: str  # "method": modified EnKF against EnKF; "size": more members against fewer
    a: tuple[str, int]
    b: tuple[str, int]
    paper_a: tuple[str, int]
    paper_b: tuple[str, int]
    quantity: int | str
    sign: str
    unit: str


def comparisons(p: Pairing, time: bool = True) -> list[Comparison]:
    """Every claim of the paper, in the report's order: the RMSE claims (the modified EnKF
    lower at each size, then the largest size lower for each method, omega1 and omega2 each),
    then (with ``time``) the time claims (the modified EnKF and the largest size slower)."""
    base, mod = p.methods
    lab = METHOD_LABELS
    small, large = min(p.sizes), max(p.sizes)
    s, g = p.sizes[small], p.sizes[large]
    out = []

    def by_method(n, q, text):
        return Comparison(text, f"{lab[mod]} − {lab[base]}, N = {n}", "method",
                          (mod, p.sizes[n]), (base, p.sizes[n]), (mod, n), (base, n), q,
                          "positive" if q == TIME else "negative",
                          "s" if q == TIME else "rad/s")

    def by_size(m, q, text):
        return Comparison(text, f"{lab[m]} {large} − {small}", "size", (m, g), (m, s),
                          (m, large), (m, small), q, "positive" if q == TIME else "negative",
                          "s" if q == TIME else "rad/s")

    for n in p.sizes:
        out += [by_method(n, q, f"{lab[mod]} has lower RMSE {w} than {lab[base]} "
                          f"(N = {p.sizes[n]})") for q, w in STATES]
    for m in p.methods:
        out += [by_size(m, q, f"{g} members give lower RMSE {w} than {s} ({lab[m]})")
                for q, w in STATES]
    if time:
        out += [by_method(n, TIME, f"{lab[mod]} takes longer than {lab[base]} "
                          f"(N = {p.sizes[n]})") for n in p.sizes]
        out += [by_size(m, TIME, f"{g} members take longer than {s} ({lab[m]})")
                for m in p.methods]
    return out


def paired(a: Cell, b: Cell, quantity: int | str, score: str = "rmse") -> np.ndarray:
    """Per-seed difference a − b (S,) of RMSE column ``quantity`` of score ``score`` (e.g.
    'rmse_burn_in'), or of the filter's CPU seconds (TIME), over the seeds both have (the
    first of each list). Raises SeedMismatch unless those are the same seeds."""
    xa = a.seconds if quantity == TIME else a.scores[score]
    xb = b.seconds if quantity == TIME else b.scores[score]
    n = min(len(xa), len(xb))
    if not np.array_equal(a.seeds[:n], b.seeds[:n]):
        raise SeedMismatch(f"{a.scenario}: {a.name} and {b.name} were not run on the same "
                           "seeds")
    if quantity == TIME:
        return xa[:n] - xb[:n]
    return xa[:n, quantity] - xb[:n, quantity]


def paper_difference(paper: Mapping[str, Any], c: Comparison) -> float | None:
    """The paper's own difference of claim ``c`` (its Table 1, one run per cell), or None if
    the paper has not both cells."""
    table = paper_cells(paper)
    pa = table.get(method=c.paper_a[0], ensemble_size=c.paper_a[1])
    pb = table.get(method=c.paper_b[0], ensemble_size=c.paper_b[1])
    if pa is None or pb is None:
        return None
    if c.quantity == TIME:
        return pa.time - pb.time
    return pa.rmse(c.quantity) - pb.rmse(c.quantity)


@dataclass(frozen=True)
class Outcome:
    """A claim measured: the paired mean difference, its 95 % interval [low, high] over n
    seeds, the verdict, and the paper's own difference (None without the paper)."""

    comparison: Comparison
    mean: float
    low: float
    high: float
    n: int
    verdict: str
    paper_difference: float | None

    def as_dict(self) -> dict[str, Any]:
        """The outcome as report.json stores it."""
        return {"claim": self.comparison.text, "mean": self.mean, "low": self.low,
                "high": self.high, "n": self.n, "verdict": self.verdict,
                "paper_difference": self.paper_difference}


def evaluate(cells: Cells, c: Comparison, scenario: str = "free", score: str = "rmse",
             paper: Mapping[str, Any] | None = None) -> Outcome | None:
    """Claim ``c`` on ``cells`` (scenario ``scenario``, RMSE window ``score``); None when a
    cell, its score or (for time) its filter times are missing."""
    ca = cells.get(method=c.a[0], ensemble_size=c.a[1], scenario=scenario)
    cb = cells.get(method=c.b[0], ensemble_size=c.b[1], scenario=scenario)
    if ca is None or cb is None:
        return None
    if c.quantity == TIME and (ca.seconds is None or cb.seconds is None):
        return None
    if c.quantity != TIME and not (score in ca.scores and score in cb.scores):
        return None
    d = paired(ca, cb, c.quantity, score)
    mean, low, high = mean_interval(d)
    theirs = paper_difference(paper, c) if paper is not None else None
    return Outcome(c, float(mean), float(low), float(high), len(d), verdict(low, high, c.sign),
                   theirs)


def max_deviation(cells: Cells, paper: Mapping[str, Any], p: Pairing, score: str = "rmse",
                  scenario: str = "free") -> float | None:
    """The largest relative deviation of our mean RMSE (omega1, omega2 of each of the paper's
    Table 1 cells, by the cell standing for it) from the paper's; None if a cell is missing."""
    found = list(_table_cells(cells, paper, p, scenario, score))
    if len(found) != len(paper_cells(paper)):
        return None
    return float(max(abs(ours[:, state].mean() - pc.rmse(state)) / pc.rmse(state)
                     for pc, ours in found for state, _ in STATES))


def sr_advantage(cells: Cells, p: Pairing, score: str = "rmse") -> bool:
    """The modified EnKF's lower RMSE supported in every comparison (omega1, omega2 at each of
    the paper's sizes)."""
    found = [evaluate(cells, c, score=score) for c in comparisons(p, time=False)
             if c.group == "method"]
    return all(o is not None and o.verdict == "supported" for o in found)


def best_match(points: Records, paper: Mapping[str, Any], p: Pairing) -> dict[str, Any]:
    """The study point (``results.StudyPoint``) and window closest to the paper: the smallest
    max relative deviation of the paper's RMSE values, overall and among the points where the
    modified EnKF's advantage is supported; and whether any point reproduces them all (within
    REPRODUCED_WITHIN) with the advantage."""
    rows = []
    for point in points:
        for window, score in WINDOWS.items():
            dev = max_deviation(point.cells, paper, p, score)
            if dev is not None:
                rows.append({"point": point.name, "window": window, "deviation": dev,
                             "sr_advantage": sr_advantage(point.cells, p, score)})
    best = min(rows, key=lambda x: x["deviation"]) if rows else None
    with_sr = [x for x in rows if x["sr_advantage"]]
    best_sr = min(with_sr, key=lambda x: x["deviation"]) if with_sr else None
    return {"evaluated": len(rows), "best": best, "best_with_sr_advantage": best_sr,
            "sr_advantage_points": [f"{x['point']} ({x['window']})" for x in with_sr],
            "reproduced": bool(best_sr and best_sr["deviation"] <= REPRODUCED_WITHIN)}


def pf_ratio(cell: Cell, pf: Cell, score: str = "rmse") -> np.ndarray:
    """Mean RMSE of omega1, omega2 of ``cell`` over that of the particle filter's cell ``pf``
    (2,), both over the seeds they share (the PF's are the first of the list); raises
    SeedMismatch otherwise."""
    n = min(len(cell.seeds), len(pf.seeds))
    if not np.array_equal(cell.seeds[:n], pf.seeds[:n]):
        raise SeedMismatch("the particle filter's seeds are not the first of the cell's")
    return cell.scores[score][:n, 2:].mean(0) / pf.scores[score][:n, 2:].mean(0)


@dataclass(frozen=True)
class Prediction:
    """One of the paper's numbers against ours: a Table 1 value (``kind`` "cell": a mean RMSE)
    or a claim's difference ("difference": a paired mean difference). role: "fitted" (a
    calibration target) or "predicted"; mean, [low, high]: our mean and its 95 % interval
    over n seeds; single_low, single_high: the central 95 % of our single runs (where one run
    like the paper's falls); deviation: (mean - paper) / |paper|."""

    label: str
    kind: str
    role: str
    paper: float
    mean: float
    low: float
    high: float
    single_low: float
    single_high: float
    n: int

    @property
    def deviation(self) -> float:
        """(ours - paper) / |paper|."""
        return (self.mean - self.paper) / abs(self.paper)

    @property
    def reproduced(self) -> bool:
        """Our mean within REPRODUCED_WITHIN of the paper's number."""
        return abs(self.deviation) <= REPRODUCED_WITHIN

    @property
    def paper_in_interval(self) -> bool:
        """The paper's number inside our mean's 95 % interval."""
        return self.low <= self.paper <= self.high

    @property
    def paper_in_single_runs(self) -> bool:
        """The paper's number inside the central 95 % of our single runs."""
        return self.single_low <= self.paper <= self.single_high


def _prediction(label: str, kind: str, role: str, paper: float, x: np.ndarray) -> Prediction:
    mean, low, high = mean_interval(x)
    a, b = np.quantile(x, [0.025, 0.975])
    return Prediction(label, kind, role, float(paper), float(mean), float(low), float(high),
                      float(a), float(b), len(x))


def _table_cells(cells: Cells, paper: Mapping[str, Any], p: Pairing, scenario: str,
                 score: str) -> Iterator[tuple[PaperCell, np.ndarray]]:
    """(the paper's Table 1 cell, our scores (S, n) of the cell standing for it) for each
    such cell ``cells`` has, with the score."""
    for pc in paper_cells(paper):
        ours = cells.get(method=pc.method, ensemble_size=p.sizes[pc.ensemble_size],
                         scenario=scenario)
        if ours is not None and score in ours.scores:
            yield pc, ours.scores[score]


def _cell_predictions(cells: Cells, paper: Mapping[str, Any], p: Pairing,
                      fitted: Sequence[tuple[str, int]], scenario: str, score: str
                      ) -> list[Prediction]:
    """The Predictions of the paper's Table 1 values (each cell's RMSE omega1, omega2) that
    ``cells`` has."""
    out = []
    for pc, ours in _table_cells(cells, paper, p, scenario, score):
        role = "fitted" if (pc.method, pc.ensemble_size) in set(fitted) else "predicted"
        for state, w in STATES:
            out.append(_prediction(f"{METHOD_LABELS[pc.method]} N = {pc.ensemble_size}, RMSE {w}",
                                   "cell", role, pc.rmse(state), ours[:, state]))
    return out


def predictions(cells: Cells, paper: Mapping[str, Any], p: Pairing,
                fitted: Sequence[tuple[str, int]] = (), scenario: str = "free",
                score: str = "rmse") -> list[Prediction]:
    """Every number of the paper's Table 1 (each cell's RMSE omega1, omega2) and every RMSE
    claim's paper difference against ``cells``: "fitted" for the paper's cells (method, N) in
    ``fitted``, else "predicted". Cells or scores missing are left out."""
    out = _cell_predictions(cells, paper, p, fitted, scenario, score)
    for c in comparisons(p, time=False):
        ca = cells.get(method=c.a[0], ensemble_size=c.a[1], scenario=scenario)
        cb = cells.get(method=c.b[0], ensemble_size=c.b[1], scenario=scenario)
        theirs = paper_difference(paper, c)
        if ca is None or cb is None or theirs is None or score not in ca.scores \
                or score not in cb.scores:
            continue
        out.append(_prediction(f"{c.label}, RMSE {dict(STATES)[c.quantity]}", "difference",
                               "predicted", theirs, paired(ca, cb, c.quantity, score)))
    return out


@dataclass(frozen=True)
class PfConvergence:
    """The particle filter's mean RMSE at each particle count: counts (k,), means: window ->
    (k, 2) mean RMSE of omega1, omega2; change: window -> (2,) the relative change from the
    second-largest count to the largest (None with one count); plateau: every change at most
    PF_PLATEAU."""

    counts: tuple[int, ...]
    means: Mapping[str, np.ndarray]
    change: Mapping[str, np.ndarray] | None

    @property
    def plateau(self) -> bool:
        """Whether the largest count changed every mean RMSE by at most PF_PLATEAU."""
        return self.change is not None and all(
            bool(np.all(np.abs(v) <= PF_PLATEAU)) for v in self.change.values())


def pf_convergence(cells: Cells, method: str = "pf", scenario: str = "free"
                   ) -> PfConvergence | None:
    """The particle filter's convergence in its particle count over the cells of ``method``
    (on the first seeds, which all its counts must share: SeedMismatch otherwise); None
    without such cells."""
    chosen = [c for n in cells.sizes(method, scenario)
              if (c := cells.get(method=method, ensemble_size=n, scenario=scenario)) is not None]
    if not chosen:
        return None
    n = min(len(c.seeds) for c in chosen)
    if any(not np.array_equal(c.seeds[:n], chosen[0].seeds[:n]) for c in chosen):
        raise SeedMismatch(f"{scenario}: {', '.join(c.name for c in chosen)} were not run on "
                           "the same first seeds")
    means = {w: np.array([c.scores[sc][:n, 2:].mean(0) for c in chosen])
             for w, sc in WINDOWS.items() if all(sc in c.scores for c in chosen)}
    change = ({w: m[-1] / m[-2] - 1 for w, m in means.items()} if len(chosen) > 1 else None)
    return PfConvergence(tuple(c.ensemble_size for c in chosen), means, change)
