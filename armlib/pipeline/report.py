"""Tables and figures of the report notebook (notebooks/report.ipynb).

Functions take the finished runs as ``{name: (metrics, arrays)}`` (see artifacts.load_run) and
return HTML strings or matplotlib figures; the notebook only arranges them.
"""

from __future__ import annotations

import hashlib
import html
import json
import subprocess
from pathlib import Path
from typing import Any

import matplotlib.pyplot as plt
import numpy as np

from armlib import kinematics
from armlib.arm import Arm, kinetic_energy, omega_dot, omega_dot_as_printed, rk4_step
from armlib.methods import ENSEMBLE_METHODS, METHODS
from armlib.pipeline.params import Setup

__all__ = [
    "METHOD_LABELS",
    "Raw",
    "bench_table",
    "energy_figure",
    "git_commit",
    "hand_path_figure",
    "claims",
    "html_table",
    "load_mc",
    "mc_table1",
    "pf_ratio",
    "sweep_figure",
    "links_table",
    "provenance_table",
    "setup_table",
    "sha256_file",
    "table1",
    "velocity_figures",
]

METHOD_LABELS = {name: m.label for name, m in METHODS.items()}
Runs = dict[str, tuple[dict[str, Any], dict[str, np.ndarray]]]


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
                                  ("time", "filter wall time", "s", "{:.3f}")):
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


def _method_runs(runs: Runs, scenario: str, ensemble_size: int):
    """(colour index, method, trajectory arrays, is-first) for each method that has this run."""
    found = [(k, m) for k, m in enumerate(METHOD_LABELS)
             if f"{scenario}-{m}-{ensemble_size}" in runs]
    for j, (k, m) in enumerate(found):
        yield k, m, runs[f"{scenario}-{m}-{ensemble_size}"][1], j == 0


def velocity_figures(runs: Runs, scenario: str, ensemble_size: int) -> plt.Figure:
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


def hand_path_figure(runs: Runs, arm: Arm, scenario: str, ensemble_size: int) -> plt.Figure:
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


def _whole(value: Any) -> Any:
    """A parameter's value for the set-up table: matrices row by row, nothing cut off."""
    if isinstance(value, list) and value and all(isinstance(r, list) for r in value):
        return Raw("<br>".join(html.escape(json.dumps(r)) for r in value))
    return json.dumps(value) if isinstance(value, list) else value


def _raw_value(setup: Setup, file: str, key: str) -> Any:
    node: Any = setup.raw.get(file, {})
    for part in key.split("."):
        node = node.get(part, {}) if isinstance(node, dict) else {}
    return node.get("value") if isinstance(node, dict) else None


def setup_table(setup: Setup) -> str:
    """Every parameter (matrices whole) with its unit, and whether it is the paper's or
    assumed."""
    rows = []
    for r in setup.table:
        value = _raw_value(setup, r["file"], r["key"])
        rows.append([r["file"], r["key"], _whole(value) if value is not None else r["value"],
                     r["unit"], r["origin"], r["source"]])
    return html_table(["file", "key", "value", "unit", "paper / assumed", "source"], rows)


def execution_text(execution: dict[str, Any], setup: Setup) -> str:
    """How this build ran its executions and timed the filter, from what the pipeline did."""
    mc = setup.options["monte_carlo"]
    side = execution.get("side_by_side")
    where = execution.get("where")
    if side is None:
        ran = "This report was run by hand: how the executions ran is not known here."
    else:
        ran = (f"The single runs and the Monte Carlo executions ran {where}; the timing "
               "execution ran after them, alone, going seed by seed through every cell.")
    return (f"<p>{html.escape(ran)} Each timed seed's filter was run {mc['timing_best_of']} "
            f"times and the fastest kept; {mc['timing_repeats']} seeds are timed per Table 1 "
            "cell. The times are CPU seconds of the filter alone, after its compiled kernels "
            "were loaded (no compilation is ever timed).</p>")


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


def links_table(runs: Runs, rel: str = "runs", mc: list[str] | None = None) -> str:
    """Links to each run's executed notebook and recording, and how to view it; with ``mc``
    (Monte Carlo names), also to the Monte Carlo and timing notebooks (mc/, timing/)."""
    rows = []
    for n in sorted(runs):
        nb = Raw(f'<a href="{rel}/{n}/estimate.ipynb">estimate.ipynb</a>')
        rrd = Raw(f'<a href="{rel}/{n}/recording.rrd">recording.rrd</a>')
        rows.append([n, nb, rrd, f"make view RUN={n}"])
    for n in mc or []:
        rows.append([f"Monte Carlo {n}", Raw(f'<a href="mc/{n}/montecarlo.ipynb">'
                                             "montecarlo.ipynb</a>"), "—", "—"])
    if mc:
        rows.append(["timing (every cell)", Raw('<a href="timing/timing.ipynb">timing.ipynb</a>'),
                     "—", "—"])
    return html_table(["run", "executed notebook", "Rerun recording", "open in the viewer"], rows)


# ----------------------------------------------------------------------------- Monte Carlo
MC = dict[str, tuple[dict[str, Any], dict[str, np.ndarray]]]


def load_mc(mc_dir: str | Path, names: list[str] | None = None,
            timing_dir: str | Path | None = None) -> MC:
    """Finished Monte Carlo executions: {'METHOD-N': (mc.json, mc.npz arrays)}.

    With ``timing_dir`` (timing.ipynb's output), each cell also gets its filter times as
    'SCENARIO/seconds' (CPU, best of repeats, per timed seed) and 'SCENARIO/wall_seconds'.
    """
    from armlib.pipeline.artifacts import MANIFEST, verified

    mc_dir = Path(mc_dir)
    if not names:
        names = sorted(p.name for p in mc_dir.iterdir() if (p / MANIFEST).exists())
    out = {}
    for n in names:
        with np.load(verified(mc_dir / n, "mc.npz")) as data:
            out[n] = (json.loads(verified(mc_dir / n, "mc.json").read_text()),
                      {k: data[k] for k in data.files})
    if timing_dir is not None and (Path(timing_dir) / MANIFEST).exists():
        with np.load(verified(timing_dir, "timing.npz")) as data:
            for key in data.files:
                scenario, cell, field = key.split("/")
                if cell in out and field != "seeds":
                    out[cell][1][f"{scenario}/{field}"] = data[key]
                elif cell in out:
                    timed = data[key]
                    seeds = out[cell][1][f"{scenario}/seeds"]
                    if not np.array_equal(seeds[:len(timed)], timed):
                        raise ValueError(f"timing of {cell} on {scenario}: not the Monte "
                                         "Carlo's first seeds")
    return out


def _mc_cell(mc: MC, scenario: str, method: str, size: int) -> dict[str, np.ndarray] | None:
    entry = mc.get(f"{method}-{size}")
    if entry is None or f"{scenario}/rmse" not in entry[1]:
        return None
    a = entry[1]
    return {k.split("/", 1)[1]: v for k, v in a.items()
            if k.startswith(f"{scenario}/") and np.ndim(v) > 0}  # per-seed arrays only


def _digits(digits: int, width: float) -> int:
    """Decimals to print an interval of this width with: ``digits``, or more (up to 12) when
    the interval is narrower than a unit of the last one (it would print as zeros)."""
    if not np.isfinite(width) or width <= 0 or width >= 10.0**-digits:
        return digits
    return min(12, int(np.ceil(-np.log10(width))) + 1)


def _fmt_interval(samples: np.ndarray, digits: int = 4) -> str:
    from armlib.metrics import mean_interval

    mean, low, high = mean_interval(samples)
    return f"{mean:.{digits}f} [{low:.{digits}f}, {high:.{digits}f}]"


def mc_table1(mc: MC, paper: dict[str, Any], scenario: str, methods: list[str],
              sizes: list[int], references: list[str] = (), pf: str | None = None,
              title: str = "Table 1") -> str:
    """Table 1 over seeds: mean RMSE with its 95 % interval (every analysis step, and after the
    burn-in when the cells have it), median filter time, the paper's.

    references: further cells 'METHOD-N' (the reference estimators) as columns; pf: the
    particle filter's cell, whose RMSE each column is divided by in a last row.
    """
    cells = [(n, m) for n in sizes for m in methods if _mc_cell(mc, scenario, m, n) is not None]
    cells += [(int(r.rsplit("-", 1)[1]), r.rsplit("-", 1)[0]) for r in references
              if _mc_cell(mc, scenario, r.rsplit("-", 1)[0], int(r.rsplit("-", 1)[1]))
              is not None]
    if not cells:
        return "<p>no Monte Carlo results</p>"
    ref_methods = {r.rsplit("-", 1)[0] for r in references}
    header = ["", *[f"{METHOD_LABELS.get(m, m)}" + (f", N = {n}" if m not in ref_methods
                                                     or m == "pf" else "")
                    + (" particles" if m == "pf" else "") for n, m in cells]]
    burn = all("rmse_burn_in" in _mc_cell(mc, scenario, m, n) for n, m in cells)
    keys = [(2, "rmse", "RMSE ω1 shoulder (rad/s)"), (3, "rmse", "RMSE ω2 elbow (rad/s)")]
    if burn:
        keys += [(2, "rmse_burn_in", "RMSE ω1 after the burn-in (rad/s)"),
                 (3, "rmse_burn_in", "RMSE ω2 after the burn-in (rad/s)")]
    keys += [("time", "", "median filter time (CPU s)"),
             ("acc", "", "accuracy ω1, ω2 (%; the paper: > 96)" if scenario == "free"
              else "accuracy ω1, ω2 (%)")]
    pcell_ok = pf is not None and _mc_cell(mc, scenario, *_split_name(pf)) is not None
    if pcell_ok:
        keys.append(("ratio", "", "RMSE ω1, ω2 / the PF's (all steps; after the burn-in)"))
    rows = []
    for key, score, label in keys:
        row = [label]
        for n, m in cells:
            a = _mc_cell(mc, scenario, m, n)
            pcell = paper["table1"].get(f"{m}-{n}") if scenario == "free" else None
            if key == "acc":  # our definition: 100 (1 - RMSE / RMS(truth)); the paper: "96 %"
                acc = a["accuracy"].mean(0)
                row.append(f"{acc[2]:.1f}, {acc[3]:.1f}")
                continue
            if key == "ratio":
                p = _mc_cell(mc, scenario, *_split_name(pf))
                scores = ("rmse", "rmse_burn_in") if burn else ("rmse",)
                row.append("; ".join(", ".join(f"{r:.2f}" for r in pf_ratio(a, p, sc))
                                     for sc in scores))
                continue
            if key == "time":
                if "seconds" not in a:
                    row.append("—")
                    continue
                text = f"{np.median(a['seconds']):.3f}"
                theirs = pcell["time"] if pcell else None
            else:
                text = _fmt_interval(a[score][:, key])
                theirs = pcell[f"rmse_omega{key - 1}"] if pcell and score == "rmse" else None
            row.append(Raw(html.escape(text) + (f"<br><i>paper {theirs:g}</i>"
                                                if theirs is not None else "")))
        rows.append(row)
    seeds = sorted({len(_mc_cell(mc, scenario, m, n)["seeds"]) for n, m in cells})
    reps = sorted({len(_mc_cell(mc, scenario, m, n)["seconds"]) for n, m in cells
                   if "seconds" in _mc_cell(mc, scenario, m, n)})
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


def pf_ratio(cell: dict[str, np.ndarray], pf: dict[str, np.ndarray],
             score: str = "rmse") -> np.ndarray:
    """Mean RMSE of omega1, omega2 of ``cell`` over that of the particle filter's cell ``pf``
    (2,), both over the seeds they share (the PF's are the first of the list)."""
    n = min(len(cell["seeds"]), len(pf["seeds"]))
    if not np.array_equal(cell["seeds"][:n], pf["seeds"][:n]):
        raise ValueError("the particle filter's seeds are not the first of the cell's")
    return cell[score][:n, 2:].mean(0) / pf[score][:n, 2:].mean(0)


def _split_name(name: str) -> tuple[str, int]:
    method, size = name.rsplit("-", 1)
    return method, int(size)


def _paired(mc: MC, scenario: str, a: tuple[str, int], b: tuple[str, int], key,
            score: str = "rmse") -> np.ndarray:
    """Per-seed difference (a minus b) of RMSE column ``key`` (of score ``score``, e.g.
    'rmse_burn_in') or of filter time ('time')."""
    ca, cb = _mc_cell(mc, scenario, *a), _mc_cell(mc, scenario, *b)
    field = "seconds" if key == "time" else score
    n = min(len(ca[field]), len(cb[field]))
    if not np.array_equal(ca["seeds"][:n], cb["seeds"][:n]):
        raise ValueError(f"{scenario}: {a} and {b} were not run on the same seeds")
    if key == "time":
        return ca["seconds"][:n] - cb["seconds"][:n]
    return ca[field][:n, key] - cb[field][:n, key]


def _paper_difference(paper: dict[str, Any] | None, a: tuple[str, int], b: tuple[str, int],
                      key) -> float | None:
    if paper is None:
        return None
    ca, cb = paper["table1"].get(f"{a[0]}-{a[1]}"), paper["table1"].get(f"{b[0]}-{b[1]}")
    if ca is None or cb is None:
        return None
    field = "time" if key == "time" else f"rmse_omega{key - 1}"
    return ca[field] - cb[field]


def claims(mc: MC, scenario: str, sizes: tuple[int, int] = (200, 300),
           paper: dict[str, Any] | None = None, score: str = "rmse",
           window: str = "") -> tuple[str, list]:
    """The paper's claims as paired differences with 95 % intervals and a verdict each.

    With ``paper``, each RMSE row also shows the paper's own difference (from its Table 1) and
    whether our interval excludes it. score: the RMSE's window ('rmse': every step,
    'rmse_burn_in': after the burn-in; ``window`` names it in the caption). Time rows need the
    cells' filter times and are left out without them. Returns (HTML table, rows as dicts).
    """
    from armlib.metrics import mean_interval, verdict

    small, large = sizes
    specs = []
    for n in sizes:
        for key, w in ((2, "ω1"), (3, "ω2")):
            specs.append((f"EnKF-SR has lower RMSE {w} than EnKF (N = {n})",
                          ("enkf_sr", n), ("enkf", n), key, "negative", "rad/s"))
    for m in ("enkf", "enkf_sr"):
        for key, w in ((2, "ω1"), (3, "ω2")):
            specs.append((f"{large} members give lower RMSE {w} than {small} "
                          f"({METHOD_LABELS[m]})", (m, large), (m, small), key, "negative",
                          "rad/s"))
    for n in sizes:
        specs.append((f"EnKF-SR takes longer than EnKF (N = {n})", ("enkf_sr", n), ("enkf", n),
                      "time", "positive", "s"))
    for m in ("enkf", "enkf_sr"):
        specs.append((f"{large} members take longer than {small} ({METHOD_LABELS[m]})",
                      (m, large), (m, small), "time", "positive", "s"))
    rows, out = [], []
    for text, a, b, key, sign, unit in specs:
        ca, cb = _mc_cell(mc, scenario, *a), _mc_cell(mc, scenario, *b)
        if ca is None or cb is None or (key == "time" and not ("seconds" in ca
                                                               and "seconds" in cb)):
            continue
        if key != "time" and not (score in ca and score in cb):
            continue
        d = _paired(mc, scenario, a, b, key, score)
        mean, low, high = mean_interval(d)
        v = verdict(low, high, sign)
        digits = _digits(5 if unit == "rad/s" else 4, high - low)
        theirs = _paper_difference(paper, a, b, key) if key != "time" else None
        if key == "time":
            base = np.median(_mc_cell(mc, scenario, *b)["seconds"])
            size_cell = f"ours: {100 * mean / base:+.1f} % of {METHOD_LABELS[b[0]]} {b[1]}"
            if paper is not None and (p := _paper_difference(paper, a, b, key)) is not None:
                pb = paper["table1"][f"{b[0]}-{b[1]}"]["time"]
                size_cell += f"; the paper: {100 * p / pb:+.1f} %"
        elif theirs is None:
            size_cell = "—"
        else:
            inside = low <= theirs <= high
            size_cell = f"{theirs:+.{digits}f} ({'inside' if inside else 'outside'} our interval)"
        rows.append([text, f"{METHOD_LABELS[a[0]]} {a[1]} − {METHOD_LABELS[b[0]]} {b[1]}",
                     f"{mean:+.{digits}f} {unit}", f"[{low:+.{digits}f}, {high:+.{digits}f}]",
                     str(len(d)), v, size_cell])
        out.append({"claim": text, "mean": mean, "low": low, "high": high, "n": len(d),
                    "verdict": v, "paper_difference": theirs})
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


def sweep_figure(mc: MC, scenario: str, paper: dict[str, Any] | None = None,
                 references: list[str] = ()) -> plt.Figure:
    """RMSE of omega1 and omega2 (mean and 95 % interval) and filter time against N, for the
    ensemble filters; the reference cells ('METHOD-N', e.g. 'pf-3000', 'ekf-300') as
    horizontal lines at their mean RMSE."""
    from armlib.metrics import mean_interval

    fig, axes = plt.subplots(1, 3, figsize=(13, 3.8), constrained_layout=True)
    common = 0
    styles = (":", "-.", "--", (0, (1, 3)))
    for j, name in enumerate(references):
        cell = _mc_cell(mc, scenario, *_split_name(name))
        if cell is None:
            continue
        method = _split_name(name)[0]
        label = METHOD_LABELS[method] + (f" ({_split_name(name)[1]} particles)"
                                         if method == "pf" else "")
        for ax, key in zip(axes[:2], (2, 3), strict=True):
            ax.axhline(cell["rmse"][:, key].mean(), color="grey", ls=styles[j % len(styles)],
                       lw=1.2, label=f"{label}, {len(cell['seeds'])} seeds")
    for k, method in enumerate(METHOD_LABELS):
        if method not in ENSEMBLE_METHODS:
            continue
        sizes = sorted(int(n.split("-")[-1]) for n in mc if n.rsplit("-", 1)[0] == method
                       and _mc_cell(mc, scenario, method, int(n.split("-")[-1])) is not None)
        if not sizes:
            continue
        cells = [_mc_cell(mc, scenario, method, n) for n in sizes]
        common = min(len(c["seeds"]) for c in cells)  # the same seeds at every N: paired
        cells = [{k: v[:common] for k, v in c.items()} for c in cells]
        for ax, key in zip(axes[:2], (2, 3), strict=True):
            mean, low, high = (np.array(v) for v in zip(
                *[mean_interval(c["rmse"][:, key]) for c in cells], strict=True))
            ax.errorbar(np.array(sizes) * (1 + 0.03 * k), mean, yerr=[mean - low, high - mean],
                        fmt="o-", ms=3, capsize=2, color=f"C{k + 1}",
                        label=f"{METHOD_LABELS[method]} (mean, 95 % CI)")
        axes[2].plot(sizes, [np.median(c["seconds"]) for c in cells], "o-", ms=3,
                     color=f"C{k + 1}", label=METHOD_LABELS[method])
    if paper is not None and scenario == "free":
        for k, method in enumerate(METHOD_LABELS):
            for n in (200, 300):
                cell = paper["table1"].get(f"{method}-{n}")
                if cell is None:
                    continue
                for ax, key in zip(axes, ("rmse_omega1", "rmse_omega2", "time"), strict=True):
                    ax.plot(n, cell[key], marker="*", ms=11, ls="none", color=f"C{k + 1}",
                            mec="black", label=f"paper, {METHOD_LABELS[method]}"
                            if n == 200 else None)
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


def consistency_figure(mc: MC, scenario: str) -> plt.Figure:
    """Does the ensemble know how wrong it is? Mean spread against mean RMSE of omega1 and
    omega2 for every method and ensemble size, with the ideal line spread = RMSE."""
    fig, axes = plt.subplots(1, 2, figsize=(10, 4.2), constrained_layout=True)
    top = 0.0
    for k, method in enumerate(METHOD_LABELS):
        if method not in ENSEMBLE_METHODS:
            continue
        sizes = sorted(int(n.split("-")[-1]) for n in mc if n.rsplit("-", 1)[0] == method
                       and _mc_cell(mc, scenario, method, int(n.split("-")[-1])) is not None)
        for ax, key in zip(axes, (2, 3), strict=True):
            cells = [_mc_cell(mc, scenario, method, n) for n in sizes]
            rmse = np.array([c["rmse"][:, key].mean() for c in cells])
            spread = np.array([c["spread"][:, key].mean() for c in cells])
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
