"""Where a notebook execution runs: in this process (a papermill kernel on this machine), or as
a task on a Dask cluster.

Both write the executed notebook and its outputs into a folder the driver gave them; the driver
then checks, records and installs that folder the same way whichever ran it. A Dask task
carries everything it needs (the notebook, its parameters, the params/ files) and returns the
finished folder's files as bytes: the workers need the same environment (armlib and its
kernel installed), not a shared file system. A notebook that fails on a worker comes back as a
result, not as an exception (so Dask does not retry a deterministic failure); a worker that dies
makes Dask run the task again elsewhere.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path
from typing import Any

__all__ = ["DaskExecutor", "LocalExecutor", "NotebookFailed", "execute_remotely"]

KERNEL = "armlib"


class NotebookFailed(RuntimeError):
    """A notebook raised: the message is papermill's (its last line names the error)."""


def _papermill(notebook: Any, output: Path, parameters: dict[str, Any], cwd: Path) -> None:
    import papermill

    papermill.execute_notebook(notebook, str(output), parameters=parameters, kernel_name=KERNEL,
                               cwd=str(cwd), progress_bar=False, log_output=False)


class LocalExecutor:
    """Executions in this process, ``slots`` at a time."""

    def __init__(self, slots: int):
        self.slots = max(1, slots)
        self.overheads: list[float] = []

    def describe(self) -> str:
        return f"{self.slots} side by side"

    def execute(self, notebook: Any, output: Path, parameters: dict[str, Any],
                cwd: Path) -> None:
        """Run ``notebook`` (a NotebookNode) into ``output`` (its folder gets the outputs)."""
        _papermill(notebook, output, parameters, cwd)

    def cancel(self) -> None:
        """Nothing to cancel: the driver stops the local kernels itself."""

    def close(self) -> None:
        pass


def execute_remotely(notebook_json: str, executed_name: str, parameters: dict[str, Any],
                     params_files: dict[str, bytes]) -> dict[str, Any]:
    """The Dask task: run a notebook in a temporary folder on the worker and return
    ``{"error": None or papermill's message, "files": {relative path: bytes}, "seconds": the
    notebook's own time on the worker}``."""
    import nbformat
    import papermill

    with tempfile.TemporaryDirectory(prefix="armlib-task-") as tmp:
        root = Path(tmp)
        (root / "params").mkdir()
        for name, data in params_files.items():
            (root / "params" / name).write_bytes(data)
        out = root / "out"
        out.mkdir()
        parameters = parameters | {"params_dir": str(root / "params"), "output_dir": str(out)}
        error, start = None, time.perf_counter()
        try:
            _papermill(nbformat.reads(notebook_json, as_version=4), out / executed_name,
                       parameters, root)
        except papermill.PapermillExecutionError as err:
            error = str(err)
        seconds = time.perf_counter() - start
        files = {str(p.relative_to(out)): p.read_bytes() for p in sorted(out.rglob("*"))
                 if p.is_file()}
    return {"error": error, "files": files, "seconds": seconds}


class DaskExecutor:
    """Executions as tasks on the Dask cluster at ``address`` (e.g. tcp://127.0.0.1:8786)."""

    def __init__(self, address: str, params_dir: Path, retries: int = 3):
        from distributed import Client

        self.client = Client(address, timeout="20s")
        self.params_files = {p.name: p.read_bytes() for p in sorted(Path(params_dir).glob("*"))
                             if p.is_file()}
        self.retries = retries
        self.futures: set = set()
        self.slots = max(1, sum(self.client.nthreads().values()))
        self.overheads: list[float] = []  # per task: its wall time here minus the notebook's

    def describe(self) -> str:
        workers = len(self.client.nthreads())
        return f"on the Dask cluster {self.client.scheduler.address} ({workers} workers, " \
               f"{self.slots} threads)"

    def execute(self, notebook: Any, output: Path, parameters: dict[str, Any],
                cwd: Path) -> None:
        import nbformat

        parameters = {k: v for k, v in parameters.items()
                      if k not in ("params_dir", "output_dir")}
        future = self.client.submit(execute_remotely, nbformat.writes(notebook), output.name,
                                    parameters, self.params_files, pure=False,
                                    retries=self.retries)
        self.futures.add(future)
        start = time.perf_counter()
        try:
            result = future.result()
        finally:
            self.futures.discard(future)
        self.overheads.append(time.perf_counter() - start - result["seconds"])
        for name, data in result["files"].items():
            path = output.parent / name
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_bytes(data)
        if result["error"] is not None:
            raise NotebookFailed(result["error"])

    def cancel(self) -> None:
        if self.futures:
            self.client.cancel(list(self.futures), force=True)

    def close(self) -> None:
        self.client.close()
