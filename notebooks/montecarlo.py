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
# # Monte Carlo: one method and ensemble size over many seeds
#
# Each seed is a new truth, new measurements and a new first guess; the seeds are the same for
# every method and ensemble size, so differences between them can be measured seed by seed
# (paired, on common random numbers). The seeds run as one leading array axis through `armlib`.
# Writes `mc.npz` (per-seed scores) and `mc.json`. Filter times are measured apart, by
# `timing.ipynb`, which runs alone on the machine.

# %% tags=["parameters"]
method = "enkf_sr"
ensemble_size = 300
seeds = {"free": [1000, 1001, 1002, 1003], "reach": [1000, 1001, 1002, 1003]}
params_dir = None          # None: the checkout's params/
output_dir = None          # None: reports/explore/mc-METHOD-N
duration = None            # s; None: params/scenario.yaml
burn_in = None             # s; also score after this burn-in (mc.npz's SCENARIO/KEY_burn_in)
inputs_hash = ""

# %%
# %matplotlib inline
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from armlib import experiment
from armlib.pipeline import artifacts, params, paths, results

setup = params.load(params_dir)
name = results.cell_name(method, ensemble_size)
for scenario, seed_list in seeds.items():
    for s in seed_list:
        params.check_run(setup, scenario=scenario, method=method, ensemble_size=ensemble_size,
                         seed=s, duration=duration)
out_dir = Path(output_dir) if output_dir else paths.EXPLORE / f"mc-{name}"
cells, steps = [], {}
for scenario, seed_list in seeds.items():
    burn = 0 if burn_in is None else int(round(burn_in / setup.dt))
    scores, batch_seconds = experiment.monte_carlo(setup, scenario, method, ensemble_size,
                                                   seed_list, duration=duration,
                                                   burn_in_steps=burn)
    cells.append(results.Cell(method, ensemble_size, scenario, np.array(seed_list), scores,
                              batch_seconds))
    steps[scenario] = setup.scenario(scenario, duration).steps
    print(f"{scenario}: {len(seed_list)} seeds, mean RMSE omega = "
          f"{scores['rmse'][:, 2].mean():.4f}, {scores['rmse'][:, 3].mean():.4f} rad/s")

# %%
fig, axes = plt.subplots(1, len(seeds), figsize=(4.5 * len(seeds), 3), squeeze=False,
                         constrained_layout=True)
for ax, cell in zip(axes[0], cells, strict=True):
    r = cell.scores["rmse"]
    ax.hist(r[:, 2], bins=20, alpha=0.6, label="omega1")
    ax.hist(r[:, 3], bins=20, alpha=0.6, label="omega2")
    ax.set_xlabel("RMSE over one run (rad/s)")
    ax.set_title(f"{cell.scenario}: {method}, N = {ensemble_size}")
    ax.legend()
plt.show()

# %%
results.write_monte_carlo(out_dir, cells, steps, inputs_hash=inputs_hash,
                          versions=artifacts.package_versions(), date=artifacts.utc_now())
print(f"wrote {out_dir}")
