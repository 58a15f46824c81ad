"""Load and validate ``params/``: every number of every run, with its unit and its source.

Each leaf of ``arm.yaml``, ``scenario.yaml``, ``noise.yaml``, ``runs.yaml`` and ``study.yaml``
(the parameter study, the calibration, the reference estimators) is a mapping
``{value: ..., unit: ..., source: ...}``. ``load(folder)`` checks every file before anything runs
and raises ``ParamsError`` with one line naming the file, the key, the value and what was
expected. It returns a ``Setup``: the arm, the scenarios, the noise, the runs, and the set-up
table (every parameter, with "paper" or "assumed").
"""

from __future__ import annotations

import dataclasses
import hashlib
import inspect
import json
import os
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from armlib.arm import Arm
from armlib.calibration import PARAMETERS, noise_variant
from armlib.experiment import monte_carlo as _monte_carlo
from armlib.filters import NOISE_CHUNK
from armlib.kinematics import UnreachableError
from armlib.methods import ENSEMBLE_METHODS, METHODS
from armlib.pipeline.yamlread import ReadError, read_yaml
from armlib.scenario import Noise, Scenario, make_free, make_reach

__all__ = ["DEFAULT_FOLDER", "MAX_STEPS", "SCENARIOS", "MonteCarlo", "ParamsError", "Point",
           "Run", "Setup", "available_memory", "check_duration", "check_run", "default_point",
           "load", "memory_needed", "study_points", "variant", "write_quick_copy"]

SCENARIOS = ("free", "reach")
N_STATE = 4
#: Longest horizon, in time steps of dt (the reach's inverse dynamics alone take ~1 kB a step).
MAX_STEPS = 10**6


class ParamsError(ValueError):
    """A bad parameter file: the message is one line naming file, key, value and expectation."""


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


@dataclass(frozen=True, eq=False)
class Setup:
    """Everything ``params/`` defines, validated."""

    folder: Path
    arm: Arm
    dt: float
    duration: float
    scenario_args: dict[str, dict[str, Any]]
    noise: Noise
    runs: tuple[Run, ...]
    monte_carlo: tuple[MonteCarlo, ...]
    options: dict[str, Any]
    paper: dict[str, Any]
    table: tuple[dict[str, str], ...] = field(default=())
    raw: dict[str, Any] = field(default_factory=dict)
    #: file -> the validated values with their units, as hashed by ``inputs_hash``
    values: dict[str, Any] = field(default_factory=dict, repr=False)
    #: study.yaml's validated values: sections study, calibration, references
    study: dict[str, Any] = field(default_factory=dict)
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


# ----------------------------------------------------------------------------- value checks
Check = Callable[[Any], Any]  # returns the converted value, or raises _Bad(expected)


class _Bad(Exception):
    pass


def _number(x: Any) -> float:
    if isinstance(x, bool) or not isinstance(x, int | float) or not np.isfinite(x):
        raise _Bad("a finite number")
    return float(x)


def positive(x: Any) -> float:
    v = _number(x)
    if v <= 0:
        raise _Bad("a positive number")
    return v


def nonnegative(x: Any) -> float:
    v = _number(x)
    if v < 0:
        raise _Bad("a non-negative number")
    return v


def integer(low: int) -> Check:
    def check(x: Any) -> int:
        if isinstance(x, bool) or not isinstance(x, int) or x < low:
            raise _Bad(f"an integer >= {low}")
        return x
    return check


def _repeated(x: list) -> list:
    """The items (hashable) that appear again after their first place."""
    seen: set = set()
    return [e for e in x if e in seen or seen.add(e)]


def vector(length: int | None, elem: Check = _number, what: str = "numbers",
           unique: bool = False, most: int | None = None) -> Check:
    def check(x: Any) -> list:
        n = "" if length is None else f"{length} "
        n = n if most is None else f"at most {most} "
        if (not isinstance(x, list) or (length is not None and len(x) != length) or not x
                or (most is not None and len(x) > most)):
            raise _Bad(f"a list of {n}{what}")
        try:
            out = [elem(e) for e in x]
        except _Bad as bad:
            raise _Bad(f"a list of {n}{what} ({bad})") from None
        if unique and _repeated(out):
            raise _Bad(f"a list of {n}{what}, each once (repeated: {_short(_repeated(out)[0])})")
        return out
    return check


def choices(options: tuple[str, ...]) -> Check:
    def check(x: Any) -> list[str]:
        if not isinstance(x, list) or not x or not all(isinstance(e, str) for e in x):
            raise _Bad(f"a non-empty list of names from {', '.join(options)}")
        bad = [e for e in x if e not in options]
        if bad:
            raise _Bad(f"names from {', '.join(options)} (unknown: {', '.join(map(_text, bad))})")
        if _repeated(x):
            raise _Bad(f"names from {', '.join(options)}, each once (repeated: {_repeated(x)[0]})")
        return x
    return check


def one_of(options: tuple[str, ...]) -> Check:
    def check(x: Any) -> str:
        if x not in options:
            raise _Bad(f"one of {', '.join(options)}")
        return x
    return check


def matrix(psd: bool = False, spd: bool = False, square: bool = True) -> Check:
    def check(x: Any) -> np.ndarray:
        if (not isinstance(x, list) or not x or not all(isinstance(r, list) for r in x)
                or len({len(r) for r in x}) != 1):
            raise _Bad("a matrix (a list of equal-length lists of numbers)")
        try:
            a = np.array([[_number(e) for e in r] for r in x])
        except _Bad:
            raise _Bad("a matrix of finite numbers") from None
        if square and a.shape[0] != a.shape[1]:
            raise _Bad(f"a square matrix (got {a.shape[0]}x{a.shape[1]})")
        if psd or spd:  # tolerances relative to the matrix's scale: 1e-13 I is SPD
            if not np.allclose(a, a.T, rtol=0, atol=1e-12 * np.abs(a).max()):
                raise _Bad("a symmetric matrix")
            lam = np.linalg.eigvalsh(a)
            tol = 1e-12 * np.abs(lam).max()
            if spd and lam.min() <= tol:
                raise _Bad("a symmetric positive definite matrix")
            if psd and lam.min() < -tol:
                raise _Bad("a symmetric positive semidefinite matrix")
        return a
    return check


@dataclass(frozen=True)
class Leaf:
    """A parameter: its check and its unit (the file must state exactly this unit)."""

    check: Check
    unit: str


#: Most reach targets (each is a loop over the whole horizon when the reach is built).
MAX_TARGETS = 1000
TARGETS = vector(None, vector(2), "hand displacements [dx, dy]", most=MAX_TARGETS)
SIZES = vector(None, integer(2), "integers >= 2", unique=True)
LEVELS = vector(None, positive, "positive numbers", unique=True)
BOUNDS = vector(None, positive, "positive numbers", most=len(PARAMETERS))
FIT_UNIT = "rad, rad/s per step, rad/s"
SCHEMA: dict[str, dict[str, Any]] = {
    "arm.yaml": {
        "m1": Leaf(positive, "kg"), "m2": Leaf(positive, "kg"),
        "L1": Leaf(positive, "m"), "L2": Leaf(positive, "m"),
        "Lg1": Leaf(positive, "m"), "Lg2": Leaf(positive, "m"),
        "I1": Leaf(nonnegative, "kg m^2"), "I2": Leaf(nonnegative, "kg m^2"),
        "B": Leaf(matrix(spd=True), "N m s/rad"),
    },
    "scenario.yaml": {
        "dt": Leaf(positive, "s"), "duration": Leaf(positive, "s"),
        "free": {"theta0": Leaf(vector(2), "rad"), "omega0": Leaf(vector(2), "rad/s")},
        "reach": {
            "theta0": Leaf(vector(2), "rad"),
            "targets": Leaf(TARGETS, "m"),
            "move_time": Leaf(positive, "s"), "hold_time": Leaf(nonnegative, "s"),
        },
    },
    "noise.yaml": {
        "H": Leaf(matrix(square=False), "1"),
        "R": Leaf(matrix(spd=True), "rad^2"),
        "Q": Leaf(matrix(psd=True), "rad^2 (angles), (rad/s)^2 (velocities), per step"),
        "guess_sigma": Leaf(vector(N_STATE, nonnegative, "non-negative numbers"),
                            "rad, rad, rad/s, rad/s"),
    },
    "runs.yaml": {
        "table1": {
            "scenarios": Leaf(choices(SCENARIOS), "1"),
            "methods": Leaf(choices(METHODS), "1"),
            "ensemble_sizes": Leaf(SIZES, "members"),
            "seed": Leaf(integer(0), "1"),
        },
        "filter": {"sr_obs_cov": Leaf(one_of(("sampled", "exact")), "1")},
        "recording": {"max_ensemble_points": Leaf(integer(1), "members")},
        "monte_carlo": {
            "seeds": Leaf(integer(2), "runs"),
            "first_seed": Leaf(integer(0), "1"),
            "timing_repeats": Leaf(integer(2), "runs"),
            "timing_best_of": Leaf(integer(1), "runs"),
            "block_seeds": Leaf(integer(1), "runs"),
        },
        "sweep": {
            "scenarios": Leaf(choices(SCENARIOS), "1"),
            "methods": Leaf(choices(METHODS), "1"),
            "ensemble_sizes": Leaf(SIZES, "members"),
            "seeds": Leaf(integer(2), "runs"),
            "timing_repeats": Leaf(integer(2), "runs"),
        },
    },
    "study.yaml": {
        "study": {
            "grid": Leaf(one_of(("maps", "full")), "1"),
            "methods": Leaf(choices(ENSEMBLE_METHODS), "1"),
            "ensemble_sizes": Leaf(SIZES, "members"),
            "seeds": Leaf(integer(2), "runs"),
            "burn_in": Leaf(positive, "s"),
            "r_sd": Leaf(LEVELS, "rad"),
            "q_sd": Leaf(LEVELS, "rad/s per step"),
            "guess_omega_sd": Leaf(LEVELS, "rad/s"),
            "dt": Leaf(LEVELS, "s"),
        },
        "calibration": {
            "parameters": Leaf(choices(PARAMETERS), "1"),
            "start": Leaf(BOUNDS, FIT_UNIT),
            "lower": Leaf(BOUNDS, FIT_UNIT),
            "upper": Leaf(BOUNDS, FIT_UNIT),
            "targets": Leaf(one_of(("enkf-200", "enkf_sr-200", "enkf-300", "enkf_sr-300")), "1"),
            "method": Leaf(one_of(ENSEMBLE_METHODS), "1"),
            "ensemble_size": Leaf(integer(2), "members"),
            "seeds": Leaf(integer(2), "runs"),
            "max_evaluations": Leaf(integer(3), "runs"),
        },
        "references": {
            "methods": Leaf(choices(("ekf", "ukf", "baseline")), "1"),
            "ensemble_size": Leaf(integer(2), "members"),
            "seeds": Leaf(integer(2), "runs"),
            "pf_particles": Leaf(SIZES, "particles"),
            "pf_seeds": Leaf(integer(2), "runs"),
        },
    },
}


def _read(folder: Path, name: str) -> Any:
    try:
        return read_yaml(folder / name)
    except ReadError as err:
        raise ParamsError(str(err)) from None


def _short(v: Any) -> str:
    s = repr(v)
    return s if len(s) <= 60 else s[:57] + "..."


def _text(v: Any) -> str:
    """A name as written, or its repr if it is not a printable one-line text."""
    return v if isinstance(v, str) and v.isprintable() else _short(v)


def _walk(path: Path, schema: dict, data: Any, prefix: str, out: dict, table: list) -> None:
    if not isinstance(data, dict):
        where = f"key '{prefix[:-1]}'" if prefix else "top level"
        raise ParamsError(f"{path}: {where}: got {_short(data)}; expected a mapping of keys")
    unknown = [k for k in data if k not in schema]
    if unknown:
        raise ParamsError(f"{path}: key '{prefix}{_text(unknown[0])}': unknown key; expected "
                          f"one of {', '.join(prefix + k for k in schema)}")
    for key, spec in schema.items():
        name = prefix + key
        if key not in data:
            raise ParamsError(f"{path}: key '{name}': missing")
        if isinstance(spec, dict):
            out[key] = {}
            _walk(path, spec, data[key], name + ".", out[key], table)
            continue
        leaf = data[key]
        if not isinstance(leaf, dict) or set(leaf) != {"value", "unit", "source"}:
            raise ParamsError(f"{path}: key '{name}': got {_short(leaf)}; expected a mapping "
                              "with exactly value, unit and source")
        if leaf["unit"] != spec.unit:
            raise ParamsError(f"{path}: key '{name}.unit': got {_short(leaf['unit'])}; "
                              f"expected {spec.unit!r}")
        source = leaf["source"]
        if not isinstance(source, str) or not source.strip():
            raise ParamsError(f"{path}: key '{name}.source': got {_short(source)}; expected a "
                              "non-empty text such as 'paper eq. N' or 'assumed: why'")
        try:
            out[key] = spec.check(leaf["value"])
        except _Bad as bad:
            unit = "" if spec.unit == "1" else f" in {spec.unit}"
            raise ParamsError(f"{path}: key '{name}': got {_short(leaf['value'])}; "
                              f"expected {bad}{unit}") from None
        origin = "paper" if source.lower().startswith("paper") else "assumed"
        table.append({"file": path.name, "key": name, "value": _short(leaf["value"]),
                      "unit": spec.unit, "origin": origin, "source": source})


def _hashable(schema: dict, values: dict) -> dict:
    """The validated values of a file with their units, as plain JSON data."""
    out = {}
    for key, spec in schema.items():
        if isinstance(spec, dict):
            out[key] = _hashable(spec, values[key])
        else:
            v = values[key]
            out[key] = {"value": v.tolist() if isinstance(v, np.ndarray) else v,
                        "unit": spec.unit}
    return out


def _without_sources(data: Any) -> Any:
    """``data`` without its ``source`` texts (at every level)."""
    if isinstance(data, dict):
        return {k: _without_sources(v) for k, v in data.items() if k != "source"}
    if isinstance(data, list):
        return [_without_sources(v) for v in data]
    return data


# ----------------------------------------------------------------------------- memory
#: Members in all per Monte Carlo batch (armlib.experiment.monte_carlo's ``max_members``).
MC_BATCH_MEMBERS: int = inspect.signature(_monte_carlo).parameters["max_members"].default
_FLOAT = 8
#: Peak floats per time step while the reach's inverse dynamics are built (measured: ~105).
_REACH_FLOATS = 128
#: Bytes per seed per scenario of a Monte Carlo plan: the seed itself, its places in the job
#: parameters and their JSON text, its scores.
_SEED_BYTES = 256


def available_memory() -> int | None:
    """Bytes of memory available now: MemAvailable of /proc/meminfo, else os.sysconf's
    available physical pages; None if the system tells neither."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        return None


def memory_needed(members: int, steps: int, *, seeds: int = 1, obs: int = 2,
                  keep_ensembles: bool = False, state: int = N_STATE) -> dict[str, int]:
    """Rough but conservative peak bytes of one execution, before anything is allocated.

    A single run (seeds=1, keep_ensembles for the recording) or a Monte Carlo over ``seeds``
    (run in batches of at most MC_BATCH_MEMBERS members). Returns the bytes that grow with the
    members ("members": ensembles, noise chunks) and with the time steps ("steps": truth,
    measurements, means and spreads of the batch, the reach's torques); the kept ensembles
    (steps x members) count with the larger of the two.
    """
    batch = min(seeds, max(1, MC_BATCH_MEMBERS // members))
    ensemble = batch * members * state * 4  # the ensemble, its buffer, anomalies, the update
    noise = batch * NOISE_CHUNK * members * (state + obs) * 2  # drawn and transformed chunks
    kept = steps * members * state if keep_ensembles else 0
    truth = batch * (steps + 1) * 8 * state  # truth, noise, measurements, mean, spread, scores
    by_members = ensemble + noise + (kept if members >= steps else 0)
    by_steps = truth + steps * _REACH_FLOATS + (kept if members < steps else 0)
    return {"members": by_members * _FLOAT, "steps": by_steps * _FLOAT}


def _size(n: float) -> str:
    power = min(4, max(0, int(np.log2(max(n, 1)) // 10)))
    return f"{n / 1024**power:.1f} {('B', 'KiB', 'MiB', 'GiB', 'TiB')[power]}"


def _too_big(need: int, free: int | None, what: str, where: str, value: Any) -> None:
    if free is not None and need > free:
        raise ParamsError(f"{where}: got {_short(value)}; expected runs that fit in memory "
                          f"({what}: about {_size(need)}; {_size(free)} available)")


def _check_memory(folder: Path, values: dict, cells: dict[tuple[str, int], dict[str, int]],
                  duration: float | None, obs: int) -> None:
    """Refuse a plan whose load, single runs or Monte Carlo cells would not fit in memory,
    naming the key that makes it big: an ensemble size, a seed count or the duration."""
    s, r = values["scenario.yaml"], values["runs.yaml"]
    runs_file, scen_file = folder / "runs.yaml", folder / "scenario.yaml"
    file_steps = round(s["duration"] / s["dt"])
    steps = file_steps if duration is None else round(duration / s["dt"])
    horizon = ((f"{scen_file}: key 'duration'", s["duration"]) if duration is None
               else ("--duration", duration))
    free = available_memory()
    _too_big(file_steps * _REACH_FLOATS * _FLOAT, free,
             f"building the reach scenario over {file_steps} steps",
             f"{scen_file}: key 'duration'", s["duration"])
    seeds = sum(sum(per.values()) for per in cells.values())
    key = "monte_carlo" if r["monte_carlo"]["seeds"] >= r["sweep"]["seeds"] else "sweep"
    _too_big(seeds * _SEED_BYTES, free, f"the seed lists of {len(cells)} Monte Carlo "
             f"executions, {seeds} seeds in all", f"{runs_file}: key '{key}.seeds'",
             r[key]["seeds"])
    t1 = r["table1"]
    for size in t1["ensemble_sizes"]:
        need = memory_needed(size, steps, obs=obs, keep_ensembles=True)
        what = f"a single run of {size} members over {steps} steps, keeping every ensemble"
        where, value = (f"{runs_file}: key 'table1.ensemble_sizes'", size)
        if need["steps"] > need["members"]:
            where, value = horizon
        _too_big(sum(need.values()), free, what, where, value)
    for (method, size), per in sorted(cells.items()):
        n_seeds = max(per.values())
        need = memory_needed(size, steps, seeds=n_seeds, obs=obs)
        table = method in t1["methods"] and size in t1["ensemble_sizes"]
        where, value = (f"{runs_file}: key '{'table1' if table else 'sweep'}.ensemble_sizes'",
                        size)
        if need["steps"] > need["members"]:
            where, value = horizon
        batch = min(n_seeds, max(1, MC_BATCH_MEMBERS // size))
        _too_big(sum(need.values()), free, f"the Monte Carlo {method}-{size}, in batches of "
                 f"{batch} seed{'s' * (batch > 1)} over {steps} steps", where, value)


#: The checkout's params folder: ``load()`` finds it from any working directory.
DEFAULT_FOLDER = Path(__file__).resolve().parents[2] / "params"


def load(folder: str | Path | None = None, *, duration: float | None = None) -> Setup:
    """Read and validate every file of ``folder`` (default: the checkout's ``params/``).

    duration: a horizon (s) that will override scenario.yaml's, validated like it.
    Returns a Setup; raises ParamsError with one line.
    """
    folder = DEFAULT_FOLDER if folder is None else Path(folder)
    raw, values, table = {}, {}, []
    for name, schema in SCHEMA.items():
        raw[name] = _read(folder, name)
        values[name] = {}
        _walk(folder / name, schema, raw[name], "", values[name], table)
    raw["paper.yaml"] = paper = _read(folder, "paper.yaml")
    if not isinstance(paper, dict) or not isinstance(paper.get("table1"), dict):
        raise ParamsError(f"{folder / 'paper.yaml'}: key 'table1': missing; expected the "
                          "paper's Table 1 as a mapping of METHOD-N cells")

    a = values["arm.yaml"]
    arm = Arm(a["m1"], a["m2"], a["L1"], a["L2"], a["Lg1"], a["Lg2"], a["I1"], a["I2"],
              tuple(map(tuple, a["B"].tolist())))
    n = values["noise.yaml"]
    noise_file = folder / "noise.yaml"
    if n["H"].shape[1] != N_STATE:
        raise ParamsError(f"{noise_file}: key 'H': got a {n['H'].shape[0]}x{n['H'].shape[1]} "
                          f"matrix; expected m x {N_STATE} (the state is theta1, theta2, omega1, "
                          "omega2)")
    if n["R"].shape[0] != n["H"].shape[0]:
        raise ParamsError(f"{noise_file}: key 'R': got a {n['R'].shape[0]}x{n['R'].shape[0]} "
                          f"matrix; expected {n['H'].shape[0]}x{n['H'].shape[0]} to fit H")
    if n["Q"].shape[0] != N_STATE:
        raise ParamsError(f"{noise_file}: key 'Q': got a {n['Q'].shape[0]}x{n['Q'].shape[0]} "
                          f"matrix; expected {N_STATE}x{N_STATE}")
    noise = Noise(H=n["H"], Q=n["Q"], R=n["R"], guess_sigma=np.array(n["guess_sigma"]))

    s = values["scenario.yaml"]
    scen_file = folder / "scenario.yaml"
    if s["dt"] > s["duration"]:
        raise ParamsError(f"{scen_file}: key 'dt': got {s['dt']}; expected at most the "
                          f"duration ({s['duration']} s)")
    check_duration(s["duration"], s["dt"], f"{scen_file}: key 'duration'")
    if duration is not None:
        check_duration(duration, s["dt"], "--duration")
    r = values["runs.yaml"]["table1"]
    runs = tuple(Run(sc, m, size, r["seed"]) for sc in r["scenarios"] for m in r["methods"]
                 for size in r["ensemble_sizes"])
    mc, sw = values["runs.yaml"]["monte_carlo"], values["runs.yaml"]["sweep"]
    for sect, name in ((mc, "monte_carlo"), (sw, "sweep")):
        if sect["timing_repeats"] > sect["seeds"]:
            raise ParamsError(f"{folder / 'runs.yaml'}: key '{name}.timing_repeats': got "
                              f"{sect['timing_repeats']}; expected at most {name}.seeds "
                              f"({sect['seeds']})")
    cells: dict[tuple[str, int], dict[str, int]] = {}
    timing: dict[tuple[str, int], int] = {}
    for m in sw["methods"]:
        for size in sw["ensemble_sizes"]:
            cells.setdefault((m, size), {}).update({sc: sw["seeds"] for sc in sw["scenarios"]})
            timing[(m, size)] = sw["timing_repeats"]
    for run in runs:  # Table 1 cells get the full Monte Carlo
        cells.setdefault((run.method, run.ensemble_size), {})[run.scenario] = mc["seeds"]
        timing[(run.method, run.ensemble_size)] = mc["timing_repeats"]
    _check_memory(folder, values, cells, duration, n["H"].shape[0])
    _check_study(folder / "study.yaml", values["study.yaml"], s["duration"], duration)
    seed_lists: dict[int, tuple[int, ...]] = {}  # one tuple per length, shared by the cells
    for n_seeds in {k for per in cells.values() for k in per.values()}:
        seed_lists[n_seeds] = tuple(range(mc["first_seed"], mc["first_seed"] + n_seeds))
    monte_carlo = tuple(
        MonteCarlo(m, size, tuple((sc, seed_lists[k]) for sc, k in sorted(per.items())),
                   min(timing[(m, size)], *per.values()), mc["timing_best_of"])
        for (m, size), per in sorted(cells.items(), key=lambda c: (METHODS.index(c[0][0]),
                                                                  c[0][1])))
    setup = Setup(folder=folder, arm=arm, dt=s["dt"], duration=s["duration"],
                  scenario_args={k: s[k] for k in SCENARIOS}, noise=noise, runs=runs,
                  monte_carlo=monte_carlo,
                  options={k: v for k, v in values["runs.yaml"].items() if k != "table1"},
                  paper=paper, table=tuple(table), raw=raw,
                  values={name: _hashable(SCHEMA[name], values[name]) for name in SCHEMA}
                  | {"paper.yaml": _without_sources(paper)},
                  study=values["study.yaml"])
    try:  # the whole planned reach must stay inside the workspace
        setup.scenario("reach")
    except UnreachableError as err:
        raise ParamsError(f"{scen_file}: key 'reach.targets': got "
                          f"{_short(s['reach']['targets'])}; expected hand targets the arm can "
                          f"reach ({err})") from None
    return setup


def _check_study(path: Path, v: dict[str, Any], file_duration: float,
                 duration: float | None) -> None:
    """study.yaml's cross-checks: every dt a whole number of steps of the horizon, the burn-in
    shorter than it, the calibration's lists as long as its parameters and start in bounds."""
    horizon = file_duration if duration is None else duration
    of = "" if duration is None else ", set by --duration"
    st, cal = v["study"], v["calibration"]
    for dt in st["dt"]:
        steps = horizon / dt
        if abs(steps - round(steps)) > 1e-9 * max(1.0, steps) or round(steps) > MAX_STEPS:
            raise ParamsError(f"{path}: key 'study.dt': got {_short(st['dt'])}; expected time "
                              f"steps that divide the horizon ({horizon} s{of}) into at most "
                              f"{MAX_STEPS} whole steps (not {dt})")
        if st["burn_in"] + dt > horizon + 1e-12:
            raise ParamsError(f"{path}: key 'study.burn_in': got {st['burn_in']}; expected less "
                              f"than the horizon ({horizon} s{of}) by at least one step of dt = "
                              f"{dt}")
    k = len(cal["parameters"])
    for key in ("start", "lower", "upper"):
        if len(cal[key]) != k:
            raise ParamsError(f"{path}: key 'calibration.{key}': got {_short(cal[key])}; "
                              f"expected {k} numbers, one per parameter "
                              f"({', '.join(cal['parameters'])})")
    for name, lo, x0, hi in zip(cal["parameters"], cal["lower"], cal["start"], cal["upper"],
                                strict=True):
        if not lo < x0 < hi:
            raise ParamsError(f"{path}: key 'calibration.start': got {_short(cal['start'])}; "
                              f"expected each start strictly between its bounds ({name}: "
                              f"{lo} < {x0} < {hi})")


@dataclass(frozen=True)
class Point:
    """One grid point of the study: the four unstated parameters of a set-up."""

    r_sd: float
    q_sd: float
    guess_omega_sd: float
    dt: float

    @property
    def name(self) -> str:
        """A short stable name, e.g. 'r0.005-q0.001-g1-dt0.01'."""
        return (f"r{self.r_sd:g}-q{self.q_sd:g}-g{self.guess_omega_sd:g}-dt{self.dt:g}")

    def as_dict(self) -> dict[str, float]:
        return {"r_sd": self.r_sd, "q_sd": self.q_sd, "guess_omega_sd": self.guess_omega_sd,
                "dt": self.dt}


def default_point(setup: Setup) -> Point:
    """The point of noise.yaml and scenario.yaml (R, Q's velocity block, the velocities' guess
    spread as their root-mean-square diagonal values)."""
    n = setup.noise
    return Point(_rms(np.sqrt(np.diag(n.R))), _rms(np.sqrt(np.diag(n.Q)[2:])),
                 _rms(n.guess_sigma[2:]), float(setup.dt))


def _rms(x: np.ndarray) -> float:
    """sqrt(mean(x^2)) of x (k,) >= 0, scaled by its largest value so that no square
    overflows (a spread of 1e200 is valid input: the filter, not this, reports it)."""
    x = np.abs(np.asarray(x, dtype=float))
    top = float(x.max())
    return top * float(np.sqrt(np.mean((x / top) ** 2))) if 0.0 < top < np.inf else top


def study_points(setup: Setup) -> list[Point]:
    """The study's grid points in a stable order, each once.

    'maps': R sd x Q sd and R sd x guess spread at the default of the rest, and the dt scan at
    the default point; 'full': every combination of the four lists.
    """
    st = setup.study["study"]
    d = default_point(setup)
    if st["grid"] == "full":
        pts = [Point(r, q, g, dt) for dt in st["dt"] for r in st["r_sd"] for q in st["q_sd"]
               for g in st["guess_omega_sd"]]
    else:
        pts = ([Point(r, q, d.guess_omega_sd, d.dt) for r in st["r_sd"] for q in st["q_sd"]]
               + [Point(r, d.q_sd, g, d.dt) for r in st["r_sd"] for g in st["guess_omega_sd"]]
               + [Point(d.r_sd, d.q_sd, d.guess_omega_sd, dt) for dt in st["dt"]])
    return list(dict.fromkeys(pts))


def variant(setup: Setup, *, r_sd: float | None = None, q_sd: float | None = None,
            guess_omega_sd: float | None = None, dt: float | None = None) -> Setup:
    """``setup`` with other noise levels (``calibration.noise_variant``) and time step.

    A new dt rebuilds every scenario on it (same horizon); None keeps a parameter.
    """
    noise = noise_variant(setup.noise, r_sd=r_sd, q_sd=q_sd, guess_omega_sd=guess_omega_sd)
    new_dt = setup.dt if dt is None else float(dt)
    if dt is not None:
        check_duration(setup.duration, new_dt, "variant: dt")
    return dataclasses.replace(setup, noise=noise, dt=new_dt, _built={})


def check_duration(duration: Any, dt: float, where: str) -> float:
    """``duration`` as a float if it is a finite positive whole number of steps of ``dt``, at
    most MAX_STEPS of them; else ParamsError naming ``where`` (a file and key, or an option)."""
    number = isinstance(duration, int | float | np.integer | np.floating)
    value = float(duration) if number and not isinstance(duration, bool) else float("nan")
    if not (np.isfinite(value) and value > 0):
        raise ParamsError(f"{where}: got {_short(duration)}; expected a positive finite number "
                          "in s")
    steps = value / dt
    if not steps <= MAX_STEPS:
        raise ParamsError(f"{where}: got {_short(duration)}; expected at most {MAX_STEPS} time "
                          f"steps of dt = {dt} s ({MAX_STEPS * dt:g} s)")
    if abs(steps - round(steps)) > 1e-9 * max(1.0, steps) or round(steps) < 1:
        raise ParamsError(f"{where}: got {_short(duration)}; expected a whole number of time "
                          f"steps of dt = {dt} s")
    return value


def check_run(setup: Setup, *, scenario: str, method: str, ensemble_size: Any, seed: Any,
              duration: Any = None, where: str = "notebook parameters") -> None:
    """Validate one run's parameters (as a notebook or the command line gives them) before
    anything is simulated; raises ParamsError with one line naming ``where`` and the key."""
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
    need = memory_needed(int(ensemble_size), steps, obs=setup.noise.H.shape[0],
                         keep_ensembles=True)
    _too_big(sum(need.values()), available_memory(), f"a single run of {ensemble_size} "
             f"members over {steps} steps, keeping every ensemble", f"{where}: key "
             "'ensemble_size'", ensemble_size)


def write_quick_copy(source: str | Path, folder: str | Path) -> Path:
    """Copy the params folder ``source`` to ``folder`` with a few dozen members (20 and 30)
    and a handful of seeds, a 2 x 2 study and a short calibration: the whole pipeline in
    seconds, for the tests and `bench --quick`.
    Returns ``folder``."""
    import shutil

    folder = Path(folder)
    shutil.copytree(source, folder)
    runs = yaml.safe_load((folder / "runs.yaml").read_text())
    for section, key, value in (("table1", "ensemble_sizes", [20, 30]),
                                ("monte_carlo", "seeds", 5),
                                ("monte_carlo", "timing_repeats", 2),
                                ("monte_carlo", "timing_best_of", 1),
                                ("sweep", "ensemble_sizes", [20, 30]),
                                ("sweep", "seeds", 3),
                                ("sweep", "timing_repeats", 2)):
        runs[section][key]["value"] = value
    (folder / "runs.yaml").write_text(yaml.safe_dump(runs, sort_keys=False))
    study = yaml.safe_load((folder / "study.yaml").read_text())
    for section, key, value in (("study", "ensemble_sizes", [20, 30]),
                                ("study", "seeds", 5),
                                ("study", "burn_in", 0.2),
                                ("study", "r_sd", [0.002, 0.01]),
                                ("study", "q_sd", [0.0003, 0.003]),
                                ("study", "guess_omega_sd", [1.0]),
                                ("study", "dt", [0.01]),
                                ("calibration", "ensemble_size", 20),
                                ("calibration", "seeds", 5),
                                ("calibration", "max_evaluations", 6),
                                ("references", "ensemble_size", 20),
                                ("references", "seeds", 5),
                                ("references", "pf_particles", [30, 100]),
                                ("references", "pf_seeds", 3)):
        study[section][key]["value"] = value
    (folder / "study.yaml").write_text(yaml.safe_dump(study, sort_keys=False))
    return folder
