"""sin and cos for the compiled RK4: fdlibm's kernels, which vectorize, and libm's fallback.

fdlibm's kernels (|y| <= pi/4, < 1 ulp) after a two-constant Cody-Waite reduction by pi/2
(exact enough for |x| < TRIG_LIMIT: an absolute error below 1e-21 there). Unlike libm's calls
they vectorize: the RK4 runs 4 members per instruction, ~4x faster. Beyond TRIG_LIMIT (and for
NaN) ``sincos_poly`` returns NaN, and the caller steps those members again with ``sincos_libm``.
Both are ``arm.SinCos``: theta -> (sin theta, cos theta), on scalars.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from armlib.compiled import _cache  # noqa: F401  (the maths-aware cache locator)

__all__ = ["TRIG_LIMIT", "sincos_libm", "sincos_poly"]

_S1, _S2 = -1.66666666666666324348e-01, 8.33333333332248946124e-03
_S3, _S4 = -1.98412698298579493134e-04, 2.75573137070700676789e-06
_S5, _S6 = -2.50507602534068634195e-08, 1.58969099521155010221e-10
_C1, _C2 = 4.16666666666666019037e-02, -1.38888888888741095749e-03
_C3, _C4 = 2.48015872894767294178e-05, -2.75573143513906633035e-07
_C5, _C6 = 2.08757232129817482790e-09, -1.13596475577881948265e-11
_INVPIO2 = 6.36619772367581382433e-01  # 2 / pi
_PIO2_1, _PIO2_1T = 1.57079632673412561417e00, 6.07710050650619224932e-11  # pi / 2, 33 + 53 bits
#: Beyond this |angle| (rad) sincos_poly gives NaN (its reduction would lose accuracy).
TRIG_LIMIT = 1e5


@njit(cache=True, inline="always", error_model="numpy")
def sincos_poly(x: float) -> tuple[float, float]:
    """(sin x, cos x) by fdlibm's polynomials, < 1 ulp; (NaN, NaN) unless |x| <= TRIG_LIMIT."""
    k = np.rint(x * _INVPIO2)
    y = (x - k * _PIO2_1) - k * _PIO2_1T
    z = y * y
    s = y + y * z * (_S1 + z * (_S2 + z * (_S3 + z * (_S4 + z * (_S5 + z * _S6)))))
    hz = 0.5 * z
    w = 1.0 - hz
    c = w + (((1.0 - w) - hz) + z * z * (_C1 + z * (_C2 + z * (_C3 + z * (_C4 + z * (
        _C5 + z * _C6))))))
    q = k - 4.0 * np.floor(k * 0.25)  # the quadrant, 0 .. 3
    odd = (q == 1.0) | (q == 3.0)
    sn = c if odd else s
    cs = s if odd else c
    sn = -sn if q >= 2.0 else sn
    cs = -cs if (q == 1.0) | (q == 2.0) else cs
    inside = abs(x) <= TRIG_LIMIT
    return (sn if inside else np.nan), (cs if inside else np.nan)


@njit(cache=True, inline="always", error_model="numpy")
def sincos_libm(x: float) -> tuple[float, float]:
    """(sin x, cos x) by libm, for any x."""
    return math.sin(x), math.cos(x)
