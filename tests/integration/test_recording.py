"""Tests of armlib.recording: entities, time points, file integrity, reproducibility, atomicity,
and that disk errors (full, read-only, missing) raise at once instead of hanging."""

from __future__ import annotations

import errno
import io
import os
import shutil
import subprocess
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np
import pyarrow as pa
import pytest
from helpers import blueprint_rows

rr = pytest.importorskip("rerun")

from armlib.arm import Arm  # noqa: E402
from armlib.kinematics import forward  # noqa: E402
from armlib.pipeline import atomic, recording  # noqa: E402

T, N = 50, 7
ARM = Arm(m1=1.4, m2=1.0, L1=0.30, L2=0.33, Lg1=0.11, Lg2=0.16, I1=0.00806, I2=0.0194)

SCALAR_ENTITIES = [
    f"state/{name}/{leaf}"
    for name in ("theta1", "theta2", "omega1", "omega2")
    for leaf in ("truth", "estimate", "upper", "lower")
] + ["state/theta1/measurement", "state/theta2/measurement"]
ERROR_ENTITIES = [
    f"error/{name}/{leaf}"
    for name in ("theta1", "theta2", "omega1", "omega2")
    for leaf in ("error", "plus_2sd", "minus_2sd")
] + ["residual/theta1", "residual/theta2"]
PHASE_TIMED = [f"phase/{p}/{leaf}" for p in ("theta1_omega1", "theta2_omega2")
               for leaf in ("members", "truth")]
TIMED_ENTITIES = [*SCALAR_ENTITIES, *ERROR_ENTITIES, "arm/truth", "arm/estimate",
                  "arm/ensemble", *PHASE_TIMED]
STATIC_ENTITIES = ["arm/hand_path/truth", "arm/hand_path/estimate",
                   "phase/theta1_omega1/estimate", "phase/theta2_omega2/estimate"]


def synthetic_run(n_steps: int = T, n_members: int = N, seed: int = 0) -> dict[str, np.ndarray]:
    """A smooth truth, a noisy ensemble around it, its mean/sd and noisy angle measurements."""
    rng = np.random.default_rng(seed)
    t = np.arange(n_steps) * 0.01
    truth = np.stack(
        [0.5 * np.sin(t), 1.0 + 0.3 * np.cos(t), 0.5 * np.cos(t), -0.3 * np.sin(t)], axis=-1
    )
    ensembles = truth[:, None, :] + 0.05 * rng.standard_normal((n_steps, n_members, 4))
    return {
        "t": t,
        "truth": truth,
        "estimate": ensembles.mean(axis=1),
        "spread": ensembles.std(axis=1, ddof=1),
        "observations": truth[:, :2] + 0.02 * rng.standard_normal((n_steps, 2)),
        "ensembles": ensembles,
    }


def _recording_chunks(path: Path) -> list:
    return list(rr.chunk.RrdReader(str(path)).stream())


def _component(path: Path, entity: str, component: str) -> list[pa.ListArray]:
    """Every temporal column ``component`` of ``entity``, sorted by time."""
    parts = []
    for chunk in _recording_chunks(path):
        if chunk.entity_path == "/" + entity and not chunk.is_static:
            batch = chunk.to_record_batch()
            if component in batch.schema.names:
                times = batch.column("t").cast("int64").to_numpy()
                parts.append((times, batch.column(component)))
    assert parts, f"no {component} on {entity}"
    return parts


def _values(path: Path, entity: str) -> np.ndarray:
    """The scalar series of ``entity`` (T,), in time order."""
    times, values = [], []
    for tt, col in _component(path, entity, "Scalars:scalars"):
        times.append(tt)
        values.append(col.flatten().to_numpy())
    order = np.argsort(np.concatenate(times))
    return np.concatenate(values)[order]


@pytest.fixture(scope="module")
def run() -> dict[str, np.ndarray]:
    return synthetic_run()


@pytest.fixture(scope="module")
def rrd(tmp_path_factory: pytest.TempPathFactory, run: dict[str, np.ndarray]) -> Path:
    path = tmp_path_factory.mktemp("rec") / "run.rrd"
    recording.write_recording(path, arm=ARM, **run)
    return path


def test_file_verifies_and_no_temp_left(rrd: Path) -> None:
    recording.verify(rrd)
    assert sorted(p.name for p in rrd.parent.iterdir()) == ["run.rrd"]


def test_entities_and_time_points(rrd: Path) -> None:
    counts = recording.entity_time_counts(rrd)
    assert set(counts) == set(TIMED_ENTITIES) | set(STATIC_ENTITIES)
    for entity in TIMED_ENTITIES:
        assert counts[entity] == T, entity
    for entity in STATIC_ENTITIES:
        assert counts[entity] == 0, entity


def test_values_round_trip(rrd: Path, run: dict[str, np.ndarray]) -> None:
    est, sd = run["estimate"], run["spread"]
    for i, name in enumerate(("theta1", "theta2", "omega1", "omega2")):
        np.testing.assert_allclose(_values(rrd, f"state/{name}/truth"), run["truth"][:, i])
        np.testing.assert_allclose(_values(rrd, f"state/{name}/upper"), est[:, i] + sd[:, i])
        np.testing.assert_allclose(_values(rrd, f"state/{name}/lower"), est[:, i] - sd[:, i])
        error = _values(rrd, f"error/{name}/error")
        np.testing.assert_allclose(error, est[:, i] - run["truth"][:, i])
        np.testing.assert_allclose(_values(rrd, f"error/{name}/plus_2sd"), 2 * sd[:, i])
        np.testing.assert_allclose(_values(rrd, f"error/{name}/minus_2sd"), -2 * sd[:, i])
    for i, name in enumerate(("theta1", "theta2")):
        measured = _values(rrd, f"state/{name}/measurement")
        np.testing.assert_allclose(measured, run["observations"][:, i])
        residual = _values(rrd, f"residual/{name}")
        np.testing.assert_allclose(residual, run["observations"][:, i] - est[:, i])
    # Arm strips: shoulder, elbow, hand for each step (float32 in the file).
    _, hand = forward(ARM, run["truth"][:, :2])
    parts = _component(rrd, "arm/truth", "LineStrips2D:strips")
    order = np.argsort(np.concatenate([tt for tt, _ in parts]))
    points = np.concatenate(
        [c.flatten().flatten().flatten().to_numpy().reshape(-1, 3, 2) for _, c in parts]
    )[order]
    assert points.shape == (T, 3, 2)
    np.testing.assert_allclose(points[:, 0], 0.0)
    np.testing.assert_allclose(points[:, 2], hand, atol=1e-6)


def _ensemble_point_counts(path: Path, entity: str = "arm/ensemble") -> np.ndarray:
    lengths = [
        col.value_lengths().to_numpy()
        for _, col in _component(path, entity, "Points2D:positions")
    ]
    return np.concatenate(lengths)


def _points(path: Path, entity: str) -> np.ndarray:
    """All Points2D positions of ``entity`` in time order: (T, n, 2)."""
    parts = _component(path, entity, "Points2D:positions")
    order = np.argsort(np.concatenate([tt for tt, _ in parts]))
    per_row = [np.asarray(row, dtype=float) for _, col in parts for row in col.to_pylist()]
    return np.stack(per_row)[order]


def test_ensemble_points(rrd: Path, tmp_path: Path, run: dict[str, np.ndarray]) -> None:
    for entity in ("arm/ensemble", "phase/theta1_omega1/members", "phase/theta2_omega2/members"):
        per_step = _ensemble_point_counts(rrd, entity)
        assert per_step.shape == (T,) and per_step.sum() == T * N, entity
    capped = tmp_path / "capped.rrd"
    recording.write_recording(capped, arm=ARM, max_ensemble_points=3, **run)
    assert _ensemble_point_counts(capped).sum() == T * 3
    assert _ensemble_point_counts(capped, "phase/theta2_omega2/members").sum() == T * 3
    without = tmp_path / "without.rrd"
    run_without = {k: v for k, v in run.items() if k != "ensembles"}
    recording.write_recording(without, arm=ARM, **run_without)
    counts = recording.entity_time_counts(without)
    assert "arm/ensemble" not in counts
    assert not [e for e in counts if e.startswith("phase/")]
    assert "error/omega1/error" in counts  # the error views need no ensemble
    blueprint = "\n".join(blueprint_rows(without))
    assert "phase/" not in blueprint


def test_phase_scatter_centred_in_own_units(rrd: Path, run: dict[str, np.ndarray]) -> None:
    est, truth, ens = run["estimate"], run["truth"], run["ensembles"]
    for pair, (ix, iy) in recording.PHASE_PAIRS.items():
        members = _points(rrd, f"phase/{pair}/members")  # (T, N, 2)
        np.testing.assert_allclose(members, ens[..., [ix, iy]] - est[:, None, [ix, iy]],
                                   atol=1e-6)
        marker = _points(rrd, f"phase/{pair}/truth")  # (T, 1, 2)
        np.testing.assert_allclose(marker[:, 0], truth[:, [ix, iy]] - est[:, [ix, iy]],
                                   atol=1e-6)
    assert recording.PHASE_PAIRS == {"theta1_omega1": (0, 2), "theta2_omega2": (1, 3)}
    bounds = recording.phase_bounds(run["spread"])
    median = np.median(run["spread"], axis=0)
    k = recording.PHASE_HALF_WIDTH_SD
    assert bounds["theta1_omega1"] == pytest.approx((k * median[0], k * median[2]))
    assert recording.phase_bounds(np.zeros((3, 4)))["theta2_omega2"] == (k, k)




def test_blueprint_layout(rrd: Path) -> None:
    rows = "\n".join(blueprint_rows(rrd))
    assert "'ViewBlueprint:class_identifier': ['2D']" in rows
    assert rows.count("'ViewBlueprint:space_origin': ['arm']") == 2  # one per tab
    for name in ("omega1", "omega2", "theta1", "theta2"):
        assert f"'ViewBlueprint:space_origin': ['state/{name}']" in rows
        assert f"'ViewBlueprint:space_origin': ['error/{name}']" in rows
    for origin in ("residual/theta1", "residual/theta2", "phase/theta1_omega1",
                   "phase/theta2_omega2"):
        assert f"'ViewBlueprint:space_origin': ['{origin}']" in rows
    # The root is a Tabs container of "errors" (the active, first tab) and "states".
    reader = rr.chunk.RrdReader(str(rrd))
    (store,) = reader.blueprints()
    containers = {}
    for chunk in reader.stream(store=store):
        if chunk.entity_path.startswith("/container/"):
            batch = chunk.to_record_batch()
            keep = [n for n in batch.schema.names if n.startswith("ContainerBlueprint:")]
            containers[chunk.entity_path.lstrip("/")] = batch.select(keep).to_pylist()[0]
    (root,) = [c for c in containers.values() if c.get("ContainerBlueprint:active_tab")]
    names = [containers[p].get("ContainerBlueprint:display_name")
             for p in root["ContainerBlueprint:contents"]]
    assert names == [["errors"], ["states"]]
    assert root["ContainerBlueprint:active_tab"] == root["ContainerBlueprint:contents"][:1]


def test_same_inputs_same_content(rrd: Path, tmp_path: Path, run: dict[str, np.ndarray]) -> None:
    again = tmp_path / "again.rrd"
    recording.write_recording(again, arm=ARM, **run)
    if again.read_bytes() != rrd.read_bytes():
        # rerun 0.41 stamps time-based random row/chunk ids (see the module docstring): the
        # recording store must still compare equal, and the blueprint equal up to log_time.
        recording.compare(rrd, again)
        assert blueprint_rows(rrd) == blueprint_rows(again)
    other = synthetic_run(seed=1)
    different = tmp_path / "different.rrd"
    recording.write_recording(different, arm=ARM, **other)
    with pytest.raises(RuntimeError, match="compare"):
        recording.compare(rrd, different)


def _bytes_of(write: Callable[[io.BytesIO], object]) -> bytes:
    """What the atomic writer's ``write`` callback writes."""
    buf = io.BytesIO()
    write(buf)
    return buf.getvalue()


def test_failure_mid_write_leaves_old_file(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, run: dict[str, np.ndarray]
) -> None:
    path = tmp_path / "run.rrd"
    path.write_bytes(b"previous contents")
    seen: list[str] = []

    def half_then_boom(tmp: Path, write: Callable[[io.BytesIO], object]) -> None:
        data = _bytes_of(write)
        tmp.write_bytes(data[: len(data) // 2])
        seen.extend(p.name for p in tmp_path.iterdir() if p.name.endswith(".tmp"))
        raise OSError("disk on fire")

    monkeypatch.setattr(atomic, "_fill", half_then_boom)
    with pytest.raises(OSError, match="disk on fire"):
        recording.write_recording(path, arm=ARM, **run)
    assert len(seen) == 1 and seen[0].startswith(".run.rrd.")  # the temp file did exist
    assert path.read_bytes() == b"previous contents"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.rrd"]


def test_failure_while_encoding_writes_nothing(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, run: dict[str, np.ndarray]
) -> None:
    def boom(*args: object, **kwargs: object) -> None:
        raise RuntimeError("encoder broke")

    monkeypatch.setattr(recording, "_log_arm", boom)
    with pytest.raises(RuntimeError, match="encoder broke"):
        recording.write_recording(tmp_path / "run.rrd", arm=ARM, **run)
    assert list(tmp_path.iterdir()) == []


def _within(seconds: float, call: Callable[[], object]) -> BaseException | None:
    """Run ``call`` in a daemon thread; the exception it raised, None if it returned. Fails the
    test (instead of hanging it) if the call has not finished after ``seconds``."""
    outcome: list[BaseException | None] = []

    def target() -> None:
        try:
            call()
        except BaseException as exc:  # noqa: BLE001 - handed back to the test
            outcome.append(exc)
        else:
            outcome.append(None)

    worker = threading.Thread(target=target, daemon=True)
    started = time.monotonic()
    worker.start()
    worker.join(seconds)
    if worker.is_alive():
        pytest.fail(f"write_recording still running after {seconds} s (hung)")
    assert time.monotonic() - started < seconds
    return outcome[0]


def _assert_enospc(exc: BaseException | None, path: Path) -> None:
    assert isinstance(exc, OSError), exc
    assert exc.errno == errno.ENOSPC
    message = str(exc)
    assert "\n" not in message and "No space left on device" in message
    assert str(path) in message


def test_injected_enospc_raises_at_once(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, run: dict[str, np.ndarray]
) -> None:
    path = tmp_path / "run.rrd"

    def full(tmp: Path, write: Callable[[io.BytesIO], object]) -> None:
        tmp.write_bytes(_bytes_of(write)[:100])  # some bytes made it, then the disk was full
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(atomic, "_fill", full)
    exc = _within(10.0, lambda: recording.write_recording(path, arm=ARM, **run))
    _assert_enospc(exc, path)
    assert list(tmp_path.iterdir()) == []


def test_too_little_free_space_checked_before_writing(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, run: dict[str, np.ndarray]
) -> None:
    path = tmp_path / "run.rrd"
    monkeypatch.setattr(atomic.shutil, "disk_usage",
                        lambda _: shutil._ntuple_diskusage(10**6, 10**6 - 1000, 1000))
    exc = _within(10.0, lambda: recording.write_recording(path, arm=ARM, **run))
    _assert_enospc(exc, path)
    assert "bytes needed, 1000 free" in str(exc)
    assert list(tmp_path.iterdir()) == []


def test_missing_directory_raises_naming_the_path(
    tmp_path: Path, run: dict[str, np.ndarray]
) -> None:
    path = tmp_path / "no" / "such" / "dir" / "run.rrd"
    exc = _within(10.0, lambda: recording.write_recording(path, arm=ARM, **run))
    assert isinstance(exc, OSError) and exc.errno == errno.ENOENT
    assert str(path) in str(exc)


@pytest.fixture
def small_tmpfs(tmp_path: Path) -> Iterator[Callable[[str], Path]]:
    """Mount small tmpfs file systems (``mount -o OPTIONS``) under ``tmp_path``; root only,
    skipped where mount is not permitted; every one is unmounted at teardown."""
    mounted: list[Path] = []

    def mount(options: str = "size=200k") -> Path:
        where = tmp_path / f"tmpfs{len(mounted)}"
        where.mkdir()
        opts = options
        try:
            proc = subprocess.run(["mount", "-t", "tmpfs", "-o", opts, "tmpfs", str(where)],
                                  capture_output=True, text=True, timeout=10, check=False)
        except (OSError, subprocess.TimeoutExpired) as exc:
            pytest.skip(f"cannot mount a tmpfs: {exc}")
        if proc.returncode != 0:
            pytest.skip(f"cannot mount a tmpfs: {proc.stderr.strip()}")
        mounted.append(where)
        return where

    try:
        yield mount
    finally:
        for where in reversed(mounted):
            subprocess.run(["umount", str(where)], capture_output=True, timeout=30, check=False)


def test_full_tmpfs_raises_at_once_and_leaves_nothing(
    small_tmpfs: Callable[[str], Path], monkeypatch: pytest.MonkeyPatch,
    run: dict[str, np.ndarray],
) -> None:
    disk = small_tmpfs("size=200k")
    path = disk / "run.rrd"
    # The free-space check refuses up front ...
    exc = _within(10.0, lambda: recording.write_recording(path, arm=ARM, **run))
    _assert_enospc(exc, path)
    assert list(disk.iterdir()) == []
    # ... and with the check fooled, the real write hits the full disk and still raises at once.
    monkeypatch.setattr(atomic.shutil, "disk_usage",
                        lambda _: shutil._ntuple_diskusage(2**40, 0, 2**40))
    exc = _within(10.0, lambda: recording.write_recording(path, arm=ARM, **run))
    _assert_enospc(exc, path)
    assert list(disk.iterdir()) == []


def test_read_only_tmpfs_raises_at_once(
    small_tmpfs: Callable[[str], Path], run: dict[str, np.ndarray]
) -> None:
    disk = small_tmpfs("size=4m,ro")
    path = disk / "run.rrd"
    exc = _within(10.0, lambda: recording.write_recording(path, arm=ARM, **run))
    assert isinstance(exc, OSError) and exc.errno == errno.EROFS, exc
    assert str(path) in str(exc) and "\n" not in str(exc)
    assert list(disk.iterdir()) == []


def test_bad_inputs_rejected_without_files(tmp_path: Path, run: dict[str, np.ndarray]) -> None:
    path = tmp_path / "bad.rrd"
    bad_shape = {**run, "truth": run["truth"][:, :3]}
    with pytest.raises(ValueError, match="truth"):
        recording.write_recording(path, arm=ARM, **bad_shape)
    with pytest.raises(ValueError, match="increasing"):
        recording.write_recording(path, arm=ARM, **{**run, "t": run["t"][::-1]})
    assert list(tmp_path.iterdir()) == []


def test_verify_rejects_truncated_file(rrd: Path, tmp_path: Path) -> None:
    data = rrd.read_bytes()
    broken = tmp_path / "broken.rrd"
    broken.write_bytes(data[: len(data) // 2])
    with pytest.raises(RuntimeError, match="verify"):
        recording.verify(broken)


def _static_rows(path: Path, entity: str) -> dict[str, list]:
    """All static components of ``entity`` (merged over its static chunks), as Python lists."""
    rows: dict[str, list] = {}
    for chunk in _recording_chunks(path):
        if chunk.entity_path == "/" + entity and chunk.is_static:
            for name, values in chunk.to_record_batch().to_pydict().items():
                if name != "rerun.controls.RowId":
                    rows[name] = values[0]
    return rows


def test_arm_display_flip_keeps_data_y_up(rrd: Path, tmp_path: Path) -> None:
    # Rerun's 2D view draws +y down: every arm entity carries a static y-mirror for display ...
    assert set(recording.ARM_ENTITIES) == {e for e in TIMED_ENTITIES + STATIC_ENTITIES
                                           if e.startswith("arm/")}
    assert set(recording.PHASE_ENTITIES) == {e for e in TIMED_ENTITIES + STATIC_ENTITIES
                                             if e.startswith("phase/")}
    for entity in recording.ARM_ENTITIES + recording.PHASE_ENTITIES:
        assert _static_rows(rrd, entity)["Transform3D:scale"] == [[1.0, -1.0, 1.0]], entity
    for entity in SCALAR_ENTITIES + ERROR_ENTITIES:
        assert "Transform3D:scale" not in _static_rows(rrd, entity), entity
    # ... while the logged positions stay y-up: the elbow of theta = (45 deg, 90 deg) is above
    # the shoulder and the hand at about (-0.02, 0.45) m for this arm.
    start = np.array([[np.pi / 4, np.pi / 2, 0.0, 0.0]] * 2)
    path = tmp_path / "start.rrd"
    recording.write_recording(
        path, t=np.array([0.0, 0.01]), truth=start, estimate=start, spread=np.zeros((2, 4)),
        observations=start[:, :2], arm=ARM,
    )
    (_, strips), *_ = _component(path, "arm/truth", "LineStrips2D:strips")
    points = strips.flatten().flatten().flatten().to_numpy().reshape(-1, 3, 2)
    np.testing.assert_allclose(points[0, 0], [0.0, 0.0])
    assert points[0, 1, 1] > 0.2
    np.testing.assert_allclose(points[0, 2], [-0.0212, 0.4455], atol=1e-3)


def test_arm_styling_draw_order_and_labels(rrd: Path) -> None:
    order = {e: _static_rows(rrd, e)[f"{kind}:draw_order"][0]
             for e, kind in [("arm/hand_path/truth", "LineStrips2D"),
                             ("arm/truth", "LineStrips2D"), ("arm/estimate", "LineStrips2D"),
                             ("arm/ensemble", "Points2D")]}
    # hand paths below the arms, the thinner estimate arm on top of the truth, ensemble on top
    assert order["arm/hand_path/truth"] < order["arm/truth"] < order["arm/estimate"]
    assert order["arm/estimate"] < order["arm/ensemble"]
    truth, estimate = _static_rows(rrd, "arm/truth"), _static_rows(rrd, "arm/estimate")
    assert truth["LineStrips2D:radii"][0] > estimate["LineStrips2D:radii"][0]
    assert _static_rows(rrd, "arm/ensemble")["Points2D:radii"][0] < 0  # screen points
    phase = {leaf: _static_rows(rrd, f"phase/theta1_omega1/{leaf}")["Points2D:radii"][0]
             for leaf in ("members", "truth", "estimate")}
    assert phase["truth"] < phase["estimate"] < phase["members"] < 0  # the truth marker largest
    for leaf in ("truth", "estimate"):
        hand_path = _static_rows(rrd, f"arm/hand_path/{leaf}")
        assert hand_path["LineStrips2D:labels"] == [f"hand path {leaf}"]
        assert hand_path["LineStrips2D:show_labels"] == [False]  # would sit on the hand


def test_recording_name_and_view_titles(rrd: Path) -> None:
    rows = [c for c in _recording_chunks(rrd) if c.entity_path == "/__properties"]
    names = [r["RecordingInfo:name"] for c in rows for r in c.to_record_batch().to_pylist()
             if "RecordingInfo:name" in r]
    assert names == [["run"]]
    blueprint = "\n".join(blueprint_rows(rrd))
    for title in ("arm (m, y up)", "omega1 (rad/s)", "omega2 (rad/s)", "theta1 (rad)"):
        assert f"'{title}'" in blueprint, title
    names = {tuple(_static_rows(rrd, f"state/omega1/{leaf}")["SeriesLines:names"])
             for leaf in ("upper", "lower")}
    assert names == {("estimate ± sd",)}  # one legend entry for both bounds
    assert _static_rows(rrd, "error/omega1/plus_2sd")["SeriesLines:names"] == ["+2sd"]
    assert _static_rows(rrd, "error/omega1/minus_2sd")["SeriesLines:names"] == ["-2sd"]
    for title in ("error omega1 = estimate − truth (rad/s), ±2 sd",
                  "residual theta1 = measured − estimated (rad)"):
        assert f"'{title}'" in blueprint, title


def test_truth_and_estimate_styled_apart(rrd: Path) -> None:
    truth = _static_rows(rrd, "state/omega1/truth")
    estimate = _static_rows(rrd, "state/omega1/estimate")
    band = _static_rows(rrd, "state/omega1/upper")
    assert truth["SeriesLines:colors"] != estimate["SeriesLines:colors"]
    assert band["SeriesLines:colors"] not in (truth["SeriesLines:colors"],
                                             estimate["SeriesLines:colors"])
    assert truth["SeriesLines:widths"][0] > estimate["SeriesLines:widths"][0]
    assert estimate["SeriesLines:widths"][0] > band["SeriesLines:widths"][0]
    error = _static_rows(rrd, "error/omega2/error")["SeriesLines:colors"]
    assert error != _static_rows(rrd, "error/omega2/plus_2sd")["SeriesLines:colors"]


def test_error_axes_fit_the_later_steps(rrd: Path, run: dict[str, np.ndarray]) -> None:
    # A large first-guess spread must not squash the rest of the error plot.
    spread = run["spread"].copy()
    spread[:3] *= 100.0
    bounds = recording.error_bounds(run["truth"], run["estimate"], spread)
    size = np.maximum(np.abs(run["estimate"] - run["truth"]), 2 * spread)
    assert bounds["omega1"] == pytest.approx(1.5 * np.quantile(size[:, 2], 0.9))
    assert bounds["omega1"] < 0.1 * 2 * spread[0, 2]
    zero = np.zeros((4, 4))
    assert recording.error_bounds(zero, zero, zero) == dict.fromkeys(recording.STATE_NAMES, 1.0)
    rows = "\n".join(blueprint_rows(rrd))
    assert rows.count("ScalarAxis:range") >= 4  # one per error view
