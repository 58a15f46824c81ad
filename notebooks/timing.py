# ---
# jupyter:
#   jupytext:
#     text_representation:
#       extension: .py
#       format_name: percent
#       format_version: '1.3'
#   kernelspec:
#     display_name: Python (armlib)
#     language: python
#     name: armlib
# ---

# %% [markdown]
# # Timing: the filter's cost per Table 1 cell and per sweep point
#
# Every (method, N) is timed as single runs on the first seeds of its Monte Carlo: the process's CPU
# time around the filter alone, the best of a few repeats per seed (the wall time is kept too).
# This execution runs alone on the machine, and goes seed by seed through every cell in turn, so a
# slow moment of the machine falls on all cells alike and the paired comparisons stay fair.
# Writes `timing.npz` and `timing.json`.

# %% tags=["parameters"]
cells = [{"method": "enkf", "ensemble_size": 300, "seeds": {"free": [1000, 1001]}},
         {"method": "enkf_sr", "ensemble_size": 300, "seeds": {"free": [1000, 1001]}}]
best_of = 3                # runs per timed seed; the fastest is kept
params_dir = None          # None: the checkout's params/
output_dir = None          # None: reports/explore/timing
duration = None            # s; None: params/scenario.yaml
inputs_hash = ""

# %%
# %matplotlib inline
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from armlib import experiment
from armlib.pipeline import artifacts, params, paths, results

setup = params.load(params_dir)
out_dir = Path(output_dir) if output_dir else paths.EXPLORE / "timing"
out_dir.mkdir(parents=True, exist_ok=True)
found = {}
scenarios = sorted({sc for c in cells for sc in c["seeds"]})
for scenario in scenarios:
    depth = max(len(c["seeds"].get(scenario, [])) for c in cells)
    for i in range(depth):  # seed by seed, every cell in turn
        for c in cells:
            seed_list = c["seeds"].get(scenario, [])
            if i >= len(seed_list):
                continue
            runs = [experiment.run(setup, scenario, c["method"], c["ensemble_size"],
                                   seed_list[i], duration=duration) for _ in range(best_of)]
            entry = found.setdefault((scenario, c["method"], c["ensemble_size"]),
                                     {"seeds": [], "seconds": [], "wall_seconds": []})
            entry["seeds"].append(seed_list[i])
            entry["seconds"].append(min(o.filter_cpu_seconds for o in runs))
            entry["wall_seconds"].append(min(o.filter_seconds for o in runs))
timing = results.Timing(results.Records(
    results.TimedCell(*key, **{k: np.array(v) for k, v in e.items()})
    for key, e in found.items()), best_of)
for t in timing.cells:
    print(f"{t.scenario}, {t.method}, N = {t.ensemble_size}: median {np.median(t.seconds):.4f} s "
          f"CPU over {len(t.seconds)} seeds")

# %%
fig, axes = plt.subplots(1, len(scenarios), figsize=(5 * len(scenarios), 3.2),
                         squeeze=False, constrained_layout=True)
for ax, scenario in zip(axes[0], scenarios, strict=True):
    for method in sorted({c["method"] for c in cells}):
        pts = sorted((t.ensemble_size, np.median(t.seconds))
                     for t in timing.cells.select(scenario=scenario, method=method))
        ax.loglog(*zip(*pts, strict=True), "o-", ms=3, label=method)
    ax.set_xlabel("ensemble size N")
    ax.set_ylabel("filter CPU time per run (s)")
    ax.set_title(scenario)
    ax.legend()
plt.show()

# %%
results.write_timing(out_dir, timing, cells=len(cells), inputs_hash=inputs_hash,
                     versions=artifacts.package_versions(), date=artifacts.utc_now())
print(f"wrote {out_dir}")
