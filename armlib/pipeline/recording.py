"""Write a filter run to a Rerun recording (``.rrd``, rerun-sdk 0.41) and read its summary back.

Entities written by :func:`write_recording` (timeline ``t``, a duration in seconds):

    error/{theta1,theta2,omega1,omega2}/error        Scalars, estimate - truth, T rows each
    error/{theta1,theta2,omega1,omega2}/plus_2sd     Scalars, +2 spread ("+2sd"), T rows each
    error/{theta1,theta2,omega1,omega2}/minus_2sd    Scalars, -2 spread ("-2sd"), T rows each
    residual/{theta1,theta2}          Scalars, measured - estimated angle z_k - H x_k (rad), T rows
    state/{theta1,theta2}/{truth,estimate,upper,lower,measurement}   Scalars, T rows each
    state/{omega1,omega2}/{truth,estimate,upper,lower}                Scalars, T rows each
    arm/truth, arm/estimate           LineStrips2D shoulder-elbow-hand (m), one strip per step
    arm/ensemble                      Points2D, the ensemble members' hands (m), N points per step
    arm/hand_path/truth, arm/hand_path/estimate     static LineStrips2D, the whole hand path
    phase/{theta1_omega1,theta2_omega2}/members     Points2D, members - estimate, N per step
    phase/{theta1_omega1,theta2_omega2}/truth       Points2D, truth - estimate, 1 per step
    phase/{theta1_omega1,theta2_omega2}/estimate    static Points2D at the origin

``arm/ensemble`` and ``phase/...`` are written only when ensembles are given (and hold at most
``max_ensemble_points`` members a step). Every ``arm/...`` and ``phase/...`` entity also carries a
static ``Transform3D(scale=[1, -1, 1])``, see below.

``upper``/``lower`` are estimate +- spread (the ensemble standard deviation); the error band is
+-2 spread around zero, so a filter whose spread matches its error keeps ``error`` inside it
about 95 % of the time. The residual uses the analysis mean (the forecast mean, which the
innovation z_k - H x_k^f would need, is not passed in), so it is smaller than the innovation.
The ``phase`` views are centred on the estimate and in the states' own units (x theta_j in rad,
y omega_j in rad/s); their bounds are +-:data:`PHASE_HALF_WIDTH_SD` median spreads per axis.

Styling: truth near-black and thick, estimate orange and thin, the +-sd band light translucent
orange, measurements blue points, errors dark red with a blue +-2 sd band, the ensemble
translucent purple. It is logged static (``SeriesLines``/``SeriesPoints``, colours, radii) on
the same entities. Every time series is sent with ``rec.send_columns``; nothing is logged once
per time step.

Layout (:func:`default_blueprint`): tab "errors" first, with the omega1/omega2 error views on
top, the two state-space scatters and the arm below, the angle errors and residuals at the
bottom; tab "states" holds the arm beside the plain state plots.

Writing: the recording is encoded by rerun's in-memory sink and the bytes are then written
by ``atomic.write_bytes`` (free-space check, temporary file, fsync, rename, folder fsync). So a
full disk, a missing or read-only directory or an I/O error raises an ``OSError`` naming the
path at once; rerun's file sink instead logs "No space left on device" and then blocks
forever in ``disconnect``.
The blueprint is sent as both default and active: in the memory stream the recording comes
before it, and the web viewer, given a default only, had already laid out its own views.

Reproducibility: ``log_time`` is disabled, the wall-clock recording start time is not sent
(``send_properties=False``; only the recording name, ``recording_id``, is sent as a property) and
the blueprint's view/container ids are derived from ``application_id``/``recording_id``. The
bytes are still not identical between two runs, because rerun 0.41 stamps every chunk and row
with a time-based random id (TUID), gives the embedded blueprint store a random id and a
``log_time`` column, and may write the blueprint chunks in a different order; no switch or
environment variable of the SDK turns these off.
``rerun rrd compare A B`` (which compares the recording store and ignores row/chunk ids,
``log_time`` and the blueprint) passes for two writes of the same inputs: see :func:`compare`.

Display orientation: the logged arm coordinates are metres with y up (the paper's convention;
shoulder at the origin, the start posture's hand at about (-0.02, 0.45) m). Rerun's 2D view draws
+y downwards and ignores ``ViewCoordinates`` (a known rerun limitation), an inverted
``VisualBounds2D`` y range is normalised away, and a transform on the view's origin entity
``arm`` is not applied to the view itself. So each ``arm/...`` and ``phase/...`` leaf entity
carries a static ``Transform3D(scale=[1, -1, 1])`` (:data:`DISPLAY_FLIP`): the viewer draws the
arm the right way up (hand above the shoulder, checked in the rerun 0.41 web viewer) and omega
upwards in the state-space views, while the stored positions, and the component values the
viewer lists for an entity, stay y-up. Two places show the display frame instead: the 2D view's
"Hover position" readout (its y has the opposite sign) and any 3D view of ``arm``. Whoever reads
positions out of the file gets y-up metres as long as they do not apply that transform.

Limitations: the whole file is held in memory once (rerun's buffer, then the bytes) before it is
written. If the process is killed outright (SIGKILL, power loss before the rename), a hidden
``.<name>.<hex>.tmp`` file may be left next to ``path``; ``path`` itself is never half-written.
"""

from __future__ import annotations

import os
import subprocess
import sys
import uuid
from collections.abc import Iterable
from pathlib import Path

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from armlib.arm import STATE_NAMES, Arm
from armlib.kinematics import forward
from armlib.pipeline import atomic

__all__ = [
    "ARM_ENTITIES",
    "DISPLAY_FLIP",
    "PHASE_ENTITIES",
    "PHASE_HALF_WIDTH_SD",
    "PHASE_PAIRS",
    "STATE_NAMES",
    "compare",
    "default_blueprint",
    "entity_time_counts",
    "error_bounds",
    "phase_bounds",
    "verify",
    "write_recording",
]

_UNITS = ("rad", "rad", "rad/s", "rad/s")
_TIMELINE = "t"

# Truth dark and thick, estimate orange and thin, bands in lighter, translucent shades.
_TRUTH = (20, 20, 20)  # near-black
_ESTIMATE = (230, 126, 34)  # orange
_BAND = (243, 156, 18, 150)  # translucent light orange: estimate +- sd in the state plots
_MEASUREMENT = (41, 128, 185)  # blue
_ENSEMBLE = (155, 89, 182, 150)  # translucent purple
_ERROR = (192, 57, 43)  # dark red: estimate - truth
_BAND_2SD = (52, 152, 219)  # blue: +-2 sd around zero in the error views
_RESIDUAL = (142, 68, 173)  # purple: measured - estimated
_TRUTH_WIDTH, _ESTIMATE_WIDTH, _BAND_WIDTH = 3.0, 1.5, 1.0

#: Display-only transform logged (static) on every ``arm/...`` and ``phase/...`` entity: mirrors
#: y so that Rerun's y-down 2D view shows the y-up data the right way up (module docstring).
DISPLAY_FLIP: tuple[float, float, float] = (1.0, -1.0, 1.0)
#: The arm entities that carry :data:`DISPLAY_FLIP` (``arm/ensemble`` only with ensembles).
ARM_ENTITIES: tuple[str, ...] = (
    "arm/truth",
    "arm/estimate",
    "arm/ensemble",
    "arm/hand_path/truth",
    "arm/hand_path/estimate",
)
#: The (theta_j, omega_j) state-space pairs, by state index, and their ``phase/...`` names.
PHASE_PAIRS: dict[str, tuple[int, int]] = {"theta1_omega1": (0, 2), "theta2_omega2": (1, 3)}
#: The state-space scatter entities (only with ensembles); they carry :data:`DISPLAY_FLIP` too.
PHASE_ENTITIES: tuple[str, ...] = tuple(
    f"phase/{pair}/{leaf}" for pair in PHASE_PAIRS for leaf in ("members", "truth", "estimate")
)
#: Half-width of a state-space view, in ensemble standard deviations (median over time).
PHASE_HALF_WIDTH_SD = 5.0
# 2D draw order (higher on top): hand paths, then the truth arm, the thinner estimate arm inside
# it, and the ensemble's hands above all.
_DRAW_ORDER = {"hand_path": 10.0, "truth": 20.0, "estimate": 21.0, "ensemble": 30.0}


def _as_array(name: str, value: object, shape: tuple[int | None, ...]) -> np.ndarray:
    """``value`` as a float64 array; checks its shape against ``shape`` (None = any)."""
    arr = np.asarray(value, dtype=np.float64)
    if arr.ndim != len(shape) or any(
        s is not None and s != n for s, n in zip(shape, arr.shape, strict=True)
    ):
        want = "(" + ", ".join("*" if s is None else str(s) for s in shape) + ")"
        raise ValueError(f"{name} must have shape {want}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} contains non-finite values")
    return arr


def _time_index(t: np.ndarray) -> list[rr.TimeColumn]:
    """The ``t`` timeline for ``send_columns``: (T,) seconds rounded to whole nanoseconds."""
    # rerun's own float -> ns conversion truncates (0.3 s -> 299999999 ns); round instead.
    ns = np.round(t * 1e9).astype(np.int64).astype("timedelta64[ns]")
    return [rr.TimeColumn(_TIMELINE, duration=ns)]


def _log_display_flip(rec: rr.RecordingStream, path: str) -> None:
    """The static display-only y flip on the arm entity ``path`` (its data stay y-up)."""
    rec.log(path, rr.Transform3D(scale=DISPLAY_FLIP), static=True)


def _send_scalars(
    rec: rr.RecordingStream, path: str, index: list[rr.TimeColumn], values: np.ndarray
) -> None:
    """One scalar series, columnar. values: (T,)."""
    rec.send_columns(path, indexes=index, columns=rr.Scalars.columns(scalars=values))


def _send_series(
    rec: rr.RecordingStream,
    path: str,
    index: list[rr.TimeColumn],
    values: np.ndarray,
    colour: tuple[int, ...],
    width: float,
    label: str,
) -> None:
    """One styled line series: static ``SeriesLines``, then the (T,) values, columnar."""
    rec.log(path, rr.SeriesLines(colors=[colour], widths=[width], names=[label]), static=True)
    _send_scalars(rec, path, index, values)


def _log_state(
    rec: rr.RecordingStream,
    index: list[rr.TimeColumn],
    truth: np.ndarray,
    estimate: np.ndarray,
    spread: np.ndarray,
    observations: np.ndarray,
) -> None:
    """The ``state/*`` scalar series. truth, estimate, spread: (T, 4); observations: (T, 2)."""
    for i, name in enumerate(STATE_NAMES):
        base = f"state/{name}"
        series = {
            "truth": (truth[:, i], _TRUTH, _TRUTH_WIDTH, "truth"),
            "estimate": (estimate[:, i], _ESTIMATE, _ESTIMATE_WIDTH, "estimate"),
            "upper": (estimate[:, i] + spread[:, i], _BAND, _BAND_WIDTH, "estimate ± sd"),
            "lower": (estimate[:, i] - spread[:, i], _BAND, _BAND_WIDTH, "estimate ± sd"),
        }
        # Short legend names (the view title carries the variable and unit) so the legend covers
        # less of the plot; upper and lower share one name, hence one legend entry.
        for leaf, (values, colour, width, label) in series.items():
            _send_series(rec, f"{base}/{leaf}", index, values, colour, width, label)
        if i < observations.shape[1]:  # only the angles are measured
            rec.log(
                f"{base}/measurement",
                rr.SeriesPoints(
                    colors=[_MEASUREMENT],
                    markers=["circle"],
                    marker_sizes=[1.0],
                    names=["measurement"],
                ),
                static=True,
            )
            _send_scalars(rec, f"{base}/measurement", index, observations[:, i])


def _log_errors(
    rec: rr.RecordingStream,
    index: list[rr.TimeColumn],
    truth: np.ndarray,
    estimate: np.ndarray,
    spread: np.ndarray,
    observations: np.ndarray,
) -> None:
    """``error/<state>/{error,plus_2sd,minus_2sd}`` and ``residual/<angle>``, columnar.

    error = estimate - truth with the band +-2 spread around zero: a consistent filter keeps
    the error inside the band about 95 % of the time. The residual is measured minus estimated
    angle, z_k - H x_k with the analysis mean x_k (the forecast mean, hence the innovation, is
    not stored): it should look like white noise of the measurement's size.
    """
    for i, name in enumerate(STATE_NAMES):
        base = f"error/{name}"
        _send_series(rec, f"{base}/error", index, estimate[:, i] - truth[:, i], _ERROR, 2.0,
                     "estimate − truth")
        _send_series(rec, f"{base}/plus_2sd", index, 2.0 * spread[:, i], _BAND_2SD, 1.5, "+2sd")
        _send_series(rec, f"{base}/minus_2sd", index, -2.0 * spread[:, i], _BAND_2SD, 1.5,
                     "-2sd")
    for i, name in enumerate(STATE_NAMES[: observations.shape[1]]):
        _send_series(rec, f"residual/{name}", index, observations[:, i] - estimate[:, i],
                     _RESIDUAL, 1.5, "measured − estimated")


def phase_bounds(spread: np.ndarray) -> dict[str, tuple[float, float]]:
    """Half-widths (x, y) of each ``phase/<pair>`` view: :data:`PHASE_HALF_WIDTH_SD` times the
    median spread of theta_j and omega_j over time (1.0 where that median is zero)."""
    median = np.median(spread, axis=0)
    median = np.where(median > 0, median, 1.0)
    return {
        pair: (float(PHASE_HALF_WIDTH_SD * median[ix]), float(PHASE_HALF_WIDTH_SD * median[iy]))
        for pair, (ix, iy) in PHASE_PAIRS.items()
    }


def error_bounds(
    truth: np.ndarray, estimate: np.ndarray, spread: np.ndarray
) -> dict[str, float]:
    """Half-height of each ``error/<state>`` view's y axis: 1.5 times the 90th percentile over
    time of max(|estimate - truth|, 2 spread), so the first steps' large spread (the first guess)
    does not squash the rest; zooming out shows them. Arrays (T, 4); 1.0 where that is zero."""
    size = np.maximum(np.abs(estimate - truth), 2.0 * spread)
    half = 1.5 * np.quantile(size, 0.9, axis=0)
    return {name: float(h) if h > 0 else 1.0 for name, h in zip(STATE_NAMES, half, strict=True)}


def _log_phase(
    rec: rr.RecordingStream,
    index: list[rr.TimeColumn],
    truth: np.ndarray,
    estimate: np.ndarray,
    ensembles: np.ndarray,
    max_points: int | None,
) -> None:
    """``phase/<pair>/{members,truth,estimate}``: the ensemble in (theta_j, omega_j) at each step.

    Centred on the estimate and in the states' own units (rad, rad/s): members - estimate as a
    cloud, truth - estimate as one large black marker, the estimate itself a static orange
    marker at the origin. truth, estimate: (T, 4); ensembles: (T, N, 4).
    """
    members = ensembles if max_points is None else ensembles[:, :max_points]
    n_steps, n_members = members.shape[:2]
    for pair, (ix, iy) in PHASE_PAIRS.items():
        base = f"phase/{pair}"
        cols = [ix, iy]
        rec.log(
            f"{base}/members",
            rr.Points2D.from_fields(colors=[_ENSEMBLE], radii=[rr.Radius.ui_points(2.5)],
                                    draw_order=30.0),
            static=True,
        )
        deviations = members[..., cols] - estimate[:, None, cols]  # (T, N, 2)
        columns = rr.Points2D.columns(positions=deviations.reshape(-1, 2)).partition(
            np.full(n_steps, n_members, dtype=np.int64)
        )
        rec.send_columns(f"{base}/members", indexes=index, columns=columns)
        rec.log(
            f"{base}/truth",
            rr.Points2D.from_fields(colors=[_TRUTH], radii=[rr.Radius.ui_points(7.0)],
                                    labels=["truth"], show_labels=False, draw_order=40.0),
            static=True,
        )
        offset = truth[:, cols] - estimate[:, cols]  # (T, 2): one point a step
        rec.send_columns(f"{base}/truth", indexes=index,
                         columns=rr.Points2D.columns(positions=offset))
        rec.log(
            f"{base}/estimate",
            rr.Points2D([[0.0, 0.0]], colors=[_ESTIMATE], radii=[rr.Radius.ui_points(4.0)],
                        labels=["estimate"], show_labels=False, draw_order=35.0),
            static=True,
        )
        for leaf in ("members", "truth", "estimate"):
            _log_display_flip(rec, f"{base}/{leaf}")


def _arm_strips(arm: Arm, theta: np.ndarray) -> np.ndarray:
    """Shoulder-elbow-hand polylines. theta: (T, 2). Returns (T, 3, 2) in metres."""
    elbow, hand = forward(arm, theta)
    shoulder = np.zeros_like(elbow)
    return np.stack([shoulder, elbow, hand], axis=-2)


def _log_arm(
    rec: rr.RecordingStream,
    index: list[rr.TimeColumn],
    arm: Arm,
    truth: np.ndarray,
    estimate: np.ndarray,
) -> None:
    """``arm/truth``, ``arm/estimate`` (one strip per step) and the static hand paths.

    Each gets the static display flip (:func:`_log_display_flip`); the positions stay y-up.
    """
    for leaf, state, colour, radius in (
        ("truth", truth, _TRUTH, 0.008),
        ("estimate", estimate, _ESTIMATE, 0.003),
    ):
        strips = _arm_strips(arm, state[:, :2])  # (T, 3, 2)
        path = f"arm/{leaf}"
        rec.log(
            path,
            rr.LineStrips2D.from_fields(
                colors=[colour], radii=[radius], draw_order=_DRAW_ORDER[leaf]
            ),
            static=True,
        )
        _log_display_flip(rec, path)
        # A (T, 3, 2) array is T strips of 3 points: the default partition is one strip a row.
        rec.send_columns(path, indexes=index, columns=rr.LineStrips2D.columns(strips=strips))
        hand_path = f"arm/hand_path/{leaf}"
        rec.log(
            hand_path,
            rr.LineStrips2D(
                [strips[:, 2, :]],
                colors=[colour],
                radii=[rr.Radius.ui_points(1.0)],  # 1 screen point at any zoom
                labels=[f"hand path {leaf}"],
                show_labels=False,  # the label sits on the hand otherwise; shown on hover
                draw_order=_DRAW_ORDER["hand_path"] + (leaf == "estimate"),
            ),
            static=True,
        )
        _log_display_flip(rec, hand_path)


def _log_ensemble(
    rec: rr.RecordingStream,
    index: list[rr.TimeColumn],
    arm: Arm,
    ensembles: np.ndarray,
    max_points: int | None,
) -> None:
    """``arm/ensemble``: hand position of each member. ensembles: (T, N, 4)."""
    members = ensembles if max_points is None else ensembles[:, :max_points]
    n_steps, n_members = members.shape[:2]
    _, hand = forward(arm, members[..., :2])  # (T, N, 2)
    path = "arm/ensemble"
    # The members' hands lie within a few mm of each other: screen-point radii keep them visible
    # as a dot at the default zoom and as a cloud when zoomed in on the hand.
    rec.log(
        path,
        rr.Points2D.from_fields(
            colors=[_ENSEMBLE],
            radii=[rr.Radius.ui_points(2.0)],
            draw_order=_DRAW_ORDER["ensemble"],
        ),
        static=True,
    )
    _log_display_flip(rec, path)
    columns = rr.Points2D.columns(positions=hand.reshape(-1, 2)).partition(
        np.full(n_steps, n_members, dtype=np.int64)
    )
    rec.send_columns(path, indexes=index, columns=columns)


def _stable_ids(parts: Iterable[rrb.View | rrb.Container], namespace: str) -> None:
    """Replace the random uuid4 ids rerun gives views/containers with name-derived uuid5 ids."""
    root = uuid.uuid5(uuid.NAMESPACE_URL, f"armlib-recording:{namespace}")
    for k, part in enumerate(parts):
        part.id = uuid.uuid5(root, f"{k}:{type(part).__name__}:{part.name}")


def default_blueprint(
    arm: Arm,
    *,
    namespace: str = "armlib/run",
    phase_half_widths: dict[str, tuple[float, float]] | None = None,
    error_half_heights: dict[str, float] | None = None,
) -> rrb.Blueprint:
    """The default layout: two tabs, "errors" (shown first) and "states".

    "errors" answers how wrong the filter is and whether it knows it: on top the omega1/omega2
    errors with their +-2 sd band; below them the two state-space scatters (when
    ``phase_half_widths``, from :func:`phase_bounds`, is given) and the arm; at the bottom the
    angle errors and the measurement residuals. ``error_half_heights`` (from
    :func:`error_bounds`) fixes the error views' y ranges; without it they fit all the data.
    "states" is the arm beside the plain state plots (truth, estimate +- sd, measurements).
    The arm views frame the whole reachable disk around
    the shoulder; it is symmetric, so the display flip does not move it. Titles carry the units.
    """
    reach = 1.15 * (arm.L1 + arm.L2)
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
        for name, unit in zip(STATE_NAMES, _UNITS, strict=True)
    }
    residuals = [
        rrb.TimeSeriesView(origin=f"residual/{name}",
                           name=f"residual {name} = measured − estimated (rad)", plot_legend=legend)
        for name in STATE_NAMES[:2]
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
    top = rrb.Horizontal(errors["omega1"], errors["omega2"])
    middle = rrb.Horizontal(*phases, arm_first)
    bottom = rrb.Horizontal(errors["theta1"], errors["theta2"], *residuals)
    errors_tab = rrb.Vertical(top, middle, bottom, row_shares=[3, 3, 2], name="errors")

    series = {
        name: rrb.TimeSeriesView(origin=f"state/{name}", name=f"{name} ({unit})",
                                 plot_legend=legend)
        for name, unit in zip(STATE_NAMES, _UNITS, strict=True)
    }
    arm_second = arm_view()
    angles = rrb.Tabs(series["theta1"], series["theta2"], name="angles")
    column = rrb.Vertical(series["omega1"], series["omega2"], angles, row_shares=[2, 2, 1.5])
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


def write_recording(
    path: str | os.PathLike[str],
    *,
    t: np.ndarray,
    truth: np.ndarray,
    estimate: np.ndarray,
    spread: np.ndarray,
    observations: np.ndarray,
    arm: Arm,
    ensembles: np.ndarray | None = None,
    application_id: str = "armlib",
    recording_id: str = "run",
    max_ensemble_points: int | None = None,
) -> None:
    """Write one filter run to the Rerun file ``path``, atomically.

    t: (T,) s; truth, estimate, spread: (T, 4) for [theta1, theta2, omega1, omega2] (rad, rad/s;
    spread is the ensemble standard deviation); observations: (T, 2) measured theta1, theta2 (rad);
    ensembles: optional (T, N, 4) members after each analysis, of which only the first
    ``max_ensemble_points`` are logged if that is given. The file is written to a temporary file
    in the same directory and moved onto ``path`` only once complete (footer included), so an
    exception leaves an existing ``path`` untouched and removes the temporary file.
    """
    t_arr = _as_array("t", t, (None,))
    n = t_arr.shape[0]
    if n == 0:
        raise ValueError("t must hold at least one time step")
    if np.any(np.diff(t_arr) <= 0):
        raise ValueError("t must be strictly increasing")
    truth_arr = _as_array("truth", truth, (n, 4))
    estimate_arr = _as_array("estimate", estimate, (n, 4))
    spread_arr = _as_array("spread", spread, (n, 4))
    if np.any(spread_arr < 0):
        raise ValueError("spread must be non-negative (it is a standard deviation)")
    obs_arr = _as_array("observations", observations, (n, 2))
    ens_arr = None if ensembles is None else _as_array("ensembles", ensembles, (n, None, 4))
    if max_ensemble_points is not None and max_ensemble_points < 1:
        raise ValueError(f"max_ensemble_points must be >= 1, got {max_ensemble_points}")

    blueprint = default_blueprint(
        arm,
        namespace=f"{application_id}/{recording_id}",
        phase_half_widths=None if ens_arr is None else phase_bounds(spread_arr),
        error_half_heights=error_bounds(truth_arr, estimate_arr, spread_arr),
    )
    data = _encode(
        application_id, recording_id, blueprint, t_arr, truth_arr, estimate_arr, spread_arr,
        obs_arr, arm, ens_arr, max_ensemble_points,
    )
    atomic.write_bytes(path, data, what="recording", make_folder=False)


def _encode(
    application_id: str,
    recording_id: str,
    blueprint: rrb.Blueprint,
    t: np.ndarray,
    truth: np.ndarray,
    estimate: np.ndarray,
    spread: np.ndarray,
    observations: np.ndarray,
    arm: Arm,
    ensembles: np.ndarray | None,
    max_ensemble_points: int | None,
) -> bytes:
    """The whole ``.rrd`` (blueprint, data, footer) as bytes, from rerun's in-memory sink.

    Nothing here touches the disk, so nothing here can block on it (a rerun file sink that hits
    a full disk logs the error and then blocks forever in ``disconnect``).
    """
    rec = rr.RecordingStream(application_id, recording_id=recording_id, send_properties=False)
    try:
        rec.set_log_time_enabled(False)
        memory = rec.memory_recording()
        # Active too: sent after the recording's start, a default alone is not used (module doc).
        rec.send_blueprint(blueprint, make_active=True, make_default=True)
        rec.send_recording_name(recording_id)  # shown in the viewer's source list
        index = _time_index(t)
        _log_state(rec, index, truth, estimate, spread, observations)
        _log_errors(rec, index, truth, estimate, spread, observations)
        _log_arm(rec, index, arm, truth, estimate)
        if ensembles is not None:
            _log_ensemble(rec, index, arm, ensembles, max_ensemble_points)
            _log_phase(rec, index, truth, estimate, ensembles, max_ensemble_points)
        return memory.drain_as_bytes()  # a complete stream: header ... footer
    finally:
        rec.disconnect()


def _rerun_cli() -> str:
    """Path of the ``rerun`` executable that belongs to this interpreter's environment."""
    exe = Path(sys.executable).parent / ("rerun.exe" if os.name == "nt" else "rerun")
    if not exe.exists():
        raise RuntimeError(f"rerun CLI not found at {exe}")
    return str(exe)


def _run_cli(*args: str) -> subprocess.CompletedProcess[str]:
    """Run the rerun CLI with anonymous analytics switched off for that process."""
    env = {**os.environ, "RERUN_ANALYTICS": "0"}
    return subprocess.run(
        [_rerun_cli(), *args], capture_output=True, text=True, env=env, check=False
    )


def verify(path: str | os.PathLike[str]) -> None:
    """Run ``rerun rrd verify`` (footers checked) on ``path``; RuntimeError with output if bad."""
    proc = _run_cli("rrd", "verify", str(path))
    if proc.returncode != 0:
        raise RuntimeError(
            f"rerun rrd verify {path} failed (exit {proc.returncode}):\n{proc.stdout}{proc.stderr}"
        )


def compare(a: str | os.PathLike[str], b: str | os.PathLike[str]) -> None:
    """Run ``rerun rrd compare --unordered a b``; RuntimeError with its output if they differ.

    rerun compares the recording stores only (row/chunk ids, ``log_time`` and the blueprint are
    ignored); ``--unordered`` because chunk order is not part of rerun's data model.
    """
    proc = _run_cli("rrd", "compare", "--unordered", str(a), str(b))
    if proc.returncode != 0:
        raise RuntimeError(
            f"rerun rrd compare {a} {b} failed (exit {proc.returncode}):\n"
            f"{proc.stdout[-4000:]}{proc.stderr[-4000:]}"
        )


def entity_time_counts(path: str | os.PathLike[str]) -> dict[str, int]:
    """Distinct values of timeline ``t`` per entity of the file's recording store.

    Keys are entity paths without the leading slash (``"state/theta1/truth"``), as they were
    logged; static-only entities map to 0. Rerun-internal entities (``/__properties``) are left
    out. Returns a dict sorted by path.
    """
    times: dict[str, list[np.ndarray]] = {}
    for chunk in rr.chunk.RrdReader(str(path)).stream():
        entity = chunk.entity_path.lstrip("/")
        if entity.startswith("__"):
            continue
        values = times.setdefault(entity, [])
        if _TIMELINE in chunk.timeline_names:
            column = chunk.to_record_batch().column(_TIMELINE)
            values.append(column.cast("int64").to_numpy(zero_copy_only=False))
    return {
        entity: int(np.unique(np.concatenate(v)).size) if v else 0
        for entity, v in sorted(times.items())
    }
