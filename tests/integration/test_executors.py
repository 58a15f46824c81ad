"""A slot's kernel is kept for its next execution and reset for it: the same kernel process,
an empty namespace, the new working folder; also when the last execution's folder is gone (a
Dask task runs in a temporary folder, removed after it: the reset used to fail there, and every
task on a worker started a kernel of its own). A Monte Carlo cell run in a kept kernel, after
another cell, equals the same cell run in a kernel of its own bit for bit."""

import shutil

import jupytext
import nbformat
import numpy as np
from helpers import DURATION, tiny_params

from armlib.pipeline import params, plan
from armlib.pipeline.executors import LocalExecutor


def _notebook(*sources: str) -> nbformat.NotebookNode:
    nb = nbformat.v4.new_notebook()
    nb.cells = [nbformat.v4.new_code_cell(s) for s in sources]
    nb.metadata["kernelspec"] = {"name": "armlib", "display_name": "Python (armlib)",
                                 "language": "python"}
    return nb


def _output(path) -> str:
    return nbformat.read(path, as_version=4).cells[-1].outputs[0]["text"].strip()


def test_a_kept_kernel_is_reset_even_after_its_folder_was_removed(tmp_path):
    executor = LocalExecutor(1)
    try:
        first, second = tmp_path / "first", tmp_path / "second"
        first.mkdir()
        second.mkdir()
        executor.execute(_notebook("left = 1", "import os; print(os.getpid())"),
                         first / "out.ipynb", {}, first, name="first")
        pid = _output(first / "out.ipynb")
        shutil.rmtree(first)
        executor.execute(_notebook("import os\nprint(os.getpid(), os.getcwd(), "
                                   "'left' in globals())"),
                         second / "out.ipynb", {}, second, name="second")
        assert _output(second / "out.ipynb") == f"{pid} {second} False"
    finally:
        executor.close()


def _cell(executor: LocalExecutor, job: plan.Job, folder) -> dict[str, bytes]:
    """Execute Monte Carlo ``job`` into ``folder``: its arrays' bytes, timings left out."""
    folder.mkdir()
    executor.execute(jupytext.read(job.notebook), folder / job.executed_name,
                     job.parameters | {"output_dir": str(folder), "inputs_hash": job.inputs_hash},
                     plan.NOTEBOOKS, name=job.name)
    with np.load(folder / "mc.npz") as found:
        return {k: found[k].tobytes() for k in found.files if not k.endswith("seconds")}


def test_a_cell_in_a_kept_kernel_equals_it_in_a_kernel_of_its_own(tmp_path):
    folder = tiny_params(tmp_path / "params")
    jobs = {j.name: j for j in plan.jobs(params.load(folder, duration=DURATION), DURATION)}
    cell, before = jobs["mc-enkf-20"], jobs["mc-enkf_sr-30"]
    fresh, kept = LocalExecutor(1, reuse=False), LocalExecutor(1)
    try:
        alone = _cell(fresh, cell, tmp_path / "alone")
        _cell(kept, before, tmp_path / "before")
        first = [km.provisioner.pid for km in kept._kept.values()]
        after = _cell(kept, cell, tmp_path / "after")
        assert [km.provisioner.pid for km in kept._kept.values()] == first  # the same kernel
    finally:
        kept.close()
    assert sorted(alone) == sorted(after) and all(alone[k] == after[k] for k in alone)
