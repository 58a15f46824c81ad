"""The report's set-up and provenance: every parameter with its source, how the executions
ran, the git commit and lock hash, each run's parameter hash, and links to the executed
notebooks and recordings."""

from __future__ import annotations

import hashlib
import html
import json
import subprocess
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from armlib.pipeline.params import Setup
from armlib.pipeline.results import Records, SingleRun
from armlib.pipeline.tables import Raw, html_table

__all__ = ["execution_text", "git_commit", "links_table", "provenance_table", "setup_table",
           "sha256_file"]


def _whole(value: Any) -> Any:
    """A parameter's value for the set-up table: matrices row by row, nothing cut off."""
    if isinstance(value, list) and value and all(isinstance(r, list) for r in value):
        return Raw("<br>".join(html.escape(json.dumps(r)) for r in value))
    return json.dumps(value) if isinstance(value, list) else value


def _raw_value(setup: Setup, file: str, key: str) -> Any:
    node: Any = setup.raw.get(file, {})
    for part in key.split("."):
        node = node.get(part, {}) if isinstance(node, dict) else {}
    return node.get("value") if isinstance(node, dict) else None


def setup_table(setup: Setup) -> str:
    """Every parameter (matrices whole) with its unit, and whether it is the paper's or
    assumed."""
    rows = []
    for r in setup.table:
        value = _raw_value(setup, r["file"], r["key"])
        rows.append([r["file"], r["key"], _whole(value) if value is not None else r["value"],
                     r["unit"], r["origin"], r["source"]])
    return html_table(["file", "key", "value", "unit", "paper / assumed", "source"], rows)


def execution_text(execution: Mapping[str, Any], setup: Setup) -> str:
    """How this build ran its executions and timed the filter, from what the pipeline did."""
    mc = setup.monte_carlo_options
    side = execution.get("side_by_side")
    where = execution.get("where")
    if side is None:
        ran = "This report was run by hand: how the executions ran is not known here."
    else:
        ran = (f"The single runs and the Monte Carlo executions ran {where}; the timing "
               "execution ran after them, alone, going seed by seed through every cell.")
    return (f"<p>{html.escape(ran)} Each timed seed's filter was run {mc.timing_best_of} "
            f"times and the fastest kept; {mc.timing_repeats} seeds are timed per Table 1 "
            "cell. The times are CPU seconds of the filter alone, after its compiled kernels "
            "were loaded (no compilation is ever timed).</p>")


def sha256_file(path: str | Path) -> str:
    """SHA-256 of a file (hex)."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def git_commit(root: str | Path) -> str:
    """The checkout's commit, with '+uncommitted changes' if the tree is dirty."""
    try:
        commit = subprocess.run(["git", "-C", str(root), "rev-parse", "HEAD"], check=True,
                                capture_output=True, text=True).stdout.strip()
        dirty = subprocess.run(["git", "-C", str(root), "status", "--porcelain",
                                "--untracked-files=no"], check=True, capture_output=True,
                               text=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown (not a git checkout)"
    return commit + (" + uncommitted changes" if dirty else "")


def provenance_table(root: Path, runs: Records[SingleRun], versions: Mapping[str, str],
                     date: str) -> str:
    """Git commit, lock hash, date, package versions, and each run's parameter hash."""
    rows = [["git commit", git_commit(root)],
            ["environment.lock sha256", sha256_file(root / "environment.lock")],
            ["report date (UTC)", date]]
    rows += [[f"version of {k}", v] for k, v in versions.items()]
    rows += [[f"run {r.name}: params hash, date", f"{r.metrics['params_hash']}, "
              f"{r.metrics['date']}"] for r in sorted(runs, key=lambda r: r.name)]
    return html_table(["what", "value"], rows)


def links_table(runs: Records[SingleRun], rel: str = "runs", mc: Sequence[str] = (),
                dof: Sequence[str] = (), closed_loop: bool = False) -> str:
    """Links to each run's executed notebook and recording, and how to view it; with ``mc``
    (Monte Carlo folder names), also to the Monte Carlo and timing notebooks (mc/, timing/);
    with ``dof`` (the multi-DOF study's folders, e.g. 'n3'), to its notebooks and recordings;
    with ``closed_loop``, to the closed loop's (closedloop/)."""
    rows = []
    for n in sorted(r.name for r in runs):
        nb = Raw(f'<a href="{rel}/{n}/estimate.ipynb">estimate.ipynb</a>')
        rrd = Raw(f'<a href="{rel}/{n}/recording.rrd">recording.rrd</a>')
        rows.append([n, nb, rrd, f"make view RUN={n}"])
    for n in dof:
        rows.append([f"multi-DOF {n}", Raw(f'<a href="dof/{n}/dof.ipynb">dof.ipynb</a>'),
                     Raw(f'<a href="dof/{n}/recording.rrd">recording.rrd</a>'),
                     f"make view RUN=dof-{n}"])
    if closed_loop:
        rows.append(["closed loop", Raw('<a href="closedloop/closedloop.ipynb">'
                                        "closedloop.ipynb</a>"),
                     Raw('<a href="closedloop/recording.rrd">recording.rrd</a>'),
                     "make view RUN=closedloop"])
    for n in mc:
        rows.append([f"Monte Carlo {n}", Raw(f'<a href="mc/{n}/montecarlo.ipynb">'
                                             "montecarlo.ipynb</a>"), "—", "—"])
    if mc:
        rows.append(["timing (every cell)", Raw('<a href="timing/timing.ipynb">timing.ipynb</a>'),
                     "—", "—"])
    return html_table(["run", "executed notebook", "Rerun recording", "open in the viewer"], rows)
