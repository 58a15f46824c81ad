"""The closed loop in the pipeline: its records written and read back whole, its verdicts on
hand-made cells with known numbers, its params section's checks, its plan, its report."""

import json
import shutil

import matplotlib.pyplot as plt
import numpy as np
import pytest
import yaml

from armlib.pipeline import artifacts, loopclaims, loopreport, params, plan, results
from armlib.pipeline.claims import SeedMismatch

SEEDS = np.arange(1000, 1010)


def _cell(source, size, hand, model=1.0, seeds=SEEDS, diverged=None):
    """A cell whose hand RMS error per seed is ``hand`` (S,) mm (NaN where diverged)."""
    s = len(seeds)
    hand = np.asarray(hand, dtype=float)
    div = np.zeros(s, bool) if diverged is None else np.asarray(diverged)
    hand = np.where(div, np.nan, hand)
    scores = {"joint_rms": np.tile(hand[:, None] * 1e-3, 2), "hand_rms_mm": hand,
              "effort": np.ones((s, 2)), "chatter": np.full((s, 2), 3.0),
              "velocity_rmse": np.full((s, 2), 0.02), "diverged": div}
    return results.LoopCell(source, size, model, np.asarray(seeds), scores, 0.5,
                            np.linspace(0.1, 1.0, 7))


def _loop(cells, margins=()):
    return results.ClosedLoop(results.Records(cells), results.Records(margins),
                              np.array([158.0, 158.0]), np.array([25.1, 25.1]), 0.01, 7, 0.5,
                              1.1, 5.0, 400.0, 3, 5)


# a known noise: the paired differences below are a constant shift plus it
NOISE = np.array([0.3, -0.2, 0.1, -0.1, 0.25, -0.3, 0.05, -0.05, 0.15, -0.2])
BASE = 1.0 + NOISE


def _known():
    return _loop([
        _cell("truth", 0, 0.5 + 0.1 * NOISE),
        _cell("enkf", 200, BASE),
        _cell("enkf_sr", 200, BASE - 0.5 + 0.01 * NOISE[::-1]),   # clearly lower: supported
        _cell("enkf", 300, BASE),
        _cell("enkf_sr", 300, BASE + 0.2 * NOISE[::-1]),          # no shift: not resolved
        _cell("baseline", 0, BASE, diverged=np.arange(10) > 0),   # one seed left: no verdict
        _cell("finite_difference", 0, BASE + 1.0),
        _cell("enkf", 200, BASE + 0.3, model=1.1),
        _cell("enkf_sr", 200, BASE + 0.3, model=1.1),
    ], [results.KdMargin("truth", 0, 190.0, 210.0, (1000, 1001)),
        results.KdMargin("baseline", 0, float("nan"), 5.0, (1000, 1001)),
        results.KdMargin("finite_difference", 0, 400.0, float("inf"), (1000, 1001))])


def test_the_records_round_trip(tmp_path):
    loop = _known()
    results.write_closed_loop(tmp_path / "cl", loop, inputs_hash="h")
    artifacts.write_manifest(tmp_path / "cl", "h")
    back = results.read_closed_loop(tmp_path / "cl")
    assert len(back.cells) == len(loop.cells)
    for a, b in zip(loop.cells, back.cells, strict=True):
        assert (a.source, a.ensemble_size, a.model_error, a.seconds) == \
               (b.source, b.ensemble_size, b.model_error, b.seconds)
        assert a.seeds.tolist() == b.seeds.tolist() and a.trace.tobytes() == b.trace.tobytes()
        assert list(a.scores) == list(b.scores)
        for k in a.scores:
            assert np.asarray(a.scores[k]).tobytes() == b.scores[k].tobytes(), k
    assert [(m.source, m.ensemble_size, m.seeds) for m in back.margins] == \
           [(m.source, m.ensemble_size, m.seeds) for m in loop.margins]
    np.testing.assert_array_equal([m.stable for m in back.margins], [190.0, np.nan, 400.0])
    np.testing.assert_array_equal([m.unstable for m in back.margins], [210.0, 5.0, np.inf])
    assert back.kp.tolist() == [158.0, 158.0] and back.kd.tolist() == [25.1, 25.1]
    assert (back.dt, back.steps, back.bound, back.model_error, back.kd_low, back.kd_high,
            back.kd_iterations, back.kd_steps) == (0.01, 7, 0.5, 1.1, 5.0, 400.0, 3, 5)
    assert back.cells.get(source="enkf_sr", ensemble_size=300).label == "EnKF-SR, N = 300"
    assert back.cells.get(source="finite_difference").label == "finite difference"
    # the file is the manifest's: an edited npz is refused
    (tmp_path / "cl" / "closedloop.npz").write_bytes(b"x")
    with pytest.raises(artifacts.Corrupt):
        results.read_closed_loop(tmp_path / "cl")


def test_two_cells_of_one_key_are_refused(tmp_path):
    with pytest.raises(ValueError, match="two closed-loop cells enkf-200/1.0"):
        results.write_closed_loop(tmp_path, _loop([_cell("enkf", 200, BASE)] * 2))


def test_the_verdicts_on_known_cells():
    loop = _known()
    sr = {v.a_size: v for v in loopclaims.sr_verdicts(loop)}
    assert sr[200].verdict == "supported" and sr[200].n == 10 and sr[200].left_out == 0
    np.testing.assert_allclose(sr[200].mean, -0.5 + 0.01 * NOISE.mean(), rtol=1e-12)
    assert sr[200].low < sr[200].mean < sr[200].high < 0
    assert sr[300].verdict == "not resolved at this number of seeds"
    assert sr[300].low < 0 < sr[300].high
    assert (sr[200].a, sr[200].b, sr[200].a_label) == ("enkf_sr", "enkf", "EnKF-SR, N = 200")
    fd = {(v.a, v.a_size): v for v in loopclaims.fd_verdicts(loop)}
    assert set(fd) == {("truth", 0), ("enkf", 200), ("enkf_sr", 200), ("enkf", 300),
                       ("enkf_sr", 300), ("baseline", 0)}
    np.testing.assert_allclose(fd[("enkf", 200)].mean, -1.0, rtol=1e-12)  # by exactly 1 mm
    assert fd[("enkf", 200)].verdict == "supported"
    np.testing.assert_allclose(fd[("enkf", 200)].high - fd[("enkf", 200)].low, 0, atol=1e-12)
    assert fd[("baseline", 0)].verdict == loopclaims.NO_VERDICT
    assert (fd[("baseline", 0)].n, fd[("baseline", 0)].left_out) == (1, 9)
    me = loopclaims.model_error_verdicts(loop)
    assert [(v.a, v.a_size, v.a_model, v.b_model) for v in me] == [("enkf", 200, 1.1, 1.0),
                                                                    ("enkf_sr", 200, 1.1, 1.0)]
    assert me[0].verdict == "supported" and np.isclose(me[0].mean, 0.3)  # the claim: positive
    assert me[1].verdict == "supported"
    assert len(loopclaims.verdicts(loop)) == 2 + 1 + 6 + 2


def test_a_seed_mismatch_raises():
    a, b = _cell("enkf", 200, BASE), _cell("enkf_sr", 200, BASE, seeds=SEEDS + 1)
    with pytest.raises(SeedMismatch, match="EnKF-SR, N = 200 .* not run on the same seeds"):
        loopclaims.sr_verdicts(_loop([a, b]))
    with pytest.raises(SeedMismatch):
        loopclaims.paired(a, b)


def test_the_summaries_and_the_report_section():
    loop = _known()
    sums = loopclaims.summaries(loop)
    truth = sums[0]
    assert truth.label == "truth" and truth.seeds == 10 and truth.diverged == 0
    np.testing.assert_allclose(truth.hand_rms_mm.mean, 0.5 + 0.1 * NOISE.mean(), rtol=1e-12)
    assert truth.hand_rms_mm.low < truth.hand_rms_mm.mean < truth.hand_rms_mm.high
    base = next(s for s in sums if s.source == "baseline")
    assert base.diverged == 9 and np.isfinite(base.hand_rms_mm.mean)
    assert np.isnan(base.hand_rms_mm.low)  # one seed: a mean without an interval
    vs = loopclaims.verdicts(loop)
    table = loopreport.loop_table(loop, sums)
    assert table.count("<tr>") == 1 + 7  # the header and one row per source
    assert "190 (unstable at 210)" in table and "&lt; 5" in table and "≥ 400" in table
    lines = loopreport.summary_lines(loop, sums, vs)
    assert len(lines) == 3 and lines[0].startswith("Closed loop (computed torque")
    assert "better supported for 5 of 6 sources" in lines[0]
    assert "no filter on 9 of 10 seeds" in lines[0]
    assert "worse for 2 of 2 sources" in lines[2]
    entry = loopreport.report_entry(loop, sums, vs)
    json.dumps(entry, allow_nan=False)  # JSON-able: NaN as None, inf as text
    assert {v["kind"] for v in entry["verdicts"]} == {"sr_vs_enkf", "vs_fd", "model_error"}
    assert entry["kd_margins"][2]["unstable"] == "inf" and entry["kd_margins"][1]["stable"] is None
    fig = loopreport.loop_figure(loop, sums)
    assert len(fig.axes) == 2
    plt.close(fig)
    assert loopreport.summary_lines(None, [], []) == ["Closed loop: no results yet."]
    assert loopreport.report_entry(None, [], []) == {}


def _edit(tmp_path, key, value):
    folder = tmp_path / "params"
    shutil.copytree(params.DEFAULT_FOLDER, folder)
    data = yaml.safe_load((folder / "study.yaml").read_text())
    data["closed_loop"][key]["value"] = value
    (folder / "study.yaml").write_text(yaml.safe_dump(data, sort_keys=False))
    return folder


@pytest.mark.parametrize("key, value, expected", [
    ("model_error", 0.0, "got 0.0; expected a positive number"),
    ("model_error", 1.0, "expected a factor other than 1"),
    ("kp", [158.0], "expected a list of 2 positive numbers (one per joint) in 1/s^2"),
    ("estimators", ["enkf", "kalman"], "(unknown: kalman)"),
    ("kd_high", 4.0, "expected more than kd_low (5.0 1/s)"),
    ("kd_seeds", 11, "expected at most closed_loop.seeds (10)"),
    ("duration", 4.005, "expected a whole number of time steps of dt = 0.01 s"),
    ("duration", 20.0, "expected at most scenario.yaml's duration (10.0 s)"),
    ("kd_duration", 5.0, "expected at most closed_loop.duration (4.0 s)"),
])
def test_a_bad_closed_loop_value_is_one_line_naming_file_and_key(tmp_path, key, value, expected):
    folder = _edit(tmp_path, key, value)
    with pytest.raises(params.ParamsError) as err:
        params.load(folder)
    text = str(err.value)
    assert "\n" not in text
    assert text.startswith(f"{folder / 'study.yaml'}: key 'closed_loop.{key}'")
    assert expected in text


@pytest.mark.slow
def test_the_plan_runs_the_closed_loop_once_and_hands_it_to_the_report(tmp_path):
    setup = params.load()
    cl = setup.closed_loop
    p = plan.closed_loop_parameters(setup)
    first = setup.monte_carlo_options.first_seed
    assert p["seeds"] == list(range(first, first + cl.seeds))
    assert p["kd_seeds"] == p["seeds"][:cl.kd_seeds]
    sized = [c for c in p["cells"] if c["ensemble_size"]]
    assert {c["source"] for c in sized} == {"enkf", "enkf_sr"}
    assert len(sized) == 2 * len(cl.ensemble_sizes)
    assert len(p["cells"]) == len(sized) + len(cl.estimators) - 2
    todo = plan.jobs(setup)
    (job,) = [j for j in todo if j.name == "closedloop"]
    assert job.folder == "closedloop" and job.notebook.name == "closedloop.py"
    report = plan.report_job(setup, todo, tmp_path)
    assert report.parameters["closedloop_dir"] == str(tmp_path / "closedloop")
    # its hash follows its section, not the study's grid
    other = plan.jobs(params.load(_edit(tmp_path / "a", "seeds", 12)))
    assert next(j for j in other if j.name == "closedloop").inputs_hash != job.inputs_hash
