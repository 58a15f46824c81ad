"""The report's figures (matplotlib): the paper's Figures 2 and 3, the hand path, erratum 1's
energy, the ensemble-size sweep, the consistency and the particle filter's convergence (the
study's maps are tables: ``maps``). Each is a view of ``results`` records; the claims'
statistics come from ``claims``.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping, Sequence
from typing import Any

import matplotlib.pyplot as plt
import numpy as np

from armlib import kinematics
from armlib.arm import Arm, kinetic_energy, omega_dot, omega_dot_as_printed, rk4_step
from armlib.methods import ENSEMBLE_METHODS
from armlib.metrics import mean_interval
from armlib.pipeline import claims as cl
from armlib.pipeline.results import METHOD_LABELS, Cells, Records, SingleRun, paper_cells

__all__ = ["consistency_figure", "energy_figure", "hand_path_figure", "pf_figure",
           "sweep_figure", "velocity_figures"]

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
