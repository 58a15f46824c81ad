"""The arm's RK4 (armlib.arm.rk4_arm_scalar, compiled) over the rows (members) of a (rows, 4) array.

Blocks of BLOCK members are transposed into columns so that the loop over members vectorizes
with the polynomial sin and cos (trig.sincos_poly); a block with an angle beyond its range is
stepped again with libm's. Same arithmetic as numpy's ``armlib.arm.rk4_arm``, to ~1e-16.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from armlib import arm as maths
from armlib.arm import Arm
from armlib.compiled import threads
from armlib.compiled.jit import compiled
from armlib.compiled.trig import sincos_libm, sincos_poly

__all__ = ["BLOCK", "RK4_SIG", "arm_parameters", "rk4_arm", "rk4_rows"]

#: Members per block of the RK4 (transposed to columns so that the loop over members vectorizes).
BLOCK = 64


def arm_parameters(arm: Arm) -> np.ndarray:
    """The arm's constants as the kernels take them (7,): ``armlib.arm.arm_constants``."""
    return np.array(maths.arm_constants(arm), dtype=float)


_ARM_PARAMETERS: dict[Arm, np.ndarray] = {}


def cached_parameters(arm: Arm) -> np.ndarray:
    """arm_parameters(arm), computed once per arm (Arm is frozen); never modified."""
    prm = _ARM_PARAMETERS.get(arm)
    if prm is None:
        prm = _ARM_PARAMETERS.setdefault(arm, arm_parameters(arm))
    return prm


@njit(cache=True, inline="always", error_model="numpy")
def _rk4_block(ci, co, n_rows, dt, tau, prm, sincos):
    """co[:, l] = rk4_arm_scalar of the state ci[:, l] (columns), l < n_rows; returns how many
    results are NaN (a stage angle beyond sincos's range, or a NaN state)."""
    taus = ((tau[0, 0], tau[0, 1]), (tau[1, 0], tau[1, 1]), (tau[2, 0], tau[2, 1]))
    p = (prm[0], prm[1], prm[2], prm[3], prm[4], prm[5], prm[6])
    nan = 0
    for col in range(n_rows):
        y0, y1, y2, y3 = maths.rk4_arm_scalar((ci[0, col], ci[1, col], ci[2, col], ci[3, col]),
                                              dt, taus, p, sincos)
        co[0, col], co[1, col], co[2, col], co[3, col] = y0, y1, y2, y3
        nan += y2 != y2
    return nan


@njit(cache=True, nogil=True, error_model="numpy")
def rk4_rows(x, out, w, lo, hi, dt, tau, prm, add_w):
    """out[i] = rk4(x[i]) (+ w[i] if add_w) for lo <= i < hi; out may be x.

    x, out, w: (rows, 4); tau: (3, 2) stage torques; prm: (7,) arm_parameters.
    """
    ci, co = np.empty((4, BLOCK)), np.empty((4, BLOCK))
    for start in range(lo, hi, BLOCK):
        n_rows = min(BLOCK, hi - start)
        for r in range(n_rows):
            for j in range(4):
                ci[j, r] = x[start + r, j]
        if _rk4_block(ci, co, n_rows, dt, tau, prm, sincos_poly) != 0:
            _rk4_block(ci, co, n_rows, dt, tau, prm, sincos_libm)
        for r in range(n_rows):
            for j in range(4):
                out[start + r, j] = co[j, r] + w[start + r, j] if add_w else co[j, r]


# Every array of layout 'A': C-contiguous arrays and strided views both fit the one signature.
RK4_SIG = ("void(float64[:, :], float64[:, :], float64[:, :], int64, int64, float64, "
           "float64[:, :], float64[:], boolean)")
_ZERO_TAU = np.zeros((3, 2))


def rk4_arm(x: np.ndarray, arm: Arm, dt: float, tau: np.ndarray | None = None) -> np.ndarray:
    """One RK4 step of the arm for x (..., 4); tau (3, 2) at t, t + dt/2, t + dt, or None (0).

    ``armlib.arm.rk4_arm``, compiled (the same to ~1e-16), split over threads for many rows.
    Returns a new (..., 4) array.
    """
    x = np.asarray(x, dtype=float)
    if x.shape[-1:] != (4,):
        raise ValueError(f"the arm's state is (..., 4), got {x.shape}")
    tau = _ZERO_TAU if tau is None else np.array(tau, dtype=float)
    if tau.shape != (3, 2):
        raise ValueError(f"tau must be (3, 2) (the RK4 stage torques), got {tau.shape}")
    rows = x.reshape(-1, 4)
    rows = rows if rows.flags.writeable else rows.copy()
    out = np.empty(rows.shape)
    kernel, prm, dt = compiled(rk4_rows, RK4_SIG), cached_parameters(arm), float(dt)
    n_rows = rows.shape[0]
    threads.in_threads(lambda lo, hi: kernel(rows, out, out, lo, hi, dt, tau, prm, False),
                       threads.parts(n_rows, n_rows))
    return out.reshape(x.shape)
