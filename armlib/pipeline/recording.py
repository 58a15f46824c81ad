"""Write a filter run to a Rerun recording (``.rrd``, rerun-sdk 0.41) and read its summary back.

The arm is the paper's two-link :class:`armlib.arm.Arm` or an n-link :class:`armlib.chain.Chain`
(n = 1 .. 20). Its 2n states are named as in armlib.chain: theta1..thetan, omega1..omegan; the
n angles are measured. Below, <state> is each of the 2n names, <angle> each theta_j and <pair>
each "theta{j}_omega{j}", j = 1 .. n. Entities written by :func:`write_recording` (timeline
``t``, a duration in seconds):

    error/<state>/error               Scalars, estimate - truth, T rows each
    error/<state>/plus_2sd            Scalars, +2 spread ("+2sd"), T rows each
    error/<state>/minus_2sd           Scalars, -2 spread ("-2sd"), T rows each
    residual/<angle>                  Scalars, measured - estimated angle z_k - H x_k (rad), T rows
    state/<angle>/{truth,estimate,upper,lower,measurement}   Scalars, T rows each
    state/<omega_j>/{truth,estimate,upper,lower}             Scalars, T rows each
    arm/truth, arm/estimate           LineStrips2D shoulder, joint 2, ..., joint n, hand (m):
                                      one strip of n + 1 points per step
    arm/joints                        (a Chain only) Points2D, the truth arm's n + 1 joints per
                                      step, labelled "shoulder", "joint 2", ..., "hand"
    arm/ensemble                      Points2D, the ensemble members' hands (m), N points per step
    arm/hand_path/truth, arm/hand_path/estimate     static LineStrips2D, the whole hand path
    phase/<pair>/members              Points2D, members - estimate, N per step
    phase/<pair>/truth                Points2D, truth - estimate, 1 per step
    phase/<pair>/estimate             static Points2D at the origin

For the two-link Arm that is theta1, theta2, omega1, omega2, the pairs theta1_omega1 and
theta2_omega2 (:data:`PHASE_PAIRS`), shoulder-elbow-hand strips and no ``arm/joints``: the
recording of the paper's arm is the one this module always wrote. Joint naming
(:func:`joint_labels`): joint 1 at the origin is the "shoulder", joint j the one theta_j turns
("joint j"), the end of link n the "hand". ``arm/joints`` is a sibling of ``arm/truth``, not
its child, so that it gets the display flip once.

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

Layout (:func:`default_blueprint`): tab "errors" first, with the omega_j error views on top, the
n state-space scatters and the arm below, the angle errors and residuals at the bottom; tab
"states" holds the arm beside the plain state plots. A row of more than
:data:`armlib.pipeline.recording_layout.MAX_ROW` views is a grid.

Modules: this one checks the inputs, writes the file (:func:`write_recording`) and re-exports
the rest: ``recording_spec`` (state names, phase pairs, entity names and the arm's geometry for
an Arm or a Chain), ``recording_layout`` (view bounds, the blueprint), ``recording_encode`` (the
arrays into a rerun stream) and ``recording_cli`` (verify, compare, entity_time_counts).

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

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from armlib.arm import Arm
from armlib.chain import Chain
from armlib.pipeline import atomic
from armlib.pipeline.recording_cli import compare, entity_time_counts, verify
from armlib.pipeline.recording_encode import DISPLAY_FLIP
from armlib.pipeline.recording_encode import log_arm as _log_arm
from armlib.pipeline.recording_encode import log_ensemble as _log_ensemble
from armlib.pipeline.recording_encode import log_errors as _log_errors
from armlib.pipeline.recording_encode import log_phase as _log_phase
from armlib.pipeline.recording_encode import log_state as _log_state
from armlib.pipeline.recording_encode import time_index as _time_index
from armlib.pipeline.recording_layout import (
    PHASE_HALF_WIDTH_SD,
    default_blueprint,
    error_bounds,
    phase_bounds,
)
from armlib.pipeline.recording_spec import (
    ARM_ENTITIES,
    JOINTS_ENTITY,
    MAX_RECORDED_LINKS,
    PHASE_ENTITIES,
    PHASE_PAIRS,
    STATE_NAMES,
    arm_entities,
    arm_links,
    joint_labels,
    phase_entities,
    phase_pairs,
    state_names,
)

__all__ = [
    "ARM_ENTITIES",
    "DISPLAY_FLIP",
    "JOINTS_ENTITY",
    "MAX_RECORDED_LINKS",
    "PHASE_ENTITIES",
    "PHASE_HALF_WIDTH_SD",
    "PHASE_PAIRS",
    "STATE_NAMES",
    "arm_entities",
    "compare",
    "default_blueprint",
    "entity_time_counts",
    "error_bounds",
    "joint_labels",
    "phase_bounds",
    "phase_entities",
    "phase_pairs",
    "state_names",
    "verify",
    "write_recording",
]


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


def write_recording(
    path: str | os.PathLike[str],
    *,
    t: np.ndarray,
    truth: np.ndarray,
    estimate: np.ndarray,
    spread: np.ndarray,
    observations: np.ndarray,
    arm: Arm | Chain,
    ensembles: np.ndarray | None = None,
    application_id: str = "armlib",
    recording_id: str = "run",
    max_ensemble_points: int | None = None,
) -> None:
    """Write one filter run of an n-link arm to the Rerun file ``path``, atomically.

    ``arm``: the two-link :class:`~armlib.arm.Arm` (n = 2) or a :class:`~armlib.chain.Chain` of
    n = 1 .. :data:`MAX_RECORDED_LINKS` links. t: (T,) s; truth, estimate, spread: (T, 2n) for
    [theta1..thetan, omega1..omegan] (rad, rad/s; spread is the ensemble standard deviation);
    observations: (T, n) measured theta1..thetan (rad); ensembles: optional (T, N, 2n) members
    after each analysis, of which only the first ``max_ensemble_points`` are logged if that is
    given. A wrong shape is a ValueError naming the argument, the expected and the actual shape.
    The file is written to a temporary file in the same directory and moved onto ``path`` only
    once complete (footer included), so an exception leaves an existing ``path`` untouched and
    removes the temporary file.
    """
    n_links = arm_links(arm)
    width = 2 * n_links
    t_arr = _as_array("t", t, (None,))
    n = t_arr.shape[0]
    if n == 0:
        raise ValueError("t must hold at least one time step")
    if np.any(np.diff(t_arr) <= 0):
        raise ValueError("t must be strictly increasing")
    truth_arr = _as_array("truth", truth, (n, width))
    estimate_arr = _as_array("estimate", estimate, (n, width))
    spread_arr = _as_array("spread", spread, (n, width))
    if np.any(spread_arr < 0):
        raise ValueError("spread must be non-negative (it is a standard deviation)")
    obs_arr = _as_array("observations", observations, (n, n_links))
    ens_arr = None if ensembles is None else _as_array("ensembles", ensembles, (n, None, width))
    if max_ensemble_points is not None and max_ensemble_points < 1:
        raise ValueError(f"max_ensemble_points must be >= 1, got {max_ensemble_points}")

    names = state_names(arm)
    blueprint = default_blueprint(
        arm,
        namespace=f"{application_id}/{recording_id}",
        phase_half_widths=None if ens_arr is None else phase_bounds(spread_arr, names=names),
        error_half_heights=error_bounds(truth_arr, estimate_arr, spread_arr, names=names),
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
    arm: Arm | Chain,
    ensembles: np.ndarray | None,
    max_ensemble_points: int | None,
) -> bytes:
    """The whole ``.rrd`` (blueprint, data, footer) as bytes, from rerun's in-memory sink.

    Arrays as checked by :func:`write_recording`: t (T,), truth/estimate/spread (T, 2n),
    observations (T, n), ensembles (T, N, 2n) or None. Nothing here touches the disk, so nothing
    here can block on it (a rerun file sink that hits a full disk logs the error and then
    blocks forever in ``disconnect``).
    """
    names = state_names(arm)
    rec = rr.RecordingStream(application_id, recording_id=recording_id, send_properties=False)
    try:
        rec.set_log_time_enabled(False)
        memory = rec.memory_recording()
        # Active too: sent after the recording's start, a default alone is not used (module doc).
        rec.send_blueprint(blueprint, make_active=True, make_default=True)
        rec.send_recording_name(recording_id)  # shown in the viewer's source list
        index = _time_index(t)
        _log_state(rec, index, names, truth, estimate, spread, observations)
        _log_errors(rec, index, names, truth, estimate, spread, observations)
        _log_arm(rec, index, arm, truth, estimate)
        if ensembles is not None:
            _log_ensemble(rec, index, arm, ensembles, max_ensemble_points)
            _log_phase(rec, index, names, truth, estimate, ensembles, max_ensemble_points)
        return memory.drain_as_bytes()  # a complete stream: header ... footer
    finally:
        rec.disconnect()
