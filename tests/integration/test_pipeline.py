"""The real pipeline (papermill -> notebooks -> recordings -> report.html) on tiny settings."""

import json
from html.parser import HTMLParser

import numpy as np
import pytest
from helpers import STEPS, copy_build, pipeline, tiny_params

from armlib import metrics
from armlib.pipeline import loopclaims, recording, results

RUNS = [f"{sc}-{m}-{n}" for sc in ("free", "reach") for m in ("enkf", "enkf_sr")
        for n in (20, 30)]


def test_every_run_has_complete_metrics(built):
    _, out, _ = built
    for name in RUNS:
        folder = out / "runs" / name
        m = json.loads((folder / "metrics.json").read_text())
        scenario, method, size = name.split("-")
        assert (m["run"], m["scenario"], m["method"], m["ensemble_size"]) == (
            name, scenario, method, int(size))
        assert m["seed"] == 1 and m["steps"] == STEPS and m["duration"] == pytest.approx(1.0)
        assert len(m["inputs_hash"]) == 16 and len(m["params_hash"]) == 16
        assert m["filter_seconds"] > 0 and m["filter_cpu_seconds"] > 0
        assert {"numpy", "rerun-sdk", "python", "papermill"} <= set(m["versions"])
        # the numbers are the trajectory's: recompute them from trajectory.npz
        with np.load(folder / "trajectory.npz") as a:
            truth, mean = a["x"][1:], a["mean"]
            assert a["x"].shape == (STEPS + 1, 4) and mean.shape == (STEPS, 4)
        rmse = metrics.rmse(mean, truth)
        names = ("theta1", "theta2", "omega1", "omega2")
        np.testing.assert_allclose([m["rmse"][k] for k in names], rmse, rtol=1e-12)
        np.testing.assert_allclose([m["accuracy"][k] for k in names],
                                   metrics.accuracy(mean, truth), rtol=1e-12)
        assert m["rmse"]["omega1"] < m["rms_truth"]["omega1"]
        assert (folder / "estimate.ipynb").exists()


def test_filter_times_of_one_size_agree_no_compilation_inside(built):
    # The kernels are compiled before any timer starts: every run of one ensemble size takes
    # about the same filter time, the first ones included (a compilation takes seconds). The
    # floor of 20 ms keeps the check off the machine's scheduling noise on these tiny runs.
    _, out, _ = built
    by_size: dict[int, list[float]] = {}
    for name in RUNS:
        m = json.loads((out / "runs" / name / "metrics.json").read_text())
        by_size.setdefault(m["ensemble_size"], []).append(m["filter_cpu_seconds"])
    for size, seconds in by_size.items():
        assert max(seconds) <= 3 * max(min(seconds), 0.02), (size, seconds)


def test_recordings_verify_and_hold_the_entities(built):
    _, out, _ = built
    rrd = out / "runs" / "free-enkf_sr-30" / "recording.rrd"
    recording.verify(rrd)
    counts = recording.entity_time_counts(rrd)
    for state in ("theta1", "theta2", "omega1", "omega2"):
        for series in ("truth", "estimate", "upper", "lower"):
            assert counts[f"state/{state}/{series}"] == STEPS
    assert counts["state/theta1/measurement"] == STEPS
    assert counts["arm/truth"] == counts["arm/estimate"] == counts["arm/ensemble"] == STEPS
    assert counts["arm/hand_path/truth"] == 0  # static


def test_monte_carlo_results(built):
    _, out, _ = built
    for m in ("enkf", "enkf_sr"):
        for n in (20, 30):
            stamp = json.loads((out / "mc" / f"{m}-{n}" / "mc.json").read_text())
            assert set(stamp["scenarios"]) == {"free", "reach"}
            with np.load(out / "mc" / f"{m}-{n}" / "mc.npz") as a:
                assert a["free/rmse"].shape == (5, 4)
                np.testing.assert_array_equal(a["free/seeds"], np.arange(1000, 1005))
                assert "free/seconds" not in a.files  # times come from timing.ipynb
    with np.load(out / "timing" / "timing.npz") as t:
        for m in ("enkf", "enkf_sr"):
            for sc in ("free", "reach"):
                np.testing.assert_array_equal(t[f"{sc}/{m}-20/seeds"], [1000, 1001])
                assert np.all(t[f"{sc}/{m}-30/seconds"] > 0)


class _Links(HTMLParser):
    def __init__(self):
        super().__init__()
        self.urls, self.tables = [], 0

    def handle_starttag(self, tag, attrs):
        self.tables += tag == "table"
        for k, v in attrs:
            if k in ("src", "href") and v:
                self.urls.append(v)


def test_report_holds_every_run_and_no_outside_url(built):
    _, out, _ = built
    text = (out / "report.html").read_text()
    parser = _Links()
    parser.feed(text)
    outside = [u for u in parser.urls if u.startswith(("http:", "https:", "//"))]
    assert outside == []
    assert parser.tables >= 6
    for name in RUNS:
        assert f"runs/{name}/recording.rrd" in text
    for label in ("EnKF, N = 20", "EnKF-SR, N = 30", "Monte Carlo over 5 seeds",
                  "Paired comparisons", "The sign of", "environment.lock sha256"):
        assert label in text, label
    for stale in ("one at a time", "disturb it less", "0, ..."):  # untrue text, cut matrices
        assert stale not in text, stale
    assert "ran 2 side by side" in text and "the timing execution ran after them, alone" in text
    stamp = json.loads((out / "report" / "report.json").read_text())
    verdicts = [v["verdict"] for v in stamp["verdicts"]["free"]]
    assert len(verdicts) == 12
    # the study (2 x 2 map and more), the calibration, the references and the summary
    assert stamp["study_points"] == 7 and stamp["summary"]
    assert any(s.startswith("Across the scanned set-up (7 points, each") for s in stamp["summary"])
    assert len(stamp["calibrated_verdicts"]) == 8  # RMSE rows only: no times calibrated
    for label in ("Summary: what was reproduced", "The calibrated set-up", "Calibrated parameters",
                  "Table 1 under the calibrated set-up", "Particle-filter convergence",
                  "The time-step scan", "RMSE ω1, ω2 / the PF", "Across the scanned set-up"):
        assert label in text, label
    assert text.count("data:image/png") >= 10  # the figures
    # the study's maps: 3 maps x 2 windows, of the RMSE (2 methods x 2 states) and of the claims
    # (4 x 2); a 2 x 2 map, a 2 x 1 and a 1 x 1
    assert text.count('<div class="heat-maps">') == 12
    assert text.count('<table class="armlib heat">') == 6 * (4 + 8)
    assert set(verdicts) <= {"supported", "contradicted", "not resolved at this number of seeds"}
    # the multi-DOF study: one execution (3 links, N = 5 and 20), both stages, its summary
    assert "Multi-DOF: where EnKF-SR" in text and "The multi-DOF study: mean velocity" in text
    dof = stamp["dof"]
    assert sorted((v["stage"], v["ensemble_size"]) for v in dof["verdicts"]) == [
        ("tuned", 5), ("tuned", 20), ("untuned", 5), ("untuned", 20)]
    assert set(dof["headline"]) == {"untuned", "tuned"} and "3" in dof["headline"]["tuned"]["enkf"]
    assert sum(s.startswith("Multi-DOF study, ") for s in stamp["summary"]) == 2
    (got,) = results.read_dofs(out / "dof")
    assert got.links == 3 and got.steps == STEPS
    tuned = got.cells.select(stage="tuned")
    assert len(tuned) == 4 and {c.inflation for c in tuned} <= {1.0, 1.1}
    assert len(got.cells.select(stage="tuning")) == 2 * 2 * 2  # methods x sizes x factors
    counts = recording.entity_time_counts(out / "dof" / "n3" / "recording.rrd")  # 3 joints
    assert counts["state/omega3/truth"] == counts["arm/truth"] == STEPS
    assert "make view RUN=dof-n3" in text
    # the closed loop: its section, table and sentences, report.json's verdicts, its records
    assert "The closed loop: what each velocity estimate" in text
    assert "The closed loop: computed torque" in text and "make view RUN=closedloop" in text
    loop = stamp["closed_loop"]
    assert {v["kind"] for v in loop["verdicts"]} == {"sr_vs_enkf", "vs_fd", "model_error"}
    assert sorted(v["a_size"] for v in loop["verdicts"] if v["kind"] == "sr_vs_enkf") == [
        20, 20, 30, 30]  # exact and wrong model
    assert {v["verdict"] for v in loop["verdicts"]} <= {
        "supported", "contradicted", "not resolved at this number of seeds",
        loopclaims.NO_VERDICT}
    assert len(loop["kd_margins"]) == 9 and len(loop["hand_rms_mm"]) == 2 * 9
    assert sum(s.startswith("Closed loop (computed torque") for s in stamp["summary"]) == 1
    closed = results.read_closed_loop(out / "closedloop")
    assert closed.steps == STEPS and len(closed.cells) == 2 * 9
    assert all(len(c.seeds) == 3 and c.trace.shape == (STEPS,) for c in closed.cells)
    counts = recording.entity_time_counts(out / "closedloop" / "recording.rrd")
    assert counts["arm/truth"] == STEPS


def test_second_report_does_no_work(built, tmp_path):
    params_dir, out = copy_build(built, tmp_path)  # the session's build stays read only
    before = {p: p.stat().st_mtime_ns for p in out.rglob("*") if p.is_file() and p.name != ".lock"}
    proc = pipeline(params_dir, out)
    assert "executing" not in proc.stdout
    assert "24 of 24 executions up to date" in proc.stdout and "report up to date" in proc.stdout
    after = {p: p.stat().st_mtime_ns for p in out.rglob("*") if p.is_file() and p.name != ".lock"}
    assert after == before  # (the lock file only says who holds it)


def test_bad_params_stop_before_any_notebook(tmp_path):
    params_dir = tiny_params(tmp_path / "params")
    arm = (params_dir / "arm.yaml").read_text().replace("value: [1.4, 1.0]", "value: [-1.4, 1.0]")
    (params_dir / "arm.yaml").write_text(arm)
    proc = pipeline(params_dir, tmp_path / "reports", check=False)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1
    assert lines[0] == (f"error: {params_dir / 'arm.yaml'}: key 'paper.m': got [-1.4, 1.0]; "
                        "expected a list of at most 20 positive masses (one per link) (a positive "
                        "number) in kg")
    assert not (tmp_path / "reports").exists()
