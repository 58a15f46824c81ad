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
# # Calibration: the unstated set-up fitted to the paper's EnKF RMSE
#
# `armlib.calibration.fit`: least squares on the logarithms of the magnitudes of the parameters
# of `params/study.yaml`'s `calibration` section (by default the truth's initial velocities,
# the noise kept at `params/noise.yaml`'s values), so that the Monte Carlo mean RMSE of omega1 and
# omega2 of the EnKF at the paper's ensemble size (over every analysis step, like the paper's
# single number) equals the paper's Table 1, on fixed seeds (a deterministic objective). Then
# Table 1's cells and the reference estimators are run again under the calibrated set-up, on
# the Table 1 seeds. Writes `calibration.json` (the fit) and `calibration.npz` (per-seed
# scores like `mc.npz`) through `armlib.pipeline.results` (a `Calibration`).

# %% tags=["parameters"]
calibration = {"parameters": ["omega0_1", "omega0_2"], "start": [1.0, -1.0],
               "lower": [0.02, -5.0], "upper": [5.0, -0.02], "method": "enkf",
               "ensemble_size": 200, "seeds": [1000, 1001, 1002], "max_evaluations": 10}
targets = [0.02351, 0.0352]  # the paper's RMSE omega1, omega2 of that cell
cells = [{"method": "enkf", "ensemble_size": 200},  # run under the calibrated set-up
         {"method": "enkf_sr", "ensemble_size": 200}]
seeds = [1000, 1001, 1002]                 # their seeds
references = [{"method": "ekf", "ensemble_size": 300, "seeds": [1000, 1001]}]  # with their seeds
burn_in = 1.0              # s
params_dir = None          # None: the checkout's params/
output_dir = None          # None: reports/explore/calibration
duration = None            # s; None: params/scenario.yaml
inputs_hash = ""

# %%
import time
from pathlib import Path

import numpy as np

from armlib import calibration as cal
from armlib import experiment
from armlib.pipeline import artifacts, params, paths, results

setup = params.load(params_dir)
out_dir = Path(output_dir) if output_dir else paths.EXPLORE / "calibration"
names = calibration["parameters"]


def evaluate(values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    point = params.variant(setup, **dict(zip(names, map(float, values), strict=True)))
    return cal.monte_carlo_means(point, method=calibration["method"],
                                 ensemble_size=calibration["ensemble_size"],
                                 seeds=calibration["seeds"], duration=duration)


start = time.perf_counter()
fit = cal.fit(evaluate, targets, calibration["start"], names, lower=calibration["lower"],
              upper=calibration["upper"], max_evaluations=calibration["max_evaluations"])
fit_seconds = time.perf_counter() - start
for name, v, sd, bound in zip(fit.names, fit.values, fit.sd, fit.at_bound, strict=True):
    print(f"{name} = {v:.4g} ± {sd:.2g}{' (at its bound)' if bound else ''}")
print(f"model {fit.model} vs targets {fit.targets}: residual {fit.residual} "
      f"({fit.evaluations} evaluations, {fit_seconds:.0f} s; {fit.message})")
print(f"Jacobian condition number {fit.condition:.3g}"
      + (" (near-singular)" if fit.near_singular else ""))

# %%
calibrated = params.variant(setup, **dict(zip(names, map(float, fit.values), strict=True)))
burn = int(round(burn_in / calibrated.dt))
done = []
for c in [c | {"seeds": seeds} for c in cells] + list(references):
    m, n = c["method"], c["ensemble_size"]
    scores, _ = experiment.monte_carlo(calibrated, "free", m, n, list(c["seeds"]),
                                       duration=duration, burn_in_steps=burn)
    done.append(results.Cell(m, n, "free", np.array(c["seeds"]), scores))
    print(f"calibrated {m}, N = {n}: RMSE omega = {scores['rmse'][:, 2:].mean(0)}, after the "
          f"burn-in {scores['rmse_burn_in'][:, 2:].mean(0)}")

# %%
results.write_calibration(out_dir, results.Calibration(fit.as_dict(), calibration,
                                                       results.Cells(done)),
                          fit_seconds=fit_seconds,
                          setup=params.default_point(calibrated).as_dict(),
                          inputs_hash=inputs_hash, versions=artifacts.package_versions(),
                          date=artifacts.utc_now())
print(f"wrote {out_dir}")
