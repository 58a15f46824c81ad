"""The multi-DOF study: its grid and set-up, the Monte Carlo with inflation and faults, its
records, and its computed results (the velocity RMSE, divergence, the inflation chosen, the
headline and the paired verdicts)."""

import dataclasses

import numpy as np
import pytest
import yaml

from armlib import experiment, filters
from armlib.analysis import FilterError
from armlib.arm import ArmTransition
from armlib.pipeline import artifacts, dofgrid, dofstudy, params, results
from armlib.pipeline.params import ParamsError
from armlib.scenario import simulate


@pytest.fixture(scope="module")
def setup():
    return params.load()


def test_a_two_link_point_is_the_free_scenario_and_noise_of_params(setup):
    point = dofgrid.dof_setup(setup, 2)
    free = setup.scenario_args["free"]
    np.testing.assert_array_equal(point.theta0, free["theta0"])
    np.testing.assert_array_equal(point.omega0, free["omega0"])
    for name in ("H", "Q", "R", "guess_sigma"):
        np.testing.assert_array_equal(getattr(point.noise, name), getattr(setup.noise, name))
    assert point.duration == setup.dof.duration and point.dt == setup.dt
    sc = point.scenario("free")
    assert sc.steps == round(setup.dof.duration / setup.dt) and sc.arm.n == 2
    with pytest.raises(ValueError, match="runs the 'free' scenario, not 'reach'"):
        point.scenario("reach")
    assert dofgrid.dof_setup(setup, 2, duration=0.5).duration == 0.5


def test_the_start_spreads_the_bend_over_the_links():
    theta, omega = dofgrid.free_start(np.array([0.8, 1.5]), np.array([1.0, -2.0]), 4)
    np.testing.assert_allclose(theta, [0.8, 0.5, 0.5, 0.5])
    np.testing.assert_array_equal(omega, [1.0, -2.0, 1.0, -2.0])
    theta, omega = dofgrid.free_start(np.array([0.8, 1.5]), np.array([1.0, -2.0]), 1)
    np.testing.assert_array_equal(theta, [0.8]) and np.testing.assert_array_equal(omega, [1.0])


def test_the_grid_runs_only_sizes_above_the_links(setup):
    pts = dofgrid.dof_points(setup)
    assert all(size > n for n, size in pts)
    assert (16, 10) not in pts and (16, 20) in pts and (2, 5) in pts
    assert len(pts) == sum(len(setup.dof.sizes(n)) for n in setup.dof.links)
    first = setup.monte_carlo_options.first_seed
    test, tuning = dofgrid.point_seeds(setup, 16)  # N = 20, 50, 100, 200, 300
    counts = dict(zip(setup.dof.ensemble_sizes, setup.dof.seeds, strict=True))
    assert [len(s) for s in test] == [counts[n] for n in setup.dof.sizes(16)]
    longest = max(test, key=len)
    assert longest[0] == first and all(s == longest[:len(s)] for s in test)  # prefixes
    assert not {s for t in tuning for s in t} & set(longest)


def _edit(tmp_path, key, value):
    folder = tmp_path / "params"
    import shutil
    shutil.copytree(params.DEFAULT_FOLDER, folder)
    data = yaml.safe_load((folder / "study.yaml").read_text())
    data["dof"][key]["value"] = value
    if key == "ensemble_sizes":  # one seed count per size
        data["dof"]["seeds"]["value"] = [4] * len(value)
        data["dof"]["tuning_seeds"]["value"] = [2] * len(value)
    (folder / "study.yaml").write_text(yaml.safe_dump(data, sort_keys=False))
    return folder


@pytest.mark.parametrize("key, value, expected", [
    ("inflation", [1.1, 1.0], "expected 1.0 (no inflation: the paper's filters) first"),
    ("inflation", [1.0, 0.9], "inflation factors >= 1"),
    ("links", [2, 21], "numbers of links (1 to 20)"),
    ("burn_in", 1.5, "expected less than the multi-DOF study's horizon (1.5 s)"),
    ("ensemble_sizes", [2], "expected a size above some number of links"),
    ("within", 1.5, "a number between 0 and 1"),
    ("seeds", [10, 10], "expected 7 counts, one per ensemble size"),
])
def test_a_bad_dof_section_is_one_line_naming_file_and_key(tmp_path, key, value, expected):
    folder = _edit(tmp_path, key, value)
    with pytest.raises(ParamsError) as err:
        params.load(folder)
    text = str(err.value)
    assert "\n" not in text and "study.yaml" in text and f"dof.{key}" in text
    assert expected in text


def test_a_chain_scenario_filters_on_the_backend_s_compiled_rk4(setup):
    sc = dofgrid.dof_setup(setup, 3, duration=0.1).scenario("free")
    x = np.random.default_rng(1).normal(size=(5, 6))
    compiled, numpy_ = sc.transition_on("numba"), sc.transition_on("numpy")
    assert compiled.rk4 is not numpy_.rk4
    np.testing.assert_allclose(compiled(x, 0), numpy_(x, 0), rtol=1e-12, atol=1e-13)
    two = setup.scenario("free").transition_on("numba")  # the arm's: each backend knows it
    assert isinstance(two, ArmTransition) and two.arm == setup.arm and two.dt == setup.dt


def test_monte_carlo_inflation_is_assimilate_s(setup):
    point = dofgrid.dof_setup(setup, 3, duration=0.3)
    seeds = [7, 8]
    scores, _ = experiment.monte_carlo(point, "free", "enkf", 10, seeds, inflation=1.2,
                                       backend="numpy")
    plain, _ = experiment.monte_carlo(point, "free", "enkf", 10, seeds, backend="numpy")
    assert not np.allclose(scores["rmse"], plain["rmse"])
    sc = point.scenario("free")
    truth_rng, filter_rng = experiment.generators(7)
    truth = simulate(sc, point.noise, truth_rng)
    from armlib.scenario import first_guess
    ens = first_guess(truth.z[0], point.noise, 10, filter_rng)
    n = point.noise
    mean = filters.assimilate("enkf", sc.transition, n.H, n.Q, n.R, ens, truth.z[1:],
                              filter_rng, inflation=1.2).mean
    rmse = np.sqrt(np.mean((mean - truth.x[1:]) ** 2, axis=0))
    np.testing.assert_allclose(scores["rmse"][0], rmse, rtol=1e-12)


def test_monte_carlo_faults_nan_reruns_a_failed_batch_seed_by_seed(setup, monkeypatch):
    point = dofgrid.dof_setup(setup, 2, duration=0.2)
    real = experiment.run_batch
    calls = []

    def failing(setup_, scenario, method, size, seeds, **kw):
        calls.append(list(seeds))
        if 11 in seeds:
            raise FilterError(method, 3, "innovation covariance is singular")
        return real(setup_, scenario, method, size, seeds, **kw)

    monkeypatch.setattr(experiment, "run_batch", failing)
    with pytest.raises(FilterError):
        experiment.monte_carlo(point, "free", "enkf", 10, [10, 11, 12])
    calls.clear()
    scores, _ = experiment.monte_carlo(point, "free", "enkf", 10, [10, 11, 12], faults="nan")
    assert calls == [[10, 11, 12], [10], [11], [12]]
    assert np.isnan(scores["rmse"][1]).all() and np.isfinite(scores["rmse"][[0, 2]]).all()
    alone, _ = experiment.monte_carlo(point, "free", "enkf", 10, [12], faults="nan")
    np.testing.assert_array_equal(scores["rmse"][2], alone["rmse"][0])
    with pytest.raises(FilterError, match="singular"):
        experiment.monte_carlo(point, "free", "enkf", 10, [11], faults="nan")
    with pytest.raises(ValueError, match="faults must be 'raise' or 'nan'"):
        experiment.monte_carlo(point, "free", "enkf", 10, [10], faults="skip")


def _cell(rmse, method="enkf", size=10, inflation=1.0, stage="untuned", links=2, seeds=None):
    rmse = np.asarray(rmse, float)
    seeds = np.arange(len(rmse)) if seeds is None else np.asarray(seeds)
    return results.DofCell(links, method, size, inflation, stage, seeds,
                           {"rmse": 2 * rmse, "rmse_burn_in": rmse,
                            "consistency_burn_in": np.ones_like(rmse)}, 0.5)


def test_velocity_rmse_divergence_and_the_inflation_chosen():
    c = _cell([[9.0, 9.0, 3.0, 4.0], [1.0, 1.0, np.nan, np.nan], [0, 0, 0.3, 0.4]])
    np.testing.assert_allclose(dofstudy.velocity_rmse(c)[[0, 2]],
                               [np.sqrt(12.5), np.sqrt(0.125)])
    np.testing.assert_array_equal(dofstudy.diverged(c, 1.0), [True, True, False])
    good = [[0, 0, 0.01, 0.01], [0, 0, 0.01, 0.01]]
    tuning = [_cell(good, inflation=1.0, stage="tuning"),
              _cell([[0, 0, 0.005, 0.005], [0, 0, 5.0, 5.0]], inflation=1.1, stage="tuning"),
              _cell([[0, 0, 0.008, 0.008]] * 2, inflation=1.3, stage="tuning")]
    assert dofstudy.best_inflation(tuning, bound=1.0) == 1.3  # 1.1 diverged on one seed
    assert dofstudy.best_inflation(tuning[:2], bound=1.0) == 1.0
    bad = [_cell([[0, 0, 5.0, 5.0]], inflation=f, stage="tuning") for f in (1.2, 1.0)]
    assert dofstudy.best_inflation(bad, bound=1.0) == 1.0


def test_headline_and_verdicts_on_known_cells():
    seeds = np.arange(6)
    noise = 1e-4 * np.array([1, -1, 2, -2, 0.5, -0.5])[:, None]
    base = 0.01 + noise

    def vel(x):
        return np.c_[np.zeros((6, 2)), np.repeat(x, 2, axis=1)]

    cells = [_cell(vel(0.0100 + noise), "ukf", 50, seeds=seeds),
             _cell(vel(base + 0.004), "enkf", 10, seeds=seeds),
             _cell(vel(base + 0.001), "enkf_sr", 10, seeds=seeds),  # lower: supported
             _cell(vel(base + 0.0004), "enkf", 50, seeds=seeds),
             _cell(vel(base + 0.0004), "enkf_sr", 50, seeds=seeds)]  # equal: not resolved
    cells += [dataclasses.replace(c, stage="tuned") for c in cells[1:]]
    dof = results.Dof(2, results.Records(cells), 100, 10, 0.01, 0.1)
    dofs = results.Records([dof])
    assert dofstudy.headline(dofs, "enkf", "untuned", "ukf", 0.05) == {2: 50}
    assert dofstudy.headline(dofs, "enkf_sr", "untuned", "ukf", 0.05) == {2: 50}
    assert dofstudy.headline(dofs, "enkf_sr", "untuned", "ukf", 0.15) == {2: 10}
    assert dofstudy.headline(dofs, "enkf", "untuned", "ukf", 0.01) == {2: None}
    # against the reference on the cell's own seeds: 3 seeds where the UKF is low
    few = [dataclasses.replace(cells[0], scores={k: np.r_[v[:3] * 0.9, v[3:]] for k, v in
                                                 cells[0].scores.items()})]
    few += [dataclasses.replace(c, seeds=seeds[:3],
                                scores={k: v[:3] for k, v in c.scores.items()})
            for c in cells[1:5]]
    assert dofstudy.headline(results.Records([dataclasses.replace(
        dof, cells=results.Records(few))]), "enkf_sr", "untuned", "ukf", 0.05) == {2: None}
    summaries = dofstudy.point_summaries(dofs)
    assert {(s.method, s.ensemble_size, s.stage) for s in summaries} >= {("ukf", 50, "untuned")}
    assert summaries[1].rmse_burn_in == pytest.approx(0.014) and summaries[1].seeds == 6
    assert summaries[1].seconds_per_step == pytest.approx(0.5 / (6 * 100))
    assert summaries[1].spread_ratio == pytest.approx(1.0)
    over = dataclasses.replace(cells[1], scores=dict(cells[1].scores) | {
        "consistency_burn_in": np.full((6, 4), 4.0)})  # errors twice the spread
    (s,) = dofstudy.point_summaries(results.Records([dataclasses.replace(
        dof, cells=results.Records([over]))]))
    assert s.spread_ratio == pytest.approx(0.5)
    verdicts = {v.ensemble_size: v for v in dofstudy.sr_verdicts(results.Records([dof]),
                                                                   "untuned")}
    assert verdicts[10].verdict == "supported"
    assert verdicts[10].mean == pytest.approx(-0.003) and verdicts[10].n == 6
    assert verdicts[50].verdict.startswith("not resolved")
    assert verdicts[10].diverged == 0.0
    lost = dataclasses.replace(cells[1], scores={k: np.r_[v[:2] + 1.0, v[2:]] for k, v in
                                                 cells[1].scores.items()})  # past 0.1 rad/s
    (v,) = dofstudy.sr_verdicts(results.Records([dataclasses.replace(
        dof, cells=results.Records([lost, cells[2]]))]), "untuned")
    assert v.diverged == pytest.approx(2 / 6) and v.mean < verdicts[10].mean
    shifted = dataclasses.replace(cells[2], seeds=seeds + 1)
    dof2 = results.Dof(2, results.Records([cells[1], shifted]), 100, 10, 0.01, 0.1)
    with pytest.raises(ValueError, match="not run on the same seeds"):
        dofstudy.sr_verdicts(results.Records([dof2]), "untuned")


def test_dof_records_round_trip(tmp_path):
    cells = [_cell(np.random.default_rng(1).random((3, 6)), m, 10, f, st, links=3)
             for m, f, st in (("enkf", 1.0, "tuning"), ("enkf", 1.1, "tuning"),
                              ("enkf", 1.1, "tuned"), ("ukf", 1.0, "untuned"))]
    dof = results.Dof(3, results.Records(cells), 200, 50, 0.01, 0.1)
    results.write_dof(tmp_path / "n3", dof, inputs_hash="x")
    artifacts.write_manifest(tmp_path / "n3", inputs_hash="x")
    back = results.read_dofs(tmp_path)
    (got,) = back
    assert (got.links, got.steps, got.burn_in_steps, got.dt, got.divergence) == (3, 200, 50,
                                                                                  0.01, 0.1)
    for a, b in zip(cells, got.cells, strict=True):
        assert (a.method, a.ensemble_size, a.inflation, a.stage, a.seconds) == \
            (b.method, b.ensemble_size, b.inflation, b.stage, b.seconds)
        for k in a.scores:
            np.testing.assert_array_equal(a.scores[k], b.scores[k])
    with pytest.raises(ValueError, match="stage must be one of"):
        results.write_dof(tmp_path / "bad", results.Dof(3, results.Records(
            [dataclasses.replace(cells[0], stage="test")]), 200, 50, 0.01, 0.1))
