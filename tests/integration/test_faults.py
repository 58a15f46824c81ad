"""Faults: a killed, interrupted (Ctrl-C, SIGTERM) or failed build leaves earlier results
intact, ends in one line, and the next build redoes only the rest.

The three interruptions are carried by one copy of the session's build, one after the other:
each checks what it leaves. Then finished results are damaged, and the build after the last
interruption checks the resumption of all and that a damaged execution runs again (a finished
execution is trusted only while it matches its manifest).
"""

import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import yaml
from helpers import DURATION, ROOT, copy_build, copy_with_stale_runs, pipeline

from armlib.pipeline import artifacts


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


def _kernels(mark: str) -> set[int]:
    """The kernels started by a pipeline whose environment carries ``mark``."""
    found = set()
    for proc in Path("/proc").glob("[0-9]*"):
        try:
            if b"ipykernel_launcher" in (proc / "cmdline").read_bytes() and \
                    f"ARMLIB_TEST_MARK={mark}".encode() in (proc / "environ").read_bytes():
                found.add(int(proc.name))
        except OSError:
            pass
    return found


def _start(params_dir: Path, out: Path, mark: str, **kwargs) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "armlib.pipeline", "report", "--params", str(params_dir),
         "--out", str(out), "--duration", str(DURATION)],
        text=True, cwd=ROOT, start_new_session=True,
        env=os.environ | {"ARMLIB_TEST_MARK": mark}, **kwargs)


def _kill_after_the_first_execution(params_dir: Path, out: Path) -> str:
    """Start a build, SIGKILL its process group once an execution has finished (the pipeline,
    its kernels, mid-way through the others). Returns the name of that execution."""
    proc = _start(params_dir, out, f"{os.getpid()}-kill", stdout=subprocess.PIPE,
                  stderr=subprocess.STDOUT)
    finished, deadline = None, time.monotonic() + 300
    for line in proc.stdout:
        if found := re.search(r"\[pipeline\] \[\d+/\d+\] (\S+): done in ", line):
            finished = found.group(1)
            break
        assert time.monotonic() < deadline
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    assert finished is not None
    # its kernels (in sessions of their own) see their parent gone and end too
    deadline = time.monotonic() + 30
    while _kernels(f"{os.getpid()}-kill"):
        assert time.monotonic() < deadline, "kernels outlived their killed pipeline"
        time.sleep(0.5)
    return finished


def _interrupt(params_dir: Path, out: Path, signum: int) -> int:
    """Start a build, send ``signum`` to its process group as soon as an execution has
    finished (as a terminal's Ctrl-C does), and check the one line it ends with. Returns how many
    executions were finished."""
    mark = f"{os.getpid()}-{signum}"
    proc = _start(params_dir, out, mark, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    for line in proc.stdout:
        if re.search(r"\] \S+: done in ", line):
            break
    # at once: the execution beside it is running, and the rest must still be to do (a tiny
    # single run takes under a second on a fast machine: a second's wait let all finish)
    os.killpg(proc.pid, signum)
    rest, err = proc.communicate(timeout=60)
    assert proc.returncode == 128 + signum, (rest, err)
    assert "Traceback" not in rest + err and err.strip() == "", err
    last = rest.strip().splitlines()[-1]
    found = re.fullmatch(r"\[pipeline\] interrupted; (\d+) of 24 executions finished, the rest "
                         r"will run next time", last)
    assert found, last
    assert not (out / ".tmp").exists()
    time.sleep(1.0)
    assert _kernels(mark) == set()  # the running kernels were stopped
    return int(found.group(1))


def _run_seeds(out: Path) -> dict[str, int]:
    return {f.name: json.loads((f / "metrics.json").read_text())["seed"]
            for f in (out / "runs").iterdir()}


DAMAGES = {  # Monte Carlo cell -> (file, what is done to it, what the pipeline says)
    "ekf-20": ("mc.npz", lambda p: p.unlink(), "is missing"),
    "enkf_sr-30": ("mc.npz", lambda p: p.write_bytes(p.read_bytes()[:-10]),
                   "is truncated or grown"),
    "ukf-20": ("mc.json", lambda p: p.write_text(p.read_text().replace("ukf", "ekf", 1)),
               "was changed"),
    "enkf-20": (artifacts.MANIFEST, lambda p: p.write_bytes(b"\xff\x00 not json"),
                "is unreadable"),
}


def test_killed_then_interrupted_builds_keep_every_result_whole_and_the_next_one_resumes(
        built, tmp_path):
    params_dir, out, _, _ = copy_with_stale_runs(built, tmp_path)  # the 8 single runs stale
    before = _snapshot(out)

    # 1. SIGKILL: no handler runs, yet nothing is half-written
    finished = _kill_after_the_first_execution(params_dir, out)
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

    # 2. Ctrl-C (exit 130), then SIGTERM (exit 143), each resuming the one before
    first = _interrupt(params_dir, out, signal.SIGINT)
    second = _interrupt(params_dir, out, signal.SIGTERM)
    assert second > first > 24 - 8  # each finished at least one more single run
    done = {name for name, seed in _run_seeds(out).items() if seed == 2}
    assert changed <= done and len(done) == second - (24 - 8)

    # 3. finished Monte Carlo cells damaged meanwhile (a file gone, cut, edited; a manifest
    # that is not JSON): the next build executes what is missing and what is damaged, says
    # which file is wrong, and not the runs that had finished. The cells come out bit for bit
    # as the session's build made them (other executions ran before them in its kernels).
    for name, (file, damage, _) in DAMAGES.items():
        damage(out / "mc" / name / file)
    again = pipeline(params_dir, out)
    todo = 24 - second + len(DAMAGES)
    assert f"{todo} of 24 executions to run ({24 - todo} up to date)" in again.stdout
    for name, (file, _, says) in DAMAGES.items():
        path = out / "mc" / name / file
        assert f"[pipeline] mc-{name}: {path} {says}; executing it again" in again.stdout
        assert artifacts.check_manifest(out / "mc" / name) is None
    with np.load(artifacts.verified(out / "mc" / "enkf-20", "mc.npz")) as a:
        assert a["free/rmse"].shape == (5, 4)
    for name in DAMAGES:
        with np.load(out / "mc" / name / "mc.npz") as a, \
                np.load(built[1] / "mc" / name / "mc.npz") as b:
            assert sorted(a.files) == sorted(b.files)
            for key in a.files:
                if not key.endswith("seconds"):
                    assert a[key].tobytes() == b[key].tobytes(), (name, key)
    executed = set(re.findall(r"\[pipeline\] (\S+): executing ", again.stdout))
    runs = set(_run_seeds(out))
    assert executed == (runs - done) | {f"mc-{name}" for name in DAMAGES} | {"report"}
    assert set(_run_seeds(out).values()) == {2}


def test_failed_run_names_itself_and_keeps_the_report(built, tmp_path):
    params_dir, out = copy_build(built, tmp_path)
    before = _snapshot(out)
    _set(params_dir, "noise.yaml", ["guess_sigma"], [0.05, 0.05, 1e200, 1e200])  # overflows
    proc = pipeline(params_dir, out, "--jobs", "1", check=False)
    assert proc.returncode == 1
    # Every filter fails on these params; the first of them to start (by the last build's
    # times, so any of them) stops the build and names itself. The derivative of the measured
    # angles (baseline) has no first guess, and the closed loop counts a seed whose filter
    # fails as diverged: if either came first it finished, and only its folder and the
    # timings changed, to a complete new result.
    found = re.fullmatch(r"error: run (\S+) failed: FilterError: \w+: step 0: forecast "
                         r"[^\n]*not finite[^\n]*\n  see (\S+)\n", proc.stderr)
    assert found, proc.stderr
    first, notebook = found.groups()
    assert notebook.startswith(f"{out / 'failed' / first}/") and notebook.endswith(".ipynb")
    assert "FilterError" in Path(notebook).read_text()
    finished = re.findall(r"\[pipeline\] \[\d+/\d+\] (\S+): done in ", proc.stdout)
    folders = {"mc-baseline-20": Path("mc", "baseline-20"), "closedloop": Path("closedloop")}
    assert set(finished) <= set(folders), finished
    for name in finished:
        assert artifacts.check_manifest(out / folders[name]) is None

    def kept(p: Path) -> bool:
        return not finished or (p.name != "timings.json"
                                and all(p.parent != folders[name] for name in finished))

    # every earlier result exactly as it was
    assert {p: b for p, b in _snapshot(out).items() if kept(p)} == \
        {p: b for p, b in before.items() if kept(p)}
