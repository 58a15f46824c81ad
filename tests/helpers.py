"""Shared helpers of the pipeline tests: tiny params and running the real pipeline."""

import shutil
import subprocess
import sys
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[1]
DURATION = 1.0  # s: 100 steps
STEPS = 100


def tiny_params(folder: Path) -> Path:
    """A copy of params/ with a few dozen members and a handful of seeds."""
    shutil.copytree(ROOT / "params", folder)
    runs = yaml.safe_load((folder / "runs.yaml").read_text())
    runs["table1"]["ensemble_sizes"]["value"] = [20, 30]
    runs["monte_carlo"]["seeds"]["value"] = 5
    runs["monte_carlo"]["timing_repeats"]["value"] = 2
    runs["sweep"]["ensemble_sizes"]["value"] = [20, 30]
    runs["sweep"]["seeds"]["value"] = 3
    runs["sweep"]["timing_repeats"]["value"] = 2
    runs["monte_carlo"]["timing_best_of"]["value"] = 1
    (folder / "runs.yaml").write_text(yaml.safe_dump(runs, sort_keys=False))
    return folder


def pipeline(params_dir: Path, out: Path, *extra: str, check: bool = True):
    proc = subprocess.run(
        [sys.executable, "-m", "armlib.pipeline", "report", "--params", str(params_dir),
         "--out", str(out), "--duration", str(DURATION), *extra],
        capture_output=True, text=True, cwd=ROOT, timeout=600)
    if check and proc.returncode != 0:
        raise AssertionError(f"pipeline failed ({proc.returncode}):\n{proc.stdout}\n{proc.stderr}")
    return proc
