"""The schema of ``params/``: each leaf's check and unit, and the walk that validates the files.

Each leaf of ``arm.yaml``, ``scenario.yaml``, ``noise.yaml``, ``runs.yaml`` and ``study.yaml`` is
a mapping ``{value: ..., unit: ..., source: ...}``: the value must pass its check, the unit must
be exactly the schema's, the source must say where the number comes from ("paper ..." or
"assumed: why"). ``read_files(folder)`` checks every leaf of every file and builds the set-up
table (every parameter, with "paper" or "assumed"); the cross-checks between leaves
(``check_arms``, ``check_noise``, ``check_horizon``, ``check_timing``, ``check_study``) and
``check_duration`` follow. Every bad input raises ``ParamsError`` with one line naming the
file, the key, the value and what was expected.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from armlib.calibration import PARAMETERS
from armlib.methods import ENSEMBLE_METHODS, METHODS
from armlib.pipeline.yamlread import ReadError, read_yaml

__all__ = ["ARM_LISTS", "MAX_LINKS", "MAX_STEPS", "MAX_TARGETS", "N_STATE", "SCENARIOS",
           "LOOP_SOURCES", "SCHEMA", "Leaf", "ParamsError", "check_arms", "check_closed_loop",
           "check_duration", "check_horizon",
           "check_leaf", "check_noise", "check_study", "check_timing", "hashable", "links",
           "read_files", "read_paper", "short"]

SCENARIOS = ("free", "reach")
#: The state's size: theta1, theta2, omega1, omega2.
N_STATE = 4
#: Longest horizon, in time steps of dt (the reach's inverse dynamics alone take ~1 kB a step).
MAX_STEPS = 10**6


class ParamsError(ValueError):
    """A bad parameter file: the message is one line naming file, key, value and expectation."""


# ----------------------------------------------------------------------------- value checks
Check = Callable[[Any], Any]  # returns the converted value, or raises _Bad(expected)


class _Bad(Exception):
    pass


def _number(x: Any) -> float:
    if isinstance(x, bool) or not isinstance(x, int | float) or not np.isfinite(x):
        raise _Bad("a finite number")
    return float(x)


def positive(x: Any) -> float:
    """``x`` as a float if it is a finite number > 0."""
    v = _number(x)
    if v <= 0:
        raise _Bad("a positive number")
    return v


def nonnegative(x: Any) -> float:
    """``x`` as a float if it is a finite number >= 0."""
    v = _number(x)
    if v < 0:
        raise _Bad("a non-negative number")
    return v


def nonzero(x: Any) -> float:
    """``x`` as a float if it is a finite number other than 0."""
    v = _number(x)
    if v == 0:
        raise _Bad("a nonzero number")
    return v


def integer(low: int) -> Check:
    """A check of an integer >= ``low`` (not a bool, not a float)."""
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
    """A check of a non-empty list (of ``length`` items, or at most ``most``), each item
    passing ``elem`` (``what`` names the items in the message), each once if ``unique``."""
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
            raise _Bad(f"a list of {n}{what}, each once (repeated: {short(_repeated(out)[0])})")
        return out
    return check


def choices(options: tuple[str, ...]) -> Check:
    """A check of a non-empty list of names from ``options``, each once."""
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
    """A check of one name from ``options``."""
    def check(x: Any) -> str:
        if x not in options:
            raise _Bad(f"one of {', '.join(options)}")
        return x
    return check


def name(x: Any) -> str:
    """A non-empty one-line text (what it must name is checked against another file)."""
    if not isinstance(x, str) or not x.strip() or not x.isprintable():
        raise _Bad("a name (a non-empty one-line text)")
    return x


def matrix(psd: bool = False, spd: bool = False, square: bool = True) -> Check:
    """A check of a matrix (a list of equal-length lists of finite numbers), returned as a
    (rows, cols) array; square if ``square``, symmetric positive (semi)definite if ``spd``
    (``psd``)."""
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
#: Most links an arm of arm.yaml may have: the range checked against pinocchio (2 to 20).
MAX_LINKS = 20


def links(elem: Check, what: str) -> Check:
    """A check of per-link values: a list of 1 to MAX_LINKS ``what``, each passing ``elem``."""
    return vector(None, elem, f"positive {what} (one per link)", most=MAX_LINKS)


def at_least_one(x: Any) -> float:
    """A check of a finite number >= 1 (an inflation factor)."""
    v = _number(x)
    if not v >= 1.0:
        raise _Bad("a number >= 1")
    return v


def fraction(x: Any) -> float:
    """A check of a number strictly between 0 and 1."""
    v = _number(x)
    if not 0.0 < v < 1.0:
        raise _Bad("a number between 0 and 1")
    return v


def link_count(x: Any) -> int:
    """A check of a number of links, 1 to MAX_LINKS."""
    v = integer(1)(x)
    if v > MAX_LINKS:
        raise _Bad(f"an integer from 1 to {MAX_LINKS}")
    return v


TARGETS = vector(None, vector(2), "hand displacements [dx, dy]", most=MAX_TARGETS)
SIZES = vector(None, integer(2), "integers >= 2", unique=True)
LEVELS = vector(None, positive, "positive numbers", unique=True)
VALUES = vector(None, _number, "numbers", unique=True)
BOUNDS = vector(None, nonzero, "nonzero numbers", most=len(PARAMETERS))
FIT_UNIT = "rad, rad/s per step, rad/s"
#: The closed loop's velocity sources: the plant's own velocity, a finite difference of the
#: measured angles, or an online estimator of the registry (armlib.control)
LOOP_SOURCES = ("truth", "finite_difference", *METHODS)
SCHEMA: dict[str, dict[str, Any]] = {
    "arm.yaml": {
        "paper": {"m": Leaf(links(positive, "masses"), "kg"),
                  "L": Leaf(links(positive, "lengths"), "m"),
                  "Lg": Leaf(links(positive, "lengths"), "m"),
                  "I": Leaf(links(positive, "inertias"), "kg m^2"),
                  "B": Leaf(matrix(psd=True), "N m s/rad")},
        "human": {"body_mass": Leaf(positive, "kg"), "height": Leaf(positive, "m"),
                  "mass_fraction": Leaf(links(positive, "fractions"), "1"),
                  "length_fraction": Leaf(links(positive, "fractions"), "1"),
                  "com_fraction": Leaf(links(positive, "fractions"), "1"),
                  "gyration_fraction": Leaf(links(positive, "fractions"), "1"),
                  "B": Leaf(matrix(psd=True), "N m s/rad")},
        "chain": {"total_mass": Leaf(positive, "kg"), "total_length": Leaf(positive, "m"),
                  "viscosity": Leaf(nonnegative, "N m s/rad")},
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
        "limits": {"memory": Leaf(positive, "GiB")},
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
            "omega0_1": Leaf(VALUES, "rad/s"),
            "omega0_2": Leaf(VALUES, "rad/s"),
            "theta0_1": Leaf(VALUES, "rad"),
            "theta0_2": Leaf(VALUES, "rad"),
        },
        "calibration": {
            "parameters": Leaf(choices(PARAMETERS), "1"),
            "start": Leaf(BOUNDS, FIT_UNIT),
            "lower": Leaf(BOUNDS, FIT_UNIT),
            "upper": Leaf(BOUNDS, FIT_UNIT),
            "targets": Leaf(name, "1"),  # a cell of paper.yaml's table1 (check_study)
            "method": Leaf(one_of(ENSEMBLE_METHODS), "1"),
            "ensemble_size": Leaf(integer(2), "members"),
            "seeds": Leaf(integer(2), "runs"),
            "max_evaluations": Leaf(integer(3), "runs"),
        },
        "dof": {
            "links": Leaf(vector(None, link_count, f"numbers of links (1 to {MAX_LINKS})",
                                 unique=True), "links"),
            "ensemble_sizes": Leaf(SIZES, "members"),
            "methods": Leaf(choices(ENSEMBLE_METHODS), "1"),
            "reference": Leaf(one_of(("ekf", "ukf")), "1"),
            "seeds": Leaf(vector(None, integer(2), "integers >= 2"), "runs"),
            "tuning_seeds": Leaf(vector(None, integer(1), "integers >= 1"), "runs"),
            "inflation": Leaf(vector(None, at_least_one, "inflation factors >= 1", unique=True),
                              "1"),
            "duration": Leaf(positive, "s"),
            "burn_in": Leaf(positive, "s"),
            "divergence": Leaf(positive, "rad/s"),
            "within": Leaf(fraction, "1"),
        },
        "references": {
            "methods": Leaf(choices(("ekf", "ukf", "baseline")), "1"),
            "ensemble_size": Leaf(integer(2), "members"),
            "seeds": Leaf(integer(2), "runs"),
            "pf_particles": Leaf(SIZES, "particles"),
            "pf_seeds": Leaf(integer(2), "runs"),
        },
        "closed_loop": {
            "kp": Leaf(vector(2, positive, "positive numbers (one per joint)"), "1/s^2"),
            "kd": Leaf(vector(2, positive, "positive numbers (one per joint)"), "1/s"),
            "estimators": Leaf(choices(LOOP_SOURCES), "1"),
            "ensemble_sizes": Leaf(SIZES, "members"),
            "seeds": Leaf(integer(2), "runs"),
            "duration": Leaf(positive, "s"),
            "model_error": Leaf(positive, "1"),
            "kd_low": Leaf(positive, "1/s"),
            "kd_high": Leaf(positive, "1/s"),
            "kd_iterations": Leaf(integer(1), "1"),
            "kd_seeds": Leaf(integer(1), "runs"),
            "kd_duration": Leaf(positive, "s"),
            "bound": Leaf(positive, "rad"),
        },
    },
}


def _read(folder: Path, name: str) -> Any:
    try:
        return read_yaml(folder / name)
    except ReadError as err:
        raise ParamsError(str(err)) from None


def short(v: Any) -> str:
    """``repr(v)``, cut to 60 characters: a value as a one-line message shows it."""
    s = repr(v)
    return s if len(s) <= 60 else s[:57] + "..."


def _text(v: Any) -> str:
    """A name as written, or its repr if it is not a printable one-line text."""
    return v if isinstance(v, str) and v.isprintable() else short(v)


def _walk(path: Path, schema: dict, data: Any, prefix: str, out: dict, table: list) -> None:
    if not isinstance(data, dict):
        where = f"key '{prefix[:-1]}'" if prefix else "top level"
        raise ParamsError(f"{path}: {where}: got {short(data)}; expected a mapping of keys")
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
            raise ParamsError(f"{path}: key '{name}': got {short(leaf)}; expected a mapping "
                              "with exactly value, unit and source")
        if leaf["unit"] != spec.unit:
            raise ParamsError(f"{path}: key '{name}.unit': got {short(leaf['unit'])}; "
                              f"expected {spec.unit!r}")
        source = leaf["source"]
        if not isinstance(source, str) or not source.strip():
            raise ParamsError(f"{path}: key '{name}.source': got {short(source)}; expected a "
                              "non-empty text such as 'paper eq. N' or 'assumed: why'")
        out[key] = check_leaf(str(path), name, leaf["value"], spec)
        origin = "paper" if source.lower().startswith("paper") else "assumed"
        table.append({"file": path.name, "key": name, "value": short(leaf["value"]),
                      "unit": spec.unit, "origin": origin, "source": source})


def check_leaf(where: str, key: str, value: Any, leaf: Leaf) -> Any:
    """``value`` converted by ``leaf``'s check, or ParamsError in one line naming ``where`` (a
    file, or e.g. "explorer controls"), the key, the value and what was expected in the leaf's
    unit."""
    try:
        return leaf.check(value)
    except _Bad as bad:
        unit = "" if leaf.unit == "1" else f" in {leaf.unit}"
        raise ParamsError(f"{where}: key '{key}': got {short(value)}; expected {bad}{unit}"
                          ) from None


def hashable(schema: dict[str, Any], values: dict[str, Any]) -> dict[str, Any]:
    """The validated ``values`` of a file (``schema``: its part of SCHEMA) with their units, as
    plain JSON data (arrays as nested lists)."""
    out = {}
    for key, spec in schema.items():
        if isinstance(spec, dict):
            out[key] = hashable(spec, values[key])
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


def read_files(folder: Path) -> tuple[dict[str, Any], dict[str, Any], list[dict[str, str]]]:
    """Read and check every leaf of every file of SCHEMA in ``folder``, in SCHEMA's order.

    Returns (raw, values, table): file -> its data as read; file -> its validated values
    (nested like the file, each leaf converted by its check: floats, ints, lists, arrays);
    the set-up table, one row per leaf (file, key, value, unit, origin, source).
    """
    raw: dict[str, Any] = {}
    values: dict[str, Any] = {}
    table: list[dict[str, str]] = []
    for name, schema in SCHEMA.items():
        raw[name] = _read(folder, name)
        values[name] = {}
        _walk(folder / name, schema, raw[name], "", values[name], table)
    return raw, values, table


def read_paper(folder: Path) -> tuple[dict[str, Any], dict[str, Any]]:
    """``paper.yaml`` of ``folder``: (its data as read, the same without its source texts, as
    hashed). It must hold the paper's Table 1 as a mapping of METHOD-N cells."""
    paper = _read(folder, "paper.yaml")
    if not isinstance(paper, dict) or not isinstance(paper.get("table1"), dict):
        raise ParamsError(f"{folder / 'paper.yaml'}: key 'table1': missing; expected the "
                          "paper's Table 1 as a mapping of METHOD-N cells")
    return paper, _without_sources(paper)


#: arm.yaml's arms: each one's per-link lists (the first names the number of links) and B.
ARM_LISTS = {"paper": ("m", "L", "Lg", "I"),
             "human": ("mass_fraction", "length_fraction", "com_fraction", "gyration_fraction")}


def check_arms(path: Path, arms: dict[str, Any]) -> None:
    """arm.yaml's cross-checks: each arm's lists one value per link, B links x links, Lg at
    most L, and the paper's arm two links (shoulder, elbow)."""
    for arm, lists in ARM_LISTS.items():
        values = arms[arm]
        n = len(values[lists[0]])
        for key in lists[1:]:
            if len(values[key]) != n:
                raise ParamsError(f"{path}: key '{arm}.{key}': got {len(values[key])} values; "
                                  f"expected one per link, {n} as {arm}.{lists[0]} has")
        if values["B"].shape != (n, n):
            rows, cols = values["B"].shape
            raise ParamsError(f"{path}: key '{arm}.B': got a {rows}x{cols} matrix; expected "
                              f"{n}x{n} (links x links)")
    paper = arms["paper"]
    if len(paper["m"]) != 2:
        raise ParamsError(f"{path}: key 'paper.m': got {len(paper['m'])} links; expected 2 "
                          "(the paper's shoulder and elbow)")
    for i, (lg, length) in enumerate(zip(paper["Lg"], paper["L"], strict=True)):
        if lg > length:
            raise ParamsError(f"{path}: key 'paper.Lg': got {lg} for link {i + 1}; expected at "
                              f"most its length L = {length} in m")
    human = arms["human"]
    for i, f in enumerate(human["com_fraction"]):
        if f > 1:
            raise ParamsError(f"{path}: key 'human.com_fraction': got {f} for link {i + 1}; "
                              "expected at most 1 (the centre of mass on the segment)")


def check_noise(path: Path, noise: dict[str, Any]) -> None:
    """noise.yaml's shapes: H (m, N_STATE), R (m, m) to fit H, Q (N_STATE, N_STATE)."""
    H, R, Q = noise["H"], noise["R"], noise["Q"]
    if H.shape[1] != N_STATE:
        raise ParamsError(f"{path}: key 'H': got a {H.shape[0]}x{H.shape[1]} matrix; expected "
                          f"m x {N_STATE} (the state is theta1, theta2, omega1, omega2)")
    if R.shape[0] != H.shape[0]:
        raise ParamsError(f"{path}: key 'R': got a {R.shape[0]}x{R.shape[0]} matrix; expected "
                          f"{H.shape[0]}x{H.shape[0]} to fit H")
    if Q.shape[0] != N_STATE:
        raise ParamsError(f"{path}: key 'Q': got a {Q.shape[0]}x{Q.shape[0]} matrix; expected "
                          f"{N_STATE}x{N_STATE}")


def check_horizon(path: Path, scenario: dict[str, Any], duration: float | None) -> None:
    """scenario.yaml's dt at most its duration, the duration (and the ``--duration`` override,
    if given) a whole number of steps of dt (``check_duration``)."""
    dt, file_duration = scenario["dt"], scenario["duration"]
    if dt > file_duration:
        raise ParamsError(f"{path}: key 'dt': got {dt}; expected at most the duration "
                          f"({file_duration} s)")
    check_duration(file_duration, dt, f"{path}: key 'duration'")
    if duration is not None:
        check_duration(duration, dt, "--duration")


def check_timing(path: Path, runs: dict[str, Any]) -> None:
    """runs.yaml's timed seeds: monte_carlo's and sweep's timing_repeats at most their seeds."""
    for name in ("monte_carlo", "sweep"):
        sect = runs[name]
        if sect["timing_repeats"] > sect["seeds"]:
            raise ParamsError(f"{path}: key '{name}.timing_repeats': got "
                              f"{sect['timing_repeats']}; expected at most {name}.seeds "
                              f"({sect['seeds']})")


def check_study(path: Path, v: dict[str, Any], file_duration: float,
                duration: float | None, paper: dict[str, Any]) -> None:
    """study.yaml's cross-checks: every dt a whole number of steps of the horizon, the burn-in
    shorter than it, the calibration's lists as long as its parameters and start in bounds,
    its targets a cell of the paper's Table 1 (``paper``: paper.yaml as read)."""
    horizon = file_duration if duration is None else duration
    of = "" if duration is None else ", set by --duration"
    st, cal = v["study"], v["calibration"]
    cells = sorted(paper["table1"])
    if cal["targets"] not in cells:
        raise ParamsError(f"{path}: key 'calibration.targets': got {short(cal['targets'])}; "
                          f"expected a cell of paper.yaml's table1 ({', '.join(cells)})")
    for dt in st["dt"]:
        steps = horizon / dt
        if abs(steps - round(steps)) > 1e-9 * max(1.0, steps) or round(steps) > MAX_STEPS:
            raise ParamsError(f"{path}: key 'study.dt': got {short(st['dt'])}; expected time "
                              f"steps that divide the horizon ({horizon} s{of}) into at most "
                              f"{MAX_STEPS} whole steps (not {dt})")
        if st["burn_in"] + dt > horizon + 1e-12:
            raise ParamsError(f"{path}: key 'study.burn_in': got {st['burn_in']}; expected less "
                              f"than the horizon ({horizon} s{of}) by at least one step of dt = "
                              f"{dt}")
    _check_dof(path, v["dof"], duration)
    k = len(cal["parameters"])
    for key in ("start", "lower", "upper"):
        if len(cal[key]) != k:
            raise ParamsError(f"{path}: key 'calibration.{key}': got {short(cal[key])}; "
                              f"expected {k} numbers, one per parameter "
                              f"({', '.join(cal['parameters'])})")
    for name, lo, x0, hi in zip(cal["parameters"], cal["lower"], cal["start"], cal["upper"],
                                strict=True):
        if not lo < x0 < hi:
            raise ParamsError(f"{path}: key 'calibration.start': got {short(cal['start'])}; "
                              f"expected each start strictly between its bounds ({name}: "
                              f"{lo} < {x0} < {hi})")
        if not (lo > 0) == (hi > 0):
            raise ParamsError(f"{path}: key 'calibration.lower': got {short(cal['lower'])}; "
                              f"expected bounds of one sign, the fit keeps each parameter's "
                              f"sign ({name}: {lo} and {hi})")


def _check_dof(path: Path, dof: dict[str, Any], duration: float | None) -> None:
    """The multi-DOF study's cross-checks: inflation 1 (none: the untuned filters) tried
    first, the burn-in shorter than the study's horizon (``duration``'s when it overrides)."""
    for key in ("seeds", "tuning_seeds"):
        if len(dof[key]) != len(dof["ensemble_sizes"]):
            raise ParamsError(f"{path}: key 'dof.{key}': got {short(dof[key])}; expected "
                              f"{len(dof['ensemble_sizes'])} counts, one per ensemble size "
                              f"({short(dof['ensemble_sizes'])})")
    if dof["inflation"][0] != 1.0:
        raise ParamsError(f"{path}: key 'dof.inflation': got {short(dof['inflation'])}; "
                          "expected 1.0 (no inflation: the paper's filters) first")
    horizon = dof["duration"] if duration is None else min(duration, dof["duration"])
    if dof["burn_in"] >= horizon:
        raise ParamsError(f"{path}: key 'dof.burn_in': got {dof['burn_in']}; expected less than "
                          f"the multi-DOF study's horizon ({horizon} s)")
    if not any(n < size for n in dof["links"] for size in dof["ensemble_sizes"]):
        raise ParamsError(f"{path}: key 'dof.ensemble_sizes': got "
                          f"{short(dof['ensemble_sizes'])}; expected a size above some number "
                          f"of links ({short(dof['links'])}): a point runs only where N > n")


def check_closed_loop(path: Path, loop: dict[str, Any], dt: float, file_duration: float
                      ) -> None:
    """study.yaml's closed-loop cross-checks: its horizon a whole number of steps of dt within
    scenario.yaml's duration (the reach's plan), the Kd bracket ordered, the bisection's
    horizon (whole steps) at most the loop's and its seeds the first of the loop's, the model
    error a factor other than 1."""
    check_duration(loop["duration"], dt, f"{path}: key 'closed_loop.duration'")
    if loop["duration"] > file_duration:
        raise ParamsError(f"{path}: key 'closed_loop.duration': got {loop['duration']}; expected "
                          f"at most scenario.yaml's duration ({file_duration} s): the loop "
                          "tracks the reach scenario's plan")
    if loop["kd_low"] >= loop["kd_high"]:
        raise ParamsError(f"{path}: key 'closed_loop.kd_high': got {loop['kd_high']}; expected "
                          f"more than kd_low ({loop['kd_low']} 1/s)")
    check_duration(loop["kd_duration"], dt, f"{path}: key 'closed_loop.kd_duration'")
    if loop["kd_duration"] > loop["duration"]:
        raise ParamsError(f"{path}: key 'closed_loop.kd_duration': got {loop['kd_duration']}; "
                          f"expected at most closed_loop.duration ({loop['duration']} s)")
    if loop["kd_seeds"] > loop["seeds"]:
        raise ParamsError(f"{path}: key 'closed_loop.kd_seeds': got {loop['kd_seeds']}; "
                          f"expected at most closed_loop.seeds ({loop['seeds']}): the "
                          "bisection runs on the loop's first seeds")
    if loop["model_error"] == 1.0:
        raise ParamsError(f"{path}: key 'closed_loop.model_error': got 1.0; expected a factor "
                          "other than 1 (1 is the nominal model, run anyway)")


def check_duration(duration: Any, dt: float, where: str) -> float:
    """``duration`` as a float if it is a finite positive whole number of steps of ``dt``, at
    most MAX_STEPS of them; else ParamsError naming ``where`` (a file and key, or an option)."""
    number = isinstance(duration, int | float | np.integer | np.floating)
    value = float(duration) if number and not isinstance(duration, bool) else float("nan")
    if not (np.isfinite(value) and value > 0):
        raise ParamsError(f"{where}: got {short(duration)}; expected a positive finite number "
                          "in s")
    steps = value / dt
    if not steps <= MAX_STEPS:
        raise ParamsError(f"{where}: got {short(duration)}; expected at most {MAX_STEPS} time "
                          f"steps of dt = {dt} s ({MAX_STEPS * dt:g} s)")
    if abs(steps - round(steps)) > 1e-9 * max(1.0, steps) or round(steps) < 1:
        raise ParamsError(f"{where}: got {short(duration)}; expected a whole number of time "
                          f"steps of dt = {dt} s")
    return value
