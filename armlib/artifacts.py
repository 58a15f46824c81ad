"""What a run leaves on disk, written atomically, and read back by the report.

A run folder holds ``metrics.json`` (written last: its presence with the right inputs hash marks
the run complete), ``trajectory.npz``, ``recording.rrd`` and the executed notebook.
"""

from __future__ import annotations

import datetime as _dt
import json
import os
import platform
import tempfile
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["PACKAGES", "load_run", "package_versions", "save_npz", "utc_now", "write_json"]

PACKAGES = ("armlib", "numpy", "scipy", "numba", "matplotlib", "papermill", "nbconvert",
            "rerun-sdk", "pyyaml")


def _atomic(path: Path, write) -> None:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def _plain(x: Any) -> Any:
    if isinstance(x, dict):
        return {str(k): _plain(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_plain(v) for v in x]
    if isinstance(x, np.ndarray):
        return _plain(x.tolist())
    if isinstance(x, np.generic):
        return x.item()
    return x


def write_json(path: str | Path, data: dict[str, Any]) -> None:
    """Write ``data`` (numpy values allowed) as indented, key-sorted JSON, atomically."""
    text = json.dumps(_plain(data), indent=2, sort_keys=True, allow_nan=False) + "\n"
    _atomic(Path(path), lambda f: f.write(text.encode()))


def save_npz(path: str | Path, **arrays: np.ndarray) -> None:
    """Save arrays to a compressed .npz, atomically."""
    _atomic(Path(path), lambda f: np.savez_compressed(f, **arrays))


def package_versions() -> dict[str, str]:
    """Versions of Python and of the stack's packages."""
    out = {"python": platform.python_version()}
    for name in PACKAGES:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = "not installed"
    return out


def utc_now() -> str:
    """The current UTC time, ISO 8601, to the second."""
    return _dt.datetime.now(_dt.UTC).replace(microsecond=0).isoformat()


def load_run(folder: str | Path) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """A finished run's metrics (dict) and trajectory arrays. Raises FileNotFoundError."""
    folder = Path(folder)
    metrics = json.loads((folder / "metrics.json").read_text())
    with np.load(folder / "trajectory.npz") as data:
        arrays = {k: data[k] for k in data.files}
    return metrics, arrays
