"""A Monte Carlo cell's results: per-seed scores, their summary, and blocks merged in seed order.

A cell (one method and ensemble size, over many seeds on each scenario) may run as several
executions, each over a block of the seeds (for a cluster to spread). Every seed's numbers
depend on that seed alone, so the blocks' per-seed arrays, concatenated in seed order, are the
numbers one execution over all seeds gives, bit for bit.

Arrays (mc.npz): ``SCENARIO/KEY`` per-seed scores (S, 4) for each score of
``experiment.score``, ``SCENARIO/seeds`` (S,), ``SCENARIO/batch_seconds`` () the filter's wall
time over all of them (the merged cell's is the sum of its blocks').
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from armlib.arm import STATE_NAMES
from armlib.pipeline import artifacts

__all__ = ["merge_blocks", "summary"]


def summary(arrays: dict[str, np.ndarray], steps: dict[str, int]) -> dict[str, Any]:
    """The mc.json summary per scenario: seeds, steps, mean RMSE per state, filter seconds per
    run-step. steps: scenario -> number of analysis steps."""
    out = {}
    for scenario, n_steps in steps.items():
        rmse = arrays[f"{scenario}/rmse"]
        out[scenario] = {
            "seeds": len(rmse), "steps": n_steps,
            "rmse_mean": dict(zip(STATE_NAMES, rmse.mean(0), strict=True)),
            "batch_seconds_per_run_step":
                float(arrays[f"{scenario}/batch_seconds"]) / (len(rmse) * n_steps),
        }
    return out


def merge_blocks(blocks: Sequence[Path], out: Path, inputs_hash: str) -> None:
    """Merge the finished block folders (in seed order) into ``out``: mc.npz, mc.json and the
    manifest, written into ``out`` (a fresh folder the caller installs)."""
    parts = []
    for block in blocks:
        with np.load(artifacts.verified(block, "mc.npz")) as data:
            parts.append({k: data[k] for k in data.files})
    metas = [json.loads(artifacts.verified(b, "mc.json").read_text()) for b in blocks]
    arrays: dict[str, np.ndarray] = {}
    for key in dict.fromkeys(k for part in parts for k in part):  # in first-seen order
        found = [p[key] for p in parts if key in p]  # a block may lack a scenario's seeds
        if key.endswith("/batch_seconds"):
            arrays[key] = np.array(sum(float(x) for x in found))
        else:
            arrays[key] = np.concatenate(found)
    steps = {sc: s["steps"] for m in metas for sc, s in m["scenarios"].items()}
    meta = {k: v for k, v in metas[0].items() if k not in ("scenarios", "inputs_hash", "block")}
    artifacts.save_npz(out / "mc.npz", **arrays)
    artifacts.write_json(out / "mc.json", meta | {
        "scenarios": summary(arrays, steps), "inputs_hash": inputs_hash,
        "blocks": len(blocks), "date": artifacts.utc_now()})
    artifacts.write_manifest(out, inputs_hash)
