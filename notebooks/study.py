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
# # Parameter study: a group of grid points
#
# Each grid point is a set-up the paper leaves open (the angles' measurement noise sd, the
# velocities' process noise sd per step, the velocities' first-guess spread, the time step, the
# free arm's initial velocities and angles per joint),
# derived from `params/` by `params.variant`. At each point, a Monte Carlo of every method and
# ensemble size of `params/study.yaml` on the `free` scenario, on the same seeds (common random
# numbers), scored over every analysis step and after the burn-in (RMSE, (S, 4) per seed).
# Writes `study.npz` and `study.json` through `armlib.pipeline.results` (a `Study`).

# %% tags=["parameters"]
points = [{"r_sd": 0.005, "q_sd": 0.001, "guess_omega_sd": 1.0, "dt": 0.01, "omega0_1": 1.0,
           "omega0_2": -1.0, "theta0_1": 0.7853981633974483, "theta0_2": 1.5707963267948966}]
methods = ["enkf", "enkf_sr"]
ensemble_sizes = [20, 200]
seeds = [1000, 1001, 1002, 1003]
burn_in = 1.0              # s
params_dir = None          # None: the checkout's params/
output_dir = None          # None: reports/explore/study
duration = None            # s; None: params/scenario.yaml
inputs_hash = ""

# %%
import time
from pathlib import Path

import numpy as np

from armlib import experiment
from armlib.pipeline import artifacts, params, paths, results

setup = params.load(params_dir)
out_dir = Path(output_dir) if output_dir else paths.EXPLORE / "study"
done = []
for values in points:
    point = params.Point(**values)
    setup_p = params.variant(setup, **values)
    steps = setup_p.scenario("free", duration).steps
    burn = int(round(burn_in / point.dt))
    start = time.process_time()
    cells = []
    for m in methods:
        for n in ensemble_sizes:
            scores, _ = experiment.monte_carlo(setup_p, "free", m, n, seeds, duration=duration,
                                               burn_in_steps=burn)
            cells.append(results.Cell(m, n, "free", np.array(seeds),
                                      {key: scores[key] for key in ("rmse", "rmse_burn_in")}))
    done.append(results.StudyPoint(point, results.Cells(cells), steps, burn,
                                   time.process_time() - start))
    last = done[-1].cells.get(method=methods[0], ensemble_size=ensemble_sizes[-1])
    print(f"{point.name}: {steps} steps, {done[-1].cpu_seconds:.1f} CPU s; "
          f"{methods[0]} N = {ensemble_sizes[-1]} RMSE omega = "
          f"{last.scores['rmse'][:, 2:].mean(0)}")

# %%
results.write_study(out_dir, results.Study(results.Records(done), tuple(methods),
                                           tuple(ensemble_sizes), np.array(seeds), burn_in),
                    inputs_hash=inputs_hash, versions=artifacts.package_versions(),
                    date=artifacts.utc_now())
print(f"wrote {out_dir}")
