"""The report's opening sentences, every one computed from the results (``results`` records)
through the claims' one computation (``claims``)."""

from __future__ import annotations

import html
from collections.abc import Mapping, Sequence
from typing import Any

from armlib.pipeline import claims as cl
from armlib.pipeline.results import METHOD_LABELS, Cell, Cells, Records, paper_cells

__all__ = ["PF_CONVERGED", "summary", "summary_html"]

#: The particle filter counts as converged while its RMSE is at most this many times the best
#: Kalman filter's (EKF or UKF) on its seeds
PF_CONVERGED = 1.25


def _cell_text(cell: Cell, score: str = "rmse") -> str:
    c = cell.scores[score]
    return f"{c[:, 2].mean():.4f} / {c[:, 3].mean():.4f}"


def _claims_text(cells: Cells, group: str, paper: Mapping[str, Any], p: cl.Pairing,
                 score: str = "rmse") -> tuple[str, int, int]:
    """'supported in k of n comparisons, ..., the paper's difference excluded in j of n' for
    the RMSE claims of ``group`` ('method' or 'size')."""
    found = [o for c in cl.comparisons(p, time=False) if c.group == group
             if (o := cl.evaluate(cells, c, score=score, paper=paper)) is not None]
    counts = {v: sum(o.verdict == v for o in found) for v in ("supported", "contradicted")}
    excluded = sum(not o.low <= o.paper_difference <= o.high for o in found)
    n = len(found)
    text = (f"supported in {counts['supported']} of {n} comparisons, contradicted in "
            f"{counts['contradicted']}, not resolved in {n - sum(counts.values())}; the paper's "
            f"own difference excluded by our 95 % interval in {excluded} of {n}")
    return text, counts["supported"], n


def _fit_text(fit: Mapping[str, Any]) -> str:
    where = " (" + ", ".join(
        f"{n} = {v:.3g} ± {s:.2g}" + (" at its bound" if b else "") for n, v, s, b in
        zip(fit["names"], fit["values"], fit["sd"],
            fit.get("at_bound", [False] * len(fit["names"])), strict=True))
    cond = fit.get("condition")
    conditioning = "" if cond is None else (
        f"; Jacobian condition number {cond:.3g}"
        + (", near-singular" if fit.get("near_singular") else ""))
    return (where + f"; fit residual {', '.join(f'{100 * r:+.1f} %' for r in fit['residual'])}"
            + conditioning + ")")


def _predictions_text(cells: Cells, paper: Mapping[str, Any], p: cl.Pairing,
                      fitted: Sequence[tuple[str, int]]) -> list[str]:
    """Which of the paper's numbers the set-up of ``cells`` reproduces within
    REPRODUCED_WITHIN, the fitted ones apart from the predicted ones."""
    found = cl.predictions(cells, paper, p, fitted)
    within = f"{100 * cl.REPRODUCED_WITHIN:g} %"

    def names(rows: list[cl.Prediction]) -> str:
        return "; ".join(f"{f.label} ({100 * f.deviation:+.1f} %)" for f in rows) or "none"

    out = []
    for role, kind, what in (("fitted", "cell", "fitted Table 1 values"),
                             ("predicted", "cell", "predicted Table 1 values"),
                             ("predicted", "difference", "predicted RMSE differences")):
        rows = [f for f in found if f.role == role and f.kind == kind]
        if not rows:
            continue
        ok = [f for f in rows if f.reproduced]
        bad = [f for f in rows if not f.reproduced]
        inside = sum(f.paper_in_single_runs for f in rows)
        out.append(f"Calibrated set-up, the paper's {what}: {len(ok)} of {len(rows)} within "
                   f"{within} — reproduced: {names(ok)}; not reproduced: {names(bad)}; the "
                   f"paper's value inside the central 95 % of our single runs in {inside} of "
                   f"{len(rows)}.")
    return out


def _references_text(name: str, cells: Cells, p: cl.Pairing, references: Sequence[tuple[str, int]],
                     pf: tuple[str, int], kalman: Sequence[str]) -> str | None:
    pf_cell = cells.get(method=pf[0], ensemble_size=pf[1])
    if pf_cell is None:
        return None
    chosen = sorted((c for m, n in references
                     if (c := cells.get(method=m, ensemble_size=n)) is not None),
                    key=lambda c: (c.method, c.ensemble_size))
    refs = [f"{METHOD_LABELS[c.method]} {_cell_text(c)}" for c in chosen]
    ratios = []
    for n in p.ours:
        for m in p.methods:
            cell = cells.get(method=m, ensemble_size=n)
            if cell is not None:
                r = [cl.pf_ratio(cell, pf_cell, sc) for sc in ("rmse", "rmse_burn_in")
                     if sc in cell.scores and sc in pf_cell.scores]
                ratios.append(f"{METHOD_LABELS[m]} {n} "
                              + ", after the burn-in ".join(f"{x[0]:.2f} / {x[1]:.2f}"
                                                            for x in r))
    conv = cl.pf_convergence(cells, pf[0])
    plateau = "" if conv is None or conv.change is None else (
        f" Its convergence in the particle count ({', '.join(map(str, conv.counts))}): "
        + ("plateaued" if conv.plateau else "not plateaued")
        + f" (largest relative change from {conv.counts[-2]} to {conv.counts[-1]} "
        f"particles {100 * max(float(abs(c).max()) for c in conv.change.values()):.1f} %, "
        f"plateau means at most {100 * cl.PF_PLATEAU:g} %).")
    filters = [c for c in cells if c.method in kalman]
    warn = ""
    if filters:
        best_kf = min(filters, key=lambda c: c.scores["rmse"][:, 2:].mean())
        worse = 1.0 / cl.pf_ratio(best_kf, pf_cell).max()
        if worse > PF_CONVERGED:
            warn = (f" The particle filter has not converged here: its RMSE is "
                    f"{worse:.1f} times the {METHOD_LABELS[best_kf.method]}'s "
                    "on its seeds, so it is no yardstick for this set-up.")
    return (f"Reference estimators, {name} set-up (mean RMSE ω1 / ω2 over every step, "
            f"PF with {pf[1]} particles): {'; '.join(refs)}. Ratio of each EnKF's "
            f"RMSE to the PF's on the PF's {len(pf_cell.seeds)} seeds (every "
            f"step, after the burn-in): {'; '.join(ratios)}.{plateau}{warn}")


def _study_text(points: Records, paper: Mapping[str, Any], p: cl.Pairing) -> list[str]:
    best = cl.best_match(points, paper, p)
    sr = best["sr_advantage_points"]
    out = [f"Across the scanned set-up ({len(points)} points, each over both windows): "
           f"EnKF-SR's lower RMSE is supported in all four comparisons at {len(sr)} "
           f"of {best['evaluated']} point-windows"
           + (f" ({', '.join(sr[:4])}{', ...' if len(sr) > 4 else ''})" if sr else "") + "."]
    b, bs = best["best"], best["best_with_sr_advantage"]
    within = 100 * cl.REPRODUCED_WITHIN
    if best["reproduced"]:
        out.append(f"The set-up {bs['point']} ({bs['window']}) reproduces all eight RMSE "
                   f"values within {100 * bs['deviation']:.0f} % and EnKF-SR's advantage "
                   "at once.")
    elif b is not None:
        tail = (f"; among the points with EnKF-SR's advantage the closest misses by "
                f"{100 * bs['deviation']:.0f} % ({bs['point']}, {bs['window']})" if bs
                else "; EnKF-SR's advantage holds at no point")
        out.append(f"No set-up in the scanned range reproduces all eight RMSE values "
                   f"(within {within:.0f} %) and EnKF-SR's advantage at "
                   f"once: the closest misses by {100 * b['deviation']:.0f} % (largest "
                   f"relative deviation, {b['point']}, {b['window']}){tail}.")
    return out


def summary(tables: Mapping[str, Cells], paper: Mapping[str, Any], p: cl.Pairing,
            points: Records | None = None, fit: Mapping[str, Any] | None = None,
            references: Sequence[tuple[str, int]] = (), pf: tuple[str, int] | None = None,
            kalman: Sequence[str] = ("ekf", "ukf"), study: cl.Pairing | None = None,
            fitted: Sequence[tuple[str, int]] = ()) -> list[str]:
    """The report's opening sentences, every one computed from the results.

    tables: set-up name ('default', 'calibrated') -> its Monte Carlo cells (the free scenario's
    are used; the references' too); p: our Table 1 cells standing for the paper's; points: the
    study's points (``results.StudyPoint``), whose cells stand for the paper's by ``study``
    (default: ``p``); fit: calibration.json's "fit"; references: the reference cells (method,
    N) and pf the particle filter's among them; kalman: the methods the particle filter is
    checked against; fitted: the paper's Table 1 cells (method, N) the calibration fitted (the
    calibrated set-up's other numbers are its predictions).
    """
    out = []
    theirs = paper_cells(paper)
    base, mod = p.methods
    small_p, large_p = min(p.sizes), max(p.sizes)
    small, large = p.sizes[small_p], p.sizes[large_p]
    pb = theirs.get(method=base, ensemble_size=small_p)
    pm = theirs.get(method=mod, ensemble_size=large_p)
    for name, every in tables.items():
        cells = every.select(scenario="free")
        dev = cl.max_deviation(cells, paper, p, "rmse")
        if dev is None:
            out.append(f"{name.capitalize()} set-up: Table 1 incomplete, nothing to compare.")
            continue
        where = _fit_text(fit) if name == "calibrated" and fit is not None else ""
        ok = dev <= cl.REPRODUCED_WITHIN
        out.append(
            f"RMSE magnitude, {name} set-up{where}: {'reproduced' if ok else 'not reproduced'}"
            f" — {METHOD_LABELS[base]} N = {small} gives "
            f"{_cell_text(cells.get(method=base, ensemble_size=small))} rad/s (ω1 / ω2) against "
            f"the paper's {pb.rmse_omega1:g} / {pb.rmse_omega2:g}, {METHOD_LABELS[mod]} N = "
            f"{large} {_cell_text(cells.get(method=mod, ensemble_size=large))} against "
            f"{pm.rmse_omega1:g} / {pm.rmse_omega2:g}; the largest deviation of the "
            f"eight values is {100 * dev:.0f} % (reproduced means within "
            f"{100 * cl.REPRODUCED_WITHIN:.0f} %).")
        if name == "calibrated":
            out += _predictions_text(cells, paper, p, fitted)
        text, k, n = _claims_text(cells, "method", paper, p)
        out.append(f"{METHOD_LABELS[mod]} lower than {METHOD_LABELS[base]}, {name} set-up: "
                   f"{'reproduced' if k == n and n else 'not reproduced'} — {text}.")
        text, k, n = _claims_text(cells, "size", paper, p)
        out.append(f"{large} members lower than {small}, {name} set-up: "
                   f"{'reproduced' if k == n and n else 'not reproduced'} — {text}.")
        if pf is not None:
            line = _references_text(name, cells, p, references, pf, kalman)
            if line is not None:
                out.append(line)
    if points:
        out += _study_text(points, paper, study or p)
    return out


def summary_html(lines: list[str]) -> str:
    """The summary as an HTML list."""
    from armlib.pipeline.tables import Raw

    return Raw("<ul>" + "".join(f"<li>{html.escape(s)}</li>" for s in lines) + "</ul>")
