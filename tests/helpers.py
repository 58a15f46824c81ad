"""Shared helpers of the pipeline tests: tiny params and running the real pipeline."""

import subprocess
import sys
from pathlib import Path

from armlib.pipeline import params

ROOT = Path(__file__).resolve().parents[1]
DURATION = 1.0  # s: 100 steps
STEPS = 100


def tiny_params(folder: Path) -> Path:
    """A copy of params/ with a few dozen members and a handful of seeds."""
    return params.write_quick_copy(ROOT / "params", folder)


def pipeline(params_dir: Path, out: Path, *extra: str, check: bool = True):
    proc = subprocess.run(
        [sys.executable, "-m", "armlib.pipeline", "report", "--params", str(params_dir),
         "--out", str(out), "--duration", str(DURATION), *extra],
        capture_output=True, text=True, cwd=ROOT, timeout=600)
    if check and proc.returncode != 0:
        raise AssertionError(f"pipeline failed ({proc.returncode}):\n{proc.stdout}\n{proc.stderr}")
    return proc
