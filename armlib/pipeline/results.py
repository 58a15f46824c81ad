"""The results schema: what the executions produce, as typed records, and their files.

A single run (``SingleRun``), a Monte Carlo cell (``Cell``: one method, ensemble size and scenario
over many seeds), the timing (``Timing`` of ``TimedCell``), a study point (``StudyPoint``: its
set-up values and its cells) and the calibration (``Calibration``: the fit and its cells).
Method, ensemble size, scenario and set-up are fields; ``Records`` selects by them
(``cells.get(method="enkf", ensemble_size=200, scenario="free")``, ``cells.sizes("enkf")``).

This module alone writes and reads the files (mc.json / mc.npz, metrics.json / trajectory.npz,
study.json / study.npz, calibration.json / calibration.npz, timing.json / timing.npz, dof.json /
dof.npz, closedloop.json / closedloop.npz): how the
arrays are keyed inside them is its own business. Writing goes through ``artifacts.save_npz``
and ``artifacts.write_json``, reading through ``artifacts.verified`` (the folder's manifest).
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Generic, TypeVar

import numpy as np

from armlib.arm import STATE_NAMES
from armlib.methods import METHODS
from armlib.pipeline import artifacts
from armlib.pipeline.params import Point

__all__ = ["DOF_STAGES", "LOOP_SCORES", "METHOD_LABELS", "Calibration", "Cell", "Cells",
           "ClosedLoop", "Dof", "DofCell", "KdMargin", "LoopCell", "PaperCell", "Records",
           "SingleRun", "Study", "StudyPoint", "TimedCell", "Timing", "cell_name",
           "loop_label", "merge_cells", "paper_cells", "read_calibration", "read_cells",
           "read_closed_loop", "read_dof", "read_dofs", "read_monte_carlo", "read_run",
           "read_runs", "read_studies", "read_study", "read_timing", "write_calibration",
           "write_closed_loop", "write_dof", "write_monte_carlo", "write_run", "write_study",
           "write_timing"]

#: method name -> its label in tables and figures (e.g. 'enkf_sr' -> 'EnKF-SR')
METHOD_LABELS = {name: m.label for name, m in METHODS.items()}

T = TypeVar("T")


def cell_name(method: str, ensemble_size: int) -> str:
    """The folder name of a Monte Carlo cell, e.g. 'enkf_sr-300' (never parsed back)."""
    return f"{method}-{ensemble_size}"


class Records(Sequence[T], Generic[T]):
    """An ordered list of records, selected by their fields (like DAPPER's xpList)."""

    def __init__(self, items: Iterable[T] = ()) -> None:
        self._items: tuple[T, ...] = tuple(items)

    def __getitem__(self, i):  # type: ignore[override]
        return self._items[i]

    def __len__(self) -> int:
        return len(self._items)

    def __iter__(self) -> Iterator[T]:
        return iter(self._items)

    def __repr__(self) -> str:
        return f"{type(self).__name__}({list(self._items)!r})"

    def select(self, **fields: Any):
        """The records whose fields equal ``fields``, in order (same collection type)."""
        return type(self)(r for r in self._items
                          if all(getattr(r, k) == v for k, v in fields.items()))

    def get(self, **fields: Any) -> T | None:
        """The one record with these field values, or None; ValueError if several match."""
        found = self.select(**fields)
        if len(found) > 1:
            raise ValueError(f"{len(found)} records match {fields}; expected at most one")
        return found[0] if found else None

    def values(self, name: str) -> list[Any]:
        """The distinct values of field ``name``, in first-seen order."""
        return list(dict.fromkeys(getattr(r, name) for r in self._items))


# ----------------------------------------------------------------------------- records
@dataclass(frozen=True, eq=False)
class Cell:
    """One Monte Carlo cell: a method and ensemble size on one scenario over many seeds.

    seeds: (S,); scores: score name of ``experiment.score`` (e.g. 'rmse', 'rmse_burn_in') ->
    (S, 4) per seed; batch_seconds: the filter's wall time over all seeds (None where not
    kept); seconds, wall_seconds: (R,) filter CPU and wall seconds of single runs on the first
    R seeds (best of repeats each), when the timing has them.
    """

    method: str
    ensemble_size: int
    scenario: str
    seeds: np.ndarray
    scores: Mapping[str, np.ndarray]
    batch_seconds: float | None = None
    seconds: np.ndarray | None = None
    wall_seconds: np.ndarray | None = None

    @property
    def name(self) -> str:
        """The cell's folder name, e.g. 'enkf_sr-300'."""
        return cell_name(self.method, self.ensemble_size)


class Cells(Records[Cell]):
    """Monte Carlo cells, selected by method, ensemble size and scenario."""

    def sizes(self, method: str, scenario: str | None = None) -> list[int]:
        """The ensemble sizes of ``method`` (on ``scenario``, if given), ascending."""
        chosen = self.select(method=method)
        if scenario is not None:
            chosen = chosen.select(scenario=scenario)
        return sorted({c.ensemble_size for c in chosen})

    def names(self) -> list[str]:
        """The cells' folder names, in first-seen order."""
        return list(dict.fromkeys(c.name for c in self))


@dataclass(frozen=True, eq=False)
class SingleRun:
    """A single run: metrics.json's values and trajectory.npz's arrays (t (T+1,), x (T+1, 4),
    z (T+1, 2), mean and spread (T, 4)); name: its folder, e.g. 'free-enkf_sr-300'."""

    name: str
    scenario: str
    method: str
    ensemble_size: int
    seed: int
    metrics: Mapping[str, Any]
    trajectory: Mapping[str, np.ndarray]


@dataclass(frozen=True, eq=False)
class TimedCell:
    """The filter times of one cell on one scenario: seeds, seconds (CPU) and wall_seconds,
    (R,) each, the best of ``Timing.best_of`` single runs per seed."""

    scenario: str
    method: str
    ensemble_size: int
    seeds: np.ndarray
    seconds: np.ndarray
    wall_seconds: np.ndarray


@dataclass(frozen=True, eq=False)
class Timing:
    """The timing execution: every timed cell, each seed run ``best_of`` times."""

    cells: Records[TimedCell]
    best_of: int


@dataclass(frozen=True, eq=False)
class StudyPoint:
    """One grid point of the study: its set-up values and its cells (free scenario), with
    its steps, burn-in steps and CPU seconds."""

    point: Point
    cells: Cells
    steps: int
    burn_in_steps: int
    cpu_seconds: float

    @property
    def name(self) -> str:
        """The point's name, e.g. 'r0.005-q0.001-g1-dt0.01'."""
        return self.point.name

    r_sd = property(lambda self: self.point.r_sd)
    q_sd = property(lambda self: self.point.q_sd)
    guess_omega_sd = property(lambda self: self.point.guess_omega_sd)
    dt = property(lambda self: self.point.dt)
    omega0_1 = property(lambda self: self.point.omega0_1)
    omega0_2 = property(lambda self: self.point.omega0_2)
    theta0_1 = property(lambda self: self.point.theta0_1)
    theta0_2 = property(lambda self: self.point.theta0_2)


@dataclass(frozen=True, eq=False)
class Study:
    """One study execution: its points (each over ``seeds``), methods and ensemble sizes."""

    points: Records[StudyPoint]
    methods: tuple[str, ...]
    ensemble_sizes: tuple[int, ...]
    seeds: np.ndarray
    burn_in: float


@dataclass(frozen=True, eq=False)
class DofCell:
    """One Monte Carlo of the multi-DOF study: a method at n links (``links``) and N members
    with an inflation factor, on the tuning seeds (stage 'tuning') or the test seeds (stage
    'untuned': no inflation, the paper's filters; 'tuned': the inflation the tuning chose; the
    reference runs 'untuned'). scores: name -> (S, 2n) per seed (NaN for a seed whose filter
    raised a FilterError); seconds: the filter's wall time over the seeds that ran (s)."""

    links: int
    method: str
    ensemble_size: int
    inflation: float
    stage: str
    seeds: np.ndarray
    scores: Mapping[str, np.ndarray]
    seconds: float


#: A DofCell's stages
DOF_STAGES = ("tuning", "untuned", "tuned")


@dataclass(frozen=True, eq=False)
class Dof:
    """One multi-DOF execution (every point at n links): its cells, the analysis steps of a
    run and those of the burn-in, the time step (s) and the divergence bound (rad/s)."""

    links: int
    cells: Records[DofCell]
    steps: int
    burn_in_steps: int
    dt: float
    divergence: float


#: The closed loop's per-seed scores (``control.scores``): name -> its unit
LOOP_SCORES = {"joint_rms": "rad", "hand_rms_mm": "mm", "effort": "N m", "chatter": "N m/s",
               "velocity_rmse": "rad/s", "diverged": "1"}


def loop_label(source: str, ensemble_size: int) -> str:
    """A closed-loop velocity source's label, e.g. 'EnKF-SR, N = 300', 'UKF', 'truth',
    'finite difference' (ensemble_size 0: not an ensemble filter)."""
    if source in METHOD_LABELS:
        label = METHOD_LABELS[source]
        return f"{label}, N = {ensemble_size}" if ensemble_size else label
    return source.replace("_", " ")


@dataclass(frozen=True, eq=False)
class LoopCell:
    """One closed-loop batch (armlib.control): the velocity source ('truth',
    'finite_difference' or a method of the registry) at ``ensemble_size`` members (0: not an
    ensemble filter), the model's mass and viscosity factor (1: the exact arm), the seeds
    (S,), the per-seed ``control.scores`` (LOOP_SCORES: joint_rms (S, 2) rad, hand_rms_mm (S,),
    effort (S, 2) N m, chatter (S, 2) N m/s, velocity_rmse (S, 2) rad/s, diverged (S,) bool),
    the batch's CPU seconds and ``trace``: the first seed's hand distance from the planned
    path (T,) mm at steps 1..T (NaN after a divergence)."""

    source: str
    ensemble_size: int
    model_error: float
    seeds: np.ndarray
    scores: Mapping[str, np.ndarray]
    seconds: float
    trace: np.ndarray

    @property
    def label(self) -> str:
        """The source's label (``loop_label``)."""
        return loop_label(self.source, self.ensemble_size)


@dataclass(frozen=True)
class KdMargin:
    """The largest stable derivative gain of one velocity source (``control.largest_stable_kd``,
    both joints, the nominal model, kp kept): ``stable`` the largest kd found stable and
    ``unstable`` the smallest found unstable (1/s; nan, kd_low: not even kd_low is stable;
    kd_high, inf: kd_high is), over ``seeds``."""

    source: str
    ensemble_size: int
    stable: float
    unstable: float
    seeds: tuple[int, ...]

    @property
    def label(self) -> str:
        """The source's label (``loop_label``)."""
        return loop_label(self.source, self.ensemble_size)


@dataclass(frozen=True, eq=False)
class ClosedLoop:
    """The closed-loop execution: its cells (every source with the exact model and with the
    model error), the Kd margins, the gains kp (2,) 1/s^2 and kd (2,) 1/s, the time step (s),
    the steps of a loop, the divergence bound (rad), the model error's factor and the Kd
    bisection's bracket (1/s), iterations and steps (the plan's first)."""

    cells: Records[LoopCell]
    margins: Records[KdMargin]
    kp: np.ndarray
    kd: np.ndarray
    dt: float
    steps: int
    bound: float
    model_error: float
    kd_low: float
    kd_high: float
    kd_iterations: int
    kd_steps: int


@dataclass(frozen=True, eq=False)
class Calibration:
    """The calibration: the fit (``calibration.Fit.as_dict()``), its settings (study.yaml's
    calibration section, its seeds listed), and the cells run under the calibrated set-up;
    info: the rest of calibration.json (fit_seconds, setup, versions, ...)."""

    fit: Mapping[str, Any]
    settings: Mapping[str, Any]
    cells: Cells
    info: Mapping[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class PaperCell:
    """One cell of the paper's Table 1 (params/paper.yaml): RMSE of omega1, omega2 (rad/s)
    and the time of its whole simulation (s, on its machine)."""

    method: str
    ensemble_size: int
    rmse_omega1: float
    rmse_omega2: float
    time: float

    def rmse(self, state: int) -> float:
        """The paper's RMSE of state column ``state`` (2: omega1, 3: omega2)."""
        return {2: self.rmse_omega1, 3: self.rmse_omega2}[state]


def paper_cells(paper: Mapping[str, Any]) -> Records[PaperCell]:
    """The paper's Table 1 (``Setup.paper``) as records, in the file's order."""
    out = []
    for key, v in paper["table1"].items():
        method, _, size = key.rpartition("-")
        if not method or not size.isdigit():
            raise ValueError(f"paper.yaml: key 'table1.{key}': expected METHOD-N, e.g. enkf-200")
        out.append(PaperCell(method, int(size), v["rmse_omega1"], v["rmse_omega2"], v["time"]))
    return Records(out)


# ----------------------------------------------------------------------------- single runs
def write_run(folder: str | Path, run: SingleRun) -> None:
    """Write trajectory.npz and metrics.json (the record's fields with its metrics)."""
    folder = Path(folder)
    artifacts.save_npz(folder / "trajectory.npz", **run.trajectory)
    artifacts.write_json(folder / "metrics.json", dict(run.metrics) | {
        "run": run.name, "scenario": run.scenario, "method": run.method,
        "ensemble_size": run.ensemble_size, "seed": run.seed})


def read_run(folder: str | Path) -> SingleRun:
    """A finished run, checked against its manifest (raises artifacts.Corrupt)."""
    metrics, arrays = artifacts.load_run(folder)
    return SingleRun(Path(folder).name, metrics["scenario"], metrics["method"],
               int(metrics["ensemble_size"]), int(metrics["seed"]), metrics, arrays)


def read_runs(runs_dir: str | Path, names: Sequence[str] = ()) -> Records[SingleRun]:
    """The finished runs ``names`` of ``runs_dir`` (all with a manifest if empty)."""
    runs_dir = Path(runs_dir)
    if not names:
        names = sorted(p.name for p in runs_dir.iterdir() if (p / artifacts.MANIFEST).exists())
    return Records(read_run(runs_dir / n) for n in names)


# ----------------------------------------------------------------------------- Monte Carlo
def _summary(cell: Cell, steps: int) -> dict[str, Any]:
    rmse = cell.scores["rmse"]
    return {"seeds": len(rmse), "steps": steps,
            "rmse_mean": dict(zip(STATE_NAMES, rmse.mean(0), strict=True)),
            "batch_seconds_per_run_step": float(cell.batch_seconds) / (len(rmse) * steps)}


def _one_cell(cells: Sequence[Cell], what: str) -> tuple[str, int]:
    found = {(c.method, c.ensemble_size) for c in cells}
    if len(found) != 1:
        raise ValueError(f"{what}: expected the scenarios of one method and ensemble size, "
                         f"got {sorted(found)}")
    return found.pop()


def write_monte_carlo(folder: str | Path, cells: Sequence[Cell], steps: Mapping[str, int],
                      **info: Any) -> None:
    """Write one Monte Carlo execution (one method and N, a cell per scenario, each with its
    batch_seconds): mc.npz and mc.json (name, method, ensemble_size, a summary per scenario
    (steps: scenario -> analysis steps), and ``info``)."""
    folder = Path(folder)
    method, size = _one_cell(cells, str(folder))
    arrays: dict[str, np.ndarray] = {}
    for c in cells:
        arrays |= {f"{c.scenario}/{k}": v for k, v in c.scores.items()}
        arrays[f"{c.scenario}/seeds"] = np.asarray(c.seeds)
        arrays[f"{c.scenario}/batch_seconds"] = np.array(c.batch_seconds)
    artifacts.save_npz(folder / "mc.npz", **arrays)
    artifacts.write_json(folder / "mc.json", info | {
        "name": cell_name(method, size), "method": method, "ensemble_size": size,
        "scenarios": {c.scenario: _summary(c, steps[c.scenario]) for c in cells}})


def read_monte_carlo(folder: str | Path) -> tuple[Cells, dict[str, Any]]:
    """One finished Monte Carlo execution: its cells (one per scenario) and mc.json."""
    folder = Path(folder)
    meta = json.loads(artifacts.verified(folder, "mc.json").read_text())
    cells = []
    with np.load(artifacts.verified(folder, "mc.npz")) as data:
        for scenario in meta["scenarios"]:
            head = f"{scenario}/"
            scores = {k[len(head):]: data[k] for k in data.files if k.startswith(head)
                      and k[len(head):] not in ("seeds", "batch_seconds")}
            cells.append(Cell(meta["method"], int(meta["ensemble_size"]), scenario,
                              data[head + "seeds"], scores,
                              float(data[head + "batch_seconds"])))
    return Cells(cells), meta


def merge_cells(parts: Sequence[Cell]) -> Cell:
    """One cell from its seed blocks (in seed order): per-seed arrays concatenated, the batch
    seconds summed. The same numbers one execution over all seeds gives, bit for bit."""
    first = parts[0]
    if len({(c.method, c.ensemble_size, c.scenario) for c in parts}) != 1:
        raise ValueError("merge_cells: the blocks are not of one cell")
    return dataclasses.replace(
        first, seeds=np.concatenate([c.seeds for c in parts]),
        scores={k: np.concatenate([c.scores[k] for c in parts]) for k in first.scores},
        batch_seconds=sum(float(c.batch_seconds) for c in parts))


def read_cells(mc_dir: str | Path, names: Sequence[str] = (),
               timing_dir: str | Path | None = None) -> Cells:
    """The finished Monte Carlo cells of ``mc_dir`` (the folders ``names``; every one with a
    manifest if empty). With ``timing_dir`` (a finished timing execution), each cell gets its
    filter times; ValueError if they were not measured on the cell's first seeds."""
    mc_dir = Path(mc_dir)
    if not names:
        names = sorted(p.name for p in mc_dir.iterdir() if (p / artifacts.MANIFEST).exists())
    cells = [c for n in names for c in read_monte_carlo(mc_dir / n)[0]]
    if timing_dir is not None and (Path(timing_dir) / artifacts.MANIFEST).exists():
        timed = read_timing(timing_dir).cells
        for i, c in enumerate(cells):
            t = timed.get(scenario=c.scenario, method=c.method, ensemble_size=c.ensemble_size)
            if t is None:
                continue
            if not np.array_equal(c.seeds[:len(t.seeds)], t.seeds):
                raise ValueError(f"timing of {c.name} on {c.scenario}: not the Monte Carlo's "
                                 "first seeds")
            cells[i] = dataclasses.replace(c, seconds=t.seconds, wall_seconds=t.wall_seconds)
    return Cells(cells)


# ----------------------------------------------------------------------------- timing
def _timed_key(t: TimedCell) -> str:
    return f"{t.scenario}/{cell_name(t.method, t.ensemble_size)}"


def write_timing(folder: str | Path, timing: Timing, **info: Any) -> None:
    """Write timing.npz and timing.json (the timed cells, their median CPU seconds, ``info``)."""
    folder = Path(folder)
    arrays = {}
    for t in timing.cells:
        for k in ("seeds", "seconds", "wall_seconds"):
            arrays[f"{_timed_key(t)}/{k}"] = np.asarray(getattr(t, k))
    artifacts.save_npz(folder / "timing.npz", **arrays)
    artifacts.write_json(folder / "timing.json", info | {
        "best_of": timing.best_of,
        "timed": [{"scenario": t.scenario, "method": t.method,
                   "ensemble_size": t.ensemble_size} for t in timing.cells],
        "median_cpu_seconds": {_timed_key(t): float(np.median(t.seconds))
                               for t in timing.cells}})


def read_timing(folder: str | Path) -> Timing:
    """A finished timing execution."""
    folder = Path(folder)
    meta = json.loads(artifacts.verified(folder, "timing.json").read_text())
    out = []
    with np.load(artifacts.verified(folder, "timing.npz")) as data:
        for row in meta["timed"]:
            t = TimedCell(row["scenario"], row["method"], int(row["ensemble_size"]),
                          np.empty(0), np.empty(0), np.empty(0))
            key = _timed_key(t)
            out.append(dataclasses.replace(t, seeds=data[f"{key}/seeds"],
                                           seconds=data[f"{key}/seconds"],
                                           wall_seconds=data[f"{key}/wall_seconds"]))
    return Timing(Records(out), int(meta["best_of"]))


# ----------------------------------------------------------------------------- the study
def _score_names(cells: Cells) -> list[str]:
    return list(dict.fromkeys(k for c in cells for k in c.scores))


def write_study(folder: str | Path, study: Study, **info: Any) -> None:
    """Write study.npz (per point and cell, its scores (S, 4); the seeds) and study.json."""
    folder = Path(folder)
    arrays: dict[str, np.ndarray] = {}
    for p in study.points:
        for c in p.cells:
            arrays |= {f"{p.name}/{c.name}/{k}": v for k, v in c.scores.items()}
    arrays["seeds"] = np.asarray(study.seeds)
    rows = [p.point.as_dict() | {"name": p.name, "steps": p.steps,
                                 "burn_in_steps": p.burn_in_steps,
                                 "cpu_seconds": p.cpu_seconds} for p in study.points]
    cells = Cells(c for p in study.points for c in p.cells)
    artifacts.save_npz(folder / "study.npz", **arrays)
    artifacts.write_json(folder / "study.json", info | {
        "points": rows, "methods": list(study.methods),
        "ensemble_sizes": list(study.ensemble_sizes), "seeds": list(study.seeds),
        "scenario": cells.values("scenario"), "scores": _score_names(cells),
        "burn_in": study.burn_in})


def read_study(folder: str | Path) -> Study:
    """A finished study execution."""
    folder = Path(folder)
    meta = json.loads(artifacts.verified(folder, "study.json").read_text())
    (scenario,) = meta["scenario"]
    points = []
    with np.load(artifacts.verified(folder, "study.npz")) as data:
        seeds = data["seeds"]
        for row in meta["points"]:
            point = Point(**{f.name: row[f.name] for f in dataclasses.fields(Point)})
            cells = [Cell(m, n, scenario, seeds,
                          {k: data[f"{row['name']}/{cell_name(m, n)}/{k}"]
                           for k in meta["scores"]})
                     for m in meta["methods"] for n in meta["ensemble_sizes"]]
            points.append(StudyPoint(point, Cells(cells), row["steps"], row["burn_in_steps"],
                                     row["cpu_seconds"]))
    return Study(Records(points), tuple(meta["methods"]), tuple(meta["ensemble_sizes"]),
                 seeds, meta["burn_in"])


def read_studies(study_dir: str | Path, names: Sequence[str] = ()) -> Records[StudyPoint]:
    """Every grid point of the study's finished executions ``names`` (all folders if empty)."""
    study_dir = Path(study_dir)
    if not names:
        names = sorted(p.name for p in study_dir.iterdir()) if study_dir.is_dir() else []
    return Records(p for n in names for p in read_study(study_dir / n).points)


# ----------------------------------------------------------------------------- calibration
def write_calibration(folder: str | Path, calibration: Calibration, **info: Any) -> None:
    """Write calibration.npz (each cell's scores and seeds) and calibration.json."""
    folder = Path(folder)
    arrays: dict[str, np.ndarray] = {}
    for c in calibration.cells:
        arrays |= {f"{c.name}/{c.scenario}/{k}": v for k, v in c.scores.items()}
        arrays[f"{c.name}/{c.scenario}/seeds"] = np.asarray(c.seeds)
    artifacts.save_npz(folder / "calibration.npz", **arrays)
    artifacts.write_json(folder / "calibration.json", dict(calibration.info) | info | {
        "fit": calibration.fit, "calibration": calibration.settings,
        "cells": [{"method": c.method, "ensemble_size": c.ensemble_size,
                   "scenario": c.scenario, "scores": list(c.scores)}
                  for c in calibration.cells]})


def read_calibration(folder: str | Path) -> Calibration:
    """A finished calibration execution."""
    folder = Path(folder)
    meta = json.loads(artifacts.verified(folder, "calibration.json").read_text())
    cells = []
    with np.load(artifacts.verified(folder, "calibration.npz")) as data:
        for row in meta["cells"]:
            head = f"{cell_name(row['method'], row['ensemble_size'])}/{row['scenario']}/"
            cells.append(Cell(row["method"], int(row["ensemble_size"]), row["scenario"],
                              data[head + "seeds"],
                              {k: data[head + k] for k in row["scores"]}))
    info = {k: v for k, v in meta.items() if k not in ("fit", "calibration", "cells")}
    return Calibration(meta["fit"], meta["calibration"], Cells(cells), info)


# ----------------------------------------------------------------------------- multi-DOF
def _dof_key(c: DofCell) -> str:
    return f"{c.stage}/{cell_name(c.method, c.ensemble_size)}/{c.inflation!r}"


def write_dof(folder: str | Path, dof: Dof, **info: Any) -> None:
    """Write dof.npz (each cell's scores and seeds) and dof.json (the cells' fields)."""
    folder = Path(folder)
    arrays: dict[str, np.ndarray] = {}
    rows = []
    for c in dof.cells:
        if c.stage not in DOF_STAGES:
            raise ValueError(f"{folder}: a DofCell's stage must be one of {DOF_STAGES}, "
                             f"got {c.stage!r}")
        key = _dof_key(c)
        if f"{key}/seeds" in arrays:
            raise ValueError(f"{folder}: two cells {key}")
        arrays |= {f"{key}/{k}": v for k, v in c.scores.items()}
        arrays[f"{key}/seeds"] = np.asarray(c.seeds)
        rows.append({"method": c.method, "ensemble_size": c.ensemble_size,
                     "inflation": c.inflation, "stage": c.stage, "scores": list(c.scores),
                     "seconds": c.seconds})
    artifacts.save_npz(folder / "dof.npz", **arrays)
    artifacts.write_json(folder / "dof.json", info | {
        "links": dof.links, "steps": dof.steps, "burn_in_steps": dof.burn_in_steps,
        "dt": dof.dt, "divergence": dof.divergence, "cells": rows})


def read_dof(folder: str | Path) -> Dof:
    """A finished multi-DOF execution."""
    folder = Path(folder)
    meta = json.loads(artifacts.verified(folder, "dof.json").read_text())
    cells = []
    with np.load(artifacts.verified(folder, "dof.npz")) as data:
        for row in meta["cells"]:
            c = DofCell(meta["links"], row["method"], int(row["ensemble_size"]),
                        float(row["inflation"]), row["stage"], np.array(()), {},
                        float(row["seconds"]))
            key = _dof_key(c)
            cells.append(dataclasses.replace(c, seeds=data[f"{key}/seeds"],
                                             scores={k: data[f"{key}/{k}"]
                                                     for k in row["scores"]}))
    return Dof(meta["links"], Records(cells), meta["steps"], meta["burn_in_steps"], meta["dt"],
               meta["divergence"])


def read_dofs(dof_dir: str | Path, names: Sequence[str] = ()) -> Records[Dof]:
    """The multi-DOF study's finished executions ``names`` of ``dof_dir`` (all if empty), by
    number of links."""
    dof_dir = Path(dof_dir)
    if not names:
        names = sorted(p.name for p in dof_dir.iterdir()) if dof_dir.is_dir() else []
    return Records(sorted((read_dof(dof_dir / n) for n in names), key=lambda d: d.links))


# ----------------------------------------------------------------------------- closed loop
def _loop_key(c: LoopCell) -> str:
    return f"{cell_name(c.source, c.ensemble_size)}/{c.model_error!r}"


def _finite_or_text(x: float) -> float | str:
    """A margin as JSON holds it: a finite number, or 'nan' / 'inf' as text."""
    return float(x) if np.isfinite(x) else str(float(x))


def write_closed_loop(folder: str | Path, loop: ClosedLoop, **info: Any) -> None:
    """Write closedloop.npz (each cell's scores, seeds and trace) and closedloop.json (the
    cells' fields, the margins, the gains and settings)."""
    folder = Path(folder)
    arrays: dict[str, np.ndarray] = {}
    rows = []
    for c in loop.cells:
        key = _loop_key(c)
        if f"{key}/seeds" in arrays:
            raise ValueError(f"{folder}: two closed-loop cells {key}")
        arrays |= {f"{key}/{k}": np.asarray(v) for k, v in c.scores.items()}
        arrays[f"{key}/seeds"] = np.asarray(c.seeds)
        arrays[f"{key}/trace"] = np.asarray(c.trace)
        rows.append({"source": c.source, "ensemble_size": c.ensemble_size,
                     "model_error": c.model_error, "scores": list(c.scores),
                     "seconds": c.seconds})
    margins = [{"source": m.source, "ensemble_size": m.ensemble_size,
                "stable": _finite_or_text(m.stable), "unstable": _finite_or_text(m.unstable),
                "seeds": list(m.seeds)} for m in loop.margins]
    artifacts.save_npz(folder / "closedloop.npz", **arrays)
    artifacts.write_json(folder / "closedloop.json", info | {
        "cells": rows, "margins": margins, "kp": np.asarray(loop.kp).tolist(),
        "kd": np.asarray(loop.kd).tolist(), "dt": loop.dt, "steps": loop.steps,
        "bound": loop.bound, "model_error": loop.model_error, "kd_low": loop.kd_low,
        "kd_high": loop.kd_high, "kd_iterations": loop.kd_iterations,
        "kd_steps": loop.kd_steps})


def read_closed_loop(folder: str | Path) -> ClosedLoop:
    """A finished closed-loop execution."""
    folder = Path(folder)
    meta = json.loads(artifacts.verified(folder, "closedloop.json").read_text())
    cells = []
    with np.load(artifacts.verified(folder, "closedloop.npz")) as data:
        for row in meta["cells"]:
            c = LoopCell(row["source"], int(row["ensemble_size"]), float(row["model_error"]),
                         np.array(()), {}, float(row["seconds"]), np.array(()))
            key = _loop_key(c)
            cells.append(dataclasses.replace(c, seeds=data[f"{key}/seeds"],
                                             trace=data[f"{key}/trace"],
                                             scores={k: data[f"{key}/{k}"]
                                                     for k in row["scores"]}))
    margins = [KdMargin(m["source"], int(m["ensemble_size"]), float(m["stable"]),
                        float(m["unstable"]), tuple(m["seeds"])) for m in meta["margins"]]
    return ClosedLoop(Records(cells), Records(margins), np.array(meta["kp"]),
                      np.array(meta["kd"]), meta["dt"], meta["steps"], meta["bound"],
                      meta["model_error"], meta["kd_low"], meta["kd_high"],
                      meta["kd_iterations"], meta["kd_steps"])
