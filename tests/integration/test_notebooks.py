"""The notebook sources: jupytext percent-format .py files with one parameters cell, opened as
notebooks; each runs by hand from notebooks/ with its own defaults (as in Jupyter) and checks its
parameters before it simulates anything."""

import json
from pathlib import Path

import jupytext
import papermill
import pytest

ROOT = Path(__file__).resolve().parents[2]
SOURCES = ("estimate.py", "montecarlo.py", "timing.py", "report.py", "study.py", "calibration.py",
           "explore.py", "dof.py", "closedloop.py")


def test_only_py_sources_are_committed():
    assert sorted(p.name for p in (ROOT / "notebooks").iterdir()
                  if p.suffix in (".py", ".ipynb")) == sorted(SOURCES)


@pytest.mark.parametrize("name", SOURCES)
def test_source_reads_as_a_notebook_with_one_parameters_cell(name):
    nb = jupytext.read(ROOT / "notebooks" / name)
    code = [c for c in nb.cells if c.cell_type == "code"]
    assert sum("parameters" in c.metadata.get("tags", []) for c in code) == 1
    assert nb.metadata["kernelspec"]["name"] == "armlib"
    assert any(c.cell_type == "markdown" for c in nb.cells)


def _run(tmp_path, **parameters):
    nb = jupytext.read(ROOT / "notebooks" / "estimate.py")
    return papermill.execute_notebook(nb, str(tmp_path / "estimate.ipynb"),
                                      kernel_name="armlib", cwd=str(ROOT / "notebooks"),
                                      progress_bar=False, parameters=parameters)


def test_estimate_runs_by_hand_with_its_defaults(tmp_path):
    out = tmp_path / "out"
    # the defaults, except where outputs go and a shorter horizon to keep the test quick
    _run(tmp_path, output_dir=str(out), duration=0.5)
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["run"] == "free-enkf_sr-300" and metrics["steps"] == 50
    assert (out / "recording.rrd").exists() and (out / "trajectory.npz").exists()


@pytest.mark.parametrize(("parameters", "message"), [
    ({"ensemble_size": 1}, "notebook parameters: key 'ensemble_size': got 1; expected an "
                           "integer >= 2 in members"),
    ({"method": "lstm"}, "notebook parameters: key 'method': got 'lstm'; expected one of"),
    ({"duration": 0.015}, "notebook parameters: key 'duration': got 0.015; expected a whole "
                          "number of time steps of dt = 0.01 s"),
])
def test_bad_notebook_parameters_fail_at_once_and_leave_no_folder(tmp_path, parameters,
                                                                   message):
    out = tmp_path / "out"
    with pytest.raises(papermill.PapermillExecutionError) as err:
        _run(tmp_path, output_dir=str(out), **parameters)
    assert err.value.ename == "ParamsError" and message in err.value.evalue
    assert not out.exists()
