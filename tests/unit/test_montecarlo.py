"""A Monte Carlo cell split into seed blocks and merged gives the numbers of one execution over
all seeds, bit for bit (each seed's numbers depend on that seed alone)."""

import numpy as np

from armlib import experiment
from armlib.pipeline import artifacts, montecarlo, results

SEEDS = [1000, 1001, 1002, 1003, 1004]


def _write(folder, setup, seeds) -> results.Cells:
    cells = []
    for scenario in ("free", "reach"):
        scores, seconds = experiment.monte_carlo(setup, scenario, "enkf_sr", 20, seeds,
                                                 duration=0.3, burn_in_steps=5)
        cells.append(results.Cell("enkf_sr", 20, scenario, np.array(seeds), scores, seconds))
    results.write_monte_carlo(folder, cells, {"free": 30, "reach": 30}, inputs_hash="x")
    artifacts.write_manifest(folder, "x")
    return results.Cells(cells)


def test_five_blocks_equal_one(setup, tmp_path):
    whole = _write(tmp_path / "whole", setup, SEEDS)
    blocks = [tmp_path / f"b{i}" for i in range(5)]
    for folder, seed in zip(blocks, SEEDS, strict=True):
        _write(folder, setup, [seed])
    merged = tmp_path / "merged"
    merged.mkdir()
    montecarlo.merge_blocks(blocks, merged, "y")
    assert artifacts.check_manifest(merged, "y") is None
    cells, meta = results.read_monte_carlo(merged)
    assert [(c.method, c.ensemble_size, c.scenario) for c in cells] == [
        ("enkf_sr", 20, "free"), ("enkf_sr", 20, "reach")]
    for c in cells:
        one = whole.get(scenario=c.scenario)
        assert c.seeds.tobytes() == one.seeds.tobytes()
        assert list(c.scores) == list(one.scores) and "rmse_burn_in" in c.scores
        for key in c.scores:
            assert c.scores[key].tobytes() == one.scores[key].tobytes(), key
    with np.load(merged / "mc.npz") as merged_npz, np.load(tmp_path / "whole" / "mc.npz") as w:
        assert merged_npz.files == w.files  # the same file, key for key
    assert meta["blocks"] == 5 and meta["scenarios"]["free"]["seeds"] == 5
    assert meta["name"] == "enkf_sr-20" and meta["inputs_hash"] == "y"
