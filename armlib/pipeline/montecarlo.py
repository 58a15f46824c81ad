"""A Monte Carlo cell's seed blocks merged in seed order into the numbers of one execution.

A cell (one method and ensemble size, over many seeds on each scenario) may run as several
executions, each over a block of the seeds (for a cluster to spread). Every seed's numbers
depend on that seed alone, so the blocks' per-seed arrays, concatenated in seed order, are the
numbers one execution over all seeds gives, bit for bit (the merged cell's batch seconds are
the sum of its blocks'). The blocks are read and the merge written through ``results``.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from armlib.pipeline import artifacts, results

__all__ = ["merge_blocks"]


def merge_blocks(blocks: Sequence[Path], out: Path, inputs_hash: str) -> None:
    """Merge the finished block folders (in seed order) into ``out``: mc.npz, mc.json and the
    manifest, written into ``out`` (a fresh folder the caller installs)."""
    read = [results.read_monte_carlo(b) for b in blocks]
    cells = results.Cells(c for part, _ in read for c in part)
    steps = {sc: s["steps"] for _, meta in read for sc, s in meta["scenarios"].items()}
    merged = [results.merge_cells(cells.select(scenario=sc)) for sc in cells.values("scenario")]
    info = {k: v for k, v in read[0][1].items()
            if k not in ("scenarios", "inputs_hash", "block", "name", "method", "ensemble_size")}
    info |= {"inputs_hash": inputs_hash, "blocks": len(blocks), "date": artifacts.utc_now()}
    results.write_monte_carlo(out, merged, steps, **info)
    artifacts.write_manifest(out, inputs_hash)
