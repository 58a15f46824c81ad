"""The report pipeline: params -> papermill-executed notebooks -> recordings -> report.html.

    python -m armlib.pipeline report [--params DIR] [--out DIR] [--jobs N] [--duration S]

Every run of ``params/runs.yaml`` is one papermill execution of ``notebooks/estimate.ipynb``
into ``OUT/runs/NAME/`` (the executed notebook, ``metrics.json``, ``trajectory.npz``,
``recording.rrd``); then ``notebooks/report.ipynb`` is executed and exported to
``OUT/report.html``. Incremental: a run is executed again only when its inputs hash (its
parameters, the notebook, the armlib sources) changed; the report only when a run or its own
inputs changed. Each execution writes into a temporary folder under ``OUT/.tmp`` and is moved
into place only when complete, so a failed or interrupted run leaves earlier results intact.
"""

from __future__ import annotations

import argparse
import functools
import hashlib
import json
import os
import shutil
import sys
import tempfile
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from armlib import params

ROOT = Path(__file__).resolve().parents[1]
NOTEBOOKS = ROOT / "notebooks"
KERNEL = "armlib"

__all__ = ["Job", "jobs", "main", "run_pipeline"]


_LOG_LOCK = threading.Lock()


def _log(msg: str) -> None:
    """One progress line, written whole even when two workers log at once."""
    with _LOG_LOCK:
        sys.stdout.write(f"[pipeline] {msg}\n")
        sys.stdout.flush()


@functools.cache
def source_hash() -> str:
    """SHA-256 of every armlib source file (names and bytes), read once per process."""
    h = hashlib.sha256()
    for path in sorted((ROOT / "armlib").rglob("*")):
        if path.is_file() and path.suffix in (".py", ".j2", ".json"):
            h.update(str(path.relative_to(ROOT)).encode())
            h.update(path.read_bytes())
    return h.hexdigest()


def _file_hash(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


@dataclass(frozen=True)
class Job:
    """One papermill execution: its name, notebook, parameters, inputs hash, output folder
    (relative to the reports folder) and the file whose inputs hash marks it complete."""

    name: str
    notebook: Path
    parameters: dict[str, Any]
    inputs_hash: str
    folder: str = ""
    stamp: str = "metrics.json"
    timed: bool = False  # measures filter times for comparison: runs alone on the machine


def jobs(setup: params.Setup, duration: float | None = None) -> list[Job]:
    """Every execution of ``setup``: the single runs (Table 1 cells on each scenario, with
    figures and recordings), then the Monte Carlo executions (one per method and N)."""
    code = source_hash()
    model = ("arm.yaml", "scenario.yaml", "noise.yaml", "runs.yaml:filter")
    base = {"params_dir": str(setup.folder.resolve()), "duration": duration}
    out = []

    def add(name, notebook, parameters, folder, stamp="metrics.json", parts=model, timed=False):
        parameters = parameters | base
        digest = setup.inputs_hash(*parts, extra=[parameters | {"params_dir": None}, code,
                                                  _file_hash(notebook)])
        out.append(Job(name, notebook, parameters, digest, folder, stamp, timed))

    for run in setup.runs:
        add(run.name, NOTEBOOKS / "estimate.ipynb",
            {"scenario": run.scenario, "method": run.method,
             "ensemble_size": run.ensemble_size, "seed": run.seed},
            f"runs/{run.name}", parts=(*model, "runs.yaml:recording"))
    for mc in setup.monte_carlo:
        add(f"mc-{mc.name}", NOTEBOOKS / "montecarlo.ipynb",
            {"method": mc.method, "ensemble_size": mc.ensemble_size,
             "seeds": {sc: list(seeds) for sc, seeds in mc.seeds}},
            f"mc/{mc.name}", "mc.json")
    cells = [{"method": mc.method, "ensemble_size": mc.ensemble_size,
              "seeds": {sc: list(seeds[:mc.timing_repeats]) for sc, seeds in mc.seeds}}
             for mc in setup.monte_carlo]
    best_of = setup.monte_carlo[0].timing_best_of if setup.monte_carlo else 1
    add("timing", NOTEBOOKS / "timing.ipynb", {"cells": cells, "best_of": best_of},
        "timing", "timing.json", timed=True)
    return out


def _done(folder: Path, stamp_name: str, digest: str) -> bool:
    stamp = folder / stamp_name
    try:
        return json.loads(stamp.read_text()).get("inputs_hash") == digest
    except (OSError, ValueError):
        return False


def _install(tmp: Path, final: Path) -> None:
    """Move a finished temporary folder onto ``final``, replacing an older one."""
    final.parent.mkdir(parents=True, exist_ok=True)
    old = None
    if final.exists():
        old = Path(tempfile.mkdtemp(prefix=f"old-{final.name}-", dir=tmp.parent))
        os.replace(final, old / final.name)
    os.replace(tmp, final)
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)


def _execute(job: Job, out: Path, folder: Path, extra: dict[str, Any] | None = None) -> float:
    """Execute ``job`` into a temporary folder, then install it at ``folder``. Returns seconds."""
    import papermill  # imported here: `python -m armlib.pipeline` with nothing to do stays fast

    tmp_root = out / ".tmp"
    tmp_root.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f"{job.name}-", dir=tmp_root))
    start = time.perf_counter()
    parameters = job.parameters | {"output_dir": str(tmp), "inputs_hash": job.inputs_hash}
    parameters |= extra or {}
    try:
        papermill.execute_notebook(
            str(job.notebook),
            str(tmp / job.notebook.name),
            parameters=parameters,
            kernel_name=KERNEL,
            cwd=str(NOTEBOOKS),
            progress_bar=False,
            log_output=False,
        )
    except BaseException as err:
        failed = out / "failed" / job.name
        if failed.exists():
            shutil.rmtree(failed)
        failed.parent.mkdir(parents=True, exist_ok=True)
        if tmp.exists():
            os.replace(tmp, failed)
        raise RunFailed(job.name, failed / job.notebook.name, err) from err
    _install(tmp, folder)
    shutil.rmtree(out / "failed" / job.name, ignore_errors=True)
    return time.perf_counter() - start


class RunFailed(RuntimeError):
    """A notebook execution failed: names the run and its output notebook."""

    def __init__(self, name: str, notebook: Path, err: BaseException):
        first = str(err).strip().splitlines()
        last = [ln for ln in first if ln.strip()][-1] if first else type(err).__name__
        super().__init__(f"run {name} failed: {last}\n  see {notebook}")


def report_job(setup: params.Setup, run_jobs: list[Job], out: Path) -> Job:
    """The report notebook's job; its hash covers every run's hash."""
    notebook = NOTEBOOKS / "report.ipynb"
    parameters = {
        "params_dir": str(setup.folder.resolve()),
        "project_dir": str(ROOT),
        "runs_dir": str(out / "runs"),
        "mc_dir": str(out / "mc"),
        "timing_dir": str(out / "timing"),
        "runs": [j.name for j in run_jobs if j.folder.startswith("runs/")],
        "mc": [j.folder.split("/", 1)[1] for j in run_jobs if j.folder.startswith("mc/")],
    }
    digest = setup.inputs_hash(
        "paper.yaml",
        "runs.yaml",
        "arm.yaml",
        "scenario.yaml",
        "noise.yaml",
        extra=[
            [j.inputs_hash for j in run_jobs],
            source_hash(),
            _file_hash(notebook),
            _file_hash(ROOT / "environment.lock"),
        ],
    )
    return Job("report", notebook, parameters, digest)


def _report_done(out: Path, digest: str) -> bool:
    try:
        stamp = json.loads((out / "report" / "report.json").read_text())
    except (OSError, ValueError):
        return False
    return stamp.get("inputs_hash") == digest and (out / "report.html").exists()


def run_pipeline(
    params_dir: Path, out: Path, n_jobs: int = 2, duration: float | None = None
) -> int:
    """Execute what is missing or stale, then the report. Returns a process exit code."""
    total = time.perf_counter()
    try:
        setup = params.load(params_dir)
    except params.ParamsError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    out = out.resolve()
    run_jobs = jobs(setup, duration)
    todo = [j for j in run_jobs if not _done(out / j.folder, j.stamp, j.inputs_hash)]
    if len(todo) < len(run_jobs):
        _log(f"{len(run_jobs) - len(todo)} of {len(run_jobs)} executions up to date")
    failures: list[str] = []
    timings: dict[str, float] = {}

    def one(job: Job) -> None:
        if failures:  # fail fast: start nothing new once a run has failed
            return
        _log(f"{job.name}: executing {job.notebook.name}")
        try:
            seconds = _execute(job, out, out / job.folder)
        except RunFailed as err:
            failures.append(str(err))
            _log(f"{job.name}: FAILED")
            return
        timings[job.folder] = seconds
        _log(f"{job.name}: done in {seconds:.1f} s")

    # Everything side by side, then the timing execution alone: it times the filter for the
    # paper's timing claims, and another execution on the other core would disturb it.
    side_by_side = [j for j in todo if not j.timed]
    with ThreadPoolExecutor(max_workers=max(1, n_jobs)) as pool:
        list(pool.map(one, side_by_side))
    for job in todo:
        if job.timed:
            one(job)
    if failures:
        for f in failures:
            print(f"error: {f}", file=sys.stderr)
        _log("report not rebuilt: earlier results are unchanged")
        return 1
    rep = report_job(setup, run_jobs, out)
    if _report_done(out, rep.inputs_hash):
        _log(f"report up to date: {out / 'report.html'}")
    else:
        _log("report: executing report.ipynb")
        try:
            seconds = _build_report(rep, out)
        except RunFailed as err:
            print(f"error: {err}", file=sys.stderr)
            return 1
        timings["report"] = seconds
        _log(f"report: done in {seconds:.1f} s -> {out / 'report.html'}")
    elapsed = time.perf_counter() - total
    if timings:  # where the time went, for bench/bench.py
        from armlib.artifacts import write_json

        write_json(out / "timings.json", {"executions": timings, "total_seconds": elapsed,
                                          "jobs": n_jobs})
    _log(f"finished in {elapsed:.1f} s")
    return 0


def _build_report(job: Job, out: Path) -> float:
    """Execute the report notebook, export it to HTML, and install both atomically."""
    from armlib.htmlexport import export_html

    start = time.perf_counter()
    tmp_root = out / ".tmp"
    _execute(job, out, tmp_root / "report-executed", {"reports_dir": str(out)})
    folder = tmp_root / "report-executed"
    export_html(folder / "report.ipynb", folder / "report.html")
    html_tmp = out / ".tmp" / "report.html"
    os.replace(folder / "report.html", html_tmp)
    _install(folder, out / "report")
    os.replace(html_tmp, out / "report.html")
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
    ap.add_argument(
        "--duration",
        type=float,
        default=None,
        help="override the simulated horizon (s), for quick runs",
    )
    args = ap.parse_args(argv)
    if args.command == "check":
        try:
            params.load(args.params)
        except params.ParamsError as err:
            print(f"error: {err}", file=sys.stderr)
            return 2
        print(f"{args.params}: ok")
        return 0
    return run_pipeline(args.params, args.out, args.jobs, args.duration)


if __name__ == "__main__":
    sys.exit(main())
