"""The report's tables from synthetic Monte Carlo results with planted differences."""

import numpy as np
import pytest

from armlib.pipeline import report

PAPER = {"table1": {"enkf-200": {"rmse_omega1": 0.02351, "rmse_omega2": 0.0352, "time": 4.372},
                    "enkf_sr-200": {"rmse_omega1": 0.0201, "rmse_omega2": 0.0315, "time": 4.721},
                    "enkf-300": {"rmse_omega1": 0.02247, "rmse_omega2": 0.03309, "time": 6.845},
                    "enkf_sr-300": {"rmse_omega1": 0.0195, "rmse_omega2": 0.02883,
                                    "time": 7.213}}}


def _mc(shift_sr: float, shift_300: float, seeds: int = 60):
    rng = np.random.default_rng(0)
    base = 0.04 + 0.004 * rng.standard_normal((seeds, 4))  # per-seed difficulty, shared
    out = {}
    for m, sr in (("enkf", 0.0), ("enkf_sr", shift_sr)):
        for n, big in ((200, 0.0), (300, shift_300)):
            rmse = base + sr + big + 1e-5 * rng.standard_normal((seeds, 4))
            secs = 0.03 + (0.01 if m == "enkf_sr" else 0) + (0.005 if n == 300 else 0)
            out[f"{m}-{n}"] = ({}, {"free/rmse": rmse, "free/seeds": np.arange(seeds),
                                    "free/accuracy": 100 * (1 - rmse / 0.5),
                                    "free/seconds": secs + 1e-4 * rng.standard_normal(7)})
    return out


def test_html_table_escapes_unless_raw():
    html = report.html_table(["a"], [["<script>x</script>"], [report.Raw("<b>ok</b>")]])
    assert "&lt;script&gt;" in html and "<b>ok</b>" in html


def test_mc_table_shows_interval_and_paper():
    html = report.mc_table1(_mc(-0.003, -0.001), PAPER, "free", ["enkf", "enkf_sr"], [200, 300])
    assert "EnKF-SR, N = 300" in html and "<i>paper 0.0195</i>" in html
    assert "Monte Carlo over 60 seeds" in html
    assert "accuracy ω1, ω2 (%; the paper: &gt; 96)" in html


@pytest.mark.parametrize(("shift_sr", "shift_300", "sr_verdict", "size_verdict"), [
    (-0.003, -0.001, "supported", "supported"),
    (+0.003, +0.001, "contradicted", "contradicted"),
    (0.0, 0.0, "not resolved at this number of seeds", "not resolved at this number of seeds"),
])
def test_claims_on_planted_paired_differences(shift_sr, shift_300, sr_verdict, size_verdict):
    _, rows = report.claims(_mc(shift_sr, shift_300), "free", (200, 300), PAPER)
    by = {r["claim"]: r for r in rows}
    assert by["EnKF-SR has lower RMSE ω1 than EnKF (N = 200)"]["verdict"] == sr_verdict
    assert by["300 members give lower RMSE ω2 than 200 (EnKF-SR)"]["verdict"] == size_verdict
    assert by["EnKF-SR takes longer than EnKF (N = 300)"]["verdict"] == "supported"
    row = by["EnKF-SR has lower RMSE ω1 than EnKF (N = 200)"]
    assert row["paper_difference"] == pytest.approx(0.0201 - 0.02351)
    if shift_sr:
        assert row["mean"] == pytest.approx(shift_sr, abs=1e-5)


def test_claims_refuse_unpaired_seeds():
    mc = _mc(0.0, 0.0)
    mc["enkf-300"][1]["free/seeds"] = mc["enkf-300"][1]["free/seeds"] + 1
    with pytest.raises(ValueError, match="not run on the same seeds"):
        report.claims(mc, "free")


def test_sweep_figure_draws_every_method():
    fig = report.sweep_figure(_mc(-0.001, 0.0), "free", PAPER)
    assert len(fig.axes) == 3 and len(fig.axes[2].lines) >= 2


def test_a_narrow_interval_is_printed_with_enough_decimals_to_show_it():
    # calibrated set-ups give paired differences of 1e-7 rad/s: five decimals print zeros
    assert report._digits(5, 1e-3) == 5 and report._digits(5, 1e-5) == 5
    assert report._digits(5, 2e-7) == 8
    assert f"{-1.2e-7:+.{report._digits(5, 6e-8)}f}" == "-0.000000120"
    assert report._digits(4, 0.0) == 4 and report._digits(4, float("nan")) == 4


@pytest.mark.parametrize("key", ["numba", "fast"])  # bench.json's key now, and before
def test_bench_table_reads_the_numba_path_s_times(key):
    row = {key: {"min_us": 12.5, "median_us": 13.0},
           "numpy": {"min_us": 250.0, "median_us": 260.0}, "plain_numpy": {"median_us": 90.0}}
    bench = {"single": {"N": 300, "methods": {"enkf": row}},
             "batch": {"B": 4, "methods": {"enkf": {key: {"min_us": 7.25, "median_us": 8.0}}}}}
    html = report.bench_table(bench)
    assert "<td>12.5</td>" in html and "<td>250.0</td>" in html and "<td>90.0</td>" in html
    assert "<td>7.2</td>" in html
