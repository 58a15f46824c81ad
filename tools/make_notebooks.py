"""Write notebooks/estimate.ipynb and notebooks/report.ipynb (no outputs) from the cells here.

The committed .ipynb files are the sources papermill runs; this script is how they are kept
readable in review: edit the cells below, run `python tools/make_notebooks.py`, commit both.
"""

from pathlib import Path

import nbformat
from nbformat.v4 import new_code_cell, new_markdown_cell, new_notebook

HERE = Path(__file__).resolve().parents[1] / "notebooks"
KERNEL = {"name": "armlib", "display_name": "Python (armlib)", "language": "python"}


def notebook(cells):
    nb = new_notebook(cells=cells)
    nb.metadata["kernelspec"] = KERNEL
    nb.metadata["language_info"] = {"name": "python"}
    for i, cell in enumerate(nb.cells):
        cell["id"] = f"cell-{i:02d}"
    return nb


def params_cell(src):
    cell = new_code_cell(src)
    cell.metadata["tags"] = ["parameters"]
    return cell


ESTIMATE = [
    new_markdown_cell(r"""# One run: estimating the arm's joint velocities with an ensemble Kalman filter

Herlambang et al. estimate the shoulder and elbow angular velocities $\omega_1, \omega_2$ of a
planar two-link arm from noisy measurements with the EnKF and the square-root EnKF (EnKF-SR).
This notebook is **one run**: it simulates the truth (eq. 4) and the measured joint angles (eq. 5),
runs one filter, plots the estimates against the truth (the paper's Figures 2 and 3), and writes
`metrics.json`, `trajectory.npz` and a Rerun recording `recording.rrd`.

`make report` executes it with papermill once per method and ensemble size (from
`params/runs.yaml`). To explore, change the cell below and run all cells; the outputs go to
`reports/explore/` unless `output_dir` is set."""),
    params_cell("""# Parameters (papermill overrides these; every other number comes from params_dir)
scenario = "free"          # "free" (paper eq. 2, no torque) or "reach" (inverse kinematics)
method = "enkf_sr"         # "enkf" (eqs. 7-16) or "enkf_sr" (eqs. 17-34, corrected)
ensemble_size = 300        # N, members
seed = 1                   # one seed: truth, measurements, first guess and filter noise
params_dir = "../params"
output_dir = None          # None: ../reports/explore/SCENARIO-METHOD-N
duration = None            # s; None: params/scenario.yaml
record = True              # write the Rerun recording
inputs_hash = ""           # set by the pipeline: what this run's outputs were made from"""),
    new_code_cell("""%matplotlib inline
from pathlib import Path

import matplotlib.pyplot as plt
from IPython.display import HTML, display

from armlib import artifacts, experiment, kinematics, params

setup = params.load(params_dir)
name = f"{scenario}-{method}-{ensemble_size}"
out_dir = Path(output_dir) if output_dir else Path("../reports/explore") / name
out_dir.mkdir(parents=True, exist_ok=True)
run_spec = {"scenario": scenario, "method": method, "ensemble_size": ensemble_size,
            "seed": seed, "duration": duration}
params_hash = setup.inputs_hash("arm.yaml", "scenario.yaml", "noise.yaml", "runs.yaml",
                                extra=run_spec)
out = experiment.run(setup, scenario, method, ensemble_size, seed, duration=duration,
                     keep_ensembles=record)
t, x, z = out.truth.t[1:], out.truth.x[1:], out.truth.z[1:]
mean, spread = out.result.mean, out.result.spread
print(f"{name}: {out.scenario.steps} steps of {setup.dt} s, filter {out.filter_seconds:.3f} s")"""),
    new_markdown_cell(r"""## Estimated joint velocities against the truth (the paper's Figures 2 and 3)

The band is the ensemble mean $\pm$ one ensemble standard deviation."""),
    new_code_cell("""labels = {2: ("omega1", "shoulder"), 3: ("omega2", "elbow")}
fig, axes = plt.subplots(2, 1, figsize=(9, 5.5), sharex=True, constrained_layout=True)
for ax, (i, (_, joint)) in zip(axes, labels.items(), strict=True):
    ax.plot(t, x[:, i], color="black", lw=1.2, label="truth")
    ax.plot(t, mean[:, i], color="C1", lw=1.0, label=f"{method} mean, N = {ensemble_size}")
    ax.fill_between(t, mean[:, i] - spread[:, i], mean[:, i] + spread[:, i], color="C1",
                    alpha=0.3, lw=0, label="mean $\\\\pm$ spread")
    ax.set_ylabel(f"$\\\\omega_{i - 1}$ {joint} (rad/s)")
    ax.legend(loc="upper right", fontsize=8)
axes[-1].set_xlabel("t (s)")
axes[0].set_title(f"{scenario} scenario, seed {seed}")
plt.show()"""),
    new_markdown_cell("## Hand path in the plane (forward kinematics of the angles)"),
    new_code_cell("""_, hand_true = kinematics.forward(setup.arm, out.truth.x[:, :2])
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
plt.show()"""),
    new_markdown_cell(r"""## Scores

RMSE over every analysis step; accuracy $= 100\,(1 - \mathrm{RMSE}/\mathrm{RMS}(\text{truth}))$
(the paper's "accuracy" is undefined there; this is our definition); consistency
$=\overline{e^2}/\overline{\sigma^2}$, near 1 when the spread matches the error."""),
    new_code_cell("""names = experiment.STATE_NAMES
units = ("rad", "rad", "rad/s", "rad/s")
rows = "".join(
    f"<tr><td>{n}</td><td>{out.scores['rmse'][i]:.5f} {units[i]}</td>"
    f"<td>{out.scores['accuracy'][i]:.1f} %</td><td>{out.scores['spread'][i]:.5f}</td>"
    f"<td>{out.scores['consistency'][i]:.2f}</td></tr>" for i, n in enumerate(names))
display(HTML("<table><tr><th>state</th><th>RMSE</th><th>accuracy</th><th>RMS spread</th>"
             f"<th>consistency</th></tr>{rows}</table>"))"""),
    new_code_cell("""# Outputs: trajectory and recording first, metrics.json last (it marks the run complete).
artifacts.save_npz(out_dir / "trajectory.npz", t=out.truth.t, x=out.truth.x, z=out.truth.z,
                   mean=mean, spread=spread)
if record:
    from armlib import recording

    recording.write_recording(
        out_dir / "recording.rrd", t=t, truth=x, estimate=mean, spread=spread, observations=z,
        arm=setup.arm, ensembles=out.result.ensembles, application_id="armlib",
        recording_id=name,
        max_ensemble_points=setup.options["recording"]["max_ensemble_points"])
per_state = {k: dict(zip(names, out.scores[k], strict=True)) for k in out.scores}
artifacts.write_json(out_dir / "metrics.json", {
    "run": name, "scenario": scenario, "method": method, "ensemble_size": ensemble_size,
    "seed": seed, "steps": out.scenario.steps, "dt": setup.dt,
    "duration": out.scenario.steps * setup.dt, **per_state,
    "filter_seconds": out.filter_seconds, "filter_cpu_seconds": out.filter_cpu_seconds,
    "params_hash": params_hash,
    "inputs_hash": inputs_hash, "versions": artifacts.package_versions(),
    "date": artifacts.utc_now(), "recording": "recording.rrd" if record else None,
})
print(f"wrote {out_dir}")"""),
]

MONTECARLO = [
    new_markdown_cell(r"""# Monte Carlo: one method and ensemble size over many seeds

Each seed is a new truth, new measurements and a new first guess; the seeds are the same for
every method and ensemble size, so differences between them can be measured seed by seed
(paired, on common random numbers). The seeds run as one leading array axis through `armlib`.
Writes `mc.npz` (per-seed scores) and `mc.json`. Filter times are measured apart, by
`timing.ipynb`, which runs alone on the machine."""),
    params_cell("""method = "enkf_sr"
ensemble_size = 300
seeds = {"free": [1000, 1001, 1002, 1003], "reach": [1000, 1001, 1002, 1003]}
params_dir = "../params"
output_dir = None          # None: ../reports/explore/mc-METHOD-N
duration = None            # s; None: params/scenario.yaml
inputs_hash = \"\""""),
    new_code_cell("""%matplotlib inline
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from armlib import artifacts, experiment, params

setup = params.load(params_dir)
name = f"{method}-{ensemble_size}"
out_dir = Path(output_dir) if output_dir else Path("../reports/explore") / f"mc-{name}"
out_dir.mkdir(parents=True, exist_ok=True)
arrays, summary = {}, {}
for scenario, seed_list in seeds.items():
    scores, batch_seconds = experiment.monte_carlo(setup, scenario, method, ensemble_size,
                                                   seed_list, duration=duration)
    for k, v in scores.items():
        arrays[f"{scenario}/{k}"] = v
    arrays[f"{scenario}/seeds"] = np.array(seed_list)
    steps = setup.scenario(scenario, duration).steps
    summary[scenario] = {
        "seeds": len(seed_list), "steps": steps,
        "rmse_mean": dict(zip(experiment.STATE_NAMES, scores["rmse"].mean(0), strict=True)),
        "batch_seconds_per_run_step": batch_seconds / (len(seed_list) * steps),
    }
    print(f"{scenario}: {len(seed_list)} seeds, mean RMSE omega = "
          f"{scores['rmse'][:, 2].mean():.4f}, {scores['rmse'][:, 3].mean():.4f} rad/s")"""),
    new_code_cell("""fig, axes = plt.subplots(1, len(seeds), figsize=(4.5 * len(seeds), 3), squeeze=False,
                         constrained_layout=True)
for ax, scenario in zip(axes[0], seeds, strict=True):
    r = arrays[f"{scenario}/rmse"]
    ax.hist(r[:, 2], bins=20, alpha=0.6, label="omega1")
    ax.hist(r[:, 3], bins=20, alpha=0.6, label="omega2")
    ax.set_xlabel("RMSE over one run (rad/s)")
    ax.set_title(f"{scenario}: {method}, N = {ensemble_size}")
    ax.legend()
plt.show()"""),
    new_code_cell("""artifacts.save_npz(out_dir / "mc.npz", **arrays)
artifacts.write_json(out_dir / "mc.json", {
    "name": name, "method": method, "ensemble_size": ensemble_size, "scenarios": summary,
    "inputs_hash": inputs_hash,
    "versions": artifacts.package_versions(), "date": artifacts.utc_now()})
print(f"wrote {out_dir}")"""),
]

TIMING = [
    new_markdown_cell(r"""# Timing: the filter's cost per Table 1 cell and per sweep point

Every (method, N) is timed as single runs on the first seeds of its Monte Carlo: the process's CPU
time around the filter alone, the best of a few repeats per seed (the wall time is kept too).
This execution runs alone on the machine, and goes seed by seed through every cell in turn, so a
slow moment of the machine falls on all cells alike and the paired comparisons stay fair.
Writes `timing.npz` and `timing.json`."""),
    params_cell("""cells = [{"method": "enkf", "ensemble_size": 300, "seeds": {"free": [1000, 1001]}},
         {"method": "enkf_sr", "ensemble_size": 300, "seeds": {"free": [1000, 1001]}}]
best_of = 3                # runs per timed seed; the fastest is kept
params_dir = "../params"
output_dir = None          # None: ../reports/explore/timing
duration = None            # s; None: params/scenario.yaml
inputs_hash = \"\""""),
    new_code_cell("""%matplotlib inline
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from armlib import artifacts, experiment, params

setup = params.load(params_dir)
out_dir = Path(output_dir) if output_dir else Path("../reports/explore") / "timing"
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
            entry = found.setdefault(f"{scenario}/{c['method']}-{c['ensemble_size']}",
                                     {"seeds": [], "seconds": [], "wall_seconds": []})
            entry["seeds"].append(seed_list[i])
            entry["seconds"].append(min(o.filter_cpu_seconds for o in runs))
            entry["wall_seconds"].append(min(o.filter_seconds for o in runs))
arrays = {f"{key}/{k}": np.array(v) for key, e in found.items() for k, v in e.items()}
for key, e in found.items():
    print(f"{key}: median {np.median(e['seconds']):.4f} s CPU over {len(e['seconds'])} seeds")"""),
    new_code_cell("""fig, axes = plt.subplots(1, len(scenarios), figsize=(5 * len(scenarios), 3.2),
                         squeeze=False, constrained_layout=True)
for ax, scenario in zip(axes[0], scenarios, strict=True):
    for method in sorted({c["method"] for c in cells}):
        pts = sorted((c["ensemble_size"], np.median(found[f"{scenario}/{method}-"
                                                          f"{c['ensemble_size']}"]["seconds"]))
                     for c in cells if c["method"] == method and scenario in c["seeds"])
        ax.loglog(*zip(*pts, strict=True), "o-", ms=3, label=method)
    ax.set_xlabel("ensemble size N")
    ax.set_ylabel("filter CPU time per run (s)")
    ax.set_title(scenario)
    ax.legend()
plt.show()"""),
    new_code_cell("""artifacts.save_npz(out_dir / "timing.npz", **arrays)
artifacts.write_json(out_dir / "timing.json", {
    "best_of": best_of, "cells": len(cells), "inputs_hash": inputs_hash,
    "median_cpu_seconds": {k: float(np.median(e["seconds"])) for k, e in found.items()},
    "versions": artifacts.package_versions(), "date": artifacts.utc_now()})
print(f"wrote {out_dir}")"""),
]

if __name__ == "__main__":
    import sys

    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from report_cells import REPORT

    nbformat.write(notebook(ESTIMATE), HERE / "estimate.ipynb")
    nbformat.write(notebook(REPORT), HERE / "report.ipynb")
    nbformat.write(notebook(MONTECARLO), HERE / "montecarlo.ipynb")
    nbformat.write(notebook(TIMING), HERE / "timing.ipynb")
    print("wrote", *(HERE / n for n in ("estimate.ipynb", "montecarlo.ipynb", "timing.ipynb",
                                         "report.ipynb")))
