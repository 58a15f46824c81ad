"""Hardening of the pipeline: one pipeline per reports folder, an unwritable reports folder or a
full disk is one line, and any byte changed in a finished execution is detected. (Ctrl-C,
SIGTERM and damaged executions run again: test_faults.py.)"""

import os
import re
import subprocess
import time

import pytest
from helpers import copy_build, pipeline, smallest_params, tiny_params
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from armlib.pipeline import artifacts
from armlib.pipeline.lock import ReportsLock


def test_a_second_pipeline_stops_at_once_naming_the_holder(built, tmp_path):
    params_dir, out = copy_build(built, tmp_path)
    lock = ReportsLock(out)
    lock.acquire()
    try:
        start = time.monotonic()
        proc = pipeline(params_dir, out, check=False)
        assert time.monotonic() - start < 30
    finally:
        lock.release()
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in proc.stdout
    assert re.fullmatch(rf"error: {re.escape(str(out))}: another pipeline is working on this "
                        rf"folder \(pid {os.getpid()}, since \S+\); wait for it or stop it",
                        lines[0]), lines[0]
    # a lock whose holder is gone (the file stays, the flock died with it) is simply taken over
    (out / ".lock").write_text("pid 999999, since 2026-01-01T00:00:00+00:00\n")
    proc = pipeline(params_dir, out)
    assert "up to date" in proc.stdout


def test_an_unwritable_reports_folder_is_one_line(tmp_path):
    params_dir = tiny_params(tmp_path / "params")
    blocker = tmp_path / "a-file"
    blocker.write_text("not a folder")
    proc = pipeline(params_dir, blocker / "reports", check=False)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"error: {blocker / 'reports'}: cannot write")


@settings(max_examples=60, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_any_byte_corruption_of_a_finished_run_is_detected(built, data):
    _, out, _ = built
    folder = out / "runs" / "reach-enkf_sr-30"
    files = sorted(p for p in folder.rglob("*") if p.is_file() and p.name != artifacts.MANIFEST)
    path = data.draw(st.sampled_from(files))
    blob = bytearray(path.read_bytes())
    i = data.draw(st.integers(0, len(blob) - 1))
    new = data.draw(st.integers(0, 255).filter(lambda b: b != blob[i]))
    kind = data.draw(st.sampled_from(["flip", "cut", "append"]))
    original = bytes(blob)
    if kind == "flip":
        blob[i] = new
    elif kind == "cut":
        del blob[i:]
    else:
        blob += bytes([new])
    try:
        path.write_bytes(bytes(blob))
        assert artifacts.check_manifest(folder) is not None
        with pytest.raises(artifacts.Corrupt):
            for name in ("metrics.json", "trajectory.npz", "recording.rrd", "estimate.ipynb"):
                artifacts.verified(folder, name)
    finally:
        path.write_bytes(original)
    assert artifacts.check_manifest(folder) is None


@pytest.fixture
def small_disk(tmp_path):
    """A 1 MiB tmpfs (skipped where mounting is not permitted), unmounted afterwards."""
    mount = tmp_path / "disk"
    mount.mkdir()
    done = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=1m", "tmpfs", str(mount)],
                          capture_output=True)
    if done.returncode != 0:
        pytest.skip("cannot mount a tmpfs here")
    try:
        yield mount
    finally:
        subprocess.run(["umount", "-l", str(mount)], capture_output=True)


def test_a_full_disk_fails_in_one_line_within_seconds(tmp_path, small_disk):
    params_dir = smallest_params(tmp_path / "params")  # a fresh build: the calibration first
    start = time.monotonic()
    proc = pipeline(params_dir, small_disk / "reports", "--jobs", "1", check=False)
    assert time.monotonic() - start < 240  # no hang: the first write that does not fit fails
    assert proc.returncode == 1, proc.stdout + proc.stderr
    assert "No space left on device" in proc.stderr and "Traceback" not in proc.stderr
    # the first execution to write a recording (the largest files) names itself
    assert re.match(r"error: run (free-enkf-\d+|closedloop|dof-n\d+) failed: ", proc.stderr), \
        proc.stderr
