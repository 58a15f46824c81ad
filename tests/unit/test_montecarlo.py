"""A Monte Carlo cell split into seed blocks and merged gives the numbers of one execution over
all seeds, bit for bit (each seed's numbers depend on that seed alone)."""

import numpy as np

from armlib import experiment
from armlib.pipeline import artifacts, montecarlo

SEEDS = [1000, 1001, 1002, 1003, 1004]


def _write(folder, setup, seeds):
    arrays = {}
    for scenario in ("free", "reach"):
        scores, seconds = experiment.monte_carlo(setup, scenario, "enkf_sr", 20, seeds,
                                                 duration=0.3)
        arrays |= {f"{scenario}/{k}": v for k, v in scores.items()}
        arrays[f"{scenario}/seeds"] = np.array(seeds)
        arrays[f"{scenario}/batch_seconds"] = np.array(seconds)
    steps = {"free": 30, "reach": 30}
    artifacts.save_npz(folder / "mc.npz", **arrays)
    artifacts.write_json(folder / "mc.json", {"name": "enkf_sr-20", "method": "enkf_sr",
                                              "ensemble_size": 20, "inputs_hash": "x",
                                              "scenarios": montecarlo.summary(arrays, steps)})
    artifacts.write_manifest(folder, "x")
    return arrays


def test_five_blocks_equal_one(setup, tmp_path):
    whole = _write(tmp_path / "whole", setup, SEEDS)
    blocks = [tmp_path / f"b{i}" for i in range(5)]
    for folder, seed in zip(blocks, SEEDS, strict=True):
        _write(folder, setup, [seed])
    merged = tmp_path / "merged"
    merged.mkdir()
    montecarlo.merge_blocks(blocks, merged, "y")
    assert artifacts.check_manifest(merged, "y") is None
    with np.load(merged / "mc.npz") as data:
        assert sorted(data.files) == sorted(whole)
        for key in data.files:
            if not key.endswith("seconds"):
                assert data[key].tobytes() == whole[key].tobytes(), key
    summary = artifacts.verified(merged, "mc.json").read_text()
    assert '"blocks": 5' in summary and '"seeds": 5' in summary
