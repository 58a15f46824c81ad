"""No timing includes getting the kernels ready: the first run of a fresh process loads every
kernel it uses from numba's cache (``backends.prepare``, the call that compiles them on a fresh
cache), yet its filter time stays within 3x of a warm run's.

A fresh process on the environment's warm cache, not a fresh cache: loading and compiling take
the same path (the dispatcher, before the clock starts), and loading alone is already a hundred
times a run's filter time here, so a timing that included it would fail; compiling every kernel
again would add minutes to the suite (the environment's build compiles them from nothing).
"""

import json
import subprocess
import sys

from helpers import ROOT

SCRIPT = """
import json, time
from armlib import experiment
from armlib.pipeline import params
setup = params.load()
start = time.perf_counter()
first = experiment.run(setup, "free", "enkf", 300, 1, duration=2.0)
first_wall = time.perf_counter() - start
second = experiment.run(setup, "free", "enkf", 300, 2, duration=2.0)
print(json.dumps([first.filter_seconds, first_wall, second.filter_seconds]))
"""


def test_first_run_of_a_process_is_timed_without_getting_its_kernels_ready():
    proc = subprocess.run([sys.executable, "-c", SCRIPT], capture_output=True, text=True,
                          cwd=ROOT, timeout=900)
    assert proc.returncode == 0, proc.stderr
    first, first_wall, warm = json.loads(proc.stdout.strip().splitlines()[-1])
    # the first run did get its kernels ready (the truth's RK4 and the filter's), well beyond
    # its own filter time: the check below has something to exclude
    assert first_wall > 10 * first, (first_wall, first)
    assert first <= 3 * max(warm, 0.01), (first, warm)
