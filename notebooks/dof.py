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
# # Multi-DOF study: every point at n links
#
# The chain family of `params/arm.yaml` at `links` links, released free, its n angles measured
# (`armlib.pipeline.dofgrid`). At each ensemble size N > n, each method's multiplicative
# inflation is tuned on the tuning seeds (the factor with the lowest mean velocity RMSE after
# the burn-in, `dofstudy.best_inflation`), then the method runs on the test seeds untuned (no
# inflation, the paper's filters) and tuned; the reference runs on the longest list of test
# seeds (every size's are its first).
# Writes `dof.npz` and `dof.json` through `armlib.pipeline.results` (a `Dof`), and a Rerun
# recording of one run (the first test seed of the last method at the largest N, untuned):
# `make view RUN=dof-n<links>`.

# %% tags=["parameters"]
links = 3
ensemble_sizes = [5, 10]
methods = ["enkf", "enkf_sr"]
reference = "ukf"
seeds = [[1000, 1001, 1002], [1000, 1001]]   # test seeds, per ensemble size
tuning_seeds = [[101000], [101000]]            # tuning seeds, per ensemble size
inflation = [1.0, 1.1]
burn_in = 0.5              # s
divergence = 0.1           # rad/s
params_dir = None          # None: the checkout's params/
output_dir = None          # None: reports/explore/dof
duration = None            # s; None: study.yaml's dof.duration
record = True              # a Rerun recording of one run (the last method, largest N)
inputs_hash = ""

# %%
from pathlib import Path

import numpy as np

from armlib import experiment
from armlib.pipeline import artifacts, dofgrid, dofstudy, params, paths, results

setup = params.load(params_dir)
point = dofgrid.dof_setup(setup, links, duration)
steps = point.scenario("free").steps
burn = int(round(burn_in / point.dt))
out_dir = Path(output_dir) if output_dir else paths.EXPLORE / "dof"
KEEP = ("rmse", "rmse_burn_in", "consistency_burn_in")
cells = []


def monte_carlo(method, size, on, factor, stage):
    """One cell: ``method`` at N = size on the seeds ``on``, inflation ``factor``."""
    scores, seconds = experiment.monte_carlo(point, "free", method, size, on,
                                             burn_in_steps=burn, inflation=factor,
                                             faults="nan")
    cells.append(results.DofCell(links, method, size, factor, stage, np.array(on),
                                 {k: scores[k] for k in KEEP}, seconds))
    return cells[-1]


# %%
for method in methods:
    for size, test, tune in zip(ensemble_sizes, seeds, tuning_seeds, strict=True):
        tuning = [monte_carlo(method, size, tune, f, "tuning") for f in inflation]
        best = dofstudy.best_inflation(tuning, divergence)
        untuned = monte_carlo(method, size, test, 1.0, "untuned")
        if best == 1.0:
            cells.append(results.DofCell(links, method, size, 1.0, "tuned", untuned.seeds,
                                         untuned.scores, untuned.seconds))
        else:
            monte_carlo(method, size, test, best, "tuned")
        print(f"n = {links}, {method} N = {size}: inflation {best:g}; velocity RMSE after the "
              f"burn-in untuned {np.nanmean(dofstudy.velocity_rmse(untuned)):.5f}, tuned "
              f"{np.nanmean(dofstudy.velocity_rmse(cells[-1])):.5f} rad/s")
ref = monte_carlo(reference, max(ensemble_sizes), max(seeds, key=len), 1.0, "untuned")
print(f"n = {links}, {reference}: {np.nanmean(dofstudy.velocity_rmse(ref)):.5f} rad/s")

# %%
out_dir.mkdir(parents=True, exist_ok=True)
if record:
    from armlib.pipeline import recording

    shown = experiment.run(point, "free", methods[-1], max(ensemble_sizes), seeds[-1][0],
                           keep_ensembles=True)
    recording.write_recording(
        out_dir / "recording.rrd", t=shown.truth.t[1:], truth=shown.truth.x[1:],
        estimate=shown.result.mean, spread=shown.result.spread, observations=shown.truth.z[1:],
        arm=point.chain, ensembles=shown.result.ensembles, application_id="armlib",
        recording_id=f"dof-n{links}", max_ensemble_points=setup.recording.max_ensemble_points)

# %%
results.write_dof(out_dir, results.Dof(links, results.Records(cells), steps, burn, point.dt,
                                       divergence),
                  inputs_hash=inputs_hash, versions=artifacts.package_versions(),
                  date=artifacts.utc_now())
print(f"wrote {out_dir}")
