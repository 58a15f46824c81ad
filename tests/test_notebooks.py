"""The committed notebooks: sources without outputs, generated from tools/, and each one runs by
hand from notebooks/ with its own defaults (as a user in Jupyter would)."""

import json
import subprocess
import sys
from pathlib import Path

import nbformat
import pytest

ROOT = Path(__file__).resolve().parents[1]
NOTEBOOKS = ("estimate.ipynb", "montecarlo.ipynb", "timing.ipynb", "report.ipynb")


@pytest.mark.parametrize("name", NOTEBOOKS)
def test_committed_without_outputs_and_with_a_parameters_cell(name):
    nb = nbformat.read(ROOT / "notebooks" / name, as_version=4)
    nbformat.validate(nb)
    code = [c for c in nb.cells if c.cell_type == "code"]
    assert all(c.outputs == [] and c.execution_count is None for c in code)
    assert sum("parameters" in c.metadata.get("tags", []) for c in code) == 1
    assert nb.metadata["kernelspec"]["name"] == "armlib"


def test_notebooks_match_their_generator(tmp_path):
    # tools/make_notebooks.py is where the cells are edited; the .ipynb must be its output.
    proc = subprocess.run([sys.executable, "-c", (
        "import sys, nbformat; sys.path.insert(0, 'tools'); import make_notebooks as m; "
        "from report_cells import REPORT; "
        f"out = {str(tmp_path)!r}; "
        "nbformat.write(m.notebook(m.ESTIMATE), out + '/estimate.ipynb'); "
        "nbformat.write(m.notebook(m.MONTECARLO), out + '/montecarlo.ipynb'); "
        "nbformat.write(m.notebook(m.TIMING), out + '/timing.ipynb'); "
        "nbformat.write(m.notebook(REPORT), out + '/report.ipynb')")],
        cwd=ROOT, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    for name in NOTEBOOKS:
        assert (json.loads((tmp_path / name).read_text())
                == json.loads((ROOT / "notebooks" / name).read_text())), name


def test_estimate_runs_by_hand_with_its_defaults(tmp_path):
    import papermill

    out = tmp_path / "out"
    # the defaults, except where outputs go and a shorter horizon to keep the test quick
    papermill.execute_notebook(str(ROOT / "notebooks" / "estimate.ipynb"),
                               str(tmp_path / "estimate.ipynb"), kernel_name="armlib",
                               cwd=str(ROOT / "notebooks"), progress_bar=False,
                               parameters={"output_dir": str(out), "duration": 0.5})
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["run"] == "free-enkf_sr-300" and metrics["steps"] == 50
    assert (out / "recording.rrd").exists() and (out / "trajectory.npz").exists()
