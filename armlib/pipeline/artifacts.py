"""What an execution leaves on disk: written atomically, installed whole, read back checked.

A finished folder (a run: the executed notebook, ``metrics.json``, ``trajectory.npz``,
``recording.rrd``; a Monte Carlo cell; the timing; the report) carries ``manifest.json``: the
inputs hash it was made from and every file's size and SHA-256. The pipeline trusts a folder
only if it matches its manifest, and the report reads results only through ``verified``.
"""

from __future__ import annotations

import datetime as _dt
import hashlib
import json
import os
import platform
import shutil
import tempfile
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np

from armlib.pipeline import atomic

__all__ = ["MANIFEST", "PACKAGES", "Corrupt", "check_manifest",
           "install", "load_run", "make_readable", "package_versions", "save_npz", "utc_now",
           "verified", "write_json", "write_manifest"]

MANIFEST = "manifest.json"

PACKAGES = ("armlib", "numpy", "scipy", "numba", "matplotlib", "papermill", "nbconvert",
            "rerun-sdk", "pyyaml")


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
    atomic.write_bytes(path, text.encode())


def save_npz(path: str | Path, **arrays: np.ndarray) -> None:
    """Save arrays to a compressed .npz, atomically."""
    atomic.write_with(path, lambda f: np.savez_compressed(f, **arrays))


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


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def make_readable(folder: Path) -> None:
    """Give ``folder`` and everything in it the modes the user's umask asks for (mkdtemp and
    mkstemp make 0700 and 0600)."""
    mask = _umask()
    os.chmod(folder, 0o777 & ~mask)
    for path in Path(folder).rglob("*"):
        os.chmod(path, (0o777 if path.is_dir() else 0o666) & ~mask)


def install(tmp: Path, final: Path) -> None:
    """Move a finished temporary folder onto ``final``, replacing an older one."""
    final.parent.mkdir(parents=True, exist_ok=True)
    old = None
    if final.exists():
        old = Path(tempfile.mkdtemp(prefix=f"old-{final.name}-", dir=tmp.parent))
        os.replace(final, old / final.name)
    os.replace(tmp, final)
    atomic.fsync_folder(final.parent)
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def write_manifest(folder: Path, inputs_hash: str) -> None:
    """Record every file of ``folder`` (size, SHA-256) and the inputs hash in manifest.json."""
    folder = Path(folder)
    files = {str(p.relative_to(folder)): {"size": p.stat().st_size, "sha256": _sha256(p)}
             for p in sorted(folder.rglob("*")) if p.is_file() and p.name != MANIFEST}
    write_json(folder / MANIFEST, {"inputs_hash": inputs_hash, "files": files})


class Corrupt(RuntimeError):
    """A result that does not match its manifest (missing, truncated or edited)."""


def _manifest(folder: Path) -> dict[str, Any]:
    data = json.loads((Path(folder) / MANIFEST).read_text())
    if not isinstance(data, dict) or not isinstance(data.get("files"), dict):
        raise ValueError("not a manifest")
    return data


def check_manifest(folder: Path, inputs_hash: str | None = None) -> str | None:
    """None if ``folder`` is complete and made from ``inputs_hash`` (any, if None); else why
    not, in a few words: "missing", "stale", or which file is missing, truncated or changed."""
    folder = Path(folder)
    if not (folder / MANIFEST).is_file():
        return "missing"
    try:
        data = _manifest(folder)
    except (OSError, ValueError):
        return f"{folder / MANIFEST} is unreadable"
    if inputs_hash is not None and data.get("inputs_hash") != inputs_hash:
        return "stale"
    for name, entry in data["files"].items():
        path = folder / name
        try:
            if not path.is_file():
                return f"{path} is missing"
            if path.stat().st_size != entry.get("size"):
                return f"{path} is truncated or grown"
            if _sha256(path) != entry.get("sha256"):
                return f"{path} was changed"
        except (OSError, TypeError, AttributeError):
            return f"{path} is unreadable"
    return None


def verified(folder: str | Path, name: str) -> Path:
    """``folder / name`` after checking it against the folder's manifest; raises Corrupt."""
    folder = Path(folder)
    try:
        entry = _manifest(folder)["files"][name]
        path = folder / name
        ok = path.stat().st_size == entry["size"] and _sha256(path) == entry["sha256"]
    except (OSError, ValueError, KeyError, TypeError) as err:
        raise Corrupt(f"{folder / name}: not a verified result ({err})") from None
    if not ok:
        raise Corrupt(f"{folder / name}: does not match {folder / MANIFEST}")
    return path


def load_run(folder: str | Path) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """A finished run's metrics (dict) and trajectory arrays, checked against its manifest.
    Raises Corrupt."""
    folder = Path(folder)
    metrics = json.loads(verified(folder, "metrics.json").read_text())
    with np.load(verified(folder, "trajectory.npz")) as data:
        arrays = {k: data[k] for k in data.files}
    return metrics, arrays
