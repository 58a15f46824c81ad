# ruff: noqa: E501  (the table of expected messages reads best one case a line)
"""The study's statistics and the report's summary from synthetic results with planted
differences; study.yaml's grid and validation."""

import dataclasses
import re
import shutil
from pathlib import Path

import numpy as np
import pytest
import yaml

from armlib.pipeline import claims, maps, params, tables
from armlib.pipeline.results import Cell, Cells, Records, StudyPoint, paper_cells
from armlib.pipeline.summary import summary

ROOT = Path(__file__).resolve().parents[2]
PAPER = {"table1": {"enkf-200": {"rmse_omega1": 0.02351, "rmse_omega2": 0.0352, "time": 4.372},
                    "enkf_sr-200": {"rmse_omega1": 0.0201, "rmse_omega2": 0.0315, "time": 4.721},
                    "enkf-300": {"rmse_omega1": 0.02247, "rmse_omega2": 0.03309, "time": 6.845},
                    "enkf_sr-300": {"rmse_omega1": 0.0195, "rmse_omega2": 0.02883,
                                    "time": 7.213}}}
PAIRING = claims.pairing(["enkf", "enkf_sr"], [200, 300], PAPER)
#: The synthetic study's initial state: omega0_1, omega0_2 (rad/s), theta0_1, theta0_2 (rad)
X0 = {"omega0_1": 1.0, "omega0_2": -1.0, "theta0_1": 0.785, "theta0_2": 1.571}
#: The name of the synthetic study's point at R sd 0.005, Q sd 0.001
LIKE = params.Point(0.005, 0.001, 1.0, 0.01, **X0).name


def _cells(like_paper: bool, seeds: int = 40, scale: float = 1.0) -> list[Cell]:
    """Per-seed RMSE (S, 4) per cell: the paper's means (and its SR advantage) or 0.037 flat."""
    rng = np.random.default_rng(1)
    common = 1e-3 * rng.standard_normal((seeds, 4))  # the seed's difficulty, shared: paired
    out = []
    for pc in paper_cells(PAPER):
        mean = np.array([0.01, 0.01, pc.rmse_omega1, pc.rmse_omega2]) * scale
        if not like_paper:
            mean = np.array([0.01, 0.01, 0.037, 0.037])
        r = mean + common + 1e-5 * rng.standard_normal((seeds, 4))
        out.append(Cell(pc.method, pc.ensemble_size, "free", np.arange(seeds),
                        {"rmse": r, "rmse_burn_in": r / 6}))
    return out


def _with(cells: list[Cell], *more: Cell) -> Cells:
    return Cells([*cells, *more])


def _scaled(cell: Cell, factor: float, method: str, size: int) -> Cell:
    return Cell(method, size, "free", cell.seeds, {k: v * factor for k, v in cell.scores.items()})


def _study(like_paper_at: str | None) -> Records:
    out = []
    for r in (0.001, 0.005):
        for q in (0.0001, 0.001):
            point = params.Point(r, q, 1.0, 0.01, **X0)
            out.append(StudyPoint(point, Cells(_cells(point.name == like_paper_at)), 100, 20,
                                  1.0))
    return Records(out)


def test_summary_says_reproduced_when_the_paper_is_planted():
    fit = {"names": ["r_sd", "q_sd"], "values": [0.002, 0.003], "sd": [1e-4, 2e-4],
           "residual": [0.001, -0.002]}
    lines = summary({"default": Cells(_cells(False)), "calibrated": Cells(_cells(True))},
                    PAPER, PAIRING, _study(LIKE), fit)
    text = "\n".join(lines)
    assert "RMSE magnitude, default set-up: not reproduced" in text
    assert "RMSE magnitude, calibrated set-up (r_sd = 0.002 ± 0.0001, q_sd = 0.003 ± 0.0002" \
        in text and "calibrated set-up (r_sd" in text
    assert [s for s in lines if s.startswith("RMSE magnitude, calibrated")][0].split(
        ": ", 1)[1].startswith("reproduced")
    assert "EnKF-SR lower than EnKF, calibrated set-up: reproduced — supported in 4 of 4" in text
    assert "EnKF-SR lower than EnKF, default set-up: not reproduced — supported in 0 of 4" in text
    assert "the paper's own difference excluded by our 95 % interval in 4 of 4" in text
    assert f"The set-up {LIKE} (all steps) reproduces all eight" in text
    assert LIKE == "r0.005-q0.001-g1-dt0.01-w1,-1-th0.785,1.57"


def test_summary_follows_our_sizes_standing_for_the_papers():
    # the tiny pipeline's 20 and 30 members stand for the paper's 200 and 300
    small = Cells(dataclasses.replace(c, ensemble_size=c.ensemble_size // 10)
                  for c in _cells(True))
    lines = summary({"default": small}, PAPER, claims.pairing(["enkf", "enkf_sr"], [20, 30],
                                                               PAPER))
    assert lines[0].startswith("RMSE magnitude, default set-up: reproduced — EnKF N = 20 gives")
    assert lines[2].startswith("30 members lower than 20, default set-up: reproduced")


def test_summary_names_the_closest_miss_when_nothing_reproduces():
    lines = summary({"default": Cells(_cells(False))}, PAPER, PAIRING, _study(None))
    last = lines[-1]
    assert last.startswith("No set-up in the scanned range reproduces all eight RMSE values")
    assert "EnKF-SR's advantage holds at no point" in last
    assert "supported in all four comparisons at 0 of 8 point-windows" in lines[-2]
    # scaled paper numbers: the advantage holds, the magnitude misses by the planted 30 %
    points = list(_study(None))
    points[0] = dataclasses.replace(points[0], cells=Cells(_cells(True, scale=1.3)))
    best = claims.best_match(Records(points), PAPER, PAIRING)
    assert best["best_with_sr_advantage"]["point"] == "r0.001-q0.0001-g1-dt0.01-w1,-1-th0.785,1.57"
    assert best["best_with_sr_advantage"]["deviation"] == pytest.approx(0.3, abs=0.01)
    assert not best["reproduced"]
    assert "misses by 30 %" in summary({}, PAPER, PAIRING, Records(points))[-1]


def test_summary_reference_ratios():
    cells = _cells(False)
    enkf = cells[0]
    refs = [("ekf", 300), ("pf", 3000)]
    half = _with(cells, _scaled(enkf, 0.5, "pf", 3000), _scaled(enkf, 1.0, "ekf", 300))
    line = [s for s in summary({"default": half}, PAPER, PAIRING, references=refs,
                               pf=("pf", 3000)) if s.startswith("Reference")][0]
    assert "PF with 3000 particles" in line and "EnKF 200 2.00 / 2.00, after the burn-in 2.00 / 2.00" in line
    assert "has not converged" not in line
    worse = _with(cells, _scaled(enkf, 3.0, "pf", 3000), _scaled(enkf, 1.0, "ekf", 300))
    line = [s for s in summary({"default": worse}, PAPER, PAIRING, references=refs,
                               pf=("pf", 3000)) if s.startswith("Reference")][0]
    assert "The particle filter has not converged here: its RMSE is 3.0 times the EKF's" in line


def test_the_pf_ratio_refuses_other_seeds():
    cells = _cells(False)
    pf = dataclasses.replace(_scaled(cells[0], 0.5, "pf", 3000), seeds=cells[0].seeds + 7)
    with pytest.raises(claims.SeedMismatch, match="not the first of the cell's"):
        claims.pf_ratio(cells[0], pf)


def test_claim_and_rmse_maps_print_every_cell_coloured_by_its_value():
    points = _study(LIKE)
    fixed = {"guess_omega_sd": 1.0, "dt": 0.01}
    page = maps.claim_map(points, "r_sd", "q_sd", fixed, "all steps", PAPER, PAIRING)
    panels = re.findall(r'<table class="armlib heat">.*?</table>', page)
    assert len(panels) == 8  # four claims, omega1 and omega2
    like = next(r for r in points if r.name == LIKE)
    first = claims.comparisons(PAIRING, time=False)[0]
    o = claims.evaluate(like.cells, first, score="rmse")
    assert o.verdict == "supported" and o.mean < 0
    # rows are q_sd from the top (0.001 first), columns r_sd: LIKE is the top row's right cell
    top = re.findall(r"<tr><th>([^<]*)</th>(.*?)</tr>", panels[0])[0]
    assert top[0] == "0.001"
    cells = re.findall(r'<td style="background:#(..)(..)(..);color:#(\w+);[^"]*">([^<]*)</td>',
                       top[1])
    red, _, blue, _, text = cells[1]
    assert o.low <= claims.paper_difference(PAPER, first) <= o.high  # planted: the paper's
    assert text == f"{o.mean * 1e3:+.2f} S+"
    assert int(blue, 16) > int(red, 16)  # below zero: blue
    flat = cells[0][4]  # 0.037 flat for both methods: no difference, not resolved
    assert flat.endswith("·") and abs(float(flat.split()[0])) < 0.05
    page = maps.rmse_map(points, "r_sd", "q_sd", fixed, "after the burn-in", 200,
                         PAIRING.methods, paper=PAPER)
    assert page.count('<table class="armlib heat">') == 4  # two methods, omega1 and omega2
    enkf = like.cells.get(method="enkf", ensemble_size=200)
    assert f">{enkf.scores['rmse_burn_in'][:, 2].mean():.4f}</td>" in page
    assert "EnKF N = 200: mean RMSE ω1 (rad/s); paper 0.02351" in page
    assert maps.rmse_map(points, "r_sd", "q_sd", {"dt": 0.5}, "all steps", 200,
                         PAIRING.methods) is None
    html = tables.dt_table(points, {"r_sd": 0.005, "q_sd": 0.001, "guess_omega_sd": 1.0, **X0},
                           PAIRING)
    assert "EnKF 200 RMSE ω1 / ω2" in html and "EnKF-SR − EnKF, N = 300 (×1e-3; ω1 / ω2)" in html
    assert html.count("supported") == 2 * 4 * 2  # both windows, four claims, both states


def test_study_points_maps_and_full():
    setup = params.load()
    pts = params.study_points(setup)
    s = setup.study_grid
    n = {k: len(getattr(s, k)) for k in ("r_sd", "q_sd", "guess_omega_sd", "dt", "omega0_1",
                                         "omega0_2", "theta0_1", "theta0_2")}
    # each map and scan shares the default point (every list holds the default's value)
    assert len(pts) == len(set(pts)) == (n["r_sd"] * n["q_sd"] + n["r_sd"] * (n["guess_omega_sd"] - 1)
                                         + (n["dt"] - 1) + (n["omega0_1"] * n["omega0_2"] - 1)
                                         + (n["theta0_1"] - 1) + (n["theta0_2"] - 1))
    assert params.default_point(setup) in pts
    full = dataclasses.replace(setup, study_grid=dataclasses.replace(s, grid="full"), _built={})
    assert len(params.study_points(full)) == int(np.prod(list(n.values())))
    v = params.variant(setup, dt=0.05, r_sd=0.01)
    assert v.scenario("free").steps == 200 and setup.scenario("free").steps == 1000
    assert v.noise.R[0, 0] == pytest.approx(1e-4) and setup.noise.R[0, 0] == 2.5e-5


def test_variant_sets_the_free_initial_state_per_joint():
    setup = params.load()
    v = params.variant(setup, omega0_2=-1.5, theta0_1=0.3)
    x0, old = v.scenario("free").x0, setup.scenario("free").x0
    np.testing.assert_array_equal(x0, [0.3, old[1], old[2], -1.5])
    np.testing.assert_array_equal(v.scenario("reach").x0, setup.scenario("reach").x0)
    assert params.default_point(v) == dataclasses.replace(
        params.default_point(setup), omega0_2=-1.5, theta0_1=0.3)


def test_study_groups_keep_initial_state_points_apart():
    from armlib.pipeline import plan

    setup = params.load()
    groups = plan.study_groups(setup)
    d = params.default_point(setup)
    assert sum(map(len, groups.values())) == len(params.study_points(setup))
    assert all(p.theta0_1 == d.theta0_1 and p.theta0_2 == d.theta0_2
               for name, pts in groups.items() if not name.endswith("theta0") for p in pts)
    assert [p for p in groups[f"dt{d.dt:g}-r{d.r_sd:g}"]
            if (p.omega0_1, p.omega0_2) != (d.omega0_1, d.omega0_2)] == []


CASES = [
    (lambda d: d["study"]["grid"].update(value="cube"), "key 'study.grid': got 'cube'; expected one of maps, full"),
    (lambda d: d["study"]["r_sd"].update(value=[0.001, -0.01]), "key 'study.r_sd': got [0.001, -0.01]; expected a list of positive numbers (a positive number) in rad"),
    (lambda d: d["study"]["q_sd"].update(unit="rad/s"), "key 'study.q_sd.unit': got 'rad/s'; expected 'rad/s per step'"),
    (lambda d: d["study"]["methods"].update(value=["enkf", "pf"]), "key 'study.methods': got ['enkf', 'pf']; expected names from enkf, enkf_sr (unknown: pf)"),
    (lambda d: d["study"]["dt"].update(value=[0.03]), "key 'study.dt': got [0.03]; expected time steps that divide the horizon (10.0 s)"),
    (lambda d: d["study"]["burn_in"].update(value=10.0), "key 'study.burn_in': got 10.0; expected less than the horizon"),
    (lambda d: d["study"]["seeds"].update(value=1), "key 'study.seeds': got 1; expected an integer >= 2 in runs"),
    (lambda d: d["calibration"]["start"].update(value=[0.5]), "key 'calibration.start': got [0.5]; expected 2 numbers, one per parameter (omega0_1, omega0_2)"),
    (lambda d: d["calibration"]["start"].update(value=[6.0, -1.0]), "key 'calibration.start': got [6.0, -1.0]; expected each start strictly between its bounds (omega0_1: 0.02 < 6.0 < 5.0)"),
    (lambda d: d["calibration"]["upper"].update(value=[5.0, 0.5]), "key 'calibration.lower': got [0.02, -5.0]; expected bounds of one sign, the fit keeps each parameter's sign (omega0_2: -5.0 and 0.5)"),
    (lambda d: d["calibration"]["lower"].update(value=[0.0, -5.0]), "key 'calibration.lower': got [0.0, -5.0]; expected a list of at most 7 nonzero numbers (a nonzero number)"),
    (lambda d: d["calibration"]["parameters"].update(value=["r_sd", "tau"]), "expected names from r_sd, q_sd, guess_omega_sd, theta0_1, theta0_2, omega0_1, omega0_2 (unknown: tau)"),
    (lambda d: d["study"]["omega0_2"].update(value=[-1.0, -1.0]), "key 'study.omega0_2': got [-1.0, -1.0]; expected a list of numbers, each once (repeated: -1.0)"),
    (lambda d: d["study"]["theta0_1"].update(unit="deg"), "key 'study.theta0_1.unit': got 'deg'; expected 'rad'"),
    (lambda d: d["references"]["pf_particles"].update(value=[300, 300]), "key 'references.pf_particles': got [300, 300]; expected a list of integers >= 2, each once (repeated: 300)"),
    (lambda d: d.pop("references"), "key 'references': missing"),
]


@pytest.mark.parametrize(("change", "expected"), CASES, ids=[c[1][:40] for c in CASES])
def test_bad_study_value_is_one_clear_line(tmp_path, change, expected):
    folder = tmp_path / "p"
    shutil.copytree(ROOT / "params", folder)
    data = yaml.safe_load((folder / "study.yaml").read_text())
    change(data)
    (folder / "study.yaml").write_text(yaml.safe_dump(data, sort_keys=False))
    with pytest.raises(params.ParamsError) as err:
        params.load(folder)
    message = str(err.value)
    assert "\n" not in message and message.startswith(f"{folder / 'study.yaml'}: ")
    assert expected in message


def test_predictions_test_the_papers_numbers_against_ours():
    found = claims.predictions(Cells(_cells(True)), PAPER, PAIRING, fitted=[("enkf", 200)])
    cells = [f for f in found if f.kind == "cell"]
    diffs = [f for f in found if f.kind == "difference"]
    assert len(cells) == 8 and len(diffs) == 8
    assert [f.role for f in cells].count("fitted") == 2
    assert all(f.reproduced and f.paper_in_single_runs for f in cells)
    assert all(abs(f.deviation) < 0.01 for f in diffs)
    # 30 % too high everywhere: no cell within 5 %, the differences 30 % off too
    high = claims.predictions(Cells(_cells(True, scale=1.3)), PAPER, PAIRING)
    assert not any(f.reproduced for f in high)
    assert all(abs(f.deviation) == pytest.approx(0.3, abs=0.01) for f in high)
    html = tables.predictions_table(found)
    assert "EnKF N = 200, RMSE ω1" in html and "fitted" in html and "predicted" in html
    line = [s for s in summary({"calibrated": Cells(_cells(True, scale=1.3))}, PAPER, PAIRING,
                               fitted=[("enkf", 200)])
            if s.startswith("Calibrated set-up, the paper's predicted Table 1")][0]
    assert "0 of 6 within 5 % — reproduced: none; not reproduced: EnKF-SR N = 200" in line


def test_pf_convergence_plateau():
    base = _cells(False)[0]
    flat = Cells([_scaled(base, f, "pf", n) for f, n in ((1.5, 1000), (1.04, 3000),
                                                         (1.0, 6000))])
    conv = claims.pf_convergence(flat)
    assert conv.counts == (1000, 3000, 6000) and conv.plateau
    assert conv.change["all steps"] == pytest.approx([-1 / 26, -1 / 26])
    assert "reached its plateau" in tables.pf_convergence_text(conv)
    steep = Cells([_scaled(base, f, "pf", n) for f, n in ((1.5, 1000), (1.1, 3000))])
    assert not claims.pf_convergence(steep).plateau
    assert "NOT converged" in tables.pf_convergence_text(claims.pf_convergence(steep))
    assert claims.pf_convergence(Cells(_cells(False))) is None
    shifted = Cell("pf", 6000, "free", base.seeds + 1, base.scores)
    with pytest.raises(claims.SeedMismatch, match="free: pf-1000, pf-6000 were not run on the "
                       "same first seeds"):
        claims.pf_convergence(Cells([_scaled(base, 1.5, "pf", 1000), shifted]))


def test_fit_diagnosis_says_bound_and_conditioning():
    fit = {"names": ["omega0_1", "omega0_2"], "at_bound": [False, True], "condition": 350.0,
           "near_singular": True, "residual": [0.001, -0.2]}
    text = tables.fit_diagnosis(fit)
    assert "On a bound" in text and "omega0_2" in text
    assert "condition number 350: near-singular (above 100)" in text
    assert "largest residual is 20 % (beyond 5 %)" in text
    ok = tables.fit_diagnosis(fit | {"at_bound": [False, False], "condition": 2.0,
                                     "near_singular": False})
    assert ok.startswith("No parameter ended on a bound.") and "well-conditioned" in ok
