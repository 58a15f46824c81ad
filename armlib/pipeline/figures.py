"""The report's figures (matplotlib): the paper's Figures 2 and 3, the hand path, erratum 1's
energy, the ensemble-size sweep, the consistency, the particle filter's convergence and the
study's maps. Each is a view of ``results`` records; the claims' statistics come from
``claims``.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping, Sequence
from typing import Any

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.colors import LogNorm, TwoSlopeNorm

from armlib import kinematics
from armlib.arm import Arm, kinetic_energy, omega_dot, omega_dot_as_printed, rk4_step
from armlib.methods import ENSEMBLE_METHODS
from armlib.metrics import mean_interval
from armlib.pipeline import claims as cl
from armlib.pipeline.results import METHOD_LABELS, Cells, Records, SingleRun, paper_cells
from armlib.pipeline.tables import map_grid

__all__ = ["AXES", "claim_maps", "consistency_figure", "energy_figure", "hand_path_figure",
           "pf_figure", "rmse_maps", "sweep_figure", "velocity_figures"]

#: A study parameter -> its axis label
AXES = {"r_sd": "measurement noise sd of the angles (rad)",
        "q_sd": "process noise sd of the velocities (rad/s per step)",
        "guess_omega_sd": "first-guess spread of the velocities (rad/s)", "dt": "dt (s)",
        "omega0_1": "the truth's initial shoulder velocity ω0_1 (rad/s)",
        "omega0_2": "the truth's initial elbow velocity ω0_2 (rad/s)",
        "theta0_1": "the truth's initial shoulder angle θ0_1 (rad)",
        "theta0_2": "the truth's initial elbow angle θ0_2 (rad)"}


def _method_runs(runs: Records[SingleRun], scenario: str, ensemble_size: int
                 ) -> Iterator[tuple[int, str, Mapping[str, np.ndarray], bool]]:
    """(colour index, method, trajectory arrays, is-first) for each method that has this run."""
    found = [(k, r) for k, m in enumerate(METHOD_LABELS)
             if (r := runs.get(scenario=scenario, method=m, ensemble_size=ensemble_size))]
    for j, (k, r) in enumerate(found):
        yield k, r.method, r.trajectory, j == 0


def velocity_figures(runs: Records[SingleRun], scenario: str, ensemble_size: int) -> plt.Figure:
    """Truth, EnKF and EnKF-SR estimates of omega1 and omega2 (the paper's Figures 2 and 3)."""
    fig, axes = plt.subplots(2, 1, figsize=(9, 6), sharex=True, constrained_layout=True)
    for k, method, a, first in _method_runs(runs, scenario, ensemble_size):
        t = a["t"][1:]
        for ax, i in zip(axes, (2, 3), strict=True):
            if first:
                ax.plot(t, a["x"][1:, i], color="black", lw=1.4, label="truth")
            ax.plot(t, a["mean"][:, i], color=f"C{k + 1}", lw=0.9,
                    label=f"{METHOD_LABELS[method]}")
            ax.fill_between(t, a["mean"][:, i] - a["spread"][:, i],
                            a["mean"][:, i] + a["spread"][:, i], color=f"C{k + 1}", alpha=0.2,
                            lw=0)
    for ax, j, joint in zip(axes, (1, 2), ("shoulder", "elbow"), strict=True):
        ax.set_ylabel(f"$\\omega_{j}$ {joint} (rad/s)")
        ax.legend(loc="upper right", fontsize=8)
    axes[0].set_title(f"Figure {2}: shoulder, Figure {3}: elbow — {scenario} scenario, "
                      f"N = {ensemble_size} (band: ± ensemble spread)")
    axes[-1].set_xlabel("t (s)")
    return fig


def hand_path_figure(runs: Records[SingleRun], arm: Arm, scenario: str,
                     ensemble_size: int) -> plt.Figure:
    """Hand path in x-y: truth and each method's estimate, and the arm at t = 0."""
    fig, ax = plt.subplots(figsize=(5.5, 5), constrained_layout=True)
    for k, method, a, first in _method_runs(runs, scenario, ensemble_size):
        if first:
            _, hand = kinematics.forward(arm, a["x"][:, :2])
            ax.plot(*hand.T, color="black", lw=1.4, label="truth")
            elbow0, hand0 = kinematics.forward(arm, a["x"][0, :2])
            ax.plot([0, elbow0[0], hand0[0]], [0, elbow0[1], hand0[1]], "o-", color="C0", lw=3,
                    label="arm at t = 0")
        _, est = kinematics.forward(arm, a["mean"][:, :2])
        ax.plot(*est.T, color=f"C{k + 1}", lw=0.8, label=METHOD_LABELS[method])
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(f"hand path, {scenario} scenario")
    ax.legend(fontsize=8)
    return fig


def energy_figure(arm: Arm, x0: np.ndarray, dt: float, seconds: float) -> plt.Figure:
    """Erratum 1: kinetic energy of the free arm with the corrected and the printed sign."""
    steps = int(round(seconds / dt))

    def simulate(acc):
        xs = [np.asarray(x0, float)]
        for _ in range(steps):
            xs.append(rk4_step(lambda x, _t: np.concatenate([x[2:], acc(arm, x[:2], x[2:])]),
                               xs[-1], 0.0, dt))
        return np.array(xs)

    t = np.arange(steps + 1) * dt
    fig, ax = plt.subplots(figsize=(7, 3.2), constrained_layout=True)
    ax.semilogy(t, kinetic_energy(arm, simulate(omega_dot)), label="corrected: "
                r"$M^{-1}(\tau - C\omega - B\omega)$")
    ax.semilogy(t, kinetic_energy(arm, simulate(omega_dot_as_printed)), "--",
                label=r"as printed: $M^{-1}(C\omega + B\omega)$")
    ax.set_xlabel("t (s)")
    ax.set_ylabel("kinetic energy (J)")
    ax.set_title("Erratum 1: the free arm (τ = 0) with B positive definite")
    ax.legend(fontsize=8)
    return fig


def _ensemble_cells(cells: Cells, scenario: str) -> Iterator[tuple[int, str, list[int], list]]:
    """(colour index, method, its sizes, its cells) of each ensemble method with cells."""
    for k, method in enumerate(METHOD_LABELS):
        if method not in ENSEMBLE_METHODS:
            continue
        sizes = cells.sizes(method, scenario)
        yield k, method, sizes, [cells.get(method=method, ensemble_size=n, scenario=scenario)
                                 for n in sizes]


def sweep_figure(cells: Cells, scenario: str, paper: Mapping[str, Any] | None = None,
                 references: Sequence[tuple[str, int]] = ()) -> plt.Figure:
    """RMSE of omega1 and omega2 (mean and 95 % interval) and filter time against N, for the
    ensemble filters; the reference cells (method, N) as horizontal lines at their mean
    RMSE."""
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.8), constrained_layout=True)
    common = 0
    styles = (":", "-.", "--", (0, (1, 3)))
    for j, (method, n) in enumerate(references):
        cell = cells.get(method=method, ensemble_size=n, scenario=scenario)
        if cell is None:
            continue
        label = METHOD_LABELS[method] + (f" ({n} particles)" if method == "pf" else "")
        for ax, key in zip(axes[:2], (2, 3), strict=True):
            ax.axhline(cell.scores["rmse"][:, key].mean(), color="grey",
                       ls=styles[j % len(styles)], lw=1.2,
                       label=f"{label}, {len(cell.seeds)} seeds")
    for k, method, sizes, chosen in _ensemble_cells(cells, scenario):
        if not sizes:
            continue
        common = min(len(c.seeds) for c in chosen)  # the same seeds at every N: paired
        for ax, key in zip(axes[:2], (2, 3), strict=True):
            mean, low, high = (np.array(v) for v in zip(
                *[mean_interval(c.scores["rmse"][:common, key]) for c in chosen], strict=True))
            ax.errorbar(np.array(sizes) * (1 + 0.03 * k), mean, yerr=[mean - low, high - mean],
                        fmt="o-", ms=3, capsize=2, color=f"C{k + 1}",
                        label=f"{METHOD_LABELS[method]} (mean, 95 % CI)")
        axes[2].plot(sizes, [np.median(c.seconds[:common]) for c in chosen], "o-", ms=3,
                     color=f"C{k + 1}", label=METHOD_LABELS[method])
    if paper is not None and scenario == "free":
        theirs = paper_cells(paper)
        first = min(c.ensemble_size for c in theirs)
        for k, method in enumerate(METHOD_LABELS):
            for cell in theirs.select(method=method):
                for ax, value in zip(axes, (cell.rmse_omega1, cell.rmse_omega2, cell.time),
                                     strict=True):
                    ax.plot(cell.ensemble_size, value, marker="*", ms=11, ls="none",
                            color=f"C{k + 1}", mec="black",
                            label=f"paper, {METHOD_LABELS[method]}"
                            if cell.ensemble_size == first else None)
    for ax, title in zip(axes, ("RMSE ω1 shoulder (rad/s)", "RMSE ω2 elbow (rad/s)",
                                "median filter CPU time per run (s)"), strict=True):
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("ensemble size N")
        ax.set_title(title, fontsize=10)
        ax.grid(True, which="both", alpha=0.3)
    axes[0].legend(fontsize=7)
    axes[2].legend(fontsize=7)
    fig.suptitle(f"Ensemble-size sweep, {scenario} scenario, {common} seeds per point "
                 "(the same at every N)" + (" — the paper's Table 1: stars"
                                            if scenario == "free" else "")
                 + (" — grey lines: reference estimators" if references else ""))
    return fig


def consistency_figure(cells: Cells, scenario: str) -> plt.Figure:
    """Does the ensemble know how wrong it is? Mean spread against mean RMSE of omega1 and
    omega2 for every method and ensemble size, with the ideal line spread = RMSE."""
    fig, axes = plt.subplots(1, 2, figsize=(10, 4.2), constrained_layout=True)
    top = 0.0
    for k, method, sizes, chosen in _ensemble_cells(cells, scenario):
        for ax, key in zip(axes, (2, 3), strict=True):
            rmse = np.array([c.scores["rmse"][:, key].mean() for c in chosen])
            spread = np.array([c.scores["spread"][:, key].mean() for c in chosen])
            if not len(rmse):
                continue
            top = max(top, rmse.max(), spread.max())
            ax.plot(rmse, spread, "o-", ms=4, color=f"C{k + 1}", label=METHOD_LABELS[method])
            for n, x, y in zip(sizes, rmse, spread, strict=True):
                ax.annotate(f"{n}", (x, y), textcoords="offset points", xytext=(4, -10),
                            fontsize=7, color=f"C{k + 1}")
    for ax, title in zip(axes, ("ω1 shoulder", "ω2 elbow"), strict=True):
        ax.plot([0, 1.1 * top], [0, 1.1 * top], "k--", lw=1, label="spread = RMSE (ideal)")
        ax.set_xlim(0, 1.1 * top)
        ax.set_ylim(0, 1.1 * top)
        ax.set_aspect("equal")
        ax.set_xlabel("mean RMSE over seeds (rad/s)")
        ax.set_ylabel("mean ensemble spread (rad/s)")
        ax.set_title(title, fontsize=10)
        ax.grid(True, alpha=0.3)
    axes[0].legend(fontsize=7)
    fig.suptitle(f"Consistency, {scenario} scenario: below the line the ensemble is "
                 "overconfident, above it underconfident (labels: N)")
    return fig


def pf_figure(cells: Cells, method: str = "pf", scenario: str = "free") -> plt.Figure | None:
    """The particle filter's mean RMSE (95 % interval) against its particle count, both
    windows; None without particle-filter cells."""
    counts = [n for n in cells.sizes(method, scenario)
              if "rmse" in cells.get(method=method, ensemble_size=n, scenario=scenario).scores]
    if not counts:
        return None
    chosen = [cells.get(method=method, ensemble_size=n, scenario=scenario) for n in counts]
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.3), constrained_layout=True)
    for window, score in cl.WINDOWS.items():
        for state, _ in cl.STATES:
            ms, lo, hi = (np.array(v) for v in zip(
                *[mean_interval(c.scores[score][:, state]) for c in chosen], strict=True))
            ax = axes[state - 2]
            ax.errorbar(counts, ms, yerr=[ms - lo, hi - ms], fmt="o-" if score == "rmse"
                        else "s--", capsize=2, label=window)
    for ax, (_, w) in zip(axes, cl.STATES, strict=True):
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("particles")
        ax.set_title(f"particle filter: mean RMSE {w} (rad/s)", fontsize=9)
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7)
    return fig


# ----------------------------------------------------------------------------- study maps
def _map_axes(rows: int, row_height: float) -> tuple[plt.Figure, np.ndarray]:
    """A figure of ``rows`` x 2 heat-map axes (rows, 2), laid out once in inches: the maps are
    the report's most numerous axes, and a layout engine (constrained layout) doubled their
    drawing time."""
    height = row_height * rows + 1.1
    fig, axes = plt.subplots(rows, 2, figsize=(10, height), squeeze=False, gridspec_kw={
        "left": 0.08, "right": 0.92, "top": 1 - 1.0 / height, "bottom": 0.5 / height,
        "wspace": 0.45, "hspace": 0.75 / (row_height - 0.75)})
    return fig, axes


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


def rmse_maps(points: Records, x: str, y: str, fixed: Mapping[str, float], window: str,
              size: int, methods: Sequence[str], paper: Mapping[str, Any] | None = None
              ) -> plt.Figure | None:
    """Heatmaps of the mean RMSE of omega1 and omega2 (columns) per method (rows) at N =
    ``size`` over the study points (``results.StudyPoint``) with ``fixed`` values, axes ``x``
    and ``y``; the paper's value in the title. None if the study has no such points."""
    xs, ys, found = map_grid(points, x, y, fixed)
    if len(xs) < 1 or len(ys) < 1:
        return None
    score = cl.WINDOWS[window]
    theirs_table = paper_cells(paper) if paper is not None else None
    fig, axes = _map_axes(len(methods), 3.3)
    for row, m in enumerate(methods):
        for col, (state, w) in enumerate(cl.STATES):
            vals = np.full((len(ys), len(xs)), np.nan)
            notes = {}
            for (px, py), r in found.items():
                c = r.cells.get(method=m, ensemble_size=size)
                if c is not None:
                    i, j = xs.index(px), ys.index(py)
                    vals[j, i] = c.scores[score][:, state].mean()
                    notes[(j, i)] = f"{vals[j, i]:.4f}"
            ax = axes[row, col]
            ok = vals[np.isfinite(vals)]
            norm = LogNorm(ok.min(), max(ok.max(), ok.min() * 1.01)) if ok.size else None
            im = _heat(ax, xs, ys, vals, norm, "viridis", notes)
            fig.colorbar(im, ax=ax, shrink=0.85).ax.tick_params(labelsize=7)
            cell = theirs_table.get(method=m, ensemble_size=size) if theirs_table else None
            theirs = f"; paper {cell.rmse(state):g}" if cell else ""
            ax.set_title(f"{METHOD_LABELS[m]} N = {size}: mean RMSE {w} (rad/s){theirs}",
                         fontsize=9)
            ax.set_xlabel(AXES[x], fontsize=8)
            ax.set_ylabel(AXES[y], fontsize=8)
    fig.suptitle(f"Mean RMSE over {window}, "
                 + ", ".join(f"{k} = {v:g}" for k, v in fixed.items()))
    return fig


def claim_maps(points: Records, x: str, y: str, fixed: Mapping[str, float], window: str,
               paper: Mapping[str, Any], p: cl.Pairing) -> plt.Figure | None:
    """Heatmaps of each claim's paired mean difference (rows: the RMSE claims; columns omega1,
    omega2) with its verdict per cell (S supported, C contradicted, · not resolved; + where
    the paper's own difference lies inside our 95 % interval), and the contour where our mean
    difference equals the paper's (black line). None if the study has no such points."""
    xs, ys, found = map_grid(points, x, y, fixed)
    if not xs or not ys:
        return None
    score = cl.WINDOWS[window]
    mark = {"supported": "S", "contradicted": "C"}
    every = cl.comparisons(p, time=False)
    labels = list(dict.fromkeys(c.label for c in every))
    fig, axes = _map_axes(len(labels), 3.1)
    for row, label in enumerate(labels):
        for col, c in enumerate(c for c in every if c.label == label):
            w = dict(cl.STATES)[c.quantity]
            theirs = cl.paper_difference(paper, c)
            vals = np.full((len(ys), len(xs)), np.nan)
            notes = {}
            for (px, py), r in found.items():
                o = cl.evaluate(r.cells, c, score=score)
                if o is None:
                    continue
                i, j = xs.index(px), ys.index(py)
                vals[j, i] = o.mean
                inside = "+" if o.low <= theirs <= o.high else ""
                notes[(j, i)] = f"{o.mean * 1e3:+.2f}\n{mark.get(o.verdict, '·')}{inside}"
            ax = axes[row, col]
            ok = vals[np.isfinite(vals)]
            span = max(np.abs(ok).max() if ok.size else 1e-6, abs(theirs), 1e-9)
            im = _heat(ax, xs, ys, vals, TwoSlopeNorm(0.0, -span, span), "RdBu_r", notes)
            if len(xs) > 1 and len(ys) > 1 and np.isfinite(vals).all() and \
                    (vals - theirs).min() < 0 < (vals - theirs).max():
                ax.contour(np.arange(len(xs)), np.arange(len(ys)), vals, levels=[theirs],
                           colors="black", linewidths=1.5)
            fig.colorbar(im, ax=ax, shrink=0.85).ax.tick_params(labelsize=7)
            ax.set_title(f"{label}, RMSE {w} (×1e-3 rad/s); paper {theirs * 1e3:+.2f}",
                         fontsize=8)
            ax.set_xlabel(AXES[x], fontsize=8)
            ax.set_ylabel(AXES[y], fontsize=8)
    fig.suptitle(f"The paper's claims over {window}, "
                 + ", ".join(f"{k} = {v:g}" for k, v in fixed.items())
                 + "\n(negative: claim holds; S supported, C contradicted, · not resolved; + the "
                 "paper's difference inside our 95 % interval; black line: our mean = the "
                 "paper's)", fontsize=9)
    return fig
