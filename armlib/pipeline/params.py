"""Load ``params/`` into one typed, validated ``Setup``: every number of every run.

``load(folder)`` checks every file before anything runs (``schema``: each leaf's value, unit and
source; the cross-checks; ``memory``: the plan against the stated memory limit) and raises
``ParamsError`` with one line naming the file, the key, the value and what was expected. It
returns a ``Setup``: the arm, the scenarios, the noise, the executions (``runs``,
``monte_carlo``), a typed frozen section per section of runs.yaml and study.yaml, and the
set-up table (every parameter, with "paper" or "assumed").

This module is also where the pipeline's and the notebooks' parameter names are found: it
re-exports the study grid's (``grid``: ``Point``, ``study_points``, ``default_point``,
``variant``) and the schema's (``ParamsError``, ``check_duration``, ``MAX_STEPS``,
``SCENARIOS``).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from armlib.arm import Arm
from armlib.arms import ChainFamily, from_segment_table
from armlib.chain import Chain
from armlib.kinematics import UnreachableError
from armlib.methods import METHODS
from armlib.pipeline import paths
from armlib.pipeline.grid import Point, default_point, study_points, variant
from armlib.pipeline.memory import check_plan, check_single_run
from armlib.pipeline.schema import (
    MAX_STEPS,
    SCENARIOS,
    SCHEMA,
    ParamsError,
    check_arms,
    check_closed_loop,
    check_duration,
    check_horizon,
    check_noise,
    check_study,
    check_timing,
    hashable,
    read_files,
    read_paper,
    short,
)
from armlib.scenario import Noise, Scenario, make_free, make_reach

__all__ = ["DEFAULT_FOLDER", "MAX_STEPS", "SCENARIOS", "SECTIONS", "CalibrationOptions",
           "ClosedLoopOptions", "DofGrid", "FilterOptions", "Limits", "MonteCarlo",
           "MonteCarloOptions", "ParamsError", "Point", "RecordingOptions", "References", "Run",
           "Setup", "StudyGrid", "Sweep", "Table1", "check_duration", "check_run", "default_point",
           "load", "section_values", "study_points", "variant"]


@dataclass(frozen=True)
class Run:
    """One papermill execution: a Table 1 cell on one scenario."""

    scenario: str
    method: str
    ensemble_size: int
    seed: int

    @property
    def name(self) -> str:
        """Folder name under reports/runs/, e.g. 'free-enkf_sr-300'."""
        return f"{self.scenario}-{self.method}-{self.ensemble_size}"


@dataclass(frozen=True)
class MonteCarlo:
    """One Monte Carlo execution: a (method, N) pair on each of its scenarios over many seeds.

    seeds: scenario -> the seeds run on it (the same seeds for every method and N: paired).
    """

    method: str
    ensemble_size: int
    seeds: tuple[tuple[str, tuple[int, ...]], ...]
    timing_repeats: int
    timing_best_of: int = 1

    @property
    def name(self) -> str:
        """Folder name under reports/mc/, e.g. 'enkf_sr-300'."""
        return f"{self.method}-{self.ensemble_size}"


# ----------------------------------------------------------------------------- sections
# One frozen dataclass per section of runs.yaml and study.yaml, its fields the section's keys
# in the file's order (a test checks them against schema.SCHEMA); lists become tuples.


@dataclass(frozen=True)
class Table1:
    """runs.yaml ``table1``: the single runs, every scenario x method x ensemble size at one
    seed (``Setup.runs``); also the Monte Carlo cells of Table 1."""

    scenarios: tuple[str, ...]
    methods: tuple[str, ...]
    ensemble_sizes: tuple[int, ...]  # members
    seed: int


@dataclass(frozen=True)
class FilterOptions:
    """runs.yaml ``filter``: the square-root analysis's innovation covariance, "sampled"
    (paper eq. 28, S S^T + E E^T) or "exact" ((N-1) R)."""

    sr_obs_cov: str


@dataclass(frozen=True)
class RecordingOptions:
    """runs.yaml ``recording``: members drawn per step in the Rerun point cloud."""

    max_ensemble_points: int  # members


@dataclass(frozen=True)
class MonteCarloOptions:
    """runs.yaml ``monte_carlo``: seeds per Table 1 cell, the first of them (seeds first_seed,
    first_seed + 1, ... shared by every method and size), the timed single runs and their
    best-of repeats, the seeds per execution block."""

    seeds: int  # runs
    first_seed: int
    timing_repeats: int  # runs
    timing_best_of: int  # runs
    block_seeds: int  # runs


@dataclass(frozen=True)
class Sweep:
    """runs.yaml ``sweep``: the ensemble-size sweep's Monte Carlo cells (every method x size on
    its scenarios), its seeds per point and timed runs."""

    scenarios: tuple[str, ...]
    methods: tuple[str, ...]
    ensemble_sizes: tuple[int, ...]  # members
    seeds: int  # runs
    timing_repeats: int  # runs


@dataclass(frozen=True)
class Limits:
    """runs.yaml ``limits``: the memory (GiB) any execution's estimate must fit in."""

    memory: float  # GiB


@dataclass(frozen=True)
class StudyGrid:
    """study.yaml ``study``: the parameter study's grid ("maps" or "full") over the lists of
    levels (noise, guess spread, time step, the free arm's initial velocities and angles per
    joint), the methods, ensemble sizes and seeds at each point, the RMSE's burn-in."""

    grid: str
    methods: tuple[str, ...]
    ensemble_sizes: tuple[int, ...]  # members
    seeds: int  # runs
    burn_in: float  # s
    r_sd: tuple[float, ...]  # rad
    q_sd: tuple[float, ...]  # rad/s per step
    guess_omega_sd: tuple[float, ...]  # rad/s
    dt: tuple[float, ...]  # s
    omega0_1: tuple[float, ...]  # rad/s
    omega0_2: tuple[float, ...]  # rad/s
    theta0_1: tuple[float, ...]  # rad
    theta0_2: tuple[float, ...]  # rad


@dataclass(frozen=True)
class CalibrationOptions:
    """study.yaml ``calibration``: the fitted parameters with their start and bounds (one each,
    in the parameters' order), the paper's Table 1 cell to match, the method, size, seeds and
    evaluations of the fit."""

    parameters: tuple[str, ...]
    start: tuple[float, ...]
    lower: tuple[float, ...]
    upper: tuple[float, ...]
    targets: str  # METHOD-N of paper.yaml's table1
    method: str
    ensemble_size: int  # members
    seeds: int  # runs
    max_evaluations: int  # runs


@dataclass(frozen=True)
class DofGrid:
    """study.yaml ``dof``: the multi-DOF study's numbers of links and ensemble sizes (a point
    runs where N > n), its methods and reference, the test and tuning seeds per ensemble size,
    the inflation factors tried (1 first), its horizon and burn-in, the divergence bound and
    the headline's margin."""

    links: tuple[int, ...]
    ensemble_sizes: tuple[int, ...]  # members
    methods: tuple[str, ...]
    reference: str
    seeds: tuple[int, ...]  # runs, per ensemble size
    tuning_seeds: tuple[int, ...]  # runs, per ensemble size
    inflation: tuple[float, ...]
    duration: float  # s
    burn_in: float  # s
    divergence: float  # rad/s
    within: float

    def sizes(self, n: int) -> tuple[int, ...]:
        """The ensemble sizes run at n links: those above n."""
        return tuple(size for size in self.ensemble_sizes if size > n)


@dataclass(frozen=True)
class References:
    """study.yaml ``references``: the reference estimators (ekf, ukf, baseline) at one size and
    seed count, and the particle filter's particle counts and seeds."""

    methods: tuple[str, ...]
    ensemble_size: int  # members
    seeds: int  # runs
    pf_particles: tuple[int, ...]  # particles
    pf_seeds: int  # runs


@dataclass(frozen=True)
class ClosedLoopOptions:
    """study.yaml ``closed_loop``: the computed-torque loop on the reach scenario's plan
    (armlib.control): its PD gains per joint, the velocity sources compared (the ensemble
    filters at each ensemble size, the others once), its seeds (first_seed onwards) and
    horizon, the model error's factor on the model's masses and viscosity, the Kd bisection's
    bracket, iterations, seeds (the first of the loop's) and horizon, the divergence bound."""

    kp: tuple[float, ...]  # 1/s^2, per joint
    kd: tuple[float, ...]  # 1/s, per joint
    estimators: tuple[str, ...]
    ensemble_sizes: tuple[int, ...]  # members
    seeds: int  # runs
    duration: float  # s
    model_error: float
    kd_low: float  # 1/s
    kd_high: float  # 1/s
    kd_iterations: int
    kd_seeds: int  # runs
    kd_duration: float  # s
    bound: float  # rad


#: file -> section -> (the Setup field holding it, its class).
SECTIONS: dict[str, dict[str, tuple[str, type]]] = {
    "runs.yaml": {"table1": ("table1", Table1), "filter": ("filter", FilterOptions),
                  "recording": ("recording", RecordingOptions),
                  "monte_carlo": ("monte_carlo_options", MonteCarloOptions),
                  "sweep": ("sweep", Sweep), "limits": ("limits", Limits)},
    "study.yaml": {"study": ("study_grid", StudyGrid),
                   "calibration": ("calibration", CalibrationOptions),
                   "dof": ("dof", DofGrid),
                   "references": ("references", References),
                   "closed_loop": ("closed_loop", ClosedLoopOptions)},
}


def _section(cls: type, values: dict[str, Any]) -> Any:
    """The frozen section ``cls`` of a section's validated values (lists as tuples)."""
    return cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in values.items()})


def section_values(section: Any) -> dict[str, Any]:
    """A typed section as the mapping of its keys to plain values (tuples as lists), e.g. for
    a notebook's parameters."""
    return {f.name: list(v) if isinstance(v := getattr(section, f.name), tuple) else v
            for f in dataclasses.fields(section)}


# ----------------------------------------------------------------------------- the set-up
@dataclass(frozen=True, eq=False)
class Setup:
    """Everything ``params/`` defines, validated: one typed field per quantity.

    arm.yaml: ``arm`` (the paper's two-link arm), ``human_arm`` (three links) and
    ``chain_family`` (n uniform links, ``chain_family.chain(n)``); scenario.yaml: ``dt`` (s),
    ``duration`` (s), ``scenario_args`` (scenario -> its keys) and ``scenario(name)``;
    noise.yaml: ``noise``; runs.yaml: ``table1``, ``filter``, ``recording``,
    ``monte_carlo_options``, ``sweep``, ``limits``; study.yaml: ``study_grid``,
    ``calibration``, ``dof``, ``references``, ``closed_loop``; paper.yaml: ``paper`` (as
    read). The executions they make: ``runs`` (the single runs) and ``monte_carlo``. ``raw``
    is every file as read (the set-up table shows its values as written).
    """

    folder: Path
    arm: Arm
    human_arm: Chain
    chain_family: ChainFamily
    dt: float
    duration: float
    scenario_args: dict[str, dict[str, Any]]
    noise: Noise
    runs: tuple[Run, ...]
    monte_carlo: tuple[MonteCarlo, ...]
    table1: Table1
    filter: FilterOptions
    recording: RecordingOptions
    monte_carlo_options: MonteCarloOptions
    sweep: Sweep
    limits: Limits
    study_grid: StudyGrid
    calibration: CalibrationOptions
    dof: DofGrid
    references: References
    closed_loop: ClosedLoopOptions
    paper: dict[str, Any]
    table: tuple[dict[str, str], ...] = field(default=())
    raw: dict[str, Any] = field(default_factory=dict)
    #: file -> the validated values with their units, as hashed by ``inputs_hash``
    values: dict[str, Any] = field(default_factory=dict, repr=False)
    _built: dict[tuple[str, float], Scenario] = field(default_factory=dict, repr=False)

    def scenario(self, name: str, duration: float | None = None) -> Scenario:
        """Scenario ``name`` ('free' or 'reach'), optionally with a shorter horizon (s).

        Built once per horizon (the reach's inverse dynamics are not redone for every run).
        """
        if name not in SCENARIOS:
            raise ParamsError(f"unknown scenario {name!r}; expected one of {', '.join(SCENARIOS)}")
        horizon = self.duration if duration is None else duration
        key = (name, horizon)
        if key not in self._built:
            args = self.scenario_args[name]
            if name == "free":
                built = make_free(self.arm, args["theta0"], args["omega0"], self.dt, horizon)
            else:
                built = make_reach(self.arm, args["theta0"], args["targets"],
                                   args["move_time"], args["hold_time"], self.dt, horizon)
            self._built[key] = built
        return self._built[key]

    def inputs_hash(self, *parts: str, extra: Any = None) -> str:
        """SHA-256 (hex, 16 chars) of the validated values and units of parts of the files,
        and of ``extra``. Source texts and comments are not hashed: editing them reruns nothing.

        A part is a file name ("arm.yaml") or a file's top-level key ("runs.yaml:filter").
        """
        chosen = {}
        for part in parts:
            name, _, key = part.partition(":")
            chosen[part] = self.values[name][key] if key else self.values[name]
        blob = json.dumps(chosen | {"extra": extra}, sort_keys=True, default=str)
        return hashlib.sha256(blob.encode()).hexdigest()[:16]


def _arms(path: Path, arms: dict[str, Any]) -> tuple[Arm, Chain, ChainFamily]:
    """arm.yaml's arms (validated by the schema and ``check_arms``): the paper's Arm, the
    human arm's Chain and the uniform ChainFamily; what the library still refuses (a chain
    over its own limits) is a ParamsError naming the file."""
    p, h, c = arms["paper"], arms["human"], arms["chain"]
    arm = Arm(*p["m"], *p["L"], *p["Lg"], *p["I"], tuple(map(tuple, p["B"].tolist())))
    try:
        human = from_segment_table(h["body_mass"], h["height"], h["mass_fraction"],
                                   h["length_fraction"], h["com_fraction"],
                                   h["gyration_fraction"], h["B"].tolist())
    except ValueError as err:
        raise ParamsError(f"{path}: key 'human': {err}") from None
    return arm, human, ChainFamily(c["total_mass"], c["total_length"], c["viscosity"])


#: The checkout's params folder: ``load()`` finds it from any working directory.
DEFAULT_FOLDER = paths.PARAMS


def load(folder: str | Path | None = None, *, duration: float | None = None) -> Setup:
    """Read and validate every file of ``folder`` (default: the checkout's ``params/``).

    duration: a horizon (s) that will override scenario.yaml's, validated like it.
    Returns a Setup; raises ParamsError with one line.
    """
    folder = DEFAULT_FOLDER if folder is None else Path(folder)
    raw, values, table = read_files(folder)
    raw["paper.yaml"], paper_values = read_paper(folder)
    paper = raw["paper.yaml"]

    arms = values["arm.yaml"]
    check_arms(folder / "arm.yaml", arms)
    arm, human_arm, chain_family = _arms(folder / "arm.yaml", arms)
    n = values["noise.yaml"]
    check_noise(folder / "noise.yaml", n)
    noise = Noise(H=n["H"], Q=n["Q"], R=n["R"], guess_sigma=np.array(n["guess_sigma"]))

    s = values["scenario.yaml"]
    scen_file = folder / "scenario.yaml"
    check_horizon(scen_file, s, duration)
    r = values["runs.yaml"]
    check_timing(folder / "runs.yaml", r)
    t1, mc, sw = r["table1"], r["monte_carlo"], r["sweep"]
    runs = tuple(Run(sc, m, size, t1["seed"]) for sc in t1["scenarios"]
                 for m in t1["methods"] for size in t1["ensemble_sizes"])
    cells: dict[tuple[str, int], dict[str, int]] = {}
    timing: dict[tuple[str, int], int] = {}
    for m in sw["methods"]:
        for size in sw["ensemble_sizes"]:
            cells.setdefault((m, size), {}).update({sc: sw["seeds"] for sc in sw["scenarios"]})
            timing[(m, size)] = sw["timing_repeats"]
    for run in runs:  # Table 1 cells get the full Monte Carlo
        cells.setdefault((run.method, run.ensemble_size), {})[run.scenario] = mc["seeds"]
        timing[(run.method, run.ensemble_size)] = mc["timing_repeats"]
    check_plan(folder, values, cells, duration, n["H"].shape[0])
    check_study(folder / "study.yaml", values["study.yaml"], s["duration"], duration,
                raw["paper.yaml"])
    check_closed_loop(folder / "study.yaml", values["study.yaml"]["closed_loop"], s["dt"],
                      s["duration"])
    seed_lists: dict[int, tuple[int, ...]] = {}  # one tuple per length, shared by the cells
    for n_seeds in {k for per in cells.values() for k in per.values()}:
        seed_lists[n_seeds] = tuple(range(mc["first_seed"], mc["first_seed"] + n_seeds))
    monte_carlo = tuple(
        MonteCarlo(m, size, tuple((sc, seed_lists[k]) for sc, k in sorted(per.items())),
                   min(timing[(m, size)], *per.values()), mc["timing_best_of"])
        for (m, size), per in sorted(cells.items(), key=lambda c: (METHODS.index(c[0][0]),
                                                                  c[0][1])))
    sections = {attr: _section(cls, values[file][name])
                for file, per in SECTIONS.items() for name, (attr, cls) in per.items()}
    setup = Setup(folder=folder, arm=arm, human_arm=human_arm, chain_family=chain_family,
                  dt=s["dt"], duration=s["duration"],
                  scenario_args={k: s[k] for k in SCENARIOS}, noise=noise, runs=runs,
                  monte_carlo=monte_carlo, **sections, paper=paper, table=tuple(table),
                  raw=raw, values={name: hashable(SCHEMA[name], values[name]) for name in SCHEMA}
                  | {"paper.yaml": paper_values})
    try:  # the whole planned reach must stay inside the workspace
        setup.scenario("reach")
    except UnreachableError as err:
        raise ParamsError(f"{scen_file}: key 'reach.targets': got "
                          f"{short(s['reach']['targets'])}; expected hand targets the arm can "
                          f"reach ({err})") from None
    return setup


def check_run(setup: Setup, *, scenario: str, method: str, ensemble_size: Any, seed: Any,
              duration: Any = None, where: str = "notebook parameters") -> None:
    """Validate one run's parameters (as a notebook or the command line gives them) before
    anything is simulated, its memory against ``setup.limits.memory``; raises ParamsError
    with one line naming ``where`` and the key."""
    if scenario not in SCENARIOS:
        raise ParamsError(f"{where}: key 'scenario': got {scenario!r}; expected one of "
                          f"{', '.join(SCENARIOS)}")
    if method not in METHODS:
        raise ParamsError(f"{where}: key 'method': got {method!r}; expected one of "
                          f"{', '.join(METHODS)}")
    if isinstance(ensemble_size, bool) or not isinstance(ensemble_size, int | np.integer) \
            or ensemble_size < 2:
        raise ParamsError(f"{where}: key 'ensemble_size': got {ensemble_size!r}; expected an "
                          "integer >= 2 in members")
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise ParamsError(f"{where}: key 'seed': got {seed!r}; expected an integer >= 0")
    if duration is not None:
        check_duration(duration, setup.dt, f"{where}: key 'duration'")
    steps = round((setup.duration if duration is None else duration) / setup.dt)
    check_single_run(ensemble_size, steps, obs=setup.noise.H.shape[0],
                     limit=setup.limits.memory, where=f"{where}: key 'ensemble_size'")
