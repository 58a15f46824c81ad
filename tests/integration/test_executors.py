"""A slot's kernel is kept for its next execution and reset for it: the same kernel process,
an empty namespace, the new working folder; also when the last execution's folder is gone (a
Dask task runs in a temporary folder, removed after it: the reset used to fail there, and every
task on a worker started a kernel of its own)."""

import shutil

import nbformat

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
