"""Numba fast path of the filter step (issue 5): the arm's RK4 and both analyses, fused.

Same maths, same signatures and the same ``FilterError`` messages as the pure-numpy code in
``armlib.arm`` / ``armlib.scenario`` (RK4) and ``armlib.filters`` (analyses), which stays the
reference; ``tests/test_fast.py`` checks that both agree to 1e-10 relative on the same seed.

- ``rk4_arm(x, arm, dt, tau=None)``: one RK4 step of the arm for (..., 4) states, the numpy
  code's arithmetic term by term, with a vectorizing sin/cos (fdlibm's polynomials, < 1 ulp):
  it agrees with numpy to ~1e-16 relative, and runs ~4x faster than with libm's sin/cos.
- ``analysis_enkf``, ``analysis_enkf_sr``: drop-in replacements of the filters' analyses for
  (..., N, n) ensembles. No N x N matrix: one pass over the members gathers the mean, S^T S,
  S^T A (and E^T E), the m x m algebra is done once per ensemble (closed form for m = 1, 2,
  Jacobi rotations otherwise), a second pass updates the members. O(N n m) work and memory.
- ``Stepper``: one whole assimilation step (forecast + process noise, the finiteness checks,
  the analysis, the ensemble mean and spread) in one compiled call: the loop body of
  ``filters.assimilate`` for ``backend="numba"``.

The square-root transform. With C = U Lambda U^T and X2 = Lambda^-1/2 U^T S^T = U2 Sigma V2^T
(thin SVD), V2 = X2^T U2 Sigma^-1 on the non-zero singular values, so

    V2 (I - sqrt(I - Sigma^2)) V2^T = X2^T U2 diag(f(sigma^2)) U2^T X2 = S W S^T,
    W = (U Lambda^-1/2 U2) diag(f(sigma^2)) (U Lambda^-1/2 U2)^T                (m x m),
    f(g) = (1 - sqrt(1 - g)) / g = 1 / (1 + sqrt(1 - g))   (g <= 1;  1 / g for g > 1),

where U2, sigma^2 are the eigenvectors and eigenvalues of X2 X2^T = Lambda^-1/2 U^T (S^T S)
U Lambda^-1/2 (m x m). The update is A <- A - S (W S^T A): no SVD of an m x N matrix, no
cancellation in f, and directions with sigma = 0 drop out as in the SVD form (X2^T u = 0).

Kernels are compiled on first use for one signature each and cached on disk (``cache=True``;
about 12 s of compilation once, 0.3 s to load). They release the GIL: a large batch of
ensembles (or one large ensemble's RK4) is split into contiguous parts run by THREADS threads.
Each ensemble is computed by one thread in a fixed order, so results do not depend on the
number of threads. ``error_model="numpy"``: a division by zero gives inf or NaN (caught by the
finiteness checks, as in numpy), never a ZeroDivisionError.
"""

from __future__ import annotations

import math
import os
from concurrent.futures import ThreadPoolExecutor

import numpy as np
from numba import njit

from armlib.arm import Arm
from armlib.filters import FilterError

__all__ = ["Stepper", "analysis_enkf", "analysis_enkf_sr", "arm_parameters", "rk4_arm"]

#: Threads for large steps (env ARMLIB_THREADS, default: the CPUs this process may use).
THREADS = int(os.environ.get("ARMLIB_THREADS") or len(os.sched_getaffinity(0)))
#: From this many rows (batch x members) on, a step is split over THREADS threads. Below, the
#: hand-over costs more than it saves.
PARALLEL_ROWS = 4096

# Status codes of the step kernel, mapped to the numpy path's FilterError causes. A lower
# code is a check the numpy path makes earlier.
_OK, _FORECAST, _COV_NOT_FINITE, _COV_SINGULAR, _ANALYSED = 0, 1, 2, 3, 4
_CAUSES = {
    _FORECAST: "forecast ensemble is not finite (NaN or inf)",
    _COV_NOT_FINITE: "innovation covariance is not finite",
    _COV_SINGULAR: "innovation covariance is singular",
    _ANALYSED: "analysed ensemble is not finite (NaN or inf)",
}
# Forecast modes of the step kernel.
_NO_FORECAST, _CHECK_FORECAST, _RK4_FORECAST = 0, 1, 2


def arm_parameters(arm: Arm) -> np.ndarray:
    """The arm's constants as the kernels take them: [alpha, beta, delta, B11, B12, B21, B22]."""
    (b11, b12), (b21, b22) = arm.B
    return np.array([arm.alpha, arm.beta, arm.delta, b11, b12, b21, b22], dtype=float)


_ARM_PARAMETERS: dict[Arm, np.ndarray] = {}


def _arm_parameters(arm: Arm) -> np.ndarray:
    """arm_parameters(arm), computed once per arm (Arm is frozen); never modified."""
    prm = _ARM_PARAMETERS.get(arm)
    if prm is None:
        prm = _ARM_PARAMETERS.setdefault(arm, arm_parameters(arm))
    return prm


# ----------------------------------------------------------------------------------- the arm


# sin and cos by fdlibm's kernels (|y| <= pi/4, < 1 ulp) after a two-constant Cody-Waite
# reduction by pi/2 (exact enough for |x| < 1e5: an absolute error below 1e-21 there). Unlike
# libm's calls, it vectorizes: the RK4 runs 4 members per instruction.
_S1, _S2 = -1.66666666666666324348e-01, 8.33333333332248946124e-03
_S3, _S4 = -1.98412698298579493134e-04, 2.75573137070700676789e-06
_S5, _S6 = -2.50507602534068634195e-08, 1.58969099521155010221e-10
_C1, _C2 = 4.16666666666666019037e-02, -1.38888888888741095749e-03
_C3, _C4 = 2.48015872894767294178e-05, -2.75573143513906633035e-07
_C5, _C6 = 2.08757232129817482790e-09, -1.13596475577881948265e-11
_INVPIO2 = 6.36619772367581382433e-01  # 2 / pi
_PIO2_1, _PIO2_1T = 1.57079632673412561417e00, 6.07710050650619224932e-11  # pi / 2, 33 + 53 bits
#: Beyond this |angle| (rad) a block of members falls back to libm's sin and cos.
_TRIG_LIMIT = 1e5
#: Members per block of the RK4 (transposed to columns so that the loop over members vectorizes).
_BLOCK = 64


@njit(cache=True, inline="always", error_model="numpy")
def _sincos(x):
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
    return sn, cs


@njit(cache=True, inline="always", error_model="numpy")
def _omega_dot(th2, w1, w2, t1, t2, alpha, beta, delta, b11, b12, b21, b22, poly):
    """arm._omega_dot with rhs_sign = -1, term by term in the same order."""
    if poly:
        s, c = _sincos(th2)
    else:
        s, c = math.sin(th2), math.cos(th2)
    a = alpha + 2.0 * beta * c
    b = delta + beta * c
    bs = beta * s
    h1 = -bs * (2.0 * w1 * w2 + w2 * w2) + b11 * w1 + b12 * w2
    h2 = bs * w1 * w1 + b21 * w1 + b22 * w2
    r1 = t1 - h1  # == t1 + (-1.0 * h1) exactly
    r2 = t2 - h2
    inv_det = 1.0 / (a * delta - b * b)
    return (delta * r1 - b * r2) * inv_det, (a * r2 - b * r1) * inv_det


@njit(cache=True, inline="always", error_model="numpy")
def _rk4_block(ci, co, n_rows, dt, tau, p, poly):
    """co[:, l] = one RK4 step of the state ci[:, l] (columns), l < n_rows; the number of
    stage angles beyond _TRIG_LIMIT. arm.rk4_step / scenario._rk4_tau, same order of terms."""
    alpha, beta, delta, b11, b12, b21, b22 = p[0], p[1], p[2], p[3], p[4], p[5], p[6]
    t00, t01, t10, t11, t20, t21 = tau[0, 0], tau[0, 1], tau[1, 0], tau[1, 1], tau[2, 0], tau[2, 1]
    half, sixth = 0.5 * dt, dt / 6.0
    far = 0
    for col in range(n_rows):
        x0, x1, x2, x3 = ci[0, col], ci[1, col], ci[2, col], ci[3, col]
        a1, a2 = _omega_dot(x1, x2, x3, t00, t01, alpha, beta, delta, b11, b12, b21, b22, poly)
        k10, k11, k12, k13 = x2, x3, a1, a2
        y1, y2, y3 = x1 + half * k11, x2 + half * k12, x3 + half * k13
        far += abs(x1) > _TRIG_LIMIT
        a1, a2 = _omega_dot(y1, y2, y3, t10, t11, alpha, beta, delta, b11, b12, b21, b22, poly)
        k20, k21, k22, k23 = y2, y3, a1, a2
        far += abs(y1) > _TRIG_LIMIT
        y1, y2, y3 = x1 + half * k21, x2 + half * k22, x3 + half * k23
        a1, a2 = _omega_dot(y1, y2, y3, t10, t11, alpha, beta, delta, b11, b12, b21, b22, poly)
        k30, k31, k32, k33 = y2, y3, a1, a2
        far += abs(y1) > _TRIG_LIMIT
        y1, y2, y3 = x1 + dt * k31, x2 + dt * k32, x3 + dt * k33
        a1, a2 = _omega_dot(y1, y2, y3, t20, t21, alpha, beta, delta, b11, b12, b21, b22, poly)
        k40, k41, k42, k43 = y2, y3, a1, a2
        far += abs(y1) > _TRIG_LIMIT
        co[0, col] = x0 + sixth * (k10 + 2.0 * k20 + 2.0 * k30 + k40)
        co[1, col] = x1 + sixth * (k11 + 2.0 * k21 + 2.0 * k31 + k41)
        co[2, col] = x2 + sixth * (k12 + 2.0 * k22 + 2.0 * k32 + k42)
        co[3, col] = x3 + sixth * (k13 + 2.0 * k23 + 2.0 * k33 + k43)
    return far


@njit(cache=True, nogil=True, error_model="numpy")
def _rk4_rows(x, out, w, lo, hi, dt, tau, p, add_w):
    """out[i] = rk4(x[i]) (+ w[i] if add_w) for lo <= i < hi; out may be x.

    Blocks of _BLOCK members are transposed into columns and stepped with the vectorized sin
    and cos; a block with an angle beyond _TRIG_LIMIT is stepped again with libm's.
    """
    ci, co = np.empty((4, _BLOCK)), np.empty((4, _BLOCK))
    for start in range(lo, hi, _BLOCK):
        n_rows = min(_BLOCK, hi - start)
        for r in range(n_rows):
            for j in range(4):
                ci[j, r] = x[start + r, j]
        if _rk4_block(ci, co, n_rows, dt, tau, p, True) != 0:
            _rk4_block(ci, co, n_rows, dt, tau, p, False)
        for r in range(n_rows):
            for j in range(4):
                out[start + r, j] = co[j, r] + w[start + r, j] if add_w else co[j, r]


# One signature per kernel, every array of layout 'A': C-contiguous arrays and strided views
# (the noise of a batch is one) both fit it, so no call ever triggers a second compilation.
_A3, _A2, _A1 = "float64[:, :, :]", "float64[:, :]", "float64[:]"
_RK4_SIG = f"void({_A2}, {_A2}, {_A2}, int64, int64, float64, {_A2}, {_A1}, boolean)"
_STEP_SIG = (f"int64({_A3}, {_A3}, {_A3}, {_A2}, {_A2}, {_A2}, {_A2}, {_A1}, float64, int64, "
             f"boolean, boolean, {_A2}, {_A2})")


_READY: set = set()


def _compiled(dispatcher, signature):
    """The dispatcher compiled (or loaded from the cache) for its one signature, on first use."""
    if dispatcher not in _READY:
        dispatcher.compile(signature)  # a no-op if compiled for it already (as a callee)
        dispatcher.disable_compile()
        _READY.add(dispatcher)
    return dispatcher


_POOL: ThreadPoolExecutor | None = None


def _split(n_items: int) -> list[tuple[int, int]]:
    """[lo, hi) parts of range(n_items), one per thread that is worth using."""
    parts = max(1, min(THREADS, n_items))  # THREADS < 1 (a bad ARMLIB_THREADS): one part
    return [(p * n_items // parts, (p + 1) * n_items // parts) for p in range(parts)]


def _in_threads(fn, parts):
    """fn(lo, hi) for every part, the first in this thread, the others in the pool."""
    global _POOL
    if len(parts) == 1:
        return [fn(*parts[0])]
    if _POOL is None:
        _POOL = ThreadPoolExecutor(THREADS - 1, thread_name_prefix="armlib-fast")
    futures = [_POOL.submit(fn, lo, hi) for lo, hi in parts[1:]]
    first = fn(*parts[0])
    return [first] + [f.result() for f in futures]


_ZERO_TAU = np.zeros((3, 2))


def rk4_arm(x: np.ndarray, arm: Arm, dt: float, tau: np.ndarray | None = None) -> np.ndarray:
    """One RK4 step of the arm for x (..., 4); tau (3, 2) at t, t + dt/2, t + dt, or None (0).

    The same step as ``scenario.ArmTransition`` (``arm.rk4_step`` of ``state_derivative`` for
    tau = None, ``scenario._rk4_tau`` otherwise). Returns a new (..., 4) array.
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
    kernel, prm, dt = _compiled(_rk4_rows, _RK4_SIG), _arm_parameters(arm), float(dt)
    parts = _split(rows.shape[0]) if rows.shape[0] >= PARALLEL_ROWS else [(0, rows.shape[0])]
    _in_threads(lambda lo, hi: kernel(rows, out, out, lo, hi, dt, tau, prm, False), parts)
    return out.reshape(x.shape)


# ------------------------------------------------------------------------- small m x m algebra


@njit(cache=True, error_model="numpy")
def _eig2(a, b, d):
    """Eigen-decomposition of the symmetric [[a, b], [b, d]] (LAPACK's dlaev2, stably).

    Returns (rt1, rt2, cs, sn): rt1 the eigenvalue of larger absolute value, (cs, sn) its unit
    eigenvector; (-sn, cs) is rt2's.
    """
    sm = a + d
    df = a - d
    adf = abs(df)
    tb = b + b
    ab = abs(tb)
    if abs(a) > abs(d):
        acmx, acmn = a, d
    else:
        acmx, acmn = d, a
    if adf > ab:
        rt = adf * math.sqrt(1.0 + (ab / adf) ** 2)
    elif adf < ab:
        rt = ab * math.sqrt(1.0 + (adf / ab) ** 2)
    else:
        rt = ab * math.sqrt(2.0)
    if sm < 0.0:
        rt1 = 0.5 * (sm - rt)
        sgn1 = -1
        rt2 = (acmx / rt1) * acmn - (b / rt1) * b
    elif sm > 0.0:
        rt1 = 0.5 * (sm + rt)
        sgn1 = 1
        rt2 = (acmx / rt1) * acmn - (b / rt1) * b
    else:
        rt1 = 0.5 * rt
        rt2 = -0.5 * rt
        sgn1 = 1
    if df >= 0.0:
        cs = df + rt
        sgn2 = 1
    else:
        cs = df - rt
        sgn2 = -1
    if abs(cs) > ab:
        ct = -tb / cs
        sn1 = 1.0 / math.sqrt(1.0 + ct * ct)
        cs1 = ct * sn1
    elif ab == 0.0:
        cs1, sn1 = 1.0, 0.0
    else:
        tn = -cs / tb
        cs1 = 1.0 / math.sqrt(1.0 + tn * tn)
        sn1 = tn * cs1
    if sgn1 == sgn2:
        cs1, sn1 = -sn1, cs1
    return rt1, rt2, cs1, sn1


@njit(cache=True, error_model="numpy")
def _jacobi_eig(c, lam, u):
    """Cyclic Jacobi eigen-decomposition of a small symmetric c (m, m): lam (m,), u (m, m).

    Unsorted. Converges quadratically; at most 50 sweeps (a NaN input ends there).
    """
    m = c.shape[0]
    a = c.copy()
    for p in range(m):
        for q in range(m):
            u[p, q] = 1.0 if p == q else 0.0
    for _ in range(50):
        off, diag = 0.0, 0.0
        for p in range(m):
            diag += a[p, p] * a[p, p]
            for q in range(p + 1, m):
                off += a[p, q] * a[p, q]
        if off <= 1e-36 * diag or off == 0.0:
            break
        for p in range(m - 1):
            for q in range(p + 1, m):
                apq = a[p, q]
                if apq == 0.0:
                    continue
                theta = (a[q, q] - a[p, p]) / (2.0 * apq)
                t = 1.0 / (abs(theta) + math.sqrt(1.0 + theta * theta))
                if theta < 0.0:
                    t = -t
                cs = 1.0 / math.sqrt(1.0 + t * t)
                sn = t * cs
                for r in range(m):  # a <- a J
                    arp, arq = a[r, p], a[r, q]
                    a[r, p] = cs * arp - sn * arq
                    a[r, q] = sn * arp + cs * arq
                for r in range(m):  # a <- J^T a
                    apr, aqr = a[p, r], a[q, r]
                    a[p, r] = cs * apr - sn * aqr
                    a[q, r] = sn * apr + cs * aqr
                a[p, q] = 0.0
                a[q, p] = 0.0
                for r in range(m):  # u <- u J
                    urp, urq = u[r, p], u[r, q]
                    u[r, p] = cs * urp - sn * urq
                    u[r, q] = sn * urp + cs * urq
    for p in range(m):
        lam[p] = a[p, p]


@njit(cache=True, error_model="numpy")
def _sym_eig(c, lam, u):
    """Eigenvalues lam (m,) ascending and eigenvectors u (m, m) (columns) of a symmetric c.

    Closed form for m = 1, 2; Jacobi rotations otherwise (no LAPACK: fast to compile).
    """
    m = c.shape[0]
    if m == 1:
        lam[0] = c[0, 0]
        u[0, 0] = 1.0
    elif m == 2:
        rt1, rt2, cs, sn = _eig2(c[0, 0], 0.5 * (c[0, 1] + c[1, 0]), c[1, 1])
        if rt1 >= rt2:  # columns: (-sn, cs) for rt2, (cs, sn) for rt1
            lam[0], lam[1] = rt2, rt1
            u[0, 0], u[1, 0], u[0, 1], u[1, 1] = -sn, cs, cs, sn
        else:
            lam[0], lam[1] = rt1, rt2
            u[0, 0], u[1, 0], u[0, 1], u[1, 1] = cs, sn, -sn, cs
    else:
        _jacobi_eig(c, lam, u)
        for p in range(1, m):  # insertion sort, ascending, with the columns
            q = p
            while q > 0 and lam[q - 1] > lam[q]:
                lam[q - 1], lam[q] = lam[q], lam[q - 1]
                for r in range(m):
                    u[r, q - 1], u[r, q] = u[r, q], u[r, q - 1]
                q -= 1


@njit(cache=True, error_model="numpy")
def _sym_inv(c, lam, u, out):
    """out = c^-1 for a symmetric c with eigen-decomposition (lam, u): closed form for m <= 2."""
    m = c.shape[0]
    if m == 1:
        out[0, 0] = 1.0 / c[0, 0]
    elif m == 2:
        b = 0.5 * (c[0, 1] + c[1, 0])
        inv_det = 1.0 / (c[0, 0] * c[1, 1] - b * b)
        out[0, 0] = c[1, 1] * inv_det
        out[1, 1] = c[0, 0] * inv_det
        out[0, 1] = -b * inv_det
        out[1, 0] = out[0, 1]
    else:
        for r in range(m):
            for q in range(m):
                acc = 0.0
                for t in range(m):
                    acc += u[r, t] * u[q, t] / lam[t]
                out[r, q] = acc


# -------------------------------------------------------------------------------- the analyses


@njit(cache=True, error_model="numpy")
def _fill(a, value):
    for r in range(a.shape[0]):
        for q in range(a.shape[1]):
            a[r, q] = value


@njit(cache=True, inline="always", error_model="numpy")
def _anomaly_row(x, i, xbar, H, ai, s):
    """Member i's anomaly ai = x_i - mean (n,) and its projection s = H ai (m,), in place."""
    for j in range(x.shape[1]):
        ai[j] = x[i, j] - xbar[j]
    for r in range(H.shape[0]):
        acc = 0.0
        for j in range(x.shape[1]):
            acc += H[r, j] * ai[j]
        s[r] = acc


@njit(cache=True, error_model="numpy")
def _gather(x, v, H, R, sr, exact, xbar, sta, sts, c):
    """First pass over one ensemble x (N, n): the mean, S^T A (m, n), S^T S (m, m) and C.

    S = A H^T with A the anomalies. enkf: C = S^T S / (N - 1) + R; enkf_sr: C = S^T S + E^T E
    (E the perturbations v less their mean) or, with ``exact``, S^T S + (N - 1) R.
    """
    n_members, n = x.shape
    m = H.shape[0]
    for j in range(n):
        xbar[j] = 0.0
    for i in range(n_members):  # sequential sums, in numpy's order for the mean
        for j in range(n):
            xbar[j] += x[i, j]
    for j in range(n):
        xbar[j] /= n_members
    _fill(sta, 0.0)
    _fill(sts, 0.0)
    s = np.empty(m)
    ai = np.empty(n)
    for i in range(n_members):
        _anomaly_row(x, i, xbar, H, ai, s)
        for r in range(m):
            s_r = s[r]
            for q in range(m):
                sts[r, q] += s_r * s[q]
            for j in range(n):
                sta[r, j] += s_r * ai[j]
    if not sr:
        for r in range(m):
            for q in range(m):
                c[r, q] = sts[r, q] / (n_members - 1) + R[r, q]
    elif exact:
        for r in range(m):
            for q in range(m):
                c[r, q] = sts[r, q] + (n_members - 1) * R[r, q]
    else:
        vbar = np.zeros(m)
        for i in range(n_members):
            for r in range(m):
                vbar[r] += v[i, r]
        for r in range(m):
            vbar[r] /= n_members
        _fill(c, 0.0)
        e = np.empty(m)
        for i in range(n_members):
            for r in range(m):
                e[r] = v[i, r] - vbar[r]
            for r in range(m):
                for q in range(m):
                    c[r, q] += e[r] * e[q]
        for r in range(m):
            for q in range(m):
                c[r, q] += sts[r, q]


@njit(cache=True, error_model="numpy")
def _cov_status(c, lam, z, scale):
    """filters._check_innovation_cov for one C (m, m) with eigenvalues lam (ascending)."""
    m = c.shape[0]
    for r in range(m):
        for q in range(m):
            if not np.isfinite(c[r, q]):
                return _COV_NOT_FINITE
    zmax = 0.0
    for r in range(z.shape[0]):
        zmax = max(zmax, abs(z[r]))
    floor = scale * (1e-8 * (1.0 + zmax)) ** 2
    if lam[0] <= 1e-13 * abs(lam[m - 1]) or lam[0] <= floor:
        return _COV_SINGULAR
    return _OK


@njit(cache=True, error_model="numpy")
def _enkf_gain(sta, cinv, n_members):
    """K = P H^T C^-1 (n, m), P H^T = (S^T A)^T / (N - 1)."""
    m, n = sta.shape
    gain = np.empty((n, m))
    for j in range(n):
        for r in range(m):
            acc = 0.0
            for q in range(m):
                acc += sta[q, j] * cinv[q, r]
            gain[j, r] = acc / (n_members - 1)
    return gain


@njit(cache=True, error_model="numpy")
def _enkf_members(x, v, z, H, gain):
    """x_i <- x_i + K (z + v_i - H x_i) (eqs. 12, 14)."""
    n_members, n = x.shape
    m = H.shape[0]
    d = np.empty(m)
    for i in range(n_members):
        for r in range(m):
            hx = 0.0
            for j in range(n):
                hx += H[r, j] * x[i, j]
            d[r] = z[r] + v[i, r] - hx
        for j in range(n):
            acc = 0.0
            for r in range(m):
                acc += gain[j, r] * d[r]
            x[i, j] += acc


@njit(cache=True, error_model="numpy")
def _shrink_factor(g):
    """(1 - sqrt(1 - g)) / g without cancellation; 1 / g where numpy clips 1 - g at 0."""
    if g >= 1.0:
        return 1.0 / g
    return 1.0 / (1.0 + math.sqrt(1.0 - g))


@njit(cache=True, error_model="numpy")
def _sr_transform(z, H, xbar, sta, sts, lam, u, cinv):
    """The analysed mean (eq. 29) and T = W S^T A (m, n) of the transform A <- A - S T."""
    m, n = sta.shape
    # mean <- mean + (C^-1 (z - H mean))^T S^T A                                        eq. 29
    innov = np.empty(m)
    for r in range(m):
        hx = 0.0
        for j in range(n):
            hx += H[r, j] * xbar[j]
        innov[r] = z[r] - hx
    new_mean = xbar.copy()
    for j in range(n):
        acc = 0.0
        for r in range(m):
            y_r = 0.0
            for q in range(m):
                y_r += cinv[r, q] * innov[q]
            acc += y_r * sta[r, j]
        new_mean[j] += acc
    # L = U Lambda^-1/2 (eq. 30), G = L^T S^T S L = X2 X2^T = U2 diag(sigma^2) U2^T
    ell = np.empty((m, m))
    for r in range(m):
        for q in range(m):
            ell[r, q] = u[r, q] / math.sqrt(lam[q])
    g = np.empty((m, m))
    for r in range(m):
        for q in range(m):
            acc = 0.0
            for p in range(m):
                for t in range(m):
                    acc += ell[p, r] * sts[p, t] * ell[t, q]
            g[r, q] = acc
    sig2, u2 = np.empty(m), np.empty((m, m))
    _sym_eig(g, sig2, u2)
    # W = (L U2) diag(f(sigma^2)) (L U2)^T, then T = W S^T A (m, n)
    lu2 = np.zeros((m, m))
    for r in range(m):
        for q in range(m):
            for p in range(m):
                lu2[r, q] += ell[r, p] * u2[p, q]
    w = np.zeros((m, m))
    for q in range(m):
        f = _shrink_factor(sig2[q])
        for r in range(m):
            for t in range(m):
                w[r, t] += lu2[r, q] * f * lu2[t, q]
    tmat = np.zeros((m, n))
    for r in range(m):
        for j in range(n):
            for q in range(m):
                tmat[r, j] += w[r, q] * sta[q, j]
    return new_mean, tmat


@njit(cache=True, error_model="numpy")
def _sr_members(x, H, xbar, new_mean, tmat):
    """A <- A - S (W S^T A); x <- mean + A (eqs. 33-34), member by member."""
    n_members, n = x.shape
    m = H.shape[0]
    s = np.empty(m)
    ai = np.empty(n)
    for i in range(n_members):
        _anomaly_row(x, i, xbar, H, ai, s)
        for j in range(n):
            acc = 0.0
            for r in range(m):
                acc += s[r] * tmat[r, j]
            x[i, j] = new_mean[j] + (ai[j] - acc)


@njit(cache=True, error_model="numpy")
def _mean_spread(x, mean, spread):
    """x.mean(axis=0), x.std(axis=0, ddof=1) as numpy computes them; False if x not finite."""
    n_members, n = x.shape
    finite = True
    for j in range(n):
        mean[j] = 0.0
        spread[j] = 0.0
    for i in range(n_members):
        for j in range(n):
            xv = x[i, j]
            if not np.isfinite(xv):
                finite = False
            mean[j] += xv
    for j in range(n):
        mean[j] /= n_members
    for i in range(n_members):
        for j in range(n):
            dv = x[i, j] - mean[j]
            spread[j] += dv * dv
    for j in range(n):
        spread[j] = math.sqrt(spread[j] / (n_members - 1))
    return finite


# The arm's sizes, n = 4 states and m = 2 observations, have their own member passes with
# every accumulator a scalar (the generic loops over tiny runtime sizes keep reloading them
# from memory); the m x m algebra is shared. Same sums in the same order as the generic code.


@njit(cache=True, error_model="numpy")
def _gather42(x, v, H, R, sr, exact, xbar, sta, sts, c):
    """_gather for n = 4, m = 2."""
    n_members = x.shape[0]
    m0 = m1 = m2 = m3 = 0.0
    for i in range(n_members):
        m0 += x[i, 0]
        m1 += x[i, 1]
        m2 += x[i, 2]
        m3 += x[i, 3]
    m0 /= n_members
    m1 /= n_members
    m2 /= n_members
    m3 /= n_members
    h00, h01, h02, h03 = H[0, 0], H[0, 1], H[0, 2], H[0, 3]
    h10, h11, h12, h13 = H[1, 0], H[1, 1], H[1, 2], H[1, 3]
    p00 = p01 = p11 = 0.0
    t00 = t01 = t02 = t03 = t10 = t11 = t12 = t13 = 0.0
    for i in range(n_members):
        a0, a1, a2, a3 = x[i, 0] - m0, x[i, 1] - m1, x[i, 2] - m2, x[i, 3] - m3
        s0 = h00 * a0 + h01 * a1 + h02 * a2 + h03 * a3
        s1 = h10 * a0 + h11 * a1 + h12 * a2 + h13 * a3
        p00 += s0 * s0
        p01 += s0 * s1
        p11 += s1 * s1
        t00 += s0 * a0
        t01 += s0 * a1
        t02 += s0 * a2
        t03 += s0 * a3
        t10 += s1 * a0
        t11 += s1 * a1
        t12 += s1 * a2
        t13 += s1 * a3
    xbar[0], xbar[1], xbar[2], xbar[3] = m0, m1, m2, m3
    sta[0, 0], sta[0, 1], sta[0, 2], sta[0, 3] = t00, t01, t02, t03
    sta[1, 0], sta[1, 1], sta[1, 2], sta[1, 3] = t10, t11, t12, t13
    sts[0, 0], sts[0, 1], sts[1, 0], sts[1, 1] = p00, p01, p01, p11
    if not sr:
        for r in range(2):
            for q in range(2):
                c[r, q] = sts[r, q] / (n_members - 1) + R[r, q]
    elif exact:
        for r in range(2):
            for q in range(2):
                c[r, q] = sts[r, q] + (n_members - 1) * R[r, q]
    else:
        v0 = v1 = 0.0
        for i in range(n_members):
            v0 += v[i, 0]
            v1 += v[i, 1]
        v0 /= n_members
        v1 /= n_members
        e00 = e01 = e11 = 0.0
        for i in range(n_members):
            d0, d1 = v[i, 0] - v0, v[i, 1] - v1
            e00 += d0 * d0
            e01 += d0 * d1
            e11 += d1 * d1
        c[0, 0], c[0, 1], c[1, 0], c[1, 1] = e00 + p00, e01 + p01, e01 + p01, e11 + p11


@njit(cache=True, error_model="numpy")
def _enkf_members42(x, v, z, H, gain):
    """x_i <- x_i + K (z + v_i - H x_i) for n = 4, m = 2; gain K (4, 2)."""
    h00, h01, h02, h03 = H[0, 0], H[0, 1], H[0, 2], H[0, 3]
    h10, h11, h12, h13 = H[1, 0], H[1, 1], H[1, 2], H[1, 3]
    g00, g01, g10, g11 = gain[0, 0], gain[0, 1], gain[1, 0], gain[1, 1]
    g20, g21, g30, g31 = gain[2, 0], gain[2, 1], gain[3, 0], gain[3, 1]
    z0, z1 = z[0], z[1]
    for i in range(x.shape[0]):
        x0, x1, x2, x3 = x[i, 0], x[i, 1], x[i, 2], x[i, 3]
        d0 = z0 + v[i, 0] - (h00 * x0 + h01 * x1 + h02 * x2 + h03 * x3)
        d1 = z1 + v[i, 1] - (h10 * x0 + h11 * x1 + h12 * x2 + h13 * x3)
        x[i, 0] = x0 + (g00 * d0 + g01 * d1)
        x[i, 1] = x1 + (g10 * d0 + g11 * d1)
        x[i, 2] = x2 + (g20 * d0 + g21 * d1)
        x[i, 3] = x3 + (g30 * d0 + g31 * d1)


@njit(cache=True, error_model="numpy")
def _sr_members42(x, H, xbar, new_mean, tmat):
    """x_i <- mean' + (a_i - (H a_i)^T T), a_i = x_i - mean, for n = 4, m = 2; T (2, 4)."""
    h00, h01, h02, h03 = H[0, 0], H[0, 1], H[0, 2], H[0, 3]
    h10, h11, h12, h13 = H[1, 0], H[1, 1], H[1, 2], H[1, 3]
    m0, m1, m2, m3 = xbar[0], xbar[1], xbar[2], xbar[3]
    n0, n1, n2, n3 = new_mean[0], new_mean[1], new_mean[2], new_mean[3]
    t00, t01, t02, t03 = tmat[0, 0], tmat[0, 1], tmat[0, 2], tmat[0, 3]
    t10, t11, t12, t13 = tmat[1, 0], tmat[1, 1], tmat[1, 2], tmat[1, 3]
    for i in range(x.shape[0]):
        a0, a1, a2, a3 = x[i, 0] - m0, x[i, 1] - m1, x[i, 2] - m2, x[i, 3] - m3
        s0 = h00 * a0 + h01 * a1 + h02 * a2 + h03 * a3
        s1 = h10 * a0 + h11 * a1 + h12 * a2 + h13 * a3
        x[i, 0] = n0 + (a0 - (s0 * t00 + s1 * t10))
        x[i, 1] = n1 + (a1 - (s0 * t01 + s1 * t11))
        x[i, 2] = n2 + (a2 - (s0 * t02 + s1 * t12))
        x[i, 3] = n3 + (a3 - (s0 * t03 + s1 * t13))


@njit(cache=True, error_model="numpy")
def _mean_spread4(x, mean, spread):
    """_mean_spread for n = 4."""
    n_members = x.shape[0]
    m0 = m1 = m2 = m3 = 0.0
    for i in range(n_members):
        m0 += x[i, 0]
        m1 += x[i, 1]
        m2 += x[i, 2]
        m3 += x[i, 3]
    m0 /= n_members
    m1 /= n_members
    m2 /= n_members
    m3 /= n_members
    q0 = q1 = q2 = q3 = 0.0
    for i in range(n_members):
        d0, d1, d2, d3 = x[i, 0] - m0, x[i, 1] - m1, x[i, 2] - m2, x[i, 3] - m3
        q0 += d0 * d0
        q1 += d1 * d1
        q2 += d2 * d2
        q3 += d3 * d3
    mean[0], mean[1], mean[2], mean[3] = m0, m1, m2, m3
    dof = n_members - 1
    spread[0], spread[1] = math.sqrt(q0 / dof), math.sqrt(q1 / dof)
    spread[2], spread[3] = math.sqrt(q2 / dof), math.sqrt(q3 / dof)
    return _all_finite(x)


@njit(cache=True, error_model="numpy")
def _all_finite(x):
    for i in range(x.shape[0]):
        for j in range(x.shape[1]):
            if not np.isfinite(x[i, j]):
                return False
    return True


@njit(cache=True, error_model="numpy")
def _one_ensemble(x, w, v, z, H, R, tau, prm, dt, forecast, sr, exact, mean, spread, flags):
    """Forecast (if asked) and analysis of one ensemble x (N, n) in place, its mean, spread.

    flags (3,) <- [forecast not finite, innovation covariance status, analysed not finite].
    """
    n_members = x.shape[0]
    m = H.shape[0]
    if forecast == _RK4_FORECAST:
        _rk4_rows(x, x, w, 0, n_members, dt, tau, prm, True)
    if forecast != _NO_FORECAST and not _all_finite(x):
        flags[0] = 1
        return
    arm_sized = x.shape[1] == 4 and m == 2
    xbar, sta = np.empty(x.shape[1]), np.empty((m, x.shape[1]))
    sts, c = np.empty((m, m)), np.empty((m, m))
    if arm_sized:
        _gather42(x, v, H, R, sr, exact, xbar, sta, sts, c)
    else:
        _gather(x, v, H, R, sr, exact, xbar, sta, sts, c)
    lam, u, cinv = np.empty(m), np.empty((m, m)), np.empty((m, m))
    _sym_eig(c, lam, u)
    flags[1] = _cov_status(c, lam, z, (n_members - 1.0) if sr else 1.0)
    if flags[1] != _OK:
        return
    _sym_inv(c, lam, u, cinv)
    if sr:
        new_mean, tmat = _sr_transform(z, H, xbar, sta, sts, lam, u, cinv)
        if arm_sized:
            _sr_members42(x, H, xbar, new_mean, tmat)
        else:
            _sr_members(x, H, xbar, new_mean, tmat)
    else:
        gain = _enkf_gain(sta, cinv, n_members)
        if arm_sized:
            _enkf_members42(x, v, z, H, gain)
        else:
            _enkf_members(x, v, z, H, gain)
    finite = _mean_spread4(x, mean, spread) if x.shape[1] == 4 else _mean_spread(x, mean, spread)
    if not finite:
        flags[2] = 1


@njit(cache=True, nogil=True, error_model="numpy")
def _step(x, w, v, z, H, R, tau, prm, dt, forecast, sr, exact, mean, spread):
    """One assimilation step for a batch of ensembles x (B, N, n), in place. Returns a status.

    forecast: _RK4_FORECAST  x <- rk4(x) + w, then check finiteness;
              _CHECK_FORECAST  x is already the forecast, check finiteness;
              _NO_FORECAST  x is the forecast, no check (a bare analysis).
    Then each ensemble's analysis (v (B, N, m), z (B, m)) and the analysed ensembles' mean and
    spread (B, n). The status is the first failing check in the numpy path's order: any
    forecast, then any innovation covariance, then any analysed ensemble (the lowest code).
    """
    n_batch = x.shape[0]
    flags = np.zeros((n_batch, 3), dtype=np.int64)
    for b in range(n_batch):
        _one_ensemble(x[b], w[b], v[b], z[b], H, R, tau, prm, dt, forecast, sr, exact, mean[b],
                      spread[b], flags[b])
    for b in range(n_batch):
        if flags[b, 0] != 0:
            return _FORECAST
    for code in (_COV_NOT_FINITE, _COV_SINGULAR):
        for b in range(n_batch):
            if flags[b, 1] == code:
                return code
    for b in range(n_batch):
        if flags[b, 2] != 0:
            return _ANALYSED
    return _OK


def _first_failure(statuses) -> int:
    """The status of the whole batch from its parts' statuses (the lowest non-zero code)."""
    failed = [s for s in statuses if s != _OK]
    return min(failed) if failed else _OK


# ----------------------------------------------------------------------------- Python wrappers


def _owned(a) -> np.ndarray:
    """A writeable C-contiguous float copy."""
    return np.array(a, dtype=float, order="C", copy=True)


def _writeable(a) -> np.ndarray:
    """a as a writeable float array (the kernels' signature), copied only if it is not one."""
    a = np.asarray(a, dtype=float)
    return a if a.flags.writeable else a.copy()


_ZERO_PRM = np.zeros(7)


def _analysis(method, ensemble, H, R, z, perturbations, exact_obs_cov, step):
    ensemble = np.asarray(ensemble, dtype=float)
    H, R = _owned(H), _owned(R)
    *batch, n_members, n = ensemble.shape
    batch = tuple(batch)
    m = H.shape[0]
    if H.shape != (m, n) or R.shape != (m, m):
        raise ValueError(f"shapes do not fit: ensemble (..., N, {n}), H {H.shape}, R {R.shape}")
    n_batch = int(np.prod(batch)) if batch else 1
    x = _owned(ensemble.reshape(n_batch, n_members, n))
    z = _owned(np.broadcast_to(np.asarray(z, dtype=float), batch + (m,)).reshape(n_batch, m))
    if method == "enkf_sr" and exact_obs_cov:
        v = np.zeros((n_batch, 1, m))
    else:
        if perturbations is None:
            raise ValueError("enkf_sr with C = S S^T + E E^T needs the perturbations E")
        v = np.broadcast_to(np.asarray(perturbations, dtype=float), batch + (n_members, m))
        v = _owned(v.reshape(n_batch, n_members, m))
    stats = np.empty((n_batch, n))
    status = _compiled(_step, _STEP_SIG)(x, x, v, z, H, R, _ZERO_TAU, _ZERO_PRM, 0.0,
                                         _NO_FORECAST, method == "enkf_sr",
                                         bool(exact_obs_cov), stats, stats)
    if status in (_COV_NOT_FINITE, _COV_SINGULAR):  # numpy's analyses check nothing else
        raise FilterError(method, step, _CAUSES[status])
    return x.reshape(ensemble.shape)


def analysis_enkf(
    ensemble: np.ndarray,
    H: np.ndarray,
    R: np.ndarray,
    z: np.ndarray,
    perturbations: np.ndarray,
    *,
    step: int = 0,
) -> np.ndarray:
    """``filters.analysis_enkf`` (eqs. 11-14), compiled: same arguments, results, errors."""
    return _analysis("enkf", ensemble, H, R, z, perturbations, False, step)


def analysis_enkf_sr(
    ensemble: np.ndarray,
    H: np.ndarray,
    R: np.ndarray,
    z: np.ndarray,
    perturbations: np.ndarray | None = None,
    *,
    exact_obs_cov: bool = False,
    step: int = 0,
) -> np.ndarray:
    """``filters.analysis_enkf_sr`` (eqs. 24-34), compiled: same arguments, results, errors."""
    return _analysis("enkf_sr", ensemble, H, R, z, perturbations, exact_obs_cov, step)


class Stepper:
    """The loop body of ``filters.assimilate``: transition + w, checks, analysis, mean, spread.

    ``step = Stepper(method, transition, H, R, exact_obs_cov=...)``, then for each step k
    ``ensemble, mean, spread = step(ensemble, k, w, v, z)`` with w (..., N, n), v (..., N, m),
    z (..., m) as ``assimilate`` has them. If ``transition`` is a ``scenario.ArmTransition``
    its RK4 runs inside the compiled step; any other transition is called from Python, as in
    the numpy loop. Raises ``FilterError`` with the numpy loop's messages. The returned arrays
    are buffers that the next call overwrites: copy them to keep them.
    """

    def __init__(self, method: str, transition, H, R, *, exact_obs_cov: bool = False):
        from armlib.scenario import ArmTransition  # here: armlib.scenario imports filters

        if method not in ("enkf", "enkf_sr"):
            raise ValueError(f"unknown method {method!r}")
        self.method, self.transition = method, transition
        self.H, self.R = _owned(H), _owned(R)
        self.sr, self.exact = method == "enkf_sr", bool(exact_obs_cov)
        self.fused = isinstance(transition, ArmTransition) and self.H.shape[1] == 4
        self.prm, self.dt, self.taus = _ZERO_PRM, 0.0, None
        if self.fused:
            self.prm, self.dt = arm_parameters(transition.arm), float(transition.dt)
            if transition.tau_stages is not None:
                self.taus = _owned(transition.tau_stages)
        self.step = _compiled(_step, _STEP_SIG)
        self.buf = None

    def __call__(self, ensemble, k, w, v, z):
        *batch, n_members, n = ensemble.shape
        n_batch = int(np.prod(batch)) if batch else 1
        m = self.H.shape[0]
        if self.buf is None or self.buf.shape != (n_batch, n_members, n):
            self.buf = np.empty((n_batch, n_members, n))
            self.view = self.buf.reshape(ensemble.shape)
            self.mean, self.spread = np.empty((n_batch, n)), np.empty((n_batch, n))
        x, mean, spread = self.buf, self.mean, self.spread
        w3 = _writeable(w).reshape(n_batch, n_members, n)
        v3 = _writeable(v).reshape(n_batch, n_members, m)
        z2 = _writeable(z).reshape(n_batch, m)
        mode, tau, big = _CHECK_FORECAST, _ZERO_TAU, n_batch * n_members >= PARALLEL_ROWS
        if self.fused:
            if ensemble is not self.view:
                self.view[...] = ensemble
            mode = _RK4_FORECAST
            if self.taus is not None:
                tau = self.taus[k]
            if n_batch == 1 and big:  # one large ensemble: the RK4 by rows in threads
                rk4, rows, wr = _compiled(_rk4_rows, _RK4_SIG), x[0], w3[0]
                _in_threads(lambda lo, hi: rk4(rows, rows, wr, lo, hi, self.dt, tau, self.prm,
                                               True), _split(n_members))
                mode = _CHECK_FORECAST
        else:
            np.add(self.transition(ensemble, k), w, out=self.view)
        step, prm, dt, sr, exact, H, R = (self.step, self.prm, self.dt, self.sr, self.exact,
                                          self.H, self.R)

        def part(lo, hi):
            return step(x[lo:hi], w3[lo:hi], v3[lo:hi], z2[lo:hi], H, R, tau, prm, dt, mode,
                        sr, exact, mean[lo:hi], spread[lo:hi])

        parts = _split(n_batch) if big else [(0, n_batch)]
        status = _first_failure(_in_threads(part, parts))
        if status != _OK:
            raise FilterError(self.method, k, _CAUSES[status])
        out = tuple(batch) + (n,)
        return self.view, mean.reshape(out), spread.reshape(out)
