"""Benchmark: executions per minute on this machine, locally and through a Dask cluster.

    python bench/cluster.py [--out reports/bench-cluster.json]

Runs the tiny pipeline (bench/quick.py: a few dozen members, a handful of seeds, 1 s
horizons) from clean folders twice: with the local executor (2 side by side) and through a
Dask cluster of 2 single-thread workers started here with the dask CLI on 127.0.0.1. Reports
the executions per minute of both and the per-task overhead of Dask (a task's wall time seen by
the driver minus its notebook's own time on the worker): when an execution takes much longer
than that overhead, a cluster with more workers pays off.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from armlib.pipeline import atomic
from armlib.pipeline.paths import ROOT

sys.path.insert(0, str(ROOT))  # bench/ as a package, also when this file is loaded by path
from bench.quick import write_quick_copy  # noqa: E402

BIN = Path(sys.executable).parent
TARGET_OVERHEAD_S = 0.5


def _port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _pipeline(params_dir: Path, out: Path, *extra: str) -> dict:
    start = time.perf_counter()
    subprocess.run([sys.executable, "-m", "armlib.pipeline", "report", "--params",
                    str(params_dir), "--out", str(out), "--duration", "1", *extra],
                   check=True, capture_output=True, cwd=ROOT)
    wall = time.perf_counter() - start
    timings = json.loads((out / "timings.json").read_text())
    executions = [k for k in timings["executed"] if k != "report"]
    return {"wall_seconds": wall, "executions": len(executions),
            "executions_per_minute": 60 * len(executions) / wall,
            "task_overhead_seconds": timings.get("task_overhead_seconds", [])}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", type=Path, default=ROOT / "reports" / "bench-cluster.json")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory(prefix="bench-cluster-") as tmp:
        tmp = Path(tmp)
        params_dir = write_quick_copy(ROOT / "params", tmp / "params")
        local = _pipeline(params_dir, tmp / "local")
        port = _port()
        address = f"tcp://127.0.0.1:{port}"
        procs = [subprocess.Popen([str(BIN / "dask"), "scheduler", "--host", "127.0.0.1",
                                   "--port", str(port), "--no-dashboard"],
                                  stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                                  start_new_session=True)]
        try:
            procs += [subprocess.Popen([str(BIN / "dask"), "worker", address, "--nthreads",
                                        "1", "--host", "127.0.0.1", "--no-dashboard"],
                                       stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                                       start_new_session=True) for _ in range(2)]
            from distributed import Client

            with Client(address, timeout="60s") as client:
                client.wait_for_workers(2, timeout=120)
            dask = _pipeline(params_dir, tmp / "dask", "--scheduler", address)
        finally:
            for p in procs:
                try:
                    os.killpg(p.pid, signal.SIGKILL)
                except ProcessLookupError:
                    pass
                p.wait()
        shutil.rmtree(tmp / "local", ignore_errors=True)
    overheads = sorted(dask["task_overhead_seconds"])
    median = overheads[len(overheads) // 2] if overheads else float("nan")
    result = {"local": local, "dask": dask, "median_task_overhead_seconds": median,
              "target_overhead_seconds": TARGET_OVERHEAD_S}
    print("tiny pipeline (bench/quick.py, 1 s horizons), this machine:")
    for name, r in (("local, 2 side by side", local), ("Dask, 2 workers x 1 thread", dask)):
        print(f"  {name:28s} {r['executions']} executions in {r['wall_seconds']:.1f} s: "
              f"{r['executions_per_minute']:.1f} per minute")
    verdict = "PASS" if median <= TARGET_OVERHEAD_S else "FAIL"
    print(f"{verdict}  Dask overhead per task beyond the notebook's own time: median "
          f"{median:.3f} s (target <= {TARGET_OVERHEAD_S} s; max {max(overheads):.3f} s)")
    atomic.write_bytes(args.out, (json.dumps(result, indent=2) + "\n").encode())
    return 0


if __name__ == "__main__":
    sys.exit(main())
