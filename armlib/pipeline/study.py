"""The parameter study, the calibration and the summary in the report.

Study results (``load_study``): ``{point name: {"point": {r_sd, q_sd, guess_omega_sd, dt},
"cells": {"METHOD-N": {"rmse": (S, 4), "rmse_burn_in": (S, 4)}}, "seeds": (S,)}}``. Monte Carlo
tables are ``report.MC`` dicts (``{"METHOD-N": (meta, {"free/rmse": (S, 4), ...})}``).
"""

from __future__ import annotations

import html
import json
from pathlib import Path
from typing import Any

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.colors import LogNorm, TwoSlopeNorm

from armlib.metrics import mean_interval, verdict
from armlib.pipeline.artifacts import verified
from armlib.pipeline.report import (
    MC,
    METHOD_LABELS,
    Raw,
    _mc_cell,
    _split_name,
    html_table,
    pf_ratio,
)

__all__ = ["CLAIMS", "PF_CONVERGED", "REPRODUCED_WITHIN", "WINDOWS", "best_match", "claim_maps",
           "dt_table", "fit_table", "load_calibration", "load_study", "pf_convergence",
           "rmse_maps", "summary"]

#: RMSE window -> score key: every analysis step, or after study.yaml's burn-in
WINDOWS = {"all steps": "rmse", "after the burn-in": "rmse_burn_in"}
#: The paper's claims as paired differences (label, a, b): a - b < 0 claimed, with a and b
#: (method, N)
CLAIMS = (("EnKF-SR − EnKF, N = 200", ("enkf_sr", 200), ("enkf", 200)),
          ("EnKF-SR − EnKF, N = 300", ("enkf_sr", 300), ("enkf", 300)),
          ("EnKF 300 − 200", ("enkf", 300), ("enkf", 200)),
          ("EnKF-SR 300 − 200", ("enkf_sr", 300), ("enkf_sr", 200)))
#: A mean RMSE "reproduces" the paper's value within this relative deviation
REPRODUCED_WITHIN = 0.05
#: The particle filter counts as converged while its RMSE is at most this many times the best
#: Kalman filter's (EKF or UKF) on its seeds
PF_CONVERGED = 1.25
STATES = ((2, "ω1"), (3, "ω2"))
PAPER_CELLS = ("enkf-200", "enkf_sr-200", "enkf-300", "enkf_sr-300")


def load_study(study_dir: str | Path, names: list[str] | None = None) -> dict[str, dict]:
    """Every grid point of the study's finished executions (each checked by its manifest)."""
    study_dir = Path(study_dir)
    if not names:
        names = sorted(p.name for p in study_dir.iterdir()) if study_dir.is_dir() else []
    out: dict[str, dict] = {}
    for n in names:
        meta = json.loads(verified(study_dir / n, "study.json").read_text())
        with np.load(verified(study_dir / n, "study.npz")) as data:
            arrays = {k: data[k] for k in data.files}
        for row in meta["points"]:
            cells: dict[str, dict[str, np.ndarray]] = {}
            for key, v in arrays.items():
                if key.startswith(row["name"] + "/"):
                    _, cell, score = key.split("/")
                    cells.setdefault(cell, {})[score] = v
            out[row["name"]] = {"point": {k: row[k] for k in ("r_sd", "q_sd", "guess_omega_sd",
                                                              "dt")},
                                "cells": cells, "seeds": arrays["seeds"]}
    return out


def load_calibration(folder: str | Path) -> tuple[dict[str, Any], MC]:
    """The calibration execution: (calibration.json, the calibrated set-up's Monte Carlo
    cells as a report.MC)."""
    folder = Path(folder)
    meta = json.loads(verified(folder, "calibration.json").read_text())
    mc: MC = {}
    with np.load(verified(folder, "calibration.npz")) as data:
        for key in data.files:
            cell, rest = key.split("/", 1)
            mc.setdefault(cell, ({}, {}))[1][rest] = data[key]
    return meta, mc


# ----------------------------------------------------------------------------- statistics
#: Our ensemble sizes standing for the paper's 200 and 300 (the tiny test pipeline: 20, 30)
Sizes = tuple[int, int]


def _ours(cell: tuple[str, int], sizes: Sizes) -> str:
    """Our cell name of the paper's (method, 200 or 300)."""
    return f"{cell[0]}-{sizes[(200, 300).index(cell[1])]}"


def _diff(cells: dict, a: tuple[str, int], b: tuple[str, int], state: int,
          score: str, sizes: Sizes = (200, 300)) -> np.ndarray | None:
    ca, cb = cells.get(_ours(a, sizes)), cells.get(_ours(b, sizes))
    if ca is None or cb is None:
        return None
    return ca[score][:, state] - cb[score][:, state]


def _claim(cells: dict, a, b, state: int, score: str,
           sizes: Sizes = (200, 300)) -> dict | None:
    d = _diff(cells, a, b, state, score, sizes)
    if d is None:
        return None
    mean, low, high = mean_interval(d)
    return {"mean": float(mean), "low": float(low), "high": float(high),
            "verdict": verdict(low, high, "negative")}


def _paper_diff(paper: dict, a, b, state: int) -> float:
    t = paper["table1"]
    key = f"rmse_omega{state - 1}"
    return t[f"{a[0]}-{a[1]}"][key] - t[f"{b[0]}-{b[1]}"][key]


def _mc_cells(mc: MC, scenario: str = "free") -> dict[str, dict[str, np.ndarray]]:
    """A report.MC as study cells {METHOD-N: {score: (S, 4)}} on one scenario (the cells with
    results there: ``report._mc_cell`` of each)."""
    cells = {name: _mc_cell(mc, scenario, *_split_name(name)) for name in mc}
    return {name: cell for name, cell in cells.items() if cell is not None}


def _max_deviation(cells: dict, paper: dict, score: str,
                   sizes: Sizes = (200, 300)) -> float | None:
    """The largest relative deviation of the eight mean RMSE (omega1, omega2 of Table 1's
    four cells) from the paper's; None if a cell is missing."""
    devs = []
    for name in PAPER_CELLS:
        method, n = name.split("-")
        ours = _ours((method, int(n)), sizes)
        if ours not in cells or score not in cells[ours]:
            return None
        for state, _ in STATES:
            theirs = paper["table1"][name][f"rmse_omega{state - 1}"]
            devs.append(abs(cells[ours][score][:, state].mean() - theirs) / theirs)
    return float(max(devs))


def _sr_advantage(cells: dict, score: str, sizes: Sizes = (200, 300)) -> bool:
    """EnKF-SR's lower RMSE supported in all four comparisons (omega1, omega2; N = 200, 300)."""
    found = [_claim(cells, a, b, s, score, sizes) for _, a, b in CLAIMS[:2] for s, _ in STATES]
    return all(c is not None and c["verdict"] == "supported" for c in found)


def best_match(results: dict[str, dict], paper: dict,
               sizes: Sizes = (200, 300)) -> dict[str, Any]:
    """The grid point (and window) closest to the paper: the smallest max relative deviation
    of the eight RMSE, overall and among the points where EnKF-SR's advantage is supported;
    and whether any point reproduces all eight (within REPRODUCED_WITHIN) with the advantage."""
    rows = []
    for name, r in results.items():
        for window, score in WINDOWS.items():
            dev = _max_deviation(r["cells"], paper, score, sizes)
            if dev is not None:
                rows.append({"point": name, "window": window, "deviation": dev,
                             "sr_advantage": _sr_advantage(r["cells"], score, sizes)})
    best = min(rows, key=lambda x: x["deviation"]) if rows else None
    with_sr = [x for x in rows if x["sr_advantage"]]
    best_sr = min(with_sr, key=lambda x: x["deviation"]) if with_sr else None
    return {"evaluated": len(rows), "best": best, "best_with_sr_advantage": best_sr,
            "sr_advantage_points": [f"{x['point']} ({x['window']})" for x in with_sr],
            "reproduced": bool(best_sr and best_sr["deviation"] <= REPRODUCED_WITHIN)}


# ----------------------------------------------------------------------------- maps
def _map_grid(results: dict, x: str, y: str, fixed: dict[str, float]
              ) -> tuple[list[float], list[float], dict[tuple[float, float], dict]]:
    found = {}
    for r in results.values():
        p = r["point"]
        if all(np.isclose(p[k], v) for k, v in fixed.items()):
            found[(p[x], p[y])] = r
    xs = sorted({k[0] for k in found})
    ys = sorted({k[1] for k in found})
    return xs, ys, found


AXES = {"r_sd": "measurement noise sd of the angles (rad)",
        "q_sd": "process noise sd of the velocities (rad/s per step)",
        "guess_omega_sd": "first-guess spread of the velocities (rad/s)", "dt": "dt (s)"}


def _heat(ax, xs, ys, values, norm, cmap, annotate):
    im = ax.pcolormesh(np.arange(len(xs) + 1) - 0.5, np.arange(len(ys) + 1) - 0.5, values,
                       norm=norm, cmap=cmap)
    ax.set_xticks(range(len(xs)), [f"{v:g}" for v in xs], fontsize=7)
    ax.set_yticks(range(len(ys)), [f"{v:g}" for v in ys], fontsize=7)
    for (j, i), text in annotate.items():
        r, g, b, _ = im.cmap(im.norm(values[j, i]))
        dark = 0.299 * r + 0.587 * g + 0.114 * b < 0.5  # white text on dark cells
        ax.text(i, j, text, ha="center", va="center", fontsize=6.5,
                color="white" if dark else "black")
    return im


def rmse_maps(results: dict, x: str, y: str, fixed: dict[str, float], window: str,
              size: int = 200, methods: tuple[str, ...] = ("enkf", "enkf_sr"),
              paper: dict | None = None) -> plt.Figure | None:
    """Heatmaps of the mean RMSE of omega1 and omega2 (columns) per method (rows) at N =
    ``size`` over the points with ``fixed`` values, axes ``x`` and ``y``; the paper's value in
    the title. None if the study has no such points."""
    xs, ys, found = _map_grid(results, x, y, fixed)
    if len(xs) < 1 or len(ys) < 1:
        return None
    score = WINDOWS[window]
    fig, axes = plt.subplots(len(methods), 2, figsize=(10, 3.3 * len(methods)), squeeze=False,
                             constrained_layout=True)
    for row, m in enumerate(methods):
        for col, (state, w) in enumerate(STATES):
            vals = np.full((len(ys), len(xs)), np.nan)
            notes = {}
            for (px, py), r in found.items():
                c = r["cells"].get(f"{m}-{size}")
                if c is not None:
                    i, j = xs.index(px), ys.index(py)
                    vals[j, i] = c[score][:, state].mean()
                    notes[(j, i)] = f"{vals[j, i]:.4f}"
            ax = axes[row, col]
            ok = vals[np.isfinite(vals)]
            norm = LogNorm(ok.min(), max(ok.max(), ok.min() * 1.01)) if ok.size else None
            im = _heat(ax, xs, ys, vals, norm, "viridis", notes)
            fig.colorbar(im, ax=ax, shrink=0.85)
            cell = (paper or {}).get("table1", {}).get(f"{m}-{size}")
            theirs = f"; paper {cell[f'rmse_omega{state - 1}']:g}" if cell else ""
            ax.set_title(f"{METHOD_LABELS[m]} N = {size}: mean RMSE {w} (rad/s){theirs}",
                         fontsize=9)
            ax.set_xlabel(AXES[x], fontsize=8)
            ax.set_ylabel(AXES[y], fontsize=8)
    fig.suptitle(f"Mean RMSE over {window}, "
                 + ", ".join(f"{k} = {v:g}" for k, v in fixed.items()))
    return fig


def claim_maps(results: dict, x: str, y: str, fixed: dict[str, float], window: str,
               paper: dict, sizes: Sizes = (200, 300)) -> plt.Figure | None:
    """Heatmaps of each claim's paired mean difference (rows: CLAIMS; columns omega1, omega2)
    with its verdict per cell (S supported, C contradicted, · not resolved; + where the
    paper's own difference lies inside our 95 % interval), and the contour where our mean
    difference equals the paper's (black line). None if the study has no such points."""
    xs, ys, found = _map_grid(results, x, y, fixed)
    if not xs or not ys:
        return None
    score = WINDOWS[window]
    mark = {"supported": "S", "contradicted": "C"}
    fig, axes = plt.subplots(len(CLAIMS), 2, figsize=(10, 3.1 * len(CLAIMS)), squeeze=False,
                             constrained_layout=True)
    for row, (label, a, b) in enumerate(CLAIMS):
        for col, (state, w) in enumerate(STATES):
            theirs = _paper_diff(paper, a, b, state)
            vals = np.full((len(ys), len(xs)), np.nan)
            notes = {}
            for (px, py), r in found.items():
                c = _claim(r["cells"], a, b, state, score, sizes)
                if c is None:
                    continue
                i, j = xs.index(px), ys.index(py)
                vals[j, i] = c["mean"]
                inside = "+" if c["low"] <= theirs <= c["high"] else ""
                notes[(j, i)] = f"{c['mean'] * 1e3:+.2f}\n{mark.get(c['verdict'], '·')}{inside}"
            ax = axes[row, col]
            ok = vals[np.isfinite(vals)]
            span = max(np.abs(ok).max() if ok.size else 1e-6, abs(theirs), 1e-9)
            im = _heat(ax, xs, ys, vals, TwoSlopeNorm(0.0, -span, span), "RdBu_r", notes)
            if len(xs) > 1 and len(ys) > 1 and np.isfinite(vals).all() and \
                    (vals - theirs).min() < 0 < (vals - theirs).max():
                ax.contour(np.arange(len(xs)), np.arange(len(ys)), vals, levels=[theirs],
                           colors="black", linewidths=1.5)
            fig.colorbar(im, ax=ax, shrink=0.85)
            ax.set_title(f"{label}, RMSE {w} (×1e-3 rad/s); paper {theirs * 1e3:+.2f}",
                         fontsize=9)
            ax.set_xlabel(AXES[x], fontsize=8)
            ax.set_ylabel(AXES[y], fontsize=8)
    fig.suptitle(f"The paper's claims over {window} (negative: claim holds; S supported, C "
                 "contradicted, · not resolved; + the paper's difference inside our 95 % "
                 "interval; black line: our mean = the paper's), "
                 + ", ".join(f"{k} = {v:g}" for k, v in fixed.items()), fontsize=9)
    return fig


def dt_table(results: dict, fixed: dict[str, float], paper: dict,
             sizes: Sizes = (200, 300)) -> str:
    """The dt scan: per dt and window, mean RMSE of EnKF and EnKF-SR at 200 and each claim's
    verdict."""
    xs, _, found = _map_grid(results, "dt", "r_sd", fixed)
    rows = []
    for dt in xs:
        r = next(v for k, v in found.items() if k[0] == dt)
        for window, score in WINDOWS.items():
            row = [f"{dt:g}", window]
            for cell in (f"enkf-{sizes[0]}", f"enkf_sr-{sizes[0]}"):
                c = r["cells"].get(cell)
                row.append("—" if c is None else
                           f"{c[score][:, 2].mean():.4f} / {c[score][:, 3].mean():.4f}")
            for _, a, b in CLAIMS:
                found_c = [_claim(r["cells"], a, b, s, score, sizes) for s, _ in STATES]
                row.append(" / ".join("—" if c is None else f"{c['mean'] * 1e3:+.2f} "
                                      f"{c['verdict'].split(' ')[0]}" for c in found_c))
            rows.append(row)
    return html_table(["dt (s)", "window", f"EnKF {sizes[0]} RMSE ω1 / ω2",
                       f"EnKF-SR {sizes[0]}",
                       *[f"{c[0]} (×1e-3; ω1 / ω2)" for c in CLAIMS]], rows,
                      caption="The time-step scan at the default noise and guess spread "
                      "(Q per step unchanged): mean RMSE and the claims' paired mean "
                      "differences with verdicts")


def fit_table(meta: dict[str, Any]) -> str:
    """The calibration: fitted values with uncertainty, targets, model, residual."""
    fit = meta["fit"]
    rows = [[n, f"{v:.4g} ± {sd:.2g}" + (" (at its bound)" if bound else ""),
             f"[{lo:g}, {hi:g}]", f"{start:g}"]
            for n, v, sd, bound, lo, hi, start in zip(
                fit["names"], fit["values"], fit["sd"], fit["at_bound"],
                meta["calibration"]["lower"], meta["calibration"]["upper"],
                meta["calibration"]["start"], strict=True)]
    table = html_table(["parameter", "fitted value ± standard uncertainty", "bounds", "start"],
                       rows, caption="Calibrated parameters (uncertainty: the Monte Carlo "
                       "standard error of the means through the Jacobian at the optimum)")
    rows = [[w, f"{t:g}", f"{m:.5f} ± {s:.5f}", f"{100 * r:+.1f} %"]
            for w, t, m, s, r in zip(("RMSE ω1", "RMSE ω2"), fit["targets"], fit["model"],
                                     fit["model_sem"], fit["residual"], strict=True)]
    cal = meta["calibration"]
    return table + html_table(
        ["", "target (paper)", "ours at the optimum (mean ± s.e.)", "residual"], rows,
        caption=f"The fit: {METHOD_LABELS[cal['method']]} N = {cal['ensemble_size']}, "
        f"{len(cal['seeds'])} seeds, every analysis step; {fit['evaluations']} Monte Carlo "
        f"evaluations, {html.escape(fit['message'])}")


def pf_convergence(mc: MC, scenario: str = "free") -> tuple[plt.Figure | None, str, int]:
    """The particle filter's mean RMSE against its particle count (both windows), a table of
    it, and the count used (the largest)."""
    counts = sorted(int(n.split("-")[1]) for n in mc if n.startswith("pf-")
                    and f"{scenario}/rmse" in mc[n][1])
    if not counts:
        return None, "<p>no particle-filter runs</p>", 0
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.3), constrained_layout=True)
    rows = []
    for window, score in WINDOWS.items():
        for state, w in STATES:
            ms, lo, hi = (np.array(v) for v in zip(*[
                mean_interval(mc[f"pf-{n}"][1][f"{scenario}/{score}"][:, state])
                for n in counts], strict=True))
            ax = axes[state - 2]
            ax.errorbar(counts, ms, yerr=[ms - lo, hi - ms], fmt="o-" if score == "rmse"
                        else "s--", capsize=2, label=window)
            rows.append([f"RMSE {w}, {window}", *[f"{m:.4f} [{a:.4f}, {b:.4f}]"
                                                  for m, a, b in zip(ms, lo, hi, strict=True)]])
    for ax, (_, w) in zip(axes, STATES, strict=True):
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("particles")
        ax.set_title(f"particle filter: mean RMSE {w} (rad/s)", fontsize=9)
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7)
    seeds = len(mc[f"pf-{counts[-1]}"][1][f"{scenario}/seeds"])
    table = html_table(["", *[f"{n} particles" for n in counts]], rows,
                       caption=f"Particle-filter convergence, {scenario} scenario, {seeds} "
                       f"seeds: mean RMSE [95 % interval]; Table 1 uses {counts[-1]} particles")
    return fig, table, counts[-1]


# ----------------------------------------------------------------------------- summary
def _cell_text(cells: dict, name: str, score: str = "rmse") -> str:
    c = cells[name][score]
    return f"{c[:, 2].mean():.4f} / {c[:, 3].mean():.4f}"


def _claims_text(cells: dict, claims, paper: dict, score: str = "rmse",
                 sizes: Sizes = (200, 300)) -> tuple[str, int, int]:
    """'supported 0 of 4, contradicted ..., the paper's difference excluded in k of 4'."""
    found = [(c, _paper_diff(paper, a, b, s)) for _, a, b in claims for s, _ in STATES
             if (c := _claim(cells, a, b, s, score, sizes)) is not None]
    counts = {v: sum(c["verdict"] == v for c, _ in found)
              for v in ("supported", "contradicted")}
    excluded = sum(not c["low"] <= p <= c["high"] for c, p in found)
    n = len(found)
    text = (f"supported in {counts['supported']} of {n} comparisons, contradicted in "
            f"{counts['contradicted']}, not resolved in {n - sum(counts.values())}; the paper's "
            f"own difference excluded by our 95 % interval in {excluded} of {n}")
    return text, counts["supported"], n


def summary(tables: dict[str, MC], paper: dict, results: dict | None = None,
            fit: dict | None = None, pf_count: int | None = None,
            sizes: Sizes = (200, 300), study_sizes: Sizes | None = None) -> list[str]:
    """The report's opening sentences, every one computed from the results.

    tables: set-up name ('default', 'calibrated') -> its Table 1 Monte Carlo (report.MC, free
    scenario; the references too); fit: calibration.json's "fit"; results: the study;
    sizes, study_sizes: our ensemble sizes standing for the paper's 200 and 300 in the tables
    and in the study (default: the same).
    """
    out = []
    study_sizes = sizes if study_sizes is None else study_sizes
    small, large = f"{sizes[0]}", f"{sizes[1]}"
    for name, mc in tables.items():
        cells = _mc_cells(mc)
        dev = _max_deviation(cells, paper, "rmse", sizes)
        if dev is None:
            out.append(f"{name.capitalize()} set-up: Table 1 incomplete, nothing to compare.")
            continue
        where = ""
        if name == "calibrated" and fit is not None:
            where = " (" + ", ".join(
                f"{n} = {v:.3g} ± {s:.2g}" + (" at its bound" if b else "") for n, v, s, b in
                zip(fit["names"], fit["values"], fit["sd"],
                    fit.get("at_bound", [False] * len(fit["names"])), strict=True))
            where += f"; fit residual {', '.join(f'{100 * r:+.1f} %' for r in fit['residual'])})"
        ok = dev <= REPRODUCED_WITHIN
        out.append(
            f"RMSE magnitude, {name} set-up{where}: {'reproduced' if ok else 'not reproduced'}"
            f" — EnKF N = {small} gives {_cell_text(cells, 'enkf-' + small)} rad/s (ω1 / ω2) "
            "against "
            f"the paper's {paper['table1']['enkf-200']['rmse_omega1']:g} / "
            f"{paper['table1']['enkf-200']['rmse_omega2']:g}, EnKF-SR N = {large} "
            f"{_cell_text(cells, 'enkf_sr-' + large)} against "
            f"{paper['table1']['enkf_sr-300']['rmse_omega1']:g} / "
            f"{paper['table1']['enkf_sr-300']['rmse_omega2']:g}; the largest deviation of the "
            f"eight values is {100 * dev:.0f} % (reproduced means within "
            f"{100 * REPRODUCED_WITHIN:.0f} %).")
        text, k, n = _claims_text(cells, CLAIMS[:2], paper, sizes=sizes)
        out.append(f"EnKF-SR lower than EnKF, {name} set-up: "
                   f"{'reproduced' if k == n and n else 'not reproduced'} — {text}.")
        text, k, n = _claims_text(cells, CLAIMS[2:], paper, sizes=sizes)
        out.append(f"{large} members lower than {small}, {name} set-up: "
                   f"{'reproduced' if k == n and n else 'not reproduced'} — {text}.")
        pf = f"pf-{pf_count}" if pf_count else None
        if pf and pf in cells:
            refs = [f"{METHOD_LABELS[m.split('-')[0]]} {_cell_text(cells, m)}"
                    for m in sorted(cells) if m.split("-")[0] in ("pf", "ekf", "ukf", "baseline")
                    and (not m.startswith("pf-") or m == pf)]
            ratios = []
            for cell in (f"enkf-{small}", f"enkf_sr-{small}", f"enkf-{large}",
                         f"enkf_sr-{large}"):
                if cell in cells:
                    r = [pf_ratio(cells[cell], cells[pf], sc) for sc in ("rmse", "rmse_burn_in")
                         if sc in cells[cell] and sc in cells[pf]]
                    ratios.append(f"{METHOD_LABELS[cell.split('-')[0]]} {cell.split('-')[1]} "
                                  + ", after the burn-in ".join(f"{x[0]:.2f} / {x[1]:.2f}"
                                                                for x in r))
            kalman = [c for c in cells if c.split("-")[0] in ("ekf", "ukf")]
            warn = ""
            if kalman:
                best_kf = min(kalman, key=lambda c: cells[c]["rmse"][:, 2:].mean())
                worse = 1.0 / pf_ratio(cells[best_kf], cells[pf]).max()
                if worse > PF_CONVERGED:
                    warn = (f" The particle filter has not converged here: its RMSE is "
                            f"{worse:.1f} times the {METHOD_LABELS[best_kf.split('-')[0]]}'s "
                            "on its seeds, so it is no yardstick for this set-up.")
            out.append(f"Reference estimators, {name} set-up (mean RMSE ω1 / ω2 over every step, "
                       f"PF with {pf_count} particles): {'; '.join(refs)}. Ratio of each EnKF's "
                       f"RMSE to the PF's on the PF's {len(cells[pf]['seeds'])} seeds (every "
                       f"step, after the burn-in): {'; '.join(ratios)}.{warn}")
    if results:
        best = best_match(results, paper, study_sizes)
        n_points = len(results)
        sr = best["sr_advantage_points"]
        out.append(f"Across the scanned set-up ({n_points} points, each over both windows): "
                   f"EnKF-SR's lower RMSE is supported in all four comparisons at {len(sr)} "
                   f"of {best['evaluated']} point-windows"
                   + (f" ({', '.join(sr[:4])}{', ...' if len(sr) > 4 else ''})" if sr else "")
                   + ".")
        b, bs = best["best"], best["best_with_sr_advantage"]
        if best["reproduced"]:
            out.append(f"The set-up {bs['point']} ({bs['window']}) reproduces all eight RMSE "
                       f"values within {100 * bs['deviation']:.0f} % and EnKF-SR's advantage "
                       "at once.")
        elif b is not None:
            tail = (f"; among the points with EnKF-SR's advantage the closest misses by "
                    f"{100 * bs['deviation']:.0f} % ({bs['point']}, {bs['window']})" if bs
                    else "; EnKF-SR's advantage holds at no point")
            out.append(f"No set-up in the scanned range reproduces all eight RMSE values "
                       f"(within {100 * REPRODUCED_WITHIN:.0f} %) and EnKF-SR's advantage at "
                       f"once: the closest misses by {100 * b['deviation']:.0f} % (largest "
                       f"relative deviation, {b['point']}, {b['window']}){tail}.")
    return out


def summary_html(lines: list[str]) -> str:
    """The summary as an HTML list."""
    return Raw("<ul>" + "".join(f"<li>{html.escape(s)}</li>" for s in lines) + "</ul>")
