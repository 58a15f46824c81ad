"""The results schema: every record type written and read back whole, through the manifest."""

import dataclasses

import numpy as np
import pytest

from armlib.pipeline import artifacts, params, results

RNG = np.random.default_rng(3)


def _cell(method="enkf", size=20, scenario="free", seeds=(1000, 1001, 1002), **kw):
    s = len(seeds)
    scores = {"rmse": RNG.random((s, 4)), "rmse_burn_in": RNG.random((s, 4))}
    return results.Cell(method, size, scenario, np.array(seeds), scores, **kw)


def _same(a: results.Cell, b: results.Cell) -> None:
    assert (a.method, a.ensemble_size, a.scenario) == (b.method, b.ensemble_size, b.scenario)
    assert a.seeds.tolist() == b.seeds.tolist() and list(a.scores) == list(b.scores)
    for k in a.scores:
        assert a.scores[k].tobytes() == b.scores[k].tobytes()


def _finish(folder):
    artifacts.write_manifest(folder, "h")
    return folder


def test_a_run_round_trips(tmp_path):
    traj = {"t": np.arange(3.0), "x": RNG.random((3, 4)), "mean": RNG.random((2, 4))}
    run = results.SingleRun("free-enkf-20", "free", "enkf", 20, 1, {"rmse": {"omega1": 0.1}}, traj)
    results.write_run(tmp_path / run.name, run)
    back = results.read_runs(_finish(tmp_path / run.name).parent)[0]
    assert (back.name, back.scenario, back.method, back.ensemble_size, back.seed) == (
        "free-enkf-20", "free", "enkf", 20, 1)
    assert back.metrics["rmse"] == {"omega1": 0.1} and back.metrics["run"] == "free-enkf-20"
    assert back.trajectory["x"].tobytes() == traj["x"].tobytes()


def test_a_monte_carlo_execution_round_trips_with_its_timing(tmp_path):
    cells = [_cell(scenario=sc, batch_seconds=0.5) for sc in ("free", "reach")]
    results.write_monte_carlo(tmp_path / "mc" / "enkf-20", cells, {"free": 10, "reach": 10},
                              inputs_hash="h")
    _finish(tmp_path / "mc" / "enkf-20")
    timed = results.TimedCell("free", "enkf", 20, np.array([1000, 1001]), np.array([0.1, 0.2]),
                              np.array([0.2, 0.3]))
    results.write_timing(tmp_path / "timing", results.Timing(results.Records([timed]), 2))
    back = results.read_timing(_finish(tmp_path / "timing"))
    assert back.best_of == 2 and back.cells[0].seconds.tolist() == [0.1, 0.2]
    read = results.read_cells(tmp_path / "mc", timing_dir=tmp_path / "timing")
    for c in cells:
        _same(read.get(scenario=c.scenario), c)
    assert read.get(scenario="free").seconds.tolist() == [0.1, 0.2]
    assert read.get(scenario="reach").seconds is None
    assert read.get(scenario="free").batch_seconds == 0.5
    # times measured on other seeds than the cell's first: refused
    other = dataclasses.replace(timed, seeds=np.array([1001, 1002]))
    results.write_timing(tmp_path / "timing", results.Timing(results.Records([other]), 2))
    with pytest.raises(ValueError, match="timing of enkf-20 on free: not the Monte Carlo's "
                       "first seeds"):
        results.read_cells(tmp_path / "mc", timing_dir=_finish(tmp_path / "timing"))


def test_a_study_round_trips(tmp_path):
    points = [results.StudyPoint(params.Point(r, 0.001, 1.0, 0.01, 0.4, -1.2, 0.7, 1.5),
                                 results.Cells([_cell(m, n) for m in ("enkf", "enkf_sr")
                                                for n in (20, 30)]), 100, 20, 1.5)
              for r in (0.001, 0.005)]
    study = results.Study(results.Records(points), ("enkf", "enkf_sr"), (20, 30),
                          np.array([1000, 1001, 1002]), 0.2)
    results.write_study(tmp_path / "study" / "g", study, inputs_hash="h")
    _finish(tmp_path / "study" / "g")
    back = results.read_studies(tmp_path / "study")
    assert [p.name for p in back] == [p.name for p in points]
    assert back.get(r_sd=0.005).point == points[1].point and back[0].cpu_seconds == 1.5
    assert back[0].omega0_2 == -1.2 and back[0].theta0_1 == 0.7
    for p, q in zip(back, points, strict=True):
        for c in q.cells:
            _same(p.cells.get(method=c.method, ensemble_size=c.ensemble_size), c)


def test_a_calibration_round_trips(tmp_path):
    cells = results.Cells([_cell("enkf", 20), _cell("ekf", 20, seeds=(1000, 1001))])
    fit = {"names": ["omega0_2"], "values": [-0.96], "condition": 1.5, "near_singular": False}
    cal = results.Calibration(fit, {"method": "enkf", "ensemble_size": 20}, cells)
    results.write_calibration(tmp_path / "cal", cal, fit_seconds=3.0)
    back = results.read_calibration(_finish(tmp_path / "cal"))
    assert back.fit == fit and back.settings["method"] == "enkf"
    assert back.info["fit_seconds"] == 3.0
    for c in cells:
        _same(back.cells.get(method=c.method), c)


def test_a_monte_carlo_execution_is_of_one_cell(tmp_path):
    with pytest.raises(ValueError, match="one method and ensemble size"):
        results.write_monte_carlo(tmp_path, [_cell("enkf"), _cell("enkf_sr")], {"free": 1})


def test_the_papers_table_as_records():
    table = results.paper_cells(params.load().paper)
    assert sorted(table.values("ensemble_size")) == [200, 300]
    assert table.get(method="enkf_sr", ensemble_size=300).rmse(3) == 0.02883
    with pytest.raises(ValueError, match="key 'table1.enkf': expected METHOD-N"):
        results.paper_cells({"table1": {"enkf": {}}})
