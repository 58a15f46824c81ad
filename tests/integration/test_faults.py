"""Faults: an interrupted or failed run leaves earlier results intact; same seed, same numbers."""

import json
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import yaml
from helpers import DURATION, ROOT, pipeline

from armlib.pipeline import recording


def _copy(built, tmp_path):
    params_dir, out, _ = built
    shutil.copytree(params_dir, tmp_path / "params")
    shutil.copytree(out, tmp_path / "reports", symlinks=True)
    return tmp_path / "params", tmp_path / "reports"


def _set(params_dir, file, keys, value):
    data = yaml.safe_load((params_dir / file).read_text())
    node = data
    for k in keys:
        node = node[k]
    node["value"] = value
    (params_dir / file).write_text(yaml.safe_dump(data, sort_keys=False))


def _snapshot(out):
    return {p.relative_to(out): p.read_bytes() for p in sorted(out.rglob("*"))
            if p.is_file() and ".tmp" not in p.parts and "failed" not in p.parts}


def test_killed_run_leaves_earlier_results_and_next_report_redoes_only_the_rest(built, tmp_path):
    params_dir, out = _copy(built, tmp_path)
    before = _snapshot(out)
    _set(params_dir, "runs.yaml", ["table1", "seed"], 2)  # the 8 single runs are now stale
    proc = subprocess.Popen(
        [sys.executable, "-m", "armlib.pipeline", "report", "--params", str(params_dir),
         "--out", str(out), "--duration", str(DURATION)],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=ROOT,
        start_new_session=True)
    finished, deadline = None, time.monotonic() + 300
    for line in proc.stdout:
        if found := re.search(r"\[pipeline\] \[\d+/\d+\] (\S+): done in ", line):
            finished = found.group(1)
            break
        assert time.monotonic() < deadline
    os.killpg(proc.pid, signal.SIGKILL)  # the pipeline, its kernels, mid-way through the others
    proc.wait()
    assert finished is not None
    after = _snapshot(out)
    assert after[rel := out.relative_to(out) / "report.html"] == before[rel]
    # every run folder is either exactly as before or a complete new run (seed 2), never half
    changed = {p.parts[1] for p in after if after[p] != before.get(p) and p.parts[0] == "runs"}
    assert finished in changed
    for folder in (out / "runs").iterdir():
        seed = json.loads((folder / "metrics.json").read_text())["seed"]
        assert (folder / "recording.rrd").exists() and (folder / "trajectory.npz").exists()
        if folder.name in changed:
            assert seed == 2
        else:
            assert seed == 1 and all(after[p] == before[p] for p in after
                                     if p.parts[:2] == ("runs", folder.name))
    # the next report executes only what is missing: not the runs that had finished
    rerun = pipeline(params_dir, out)
    executed = set(re.findall(r"\[pipeline\] (\S+): executing ", rerun.stdout))
    runs = {f.name for f in (out / "runs").iterdir()}
    assert executed & runs == runs - changed
    seeds = {json.loads((f / "metrics.json").read_text())["seed"] for f in (out / "runs").iterdir()}
    assert seeds == {2}


def test_failed_run_names_itself_and_keeps_the_report(built, tmp_path):
    params_dir, out = _copy(built, tmp_path)
    before = _snapshot(out)
    _set(params_dir, "noise.yaml", ["guess_sigma"], [0.05, 0.05, 1e200, 1e200])  # overflows
    proc = pipeline(params_dir, out, "--jobs", "1", check=False)
    assert proc.returncode == 1
    # Every execution fails on these params; the first to start (the longest by the last
    # build's times, so any of them) stops the build and names itself.
    found = re.fullmatch(r"error: run (\S+) failed: FilterError: \w+: step 0: forecast "
                         r"[^\n]*not finite[^\n]*\n  see (\S+)\n", proc.stderr)
    assert found, proc.stderr
    first, notebook = found.groups()
    assert notebook.startswith(f"{out / 'failed' / first}/") and notebook.endswith(".ipynb")
    assert "FilterError" in Path(notebook).read_text()
    assert _snapshot(out) == before                 # every earlier result exactly as it was


def _without(d, keys):
    return {k: v for k, v in d.items() if k not in keys}


def test_two_clean_builds_give_the_same_numbers(built, tmp_path):
    params_dir, first, _ = built
    second = tmp_path / "reports"
    pipeline(params_dir, second)
    for folder in sorted((first / "runs").iterdir()):
        a = json.loads((folder / "metrics.json").read_text())
        b = json.loads((second / "runs" / folder.name / "metrics.json").read_text())
        timings = {"filter_seconds", "filter_cpu_seconds", "date"}
        assert _without(a, timings) == _without(b, timings)
        with np.load(folder / "trajectory.npz") as x, \
                np.load(second / "runs" / folder.name / "trajectory.npz") as y:
            for k in x.files:
                assert x[k].tobytes() == y[k].tobytes(), (folder.name, k)
        recording.compare(folder / "recording.rrd", second / "runs" / folder.name /
                          "recording.rrd")
    for folder in sorted((first / "mc").iterdir()):
        with np.load(folder / "mc.npz") as x, np.load(second / "mc" / folder.name / "mc.npz") as y:
            for k in x.files:
                if not k.endswith("seconds"):
                    assert x[k].tobytes() == y[k].tobytes(), (folder.name, k)
    a = json.loads((first / "report" / "report.json").read_text())["verdicts"]
    b = json.loads((second / "report" / "report.json").read_text())["verdicts"]
    strip = [{k: v for k, v in row.items()} for row in a["free"] if "longer" not in row["claim"]]
    assert strip == [row for row in b["free"] if "longer" not in row["claim"]]
