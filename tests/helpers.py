"""Shared helpers of the tests: tiny params, running the real pipeline, an arm problem."""

import importlib.util
import shutil
import socket
import subprocess
import sys
from pathlib import Path

import numpy as np
import yaml

from armlib.experiment import generators
from armlib.pipeline import artifacts, params, plan
from armlib.scenario import first_guess, simulate

ROOT = Path(__file__).resolve().parents[1]
DURATION = 1.0  # s: 100 steps
STEPS = 100


def bench_module(name: str):
    """The module bench/<name>.py, imported by its path (the tests do not put the checkout on
    sys.path)."""
    spec = importlib.util.spec_from_file_location(f"bench_{name}", ROOT / "bench" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def tiny_params(folder: Path) -> Path:
    """A copy of params/ with a few dozen members and a handful of seeds: bench/quick.py's, as
    ``make bench`` runs it."""
    return bench_module("quick").write_quick_copy(ROOT / "params", folder)


def smallest_params(folder: Path) -> Path:
    """``tiny_params`` cut further where a test needs a build to start but not its size: two
    seeds per cell and the fewest evaluations of the calibration (the first execution of a
    fresh build)."""
    tiny_params(folder)
    for file, values in (("runs.yaml", (("monte_carlo", "seeds", 2),
                                        ("sweep", "seeds", 2))),
                         ("study.yaml", (("study", "seeds", 2),
                                         ("calibration", "seeds", 2),
                                         ("calibration", "max_evaluations", 3),
                                         ("references", "seeds", 2),
                                         ("references", "pf_seeds", 2)))):
        data = yaml.safe_load((folder / file).read_text())
        for section, key, value in values:
            data[section][key]["value"] = value
        (folder / file).write_text(yaml.safe_dump(data, sort_keys=False))
    return folder


def pipeline(params_dir: Path, out: Path, *extra: str, check: bool = True):
    proc = subprocess.run(
        [sys.executable, "-m", "armlib.pipeline", "report", "--params", str(params_dir),
         "--out", str(out), "--duration", str(DURATION), *extra],
        capture_output=True, text=True, cwd=ROOT, timeout=600)
    if check and proc.returncode != 0:
        raise AssertionError(f"pipeline failed ({proc.returncode}):\n{proc.stdout}\n{proc.stderr}")
    return proc


def copy_build(built: tuple, folder: Path) -> tuple[Path, Path]:
    """A copy of the session's build ``built`` (its params and reports folders) under
    ``folder``, for a test that damages or changes it: (params, reports). The copy is up to
    date as it is (the inputs hashes do not depend on where the params folder lies)."""
    params_dir, out, _ = built
    shutil.copytree(params_dir, folder / "params")
    shutil.copytree(out, folder / "reports", symlinks=True)
    return folder / "params", folder / "reports"


def copy_with_stale_runs(built: tuple, folder: Path) -> tuple[Path, Path, list, list]:
    """``copy_build`` with another seed for the single runs, so that its 8 single runs (and
    nothing else) are stale: (params, reports, every job, the stale jobs)."""
    params_dir, out = copy_build(built, folder)
    data = yaml.safe_load((params_dir / "runs.yaml").read_text())
    data["table1"]["seed"]["value"] = 2
    (params_dir / "runs.yaml").write_text(yaml.safe_dump(data, sort_keys=False))
    todo = plan.jobs(params.load(params_dir, duration=DURATION), DURATION)
    stale = [j for j in todo if artifacts.check_manifest(out / j.folder, j.inputs_hash)]
    assert len(stale) == 8 and all(j.folder.startswith("runs/") for j in stale)
    return params_dir, out, todo, stale


def free_port() -> int:
    """A TCP port on 127.0.0.1 that was free a moment ago."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def listening(port: int) -> bool:
    """Whether something accepts connections on 127.0.0.1:port."""
    with socket.socket() as s:
        s.settimeout(0.5)
        return s.connect_ex(("127.0.0.1", port)) == 0


def arm_problem(setup, scenario: str, n_members: int, seeds: list[int], duration: float):
    """(scenario, observations (B, T, m), first-guess ensembles (B, N, n), a function giving
    fresh filter Generators): the arm's assimilation problem for ``seeds``, as experiment runs
    it."""
    sc = setup.scenario(scenario, duration)
    pairs = [generators(s) for s in seeds]
    truth = simulate(sc, setup.noise, [p[0] for p in pairs])
    ens = np.stack([first_guess(truth.z[i, 0], setup.noise, n_members, p[1])
                    for i, p in enumerate(pairs)])
    return sc, truth.z[:, 1:], ens, lambda: [generators(s)[1] for s in seeds]


def blueprint_rows(path: Path) -> list[str]:
    """A Rerun recording's blueprint rows ("<entity> <row>"), with the row ids and the
    wall-clock log_time removed, sorted (independent of the order they were written in)."""
    import rerun as rr

    reader = rr.chunk.RrdReader(str(path))
    (store,) = reader.blueprints()
    rows = []
    for chunk in reader.stream(store=store):
        batch = chunk.to_record_batch()
        keep = [n for n in batch.schema.names if n not in ("rerun.controls.RowId", "log_time")]
        rows.append(f"{chunk.entity_path} {batch.select(keep).to_pylist()}")
    return sorted(rows)
