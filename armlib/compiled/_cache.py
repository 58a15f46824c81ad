"""Numba's on-disk cache for armlib.compiled, invalidated when any of the maths' sources changes.

numba keys a cached kernel to its own source file only, but these kernels compile functions
of armlib.arm, armlib.algebra and armlib.analysis too: this locator stamps a kernel with every
one of those files (and of this package), so an edit to the maths recompiles them.
"""

from __future__ import annotations

import os
from pathlib import Path

from numba.core import caching

_PACKAGE = Path(__file__).resolve().parent
_SOURCES = (_PACKAGE.parent / "arm.py", _PACKAGE.parent / "algebra.py",
            _PACKAGE.parent / "analysis.py", *sorted(_PACKAGE.glob("*.py")))


class _Stamped:
    """A locator for this package's kernels, stamped with all of the maths' source files."""

    def get_source_stamp(self) -> tuple:
        """(mtime, size) of every source the kernels compile."""
        return tuple((st.st_mtime, st.st_size) for st in map(os.stat, _SOURCES))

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
