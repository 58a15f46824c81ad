"""The memory a plan needs, estimated before anything runs, against the limit ``params/`` states.

The limit is runs.yaml's ``limits.memory`` (GiB): the machine is never asked (no
``/proc/meminfo``, no ``sysconf``), so the same ``params/`` gives the same answer on every
machine, busy or idle. ``memory_needed`` is the estimate of one execution; ``check_plan``
refuses a plan whose load, single runs or Monte Carlo cells would not fit, and ``check_single_run``
one run (as a notebook or the command line gives it), each with one line naming the key that
makes it big and the limit.
"""

from __future__ import annotations

import inspect
from pathlib import Path
from typing import Any

import numpy as np

from armlib.experiment import monte_carlo as _monte_carlo
from armlib.filters import NOISE_CHUNK
from armlib.pipeline.schema import N_STATE, ParamsError, short

__all__ = ["GIB", "LIMIT_KEY", "MC_BATCH_MEMBERS", "check_plan", "check_single_run",
           "limit_bytes", "memory_needed"]

GIB = 2**30
#: Where the limit is stated: runs.yaml's key, in GiB.
LIMIT_KEY = "limits.memory"
#: Members in all per Monte Carlo batch (armlib.experiment.monte_carlo's ``max_members``).
MC_BATCH_MEMBERS: int = inspect.signature(_monte_carlo).parameters["max_members"].default
_FLOAT = 8
#: Peak floats per time step while the reach's inverse dynamics are built (measured: ~105).
_REACH_FLOATS = 128
#: Bytes per seed per scenario of a Monte Carlo plan: the seed itself, its places in the job
#: parameters and their JSON text, its scores.
_SEED_BYTES = 256


def limit_bytes(gib: float) -> int:
    """The stated limit ``gib`` (GiB, > 0) in bytes."""
    return int(gib * GIB)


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


def _too_big(need: int, limit: float, what: str, where: str, value: Any) -> None:
    """ParamsError if ``need`` bytes exceed ``limit`` GiB: one line naming ``where`` (a file
    and key, or an option), its ``value``, what needs the memory and the limit's key."""
    if need > limit_bytes(limit):
        raise ParamsError(f"{where}: got {short(value)}; expected runs that fit in memory "
                          f"({what}: about {_size(need)}; the limit is {_size(limit_bytes(limit))}"
                          f", runs.yaml key '{LIMIT_KEY}')")


def check_single_run(ensemble_size: int, steps: int, *, obs: int, limit: float,
                     where: str) -> None:
    """A single run of ``ensemble_size`` members over ``steps`` steps with ``obs`` measured
    quantities, keeping every ensemble (the recording), within ``limit`` GiB; else
    ParamsError naming ``where`` (e.g. "notebook parameters: key 'ensemble_size'")."""
    need = memory_needed(int(ensemble_size), steps, obs=obs, keep_ensembles=True)
    _too_big(sum(need.values()), limit, f"a single run of {ensemble_size} members over {steps} "
             "steps, keeping every ensemble", where, ensemble_size)


def check_plan(folder: Path, values: dict[str, Any],
               cells: dict[tuple[str, int], dict[str, int]], duration: float | None,
               obs: int) -> None:
    """Refuse a plan whose load, single runs or Monte Carlo cells would not fit in the stated
    limit (``values["runs.yaml"]["limits"]["memory"]``, GiB), naming the key that makes it big:
    an ensemble size, a seed count or the duration.

    values: file -> validated values (``schema.read_files``); cells: (method, N) -> scenario ->
    seeds of each Monte Carlo execution; duration: the ``--duration`` override (s) or None;
    obs: the measured quantities (m, H's rows).
    """
    s, r = values["scenario.yaml"], values["runs.yaml"]
    limit = r["limits"]["memory"]
    runs_file, scen_file = folder / "runs.yaml", folder / "scenario.yaml"
    file_steps = round(s["duration"] / s["dt"])
    steps = file_steps if duration is None else round(duration / s["dt"])
    horizon = ((f"{scen_file}: key 'duration'", s["duration"]) if duration is None
               else ("--duration", duration))
    _too_big(file_steps * _REACH_FLOATS * _FLOAT, limit,
             f"building the reach scenario over {file_steps} steps",
             f"{scen_file}: key 'duration'", s["duration"])
    seeds = sum(sum(per.values()) for per in cells.values())
    key = "monte_carlo" if r["monte_carlo"]["seeds"] >= r["sweep"]["seeds"] else "sweep"
    _too_big(seeds * _SEED_BYTES, limit, f"the seed lists of {len(cells)} Monte Carlo "
             f"executions, {seeds} seeds in all", f"{runs_file}: key '{key}.seeds'",
             r[key]["seeds"])
    t1 = r["table1"]
    for size in t1["ensemble_sizes"]:
        need = memory_needed(size, steps, obs=obs, keep_ensembles=True)
        what = f"a single run of {size} members over {steps} steps, keeping every ensemble"
        where, value = (f"{runs_file}: key 'table1.ensemble_sizes'", size)
        if need["steps"] > need["members"]:
            where, value = horizon
        _too_big(sum(need.values()), limit, what, where, value)
    for (method, size), per in sorted(cells.items()):
        n_seeds = max(per.values())
        need = memory_needed(size, steps, seeds=n_seeds, obs=obs)
        table = method in t1["methods"] and size in t1["ensemble_sizes"]
        where, value = (f"{runs_file}: key '{'table1' if table else 'sweep'}.ensemble_sizes'",
                        size)
        if need["steps"] > need["members"]:
            where, value = horizon
        batch = min(n_seeds, max(1, MC_BATCH_MEMBERS // size))
        _too_big(sum(need.values()), limit, f"the Monte Carlo {method}-{size}, in batches of "
                 f"{batch} seed{'s' * (batch > 1)} over {steps} steps", where, value)
