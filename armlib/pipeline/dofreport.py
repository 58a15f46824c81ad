"""The report's multi-DOF section: its table, its two figures (the headline: the N each method
needs to come within a margin of the reference, against n; the map of the verdict "EnKF-SR
lower than EnKF" over (n, N)) and its summary sentences. Views of ``dofstudy``'s results.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.colors import ListedColormap

from armlib.pipeline.dofstudy import PointSummary, SrVerdict, headline
from armlib.pipeline.results import METHOD_LABELS, Dof, Records
from armlib.pipeline.tables import Raw, html_table

__all__ = ["STAGES", "dof_table", "headline_figure", "headline_numbers", "summary_lines",
           "verdict_figure"]

#: The test stages shown, with their names in the report
STAGES = {"untuned": "untuned (no inflation)", "tuned": "inflation tuned"}
_VERDICT_CODES = {"supported": 1, "contradicted": 2}  # else 3: not resolved; 0: not run
_COLOURS = ListedColormap(["white", "#9bd49b", "#f0a0a0", "#dddddd"])


def _by(summaries: Sequence[PointSummary]) -> dict[tuple[int, str, int, str], PointSummary]:
    return {(s.links, s.method, s.ensemble_size, s.stage): s for s in summaries}


def dof_table(summaries: Sequence[PointSummary], verdicts: Sequence[SrVerdict],
              methods: Sequence[str], reference: str) -> str:
    """One row per (n, N): the reference's mean velocity RMSE after the burn-in (mrad/s), each
    method's untuned and tuned (with its inflation), the divergence rates, the untuned
    spread/RMSE ratio, the cost per step, and the paired verdicts EnKF-SR − EnKF."""
    found = _by(summaries)
    vs = {(v.links, v.ensemble_size, v.stage): v for v in verdicts}
    ref = {s.links: s for s in summaries if s.method == reference}
    lab = METHOD_LABELS
    head = ["n (state)", "N", f"{lab[reference]}"]
    for m in methods:
        head += [f"{lab[m]} untuned", f"{lab[m]} tuned (inflation)", f"{lab[m]} diverged",
                 f"{lab[m]} spread/RMSE", f"{lab[m]} µs/step"]
    head += [f"{STAGES[st]}: {lab[methods[1]]} − {lab[methods[0]]}" for st in STAGES]
    rows = []
    for n, size in sorted({(s.links, s.ensemble_size) for s in summaries
                           if s.method in methods}):
        row = [f"{n} ({2 * n})", str(size),
               f"{1e3 * ref[n].rmse_burn_in:.3f}" if n in ref else "–"]
        for m in methods:
            u, t = found.get((n, m, size, "untuned")), found.get((n, m, size, "tuned"))
            row += [f"{1e3 * u.rmse_burn_in:.3f}" if u else "–",
                    f"{1e3 * t.rmse_burn_in:.3f} ({t.inflation:g})" if t else "–",
                    f"{100 * u.divergence_rate:.0f} / {100 * t.divergence_rate:.0f} %"
                    if u and t else "–",
                    f"{u.spread_ratio:.2f}" if u else "–",
                    f"{1e6 * u.seconds_per_step:.0f}" if u else "–"]
        for st in STAGES:
            v = vs.get((n, size, st))
            row.append(Raw(f"{1e3 * v.mean:+.3f} [{1e3 * v.low:+.3f}, {1e3 * v.high:+.3f}] "
                           f"<b>{v.verdict.split(' at ')[0]}</b>") if v else "–")
        rows.append(row)
    return html_table(head, rows, caption="The multi-DOF study: mean velocity RMSE after the "
                      "burn-in (mrad/s, the joints' root mean square), the share of diverged "
                      "seeds (untuned / tuned), the untuned spread/RMSE ratio, the filter's "
                      "wall time per step of one run, and the paired difference EnKF-SR − EnKF "
                      "(mean [95 % interval], mrad/s) with its verdict on 'EnKF-SR lower'")


def headline_figure(dofs: Records[Dof], methods: Sequence[str], reference: str,
                    within: float, sizes: Sequence[int]) -> plt.Figure:
    """The smallest N within ``within`` of the reference's RMSE against n, per method and
    stage; a point no N of ``sizes`` reaches is drawn above the grid's largest N."""
    fig, ax = plt.subplots(figsize=(6.5, 4), constrained_layout=True)
    top, links = 1.6 * max(sizes), np.array([d.links for d in dofs])
    for k, m in enumerate(methods):
        for stage, style in (("untuned", "--"), ("tuned", "-")):
            found = headline(dofs, m, stage, reference, within)
            if not found:
                continue
            ns = np.array(list(found))
            ys = np.array([top if v is None else v for v in found.values()], float)
            shift = 1 + 0.025 * (2 * k + (stage == "tuned"))  # side by side where they agree
            ax.plot(ns * shift, ys, style, marker="o", ms=4, color=f"C{k + 1}",
                    label=f"{METHOD_LABELS[m]}, {STAGES[stage]}")
            none = np.array([v is None for v in found.values()])
            if none.any():
                ax.plot(ns[none] * shift, ys[none], "^", ms=9, color=f"C{k + 1}")
            links = ns
    ax.axhline(max(sizes), color="grey", lw=0.8, ls=":")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.minorticks_off()
    ax.set_xticks(list(links), [str(n) for n in links])
    ax.set_yticks(list(sizes), [str(n) for n in sizes])
    ax.set_xlabel("links n (state 2n, n angles measured)")
    ax.set_ylabel("smallest N within the margin")
    ax.set_title(f"Members needed to come within {100 * within:.0f} % of the "
                 f"{METHOD_LABELS[reference]}'s velocity RMSE\n(triangles above the dotted "
                 f"line: no N up to {max(sizes)} does)", fontsize=10)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    return fig


def verdict_figure(verdicts: Sequence[SrVerdict], links: Sequence[int], sizes: Sequence[int]
                   ) -> plt.Figure:
    """Maps over (n, N), one per stage: where "EnKF-SR lower than EnKF" is supported (green),
    contradicted (red), not resolved (grey) or not run (white), with the mean difference
    (mrad/s) printed in each cell."""
    fig, axes = plt.subplots(1, len(STAGES), figsize=(11, 4), constrained_layout=True)
    for ax, stage in zip(np.atleast_1d(axes), STAGES, strict=True):
        grid = np.zeros((len(sizes), len(links)))
        for v in verdicts:
            if v.stage == stage and v.links in links and v.ensemble_size in sizes:
                i, j = list(sizes).index(v.ensemble_size), list(links).index(v.links)
                grid[i, j] = _VERDICT_CODES.get(v.verdict, 3)
                ax.text(j, i, f"{1e3 * v.mean:+.2f}" + ("†" if v.diverged else ""),
                        ha="center", va="center", fontsize=7)
        ax.imshow(grid, cmap=_COLOURS, vmin=0, vmax=3, origin="lower", aspect="auto")
        ax.set_xticks(range(len(links)), [str(n) for n in links])
        ax.set_yticks(range(len(sizes)), [str(n) for n in sizes])
        ax.set_xlabel("links n")
        ax.set_ylabel("ensemble size N")
        ax.set_title(f"EnKF-SR − EnKF (mrad/s), {STAGES[stage]}\ngreen: EnKF-SR lower "
                     "(supported), red: higher, grey: not resolved; †: runs diverged",
                     fontsize=9)
    return fig


def _points(vs: Sequence[SrVerdict]) -> str:
    return ", ".join(f"({v.links}, {v.ensemble_size})" + (
        f" ({100 * v.diverged:.0f} % of the seeds diverged)" if v.diverged else "")
        for v in vs) or "none"


def summary_lines(dofs: Records[Dof], verdicts: Sequence[SrVerdict],
                  methods: Sequence[str], reference: str, within: float,
                  paper_sizes: Sequence[int]) -> list[str]:
    """The summary's sentences on the multi-DOF study, computed from its results: the headline
    per method and stage, where EnKF-SR's advantage is supported (and contradicted), and what
    that says of the paper's sizes at two links."""
    if not dofs:
        return ["Multi-DOF study: no results yet."]
    lab, out = METHOD_LABELS, []
    links = [d.links for d in dofs]
    largest = max(c.ensemble_size for d in dofs for c in d.cells if c.method in methods)
    for stage in STAGES:
        parts = []
        for m in methods:
            found = headline(dofs, m, stage, reference, within)
            parts.append(f"{lab[m]} " + ", ".join(f"{'>' + str(largest) if v is None else v}"
                                                   for v in found.values()))
        out.append(f"Multi-DOF study, {STAGES[stage]}: the members needed to come within "
                   f"{100 * within:.0f} % of the {lab[reference]}'s velocity RMSE after the "
                   f"burn-in at n = {', '.join(map(str, links))} links: " + "; ".join(parts)
                   + ".")
    for stage in STAGES:
        vs = [v for v in verdicts if v.stage == stage]
        sup = [v for v in vs if v.verdict == "supported"]
        con = [v for v in vs if v.verdict == "contradicted"]
        ratio = max((v.ensemble_size / (2 * v.links) for v in sup), default=None)
        where = (f"; every such point has N at most {ratio:.1f} times the state size 2n"
                 if ratio is not None else "")
        out.append(f"EnKF-SR lower than EnKF over the (n, N) plane, {STAGES[stage]}: supported "
                   f"at {len(sup)} of {len(vs)} points, (n, N) = {_points(sup)}; contradicted "
                   f"at {len(con)}: {_points(con)}{where}.")
    two = [v for v in verdicts if v.links == 2 and v.ensemble_size in paper_sizes
           and v.stage == "untuned"]
    if two:
        held = all(v.verdict == "supported" for v in two)
        out.append("At two links with the paper's " + " and ".join(
            f"{v.ensemble_size} members the difference is {1e3 * v.mean:+.4f} mrad/s "
            f"({v.verdict.split(' at ')[0]})" for v in two)
                   + (": the paper's claim holds at its own sizes." if held else
                      f": at {' and '.join(str(v.ensemble_size) for v in two)} members, "
                      f"{min(v.ensemble_size for v in two) // 4}+ times the state of 4, the "
                      "paper's claim does not show."))
    return out


def headline_numbers(dofs: Records[Dof], methods: Sequence[str], reference: str,
                     within: float) -> Mapping[str, Mapping[str, dict[int, int | None]]]:
    """stage -> method -> n -> the headline's N (report.json's record of the figure)."""
    return {stage: {m: headline(dofs, m, stage, reference, within) for m in methods}
            for stage in STAGES}
