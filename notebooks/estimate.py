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
# # One run: estimating the arm's joint velocities with an ensemble Kalman filter
#
# Herlambang et al. estimate the shoulder and elbow angular velocities $\omega_1, \omega_2$ of a
# planar two-link arm from noisy measurements with the EnKF and the square-root EnKF (EnKF-SR).
# This notebook is **one run**: it simulates the truth (eq. 4) and the measured joint angles (eq.
# 5),
# runs one filter, plots the estimates against the truth (the paper's Figures 2 and 3), and writes
# `metrics.json`, `trajectory.npz` and a Rerun recording `recording.rrd`.
#
# `make report` executes it with papermill once per method and ensemble size (from
# `params/runs.yaml`). To explore, change the cell below and run all cells; the outputs go to
# `reports/explore/` unless `output_dir` is set.

# %% tags=["parameters"]
# Parameters (papermill overrides these; every other number comes from params_dir)
scenario = "free"          # "free" (paper eq. 2, no torque) or "reach" (inverse kinematics)
method = "enkf_sr"         # "enkf" (eqs. 7-16) or "enkf_sr" (eqs. 17-34, corrected)
ensemble_size = 300        # N, members
seed = 1                   # one seed: truth, measurements, first guess and filter noise
params_dir = None          # None: the checkout's params/
output_dir = None          # None: reports/explore/SCENARIO-METHOD-N-seedS
duration = None            # s; None: params/scenario.yaml
record = True              # write the Rerun recording
inputs_hash = ""           # set by the pipeline: what this run's outputs were made from

# %%
# %matplotlib inline
from pathlib import Path

import matplotlib.pyplot as plt
from IPython.display import HTML, display

from armlib import experiment, kinematics
from armlib.arm import STATE_NAMES
from armlib.pipeline import artifacts, params, paths, results

setup = params.load(params_dir)
params.check_run(setup, scenario=scenario, method=method, ensemble_size=ensemble_size,
                 seed=seed, duration=duration)  # one-line errors before anything runs
name = params.Run(scenario, method, ensemble_size, seed).name
out_dir = Path(output_dir) if output_dir else paths.EXPLORE / f"{name}-seed{seed}"
run_spec = {"scenario": scenario, "method": method, "ensemble_size": ensemble_size,
            "seed": seed, "duration": duration}
params_hash = setup.inputs_hash("arm.yaml:paper", "scenario.yaml", "noise.yaml", "runs.yaml:filter",
                                "runs.yaml:recording", extra=run_spec)  # what this run reads
out = experiment.run(setup, scenario, method, ensemble_size, seed, duration=duration,
                     keep_ensembles=record)
t, x, z = out.truth.t[1:], out.truth.x[1:], out.truth.z[1:]
mean, spread = out.result.mean, out.result.spread
print(f"{name}: {out.scenario.steps} steps of {setup.dt} s, filter {out.filter_seconds:.3f} s")

# %% [markdown]
# ## Estimated joint velocities against the truth (the paper's Figures 2 and 3)
#
# The band is the ensemble mean $\pm$ one ensemble standard deviation.

# %%
labels = {2: ("omega1", "shoulder"), 3: ("omega2", "elbow")}
fig, axes = plt.subplots(2, 1, figsize=(9, 5.5), sharex=True, constrained_layout=True)
for ax, (i, (_, joint)) in zip(axes, labels.items(), strict=True):
    ax.plot(t, x[:, i], color="black", lw=1.2, label="truth")
    ax.plot(t, mean[:, i], color="C1", lw=1.0, label=f"{method} mean, N = {ensemble_size}")
    ax.fill_between(t, mean[:, i] - spread[:, i], mean[:, i] + spread[:, i], color="C1",
                    alpha=0.3, lw=0, label="mean $\\pm$ spread")
    ax.set_ylabel(f"$\\omega_{i - 1}$ {joint} (rad/s)")
    ax.legend(loc="upper right", fontsize=8)
axes[-1].set_xlabel("t (s)")
axes[0].set_title(f"{scenario} scenario, seed {seed}")
plt.show()

# %% [markdown]
# ## Hand path in the plane (forward kinematics of the angles)

# %%
_, hand_true = kinematics.forward(setup.arm, out.truth.x[:, :2])
_, hand_est = kinematics.forward(setup.arm, mean[:, :2])
_, hand_meas = kinematics.forward(setup.arm, out.truth.z[:, :2])
fig, ax = plt.subplots(figsize=(5.5, 5), constrained_layout=True)
ax.plot(hand_meas[:, 0], hand_meas[:, 1], ".", ms=1.5, color="0.6", label="from measured angles")
if out.scenario.desired_hand is not None:
    ax.plot(*out.scenario.desired_hand.T, "--", color="C2", lw=1, label="planned (min. jerk)")
ax.plot(hand_true[:, 0], hand_true[:, 1], color="black", lw=1.2, label="truth")
ax.plot(hand_est[:, 0], hand_est[:, 1], color="C1", lw=1.0, label="estimate")
elbow0, hand0 = kinematics.forward(setup.arm, out.truth.x[0, :2])
ax.plot([0, elbow0[0], hand0[0]], [0, elbow0[1], hand0[1]], "o-", color="C0", lw=3,
        label="arm at t = 0")
ax.set_aspect("equal")
ax.set_xlabel("x (m)")
ax.set_ylabel("y (m)")
ax.legend(fontsize=8)
plt.show()

# %% [markdown]
# ## Scores
#
# RMSE over every analysis step; accuracy $= 100\,(1 - \mathrm{RMSE}/\mathrm{RMS}(\text{truth}))$
# (the paper's "accuracy" is undefined there; this is our definition); consistency
# $=\overline{e^2}/\overline{\sigma^2}$, near 1 when the spread matches the error.

# %%
names = STATE_NAMES
units = ("rad", "rad", "rad/s", "rad/s")
rows = "".join(
    f"<tr><td>{n}</td><td>{out.scores['rmse'][i]:.5f} {units[i]}</td>"
    f"<td>{out.scores['accuracy'][i]:.1f} %</td><td>{out.scores['spread'][i]:.5f}</td>"
    f"<td>{out.scores['consistency'][i]:.2f}</td></tr>" for i, n in enumerate(names))
display(HTML("<table><tr><th>state</th><th>RMSE</th><th>accuracy</th><th>RMS spread</th>"
             f"<th>consistency</th></tr>{rows}</table>"))

# %%
# Outputs (the pipeline installs the folder whole, with a manifest of every file).
out_dir.mkdir(parents=True, exist_ok=True)
if record:
    from armlib.pipeline import recording

    recording.write_recording(
        out_dir / "recording.rrd", t=t, truth=x, estimate=mean, spread=spread, observations=z,
        arm=setup.arm, ensembles=out.result.ensembles, application_id="armlib",
        recording_id=name,
        max_ensemble_points=setup.recording.max_ensemble_points)
per_state = {k: dict(zip(names, out.scores[k], strict=True)) for k in out.scores}
results.write_run(out_dir, results.SingleRun(
    name, scenario, method, ensemble_size, seed, metrics={
        "steps": out.scenario.steps, "dt": setup.dt, "duration": out.scenario.steps * setup.dt,
        **per_state, "filter_seconds": out.filter_seconds,
        "filter_cpu_seconds": out.filter_cpu_seconds, "params_hash": params_hash,
        "inputs_hash": inputs_hash, "versions": artifacts.package_versions(),
        "date": artifacts.utc_now(), "recording": "recording.rrd" if record else None},
    trajectory={"t": out.truth.t, "x": out.truth.x, "z": out.truth.z, "mean": mean,
                "spread": spread}))
print(f"wrote {out_dir}")
