"""The viewer layout of a recording: the views' bounds and the default blueprint.

Part of :mod:`armlib.pipeline.recording`; the views' origins and titles come from the arm's
state names (:mod:`armlib.pipeline.recording_spec`), so an n-link chain gets n error views per
row, n state-space scatters and n residuals. For the two-link Arm the layout is the one the
module docstring of :mod:`armlib.pipeline.recording` describes.
"""

from __future__ import annotations

import uuid
from collections.abc import Iterable, Sequence

import numpy as np
import rerun.blueprint as rrb

from armlib.arm import Arm
from armlib.chain import Chain
from armlib.pipeline.recording_spec import (
    arm_reach,
    names_for,
    phase_pairs,
    state_names,
    state_units,
)

__all__ = ["MAX_ROW", "PHASE_HALF_WIDTH_SD", "default_blueprint", "error_bounds", "phase_bounds"]

#: Half-width of a state-space view, in ensemble standard deviations (median over time).
PHASE_HALF_WIDTH_SD = 5.0
#: The most views a row (or column) shows side by side; more are laid out as a grid.
MAX_ROW = 6


def _names(width: int, names: Sequence[str] | None) -> tuple[str, ...]:
    """``names`` checked against the state width, or the chain convention's names for it."""
    if names is None:
        return names_for(width)
    if len(names) != width:
        raise ValueError(f"names: expected {width} state names, got {len(names)}")
    return tuple(names)


def phase_bounds(
    spread: np.ndarray, *, names: Sequence[str] | None = None
) -> dict[str, tuple[float, float]]:
    """Half-widths (x, y) of each ``phase/<pair>`` view: :data:`PHASE_HALF_WIDTH_SD` times the
    median spread of theta_j and omega_j over time (1.0 where that median is zero).

    spread: (T, 2n); ``names``: its 2n state names (default theta1..n, omega1..n).
    """
    spread = np.asarray(spread, dtype=float)
    median = np.median(spread, axis=0)
    median = np.where(median > 0, median, 1.0)
    return {
        pair: (float(PHASE_HALF_WIDTH_SD * median[ix]), float(PHASE_HALF_WIDTH_SD * median[iy]))
        for pair, (ix, iy) in phase_pairs(_names(spread.shape[-1], names)).items()
    }


def error_bounds(
    truth: np.ndarray, estimate: np.ndarray, spread: np.ndarray, *,
    names: Sequence[str] | None = None,
) -> dict[str, float]:
    """Half-height of each ``error/<state>`` view's y axis: 1.5 times the 90th percentile over
    time of max(|estimate - truth|, 2 spread), so the first steps' large spread (the first guess)
    does not squash the rest; zooming out shows them. 1.0 where that is zero.

    truth, estimate, spread: (T, 2n); ``names``: the 2n state names (default theta1..n,
    omega1..n). Returns {state name: half-height}.
    """
    size = np.maximum(np.abs(np.asarray(estimate) - np.asarray(truth)), 2.0 * np.asarray(spread))
    half = 1.5 * np.quantile(size, 0.9, axis=0)
    keys = _names(size.shape[-1], names)
    return {name: float(h) if h > 0 else 1.0 for name, h in zip(keys, half, strict=True)}


def _stable_ids(parts: Iterable[rrb.View | rrb.Container], namespace: str) -> None:
    """Replace the random uuid4 ids rerun gives views/containers with name-derived uuid5 ids."""
    root = uuid.uuid5(uuid.NAMESPACE_URL, f"armlib-recording:{namespace}")
    for k, part in enumerate(parts):
        part.id = uuid.uuid5(root, f"{k}:{type(part).__name__}:{part.name}")


def _row(kind: type[rrb.Horizontal] | type[rrb.Vertical], views: Sequence[rrb.View],
         **kwargs: object) -> rrb.Container:
    """``kind(*views)`` for at most :data:`MAX_ROW` views, else a grid of them."""
    if len(views) <= MAX_ROW:
        return kind(*views, **kwargs)
    return rrb.Grid(*views, grid_columns=int(np.ceil(np.sqrt(len(views)))))


def default_blueprint(
    arm: Arm | Chain,
    *,
    namespace: str = "armlib/run",
    phase_half_widths: dict[str, tuple[float, float]] | None = None,
    error_half_heights: dict[str, float] | None = None,
) -> rrb.Blueprint:
    """The default layout: two tabs, "errors" (shown first) and "states".

    "errors" answers how wrong the filter is and whether it knows it: on top the omega_j
    errors with their +-2 sd band; below them the n state-space scatters (when
    ``phase_half_widths``, from :func:`phase_bounds`, is given) and the arm; at the bottom the
    angle errors and the measurement residuals. ``error_half_heights`` (from
    :func:`error_bounds`) fixes the error views' y ranges; without it they fit all the data.
    "states" is the arm beside the plain state plots (truth, estimate +- sd, measurements):
    the omega_j plots above a tab of the angles. A row of more than :data:`MAX_ROW` views is a
    grid. The arm views frame the whole reachable disk around the shoulder; it is symmetric,
    so the display flip does not move it. Titles carry the units.
    """
    names = state_names(arm)
    n = len(names) // 2
    units = state_units(names)
    angles_, velocities = names[:n], names[n:]
    reach = 1.15 * arm_reach(arm)
    legend = rrb.PlotLegend(corner=rrb.components.Corner2D.RightTop)

    def arm_view() -> rrb.Spatial2DView:
        return rrb.Spatial2DView(
            origin="arm",
            name="arm (m, y up)",
            visual_bounds=rrb.VisualBounds2D(x_range=[-reach, reach], y_range=[-reach, reach]),
        )

    heights = error_half_heights or {}
    errors = {
        name: rrb.TimeSeriesView(
            origin=f"error/{name}", name=f"error {name} = estimate − truth ({unit}), ±2 sd",
            plot_legend=legend,
            axis_y=rrb.ScalarAxis(range=(-heights[name], heights[name]))
            if name in heights else None,
        )
        for name, unit in zip(names, units, strict=True)
    }
    residuals = [
        rrb.TimeSeriesView(origin=f"residual/{name}",
                           name=f"residual {name} = measured − estimated (rad)", plot_legend=legend)
        for name in angles_
    ]
    phases = [
        rrb.Spatial2DView(
            origin=f"phase/{pair}",
            name=f"ensemble − estimate: {pair.replace('_', ' (rad) vs ')} (rad/s)",
            visual_bounds=rrb.VisualBounds2D(x_range=[-hx, hx], y_range=[-hy, hy]),
        )
        for pair, (hx, hy) in (phase_half_widths or {}).items()
    ]
    arm_first = arm_view()
    top = _row(rrb.Horizontal, [errors[name] for name in velocities])
    middle = _row(rrb.Horizontal, [*phases, arm_first])
    bottom = _row(rrb.Horizontal, [*(errors[name] for name in angles_), *residuals])
    errors_tab = rrb.Vertical(top, middle, bottom, row_shares=[3, 3, 2], name="errors")

    series = {
        name: rrb.TimeSeriesView(origin=f"state/{name}", name=f"{name} ({unit})",
                                 plot_legend=legend)
        for name, unit in zip(names, units, strict=True)
    }
    arm_second = arm_view()
    angles = rrb.Tabs(*(series[name] for name in angles_), name="angles")
    column = _row(rrb.Vertical, [*(series[name] for name in velocities), angles],
                  row_shares=[2] * n + [1.5])
    states_tab = rrb.Horizontal(arm_second, column, column_shares=[1, 1], name="states")
    root = rrb.Tabs(errors_tab, states_tab, active_tab=0)
    _stable_ids(
        [*errors.values(), *residuals, *phases, arm_first, top, middle, bottom, errors_tab,
         *series.values(), arm_second, angles, column, states_tab, root],
        namespace,
    )
    return rrb.Blueprint(
        root,
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
        rrb.TimePanel(state="collapsed"),  # the time bar (scrub, play) without the streams
    )
