"""No timing includes compilation: on a fresh numba cache the first run of a process compiles
every kernel, yet its filter time stays within 3x of a warm run's."""

import json
import subprocess
import sys

from helpers import ROOT

SCRIPT = """
import json
from armlib import experiment
from armlib.pipeline import params
setup = params.load()
first = experiment.run(setup, "free", "enkf", 300, 1, duration=2.0)
second = experiment.run(setup, "free", "enkf", 300, 2, duration=2.0)
print(json.dumps([first.filter_seconds, second.filter_seconds]))
"""


def test_first_run_on_a_fresh_cache_is_timed_without_its_compilation(tmp_path):
    env = {"NUMBA_CACHE_DIR": str(tmp_path / "numba-cache"), "PATH": "/usr/bin:/bin"}
    proc = subprocess.run([sys.executable, "-c", SCRIPT], capture_output=True, text=True,
                          cwd=ROOT, env=env, timeout=900)
    assert proc.returncode == 0, proc.stderr
    first, warm = json.loads(proc.stdout.strip().splitlines()[-1])
    assert any((tmp_path / "numba-cache").rglob("*.nbi"))  # it did compile into that cache
    assert first <= 3 * max(warm, 0.01), (first, warm)
