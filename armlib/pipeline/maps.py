"""The parameter study's maps: over two study parameters (the others fixed), the mean RMSE of
each method and each claim's paired difference with its verdict, as HTML heat tables (each
cell coloured by its value, and its value printed in it).

Tables, not figures: every cell of a map carries its number, so a drawn heat map adds only the
colour, and drawing the maps' hundreds of labels was most of the report's time. The colours
come from matplotlib's colour maps and norms (viridis on a log scale for the RMSE; red-blue
about zero for the differences); nothing here draws.
"""

from __future__ import annotations

import html
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np
from matplotlib import colormaps
from matplotlib.colors import LogNorm, Normalize, TwoSlopeNorm, to_hex

from armlib.pipeline import claims as cl
from armlib.pipeline.results import METHOD_LABELS, Records, paper_cells

__all__ = ["AXES", "claim_map", "map_grid", "rmse_map"]

#: A study parameter -> its axis label
AXES = {"r_sd": "measurement noise sd of the angles (rad)",
        "q_sd": "process noise sd of the velocities (rad/s per step)",
        "guess_omega_sd": "first-guess spread of the velocities (rad/s)", "dt": "dt (s)",
        "omega0_1": "the truth's initial shoulder velocity ω0_1 (rad/s)",
        "omega0_2": "the truth's initial elbow velocity ω0_2 (rad/s)",
        "theta0_1": "the truth's initial shoulder angle θ0_1 (rad)",
        "theta0_2": "the truth's initial elbow angle θ0_2 (rad)"}

#: A verdict -> its mark in a claim map's cell
MARKS = {"supported": "S", "contradicted": "C"}


def map_grid(points: Records, x: str, y: str, fixed: Mapping[str, float]
             ) -> tuple[list[float], list[float], dict[tuple[float, float], Any]]:
    """The study points (``results.StudyPoint``) with ``fixed`` values: the sorted values of
    fields ``x`` and ``y``, and (x, y) -> the point."""
    found = {}
    for r in points:
        if all(np.isclose(getattr(r, k), v) for k, v in fixed.items()):
            found[(getattr(r, x), getattr(r, y))] = r
    xs = sorted({k[0] for k in found})
    ys = sorted({k[1] for k in found})
    return xs, ys, found


def _panel(title: str, xs: Sequence[float], ys: Sequence[float], x: str, y: str,
           values: np.ndarray, texts: Mapping[tuple[int, int], str], norm: Normalize,
           cmap: str) -> str:
    """One heat table: rows the ``ys`` (largest at the top, as a plot's axis), columns the
    ``xs``; ``values`` (len(ys), len(xs)) colour the cells, ``texts`` (row, column) fill
    them."""
    colours = colormaps[cmap]
    head = "".join(f"<th>{v:g}</th>" for v in xs)
    rows = []
    for j in reversed(range(len(ys))):
        cells = []
        for i in range(len(xs)):
            if (j, i) not in texts:
                cells.append("<td>—</td>")
                continue
            r, g, b, _ = colours(norm(values[j, i]))
            ink = "#fff" if 0.299 * r + 0.587 * g + 0.114 * b < 0.5 else "#000"
            cells.append(f'<td style="background:{to_hex((r, g, b))};color:{ink};'
                         f'text-align:center">{html.escape(texts[(j, i)])}</td>')
        rows.append(f"<tr><th>{ys[j]:g}</th>{''.join(cells)}</tr>")
    return (f'<table class="armlib heat"><caption>{html.escape(title)}</caption><thead><tr>'
            f'<th title="{html.escape(AXES.get(y, y))} (rows) × {html.escape(AXES.get(x, x))}'
            f' (columns)">{html.escape(y)} \\ {html.escape(x)}</th>{head}</tr></thead>'
            f"<tbody>{''.join(rows)}</tbody></table>")


def _maps(heading: str, x: str, y: str, rows: Sequence[Sequence[str]]) -> str:
    """The panels under ``heading`` and the axes' meaning, each row of panels side by side."""
    axes = (f"rows: {html.escape(AXES.get(y, y))}; columns: "
            f"{html.escape(AXES.get(x, x))}")
    lines = "".join('<div style="display:flex;flex-wrap:wrap;gap:0 24px">'
                    f"{''.join(row)}</div>" for row in rows)
    return f'<div class="heat-maps"><p><b>{html.escape(heading)}</b><br>{axes}</p>{lines}</div>'


def _fixed_text(fixed: Mapping[str, float]) -> str:
    return ", ".join(f"{k} = {v:g}" for k, v in fixed.items())


def _fill(xs: Sequence[float], ys: Sequence[float], found: Mapping[tuple[float, float], Any],
          value: Callable[[Any], tuple[float, str] | None]
          ) -> tuple[np.ndarray, dict[tuple[int, int], str]]:
    """(values (len(ys), len(xs)), texts): ``value(point)`` -> (number, text), or None where
    the point has no such cell."""
    values = np.full((len(ys), len(xs)), np.nan)
    texts = {}
    for (px, py), r in found.items():
        got = value(r)
        if got is not None:
            j, i = ys.index(py), xs.index(px)
            values[j, i], texts[(j, i)] = got
    return values, texts


def rmse_map(points: Records, x: str, y: str, fixed: Mapping[str, float], window: str,
             size: int, methods: Sequence[str], paper: Mapping[str, Any] | None = None
             ) -> str | None:
    """The mean RMSE of omega1 and omega2 (columns of panels) per method (rows of panels) at
    N = ``size`` over the study points (``results.StudyPoint``) with ``fixed`` values, axes
    ``x`` and ``y``; the paper's value in each panel's title. None if the study has no such
    points."""
    xs, ys, found = map_grid(points, x, y, fixed)
    if not xs:
        return None
    score = cl.WINDOWS[window]
    theirs_table = paper_cells(paper) if paper is not None else None
    rows = []
    for m in methods:
        rows.append([])
        for state, w in cl.STATES:
            def value(r, m=m, state=state):
                c = r.cells.get(method=m, ensemble_size=size)
                if c is None:
                    return None
                mean = float(c.scores[score][:, state].mean())
                return mean, f"{mean:.4f}"
            values, texts = _fill(xs, ys, found, value)
            ok = values[np.isfinite(values)]
            norm = LogNorm(ok.min(), max(ok.max(), ok.min() * 1.01)) if ok.size else Normalize()
            cell = theirs_table.get(method=m, ensemble_size=size) if theirs_table else None
            theirs = f"; paper {cell.rmse(state):g}" if cell else ""
            rows[-1].append(_panel(f"{METHOD_LABELS[m]} N = {size}: mean RMSE {w} (rad/s)"
                                   f"{theirs}", xs, ys, x, y, values, texts, norm, "viridis"))
    return _maps(f"Mean RMSE over {window}, {_fixed_text(fixed)}", x, y, rows)


def claim_map(points: Records, x: str, y: str, fixed: Mapping[str, float], window: str,
              paper: Mapping[str, Any], p: cl.Pairing) -> str | None:
    """Each claim's paired mean difference (rows of panels: the RMSE claims; columns omega1,
    omega2) over the study points with ``fixed`` values, ×1e-3 rad/s, with its verdict per
    cell (S supported, C contradicted, · not resolved; + where the paper's own difference lies
    inside our 95 % interval). None if the study has no such points."""
    xs, ys, found = map_grid(points, x, y, fixed)
    if not xs:
        return None
    score = cl.WINDOWS[window]
    rows: dict[str, list[str]] = {}
    for c in cl.comparisons(p, time=False):
        theirs = cl.paper_difference(paper, c)

        def value(r, c=c, theirs=theirs):
            o = cl.evaluate(r.cells, c, score=score)
            if o is None:
                return None
            inside = "+" if o.low <= theirs <= o.high else ""
            return o.mean, f"{o.mean * 1e3:+.2f} {MARKS.get(o.verdict, '·')}{inside}"
        values, texts = _fill(xs, ys, found, value)
        ok = values[np.isfinite(values)]
        span = max(np.abs(ok).max() if ok.size else 1e-6, abs(theirs), 1e-9)
        title = (f"{c.label}, RMSE {dict(cl.STATES)[c.quantity]} (×1e-3 rad/s); "
                 f"paper {theirs * 1e3:+.2f}")
        rows.setdefault(c.label, []).append(_panel(title, xs, ys, x, y, values, texts,
                                                   TwoSlopeNorm(0.0, -span, span), "RdBu_r"))
    return _maps(f"The paper's claims over {window}, {_fixed_text(fixed)} (negative: the claim "
                 "holds; S supported, C contradicted, · not resolved; + the paper's difference "
                 "inside our 95 % interval)", x, y, list(rows.values()))
