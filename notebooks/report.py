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
# # Reproduction: EnKF and EnKF-SR estimation of a two-link arm's joint velocities
#
# Herlambang, Muhith, Rahmalia, Nurhadi, *Motion Optimization using Modified Kalman Filter for
# Invers-Kinematics based Multi DOF Arm Robot*. The paper models a planar shoulder-elbow arm with
# Lagrangian dynamics and estimates the two joint angular velocities $\omega_1, \omega_2$ with an
# Ensemble Kalman Filter (EnKF) and a square-root EnKF (EnKF-SR), 200 and 300 members. It gives no
# time step, horizon, initial state, noise levels or observation operator; every number we chose is
# in the set-up table below, marked *assumed*, and the paper's equation errors are in the errata.
#
# Everything here was produced by `make report` from `params/`; nothing is typed in by hand.

# %% tags=["parameters"]
params_dir = None         # None: the checkout's params/
project_dir = None        # None: the checkout (git commit and environment.lock for provenance)
reports_dir = None        # None: the checkout's reports/
runs_dir = None           # None: REPORTS/runs
runs = []                 # run folders; [] means every folder in runs_dir
mc_dir = None             # None: REPORTS/mc
mc = []                   # Monte Carlo folders; [] means every folder in mc_dir
timing_dir = None         # None: REPORTS/timing
study_dir = None          # None: REPORTS/study
study = []                # study execution folders; [] means every folder in study_dir
calibration_dir = None    # None: REPORTS/calibration
dof_dir = None            # None: REPORTS/dof
dof = []                  # multi-DOF execution folders; [] means every folder in dof_dir
closedloop_dir = None     # None: REPORTS/closedloop
output_dir = None         # None: REPORTS/explore/report (a hand-run report never touches make's)
execution = {}            # how the pipeline ran the executions (set by the pipeline)
inputs_hash = ""

# %%
# %matplotlib inline
import dataclasses
import json
from pathlib import Path

import matplotlib.pyplot as plt
from IPython.display import HTML, display

from armlib.pipeline import (
    artifacts,
    claims,
    dofreport,
    dofstudy,
    figures,
    loopclaims,
    loopreport,
    maps,
    params,
    paths,
    provenance,
    results,
    tables,
)
from armlib.pipeline.summary import summary, summary_html

setup = params.load(params_dir)
root = Path(project_dir).resolve() if project_dir else paths.ROOT
reports_dir = Path(reports_dir) if reports_dir else paths.REPORTS
runs_dir = Path(runs_dir) if runs_dir else reports_dir / "runs"
mc_dir = Path(mc_dir) if mc_dir else reports_dir / "mc"
timing_dir = Path(timing_dir) if timing_dir else reports_dir / "timing"
output_dir = Path(output_dir) if output_dir else paths.EXPLORE / "report"
data = results.read_runs(runs_dir, runs)
names = [r.name for r in data]
scenarios = [s for s in params.SCENARIOS if data.select(scenario=s)]
sizes = sorted(data.values("ensemble_size"))
mcs = results.read_cells(mc_dir, mc, timing_dir)
table_sizes = sorted(setup.table1.ensemble_sizes)
table_methods = list(setup.table1.methods)
pairing = claims.pairing(table_methods, table_sizes, setup.paper)  # ours for the paper's
study_pairing = claims.pairing(setup.study_grid.methods,
                               setup.study_grid.ensemble_sizes, setup.paper)
study_dir = Path(study_dir) if study_dir else reports_dir / "study"
calibration_dir = Path(calibration_dir) if calibration_dir else reports_dir / "calibration"
points = results.read_studies(study_dir, study)
has_calibration = (calibration_dir / artifacts.MANIFEST).exists()
cal = results.read_calibration(calibration_dir) if has_calibration else None
refs = setup.references
pf_cell = ("pf", max(refs.pf_particles))
ref_cells = [(m, refs.ensemble_size) for m in refs.methods] + [pf_cell]
d = params.default_point(setup)
dof_dir = Path(dof_dir) if dof_dir else reports_dir / "dof"
dofs = results.read_dofs(dof_dir, dof)
dof_summaries = dofstudy.point_summaries(dofs)
dof_verdicts = [v for stage in dofreport.STAGES for v in dofstudy.sr_verdicts(dofs, stage)]
dg = setup.dof
fitted = [(pc.method, pc.ensemble_size) for pc in results.paper_cells(setup.paper)
          if results.cell_name(pc.method, pc.ensemble_size) == setup.calibration.targets]
lines = summary({"default": mcs} | ({"calibrated": cal.cells} if cal else {}), setup.paper,
                pairing, points, cal.fit if cal else None, ref_cells, pf_cell,
                study=study_pairing, fitted=fitted)
lines += dofreport.summary_lines(dofs, dof_verdicts, dg.methods, dg.reference,
                                 dg.within, table_sizes)
closedloop_dir = Path(closedloop_dir) if closedloop_dir else reports_dir / "closedloop"
loop = (results.read_closed_loop(closedloop_dir)
        if (closedloop_dir / artifacts.MANIFEST).exists() else None)
loop_summaries = loopclaims.summaries(loop) if loop else []
loop_verdicts = loopclaims.verdicts(loop) if loop else []
lines += loopreport.summary_lines(loop, loop_summaries, loop_verdicts)
display(HTML(f"<p>{len(data)} single runs: {', '.join(names)}; {len(mcs.names())} Monte Carlo "
             f"executions: {', '.join(mcs.names())}; {len(points)} study grid points</p>"))

# %% [markdown]
# ## Summary: what was reproduced, and what was not
#
# Computed from the results below (`armlib.pipeline.summary`): the *default* set-up is
# `params/`'s, the *calibrated* one has the truth's initial velocities fitted so that our EnKF
# at 200 members matches the paper's RMSE (its other numbers are then predictions); the scanned
# set-up is the study's grid. A verdict is *supported* when the whole 95 % interval of the
# paired mean difference lies on the paper's side of zero.

# %%
display(HTML(summary_html(lines)))

# %% [markdown]
# ## Table 1 reproduced: the `free` scenario (the paper's eq. 2, $\tau = 0$)
#
# The paper's Table 1 comes from one run per cell. Ours is a Monte Carlo: every cell is run over
# many seeds (each a new truth, new measurements and a new first guess), and shows the mean RMSE
# over all analysis steps with its 95 % confidence interval (Student t). Filter time is the
# median CPU time of the filter alone in single runs (how they were run: below the table); the
# paper's time is its whole simulation on its own machine, so only the ratios between cells
# compare. Accuracy, the paper's undefined "96 %", is defined here as
# $100\,(1 - \mathrm{RMSE} / \mathrm{RMS}(\omega_{\text{true}}))$.

# %%
display(HTML(tables.mc_table1(mcs, setup.paper, "free", table_methods, table_sizes,
                              references=ref_cells, pf=pf_cell)))
display(HTML(provenance.execution_text(execution, setup)))
display(HTML(f"<p>The reference estimators run on the same machinery and the same seeds (their "
             f"first {refs.seeds}; the particle filter's first {refs.pf_seeds}). Ensemble "
             f"size means nothing to EKF, UKF and the no-filter baseline: their first guess is "
             f"drawn from {refs.ensemble_size} members. The particle filter uses "
             f"{pf_cell[1]} particles, the largest count of its convergence study below. The "
             f"burn-in window starts after {setup.study_grid.burn_in:g} s.</p>"))

# %% [markdown]
# ### The paper's claims, tested on paired differences
#
# For each seed, EnKF and EnKF-SR see the same truth, the same measurements and the same first
# guess, and 200 and 300 members the same truth, so each difference is measured seed by seed. A
# claim
# is *supported* when the whole 95 % interval of the mean difference lies on the claimed side of
# zero, *contradicted* when it lies on the other side, and *not resolved* otherwise. The last column
# gives the difference in the paper's own Table 1 (one run per cell) and whether our interval
# excludes a difference that large. Times are CPU times of the filter alone, measured as said
# under Table 1. A time interval reflects the scatter within that one timing execution only:
# differences of a few per cent (here, EnKF against EnKF-SR) are within what separate builds of
# the same code vary by, so read those rows by their relative size (last column).

# %%
table, verdicts = tables.claims_table(mcs, "free", pairing, setup.paper)
display(HTML(table))
table, burn_verdicts = tables.claims_table(mcs, "free", pairing, setup.paper,
                                           score="rmse_burn_in", window=" after the burn-in")
display(HTML(table))

# %% [markdown]
# ### Where more members stop helping: the ensemble-size sweep

# %%
figures.sweep_figure(mcs, "free", setup.paper, references=ref_cells)
plt.show()

# %% [markdown]
# ### The particle filter's convergence
#
# The particle filter approximates the exact Bayesian filter as its particles grow; its RMSE is
# the reference the ensemble filters are compared with. Below, its mean RMSE against its
# particle count, over every step and after the burn-in.

# %%
display(HTML(tables.pf_table(mcs, pf_cell[0])))
display(HTML(f"<p>{tables.pf_convergence_text(claims.pf_convergence(mcs, pf_cell[0]))}</p>"))
if figures.pf_figure(mcs, pf_cell[0]) is not None:
    plt.show()

# %% [markdown]
# ## The calibrated set-up
#
# The paper states neither its noise levels nor the truth's initial state. Almost all of the
# all-steps RMSE is the initial transient, from the first guess (velocity 0) to the true
# initial velocity, so each joint's RMSE is set mostly by its own initial velocity.
# `armlib.calibration.fit` fits the parameters of `params/study.yaml`'s `calibration` section
# (by default the two initial velocities omega0_1, omega0_2: one per target; the noise stays at
# `params/noise.yaml`'s physical values) so that the Monte Carlo mean RMSE of our EnKF at 200
# members over every analysis step equals the paper's EnKF N = 200 cell (least squares on the
# logarithms of the magnitudes, fixed seeds). Then Table 1, every claim and the references
# again under that set-up, on the same seeds: the paper's other three cells and its
# differences are then *predictions* of the calibrated model, tested below.

# %%
if cal is not None:
    display(HTML(tables.fit_table(cal)))
    predicted = claims.predictions(cal.cells, setup.paper, pairing, fitted)
    display(HTML(tables.predictions_table(
        predicted, caption="The calibrated model's predictions: the paper's Table 1 values "
        "and RMSE differences against ours under the calibrated set-up (the fitted cell "
        "marked; RMSE in rad/s over every step; the paper's numbers are single runs, so the "
        "last column asks whether one of our runs could give them)")))
    display(HTML(tables.mc_table1(cal.cells, setup.paper, "free", table_methods, table_sizes,
                                  references=ref_cells, pf=pf_cell,
                                  title="Table 1 under the calibrated set-up")))
    cal_table, cal_verdicts = tables.claims_table(cal.cells, "free", pairing, setup.paper)
    display(HTML(cal_table))
    display(HTML(tables.claims_table(cal.cells, "free", pairing, setup.paper,
                                     score="rmse_burn_in", window=" after the burn-in")[0]))
    display(HTML(tables.pf_table(cal.cells, pf_cell[0]).replace(
        "Particle-filter convergence", "Particle-filter convergence under the calibrated "
        "set-up")))
    display(HTML(f"<p>Under the calibrated set-up: "
                 f"{tables.pf_convergence_text(claims.pf_convergence(cal.cells, pf_cell[0]))}"
                 "</p>"))
else:
    cal_verdicts = []
    display(HTML("<p>No calibration yet.</p>"))

# %% [markdown]
# ## Where do the paper's claims hold? The parameter study
#
# At every grid point of `params/study.yaml` (the noise levels, the first-guess spread, the
# time step, the truth's initial velocities and angles: what the paper leaves unstated), a
# Monte Carlo of EnKF and EnKF-SR at each
# ensemble size on common random numbers, scored over every analysis step and after the
# burn-in. First the mean RMSE at 200 members, then each claim's paired mean difference with
# its verdict, as tables coloured by value (a heat map with every number printed); a + marks
# the cells whose 95 % interval contains the paper's own difference.

# %%
study_maps = [("r_sd", "q_sd"), ("r_sd", "guess_omega_sd"), ("omega0_1", "omega0_2")]
for x, y in study_maps:
    fixed = {k: v for k, v in d.as_dict().items() if k not in (x, y)}
    for window in claims.WINDOWS:
        for found in (maps.rmse_map(points, x, y, fixed, window, study_pairing.ours[0],
                                    study_pairing.methods, paper=setup.paper),
                      maps.claim_map(points, x, y, fixed, window, setup.paper, study_pairing)):
            if found is not None:
                display(HTML(found))
display(HTML(tables.dt_table(points, d.as_dict(), study_pairing)))
for axis in ("theta0_1", "theta0_2"):
    display(HTML(tables.scan_table(points, axis, d.as_dict(), study_pairing)))

# %% [markdown]
# ### Does the ensemble know how wrong it is? Spread against error
#
# A filter's ensemble spread is its own estimate of its error. For every method and ensemble
# size of the sweep, the mean spread over seeds against the mean RMSE: on the dashed line the
# ensemble is consistent, below it overconfident (the spread understates the error), above it
# underconfident.

# %%
figures.consistency_figure(mcs, "free")
plt.show()

# %% [markdown]
# ### One sample: the single run shown in the figures and the recording
#
# The same table from the one seed (`table1.seed` in `params/runs.yaml`) that the figures below and
# each run's Rerun recording show: one sample of the Monte Carlo above, like each cell of the
# paper's table.

# %%
display(HTML(tables.table1(data, setup.paper, "free")))

# %% [markdown]
# ## Figures 2 and 3 reproduced: truth, EnKF and EnKF-SR at 300 members (as in the paper)

# %%
big = max(sizes)
figures.velocity_figures(data, "free", big)
plt.show()
figures.hand_path_figure(data, setup.arm, "free", big)
plt.show()

# %% [markdown]
# ## The `reach` scenario (the paper's title: inverse-kinematics reaching)
#
# Minimum-jerk hand paths out to four targets 15 cm away and back, joint angles by inverse
# kinematics, the torque $\tau(t)$ by inverse dynamics $\tau = M\ddot\theta + C\dot\theta +
# B\dot\theta$, then the same noisy simulation driven by that torque. The paper gives no numbers
# for this case.

# %%
if "reach" in scenarios:
    display(HTML(tables.mc_table1(mcs, setup.paper, "reach", table_methods, table_sizes)))
    table, reach_verdicts = tables.claims_table(mcs, "reach", pairing)
    display(HTML(table))
    figures.sweep_figure(mcs, "reach")
    plt.show()
    figures.consistency_figure(mcs, "reach")
    plt.show()
    display(HTML(tables.table1(data, setup.paper, "reach")))
    figures.velocity_figures(data, "reach", big)
    plt.show()
    figures.hand_path_figure(data, setup.arm, "reach", big)
    plt.show()

# %% [markdown]
# ## Multi-DOF: where EnKF-SR's advantage appears as the state grows
#
# The paper's title promises a multi-DOF arm, and its claim (EnKF-SR more accurate than EnKF)
# cannot show at two joints with 200-300 members: both filters are saturated there. Ensemble
# filters differ where the ensemble is not much larger than the state (Whitaker & Hamill 2002;
# Sakov & Oke 2008). So the same estimation problem on an n-link arm: the chain family of
# `params/arm.yaml` (n uniform links, the paper arm's total mass and length), released free from
# the free scenario's start spread over the links, its n angles measured with noise.yaml's
# noise, every ensemble size N > n of `params/study.yaml`'s `dof` section. Each filter runs
# untuned (no inflation: the paper's filters) and with its multiplicative inflation tuned per
# point on separate seeds (as DAPPER's `basic_3a` example does), so that neither loses to a
# setting that suits the other; the UKF on the same seeds is the yardstick. The velocity RMSE
# is the root mean square over the n joints after the burn-in.

# %%
if dofs:
    found_sizes = sorted({s.ensemble_size for s in dof_summaries if s.method in dg.methods})
    found_links = [x.links for x in dofs]
    dofreport.headline_figure(dofs, dg.methods, dg.reference, dg.within, found_sizes)
    plt.show()
    dofreport.verdict_figure(dof_verdicts, found_links, found_sizes)
    plt.show()
    display(HTML(dofreport.dof_table(dof_summaries, dof_verdicts, dg.methods, dg.reference)))
    display(HTML(f"<p>{len(dofs)} executions (n = {', '.join(map(str, found_links))}), "
                 f"test seeds per point {', '.join(map(str, dg.seeds))} at N = "
                 f"{', '.join(map(str, dg.ensemble_sizes))} (the inflation tuned on "
                 f"{', '.join(map(str, dg.tuning_seeds))} others over the factors "
                 f"{', '.join(f'{f:g}' for f in dg.inflation)}), "
                 f"{dofs[0].steps} steps of {dofs[0].dt:g} s, the burn-in "
                 f"{dofs[0].burn_in_steps} steps; a run diverged when its filter failed or its "
                 f"velocity RMSE after the burn-in exceeded {dg.divergence:g} rad/s.</p>"))
else:
    display(HTML("<p>No multi-DOF results yet.</p>"))

# %% [markdown]
# ## The closed loop: what each velocity estimate does to the arm's tracking
#
# The paper estimates the velocities for control but never closes the loop. Here a
# computed-torque controller (`armlib.control`, gains in `params/study.yaml`'s `closed_loop`)
# tracks the reach scenario's planned joint motion; the angle it feeds back is the measured
# one for every source alike, so that the loops differ only in the velocity: the truth (the
# ideal), each online estimator, or the finite difference of the measured angles. Every source
# runs on the same seeds (the same process and measurement noise: paired differences), with
# the exact arm model and with the controller's and the estimators' model off (masses and
# viscosity scaled); the largest stable derivative gain of each source is found by bisection.

# %%
if loop:
    loopreport.loop_figure(loop, loop_summaries)
    plt.show()
    display(HTML(loopreport.loop_table(loop, loop_summaries)))
    display(HTML("<p>" + " ".join(loopreport.summary_lines(loop, loop_summaries,
                                                           loop_verdicts)) + "</p>"))
else:
    display(HTML("<p>No closed-loop results yet.</p>"))

# %% [markdown]
# ## Set-up: every parameter, from the paper or assumed
#
# From `params/`. The paper gives the model's structure (eqs. 1-34) and Table 1's ensemble sizes;
# every number below marked *assumed* is ours, with the reason.

# %%
display(HTML(provenance.setup_table(setup)))

# %% [markdown]
# ## Errata: where the paper's equations are wrong, and what we do instead
#
# 1. **The sign of $\dot\omega$** (section 2). From $M\dot\omega + (C + B)\omega = \tau$ it is
#    $\dot\omega = M^{-1}(\tau - C\omega - B\omega)$; the paper prints
#    $M^{-1}(C\omega + B\omega)$. With the printed sign the damping pumps energy in and the free
#    arm spins up without bound (figure below).
# 2. **Eq. 31**, $M_k = \Lambda^{-1/2} U^T S_k^{-1}$: $S_k = H\tilde x$ is $m \times N$ and has no
#    inverse. Evensen (2004) has $X_2 = \Lambda^{-1/2} U^T S$.
# 3. **Eq. 33**, $\tilde x V (I - L L^T)^{1/2}$, has shapes that do not match; Evensen's is
#    $A'_a = A' V_2 \sqrt{I - \Sigma_2^T \Sigma_2}$ with $X_2 = U_2 \Sigma_2 V_2^T$.
# 4. That literal form moves the ensemble mean (Sakov & Oke 2008). We use the symmetric,
#    mean-preserving $A'_a = A' V_2 \sqrt{I - \Sigma_2^T\Sigma_2}\, V_2^T$.
# 5. It never needs the $N \times N$ matrix $V_2$: with the thin SVD,
#    $A'_a = A' - (A' V_2)(I - \sqrt{I - \Sigma_2^2})V_2^T$, $O(nNm)$ work.
# 6. **Eqs. 22 and 26**, $x(I - 1_N)$: $1_N$ is the $N\times N$ matrix of $1/N$, so this is the
#    ensemble minus its mean.
# 7. **Eq. 28**, $C = SS^T + EE^T$ with sampled perturbations, is the default; Evensen's exact
#    $C = SS^T + (N-1)R$ is an option (`params/runs.yaml`, `filter.sr_obs_cov`).
#
# Also: "accuracy" (abstract, section 5) is never defined; the abstract calls both numbers
# "shoulder" (0.0195 and 0.02883 rad/s are the shoulder and the elbow of EnKF-SR, 300 members); the
# text refers to a "Table 2" that does not exist.

# %%
free = setup.scenario_args["free"]
figures.energy_figure(setup.arm, [*free["theta0"], *free["omega0"]], setup.dt, 3.0)
plt.show()

# %% [markdown]
# ## Performance
#
# `make bench` times one assimilation step (transition and analysis) of armlib's compiled path
# against its own pure-numpy path, a plain vectorized numpy EnKF and filterpy's
# `EnsembleKalmanFilter`, on this machine; its last results are shown if it has been run.

# %%
bench_file = Path(reports_dir) / "bench.json"
if bench_file.exists():
    display(HTML(tables.bench_table(json.loads(bench_file.read_text()))))
else:
    display(HTML("<p>No benchmark yet: run <code>make bench</code>, then "
                 "<code>make report</code>.</p>"))

# %% [markdown]
# ## Provenance and the runs
#
# Each run's executed notebook and Rerun recording; open a recording with `make view RUN=<run>`.

# %%
display(HTML(provenance.links_table(data, rel="runs", mc=mcs.names(),
                                    dof=[f"n{x.links}" for x in dofs],
                                    closed_loop=loop is not None)))
date = artifacts.utc_now()
display(HTML(provenance.provenance_table(root, data, artifacts.package_versions(), date)))


def rows(outcomes: list[claims.Outcome]) -> list[dict]:
    return [o.as_dict() for o in outcomes]


artifacts.write_json(Path(output_dir) / "report.json", {
    "inputs_hash": inputs_hash, "date": date, "runs": names, "mc": mcs.names(),
    "verdicts": {"free": rows(verdicts),
                 **({"reach": rows(reach_verdicts)} if "reach" in scenarios else {})},
    "burn_in_verdicts": rows(burn_verdicts), "calibrated_verdicts": rows(cal_verdicts),
    "summary": lines, "study_points": len(points),
    "dof": {"headline": dofreport.headline_numbers(dofs, dg.methods, dg.reference, dg.within),
            "verdicts": [dataclasses.asdict(v) for v in dof_verdicts]},
    "closed_loop": loopreport.report_entry(loop, loop_summaries, loop_verdicts)})
