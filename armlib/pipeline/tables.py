"""The report's result tables as HTML: Table 1 (one run per cell, and over seeds), the claims,
the dt scan, the calibration's fit, the particle filter's convergence, the benchmark.

Every table is a view of ``results`` records; every statistic of a claim comes from ``claims``.
"""

from __future__ import annotations

import html
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from armlib.calibration import NEAR_SINGULAR
from armlib.metrics import mean_interval
from armlib.pipeline import claims as cl
from armlib.pipeline.results import (
    METHOD_LABELS,
    Calibration,
    Cells,
    Records,
    SingleRun,
    paper_cells,
)

__all__ = ["SCAN_HEADS", "Raw", "bench_table", "claims_table", "dt_table", "fit_table",
           "fit_diagnosis", "html_table", "mc_table1", "pf_convergence_text",
           "pf_table", "predictions_table", "scan_table", "table1"]


class Raw(str):
    """A table cell that is already HTML (not escaped)."""


def html_table(header: list[str], rows: list[list[str]], caption: str = "",
               cls: str = "armlib") -> str:
    """An HTML table; cells are escaped unless they are ``Raw``."""
    def cell(c: Any, tag: str) -> str:
        return f"<{tag}>{c if isinstance(c, Raw) else html.escape(str(c))}</{tag}>"
    head = "".join(cell(h, "th") for h in header)
    body = "".join("<tr>" + "".join(cell(c, "td") for c in r) + "</tr>" for r in rows)
    cap = f"<caption>{html.escape(caption)}</caption>" if caption else ""
    return f'<table class="{cls}">{cap}<thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>'


def _order(method: str) -> int:
    return list(METHOD_LABELS).index(method) if method in METHOD_LABELS else 99


def table1(runs: Records[SingleRun], paper: Mapping[str, Any], scenario: str) -> str:
    """Table 1 (RMSE of omega1 and omega2, filter time) of one scenario's single runs beside
    the paper's."""
    chosen = sorted(runs.select(scenario=scenario),
                    key=lambda r: (r.ensemble_size, _order(r.method)))
    theirs_table = paper_cells(paper)
    header = ["", *[f"{METHOD_LABELS.get(r.method, r.method)}, N = {r.ensemble_size}"
                    for r in chosen]]
    rows = []
    for key, label, unit, fmt in (("omega1", "RMSE ω1 shoulder", "rad/s", "{:.4f}"),
                                  ("omega2", "RMSE ω2 elbow", "rad/s", "{:.4f}"),
                                  ("time", "filter wall time", "s", "{:.3f}")):
        row = [f"{label} ({unit})"]
        for r in chosen:
            ours = r.metrics["filter_seconds"] if key == "time" else r.metrics["rmse"][key]
            cell = (theirs_table.get(method=r.method, ensemble_size=r.ensemble_size)
                    if scenario == "free" else None)
            theirs = getattr(cell, f"rmse_{key}" if key != "time" else "time") if cell else None
            row.append(fmt.format(ours) + (f" (paper {theirs:g})" if theirs is not None else ""))
        rows.append(row)
    return html_table(header, rows, caption=f"Table 1, {scenario} scenario: one run "
                      f"(seed {chosen[0].seed}) per cell, the paper's value in "
                      "brackets" if chosen else "no runs")


def _digits(digits: int, width: float) -> int:
    """Decimals to print an interval of this width with: ``digits``, or more (up to 12) when
    the interval is narrower than a unit of the last one (it would print as zeros)."""
    if not np.isfinite(width) or width <= 0 or width >= 10.0**-digits:
        return digits
    return min(12, int(np.ceil(-np.log10(width))) + 1)


def _fmt_interval(samples: np.ndarray, digits: int = 4) -> str:
    mean, low, high = mean_interval(samples)
    return f"{mean:.{digits}f} [{low:.{digits}f}, {high:.{digits}f}]"


def mc_table1(cells: Cells, paper: Mapping[str, Any], scenario: str, methods: Sequence[str],
              sizes: Sequence[int], references: Sequence[tuple[str, int]] = (),
              pf: tuple[str, int] | None = None, title: str = "Table 1") -> str:
    """Table 1 over seeds: mean RMSE with its 95 % interval (every analysis step, and after the
    burn-in when the cells have it), median filter time, the paper's.

    references: further cells (method, N) (the reference estimators) as columns; pf: the
    particle filter's cell, whose RMSE each column is divided by in a last row.
    """
    on = cells.select(scenario=scenario)
    chosen = [c for n in sizes for m in methods
              if (c := on.get(method=m, ensemble_size=n)) is not None]
    chosen += [c for m, n in references if (c := on.get(method=m, ensemble_size=n)) is not None]
    if not chosen:
        return "<p>no Monte Carlo results</p>"
    ref_methods = {m for m, _ in references}
    pf_method = pf[0] if pf is not None else None
    header = ["", *[f"{METHOD_LABELS.get(c.method, c.method)}"
                    + (f", N = {c.ensemble_size}" if c.method not in ref_methods
                       or c.method == pf_method else "")
                    + (" particles" if c.method == pf_method else "") for c in chosen]]
    burn = all("rmse_burn_in" in c.scores for c in chosen)
    keys = [(2, "rmse", "RMSE ω1 shoulder (rad/s)"), (3, "rmse", "RMSE ω2 elbow (rad/s)")]
    if burn:
        keys += [(2, "rmse_burn_in", "RMSE ω1 after the burn-in (rad/s)"),
                 (3, "rmse_burn_in", "RMSE ω2 after the burn-in (rad/s)")]
    keys += [("time", "", "median filter time (CPU s)"),
             ("acc", "", "accuracy ω1, ω2 (%; the paper: > 96)" if scenario == "free"
              else "accuracy ω1, ω2 (%)")]
    p = on.get(method=pf[0], ensemble_size=pf[1]) if pf is not None else None
    if p is not None:
        keys.append(("ratio", "", "RMSE ω1, ω2 / the PF's (all steps; after the burn-in)"))
    theirs_table = paper_cells(paper)
    rows = []
    for key, score, label in keys:
        row = [label]
        for a in chosen:
            pcell = (theirs_table.get(method=a.method, ensemble_size=a.ensemble_size)
                     if scenario == "free" else None)
            if key == "acc":  # our definition: 100 (1 - RMSE / RMS(truth)); the paper: "96 %"
                acc = a.scores["accuracy"].mean(0)
                row.append(f"{acc[2]:.1f}, {acc[3]:.1f}")
                continue
            if key == "ratio":
                scores = ("rmse", "rmse_burn_in") if burn else ("rmse",)
                row.append("; ".join(", ".join(f"{r:.2f}" for r in cl.pf_ratio(a, p, sc))
                                     for sc in scores))
                continue
            if key == "time":
                if a.seconds is None:
                    row.append("—")
                    continue
                text = f"{np.median(a.seconds):.3f}"
                theirs = pcell.time if pcell else None
            else:
                text = _fmt_interval(a.scores[score][:, key])
                theirs = pcell.rmse(key) if pcell and score == "rmse" else None
            row.append(Raw(html.escape(text) + (f"<br><i>paper {theirs:g}</i>"
                                                if theirs is not None else "")))
        rows.append(row)
    seeds = sorted({len(c.seeds) for c in chosen})
    reps = sorted({len(c.seconds) for c in chosen if c.seconds is not None})
    caption = (f"{title}, {scenario} scenario, Monte Carlo over {'/'.join(map(str, seeds))} "
               "seeds: mean RMSE [95 % confidence interval]")
    if reps:
        caption += (f"; median CPU time of the filter over {'/'.join(map(str, reps))} single "
                    "runs (best of repeats each)")
    if scenario == "free":
        caption += ("; the paper's single-run value below (its time: the whole simulation on "
                    "its machine)")
    if references:
        caption += ("; the references over the first seeds of the same list (EKF, UKF and no "
                    "filter start from a first-guess ensemble of the N shown in their cell name)"
                    "; ratios to the PF over the PF's seeds")
    return html_table(header, rows, caption=caption)


def claims_table(cells: Cells, scenario: str, p: cl.Pairing,
                 paper: Mapping[str, Any] | None = None, score: str = "rmse",
                 window: str = "") -> tuple[str, list[cl.Outcome]]:
    """The paper's claims as paired differences with 95 % intervals and a verdict each.

    With ``paper``, each RMSE row also shows the paper's own difference (from its Table 1) and
    whether our interval excludes it, each time row the paper's relative difference. score:
    the RMSE's window ('rmse': every step, 'rmse_burn_in': after the burn-in; ``window``
    names it in the caption). Time rows need the cells' filter times and are left out without
    them. Returns (HTML table, the outcomes).
    """
    rows, out = [], []
    theirs_table = paper_cells(paper) if paper is not None else None
    for c in cl.comparisons(p):
        o = cl.evaluate(cells, c, scenario, score, paper)
        if o is None:
            continue
        digits = _digits(5 if c.unit == "rad/s" else 4, o.high - o.low)
        b_label = f"{METHOD_LABELS[c.b[0]]} {c.b[1]}"
        if c.quantity == cl.TIME:
            b = cells.get(method=c.b[0], ensemble_size=c.b[1], scenario=scenario)
            size_cell = f"ours: {100 * o.mean / np.median(b.seconds):+.1f} % of {b_label}"
            if o.paper_difference is not None:
                pb = theirs_table.get(method=c.paper_b[0], ensemble_size=c.paper_b[1])
                size_cell += f"; the paper: {100 * o.paper_difference / pb.time:+.1f} %"
        elif o.paper_difference is None:
            size_cell = "—"
        else:
            inside = o.low <= o.paper_difference <= o.high
            size_cell = (f"{o.paper_difference:+.{digits}f} "
                         f"({'inside' if inside else 'outside'} our interval)")
        rows.append([c.text, f"{METHOD_LABELS[c.a[0]]} {c.a[1]} − {b_label}",
                     f"{o.mean:+.{digits}f} {c.unit}",
                     f"[{o.low:+.{digits}f}, {o.high:+.{digits}f}]", str(o.n), o.verdict,
                     size_cell])
        out.append(o)
    if paper is None:  # no claim of the paper's: the same comparisons, as our own questions
        header = ["comparison", "paired difference", "mean", "95 % interval", "seeds",
                  "verdict", "relative size"]
    else:
        header = ["the paper's claim", "paired difference", "mean", "95 % interval", "seeds",
                  "verdict", "the paper's own difference"]
    table = html_table(header, rows, caption=f"Paired comparisons{window}, {scenario} scenario, on "
                       "common random numbers (same truth, measurements and first guess per "
                       "seed)" + ("" if paper is not None else "; the paper makes no claim "
                                  "about this scenario"))
    return table, out


#: A scanned study parameter -> its column head
SCAN_HEADS = {"dt": "dt (s)", "theta0_1": "θ0_1 (rad)", "theta0_2": "θ0_2 (rad)",
              "omega0_1": "ω0_1 (rad/s)", "omega0_2": "ω0_2 (rad/s)", "r_sd": "R sd (rad)",
              "q_sd": "Q sd (rad/s per step)", "guess_omega_sd": "guess spread (rad/s)"}


def scan_table(points: Records, axis: str, fixed: Mapping[str, float], p: cl.Pairing,
               caption: str = "") -> str:
    """A 1-D scan of the study along ``axis`` at the points with ``fixed`` values: per value
    and window, mean RMSE of both methods at our smallest size standing for the paper's, and
    each claim's paired mean difference and verdict."""
    found = {getattr(r, axis): r for r in points
             if all(np.isclose(getattr(r, k), v) for k, v in fixed.items() if k != axis)}
    small = p.ours[0]
    groups = list(dict.fromkeys(c.label for c in cl.comparisons(p, time=False)))
    rows = []
    for value in sorted(found):
        r = found[value]
        for window, score in cl.WINDOWS.items():
            row = [f"{value:.4g}", window]
            for m in p.methods:
                c = r.cells.get(method=m, ensemble_size=small)
                row.append("—" if c is None else f"{c.scores[score][:, 2].mean():.4f} / "
                           f"{c.scores[score][:, 3].mean():.4f}")
            for label in groups:
                found_c = [cl.evaluate(r.cells, c, score=score)
                           for c in cl.comparisons(p, time=False) if c.label == label]
                row.append(" / ".join("—" if o is None else f"{o.mean * 1e3:+.2f} "
                                      f"{o.verdict.split(' ')[0]}" for o in found_c))
            rows.append(row)
    return html_table([SCAN_HEADS.get(axis, axis), "window",
                       *[f"{METHOD_LABELS[m]} {small}" + (" RMSE ω1 / ω2" if i == 0 else "")
                         for i, m in enumerate(p.methods)],
                       *[f"{g} (×1e-3; ω1 / ω2)" for g in groups]], rows,
                      caption=caption or f"The scan of {axis} at the default of the rest: mean "
                      "RMSE and the claims' paired mean differences with verdicts")


def dt_table(points: Records, fixed: Mapping[str, float], p: cl.Pairing) -> str:
    """The dt scan (``scan_table`` along dt)."""
    return scan_table(points, "dt", fixed, p, caption="The time-step scan at the default noise, "
                      "guess spread and initial state (Q per step unchanged): mean RMSE and the "
                      "claims' paired mean differences with verdicts")


def fit_table(calibration: Calibration) -> str:
    """The calibration: fitted values with uncertainty, targets, model, residual."""
    fit, cal = calibration.fit, calibration.settings
    rows = [[n, f"{v:.4g} ± {sd:.2g}" + (" (at its bound)" if bound else ""),
             f"[{lo:g}, {hi:g}]", f"{start:g}"]
            for n, v, sd, bound, lo, hi, start in zip(
                fit["names"], fit["values"], fit["sd"], fit["at_bound"],
                cal["lower"], cal["upper"], cal["start"], strict=True)]
    table = html_table(["parameter", "fitted value ± standard uncertainty", "bounds", "start"],
                       rows, caption="Calibrated parameters (uncertainty: the Monte Carlo "
                       "standard error of the means through the Jacobian at the optimum)")
    rows = [[w, f"{t:g}", f"{m:.5f} ± {s:.5f}", f"{100 * r:+.1f} %"]
            for w, t, m, s, r in zip(("RMSE ω1", "RMSE ω2"), fit["targets"], fit["model"],
                                     fit["model_sem"], fit["residual"], strict=True)]
    return table + html_table(
        ["", "target (paper)", "ours at the optimum (mean ± s.e.)", "residual"], rows,
        caption=f"The fit: {METHOD_LABELS[cal['method']]} N = {cal['ensemble_size']}, "
        f"{len(cal['seeds'])} seeds, every analysis step; {fit['evaluations']} Monte Carlo "
        f"evaluations, {html.escape(fit['message'])}") + Raw(
        f"<p>{html.escape(fit_diagnosis(fit))}</p>")


def fit_diagnosis(fit: Mapping[str, Any]) -> str:
    """The fit's well-posedness in words: the parameters on a bound, the Jacobian's condition
    number and whether it is near-singular (``calibration.NEAR_SINGULAR``)."""
    bound = [n for n, b in zip(fit["names"], fit["at_bound"], strict=True) if b]
    cond = float(fit["condition"])
    out = ("No parameter ended on a bound. " if not bound else
           f"On a bound (the fit wanted to go further; its value is then no estimate): "
           f"{', '.join(bound)}. ")
    out += (f"The Jacobian (relative residuals by log |value|) has condition number "
            f"{cond:.3g}: ")
    out += (f"near-singular (above {NEAR_SINGULAR:g}): the targets hardly tell some "
            f"combination of {', '.join(fit['names'])} apart, and their uncertainties are "
            "unreliable." if fit["near_singular"] else
            f"well-conditioned (at most {NEAR_SINGULAR:g}): the targets tell the parameters "
            "apart.")
    worst = max(abs(r) for r in fit["residual"])
    out += (f" The largest residual is {100 * worst:.2g} % "
            + ("(within " if worst <= cl.REPRODUCED_WITHIN else "(beyond ")
            + f"{100 * cl.REPRODUCED_WITHIN:g} %).")
    return out


def predictions_table(found: Sequence[cl.Prediction], caption: str = "") -> str:
    """The paper's numbers against ours (``claims.predictions``): fitted or predicted, our
    mean with its 95 % interval, the central 95 % of single runs, the relative deviation and
    the tests (within REPRODUCED_WITHIN; the paper's value inside each range)."""
    def yes(b: bool) -> str:
        return "yes" if b else "no"

    rows = [[f.label, f.role, f"{f.paper:+.5f}" if f.kind == "difference" else f"{f.paper:g}",
             f"{f.mean:.5f} [{f.low:.5f}, {f.high:.5f}]",
             f"[{f.single_low:.5f}, {f.single_high:.5f}]", f"{100 * f.deviation:+.1f} %",
             yes(f.reproduced), yes(f.paper_in_interval), yes(f.paper_in_single_runs)]
            for f in found]
    within = f"{100 * cl.REPRODUCED_WITHIN:g} %"
    return html_table(["", "role", "paper", "ours: mean [95 % interval]",
                       "ours: central 95 % of single runs", "deviation",
                       f"within {within}", "paper in our interval",
                       "paper in our single runs"], rows,
                      caption=caption or "The paper's numbers against the model's (RMSE in "
                      "rad/s; differences paired seed by seed; the paper's are single runs)")


def pf_convergence_text(conv: cl.PfConvergence | None) -> str:
    """Whether the particle filter's RMSE has reached its plateau (``claims.pf_convergence``),
    in one sentence."""
    if conv is None or conv.change is None:
        return "The particle filter ran at fewer than two particle counts: no convergence test."
    last, prev = conv.counts[-1], conv.counts[-2]
    changes = "; ".join(f"{w}: {100 * c[0]:+.1f} % / {100 * c[1]:+.1f} % (ω1 / ω2)"
                        for w, c in conv.change.items())
    verdict = (f"it has reached its plateau (every change at most {100 * cl.PF_PLATEAU:g} %)"
               if conv.plateau else f"it has NOT converged (a change above "
               f"{100 * cl.PF_PLATEAU:g} %): more particles than {last} are needed, and its "
               "RMSE is an upper bound of the best possible, not a yardstick")
    return (f"From {prev} to {last} particles the particle filter's mean RMSE changes by "
            f"{changes}: {verdict}.")


def pf_table(cells: Cells, method: str = "pf", scenario: str = "free") -> str:
    """The particle filter's mean RMSE [95 % interval] at each particle count, both windows."""
    counts = [n for n in cells.sizes(method, scenario)
              if "rmse" in cells.get(method=method, ensemble_size=n, scenario=scenario).scores]
    if not counts:
        return "<p>no particle-filter runs</p>"
    chosen = [cells.get(method=method, ensemble_size=n, scenario=scenario) for n in counts]
    rows = []
    for window, score in cl.WINDOWS.items():
        for state, w in cl.STATES:
            found = [mean_interval(c.scores[score][:, state]) for c in chosen]
            rows.append([f"RMSE {w}, {window}", *[f"{m:.4f} [{a:.4f}, {b:.4f}]"
                                                  for m, a, b in found]])
    return html_table(["", *[f"{n} particles" for n in counts]], rows,
                      caption=f"Particle-filter convergence, {scenario} scenario, "
                      f"{len(chosen[-1].seeds)} seeds: mean RMSE [95 % interval]; Table 1 uses "
                      f"{counts[-1]} particles")


def bench_table(bench: dict[str, Any]) -> str:
    """The benchmark's figures (reports/bench.json, written by `make bench`) as a table: the
    per-step times, the floor of a step (when measured) and DAPPER's (when it was there)."""
    rows = []

    def us(r: dict[str, Any], k: str) -> str:
        if k == "numba" and k not in r:
            k = "fast"  # what bench.json called the numba path before
        return f"{r[k].get('min_us', r[k]['median_us']):.1f}" if k in r else "—"

    single = bench.get("single")
    if single:
        for m, r in single["methods"].items():
            cells = [us(r, k) for k in ("numba", "numpy", "plain_numpy", "filterpy")]
            rows.append([f"{METHOD_LABELS.get(m, m)}, one run, N = {single['N']}", *cells])
        floor = single.get("floor")
        if floor:
            for m, total in floor["total_us"].items():
                rows.append([f"{METHOD_LABELS.get(m, m)}, its floor: RK4 {floor['rk4_us']:.1f} "
                             f"+ draws {floor['draws_us']:.1f} + analysis "
                             f"{floor['analysis_us'][m]:.1f}", f"{total:.1f}", "—", "—", "—"])
    batch = bench.get("batch")
    if batch:
        for m, r in batch["methods"].items():
            rows.append([f"{METHOD_LABELS.get(m, m)}, {batch['B']} seeds batched, per run-step",
                         us(r, "numba"), us(r, "numpy"), "—", "—"])
    dapper = bench.get("dapper") or {}
    for n, r in dapper.get("points", {}).items():
        for ours, theirs, label in (("armlib_enkf", "dapper_pertobs", "EnKF 'PertObs'"),
                                    ("armlib_enkf_sr", "dapper_sqrt", "EnKF 'Sqrt'")):
            if theirs in r:
                ratio = r[theirs]["min_us"] / r[ours]["min_us"]
                rows.append([f"against DAPPER {dapper['version']} {label}, one run, N = {n} "
                             f"(DAPPER / armlib {ratio:.1f}x)", us(r, ours), "—", "—", "—",
                             us(r, theirs)])
    headers = ["µs per assimilation step (best round)", "armlib (numba)", "armlib (numpy)",
               "plain numpy EnKF", "filterpy"]
    if dapper.get("points"):
        headers.append("DAPPER")
        rows = [row + ["—"] * (len(headers) - len(row)) for row in rows]
    table = html_table(headers, rows, caption="make bench on " + bench.get("date", "this machine"))
    targets = [[t["target"], t["detail"], "pass" if t["pass"] else "FAIL"]
               for t in bench.get("targets", [])]
    if dapper.get("skipped"):
        targets.append(["DAPPER comparison", f"skipped: {dapper['skipped']}", ""])
    pipe = bench.get("pipeline")
    if pipe:
        targets += [[f"{k} (full warm rebuild)", f"{v:.1f} s of work", ""]
                    for k, v in pipe["work_seconds"].items()]
    return table + html_table(["target", "measured", ""], targets)
