"""Numba's on-disk cache for armlib.compiled, invalidated when any of the maths' sources changes.

numba keys a cached kernel to its own source file only, but these kernels compile functions
of armlib.arm, armlib.algebra, armlib.analysis and armlib.chain too: this locator stamps a
kernel with every one of those files and of this package, so an edit to the maths recompiles
them (the whole run, ``whole_run.py``, steps a chain with armlib.chain's RK4). The n-link
kernels (``chain.py``) compile armlib.chain only: they are stamped with it, their own file and
the two that make them (``jit``, this one), and an edit to them recompiles nothing else.
"""

from __future__ import annotations

import os
from pathlib import Path

from numba.core import caching

_PACKAGE = Path(__file__).resolve().parent
_N_LINK = (_PACKAGE.parent / "chain.py", _PACKAGE / "chain.py", _PACKAGE / "jit.py",
           _PACKAGE / "_cache.py")
_TWO_LINK = (_PACKAGE.parent / "arm.py", _PACKAGE.parent / "algebra.py",
             _PACKAGE.parent / "analysis.py", _PACKAGE.parent / "chain.py",
             *(f for f in sorted(_PACKAGE.glob("*.py")) if f.name != "chain.py"))


def sources(py_file: str | Path) -> tuple[Path, ...]:
    """The source files a kernel defined in ``py_file`` (of this package) is stamped with."""
    return _N_LINK if Path(py_file).name == "chain.py" else _TWO_LINK


class _Stamped:
    """A locator for this package's kernels, stamped with all of the maths' source files."""

    def get_source_stamp(self) -> tuple:
        """(mtime, size) of every source the kernel compiles."""
        return tuple((st.st_mtime, st.st_size) for st in map(os.stat, sources(self._py_file)))

    @classmethod
    def from_function(cls, py_func, py_file):
        """Only for this package's kernels; others keep numba's locators."""
        if Path(py_file).resolve().parent != _PACKAGE:
            return None
        return super().from_function(py_func, py_file)


class MathsLocator(_Stamped, caching.InTreeCacheLocator):
    """The in-tree cache (``__pycache__``), the default."""


class MathsUserLocator(_Stamped, caching.UserProvidedCacheLocator):
    """The folder NUMBA_CACHE_DIR names, when it is set (numba's own rule)."""


for _locator in (MathsLocator, MathsUserLocator):  # the user's folder first, as numba does
    if _locator not in caching.CacheImpl._locator_classes:
        caching.CacheImpl._locator_classes.insert(0, _locator)
