"""How the library's pure-arithmetic maths becomes callable from the kernels, and the kernels'
one-signature compilation.

``register_jitable`` applied to the very function objects of armlib.arm, armlib.algebra,
armlib.analysis and armlib.chain (those modules do not import numba): inside a kernel, a call to
e.g. ``armlib.arm.rk4_arm_scalar`` compiles that function, inlined, for the kernel's scalar
arguments. armlib.algebra's two primitives, ``matmul`` and ``matvec`` (one einsum each in
numpy), are overloaded here by loops over one ensemble's 2-D arrays. armlib.chain's
link-first functions (``LINK_FORMS``) compile for one member's (n,) arrays, not inlined (they
loop over links).
"""

from __future__ import annotations

import threading

import numpy as np
from numba.extending import overload, register_jitable

from armlib import algebra, analysis, arm, chain
from armlib.compiled import _cache  # noqa: F401  (the maths-aware cache locator)
from armlib.compiled.linalg import JACOBI_MAX, contiguous

__all__ = ["compiled"]

for _fn in (arm.accelerations, arm.arm_derivative, arm.rk4_arm_scalar, analysis.innovation_floor,
            analysis.innovation_singular, analysis.innovation_shift, algebra.innovation,
            algebra.analysed_mean, algebra.enkf_gain, algebra.sr_whitened, algebra.shrink_weight,
            algebra.sr_weights):
    register_jitable(inline="always", error_model="numpy")(_fn)
for _fn in chain.LINK_FORMS:
    register_jitable(error_model="numpy")(_fn)


@overload(algebra.matmul, inline="always")
def _matmul(a, b):
    """armlib.algebra.matmul in a kernel, for one ensemble's 2-D arrays: loops summing in
    order of q where the inner size (algebra's m) is at most JACOBI_MAX, BLAS's dgemm
    (np.dot) above it (at m = 16 a product m x m by m x m took 0.96 us as loops, 0.38 us by
    BLAS; at m = 40 14.5 us and 2.9 us; at m = 9 0.2 us both)."""
    def impl(a, b):
        rows, inner, cols = a.shape[0], b.shape[0], b.shape[1]
        if inner > JACOBI_MAX:
            return np.dot(contiguous(a), contiguous(b))
        out = np.empty((rows, cols))
        for r in range(rows):
            for j in range(cols):
                acc = 0.0
                for q in range(inner):
                    acc += a[r, q] * b[q, j]
                out[r, j] = acc
        return out
    return impl


@overload(algebra.matvec, inline="always")
def _matvec(a, x):
    """armlib.algebra.matvec in a kernel: a loop summing in order of q."""
    def impl(a, x):
        rows, inner = a.shape[0], x.shape[0]
        out = np.empty(rows)
        for r in range(rows):
            acc = 0.0
            for q in range(inner):
                acc += a[r, q] * x[q]
            out[r] = acc
        return out
    return impl

_READY: set = set()
_LOCK = threading.Lock()


def compiled(dispatcher, signature):
    """The dispatcher compiled (or loaded from the cache) for its one signature, on first use.

    Later calls with other types raise instead of compiling again. Thread-safe: two threads
    that need a kernel for the first time at once both get it compiled (not one of them a
    dispatcher whose compilation the other has just disabled).
    """
    if dispatcher not in _READY:
        with _LOCK:
            if dispatcher not in _READY:
                dispatcher.compile(signature)  # a no-op if compiled for it already (a callee)
                dispatcher.disable_compile()
                _READY.add(dispatcher)
    return dispatcher
