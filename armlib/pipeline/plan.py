"""The execution plan: every papermill execution ``params/`` asks for, with its parameters
and inputs hash (single runs, Monte Carlo cells and their seed blocks, the study's groups of
grid points, the calibration, the timing, the report). The driver executes what it plans.

Cells are passed to the notebooks as mappings ``{"method": ..., "ensemble_size": ...}`` (with
their ``"seeds"`` where they have their own), never as name strings.
"""

from __future__ import annotations

import functools
import hashlib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from armlib import methods
from armlib.pipeline import artifacts, dofgrid, params, paths
from armlib.pipeline.sources import code_hash

ROOT, NOTEBOOKS, TEMPLATES = paths.ROOT, paths.NOTEBOOKS, paths.TEMPLATES

__all__ = ["NOTEBOOKS", "ROOT", "TEMPLATES", "Job", "calibration_parameters",
           "closed_loop_parameters", "dof_parameters", "jobs",
           "notebook_hash", "reference_cells", "report_job", "study_groups"]


@functools.cache
def _notebook_text(path: Path) -> str:
    return path.read_text()


@functools.cache  # once per notebook and build: the same closure is parsed for every job
def notebook_hash(path: Path, modules: tuple[str, ...] = (),
                  data: tuple[Path, ...] = ()) -> str:
    """The code an execution of notebook ``path`` runs: its text and the armlib modules it
    imports (see ``sources``), plus ``modules`` the driver itself runs for it."""
    return code_hash(_notebook_text(path), modules=modules, data=data)


def _file_hash(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


@dataclass(frozen=True)
class Job:
    """One papermill execution: its name, notebook source (.py), parameters, inputs hash, and
    output folder (relative to the reports folder)."""

    name: str
    notebook: Path | None  # None: a merge of Monte Carlo blocks, done by the driver itself
    parameters: dict[str, Any]
    inputs_hash: str
    folder: str = ""
    timed: bool = False  # measures filter times for comparison: runs alone on the machine
    blocks: tuple[str, ...] = ()  # a merge's block folders, in seed order

    @property
    def executed_name(self) -> str:
        """File name of the executed notebook in the output folder, e.g. 'estimate.ipynb'."""
        return "merge" if self.notebook is None else self.notebook.with_suffix(".ipynb").name


def jobs(setup: params.Setup, duration: float | None = None) -> list[Job]:
    """Every execution of ``setup``: the single runs (Table 1 cells on each scenario, with
    figures and recordings), the Monte Carlo executions (one per method and N, the reference
    estimators' too), the parameter study (one per row of grid points), the calibration, the
    timing, the closed loop."""
    model = ("arm.yaml:paper", "scenario.yaml", "noise.yaml", "runs.yaml:filter")
    base = {"params_dir": str(setup.folder.resolve()), "duration": duration}
    out = []

    def add(name, notebook, parameters, folder, parts=model, timed=False):
        parameters = parameters | base
        digest = setup.inputs_hash(*parts, extra=[parameters | {"params_dir": None},
                                                  notebook_hash(notebook)])
        out.append(Job(name, notebook, parameters, digest, folder, timed))

    # the calibration first: the longest execution, and one the others need not wait for
    add("calibration", NOTEBOOKS / "calibration.py", calibration_parameters(setup),
        "calibration")
    # the multi-DOF study next, its longest (most links) first
    dof_model = ("arm.yaml:chain", "scenario.yaml", "noise.yaml", "runs.yaml:filter",
                 "study.yaml:dof")
    for n, parameters in sorted(dof_parameters(setup).items(), reverse=True):
        add(f"dof-n{n}", NOTEBOOKS / "dof.py", parameters, f"dof/n{n}", parts=dof_model)
    add("closedloop", NOTEBOOKS / "closedloop.py", closed_loop_parameters(setup), "closedloop",
        parts=(*model, "study.yaml:closed_loop"))
    for run in setup.runs:
        add(run.name, NOTEBOOKS / "estimate.py",
            {"scenario": run.scenario, "method": run.method,
             "ensemble_size": run.ensemble_size, "seed": run.seed},
            f"runs/{run.name}", parts=(*model, "runs.yaml:recording"))
    burn_in = setup.study_grid.burn_in
    block = setup.monte_carlo_options.block_seeds
    for mc in (*setup.monte_carlo, *reference_cells(setup)):
        n_blocks = max(-(-len(seeds) // block) for _, seeds in mc.seeds)
        parts = []
        for b in range(n_blocks):
            seeds = {sc: list(s[b * block:(b + 1) * block]) for sc, s in mc.seeds}
            one = n_blocks == 1
            add(f"mc-{mc.name}" if one else f"mc-{mc.name}-part{b + 1}of{n_blocks}",
                NOTEBOOKS / "montecarlo.py",
                {"method": mc.method, "ensemble_size": mc.ensemble_size,
                 "seeds": {sc: v for sc, v in seeds.items() if v}, "burn_in": burn_in},
                f"mc/{mc.name}" if one else f"mc-blocks/{mc.name}/{b + 1}")
            parts.append(out[-1])
        if n_blocks > 1:
            digest = hashlib.sha256(" ".join(j.inputs_hash for j in parts).encode())
            out.append(Job(f"mc-{mc.name}", None, {}, digest.hexdigest()[:16], f"mc/{mc.name}",
                           blocks=tuple(j.folder for j in parts)))
    st = setup.study_grid
    first = setup.monte_carlo_options.first_seed
    for group, points in study_groups(setup).items():
        add(f"study-{group}", NOTEBOOKS / "study.py",
            {"points": [p.as_dict() for p in points], "methods": list(st.methods),
             "ensemble_sizes": list(st.ensemble_sizes),
             "seeds": list(range(first, first + st.seeds)), "burn_in": burn_in},
            f"study/{group}")
    cells = [{"method": mc.method, "ensemble_size": mc.ensemble_size,
              "seeds": {sc: list(seeds[:mc.timing_repeats]) for sc, seeds in mc.seeds}}
             for mc in setup.monte_carlo]
    best_of = setup.monte_carlo[0].timing_best_of if setup.monte_carlo else 1
    add("timing", NOTEBOOKS / "timing.py", {"cells": cells, "best_of": best_of},
        "timing", timed=True)
    return out


def dof_parameters(setup: params.Setup) -> dict[int, dict[str, Any]]:
    """The multi-DOF study's executions, one per number of links: n -> the notebook's
    parameters (its sizes N > n, the methods and reference, the test and the tuning seeds of
    each size (``dofgrid.point_seeds``), the inflation factors, burn-in and divergence
    bound)."""
    d = setup.dof
    out = {}
    for n in d.links:
        if d.sizes(n):
            seeds, tuning = dofgrid.point_seeds(setup, n)
            out[n] = {"links": n, "ensemble_sizes": list(d.sizes(n)), "methods": list(d.methods),
                      "reference": d.reference, "seeds": seeds, "tuning_seeds": tuning,
                      "inflation": list(d.inflation), "burn_in": d.burn_in,
                      "divergence": d.divergence}
    return out


def closed_loop_parameters(setup: params.Setup) -> dict[str, Any]:
    """The closed-loop execution's parameters (study.yaml's closed_loop): its cells (each
    source, the ensemble filters (enkf, enkf_sr, pf) at each ensemble size, the others once
    with ensemble size 0, their first guess drawn from the largest size), the gains, its
    seeds (first_seed onwards) and the bisection's (the first of them), the horizon, the
    model error, the Kd bracket, iterations and horizon, the divergence bound."""
    cl = setup.closed_loop
    first = setup.monte_carlo_options.first_seed
    sized = (*methods.ENSEMBLE_METHODS, "pf")
    cells = [{"source": s, "ensemble_size": n} for s in cl.estimators
             for n in (cl.ensemble_sizes if s in sized else (0,))]
    return {"cells": cells, "kp": list(cl.kp), "kd": list(cl.kd),
            "first_guess_members": max(cl.ensemble_sizes),
            "seeds": list(range(first, first + cl.seeds)),
            "kd_seeds": list(range(first, first + cl.kd_seeds)), "horizon": cl.duration,
            "model_error": cl.model_error, "kd_low": cl.kd_low, "kd_high": cl.kd_high,
            "kd_iterations": cl.kd_iterations, "kd_horizon": cl.kd_duration,
            "bound": cl.bound}


def reference_cells(setup: params.Setup) -> list[params.MonteCarlo]:
    """The reference estimators' Monte Carlo cells on the free scenario (study.yaml's
    references): ekf, ukf, baseline at one N over the Table 1 seeds, and the particle filter
    at each count of its convergence over its first seeds. Not timed."""
    ref = setup.references
    first = setup.monte_carlo_options.first_seed
    taken = {mc.name for mc in setup.monte_carlo}
    cells = [(m, ref.ensemble_size, ref.seeds) for m in ref.methods]
    cells += [("pf", n, ref.pf_seeds) for n in ref.pf_particles]
    return [params.MonteCarlo(m, n, (("free", tuple(range(first, first + k))),), 2)
            for m, n, k in cells if f"{m}-{n}" not in taken]


def study_groups(setup: params.Setup) -> dict[str, list[params.Point]]:
    """The study's grid points by execution: one per (dt, R sd) row, named 'dtDT-rR', at the
    default initial state; points at another initial velocity one per (dt, R sd, omega0_1)
    ('dtDT-rR-wW'), at other initial angles one per (dt, R sd, omega0) ('...-theta0').
    Changing a point re-executes its group only; adding a level adds executions."""
    d = params.default_point(setup)
    groups: dict[str, list[params.Point]] = {}
    for p in params.study_points(setup):
        name = f"dt{p.dt:g}-r{p.r_sd:g}"
        if (p.theta0_1, p.theta0_2) != (d.theta0_1, d.theta0_2):
            name += f"-w{p.omega0_1:g},{p.omega0_2:g}-theta0"
        elif (p.omega0_1, p.omega0_2) != (d.omega0_1, d.omega0_2):
            name += f"-w{p.omega0_1:g}"
        groups.setdefault(name, []).append(p)
    return groups


def calibration_parameters(setup: params.Setup) -> dict[str, Any]:
    """The calibration execution's parameters: the fit (study.yaml's calibration, its seeds
    the first of the Table 1 seeds), its targets (the paper's Table 1 cell), and the cells
    run under the calibrated set-up (Table 1's methods and sizes, the references, the particle
    filter at each of its counts)."""
    cal = params.section_values(setup.calibration)
    first = setup.monte_carlo_options.first_seed
    cell = setup.paper["table1"][cal.pop("targets")]
    cal["seeds"] = list(range(first, first + cal["seeds"]))
    t1, ref = setup.table1, setup.references
    n_seeds = setup.monte_carlo_options.seeds
    refs = [{"method": m, "ensemble_size": ref.ensemble_size,
             "seeds": list(range(first, first + ref.seeds))} for m in ref.methods]
    refs += [{"method": "pf", "ensemble_size": n,  # its convergence under the calibration
              "seeds": list(range(first, first + ref.pf_seeds))} for n in ref.pf_particles]
    return {"calibration": cal, "targets": [cell["rmse_omega1"], cell["rmse_omega2"]],
            "cells": [{"method": m, "ensemble_size": n} for n in t1.ensemble_sizes
                      for m in t1.methods],
            "seeds": list(range(first, first + n_seeds)), "references": refs,
            "burn_in": setup.study_grid.burn_in}


def report_job(setup: params.Setup, run_jobs: list[Job], out: Path,
               execution: dict[str, Any] | None = None) -> Job:
    """The report notebook's job; its hash covers every run's hash, the report's code (its
    notebook, the tables and figures, the HTML exporter and its template) and the benchmark."""
    notebook = NOTEBOOKS / "report.py"
    parameters = {
        "params_dir": str(setup.folder.resolve()),
        "project_dir": str(ROOT),
        "runs_dir": str(out / "runs"),
        "mc_dir": str(out / "mc"),
        "timing_dir": str(out / "timing"),
        "reports_dir": str(out),
        "runs": [j.name for j in run_jobs if j.folder.startswith("runs/")],
        "mc": [Path(j.folder).name for j in run_jobs if j.folder.startswith("mc/")],
        "study_dir": str(out / "study"),
        "study": [Path(j.folder).name for j in run_jobs if j.folder.startswith("study/")],
        "dof_dir": str(out / "dof"),
        "dof": [Path(j.folder).name for j in run_jobs if j.folder.startswith("dof/")],
        "calibration_dir": str(out / "calibration"),
        "closedloop_dir": str(out / "closedloop"),
        "execution": execution or {},
    }
    bench = out / "bench.json"
    digest = setup.inputs_hash(
        "paper.yaml", "runs.yaml", "arm.yaml", "scenario.yaml", "noise.yaml", "study.yaml",
        extra=[
            [j.inputs_hash for j in run_jobs],
            notebook_hash(notebook, ("armlib.pipeline.htmlexport",), (TEMPLATES,)),
            _file_hash(paths.ENVIRONMENT_LOCK),
            _file_hash(bench) if bench.is_file() else None,
            execution,
            list(setup.table),  # the set-up table shows every source text
            # the results it reads, as installed (a run executed again changes its manifest)
            [_file_hash(out / j.folder / artifacts.MANIFEST)
             for j in run_jobs if (out / j.folder / artifacts.MANIFEST).is_file()],
        ],
    )
    return Job("report", notebook, parameters, digest, "report")
