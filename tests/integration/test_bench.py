"""The benchmark runs (quick mode, no timing assertion) so that it cannot rot.

Its pipeline section (a whole build twice) is checked on the session's tiny build instead of a
build of its own: the same summary of the same kind of folder, a minute less of the suite.
"""

import importlib.util
import json
import math
import subprocess
import sys
from pathlib import Path

import pytest
from helpers import bench_module

ROOT = Path(__file__).resolve().parents[2]


def test_bench_quick_runs_and_writes_every_section(tmp_path):
    out = tmp_path / "bench.json"
    sections = [a for s in ("single", "scaling", "batch", "dapper", "observations", "online",
                            "chain")
                for a in ("--section", s)]
    proc = subprocess.run([sys.executable, str(ROOT / "bench" / "bench.py"), "--quick",
                           *sections, "--out", str(out)], capture_output=True, text=True,
                          timeout=600)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    data = json.loads(out.read_text())
    assert {"single", "scaling", "batch", "targets"} <= set(data)
    for method in ("enkf", "enkf_sr"):
        row = data["single"]["methods"][method]
        assert row["numba"]["median_us"] > 0 and row["plain_numpy"]["median_us"] > 0
        assert row["equal_to_per_step"]  # whole_run=False: the same bits, one call a step
        assert data["single"]["floor"]["total_us"][method] > 0  # the floor beside the total
    assert data["single"]["methods"]["enkf"]["filterpy"]["median_us"] > 0
    for method in ("enkf", "enkf_sr"):  # the online estimator's latency and its 1 kHz loop
        row = data["online"]["methods"][method]
        assert 0 < row["median_us"] <= row["p99_us"] <= row["max_us"]
        assert 0 <= row["loop"]["misses"] <= row["loop"]["steps"]
    assert any(t["target"].startswith("online enkf_sr step p99") for t in data["targets"])
    three = data["online"]["three_links"]  # the same estimator on the three-link human arm
    assert three["links"] == 3 and set(three["methods"]) == {"enkf", "enkf_sr"}
    assert all(0 < r["median_us"] <= r["p99_us"] <= r["max_us"]
               for r in three["methods"].values())
    for m, row in data["observations"]["points"].items():  # the analyses at a larger m
        assert {"numpy_enkf", "numpy_enkf_sr", "numba_enkf", "numba_enkf_sr",
                "plain_enkf"} <= set(row), m
        assert row["numba_over_plain"] > 0 and row["numpy_over_plain"] > 0
    assert any(t["target"].startswith("m = 4: the compiled enkf") for t in data["targets"])
    chain = data["chain"]  # the n-link chain's RK4 step against n: compiled, numpy, pinocchio
    assert chain["N"] > 0 and len(chain["links"]) >= 2
    assert set(chain["points"]) == {str(n) for n in chain["links"]}
    for row in chain["points"].values():
        for path in ("compiled", "numpy"):
            assert 0 < row[path]["min_us"] <= row[path]["median_us"] < math.inf
        assert all(0 < v < math.inf for v in row["ratios"].values())
        assert row["max_abs_diff_vs_compiled"]["numpy"] < 1e-12  # the same step
    assert set(chain["growth_exponent"]) == {"compiled", "one_thread", "numpy"}
    assert all(math.isfinite(g) for g in chain["growth_exponent"].values())
    assert chain["threads"] >= 1 and chain["parallel_members"] > 0
    steps = chain["filter_step"]  # the enkf filter step against n: whole run, per step, numpy
    assert set(steps["points"]) == {str(n) for n in chain["links"]}
    for n, row in steps["points"].items():
        paths = {"whole", "per_step", "numpy"} | ({"two_link"} if n == "2" else set())
        assert paths <= set(row), n
        assert all(0 < row[p]["min_us"] <= row[p]["median_us"] < math.inf for p in paths)
        assert set(row["ratios"]) == {f"{p}_over_whole" for p in paths - {"whole"}}
    assert set(steps["growth_exponent"]) == {"whole", "per_step", "numpy"}
    if importlib.util.find_spec("pinocchio"):  # a test dependency: its loop runs at n = 3 and 7
        assert chain["pinocchio_links"] == [3, 7] and "version" in chain["pinocchio"]
        for n in ("3", "7"):
            row = chain["points"][n]
            assert 0 < row["pinocchio"]["min_us"] < math.inf
            assert 0 < row["ratios"]["pinocchio_over_compiled"] < math.inf
            assert 0 < row["ratios"]["pinocchio_over_one_thread"] < math.inf
            assert row["max_abs_diff_vs_compiled"]["pinocchio"] < 1e-10
        assert any(t["target"].startswith("chain RK4 compiled") for t in data["targets"])
    assert "PASS" in proc.stdout or "FAIL" in proc.stdout


def test_bench_pipeline_summary_of_a_build(built, capsys):
    _, out, _ = built
    summary = bench_module("bench").pipeline_summary(out, 60.0, 1.0, quick=True)
    split = summary["work_seconds"]
    assert split["simulation and filtering"] > 0 and split["report rendering"] > 0
    assert split["kernel start-up and papermill"] > 0
    timings = json.loads((out / "timings.json").read_text())
    assert summary["executions"] == len(timings["executions"])
    assert summary["study"]["executions"] == sum(k.startswith("study/")
                                                 for k in timings["executions"])
    assert summary["study"]["executions"] > 0
    groups = summary["group_seconds"]  # the multi-DOF study's and the closed loop's shares
    assert {"runs", "mc", "study", "dof", "closedloop", "calibration", "report"} <= set(groups)
    assert sum(groups.values()) == pytest.approx(sum(timings["executions"].values()))
    assert groups["dof"] == pytest.approx(sum(v for k, v in timings["executions"].items()
                                              if k.startswith("dof/")))
    printed = capsys.readouterr().out
    assert "nothing changed 1.00 s" in printed and "by execution group" in printed
