"""tools/warm_kernels.py (the environment build's step 4) runs on its own problem: it reaches the
kernels and never opens a file of params/, so bad parameters cannot fail the environment."""

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.slow
def test_warm_kernels_runs_without_reading_params():
    hook = ("import os, runpy, sys\n"
            f"params = {str(ROOT / 'params')!r}\n"
            "def hook(event, args):\n"
            "    if event == 'open' and str(args[0]).startswith(params):\n"
            "        os._exit(7)\n"
            "sys.addaudithook(hook)\n"
            f"runpy.run_path({str(ROOT / 'tools' / 'warm_kernels.py')!r}, run_name='__main__')\n")
    proc = subprocess.run([sys.executable, "-c", hook], capture_output=True, text=True,
                          timeout=600, cwd=ROOT / "tests")
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert proc.stdout.startswith("[env]   kernels ready in ")
