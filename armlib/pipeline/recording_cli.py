"""Reading recordings back: the rerun CLI's ``rrd verify``/``rrd compare`` and a file's entities.

Part of :mod:`armlib.pipeline.recording` (which re-exports these); they work on any ``.rrd``.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import rerun as rr

from armlib.pipeline.recording_encode import TIMELINE

__all__ = ["compare", "entity_time_counts", "verify"]


def _rerun_cli() -> str:
    """Path of the ``rerun`` executable that belongs to this interpreter's environment."""
    exe = Path(sys.executable).parent / ("rerun.exe" if os.name == "nt" else "rerun")
    if not exe.exists():
        raise RuntimeError(f"rerun CLI not found at {exe}")
    return str(exe)


def _run_cli(*args: str) -> subprocess.CompletedProcess[str]:
    """Run the rerun CLI with anonymous analytics switched off for that process."""
    env = {**os.environ, "RERUN_ANALYTICS": "0"}
    return subprocess.run(
        [_rerun_cli(), *args], capture_output=True, text=True, env=env, check=False
    )


def verify(path: str | os.PathLike[str]) -> None:
    """Run ``rerun rrd verify`` (footers checked) on ``path``; RuntimeError with output if bad."""
    proc = _run_cli("rrd", "verify", str(path))
    if proc.returncode != 0:
        raise RuntimeError(
            f"rerun rrd verify {path} failed (exit {proc.returncode}):\n{proc.stdout}{proc.stderr}"
        )


def compare(a: str | os.PathLike[str], b: str | os.PathLike[str]) -> None:
    """Run ``rerun rrd compare --unordered a b``; RuntimeError with its output if they differ.

    rerun compares the recording stores only (row/chunk ids, ``log_time`` and the blueprint are
    ignored); ``--unordered`` because chunk order is not part of rerun's data model.
    """
    proc = _run_cli("rrd", "compare", "--unordered", str(a), str(b))
    if proc.returncode != 0:
        raise RuntimeError(
            f"rerun rrd compare {a} {b} failed (exit {proc.returncode}):\n"
            f"{proc.stdout[-4000:]}{proc.stderr[-4000:]}"
        )


def entity_time_counts(path: str | os.PathLike[str]) -> dict[str, int]:
    """Distinct values of timeline ``t`` per entity of the file's recording store.

    Keys are entity paths without the leading slash (``"state/theta1/truth"``), as they were
    logged; static-only entities map to 0. Rerun-internal entities (``/__properties``) are left
    out. Returns a dict sorted by path.
    """
    times: dict[str, list[np.ndarray]] = {}
    for chunk in rr.chunk.RrdReader(str(path)).stream():
        entity = chunk.entity_path.lstrip("/")
        if entity.startswith("__"):
            continue
        values = times.setdefault(entity, [])
        if TIMELINE in chunk.timeline_names:
            column = chunk.to_record_batch().column(TIMELINE)
            values.append(column.cast("int64").to_numpy(zero_copy_only=False))
    return {
        entity: int(np.unique(np.concatenate(v)).size) if v else 0
        for entity, v in sorted(times.items())
    }
