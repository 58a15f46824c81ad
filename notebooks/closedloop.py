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
# # The closed loop: a computed-torque controller fed by each velocity estimate
#
# The arm tracks the reach scenario's planned joint motion under the computed torque of
# `armlib.control` (gains `kp`, `kd` per joint). The angle fed back is the measured one (eq. 5)
# for every source alike; the velocity comes from each source in turn: the truth (the ideal),
# an online estimator of the registry, or the finite difference of the measured angles. Every
# source runs on the same seeds (common random numbers: the same process and measurement
# noise), once with the exact arm model and once with the controller's and the estimator's
# model off by `model_error` (masses and viscosity scaled); then the largest stable `kd` of each
# source by bisection (the exact model, the first `kd_seeds` seeds, the plan's first
# `kd_horizon` s).
# Writes `closedloop.npz` and `closedloop.json` through `armlib.pipeline.results` (a
# `ClosedLoop`), and a Rerun recording of one loop (`make view RUN=closedloop`).

# %% tags=["parameters"]
cells = [{"source": "truth", "ensemble_size": 0}, {"source": "enkf_sr", "ensemble_size": 30},
         {"source": "finite_difference", "ensemble_size": 0}]
kp = [158.0, 158.0]        # 1/s^2, per joint
kd = [25.1, 25.1]          # 1/s, per joint
first_guess_members = 30   # members the non-ensemble estimators' first guess is drawn from
seeds = [1000, 1001, 1002]
kd_seeds = [1000, 1001]    # the bisection's seeds (the loop's first)
horizon = 1.0              # s; study.yaml's closed_loop.duration
model_error = 1.1          # the model's masses and viscosity scaled by this
kd_low = 5.0               # 1/s
kd_high = 400.0            # 1/s
kd_iterations = 2
kd_horizon = 0.5           # s; the bisection's horizon (the plan's first part)
bound = 0.5                # rad
params_dir = None          # None: the checkout's params/
output_dir = None          # None: reports/explore/closedloop
duration = None            # s; a shorter horizon (the pipeline's --duration), None: horizon
record = True              # a Rerun recording of one loop (EnKF-SR at its largest N, 1st seed)
inputs_hash = ""

# %%
# %matplotlib inline
import dataclasses
import time
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from armlib import control, experiment, kinematics
from armlib.pipeline import artifacts, params, paths, results

setup = params.load(params_dir)
arm, noise, dt = setup.arm, setup.noise, setup.dt
reach = setup.scenario_args["reach"]
steps_horizon = horizon if duration is None else min(duration, horizon)
plan, kd_plan = (control.reach_plan(arm, reach["theta0"], reach["targets"],
                                    reach["move_time"], reach["hold_time"], dt, h)
                 for h in (steps_horizon, min(kd_horizon, steps_horizon)))
gains = control.Gains(np.array(kp), np.array(kd))
B = np.asarray(arm.B, dtype=float)
models = {1.0: arm, model_error: dataclasses.replace(
    arm, m1=model_error * arm.m1, m2=model_error * arm.m2,
    B=tuple(map(tuple, (model_error * B).tolist())))}
out_dir = Path(output_dir) if output_dir else paths.EXPLORE / "closedloop"
exact = setup.filter.sr_obs_cov == "exact"


def source(name, size, model):
    """The velocity source ``name`` (at ``size`` members, 0: not an ensemble filter) on the
    controller's ``model``."""
    if name == "truth":
        return control.TrueVelocity()
    if name == "finite_difference":
        return control.FiniteDifference(dt)
    return control.EstimatedVelocity(name, size or first_guess_members, model, noise, dt,
                                     backend=experiment.BACKEND, exact_obs_cov=exact)


def loop(name, size, factor, on, loop_gains=gains, loop_plan=plan):
    """The closed loop of source ``name`` over the seeds ``on`` (common random numbers)."""
    pairs = [experiment.generators(s) for s in on]
    model = models[factor]
    return control.closed_loop(arm, loop_plan, loop_gains, noise, source(name, size, model),
                               [p[0] for p in pairs], [p[1] for p in pairs], model=model,
                               bound=bound)


def hand_error(run):
    """The first seed's hand distance from the planned path (T,) mm, steps 1..T."""
    _, hand = kinematics.forward(arm, run.x[0, 1:, :2])
    return 1e3 * np.sqrt(np.sum((hand - plan.hand[1:]) ** 2, -1))


# %%
loop_cells, shown = [], None
recorded = max((c for c in cells if c["source"] == "enkf_sr"), default=cells[-1],
               key=lambda c: c["ensemble_size"])
for factor in models:
    for c in cells:
        start = time.process_time()
        run = loop(c["source"], c["ensemble_size"], factor, seeds)
        seconds = time.process_time() - start
        sc = control.scores(run, arm)
        loop_cells.append(results.LoopCell(c["source"], c["ensemble_size"], factor,
                                           np.array(seeds), sc, seconds, hand_error(run)))
        if factor == 1.0 and c == recorded:
            shown = run
        hand = sc["hand_rms_mm"][~sc["diverged"]]
        print(f"model x{factor:g}, {loop_cells[-1].label}: hand RMS "
              f"{f'{hand.mean():.3f} mm' if len(hand) else '–'}, "
              f"{int(sc['diverged'].sum())} of {len(seeds)} diverged, {seconds:.2f} s CPU")

# %%
margins = []
for c in cells:
    start = time.process_time()
    stable, unstable = control.largest_stable_kd(
        lambda k, c=c: not loop(c["source"], c["ensemble_size"], 1.0, kd_seeds,
                                gains.with_kd(k), kd_plan).diverged.any(),
        kd_low, kd_high, kd_iterations)
    margins.append(results.KdMargin(c["source"], c["ensemble_size"], stable, unstable,
                                    tuple(kd_seeds)))
    print(f"{margins[-1].label}: largest stable kd {stable:.4g} 1/s (unstable at "
          f"{unstable:.4g}), {time.process_time() - start:.2f} s CPU")

# %%
fig, ax = plt.subplots(figsize=(8, 3.5), constrained_layout=True)
t = np.arange(1, plan.steps + 1) * dt
for c in loop_cells:
    if c.model_error == 1.0:
        ax.plot(t, c.trace, lw=0.9, label=c.label)
ax.set_xlabel("t (s)")
ax.set_ylabel("hand error (mm)")
ax.set_title(f"Distance of the hand from the planned path, seed {seeds[0]}, exact model")
ax.legend(fontsize=7, ncol=2)
plt.show()

# %%
out_dir.mkdir(parents=True, exist_ok=True)
if record and shown is not None and np.isfinite(shown.x[0]).all():
    from armlib.pipeline import recording

    # the fed-back state: the measured angles and the source's velocities (no spread kept)
    fed_back = np.concatenate([shown.z[0, 1:], shown.omega_hat[0, 1:]], axis=-1)
    recording.write_recording(
        out_dir / "recording.rrd", t=np.arange(1, plan.steps + 1) * dt, truth=shown.x[0, 1:],
        estimate=fed_back, spread=np.zeros_like(fed_back), observations=shown.z[0, 1:],
        arm=arm, application_id="armlib", recording_id="closedloop")

# %%
results.write_closed_loop(
    out_dir, results.ClosedLoop(results.Records(loop_cells), results.Records(margins),
                                np.array(kp), np.array(kd), dt, plan.steps, bound, model_error,
                                kd_low, kd_high, kd_iterations, kd_plan.steps),
    inputs_hash=inputs_hash, versions=artifacts.package_versions(), date=artifacts.utc_now())
print(f"wrote {out_dir}")
