"""The explorer's logic (``notebooks/explore.py``, ``make explore``): a set-up from the values
of its controls, two methods run on it side by side, the figure and the readout.

``Controls`` holds what the page's controls set: the scenario, the two methods, N, the
measurement noise sd, the velocities' process-noise sd, the velocities' first-guess spread, dt,
the duration and the seed. ``answer`` checks them (one-line ``ParamsError``s, the messages of
``params/``'s validation) and runs both methods with ``experiment.run`` on the same seed: the
same truth, measurements and first guess (common random numbers), side by side in two threads.
``Plot`` is the figure on its own Agg canvas, its axes drawn once per set of limits and only
its data drawn again at an update. ``View`` keeps the plot and the last good answer:
``View.update(controls)`` redraws the figure in place and renders it as PNG, or keeps both
and gives the one-line message. No widgets here: the notebook builds them.
"""

from __future__ import annotations

import dataclasses
import functools
import html
import io
import time
from collections import OrderedDict
from collections.abc import Mapping
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import PIL.Image
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch

from armlib import experiment
from armlib.analysis import FilterError
from armlib.methods import METHODS
from armlib.pipeline import claims, params, results
from armlib.pipeline.schema import SCHEMA, Leaf, ParamsError, check_leaf, positive

__all__ = ["BACKGROUNDS", "KEEP", "LEVELS", "NICE", "NO_STUDY", "WHERE", "Answer", "Controls",
           "Pending", "Plot", "View", "answer", "defaults", "load_study", "message_html",
           "nice_limits", "nice_up", "png", "readout_html", "setup_for", "study_note"]

#: Where a bad control value is said to be, as a file is in params/'s messages.
WHERE = "explorer controls"
#: The set-up levels the controls set, each checked as study.yaml's levels are (in their units).
LEVELS: dict[str, Leaf] = {k: Leaf(positive, SCHEMA["study.yaml"]["study"][k].unit)
                           for k in ("r_sd", "q_sd", "guess_omega_sd", "dt")}
#: The readout's study line when reports/study has no results.
NO_STUDY = "no study results: run make report"
#: The compared states: (state column, symbol).
OMEGAS = claims.STATES


@dataclass(frozen=True)
class Controls:
    """The values of the explorer's controls: scenario ('free' or 'reach'), the two methods
    compared (method_b − method_a), N (members), r_sd (rad), q_sd (rad/s per step),
    guess_omega_sd (rad/s), dt (s), duration (s) and the seed."""

    scenario: str
    method_a: str
    method_b: str
    ensemble_size: int
    r_sd: float
    q_sd: float
    guess_omega_sd: float
    dt: float
    duration: float
    seed: int


def defaults(setup: params.Setup) -> Controls:
    """The controls at params/'s values: the free scenario, runs.yaml's first two methods at
    its largest Table 1 size and seed, noise.yaml's levels, scenario.yaml's dt and duration."""
    d = params.default_point(setup)
    t1 = setup.table1
    methods = (*t1.methods, *t1.methods)[:2]
    return Controls("free", methods[0], methods[1], max(t1.ensemble_sizes), d.r_sd, d.q_sd,
                    d.guess_omega_sd, d.dt, setup.duration, t1.seed)


@functools.lru_cache(maxsize=8)
def _variant(setup: params.Setup, r_sd: float, q_sd: float, guess_omega_sd: float, dt: float,
             duration: float) -> params.Setup:
    """The set-up at these levels (cached: a new seed or N does not rebuild the scenarios)."""
    return params.variant(dataclasses.replace(setup, duration=duration), r_sd=r_sd, q_sd=q_sd,
                          guess_omega_sd=guess_omega_sd, dt=dt)


def setup_for(setup: params.Setup, c: Controls) -> params.Setup:
    """``setup`` at the controls' levels, dt and duration, after checking every control:
    raises ParamsError with params/'s one-line message, naming WHERE and the key."""
    for key, leaf in LEVELS.items():
        check_leaf(WHERE, key, getattr(c, key), leaf)
    params.check_duration(c.duration, c.dt, f"{WHERE}: key 'duration'")
    for key in ("method_a", "method_b"):
        if getattr(c, key) not in METHODS:
            raise ParamsError(f"{WHERE}: key '{key}': got {getattr(c, key)!r}; expected one "
                              f"of {', '.join(METHODS)}")
    out = _variant(setup, float(c.r_sd), float(c.q_sd), float(c.guess_omega_sd), float(c.dt),
                   float(c.duration))
    params.check_run(out, scenario=c.scenario, method=c.method_a,
                     ensemble_size=c.ensemble_size, seed=c.seed, duration=c.duration,
                     where=WHERE)
    return out


@dataclass(frozen=True, eq=False)
class Answer:
    """Both methods' runs at some controls: outcomes (method_a's, method_b's), the burn-in
    (s, study.yaml's, and in steps: 0 when the horizon is not longer than it), the wall time
    of both runs (s) and the study's line."""

    controls: Controls
    outcomes: tuple[experiment.Outcome, experiment.Outcome]
    burn_in: float
    burn_in_steps: int
    seconds: float
    study: str

    def rmse(self, which: int, window: str = "all steps") -> np.ndarray:
        """RMSE (4,) of outcome ``which`` (0, 1) over ``window`` (claims.WINDOWS), NaN when
        the horizon has no step after the burn-in."""
        scores = self.outcomes[which].scores
        key = claims.WINDOWS[window]
        return scores[key] if key in scores else np.full(4, np.nan)

    def difference(self, window: str = "all steps") -> np.ndarray:
        """The paired difference method_b − method_a (4,) of RMSE over ``window``, this seed."""
        return self.rmse(1, window) - self.rmse(0, window)


@functools.cache
def _pool() -> ThreadPoolExecutor:
    """Two threads: the two methods' runs at once (the compiled filter releases the GIL)."""
    return ThreadPoolExecutor(2, thread_name_prefix="explorer")


def answer(setup: params.Setup, c: Controls, points: results.Records | None = None) -> Answer:
    """Both methods at controls ``c``, on the same seed (``experiment.run``, the same truth,
    measurements and first guess, the two side by side in two threads), scored over every
    step and after study.yaml's burn-in;
    points: the study's grid points (``load_study``) for the study line. Raises ParamsError
    (one line) on a bad control."""
    vs = setup_for(setup, c)
    steps = round(c.duration / c.dt)
    burn_in = setup.study_grid.burn_in
    burn_in_steps = round(burn_in / c.dt)
    burn_in_steps = burn_in_steps if 0 < burn_in_steps < steps else 0
    start = time.perf_counter()
    runs = [_pool().submit(experiment.run, vs, c.scenario, m, c.ensemble_size, c.seed,
                           duration=c.duration, burn_in_steps=burn_in_steps)
            for m in (c.method_a, c.method_b)]
    outcomes = tuple(r.result() for r in runs)
    seconds = time.perf_counter() - start
    return Answer(c, outcomes, burn_in, burn_in_steps, seconds,  # type: ignore[arg-type]
                  study_note(setup, c, points))


# ----------------------------------------------------------------------------- the study
def load_study(study_dir: str | Path) -> results.Records | None:
    """The study's grid points under ``study_dir`` (reports/study), or None if it has none."""
    study_dir = Path(study_dir)
    if not study_dir.is_dir() or not any(study_dir.iterdir()):
        return None
    points = results.read_studies(study_dir)
    return points if len(points) else None


def _distance(a: Mapping[str, float], b: Mapping[str, float]) -> float:
    """How far two study points lie apart: decades for the positive levels, plain units for
    the initial state."""
    d = 0.0
    for k in a:
        if k in LEVELS:
            d += np.log10(a[k] / b[k]) ** 2
        else:
            d += (a[k] - b[k]) ** 2
    return float(np.sqrt(d))


def study_note(setup: params.Setup, c: Controls, points: results.Records | None) -> str:
    """Where controls ``c`` lie on the report's study maps: the nearest grid point (and its
    nearest study ensemble size) and the verdicts there of the paper's claim (the modified
    EnKF's RMSE lower than the EnKF's), in plain text; NO_STUDY without points."""
    if not points:
        return NO_STUDY
    here = params.default_point(setup).as_dict() | {
        "r_sd": c.r_sd, "q_sd": c.q_sd, "guess_omega_sd": c.guess_omega_sd, "dt": c.dt}
    nearest = min(points, key=lambda p: _distance(here, p.point.as_dict()))
    far = _distance(here, nearest.point.as_dict())
    sizes = sorted(nearest.cells.values("ensemble_size"))
    size = min(sizes, key=lambda n: abs(np.log(n / c.ensemble_size)))
    base, mod = setup.study_grid.methods[:2]
    lab = results.METHOD_LABELS
    parts = []
    for window, score in claims.WINDOWS.items():
        found = []
        for q, w in OMEGAS:
            comp = claims.Comparison(f"{lab[mod]} lower RMSE {w}", f"{lab[mod]} − {lab[base]}",
                                     "method", (mod, size), (base, size), (mod, size),
                                     (base, size), q, "negative", "rad/s")
            o = claims.evaluate(nearest.cells, comp, score=score)
            if o is not None:
                found.append(f"{w} {o.mean * 1e3:+.2f}e-3 rad/s, {o.verdict}")
        if found:
            parts.append(f"{window}: " + "; ".join(found))
    where = "at the study point" if far < 1e-9 else "nearest study point"
    scenario = "" if c.scenario == "free" else " (the study maps the free scenario)"
    return (f"{where} {nearest.name}, N = {size}{scenario}: {lab[mod]} − {lab[base]} over "
            f"{len(nearest.cells[0].seeds)} seeds, " + " | ".join(parts))


# ----------------------------------------------------------------------------- the page
#: The mantissas axis limits are rounded out to: nearby answers share their axes, so the drawn
#: background (frames, ticks, labels, legend) is reused and only the data is drawn again.
NICE = (1.0, 1.2, 1.5, 2.0, 2.5, 3.0, 4.0, 5.0, 6.0, 8.0, 10.0)
#: Backgrounds kept (one per set of axis limits and method names; 800 x 448 RGBA: 1.4 MB each).
BACKGROUNDS = 16
#: The least share of the current axis limits new data must fill for the limits to be kept.
KEEP = 0.4


def nice_up(x: float) -> float:
    """The smallest m * 10**k >= x with m in NICE (x > 0 and finite; otherwise 1.0)."""
    if not (np.isfinite(x) and x > 0):
        return 1.0
    k = np.floor(np.log10(x))
    m = x / 10.0**k
    return float(next(n for n in NICE if n >= m * (1 - 1e-12)) * 10.0**k)


def nice_limits(lo: float, hi: float, now: tuple[float, float] | None = None
                ) -> tuple[float, float]:
    """Axis limits for data in [lo, hi]: ``now`` (the current limits) while the data fit in
    them and fill at least KEEP of them (a slider moved: the axes stay), else [lo, hi] padded
    by 5 % and rounded out to multiples of a nice step (a fifth of the padded range rounded up
    to NICE); (-1, 1) when nothing finite is given."""
    if not (np.isfinite(lo) and np.isfinite(hi)):
        return (-1.0, 1.0)
    if now is not None and now[0] <= lo and hi <= now[1] and hi - lo >= KEEP * (now[1] - now[0]):
        return now
    pad = 0.05 * (hi - lo) if hi > lo else max(abs(hi), 1.0) * 0.05
    lo, hi = lo - pad, hi + pad
    step = nice_up((hi - lo) / 5)
    return (float(np.floor(lo / step) * step), float(np.ceil(hi / step) * step))


class Plot:
    """The explorer's figure (2 x 2 axes: omega1, omega2; above each velocity's truth and the
    two estimates, below each method's error with its +-2 spread band) on its own Agg canvas,
    drawn by blitting: the static part (frames, ticks, labels, the legend) is drawn in full
    only for axis limits and method names not seen lately, and kept (``BACKGROUNDS``); an
    update sets the data of the artists made once and draws only them over it."""

    def __init__(self, dpi: int = 80) -> None:
        self.fig = Figure(figsize=(10, 5.6), dpi=dpi)
        self.canvas = FigureCanvasAgg(self.fig)
        self.fig.subplots_adjust(left=0.09, right=0.98, bottom=0.09, top=0.9, wspace=0.18,
                                 hspace=0.12)  # a fixed layout: no layout pass per update
        self.axes = self.fig.subplots(2, 2, sharex=True)
        self.full_draws = 0  # updates that drew the static part (a new background)
        self.drawn = False  # an answer's data set (the y limits are its)
        self._backgrounds: OrderedDict[tuple, Any] = OrderedDict()
        nothing = np.zeros(2)
        self._dynamic: list[list[Any]] = []
        for col, (_, w) in enumerate(OMEGAS):
            top, low = self.axes[0, col], self.axes[1, col]
            top.plot(nothing, nothing, color="black", lw=1.2)
            for k in range(2):
                top.plot(nothing, nothing, color=f"C{k}", lw=1.0)
            bands = [low.fill_between(nothing, nothing, nothing, color=f"C{k}", alpha=0.2, lw=0)
                     for k in range(2)]
            for k in range(2):
                low.plot(nothing, nothing, color=f"C{k}", lw=0.9)
            low.axhline(0.0, color="black", lw=0.6)
            low.axvline(0.0, color="0.5", lw=0.8, ls="--", visible=False)  # the burn-in's end
            top.set_title(f"{w} (rad/s)", fontsize=10, y=1.0)  # placed: no layout per draw
            low.set_xlabel("t (s)")
            low.xaxis.set_label_coords(0.5, -0.14)
            for ax in (top, low):
                ax.locator_params(nbins=4)  # fewer tick labels: text is most of a full draw
            self._dynamic += [top.lines[:3], [*bands, *low.lines[:2], low.lines[3]]]
        self.axes[0, 0].set_ylabel("estimate, truth")
        self.axes[1, 0].set_ylabel("error, ±2 spread")
        for ax in self.axes[:, 0]:
            ax.yaxis.set_label_coords(-0.125, 0.5)
        handles = [Line2D([], [], color="black", lw=1.2), Line2D([], [], color="C0", lw=1.0),
                   Line2D([], [], color="C1", lw=1.0), Patch(color="0.5", alpha=0.3, lw=0)]
        self.legend = self.fig.legend(handles, ["truth", "method A", "method B", "±2 spread"],
                                      loc="upper left", ncol=4, fontsize=8, frameon=False,
                                      bbox_to_anchor=(0.08, 0.995))
        for artist in (a for group in self._dynamic for a in group):
            artist.set_animated(True)  # not in the static part: drawn over it

    def draw(self, a: Answer) -> None:
        """Set the figure's data for answer ``a``: each velocity's truth and both estimates,
        each method's error (estimate − truth) and its +-2 spread band. The y limits
        (``nice_limits``: kept while the data fill them) hold the truth and, after the
        burn-in (the start's transient off), the estimates, errors and bands."""
        c = a.controls
        t = a.outcomes[0].truth.t[1:]
        x = a.outcomes[0].truth.x[1:]
        lab = results.METHOD_LABELS
        names = [lab[c.method_a], lab[c.method_b] + (" (B)" if c.method_a == c.method_b else "")]
        b = a.burn_in_steps
        for col, (i, _) in enumerate(OMEGAS):
            top, low = self.axes[0, col], self.axes[1, col]
            top.lines[0].set_data(t, x[:, i])
            span, lo, hi = 0.0, np.nanmin(x[:, i]), np.nanmax(x[:, i])
            for k, o in enumerate(a.outcomes):
                mean, spread = o.result.mean[:, i], o.result.spread[:, i]
                err = mean - x[:, i]
                top.lines[1 + k].set_data(t, mean)
                low.lines[k].set_data(t, err)
                low.collections[k].set_data(t, -2 * spread, 2 * spread)
                span = max(span, np.nanmax(np.abs(err[b:])) + 2 * np.nanmax(spread[b:]))
                lo, hi = min(lo, np.nanmin(mean[b:])), max(hi, np.nanmax(mean[b:]))
            low.lines[3].set_xdata([a.burn_in, a.burn_in])
            low.lines[3].set_visible(bool(b))
            top.set_ylim(*nice_limits(lo, hi, self._now(top)))
            low.set_ylim(*nice_limits(-span, span, self._now(low)))
        self.axes[0, 0].set_xlim(0.0, c.duration)
        for text, name in zip(self.legend.get_texts()[1:3], names, strict=True):
            text.set_text(name)
        self.drawn = True

    def _now(self, ax: Any) -> tuple[float, float] | None:
        """``ax``'s y limits once an answer was drawn (before: None)."""
        return ax.get_ylim() if self.drawn else None

    def _key(self) -> tuple:
        """What the static part depends on: every axes' limits, the legend's names."""
        return (tuple((*ax.get_xlim(), *ax.get_ylim()) for ax in self.fig.axes),
                tuple(t.get_text() for t in self.legend.get_texts()))

    def render(self, full: bool = False) -> bytes:
        """The figure as PNG bytes (``png``): its static part restored (or drawn in full and
        kept; full: always, as for new limits), the data drawn over it."""
        key = self._key()
        background = None if full else self._backgrounds.get(key)
        if background is None:
            self.canvas.draw()  # the static part only: the data's artists are animated
            self._backgrounds[key] = self.canvas.copy_from_bbox(self.fig.bbox)
            while len(self._backgrounds) > BACKGROUNDS:
                self._backgrounds.popitem(last=False)
            self.full_draws += 1
        else:
            self.canvas.restore_region(background)
            self._backgrounds.move_to_end(key)
        renderer = self.canvas.get_renderer()
        for artist in (a for group in self._dynamic for a in group):
            artist.draw(renderer)
        return png(np.asarray(self.canvas.buffer_rgba()))


def png(rgba: np.ndarray) -> bytes:
    """An (h, w, 4) uint8 image (its alpha dropped: the figure is opaque) as PNG bytes (Pillow,
    matplotlib's own PNG writer; zlib level 1, about 20 ms for the figure)."""
    out = io.BytesIO()
    PIL.Image.fromarray(np.ascontiguousarray(rgba[:, :, :3])).save(out, "PNG", compress_level=1)
    return out.getvalue()


def _f(x: float) -> str:
    return "–" if not np.isfinite(x) else f"{x:.5f}"


def readout_html(a: Answer) -> str:
    """The readout of answer ``a`` as HTML: the set-up drawn (scenario, N, seed, dt, duration),
    RMSE omega1, omega2 per method over every step and after the burn-in, their paired
    difference on this seed, the filter times, the study."""
    c = a.controls
    lab = results.METHOD_LABELS
    after = f"after {a.burn_in:g} s" if a.burn_in_steps else f"after {a.burn_in:g} s (none)"
    head = "".join(f"<th>RMSE {w} {win}</th>" for win in ("all steps", after) for _, w in OMEGAS)
    rows = []
    for k, m in enumerate((c.method_a, c.method_b)):
        vals = [a.rmse(k, win)[i] for win in claims.WINDOWS for i, _ in OMEGAS]
        rows.append(f"<tr><td>{html.escape(lab[m])}</td>"
                    + "".join(f"<td>{_f(v)}</td>" for v in vals)
                    + f"<td>{a.outcomes[k].filter_seconds * 1e3:.1f} ms</td></tr>")
    diff = [a.difference(win)[i] for win in claims.WINDOWS for i, _ in OMEGAS]
    rows.append(f"<tr><td>{html.escape(lab[c.method_b])} − {html.escape(lab[c.method_a])} "
                "(this seed)</td>" + "".join(f"<td>{'–' if not np.isfinite(v) else f'{v:+.5f}'}"
                                              "</td>" for v in diff) + "<td></td></tr>")
    where = (f"{c.scenario} scenario, N = {c.ensemble_size}, seed {c.seed}, dt = {c.dt:g} s, "
             f"{c.duration:g} s")
    return (f"<div class='explorer-readout'><p class='explorer-setup'>{html.escape(where)}</p>"
            "<table><tr><th>method</th>" + head
            + "<th>filter time</th></tr>" + "".join(rows) + "</table>"
            f"<p class='explorer-study'>{html.escape(a.study)}</p>"
            f"<p class='explorer-time'>RMSE in rad/s; both runs {a.seconds * 1e3:.0f} ms over "
            f"{round(c.duration / c.dt)} steps</p></div>")


def message_html(message: str) -> str:
    """A one-line message as the page shows it (empty: no message)."""
    if not message:
        return "<div class='explorer-message'></div>"
    return (f"<div class='explorer-message' style='color:#b00020'>{html.escape(message)} "
            "(the figure shows the last good values)</div>")


class View:
    """The explorer's page without widgets: the figure, its PNG and the readout of the last
    good answer, the message of the last update (empty when it was good), the updates run
    (``runs``) and the last good one's seconds end to end (checks, runs, drawing, PNG)."""

    def __init__(self, setup: params.Setup, points: results.Records | None = None,
                 dpi: int = 80) -> None:
        self.setup, self.points = setup, points
        self.plot = Plot(dpi)
        self.fig = self.plot.fig
        self.answer: Answer | None = None
        self.png = b""
        self.readout = ""
        self.message = ""
        self.seconds = 0.0
        self.runs = 0

    def update(self, c: Controls) -> bool:
        """Run both methods at ``c`` and redraw (True); on a bad value (or any failure of the
        run) keep the figure and readout and set ``message`` to its one line (False)."""
        start = time.perf_counter()
        self.runs += 1
        try:
            a = answer(self.setup, c, self.points)
        except (ParamsError, FilterError) as err:
            self.message = str(err).splitlines()[0] if str(err) else type(err).__name__
            return False
        except Exception as err:  # noqa: BLE001 - no traceback reaches the page
            self.message = f"{type(err).__name__}: {str(err).splitlines()[0] if str(err) else ''}"
            return False
        self.plot.draw(a)
        self.png = self.plot.render()
        self.answer, self.readout, self.message = a, readout_html(a), ""
        self.seconds = time.perf_counter() - start
        return True


class Pending:
    """Changes coalesced: ``submit`` keeps only the latest values and says whether a run must
    be scheduled (none is pending yet); ``take`` returns them once (None if taken)."""

    def __init__(self) -> None:
        self._values: Any = None
        self._waiting = False

    def submit(self, values: Any) -> bool:
        """Keep ``values`` (the latest wins); True if no run was pending before."""
        self._values = values
        first = not self._waiting
        self._waiting = True
        return first

    def take(self) -> Any:
        """The latest values submitted, once; None when nothing is pending."""
        values, self._values, self._waiting = self._values, None, False
        return values
