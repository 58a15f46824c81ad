"""What an execution runs: the armlib modules a notebook imports, transitively, the
environment under them, and their hash.

A run is executed again when the code it executes changes, and only then: the inputs hash of a
notebook covers the notebook's own text, every ``armlib`` module reachable from its imports
(found by reading the sources with ``ast``, lazy imports inside functions included) and the
environment that computes its numbers: ``environment.lock``, every package pinned with its
hashes, from which ``make env`` builds ``.venv`` (a changed lock rebuilds ``.venv``, and so
every execution runs again under the new packages). So an edit of the HTML exporter or of the
report's tables changes the report's hash and no run's, and an edit of the README none.
"""

from __future__ import annotations

import ast
import functools
import hashlib
from collections.abc import Iterable
from pathlib import Path

from armlib.pipeline import paths

__all__ = ["code_hash", "environment_hash", "imported_modules", "module_closure"]


def _module_file(name: str, package: Path) -> Path | None:
    """The source file of module ``name`` ("armlib.x.y") under ``package``, or None."""
    parts = name.split(".")[1:]
    base = package.joinpath(*parts)
    for candidate in (base.with_suffix(".py"), base / "__init__.py"):
        if candidate.is_file():
            return candidate
    return None


def imported_modules(source: str, package: Path = paths.PACKAGE) -> set[str]:
    """Names of the armlib modules that Python ``source`` imports (any depth, any scope)."""
    return set(_imported(source, package))


@functools.lru_cache(maxsize=512)
def _imported(source: str, package: Path) -> frozenset[str]:
    """``imported_modules``, parsed once per text in a process (a build hashes the same
    library modules for every notebook)."""
    found = set()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            # `from armlib.x import y`: y is a module if it has a file, else a name in armlib.x
            names = [node.module] + [f"{node.module}.{a.name}" for a in node.names]
        else:
            continue
        for name in names:
            if name == "armlib" or name.startswith("armlib."):
                if _module_file(name, package) is not None:
                    found.add(name)
    return frozenset(found)


def module_closure(sources: Iterable[str], package: Path = paths.PACKAGE) -> list[Path]:
    """Every armlib source file reachable from ``sources`` (Python texts), packages' __init__
    files included, sorted."""
    todo = set().union(*(imported_modules(s, package) for s in sources))
    seen: set[str] = set()
    while todo:
        name = todo.pop()
        if name in seen:
            continue
        seen.add(name)
        parents = [".".join(name.split(".")[:i]) for i in range(1, name.count(".") + 1)]
        todo |= {p for p in parents if p not in seen}
        todo |= imported_modules(_module_file(name, package).read_text(), package) - seen
    return sorted(_module_file(n, package) for n in seen)


def environment_hash(lock: Path | None = None) -> str:
    """SHA-256 (hex) of the environment lock ``lock`` (None: ``paths.ENVIRONMENT_LOCK``): the
    packages, versions and wheel hashes ``.venv`` is built from. Raises OSError (naming the
    file) if it cannot be read."""
    path = paths.ENVIRONMENT_LOCK if lock is None else Path(lock)
    try:
        return hashlib.sha256(path.read_bytes()).hexdigest()
    except OSError as err:
        raise OSError(err.errno, f"cannot read the environment lock: {err.strerror or err}",
                      str(path)) from err


def code_hash(notebook_text: str, *, modules: Iterable[str] = (), data: Iterable[Path] = (),
              package: Path = paths.PACKAGE, lock: Path | None = None) -> str:
    """SHA-256 (hex) of a notebook's text, the armlib code it imports (plus ``modules``, names
    of modules the driver runs for it), the files under the ``data`` folders and the
    environment (``environment_hash(lock)``; None: the checkout's lock)."""
    extra = "\n".join(f"import {m}" for m in modules)
    h = hashlib.sha256(notebook_text.encode())
    h.update(f"environment {environment_hash(lock)}\n".encode())
    files = module_closure([notebook_text, extra], package)
    for folder in data:
        files += sorted(p for p in Path(folder).rglob("*") if p.is_file())
    for path in files:
        h.update(str(path.relative_to(package.parent)).encode())
        h.update(path.read_bytes())
    return h.hexdigest()
