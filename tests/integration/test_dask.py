"""The pipeline on a real Dask cluster: a scheduler and three workers started with the dask CLI on
127.0.0.1, two of the tiny pipeline's runs and its Monte Carlo sent through them with the Monte
Carlo split into seed blocks, one worker killed mid-run; the numbers equal the session's local
build's bit for bit (apart from timings): a second build gives the same numbers as the first."""

import json
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import nbformat
import numpy as np
import pytest
import yaml
from helpers import DURATION, ROOT, copy_build, free_port, tiny_params

from armlib.pipeline import recording
from armlib.pipeline.executors import (
    DaskExecutor,
    ExecutionTimedOut,
    running_remotely,
    stop_remotely,
)

BIN = Path(sys.executable).parent
TIMINGS = {"filter_seconds", "filter_cpu_seconds", "date", "versions"}



def _start(*argv: str) -> subprocess.Popen:
    return subprocess.Popen([str(BIN / "dask"), *argv], stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL, start_new_session=True)


def _stop(proc: subprocess.Popen) -> None:
    try:
        os.killpg(proc.pid, signal.SIGKILL)
    except ProcessLookupError:
        pass
    proc.wait(timeout=30)


@pytest.fixture(scope="module")
def cluster():
    """A scheduler and three one-thread workers for the module's tests (the first test kills
    one of them; the deadline test after it needs only one)."""
    port = free_port()
    address = f"tcp://127.0.0.1:{port}"
    scheduler = _start("scheduler", "--host", "127.0.0.1", "--port", str(port),
                       "--no-dashboard")
    workers = [_start("worker", address, "--nthreads", "1", "--host", "127.0.0.1",
                      "--no-dashboard", "--name", f"w{i}") for i in range(3)]
    try:
        from distributed import Client

        with Client(address, timeout="60s") as client:
            client.wait_for_workers(3, timeout=120)
        yield address, workers
    finally:
        for proc in [*workers, scheduler]:
            _stop(proc)


def _blocks(params_dir: Path, seeds: int) -> None:
    data = yaml.safe_load((params_dir / "runs.yaml").read_text())
    data["monte_carlo"]["block_seeds"]["value"] = seeds
    (params_dir / "runs.yaml").write_text(yaml.safe_dump(data, sort_keys=False))


def test_a_second_build_on_a_dask_cluster_with_a_killed_worker_gives_the_same_numbers(
        built, cluster, tmp_path):
    # The second build of the session's params on the cluster, without the last build's times
    # (so in another order): two single runs executed again from nothing, and every Monte Carlo
    # cell of 5 seeds split into seed blocks (3 and 2, merged in seed order); the cells of
    # fewer seeds (one block, as before), the other runs, the study, the calibration and the
    # timing are carried over.
    local_params, local, _ = built
    address, workers = cluster
    params_dir, out = copy_build(built, tmp_path)
    _blocks(params_dir, 3)
    for stale in ("runs/free-enkf-20", "runs/free-enkf_sr-30", "timings.json"):
        path = out / stale
        shutil.rmtree(path) if path.is_dir() else path.unlink()
    proc = subprocess.Popen(
        [sys.executable, "-m", "armlib.pipeline", "report", "--params", str(params_dir),
         "--out", str(out), "--duration", str(DURATION), "--scheduler", address],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=ROOT)
    lines, killed, deadline = [], False, time.monotonic() + 900
    for line in proc.stdout:
        lines.append(line)
        if not killed and re.search(r"\] \S+: done in ", line):
            _stop(workers[0])  # mid-run: its running task must be run again elsewhere (on
            # one of the two left, which share the machine's two cores)
            killed = True
        assert time.monotonic() < deadline, "".join(lines)
    assert proc.wait() == 0, "".join(lines)
    text = "".join(lines)
    assert killed and "on the Dask cluster" in text and "merging 2 blocks" in text
    executed = set(re.findall(r"\[pipeline\] (\S+): executing ", text))
    assert {"free-enkf-20", "free-enkf_sr-30", "mc-enkf-20-part2of2", "report"} <= executed
    assert not any(name.startswith(("reach-", "study-", "mc-pf-")) for name in executed)
    assert (out / "report.html").is_file()
    for folder in sorted((local / "runs").iterdir()):
        other = out / "runs" / folder.name
        a = json.loads((folder / "metrics.json").read_text())
        b = json.loads((other / "metrics.json").read_text())
        assert {k: v for k, v in a.items() if k not in TIMINGS} == \
            {k: v for k, v in b.items() if k not in TIMINGS}, folder.name
        with np.load(folder / "trajectory.npz") as x, np.load(other / "trajectory.npz") as y:
            assert sorted(x.files) == sorted(y.files)
            for k in x.files:
                assert x[k].tobytes() == y[k].tobytes(), (folder.name, k)
        recording.compare(folder / "recording.rrd", other / "recording.rrd")
    for folder in sorted((local / "mc").iterdir()):
        with np.load(folder / "mc.npz") as x, np.load(out / "mc" / folder.name / "mc.npz") as y:
            assert sorted(x.files) == sorted(y.files)
            for k in x.files:
                if not k.endswith("seconds"):
                    assert x[k].tobytes() == y[k].tobytes(), (folder.name, k)
    a = json.loads((local / "report" / "report.json").read_text())["verdicts"]
    b = json.loads((out / "report" / "report.json").read_text())["verdicts"]
    assert [row for row in a["free"] if "longer" not in row["claim"]] == \
        [row for row in b["free"] if "longer" not in row["claim"]]


def test_an_unreachable_scheduler_is_one_line(tmp_path):
    params_dir = tiny_params(tmp_path / "params")
    port = free_port()
    proc = subprocess.run(
        [sys.executable, "-m", "armlib.pipeline", "report", "--params", str(params_dir),
         "--out", str(tmp_path / "r"), "--duration", str(DURATION),
         "--scheduler", f"tcp://127.0.0.1:{port}"], capture_output=True, text=True, cwd=ROOT,
        timeout=120)
    assert proc.returncode == 2
    assert proc.stderr.strip().startswith(f"error: --scheduler tcp://127.0.0.1:{port}: cannot "
                                          "reach the Dask scheduler")
    assert len(proc.stderr.strip().splitlines()) == 1


def test_a_task_past_its_deadline_is_stopped_on_its_worker(cluster, tmp_path):
    # cancelling a running Dask task does not stop it: its kernel would sleep on
    address, _ = cluster
    nb = nbformat.v4.new_notebook()
    nb.cells = [nbformat.v4.new_code_cell("import time\ntime.sleep(600)")]
    nb.metadata["kernelspec"] = {"name": "armlib", "display_name": "Python (armlib)",
                                 "language": "python"}
    executor = DaskExecutor(address, tiny_params(tmp_path / "params"))
    try:
        start = time.monotonic()
        with pytest.raises(ExecutionTimedOut):
            executor.execute(nb, tmp_path / "out" / "sleep.ipynb", {}, tmp_path,
                             name="sleeper", timeout=10)
        assert time.monotonic() - start < 40
        # its kernel was killed on its worker: the task ends there too, soon (before the fix it
        # slept on, its kernel listed as running "sleeper")
        deadline = time.monotonic() + 30
        while any(executor.client.run(running_remotely).values()):
            assert time.monotonic() < deadline, executor.client.run(running_remotely)
            time.sleep(0.5)
        assert executor.client.run(stop_remotely, ["sleeper"]) == \
            {w: [] for w in executor.client.nthreads()}
    finally:
        executor.close()
