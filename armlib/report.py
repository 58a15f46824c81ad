"""Tables and figures of the report notebook (notebooks/report.ipynb).

Functions take the finished runs as ``{name: (metrics, arrays)}`` (see artifacts.load_run) and
return HTML strings or matplotlib figures; the notebook only arranges them.
"""

from __future__ import annotations

import hashlib
import html
import subprocess
from pathlib import Path
from typing import Any

import matplotlib.pyplot as plt
import numpy as np

from armlib import kinematics
from armlib.arm import Arm, kinetic_energy, omega_dot, omega_dot_as_printed, rk4_step
from armlib.params import Setup

__all__ = [
    "METHOD_LABELS",
    "energy_figure",
    "git_commit",
    "hand_path_figure",
    "html_table",
    "links_table",
    "provenance_table",
    "setup_table",
    "sha256_file",
    "table1",
    "velocity_figures",
]

METHOD_LABELS = {"enkf": "EnKF", "enkf_sr": "EnKF-SR"}
Runs = dict[str, tuple[dict[str, Any], dict[str, np.ndarray]]]


def html_table(header: list[str], rows: list[list[str]], caption: str = "",
               cls: str = "armlib") -> str:
    """An HTML table; cells are escaped unless they start with '<'."""
    def cell(c: Any, tag: str) -> str:
        s = str(c)
        return f"<{tag}>{s if s.startswith('<') else html.escape(s)}</{tag}>"
    head = "".join(cell(h, "th") for h in header)
    body = "".join("<tr>" + "".join(cell(c, "td") for c in r) + "</tr>" for r in rows)
    cap = f"<caption>{html.escape(caption)}</caption>" if caption else ""
    return f'<table class="{cls}">{cap}<thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>'


def _cells(runs: Runs, scenario: str) -> list[tuple[int, str, str]]:
    found = {(m["ensemble_size"], m["method"], n) for n, (m, _) in runs.items()
             if m["scenario"] == scenario}
    return sorted(found, key=lambda c: (c[0], list(METHOD_LABELS).index(c[1])
                                        if c[1] in METHOD_LABELS else 99))


def table1(runs: Runs, paper: dict[str, Any], scenario: str) -> str:
    """Table 1 (RMSE of omega1 and omega2, filter time) of one scenario beside the paper's."""
    cells = _cells(runs, scenario)
    header = ["", *[f"{METHOD_LABELS.get(m, m)}, N = {n}" for n, m, _ in cells]]
    rows = []
    for key, label, unit, fmt in (("omega1", "RMSE ω1 shoulder", "rad/s", "{:.4f}"),
                                  ("omega2", "RMSE ω2 elbow", "rad/s", "{:.4f}"),
                                  ("time", "filter time", "s", "{:.3f}")):
        row = [f"{label} ({unit})"]
        for n, m, name in cells:
            metrics = runs[name][0]
            ours = metrics["filter_seconds"] if key == "time" else metrics["rmse"][key]
            cell = paper["table1"].get(f"{m}-{n}") if scenario == "free" else None
            theirs = cell[f"rmse_{key}" if key != "time" else "time"] if cell else None
            row.append(fmt.format(ours) + (f" (paper {theirs:g})" if theirs is not None else ""))
        rows.append(row)
    return html_table(header, rows, caption=f"Table 1, {scenario} scenario: one run "
                      f"(seed {runs[cells[0][2]][0]['seed']}) per cell, the paper's value in "
                      "brackets" if cells else "no runs")


def velocity_figures(runs: Runs, scenario: str, ensemble_size: int) -> plt.Figure:
    """Truth, EnKF and EnKF-SR estimates of omega1 and omega2 (the paper's Figures 2 and 3)."""
    fig, axes = plt.subplots(2, 1, figsize=(9, 6), sharex=True, constrained_layout=True)
    truth_drawn = False
    for k, method in enumerate(METHOD_LABELS):
        name = f"{scenario}-{method}-{ensemble_size}"
        if name not in runs:
            continue
        _, a = runs[name]
        t = a["t"][1:]
        for ax, i in zip(axes, (2, 3), strict=True):
            if not truth_drawn:
                ax.plot(t, a["x"][1:, i], color="black", lw=1.4, label="truth")
            ax.plot(t, a["mean"][:, i], color=f"C{k + 1}", lw=0.9,
                    label=f"{METHOD_LABELS[method]}")
            ax.fill_between(t, a["mean"][:, i] - a["spread"][:, i],
                            a["mean"][:, i] + a["spread"][:, i], color=f"C{k + 1}", alpha=0.2,
                            lw=0)
        truth_drawn = True
    for ax, j, joint in zip(axes, (1, 2), ("shoulder", "elbow"), strict=True):
        ax.set_ylabel(f"$\\omega_{j}$ {joint} (rad/s)")
        ax.legend(loc="upper right", fontsize=8)
    axes[0].set_title(f"Figure {2}: shoulder, Figure {3}: elbow — {scenario} scenario, "
                      f"N = {ensemble_size} (band: ± ensemble spread)")
    axes[-1].set_xlabel("t (s)")
    return fig


def hand_path_figure(runs: Runs, arm: Arm, scenario: str, ensemble_size: int) -> plt.Figure:
    """Hand path in x-y: truth and each method's estimate, and the arm at t = 0."""
    fig, ax = plt.subplots(figsize=(5.5, 5), constrained_layout=True)
    drawn = False
    for k, method in enumerate(METHOD_LABELS):
        name = f"{scenario}-{method}-{ensemble_size}"
        if name not in runs:
            continue
        _, a = runs[name]
        if not drawn:
            _, hand = kinematics.forward(arm, a["x"][:, :2])
            ax.plot(*hand.T, color="black", lw=1.4, label="truth")
            elbow0, hand0 = kinematics.forward(arm, a["x"][0, :2])
            ax.plot([0, elbow0[0], hand0[0]], [0, elbow0[1], hand0[1]], "o-", color="C0", lw=3,
                    label="arm at t = 0")
            drawn = True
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


def setup_table(setup: Setup) -> str:
    """Every parameter with its unit, and whether it is the paper's or assumed."""
    rows = [[r["file"], r["key"], r["value"], r["unit"], r["origin"], r["source"]]
            for r in setup.table]
    return html_table(["file", "key", "value", "unit", "paper / assumed", "source"], rows)


def sha256_file(path: str | Path) -> str:
    """SHA-256 of a file (hex)."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def git_commit(root: str | Path) -> str:
    """The checkout's commit, with '+uncommitted changes' if the tree is dirty."""
    try:
        commit = subprocess.run(["git", "-C", str(root), "rev-parse", "HEAD"], check=True,
                                capture_output=True, text=True).stdout.strip()
        dirty = subprocess.run(["git", "-C", str(root), "status", "--porcelain",
                                "--untracked-files=no"], check=True, capture_output=True,
                               text=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown (not a git checkout)"
    return commit + (" + uncommitted changes" if dirty else "")


def provenance_table(root: Path, runs: Runs, versions: dict[str, str], date: str) -> str:
    """Git commit, lock hash, date, package versions, and each run's parameter hash."""
    rows = [["git commit", git_commit(root)],
            ["environment.lock sha256", sha256_file(root / "environment.lock")],
            ["report date (UTC)", date]]
    rows += [[f"version of {k}", v] for k, v in versions.items()]
    rows += [[f"run {n}: params hash, date", f"{m['params_hash']}, {m['date']}"]
             for n, (m, _) in sorted(runs.items())]
    return html_table(["what", "value"], rows)


def links_table(runs: Runs, rel: str = "runs") -> str:
    """Links to each run's executed notebook and recording, and how to view it."""
    rows = []
    for n in sorted(runs):
        nb = f'<a href="{rel}/{n}/estimate.ipynb">estimate.ipynb</a>'
        rrd = f'<a href="{rel}/{n}/recording.rrd">recording.rrd</a>'
        rows.append([n, nb, rrd, f"make view RUN={n}"])
    return html_table(["run", "executed notebook", "Rerun recording", "open in the viewer"], rows)
