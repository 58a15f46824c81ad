"""Where a notebook execution runs: in this process (a papermill kernel on this machine), or as
a task on a Dask cluster.

Both write the executed notebook and its outputs into a folder the driver gave them; the driver
then checks, records and installs that folder the same way whichever ran it. A Dask task
carries everything it needs (the notebook, its parameters, the params/ files) and returns the
finished folder's files as bytes: the workers need the same environment (armlib and its
kernel installed), not a shared file system. A notebook that fails on a worker comes back as a
result, not as an exception (so Dask does not retry a deterministic failure); a worker that dies
makes Dask run the task again elsewhere.

Locally each slot (a thread of the driver's pool) keeps one kernel and runs its executions in
it one after the other: a kernel's start and its imports (numpy, matplotlib, numba's cached
kernels: about 4 s of the 5-7 s of a small execution) are paid once per slot, not once per
execution. Before each execution but a kernel's first, a prelude resets it: a new IPython session
(an empty namespace, execution counts from 1 again), the figures closed, the working folder set.
The numbers cannot depend on what ran before: every notebook builds its problem from its
parameters and its own seeded Generators. A kernel in which an execution failed, or that was
stopped, is discarded; the slot's next execution starts a new one. ``reuse=False`` (``python -m
armlib.pipeline report --fresh-kernels``) gives every execution a kernel of its own.

The executor knows which kernel (process id) runs which execution, marks each kernel (its
environment's ``ARMLIB_EXECUTION`` names the execution it was started for), and can stop one
execution (its deadline) or all of them (Ctrl-C, SIGTERM) by killing the kernel and its
descendants (psutil). A killed kernel makes papermill raise at once (nbclient polls the
kernel's process); a stopped (SIGSTOP) one still dies from SIGKILL. On a Dask cluster the same
holds on each worker: cancelling a running task does not stop it, so a task past its deadline
(or every running one, at Ctrl-C) is also stopped where it runs (``stop_remotely``, sent to the
workers with ``Client.run``).
"""

from __future__ import annotations

import atexit
import os
import signal
import socket
import tempfile
import threading
import time
from pathlib import Path
from typing import Any
from urllib.parse import urlparse

import psutil

__all__ = ["DaskExecutor", "ExecutionTimedOut", "LocalExecutor", "NotebookFailed",
           "execute_remotely", "kill_tree", "running_remotely", "stop_remotely"]

KERNEL = "armlib"
#: The environment variable that names a local kernel's execution.
EXECUTION_VARIABLE = "ARMLIB_EXECUTION"


class NotebookFailed(RuntimeError):
    """A notebook raised: the message is papermill's (its last line names the error)."""


class ExecutionTimedOut(RuntimeError):
    """An execution ran past its deadline and was stopped (its kernel killed)."""

    def __init__(self, seconds: float):
        super().__init__(f"exceeded {seconds:.0f} s")
        self.seconds = seconds


def _papermill(notebook: Any, output: Path, parameters: dict[str, Any], cwd: Path,
               **engine: Any) -> None:
    import papermill

    papermill.execute_notebook(notebook, str(output), parameters=parameters, kernel_name=KERNEL,
                               cwd=str(cwd), progress_bar=False, log_output=False, **engine)


#: Run in a reused kernel before its next execution (not stored in the executed notebook).
#: The working folder first: the last execution's may be gone (a Dask task's temporary folder
#: is), and IPython's reset fails in a folder that no longer exists.
PRELUDE = """\
__import__("os").chdir({cwd!r})
get_ipython().reset(new_session=True)
import matplotlib.pyplot as _plt
_plt.close("all")
del _plt
"""


def _start_kernel(name: str, cwd: Path) -> Any:
    """A started kernel (an AsyncKernelManager) marked as execution ``name``'s."""
    from jupyter_client.manager import AsyncKernelManager
    from jupyter_core.utils import run_sync

    km = AsyncKernelManager(kernel_name=KERNEL)
    run_sync(km.start_kernel)(env={**os.environ, EXECUTION_VARIABLE: name}, cwd=str(cwd))
    return km


def _alive(km: Any) -> bool:
    """Whether a kernel's process is still running."""
    process = getattr(km.provisioner, "process", None)
    return process is not None and process.poll() is None


def _prelude(km: Any, cwd: Path, timeout: float = 60.0) -> None:
    """Reset a used kernel for its next execution (``PRELUDE``). RuntimeError if it fails, if
    the kernel dies meanwhile (as soon as it does: a killed kernel is not waited for) or does
    not answer within ``timeout`` seconds."""
    import queue

    kc = km.blocking_client()
    kc.start_channels()
    try:
        msg_id = kc.execute(PRELUDE.format(cwd=str(cwd)), store_history=False,
                            allow_stdin=False)
        end = time.monotonic() + timeout
        while True:
            if not _alive(km):
                raise RuntimeError("the kernel died")
            if time.monotonic() > end:
                raise RuntimeError(f"the kernel did not answer within {timeout:g} s")
            try:
                reply = kc.get_shell_msg(timeout=0.2)
            except queue.Empty:
                continue
            if reply["parent_header"].get("msg_id") == msg_id:
                break
    finally:
        kc.stop_channels()
    if reply["content"]["status"] != "ok":
        raise RuntimeError(f"the kernel's reset failed: {reply['content'].get('evalue')}")


def _shutdown(km: Any) -> None:
    """Kill a kernel and its descendants, reap it and remove its connection file."""
    from jupyter_core.utils import run_sync

    if km.provisioner is not None:
        kill_tree(km.provisioner.pid)
    try:
        run_sync(km.shutdown_kernel)(now=True)
    except Exception:  # noqa: BLE001 - killed already; what is left to clean does not matter
        pass


def kill_tree(pid: int) -> None:
    """SIGKILL process ``pid`` and every descendant of it (children first listed, so none is
    orphaned unseen); processes already gone are skipped."""
    try:
        root = psutil.Process(pid)
        procs = [root, *root.children(recursive=True)]
    except psutil.Error:
        return
    for proc in procs:
        try:
            proc.send_signal(signal.SIGKILL)
        except psutil.Error:
            pass


class LocalExecutor:
    """Executions in this process, ``slots`` at a time: each thread that calls ``execute``
    keeps its kernel for its next executions (``reuse``; else a kernel per execution)."""

    def __init__(self, slots: int, reuse: bool = True):
        self.slots = max(1, slots)
        self.reuse = reuse
        self.overheads: list[float] = []
        self._lock = threading.Lock()
        self._kernels: dict[str, int] = {}  # execution name -> its kernel's process id
        self._stopped: set[str] = set()     # executions to stop (their kernels killed)
        self._cancelled = False
        self._kept: dict[int, Any] = {}     # thread id -> its kernel, kept after an execution

    def describe(self) -> str:
        return f"{self.slots} side by side"

    def _kernel(self, name: str, cwd: Path) -> Any:
        """This thread's kernel, reset for execution ``name`` (a new one if it has none or
        its reset fails), registered as ``name``'s (killed at once if that is stopped)."""
        thread = threading.get_ident()
        with self._lock:
            km = self._kept.get(thread)
        if km is not None:  # it has run an execution: reset it
            self._register(name, km)
            try:
                _prelude(km, cwd)
            except Exception:  # noqa: BLE001 - a kernel that cannot be reset is replaced
                self._discard(thread)
                km = None
        if km is None:
            with self._lock:
                if self._cancelled or name in self._stopped:
                    raise RuntimeError(f"execution {name} was stopped")
            km = _start_kernel(name, cwd)
            with self._lock:
                self._kept[thread] = km
            self._register(name, km)
        return km

    def _register(self, name: str, km: Any) -> None:
        with self._lock:
            self._kernels[name] = km.provisioner.pid
            kill = name in self._stopped or self._cancelled
        if kill:
            kill_tree(km.provisioner.pid)

    def _discard(self, thread: int) -> None:
        with self._lock:
            km = self._kept.pop(thread, None)
        if km is not None:
            _shutdown(km)

    def stop(self, name: str) -> None:
        """Stop execution ``name``: kill its kernel (now, or as soon as it has started)."""
        with self._lock:
            self._stopped.add(name)
            pid = self._kernels.get(name)
        if pid is not None:
            kill_tree(pid)

    def kernels(self) -> dict[str, int]:
        """The running executions' kernels: name -> process id."""
        with self._lock:
            return dict(self._kernels)

    def execute(self, notebook: Any, output: Path, parameters: dict[str, Any],
                cwd: Path, *, name: str = "notebook", timeout: float | None = None) -> None:
        """Run ``notebook`` (a NotebookNode) into ``output`` (its folder gets the outputs) as
        execution ``name``. Past ``timeout`` seconds its kernel is killed and
        ExecutionTimedOut raised (the output notebook is written up to the cell that ran)."""
        timer = None
        if timeout is not None:
            timer = threading.Timer(timeout, self.stop, (name,))
            timer.daemon = True
            timer.start()
        ok = False
        try:
            km = self._kernel(name, cwd)
            _papermill(notebook, output, parameters, cwd, km=km)
            ok = True
        except BaseException as err:
            with self._lock:
                timed_out = name in self._stopped and not self._cancelled
            if timed_out and timeout is not None:
                raise ExecutionTimedOut(timeout) from err
            raise
        finally:
            if timer is not None:
                timer.cancel()
            with self._lock:
                self._kernels.pop(name, None)
                self._stopped.discard(name)
            if not (ok and self.reuse):
                self._discard(threading.get_ident())

    def cancel(self) -> None:
        """Kill every running execution's kernel (and any that starts from now on)."""
        with self._lock:
            self._cancelled = True
            pids = list(self._kernels.values())
        for pid in pids:
            kill_tree(pid)

    def close(self) -> None:
        """Shut down the kernels kept for later executions."""
        with self._lock:
            kept, self._kept = list(self._kept.values()), {}
        for km in kept:
            _shutdown(km)


_WORKER: LocalExecutor | None = None  # a Dask worker's kernels, kept for its next tasks
_WORKER_LOCK = threading.Lock()


def _worker_executor() -> LocalExecutor:
    """This process's executor for Dask tasks: each worker thread keeps its kernel (which ends
    with the worker: a kernel exits when its parent process is gone)."""
    global _WORKER
    with _WORKER_LOCK:
        if _WORKER is None:
            _WORKER = LocalExecutor(1)
            atexit.register(_WORKER.close)
        return _WORKER


def running_remotely() -> list[str]:
    """Run on a Dask worker (``Client.run``): the executions this worker's kernels run now."""
    return sorted(_WORKER.kernels()) if _WORKER is not None else []


def stop_remotely(names: list[str] | None = None) -> list[str]:
    """Run on a Dask worker (``Client.run``): stop the executions ``names`` (None: every one)
    that this worker runs, their kernels killed. Returns the names it stopped. Cancelling a
    task does not stop a running one: this does."""
    if _WORKER is None:
        return []
    running = [n for n in _WORKER.kernels() if names is None or n in names]
    for name in running:
        _WORKER.stop(name)
    return running


def execute_remotely(notebook_json: str, executed_name: str, parameters: dict[str, Any],
                     params_files: dict[str, bytes], name: str = "notebook") -> dict[str, Any]:
    """The Dask task: run a notebook in a temporary folder on the worker (in the worker
    thread's kernel, reset, as locally) as execution ``name`` and return ``{"error": None or
    papermill's message, "files": {relative path: bytes}, "seconds": the notebook's own time
    on the worker}``."""
    import nbformat
    import papermill

    with tempfile.TemporaryDirectory(prefix="armlib-task-") as tmp:
        root = Path(tmp)
        (root / "params").mkdir()
        for file, data in params_files.items():
            (root / "params" / file).write_bytes(data)
        out = root / "out"
        out.mkdir()
        parameters = parameters | {"params_dir": str(root / "params"), "output_dir": str(out)}
        error, start = None, time.perf_counter()
        try:
            _worker_executor().execute(nbformat.reads(notebook_json, as_version=4),
                                       out / executed_name, parameters, root, name=name)
        except papermill.PapermillExecutionError as err:
            error = str(err)
        seconds = time.perf_counter() - start
        files = {str(p.relative_to(out)): p.read_bytes() for p in sorted(out.rglob("*"))
                 if p.is_file()}
    return {"error": error, "files": files, "seconds": seconds}


def _probe(address: str, timeout: float = 5.0) -> None:
    """Raise OSError at once if nothing listens at the TCP ``address`` (tcp://HOST:PORT): a
    refused connection is known in a millisecond, while the Dask client retries it for its
    whole timeout. Other protocols are left to the client."""
    url = urlparse(address)
    if url.scheme == "tcp" and url.hostname and url.port:
        socket.create_connection((url.hostname, url.port), timeout=timeout).close()


class DaskExecutor:
    """Executions as tasks on the Dask cluster at ``address`` (e.g. tcp://127.0.0.1:8786)."""

    def __init__(self, address: str, params_dir: Path, retries: int = 3):
        from distributed import Client

        _probe(address)
        self.client = Client(address, timeout="20s")
        self.params_files = {p.name: p.read_bytes() for p in sorted(Path(params_dir).glob("*"))
                             if p.is_file()}
        self.retries = retries
        self.futures: dict = {}  # the running tasks' futures -> their executions' names
        self.slots = max(1, sum(self.client.nthreads().values()))
        self.overheads: list[float] = []  # per task: its wall time here minus the notebook's

    def describe(self) -> str:
        workers = len(self.client.nthreads())
        return f"on the Dask cluster {self.client.scheduler.address} ({workers} workers, " \
               f"{self.slots} threads)"

    def execute(self, notebook: Any, output: Path, parameters: dict[str, Any],
                cwd: Path, *, name: str = "notebook", timeout: float | None = None) -> None:
        """Run ``notebook`` as a task; past ``timeout`` seconds the task is cancelled and
        ExecutionTimedOut raised."""
        import nbformat

        parameters = {k: v for k, v in parameters.items()
                      if k not in ("params_dir", "output_dir")}
        future = self.client.submit(execute_remotely, nbformat.writes(notebook), output.name,
                                    parameters, self.params_files, name, pure=False,
                                    retries=self.retries)
        self.futures[future] = name
        start = time.perf_counter()
        try:
            result = future.result(timeout=timeout)
        except TimeoutError as err:  # distributed's TimeoutError is the builtin one
            self.client.cancel([future], force=True)
            self._stop_on_workers([name])
            raise ExecutionTimedOut(timeout or 0.0) from err
        finally:
            self.futures.pop(future, None)
        self.overheads.append(time.perf_counter() - start - result["seconds"])
        for file, data in result["files"].items():
            path = output.parent / file
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_bytes(data)
        if result["error"] is not None:
            raise NotebookFailed(result["error"])

    def _stop_on_workers(self, names: list[str]) -> None:
        """Kill the kernels that run ``names`` on whichever worker runs them (a cancelled task
        goes on running); a worker that does not answer is left as it is."""
        try:
            self.client.run(stop_remotely, names, wait=True, on_error="ignore")
        except Exception:  # noqa: BLE001 - the cluster is gone or unreachable: nothing to stop
            pass

    def cancel(self) -> None:
        names = list(self.futures.values())
        if names:
            self.client.cancel(list(self.futures), force=True)
            self._stop_on_workers(names)

    def close(self) -> None:
        self.client.close()
