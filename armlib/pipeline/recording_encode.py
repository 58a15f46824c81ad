"""Encoding a run's arrays into a Rerun stream: styles and the ``_log_*`` writers.

Part of :mod:`armlib.pipeline.recording` (whose ``_encode`` calls these in order; its module
docstring describes the entities and styling). Every time series is sent columnar with
``rec.send_columns``, nothing is logged once per time step, and nothing loops over ensemble
members; the loops run over states, joints and state-space pairs. Shapes: T steps, N members,
n links, states (T, 2n) in the state-name order of :mod:`armlib.pipeline.recording_spec`.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import rerun as rr

from armlib.arm import Arm
from armlib.chain import Chain
from armlib.pipeline.recording_spec import (
    JOINTS_ENTITY,
    joint_labels,
    joint_strips,
    phase_pairs,
)

__all__ = [
    "DISPLAY_FLIP",
    "TIMELINE",
    "log_arm",
    "log_ensemble",
    "log_errors",
    "log_joints",
    "log_phase",
    "log_state",
    "time_index",
]

TIMELINE = "t"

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
# 2D draw order (higher on top): hand paths, then the truth arm, the thinner estimate arm inside
# it, the chain's joint markers, and the ensemble's hands above all.
_DRAW_ORDER = {"hand_path": 10.0, "truth": 20.0, "estimate": 21.0, "joints": 22.0,
               "ensemble": 30.0}


def time_index(t: np.ndarray) -> list[rr.TimeColumn]:
    """The ``t`` timeline for ``send_columns``: (T,) seconds rounded to whole nanoseconds."""
    # rerun's own float -> ns conversion truncates (0.3 s -> 299999999 ns); round instead.
    ns = np.round(t * 1e9).astype(np.int64).astype("timedelta64[ns]")
    return [rr.TimeColumn(TIMELINE, duration=ns)]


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


def _send_points(
    rec: rr.RecordingStream, path: str, index: list[rr.TimeColumn], positions: np.ndarray
) -> None:
    """Points2D, columnar: positions (T, K, 2) are K points at each of the T steps."""
    n_steps, per_step = positions.shape[:2]
    columns = rr.Points2D.columns(positions=positions.reshape(-1, 2)).partition(
        np.full(n_steps, per_step, dtype=np.int64)
    )
    rec.send_columns(path, indexes=index, columns=columns)


def log_state(
    rec: rr.RecordingStream,
    index: list[rr.TimeColumn],
    names: Sequence[str],
    truth: np.ndarray,
    estimate: np.ndarray,
    spread: np.ndarray,
    observations: np.ndarray,
) -> None:
    """The ``state/*`` scalar series. truth, estimate, spread: (T, 2n); observations: (T, n)."""
    for i, name in enumerate(names):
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


def log_errors(
    rec: rr.RecordingStream,
    index: list[rr.TimeColumn],
    names: Sequence[str],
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
    truth, estimate, spread: (T, 2n); observations: (T, n).
    """
    for i, name in enumerate(names):
        base = f"error/{name}"
        _send_series(rec, f"{base}/error", index, estimate[:, i] - truth[:, i], _ERROR, 2.0,
                     "estimate − truth")
        _send_series(rec, f"{base}/plus_2sd", index, 2.0 * spread[:, i], _BAND_2SD, 1.5, "+2sd")
        _send_series(rec, f"{base}/minus_2sd", index, -2.0 * spread[:, i], _BAND_2SD, 1.5,
                     "-2sd")
    for i, name in enumerate(names[: observations.shape[1]]):
        _send_series(rec, f"residual/{name}", index, observations[:, i] - estimate[:, i],
                     _RESIDUAL, 1.5, "measured − estimated")


def log_phase(
    rec: rr.RecordingStream,
    index: list[rr.TimeColumn],
    names: Sequence[str],
    truth: np.ndarray,
    estimate: np.ndarray,
    ensembles: np.ndarray,
    max_points: int | None,
) -> None:
    """``phase/<pair>/{members,truth,estimate}``: the ensemble in (theta_j, omega_j) at each step.

    Centred on the estimate and in the states' own units (rad, rad/s): members - estimate as a
    cloud, truth - estimate as one large black marker, the estimate itself a static orange
    marker at the origin. truth, estimate: (T, 2n); ensembles: (T, N, 2n).
    """
    members = ensembles if max_points is None else ensembles[:, :max_points]
    for pair, (ix, iy) in phase_pairs(names).items():
        base = f"phase/{pair}"
        cols = [ix, iy]
        rec.log(
            f"{base}/members",
            rr.Points2D.from_fields(colors=[_ENSEMBLE], radii=[rr.Radius.ui_points(2.5)],
                                    draw_order=30.0),
            static=True,
        )
        _send_points(rec, f"{base}/members", index,
                     members[..., cols] - estimate[:, None, cols])  # (T, N, 2)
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


def log_arm(
    rec: rr.RecordingStream,
    index: list[rr.TimeColumn],
    arm: Arm | Chain,
    truth: np.ndarray,
    estimate: np.ndarray,
) -> None:
    """``arm/truth``, ``arm/estimate`` (one strip of n + 1 points per step, shoulder to hand)
    and the static hand paths; for a Chain also the labelled joints of the truth arm
    (:func:`log_joints`). truth, estimate: (T, 2n).

    Each gets the static display flip (:func:`_log_display_flip`); the positions stay y-up.
    """
    n = truth.shape[1] // 2
    for leaf, state, colour, radius in (
        ("truth", truth, _TRUTH, 0.008),
        ("estimate", estimate, _ESTIMATE, 0.003),
    ):
        strips = joint_strips(arm, state[:, :n])  # (T, n + 1, 2)
        path = f"arm/{leaf}"
        rec.log(
            path,
            rr.LineStrips2D.from_fields(
                colors=[colour], radii=[radius], draw_order=_DRAW_ORDER[leaf]
            ),
            static=True,
        )
        _log_display_flip(rec, path)
        # A (T, n + 1, 2) array is T strips of n + 1 points: the default partition is one strip
        # a row.
        rec.send_columns(path, indexes=index, columns=rr.LineStrips2D.columns(strips=strips))
        hand_path = f"arm/hand_path/{leaf}"
        rec.log(
            hand_path,
            rr.LineStrips2D(
                [strips[:, -1, :]],
                colors=[colour],
                radii=[rr.Radius.ui_points(1.0)],  # 1 screen point at any zoom
                labels=[f"hand path {leaf}"],
                show_labels=False,  # the label sits on the hand otherwise; shown on hover
                draw_order=_DRAW_ORDER["hand_path"] + (leaf == "estimate"),
            ),
            static=True,
        )
        _log_display_flip(rec, hand_path)
        if leaf == "truth" and isinstance(arm, Chain):
            log_joints(rec, index, strips)


def log_joints(rec: rr.RecordingStream, index: list[rr.TimeColumn], strips: np.ndarray) -> None:
    """:data:`JOINTS_ENTITY`: the truth arm's n + 1 joints as points labelled "shoulder",
    "joint 2", ..., "hand" (static labels, positions per step). strips: (T, n + 1, 2) m."""
    rec.log(
        JOINTS_ENTITY,
        rr.Points2D.from_fields(
            colors=[_TRUTH],
            radii=[rr.Radius.ui_points(3.0)],
            labels=list(joint_labels(strips.shape[1] - 1)),
            draw_order=_DRAW_ORDER["joints"],
        ),
        static=True,
    )
    _log_display_flip(rec, JOINTS_ENTITY)
    _send_points(rec, JOINTS_ENTITY, index, strips)


def log_ensemble(
    rec: rr.RecordingStream,
    index: list[rr.TimeColumn],
    arm: Arm | Chain,
    ensembles: np.ndarray,
    max_points: int | None,
) -> None:
    """``arm/ensemble``: hand position of each member. ensembles: (T, N, 2n)."""
    members = ensembles if max_points is None else ensembles[:, :max_points]
    n = members.shape[-1] // 2
    hand = joint_strips(arm, members[..., :n])[..., -1, :]  # (T, N, 2)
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
    _send_points(rec, path, index, hand)
