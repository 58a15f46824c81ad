"""Recordings of an n-link chain (armlib.chain.Chain): entities per joint, values, layout, shapes.

The two-link Arm's recording is tested in tests/integration/test_recording.py; here the same
writer is given chains of 1, 3 and 20 links, whose entities, strips and views must follow the
chain's 2n state names instead of the paper's four.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from helpers import blueprint_rows

rr = pytest.importorskip("rerun")

from armlib.arm import Arm  # noqa: E402
from armlib.chain import Chain, joint_positions  # noqa: E402
from armlib.pipeline import recording  # noqa: E402

T, N = 20, 5
CHAIN = Chain(m=[1, 1, 1], L=[0.3, 0.3, 0.3], Lg=[0.15] * 3, I=[0.0075] * 3, B=0.05 * np.eye(3),
              gravity=0.0)
ARM = Arm(m1=1.4, m2=1.0, L1=0.30, L2=0.33, Lg1=0.11, Lg2=0.16, I1=0.00806, I2=0.0194)


def chain_of(n: int) -> Chain:
    return Chain(m=[1.0] * n, L=[0.3] * n, Lg=[0.15] * n, I=[0.0075] * n, B=0.05 * np.eye(n))


def synthetic_run(n: int, n_steps: int = T, n_members: int = N, seed: int = 0) -> dict:
    """Smooth angles and velocities for n joints, an ensemble around them, angle measurements."""
    rng = np.random.default_rng(seed)
    t = np.arange(n_steps) * 0.01
    phase = np.arange(n)[None, :]
    theta = 0.4 * np.sin(t[:, None] + phase)
    omega = 0.4 * np.cos(t[:, None] + phase)
    truth = np.concatenate([theta, omega], axis=1)  # (T, 2n)
    ensembles = truth[:, None, :] + 0.05 * rng.standard_normal((n_steps, n_members, 2 * n))
    return {
        "t": t,
        "truth": truth,
        "estimate": ensembles.mean(axis=1),
        "spread": ensembles.std(axis=1, ddof=1),
        "observations": theta + 0.02 * rng.standard_normal((n_steps, n)),
        "ensembles": ensembles,
    }


def expected_counts(n: int) -> dict[str, int]:
    """Every entity of an n-link chain's recording with ensembles: T time points, or 0 (static)."""
    angles = [f"theta{j}" for j in range(1, n + 1)]
    states = angles + [f"omega{j}" for j in range(1, n + 1)]
    timed = [f"state/{s}/{leaf}" for s in states for leaf in ("truth", "estimate", "upper",
                                                               "lower")]
    timed += [f"state/{a}/measurement" for a in angles] + [f"residual/{a}" for a in angles]
    timed += [f"error/{s}/{leaf}" for s in states for leaf in ("error", "plus_2sd", "minus_2sd")]
    timed += ["arm/truth", "arm/estimate", "arm/ensemble", "arm/joints"]
    pairs = [f"theta{j}_omega{j}" for j in range(1, n + 1)]
    timed += [f"phase/{p}/{leaf}" for p in pairs for leaf in ("members", "truth")]
    static = ["arm/hand_path/truth", "arm/hand_path/estimate"]
    static += [f"phase/{p}/estimate" for p in pairs]
    return {**dict.fromkeys(timed, T), **dict.fromkeys(static, 0)}


@pytest.fixture(scope="module")
def run() -> dict:
    return synthetic_run(3)


@pytest.fixture(scope="module")
def rrd(tmp_path_factory: pytest.TempPathFactory, run: dict) -> Path:
    path = tmp_path_factory.mktemp("chain") / "chain.rrd"
    recording.write_recording(path, arm=CHAIN, **run)
    return path


def _chunks(path: Path, entity: str, static: bool) -> list:
    return [c for c in rr.chunk.RrdReader(str(path)).stream()
            if c.entity_path == "/" + entity and c.is_static == static]


def _timed(path: Path, entity: str, component: str) -> np.ndarray:
    """The flattened float values of a temporal component, in time order: (T, ...)."""
    times, rows = [], []
    for chunk in _chunks(path, entity, static=False):
        batch = chunk.to_record_batch()
        if component in batch.schema.names:
            times.append(batch.column("t").cast("int64").to_numpy())
            rows += [np.asarray(row, dtype=float) for row in batch.column(component).to_pylist()]
    order = np.argsort(np.concatenate(times))
    return np.stack(rows)[order]


def _static(path: Path, entity: str) -> dict[str, list]:
    rows: dict[str, list] = {}
    for chunk in _chunks(path, entity, static=True):
        for name, values in chunk.to_record_batch().to_pydict().items():
            rows[name] = values[0]
    return rows




def test_three_links_verify_and_hold_every_joints_entities(rrd: Path) -> None:
    recording.verify(rrd)
    counts = recording.entity_time_counts(rrd)
    assert counts == expected_counts(3)
    assert counts["phase/theta3_omega3/members"] == T and counts["error/omega3/error"] == T


def test_three_links_values(rrd: Path, run: dict) -> None:
    est, truth, ens = run["estimate"], run["truth"], run["ensembles"]
    for i, name in enumerate(CHAIN.state_names):
        scalars = _timed(rrd, f"error/{name}/error", "Scalars:scalars")[:, 0]
        np.testing.assert_allclose(scalars, est[:, i] - truth[:, i])
    residual = _timed(rrd, "residual/theta3", "Scalars:scalars")[:, 0]
    np.testing.assert_allclose(residual, run["observations"][:, 2] - est[:, 2])
    # Strips of n + 1 = 4 points: shoulder at the origin, joints 2 and 3, the hand.
    strips = _timed(rrd, "arm/truth", "LineStrips2D:strips")
    assert strips.shape == (T, 1, 4, 2)
    np.testing.assert_allclose(strips[:, 0], joint_positions(CHAIN, truth[:, :3]), atol=1e-6)
    np.testing.assert_allclose(strips[:, 0, 0], 0.0)
    joints = _timed(rrd, "arm/joints", "Points2D:positions")
    np.testing.assert_allclose(joints, strips[:, 0], atol=1e-6)
    hands = _timed(rrd, "arm/ensemble", "Points2D:positions")  # (T, N, 2)
    np.testing.assert_allclose(hands, joint_positions(CHAIN, ens[..., :3])[..., -1, :],
                               atol=1e-6)
    for pair, (ix, iy) in {"theta1_omega1": (0, 3), "theta3_omega3": (2, 5)}.items():
        members = _timed(rrd, f"phase/{pair}/members", "Points2D:positions")
        np.testing.assert_allclose(members, ens[..., [ix, iy]] - est[:, None, [ix, iy]],
                                   atol=1e-6)


def test_joints_are_named_and_flipped_for_display(rrd: Path) -> None:
    joints = _static(rrd, "arm/joints")
    assert joints["Points2D:labels"] == ["shoulder", "joint 2", "joint 3", "hand"]
    assert recording.joint_labels(3) == ("shoulder", "joint 2", "joint 3", "hand")
    for entity in recording.arm_entities(CHAIN) + recording.phase_entities(CHAIN.state_names):
        assert _static(rrd, entity)["Transform3D:scale"] == [[1.0, -1.0, 1.0]], entity


def test_three_links_layout(rrd: Path) -> None:
    rows = "\n".join(blueprint_rows(rrd))
    for name in CHAIN.state_names:
        assert f"'ViewBlueprint:space_origin': ['state/{name}']" in rows
        assert f"'ViewBlueprint:space_origin': ['error/{name}']" in rows
    for j in (1, 2, 3):
        assert f"'ViewBlueprint:space_origin': ['residual/theta{j}']" in rows
        assert f"'ViewBlueprint:space_origin': ['phase/theta{j}_omega{j}']" in rows
    assert "'error omega3 = estimate − truth (rad/s), ±2 sd'" in rows
    assert "'omega3 (rad/s)'" in rows and "'theta3 (rad)'" in rows
    assert rows.count("ScalarAxis:range") >= 6  # one per error view


def test_names_pairs_and_bounds_follow_the_state_names(run: dict) -> None:
    names = CHAIN.state_names
    assert recording.state_names(CHAIN) == names
    assert recording.phase_pairs(names) == {"theta1_omega1": (0, 3), "theta2_omega2": (1, 4),
                                            "theta3_omega3": (2, 5)}
    assert recording.PHASE_PAIRS == recording.phase_pairs(recording.STATE_NAMES)
    k = recording.PHASE_HALF_WIDTH_SD
    median = np.median(run["spread"], axis=0)
    bounds = recording.phase_bounds(run["spread"])  # the width says: three links
    assert set(bounds) == set(recording.phase_pairs(names))
    assert bounds["theta3_omega3"] == pytest.approx((k * median[2], k * median[5]))
    heights = recording.error_bounds(run["truth"], run["estimate"], run["spread"])
    assert list(heights) == list(names)


@pytest.mark.parametrize(
    ("name", "change", "want", "got"),
    [
        ("truth", lambda r: r["truth"][:, :4], "(20, 6)", "(20, 4)"),
        ("spread", lambda r: r["spread"][:, :4], "(20, 6)", "(20, 4)"),
        ("observations", lambda r: r["observations"][:, :2], "(20, 3)", "(20, 2)"),
        ("ensembles", lambda r: r["ensembles"][..., :4], "(20, *, 6)", "(20, 5, 4)"),
    ],
)
def test_a_two_link_shape_for_three_links_is_one_clear_error(
    tmp_path: Path, run: dict, name: str, change, want: str, got: str
) -> None:
    path = tmp_path / "bad.rrd"
    with pytest.raises(ValueError) as err:
        recording.write_recording(path, arm=CHAIN, **{**run, name: change(run)})
    message = str(err.value)
    assert message == f"{name} must have shape {want}, got {got}"
    assert list(tmp_path.iterdir()) == []


def test_link_count_and_arm_type_checked(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="1 to 20 links, got 21"):
        recording.write_recording(tmp_path / "x.rrd", arm=chain_of(21), **synthetic_run(21))
    with pytest.raises(TypeError, match="Arm or an armlib.chain.Chain"):
        recording.write_recording(tmp_path / "x.rrd", arm="arm", **synthetic_run(2))
    assert list(tmp_path.iterdir()) == []


@pytest.mark.slow
@pytest.mark.parametrize("n", [1, 20])
def test_one_and_twenty_links(tmp_path: Path, n: int) -> None:
    path = tmp_path / f"chain{n}.rrd"
    recording.write_recording(path, arm=chain_of(n), **synthetic_run(n))
    recording.verify(path)
    assert recording.entity_time_counts(path) == expected_counts(n)
    assert _static(path, "arm/joints")["Points2D:labels"][-2:] == (
        ["shoulder", "hand"] if n == 1 else ["joint 20", "hand"])


def test_an_arm_as_chain_differs_from_the_arm_only_by_the_joint_markers(tmp_path: Path) -> None:
    run = synthetic_run(2)
    arm_path, chain_path = tmp_path / "arm.rrd", tmp_path / "chain.rrd"
    recording.write_recording(arm_path, arm=ARM, **run)
    recording.write_recording(chain_path, arm=Chain.from_arm(ARM), **run)
    as_arm = recording.entity_time_counts(arm_path)
    as_chain = recording.entity_time_counts(chain_path)
    assert as_chain == {**as_arm, "arm/joints": T}
    assert "arm/joints" not in as_arm
    np.testing.assert_array_equal(_timed(arm_path, "arm/truth", "LineStrips2D:strips"),
                                  _timed(chain_path, "arm/truth", "LineStrips2D:strips"))
