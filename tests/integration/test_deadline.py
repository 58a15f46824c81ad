"""Deadlines and --keep-going, each on a copy of the session's build whose single runs are
stale: a kernel that stops answering (SIGSTOP) ends its execution in one line at its deadline
while the executions beside it finish; a killed kernel with --keep-going leaves every other
execution finished, the failure listed and the report as it was, and the next build runs only
the failed one; a changed environment.lock makes every finished execution stale."""

import json
import re
import signal
import subprocess
import threading
import time

import psutil
import pytest
from helpers import DURATION, copy_with_stale_runs, pipeline

from armlib.pipeline import artifacts, driver, params, paths, plan
from armlib.pipeline.executors import EXECUTION_VARIABLE, kill_tree

TIMEOUT = 20  # s: --execution-timeout of the SIGSTOP build (a tiny single run takes 2-4 s)


def _kernel_of(*names: str, within: float = 240.0) -> tuple[str, psutil.Process]:
    """The first kernel of one of the executions ``names`` among this test's descendants (its
    environment names the execution), waiting for it to start: (its execution, the kernel)."""
    end = time.monotonic() + within
    while time.monotonic() < end:
        for proc in psutil.Process().children(recursive=True):
            try:
                name = proc.environ().get(EXECUTION_VARIABLE)
                if name in names and "ipykernel_launcher" in " ".join(proc.cmdline()):
                    return name, proc
            except psutil.Error:
                pass
        time.sleep(0.05)
    pytest.fail(f"no kernel of {', '.join(names)} started within {within} s")


def _our_kernels() -> list[psutil.Process]:
    found = []
    for proc in psutil.Process().children(recursive=True):
        try:
            if EXECUTION_VARIABLE in proc.environ() and proc.status() != psutil.STATUS_ZOMBIE:
                found.append(proc)
        except psutil.Error:
            pass
    return found


class _Build(threading.Thread):
    """The pipeline in a thread, so that the test can act on its kernels meanwhile."""

    def __init__(self, *args: object):
        super().__init__(daemon=True)
        self.args, self.proc = args, None

    def run(self) -> None:
        self.proc = pipeline(*self.args, check=False)


def test_the_deadline_follows_the_last_build():
    assert driver.execution_timeout(None) == driver.FIRST_BUILD_TIMEOUT == 1800
    assert driver.execution_timeout(2.5) == driver.TIMEOUT_FLOOR == 180
    assert driver.execution_timeout(100.04) == 1000
    assert driver.execution_timeout(100.0, override=7.5) == 7.5


def test_a_stopped_process_and_its_children_die_from_kill_tree():
    proc = subprocess.Popen(["sh", "-c", "sleep 300 & sleep 300; wait"])
    time.sleep(0.3)
    child = psutil.Process(proc.pid).children()[0]
    proc.send_signal(signal.SIGSTOP)
    kill_tree(proc.pid)
    assert proc.wait(timeout=10) == -signal.SIGKILL
    child.wait(timeout=10)
    assert not child.is_running()
    kill_tree(proc.pid)  # gone already: nothing to do, no error


def test_a_kernel_that_stops_answering_ends_in_one_line_at_its_deadline(built, tmp_path):
    folder, out, todo, stale = copy_with_stale_runs(built, tmp_path)
    report = (out / "report.html").read_bytes()
    build = _Build(folder, out, "--execution-timeout", str(TIMEOUT))
    build.start()
    name, kernel = _kernel_of(*(j.name for j in stale))
    kernel.send_signal(signal.SIGSTOP)
    stopped = time.monotonic()
    build.join(TIMEOUT + 120)
    assert not build.is_alive(), "the build did not end after the deadline"
    assert time.monotonic() - stopped < TIMEOUT + 60
    proc = build.proc
    assert proc.returncode == 1, proc.stdout + proc.stderr
    errors = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    notebook = out / "failed" / name / "estimate.ipynb"
    assert errors == [f"error: run {name} exceeded {TIMEOUT} s (its notebook: "
                      f"{notebook})"], proc.stderr
    assert notebook.is_file()
    assert not kernel.is_running() or kernel.status() == psutil.STATUS_ZOMBIE
    assert _our_kernels() == []
    # every other execution that started finished and was installed; the rest is as it was
    started = set(re.findall(r"\[pipeline\] (\S+): executing", proc.stdout))
    assert name in started and started <= {j.name for j in stale}
    for job in todo:
        problem = artifacts.check_manifest(out / job.folder, job.inputs_hash)
        assert problem == ("stale" if job.name == name or job.name not in started and
                           job in stale else None), (job.name, problem)
    assert (out / "report.html").read_bytes() == report  # not rebuilt


def test_keep_going_runs_every_other_execution_and_the_next_build_only_the_failed(
        built, tmp_path, monkeypatch):
    # the 8 single runs stale: one of them killed, the other 7 still run
    folder, out, todo, stale = copy_with_stale_runs(built, tmp_path)
    report = (out / "report.html").read_bytes()
    build = _Build(folder, out, "--keep-going")
    build.start()
    name, kernel = _kernel_of(*(j.name for j in stale))
    victim = next(j for j in stale if j.name == name)
    kernel.send_signal(signal.SIGKILL)
    build.join(600)
    proc = build.proc
    assert proc.returncode == 1, proc.stdout + proc.stderr
    assert re.search(rf"^error: run {victim.name} failed: .*\n  see "
                     rf"{re.escape(str(out / 'failed' / victim.name))}/estimate.ipynb$",
                     proc.stderr, re.M), proc.stderr
    assert proc.stderr.count("error: ") == 1
    assert "1 of 8 executions failed, the other 7 finished" in proc.stdout
    for job in todo:  # the victim's earlier folder is kept as it was: stale, not removed
        problem = artifacts.check_manifest(out / job.folder, job.inputs_hash)
        assert problem == ("stale" if job is victim else None), (job.name, problem)
    assert (out / "report.html").read_bytes() == report  # not rebuilt
    assert _our_kernels() == []
    timed = json.loads((out / "timings.json").read_text())
    assert sorted(timed["executed"]) == sorted(j.folder for j in stale if j is not victim)

    # the environment is in every execution's inputs hash: another lock, all stale
    lock = tmp_path / "environment.lock"
    lock.write_text(paths.ENVIRONMENT_LOCK.read_text().replace("numpy==", "numpy===", 1))
    monkeypatch.setattr(paths, "ENVIRONMENT_LOCK", lock)
    plan.notebook_hash.cache_clear()
    try:
        again = plan.jobs(params.load(folder, duration=DURATION), DURATION)
        assert [j.name for j in again] == [j.name for j in todo]
        assert all(artifacts.check_manifest(out / j.folder, j.inputs_hash) == "stale"
                   for j in again if j.name != victim.name)
    finally:
        monkeypatch.undo()
        plan.notebook_hash.cache_clear()

    resumed = pipeline(folder, out)
    assert f"1 of {len(todo)} executions to run ({len(todo) - 1} up to date)" in resumed.stdout
    assert (out / "report.html").read_bytes() != report  # rebuilt on the new runs
    assert not (out / "failed" / victim.name).exists()
