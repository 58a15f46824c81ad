"""The report pipeline: params -> papermill-executed notebooks -> recordings -> report.html.

    python -m armlib.pipeline report [--params DIR] [--out DIR] [--jobs N] [--duration S]
                                     [--keep-going] [--execution-timeout S]

Every run of ``params/runs.yaml`` is one papermill execution of ``notebooks/estimate.py`` (a
jupytext percent-format notebook) into ``OUT/runs/NAME/`` (the executed ``estimate.ipynb``,
``metrics.json``, ``trajectory.npz``, ``recording.rrd``); every Monte Carlo cell one of
``montecarlo.py``; the filter timing one of ``timing.py``; then ``report.py`` is executed and
exported to ``OUT/report.html``.

Incremental: an execution runs again only when its inputs hash changed (its parameters, its
notebook's text and the armlib code that notebook imports; see ``sources``) or when its folder
no longer matches the manifest it was installed with (a file missing, truncated or edited).
Each execution writes into a fresh temporary folder under ``OUT/.tmp`` and is moved into place
only when complete, so a failed or interrupted run leaves every earlier result intact. One
pipeline at a time may work on ``OUT`` (a lock); Ctrl-C or SIGTERM stop the running kernels,
remove the temporary folders and leave the finished executions for the next build.

Each execution has a deadline (``--execution-timeout S``; by default ten times its time in the
last build, at least three minutes, or 30 minutes if it has none): past it its kernel is
killed, the build says ``error: run NAME exceeded S s`` and keeps its notebook under
``OUT/failed/NAME/``. After a failure nothing new starts, unless ``--keep-going``: then every
execution that does not depend on the failed one still runs (a Monte Carlo merge depends on
its blocks, the report on everything), and the end lists every failure.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import shutil
import signal
import sys
import tempfile
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

from armlib.pipeline import artifacts, montecarlo, params, paths
from armlib.pipeline.executors import DaskExecutor, ExecutionTimedOut, LocalExecutor, kill_tree
from armlib.pipeline.lock import LockHeld, ReportsLock
from armlib.pipeline.plan import NOTEBOOKS, ROOT, Job, jobs, report_job

__all__ = ["Job", "execution_timeout", "jobs", "main", "run_pipeline"]

#: The deadline of an execution the last build did not time (a first build). The longest
#: execution of the shipped params/ (the calibration) takes about 2 minutes on 2 cores; 30
#: minutes leaves room for a slow or busy machine and for larger params/, and still ends a
#: build whose kernel hangs the same afternoon.
FIRST_BUILD_TIMEOUT = 1800.0
#: With a time from the last build: this many times it, but never less than the floor (a
#: short execution's time varies with the machine's load far more than a long one's).
TIMEOUT_FACTOR = 10.0
TIMEOUT_FLOOR = 180.0


_LOG_LOCK = threading.Lock()


def _log(msg: str) -> None:
    """One progress line, written whole even when two workers log at once."""
    with _LOG_LOCK:
        sys.stdout.write(f"[pipeline] {msg}\n")
        sys.stdout.flush()


def _error(msg: str) -> None:
    with _LOG_LOCK:
        sys.stderr.write(f"error: {msg}\n")
        sys.stderr.flush()


def execution_timeout(previous: float | None, override: float | None = None) -> float:
    """The deadline (s) of an execution that took ``previous`` seconds in the last build (None:
    not timed): ``override`` if given, else TIMEOUT_FACTOR times ``previous`` but at least
    TIMEOUT_FLOOR, else FIRST_BUILD_TIMEOUT. Whole seconds."""
    if override is not None:
        return float(override)
    if previous is None:
        return FIRST_BUILD_TIMEOUT
    return float(round(max(TIMEOUT_FLOOR, TIMEOUT_FACTOR * previous)))


class RunFailed(RuntimeError):
    """A notebook execution failed: names the run and its output notebook."""

    def __init__(self, name: str, notebook: Path, err: BaseException):
        if isinstance(err, ExecutionTimedOut):  # one line: the notebook is kept as usual
            super().__init__(f"run {name} exceeded {err.seconds:g} s (its notebook: {notebook})")
            return
        first = str(err).strip().splitlines()
        last = [ln for ln in first if ln.strip()][-1] if first else type(err).__name__
        super().__init__(f"run {name} failed: {last}\n  see {notebook}")


class _Interrupted(Exception):
    """The pipeline was told to stop (SIGINT or SIGTERM) while this execution ran."""


class _State:
    """What the running pipeline knows: the signal that stopped it, and its kernels."""

    def __init__(self) -> None:
        self.signal: int | None = None
        self.executor: LocalExecutor | DaskExecutor | None = None

    def stop(self, signum: int, _frame: Any = None) -> None:
        if self.signal is None:
            self.signal = signum
            _log("stopping: interrupting the running executions ...")
        _kill_children()
        if self.executor is not None:
            self.executor.cancel()


def _kill_children() -> None:
    """SIGKILL this process's child processes and their descendants (psutil): the notebooks'
    kernels sit in their own sessions, so a Ctrl-C at the terminal does not reach them, and a
    kernel still starting is not yet known to the executor."""
    import psutil

    for child in psutil.Process().children():
        kill_tree(child.pid)


def _execute(job: Job, out: Path, state: _State, executor, extra: dict[str, Any] | None = None,
             finish=None, timeout: float | None = None) -> float:
    """Execute ``job`` into a fresh temporary folder, write its manifest, install it at
    ``out / job.folder``. ``finish(tmp)`` runs on the finished folder before the manifest;
    past ``timeout`` seconds the execution is stopped (RunFailed). Returns the seconds it
    took."""
    import jupytext  # imported here: `python -m armlib.pipeline` with nothing to do stays fast

    tmp_root = out / ".tmp"
    tmp_root.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f"{job.name}-", dir=tmp_root))
    start = time.perf_counter()
    parameters = job.parameters | {"output_dir": str(tmp), "inputs_hash": job.inputs_hash}
    parameters |= extra or {}
    try:
        try:
            if job.notebook is None:
                montecarlo.merge_blocks([out / b for b in job.blocks], tmp, job.inputs_hash)
            else:
                executor.execute(jupytext.read(job.notebook), tmp / job.executed_name,
                                 parameters, NOTEBOOKS, name=job.name, timeout=timeout)
            if finish is not None:
                finish(tmp)
            artifacts.write_manifest(tmp, job.inputs_hash)
        except BaseException as err:
            if state.signal is not None:
                raise _Interrupted(job.name) from err
            failed = out / paths.FAILED / job.name
            shutil.rmtree(failed, ignore_errors=True)
            failed.parent.mkdir(parents=True, exist_ok=True)
            if tmp.exists():
                artifacts.make_readable(tmp)
                os.replace(tmp, failed)
            raise RunFailed(job.name, failed / job.executed_name, err) from err

        artifacts.make_readable(tmp)
        artifacts.install(tmp, out / job.folder)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    shutil.rmtree(out / paths.FAILED / job.name, ignore_errors=True)
    return time.perf_counter() - start


class _Progress:
    """``NAME: executing X.py`` when an execution starts; ``[k/K] NAME: done in S s, about M min
    left`` when it ends (k: executions finished so far), estimated from the last build's times."""

    def __init__(self, todo: list[Job], previous: dict[str, float], n_jobs: int):
        self.total, self.done, self.n_jobs = len(todo), 0, max(1, n_jobs)
        self.observed: list[float] = []
        self.left = {j.folder: previous.get(j.folder) for j in todo}
        self.lock = threading.Lock()

    def estimate(self) -> str:
        known = [s for s in self.left.values() if s is not None] or self.observed
        if not self.left:
            return ""
        if not known:
            return ", time left unknown (no earlier build)"
        typical = sum(known) / len(known)  # for an execution the last build did not time
        work = sum(typical if s is None else s for s in self.left.values())
        minutes = work / self.n_jobs / 60
        return f", about {minutes:.1f} min left" if minutes >= 0.1 else ", under 10 s left"

    def start(self, job: Job) -> None:
        what = f"merging {len(job.blocks)} blocks" if job.notebook is None else \
            f"executing {job.notebook.name}"
        _log(f"{job.name}: {what}")

    def finish(self, job: Job, seconds: float | None) -> None:
        with self.lock:
            self.done += 1
            self.left.pop(job.folder, None)
            if seconds is not None:
                self.observed.append(seconds)
            status = "FAILED" if seconds is None else f"done in {seconds:.1f} s"
            line = f"[{self.done}/{self.total}] {job.name}: {status}{self.estimate()}"
        _log(line)


def _previous_timings(out: Path) -> dict[str, float]:
    try:
        return dict(json.loads((out / "timings.json").read_text())["executions"])
    except (OSError, ValueError, KeyError, TypeError):
        return {}


def run_pipeline(params_dir: Path, out: Path, n_jobs: int = 2, duration: float | None = None,
                 scheduler: str | None = None, *, keep_going: bool = False,
                 timeout: float | None = None, fresh_kernels: bool = False) -> int:
    """Execute what is missing or stale, then the report. Returns a process exit code.

    scheduler: the address of a Dask scheduler; every notebook execution then runs there as a
    task (the report is still built here). None: everything runs on this machine.
    keep_going: after a failure, still run every execution that does not depend on it (else
    nothing new starts). timeout: every execution's deadline in seconds (None: from the last
    build's times, see ``execution_timeout``). fresh_kernels: a kernel per execution (else each
    slot keeps its kernel for its next executions, see ``executors``).
    """
    total = time.perf_counter()
    params_dir = Path(params_dir).resolve()  # papermill changes the working folder meanwhile
    try:
        setup = params.load(params_dir, duration=duration)
    except params.ParamsError as err:
        _error(str(err))
        return 2
    out = out.resolve()
    try:
        lock = ReportsLock(out)
        lock.acquire()
    except LockHeld as err:
        _error(str(err))
        return 2
    except OSError as err:
        _error(f"{out}: cannot write the reports folder ({err.strerror or err})")
        return 2
    state = _State()
    handlers = {s: signal.signal(s, state.stop) for s in (signal.SIGINT, signal.SIGTERM)}
    # papermill and nbclient log a kernel's death as it happens; a failure is reported once,
    # in one line, from its exception (and an interrupt, by the line that says so)
    for name in ("papermill", "nbclient", "traitlets", "jupyter_client", "distributed"):
        logging.getLogger(name).setLevel(logging.CRITICAL)
    try:
        if scheduler:
            try:
                state.executor = DaskExecutor(scheduler, setup.folder)
            except OSError as err:
                _error(f"--scheduler {scheduler}: cannot reach the Dask scheduler ({err})")
                return 2
        else:
            state.executor = LocalExecutor(n_jobs, reuse=not fresh_kernels)
        return _build(setup, out, duration, state, total, keep_going, timeout)
    except OSError as err:
        _error(f"{getattr(err, 'filename', None) or out}: {err.strerror or err}")
        return 1
    finally:
        for s, h in handlers.items():
            signal.signal(s, h)
        shutil.rmtree(out / ".tmp", ignore_errors=True)
        if state.executor is not None:
            state.executor.close()
        lock.release()


def _build(setup: params.Setup, out: Path, duration: float | None, state: _State,
           total: float, keep_going: bool = False, timeout: float | None = None) -> int:
    executor = state.executor
    n_jobs = executor.slots
    previous = _previous_timings(out)
    run_jobs = jobs(setup, duration)
    todo = []
    for job in run_jobs:
        problem = artifacts.check_manifest(out / job.folder, job.inputs_hash)
        if problem is None:
            continue
        if problem != "missing" and problem != "stale":
            _log(f"{job.name}: {problem}; executing it again")
        todo.append(job)
    up_to_date = len(run_jobs) - len(todo)
    progress = _Progress(todo, previous, n_jobs)
    if todo:
        _log(f"{len(todo)} of {len(run_jobs)} executions to run ({up_to_date} up to date), "
             f"{executor.describe()}, the timing alone{progress.estimate()}")
    else:
        _log(f"{len(run_jobs)} of {len(run_jobs)} executions up to date")
    failures: list[str] = []
    failed: set[str] = set()  # the folders of the failed executions
    timings: dict[str, float] = {}

    def one(job: Job) -> None:
        # start nothing new after a stop, nor after a failure unless told to keep going
        if state.signal is not None or (failures and not keep_going):
            return
        broken = [b for b in job.blocks if b in failed]
        if broken:  # a merge needs every one of its blocks
            failed.add(job.folder)
            progress.finish(job, None)
            failures.append(f"run {job.name} not run: its block {broken[0]} failed")
            return
        progress.start(job)
        try:
            seconds = _execute(job, out, state, executor,
                               timeout=execution_timeout(previous.get(job.folder), timeout))
        except _Interrupted:
            return
        except RunFailed as err:
            failures.append(str(err))
            failed.add(job.folder)
            progress.finish(job, None)
            return
        timings[job.folder] = seconds
        progress.finish(job, seconds)

    # Everything side by side, then the timing execution alone: it times the filter for the
    # paper's timing claims, and another execution on the other core would disturb it.
    # The longest first (by the last build's times; unknown ones keep their order after
    # them): the last executions to finish are short ones, the cores stay busy to the end.
    side = sorted((j for j in todo if not j.timed and not j.blocks),
                  key=lambda j: -(progress.left.get(j.folder) or 0.0))
    with ThreadPoolExecutor(max_workers=n_jobs) as pool:
        list(pool.map(one, side))
    for job in todo:  # the Monte Carlo blocks merged, then the timing alone
        if job.blocks:
            one(job)
    for job in todo:
        if job.timed:
            one(job)
    if state.signal is not None:
        _kill_children()  # a kernel that was starting when the signal came
        finished = up_to_date + len(timings)
        _log(f"interrupted; {finished} of {len(run_jobs)} executions finished, the rest will "
             "run next time")
        return 128 + state.signal
    if failures:
        _save_timings(out, timings, total, executor)  # the finished ones' times still count
        for f in failures:
            _error(f)
        if keep_going:
            _log(f"{len(failures)} of {len(todo)} executions failed, the other "
                 f"{len(timings)} finished; report not rebuilt: earlier results are unchanged")
        else:
            _log("report not rebuilt: earlier results are unchanged")
        return 1
    rep = report_job(setup, run_jobs, out, {"side_by_side": n_jobs,
                                            "where": executor.describe()})
    if artifacts.check_manifest(out / rep.folder, rep.inputs_hash) is None and (
            out / "report.html").is_file():
        _log(f"report up to date: {out / 'report.html'}")
    else:
        _log("report: executing report.py")
        try:
            seconds = _build_report(rep, out, state,
                                    execution_timeout(previous.get("report"), timeout))
        except _Interrupted:
            _log(f"interrupted; {len(run_jobs)} of {len(run_jobs)} executions finished, the "
                 "report will be built next time")
            return 128 + (state.signal or signal.SIGINT)
        except RunFailed as err:
            _error(str(err))
            return 1
        timings["report"] = seconds
        _log(f"report: done in {seconds:.1f} s")
    elapsed = _save_timings(out, timings, total, executor)
    _log(f"finished in {elapsed:.1f} s; the report: {out / 'report.html'}")
    return 0


def _save_timings(out: Path, timings: dict[str, float], total: float, executor) -> float:
    """Record where the time went (for the next build's estimates and deadlines, and for
    bench/bench.py) if anything was executed; returns the build's seconds so far."""
    elapsed = time.perf_counter() - total
    if timings:
        artifacts.write_json(out / "timings.json", {
            "executions": _previous_timings(out) | timings, "total_seconds": elapsed,
            "jobs": executor.slots, "executed": sorted(timings), "where": executor.describe(),
            "task_overhead_seconds": executor.overheads})
    return elapsed


def _build_report(job: Job, out: Path, state: _State, timeout: float | None = None) -> float:
    """Execute the report notebook, export it to HTML, and install both atomically (stopped
    past ``timeout`` seconds)."""
    from armlib.pipeline.htmlexport import export_html

    def export(folder: Path) -> None:
        export_html(folder / job.executed_name, folder / "report.html")

    start = time.perf_counter()
    # here, in this process: the executor's kernel of this thread if it is local (the timing's)
    local = state.executor if isinstance(state.executor, LocalExecutor) else LocalExecutor(1)
    try:
        _execute(job, out, state, local, finish=export, timeout=timeout)
    finally:
        if local is not state.executor:
            local.close()
    html = out / job.folder / "report.html"
    tmp = Path(tempfile.mkdtemp(prefix="report-html-", dir=out))
    try:
        shutil.copy2(html, tmp / "report.html")
        artifacts.make_readable(tmp)
        os.replace(tmp / "report.html", out / "report.html")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return time.perf_counter() - start


def main(argv: list[str] | None = None) -> int:
    """Command line entry point."""
    ap = argparse.ArgumentParser(
        prog="python -m armlib.pipeline",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    ap.add_argument("command", choices=["report", "check"])
    ap.add_argument("--params", type=Path, default=ROOT / "params")
    ap.add_argument("--out", type=Path, default=ROOT / "reports")
    ap.add_argument("--jobs", type=int, default=int(os.environ.get("ARMLIB_JOBS", "2")))
    ap.add_argument("--duration", type=float, default=None,
                    help="override the simulated horizon (s), for quick runs")
    ap.add_argument("--scheduler", default=os.environ.get("ARMLIB_SCHEDULER") or None,
                    help="run the executions on the Dask cluster at this address "
                         "(e.g. tcp://HOST:8786; env ARMLIB_SCHEDULER)")
    ap.add_argument("--keep-going", action="store_true",
                    help="after a failure, still run every execution that does not depend on "
                         "it; the end lists every failure (the report is not rebuilt)")
    ap.add_argument("--fresh-kernels", action="store_true",
                    help="start a kernel for every execution (default: each of the --jobs "
                         "slots keeps its kernel, reset, for its next executions)")
    ap.add_argument("--execution-timeout", type=_seconds, default=None, metavar="S",
                    help="stop an execution after S seconds (default: ten times its time in "
                         f"the last build, at least {TIMEOUT_FLOOR:g} s; "
                         f"{FIRST_BUILD_TIMEOUT:g} s without one)")
    args = ap.parse_args(argv)
    if args.command == "check":
        try:
            params.load(args.params, duration=args.duration)
        except params.ParamsError as err:
            _error(str(err))
            return 2
        print(f"{args.params}: ok")
        return 0
    return run_pipeline(args.params, args.out, args.jobs, args.duration, args.scheduler,
                        keep_going=args.keep_going, timeout=args.execution_timeout,
                        fresh_kernels=args.fresh_kernels)


def _seconds(text: str) -> float:
    """``--execution-timeout``'s value: a positive number of seconds."""
    try:
        value = float(text)
    except ValueError:
        value = float("nan")
    if not value > 0 or value == float("inf"):
        raise argparse.ArgumentTypeError(f"expected a positive number of seconds, got {text!r}")
    return value


if __name__ == "__main__":
    sys.exit(main())
