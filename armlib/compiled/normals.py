"""A numpy Generator's standard normals drawn in compiled code: numpy's numbers, bit for bit.

numba's ``Generator.standard_normal`` is numpy's ziggurat (``whole_run`` draws with it), but
a Generator handed to a kernel costs ~10-20 us per call: numba reads the bit generator's ctypes
interface again each time (three ``ctypes.cast``). ``normal_draws(g)`` reads it once, so that
``normal_draws(g)(out)`` fills out with exactly what ``g.standard_normal(out=out)`` gives,
and advances g's state just as that does, at ~1 us a call and about half numpy's time per
normal (the online estimator draws a step's share of the noise with it).

``g`` is used through its state's address (the draw function holds g), without numpy's lock,
as in ``whole_run``: do not draw from one Generator in two threads at once.
"""

from __future__ import annotations

import ctypes
import functools
from collections.abc import Callable

import numpy as np
from numba import njit, types
from numba.core import cgutils
from numba.extending import intrinsic
from numba.np.random.distributions import random_standard_normal

from armlib.compiled.jit import compiled

__all__ = ["NORMALS_SIG", "draw_normals", "fill_normals", "generator_addresses",
           "normal_draws"]

_BIT_GENERATOR = types.NumPyRandomBitGeneratorType("bit_generator")


@intrinsic
def _bit_generator(typingctx, state, next_uint64, next_double):
    """numba's bit generator of a numpy BitGenerator, from its ctypes interface's addresses
    (the state, its next_uint64 and next_double functions): what numba's unboxing makes."""
    if not all(isinstance(a, types.Integer) and a.bitwidth == 64 for a in
               (state, next_uint64, next_double)):
        return None
    sig = _BIT_GENERATOR(state, next_uint64, next_double)

    def codegen(context, builder, signature, args):
        bitgen = cgutils.create_struct_proxy(_BIT_GENERATOR)(context, builder)  # zero-filled
        bitgen.state_address = args[0]
        bitgen.state = args[0]
        bitgen.fnptr_next_uint64 = args[1]
        bitgen.fnptr_next_double = args[2]
        return bitgen._getvalue()

    return sig, codegen


@njit(cache=True, inline="always", error_model="numpy")
def draw_normals(state, next_uint64, next_double, out, lo, hi):
    """out[lo:hi] <- the next hi - lo standard normals of the bit generator at these addresses
    (a numpy BitGenerator's ctypes interface: ``generator_addresses``), in order."""
    bitgen = _bit_generator(state, next_uint64, next_double)
    for i in range(lo, hi):
        out[i] = random_standard_normal(bitgen)


@njit(cache=True, nogil=True, error_model="numpy")
def fill_normals(state, next_uint64, next_double, out):
    """out (L,) <- L standard normals of the bit generator at these addresses, in order."""
    draw_normals(state, next_uint64, next_double, out, 0, out.shape[0])


# int64 addresses: a Python int is typed int64, so a call needs no conversion (found fast).
NORMALS_SIG = "void(int64, int64, int64, float64[:])"


def _address(fn) -> int:
    return ctypes.cast(fn, ctypes.c_void_p).value


def generator_addresses(g: np.random.Generator) -> tuple[int, int, int]:
    """(state, next_uint64, next_double): the addresses ``draw_normals`` draws g's normals
    with (valid while g lives)."""
    c = g.bit_generator.ctypes
    return c.state_address, _address(c.next_uint64), _address(c.next_double)


def normal_draws(g: np.random.Generator) -> Callable[[np.ndarray], None]:
    """``draw = normal_draws(g)``; ``draw(out)`` fills out (1-D float64, writeable) as
    ``g.standard_normal(out=out)`` fills it: the same numbers, g's state advanced the same.

    The kernel with g's addresses bound (a partial, which holds g as ``draw.generator``)."""
    draw = functools.partial(compiled(fill_normals, NORMALS_SIG), *generator_addresses(g))
    draw.generator = g  # the addresses point into g: keep it alive
    return draw


def prepare() -> None:
    """Compile (or load from the on-disk cache) the draws' kernel now."""
    compiled(fill_normals, NORMALS_SIG)
