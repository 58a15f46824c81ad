"""The benchmark runs (quick mode, no timing assertion) so that it cannot rot."""

import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def test_bench_quick_runs_and_writes_every_section(tmp_path):
    out = tmp_path / "bench.json"
    proc = subprocess.run([sys.executable, str(ROOT / "bench" / "bench.py"), "--quick",
                           "--out", str(out)], capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    data = json.loads(out.read_text())
    assert {"single", "scaling", "batch", "pipeline", "targets"} <= set(data)
    for method in ("enkf", "enkf_sr"):
        row = data["single"]["methods"][method]
        assert row["fast"]["median_us"] > 0 and row["plain_numpy"]["median_us"] > 0
    assert data["single"]["methods"]["enkf"]["filterpy"]["median_us"] > 0
    split = data["pipeline"]["work_seconds"]
    assert split["simulation and filtering"] > 0 and split["report rendering"] > 0
    assert data["pipeline"]["noop_seconds"] < data["pipeline"]["full_seconds"]
    assert "PASS" in proc.stdout or "FAIL" in proc.stdout
