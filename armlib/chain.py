"""An n-link planar arm (revolute joints about z): its parameters and its dynamics.

    M(theta) omega_dot + h(theta, omega) + B omega = tau,   h = C(theta, omega) omega + g(theta)

Link i (0-based here, ``theta{i+1}`` in the state names) turns about joint i by theta_i relative
to link i - 1; its absolute angle is phi_i = theta_0 + ... + theta_i. Joint 0 sits at the
origin, joint i + 1 at distance L_i along link i, the centre of mass at Lg_i along it. With
``gravity`` g != 0 the arm moves in a vertical plane, gravity along -y; g = 0 (the default) is
the paper's horizontal plane. For n = 2 everything equals the paper's closed form
(armlib.arm, armlib.kinematics) to rounding.

Conventions:

- ``inverse_dynamics`` (RNEA) returns ``M omega_dot + h``: the viscous term ``B omega`` is not
  in it, it is added explicitly where eq. 1 needs it (``forward_dynamics``), as pinocchio's
  ``rnea`` has no joint damping either.
- ``coriolis_matrix`` is the Christoffel one, ``C = sum_l m_l J_l^T dJ_l/dt`` over the links'
  centre-of-mass Jacobians J_l (the rotational part adds nothing in a plane): ``C omega`` is
  the velocity part of h, ``dM/dt - 2 C`` is skew-symmetric, and for n = 2 it is the paper's C.

The maths is written once, in *link-first* form (the ``*_links`` functions): every array has
the link index first and any batch shape after it, ``theta`` (n, ...), ``M`` (n, n, ...), and
the code loops over links only, with arithmetic, ``np.cos``/``np.sin``/``np.sqrt`` and
``np.zeros``. On arrays of shape (n, ...) numpy runs it over the whole batch; on one member's
(n,) arrays every ``theta[i]`` is a scalar and numba compiles the same functions
(``LINK_FORMS``, registered with ``register_jitable`` in armlib.compiled.jit, as for
armlib.arm; armlib.compiled.chain's kernels). The public functions take the batch first,
(..., n), as the rest of the library does, move the link axis and call them. Complex inputs
stay complex (complex-step derivatives).

The functions on the RK4's path have a second form, ``*_into``, that writes its results into
arrays it is given and makes none, its scratch made once by ``forward_dynamics_work`` or
``rk4_work``; the ``*_links`` form makes the arrays and calls it. numpy makes one set for the
whole batch, the compiled RK4 one for all the members it steps (an allocation costs more than
a member's dynamics). Inward passes count down as ``i = n - 1 - j``: with a
``range(n - 1, -1, -1)`` numba's reference-count pruning gave up on the RNEA, an atomic
increment and decrement of each of its arrays on every call.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from armlib.arm import Arm

__all__ = [
    "MAX_LINKS",
    "LINK_FORMS",
    "Chain",
    "ChainTransition",
    "bias_forces",
    "coriolis_matrix",
    "forward_dynamics",
    "gravity_forces",
    "hand_jacobian",
    "inverse_dynamics",
    "joint_positions",
    "kinetic_energy",
    "mass_matrix",
    "potential_energy",
    "rk4_arguments",
    "rk4_chain",
]

#: The most links a Chain may have (the link-first code is O(n^2) to O(n^3) in Python loops).
MAX_LINKS = 64


def _floats(name: str, values: Any) -> tuple[float, ...]:
    """values as a tuple of finite floats (one per link), or a one-line ValueError naming it."""
    try:
        a = np.asarray(values, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"Chain.{name}: expected a list of numbers, got {values!r}") from None
    if a.ndim != 1:
        raise ValueError(f"Chain.{name}: expected a 1-D list (one value per link), got shape "
                         f"{a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"Chain.{name}: expected finite values, got {a.tolist()}")
    return tuple(float(v) for v in a)


@dataclass(frozen=True)
class Chain:
    """An n-link planar arm, revolute joints about z (SI units).

    Per link i: ``m`` mass (kg), ``L`` length (m), ``Lg`` distance of the centre of mass from
    the link's joint (m, 0 <= Lg <= L), ``I`` inertia about the centre of mass (kg m^2);
    ``B`` the n x n joint viscosity (N m s/rad, symmetric positive semi-definite; None: zero);
    ``gravity`` (m/s^2): 0 for the paper's horizontal plane, g > 0 for a vertical plane with
    gravity along -y. Lists are stored as tuples (a Chain is hashable); ``arrays()`` and
    ``B_matrix`` give them as arrays.
    """

    m: tuple[float, ...]
    L: tuple[float, ...]
    Lg: tuple[float, ...]
    I: tuple[float, ...]  # noqa: E741  (the paper's name of the inertia)
    B: tuple[tuple[float, ...], ...] | None = field(default=None)
    gravity: float = 0.0

    def __post_init__(self) -> None:
        lists = {name: _floats(name, getattr(self, name)) for name in ("m", "L", "Lg", "I")}
        sizes = {name: len(v) for name, v in lists.items()}
        if len(set(sizes.values())) != 1:
            raise ValueError("Chain: m, L, Lg, I need one value per link each, got lengths "
                             + ", ".join(f"{k} {v}" for k, v in sizes.items()))
        n = sizes["m"]
        if not 1 <= n <= MAX_LINKS:
            raise ValueError(f"Chain.m: expected 1 to {MAX_LINKS} links, got {n}")
        units = {"m": "masses (kg)", "L": "lengths (m)", "I": "inertias (kg m^2)"}
        for name, what in units.items():
            bad = [i for i, v in enumerate(lists[name]) if not v > 0.0]
            if bad:
                raise ValueError(f"Chain.{name}: expected positive {what}, got "
                                 f"{name}[{bad[0]}] = {lists[name][bad[0]]}")
        for i, (lg, length) in enumerate(zip(lists["Lg"], lists["L"], strict=True)):
            if not 0.0 <= lg <= length:
                raise ValueError(f"Chain.Lg: expected 0 <= Lg <= L per link, got Lg[{i}] = {lg}"
                                 f" with L[{i}] = {length}")
        b = np.zeros((n, n)) if self.B is None else self.B
        try:
            b = np.asarray(b, dtype=float)
        except (TypeError, ValueError):
            raise ValueError(f"Chain.B: expected a matrix of numbers of shape ({n}, {n}), got "
                             f"{self.B!r}") from None
        if b.shape != (n, n):
            raise ValueError(f"Chain.B: expected shape ({n}, {n}) (links x links), got shape "
                             f"{b.shape}")
        if not np.all(np.isfinite(b)):
            raise ValueError(f"Chain.B: expected finite values, got {b.tolist()}")
        scale = max(1.0, float(np.max(np.abs(b))))
        if np.max(np.abs(b - b.T)) > 1e-12 * scale:
            i, j = np.unravel_index(np.argmax(np.abs(b - b.T)), b.shape)
            raise ValueError(f"Chain.B: expected a symmetric matrix, got B[{i}][{j}] = "
                             f"{b[i, j]} != B[{j}][{i}] = {b[j, i]}")
        low = float(np.linalg.eigvalsh(b)[0])
        if low < -1e-12 * scale:
            raise ValueError(f"Chain.B: expected positive semi-definite, got an eigenvalue "
                             f"{low:.4g} < 0")
        try:
            g = float(self.gravity)
        except (TypeError, ValueError):
            raise ValueError(f"Chain.gravity: expected a number (m/s^2), got "
                             f"{self.gravity!r}") from None
        if not np.isfinite(g):
            raise ValueError(f"Chain.gravity: expected a finite number (m/s^2), got {g}")
        for name, v in lists.items():
            object.__setattr__(self, name, v)
        object.__setattr__(self, "B", tuple(tuple(float(v) for v in row) for row in b))
        object.__setattr__(self, "gravity", g)

    @classmethod
    def from_arm(cls, arm: Arm) -> Chain:
        """The paper's two-link arm (armlib.arm.Arm) as a Chain (horizontal plane, g = 0)."""
        return cls(m=(arm.m1, arm.m2), L=(arm.L1, arm.L2), Lg=(arm.Lg1, arm.Lg2),
                   I=(arm.I1, arm.I2), B=arm.B, gravity=0.0)

    @property
    def n(self) -> int:
        """The number of links (= joints)."""
        return len(self.m)

    @property
    def state_names(self) -> tuple[str, ...]:
        """("theta1", ..., "thetan", "omega1", ..., "omegan"): the state's components."""
        return (tuple(f"theta{i + 1}" for i in range(self.n))
                + tuple(f"omega{i + 1}" for i in range(self.n)))

    @property
    def B_matrix(self) -> np.ndarray:
        """The viscosity matrix B as an (n, n) array."""
        return np.array(self.B, dtype=float)

    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(m, L, Lg, I) as (n,) float arrays, the link-first functions' parameters."""
        return tuple(np.array(v, dtype=float) for v in (self.m, self.L, self.Lg, self.I))


# --- the maths, link-first: arrays (n, ...), loops over links only --------------------------


def frames_into(L, theta, c, s, px, py):
    """cos phi, sin phi (n, ...) of the absolute link angles into c, s, and the joints' x, y
    into px, py (n + 1, ...): joint 0 at the origin, joint n the hand."""
    n = theta.shape[0]
    phi = theta[0] * 0.0
    px[0] = 0.0
    py[0] = 0.0
    for i in range(n):
        phi = phi + theta[i]
        c[i] = np.cos(phi)
        s[i] = np.sin(phi)
        px[i + 1] = px[i] + L[i] * c[i]
        py[i + 1] = py[i] + L[i] * s[i]


def frames_links(L, theta):
    """cos phi, sin phi (n, ...) of the absolute link angles, and the joints' x, y (n + 1, ...):
    joint 0 at the origin, joint n the hand."""
    n = theta.shape[0]
    c = np.zeros(theta.shape, theta.dtype)
    s = np.zeros(theta.shape, theta.dtype)
    px = np.zeros((n + 1,) + theta.shape[1:], theta.dtype)
    py = np.zeros((n + 1,) + theta.shape[1:], theta.dtype)
    frames_into(L, theta, c, s, px, py)
    return c, s, px, py


def rnea_into(m, L, Lg, I, gravity, c, s, omega, omega_dot, acx, acy, alpha, tau):  # noqa: E741
    """Recursive Newton-Euler on the frames c, s (``frames_into``): tau = M omega_dot + C omega
    + g(theta) (no B) into tau (n, ...); acx, acy, alpha (n, ...) its scratch.

    Outward: each link's angular velocity and acceleration and its centre of mass's linear
    acceleration (the base accelerated by +g along y stands for gravity); inward: the force
    each link takes from its parent and the moment about its joint.
    """
    n = c.shape[0]
    zero = c[0] * 0.0
    w, wd, ax, ay = zero, zero, zero, zero + gravity
    for i in range(n):
        w = w + omega[i]
        wd = wd + omega_dot[i]
        alpha[i] = wd
        # acceleration, per metre along link i, of its points relative to its joint
        tx = -wd * s[i] - w * w * c[i]
        ty = wd * c[i] - w * w * s[i]
        acx[i] = ax + Lg[i] * tx
        acy[i] = ay + Lg[i] * ty
        ax = ax + L[i] * tx
        ay = ay + L[i] * ty
    fx, fy, nz = zero, zero, zero
    for j in range(n):
        i = n - 1 - j
        # moment about joint i: the child's force at joint i + 1, link i's own inertia
        nz = (nz + L[i] * (c[i] * fy - s[i] * fx) + I[i] * alpha[i]
              + m[i] * Lg[i] * (c[i] * acy[i] - s[i] * acx[i]))
        fx = fx + m[i] * acx[i]
        fy = fy + m[i] * acy[i]
        tau[i] = nz


def rnea_links(m, L, Lg, I, gravity, theta, omega, omega_dot):  # noqa: E741
    """Recursive Newton-Euler: tau = M omega_dot + C omega + g(theta) (no B), (n, ...)."""
    c, s, _, _ = frames_links(L, theta)
    acx = np.zeros(theta.shape, theta.dtype)
    acy = np.zeros(theta.shape, theta.dtype)
    alpha = np.zeros(theta.shape, theta.dtype)
    tau = np.zeros(theta.shape, theta.dtype)
    rnea_into(m, L, Lg, I, gravity, c, s, omega, omega_dot, acx, acy, alpha, tau)
    return tau


def crba_into(m, L, Lg, I, c, s, px, py, M):  # noqa: E741
    """Composite rigid body algorithm on the frames (``frames_into``): the mass matrix into
    M (n, n, ...), every entry written.

    Inward, the composite of links k..n-1 about joint k: its mass, first moment d_k and
    rotational inertia J_k; then M_kk = J_k and M_ik = J_k + (p_k - p_i) . d_k for i < k (the
    composite's unit-acceleration force moved to joint i).
    """
    n = c.shape[0]
    zero = c[0] * 0.0
    mc, dx, dy, J = zero, zero, zero, zero
    for j in range(n):
        k = n - 1 - j
        # the composite of links > k, moved from joint k + 1 to joint k (r = L_k e_k) ...
        rx, ry = L[k] * c[k], L[k] * s[k]
        J = J + 2.0 * (rx * dx + ry * dy) + mc * (L[k] * L[k])
        dx = dx + mc * rx
        dy = dy + mc * ry
        # ... and link k added
        J = J + I[k] + m[k] * Lg[k] * Lg[k]
        dx = dx + m[k] * Lg[k] * c[k]
        dy = dy + m[k] * Lg[k] * s[k]
        mc = mc + m[k]
        M[k, k] = J
        for i in range(k):
            v = J + (px[k] - px[i]) * dx + (py[k] - py[i]) * dy
            M[i, k] = v
            M[k, i] = v


def crba_links(m, L, Lg, I, theta):  # noqa: E741
    """Composite rigid body algorithm: the mass matrix M (n, n, ...)."""
    n = theta.shape[0]
    c, s, px, py = frames_links(L, theta)
    M = np.zeros((n, n) + theta.shape[1:], theta.dtype)
    crba_into(m, L, Lg, I, c, s, px, py, M)
    return M


def coriolis_links(m, L, Lg, theta, omega):
    """The Christoffel Coriolis matrix C (n, n, ...): C = sum_l m_l J_l^T dJ_l/dt.

    C_ij = sum_{l >= max(i, j)} m_l (c_l - p_i) . (v_cl - v_pj) (c: centres of mass, p: joints,
    v: their velocities), from the composites of links k..n-1 about joint k: mass, d_k =
    sum m (c_l - p_k), g_k = sum m (v_cl - v_pk), E_k = sum m (c_l - p_k) . (v_cl - v_pk).
    """
    n = theta.shape[0]
    c, s, px, py = frames_links(L, theta)
    vx = np.zeros(px.shape, px.dtype)
    vy = np.zeros(px.shape, px.dtype)
    ws = np.zeros(theta.shape, theta.dtype)
    w = theta[0] * 0.0
    for i in range(n):
        w = w + omega[i]
        ws[i] = w
        vx[i + 1] = vx[i] - w * L[i] * s[i]
        vy[i + 1] = vy[i] + w * L[i] * c[i]
    C = np.zeros((n, n) + theta.shape[1:], theta.dtype)
    zero = theta[0] * 0.0
    mc, dx, dy, gx, gy, E = zero, zero, zero, zero, zero, zero
    for j in range(n):
        k = n - 1 - j
        # links > k moved to joint k: r = p_{k+1} - p_k, u = v_{k+1} - v_k (r . u = 0)
        rx, ry = L[k] * c[k], L[k] * s[k]
        ux, uy = -ws[k] * ry, ws[k] * rx
        E = E + dx * ux + dy * uy + rx * gx + ry * gy
        dx = dx + mc * rx
        dy = dy + mc * ry
        gx = gx + mc * ux
        gy = gy + mc * uy
        # link k added ((c_k - p_k) . (v_ck - v_pk) = 0)
        dx = dx + m[k] * Lg[k] * c[k]
        dy = dy + m[k] * Lg[k] * s[k]
        gx = gx - m[k] * Lg[k] * ws[k] * s[k]
        gy = gy + m[k] * Lg[k] * ws[k] * c[k]
        mc = mc + m[k]
        C[k, k] = E
        for i in range(k):
            C[i, k] = E + (px[k] - px[i]) * gx + (py[k] - py[i]) * gy
            C[k, i] = E + dx * (vx[k] - vx[i]) + dy * (vy[k] - vy[i])
    return C


def cholesky_solve_into(A, b, R, x):
    """x = A^-1 b for a symmetric positive definite A (n, n, ...) and b (n, ...), by Cholesky
    (A = R R^T), into x (n, ...). R (n, n, ...) takes the factor: its strict lower triangle,
    and the reciprocals of its diagonal on the diagonal (n divisions in all). x may be b."""
    n = b.shape[0]
    for j in range(n):
        acc = A[j, j]
        for k in range(j):
            acc = acc - R[j, k] * R[j, k]
        inv = 1.0 / np.sqrt(acc)
        R[j, j] = inv
        for i in range(j + 1, n):
            acc = A[i, j]
            for k in range(j):
                acc = acc - R[i, k] * R[j, k]
            R[i, j] = acc * inv
        # R y = b, row j of R complete
        acc = b[j]
        for k in range(j):
            acc = acc - R[j, k] * x[k]
        x[j] = acc * inv
    for j in range(n):  # R^T x = y
        i = n - 1 - j
        acc = x[i]
        for k in range(i + 1, n):
            acc = acc - R[k, i] * x[k]
        x[i] = acc * R[i, i]


def cholesky_solve_links(A, b):
    """x = A^-1 b for a symmetric positive definite A (n, n, ...) and b (n, ...), by Cholesky."""
    x = np.zeros(b.shape, b.dtype)
    cholesky_solve_into(A, b, np.zeros(A.shape, A.dtype), x)
    return x


def forward_dynamics_work(theta):
    """The scratch arrays of ``forward_dynamics_into`` for states like theta (n, ...), of its
    dtype: frames c, s, px, py; RNEA's acx, acy, alpha, h; a zero omega_dot (never written);
    the right-hand side r; M and its Cholesky factor (n, n, ...)."""
    n, v, dtype = theta.shape[0], theta.shape, theta.dtype
    p, mm = (n + 1,) + theta.shape[1:], (n, n) + theta.shape[1:]
    return (np.zeros(v, dtype), np.zeros(v, dtype), np.zeros(p, dtype), np.zeros(p, dtype),
            np.zeros(v, dtype), np.zeros(v, dtype), np.zeros(v, dtype), np.zeros(v, dtype),
            np.zeros(v, dtype), np.zeros(v, dtype), np.zeros(mm, dtype), np.zeros(mm, dtype))


def forward_dynamics_into(m, L, Lg, I, B, gravity, theta, omega, tau, work, out):  # noqa: E741
    """omega_dot = M^-1 (tau - h - B omega) into out (n, ...): the frames once, CRBA, RNEA at
    omega_dot = 0, Cholesky. work: ``forward_dynamics_work``'s arrays (overwritten)."""
    n = theta.shape[0]
    c, s, px, py, acx, acy, alpha, h, zero, r, M, R = work
    frames_into(L, theta, c, s, px, py)
    crba_into(m, L, Lg, I, c, s, px, py, M)
    rnea_into(m, L, Lg, I, gravity, c, s, omega, zero, acx, acy, alpha, h)
    for i in range(n):
        acc = tau[i] - h[i]
        for j in range(n):
            acc = acc - B[i, j] * omega[j]
        r[i] = acc
    cholesky_solve_into(M, r, R, out)


def forward_dynamics_links(m, L, Lg, I, B, gravity, theta, omega, tau):  # noqa: E741
    """omega_dot = M^-1 (tau - h - B omega) (n, ...): CRBA, RNEA at omega_dot = 0, Cholesky."""
    out = np.zeros(theta.shape, theta.dtype)
    forward_dynamics_into(m, L, Lg, I, B, gravity, theta, omega, tau,
                          forward_dynamics_work(theta), out)
    return out


def rk4_work(theta):
    """The scratch arrays of ``rk4_into`` for states like theta (n, ...): the forward
    dynamics' (``forward_dynamics_work``), then the stage's acceleration, angles and
    velocities and the two weighted sums."""
    return (forward_dynamics_work(theta), np.zeros(theta.shape, theta.dtype),
            np.zeros(theta.shape, theta.dtype), np.zeros(theta.shape, theta.dtype),
            np.zeros(theta.shape, theta.dtype), np.zeros(theta.shape, theta.dtype))


def rk4_stage_into(theta, omega, a, h, ts, ws, st, sw):
    """A middle RK4 stage: st, sw += 2 (ws, a) (the last stage's velocity and acceleration,
    weight 2), then the next stage's point ts = theta + h ws, ws = omega + h a (n, ...)."""
    for i in range(theta.shape[0]):
        st[i] = st[i] + 2.0 * ws[i]
        sw[i] = sw[i] + 2.0 * a[i]
        ts[i] = theta[i] + h * ws[i]
        ws[i] = omega[i] + h * a[i]


def rk4_into(m, L, Lg, I, B, gravity, theta, omega, tau, dt, work, theta_out,  # noqa: E741
             omega_out):
    """One classical RK4 step of eq. 1, link-first: theta, omega (n, ...) after dt into
    theta_out, omega_out (they may be theta and omega), with ``rk4_work``'s scratch.

    tau (3, n): the stage torques at t, t + dt/2 and t + dt (as armlib.arm's StageTorques). The
    stages are those of ``armlib.arm.rk4_arm_scalar``: k1 = (omega, a1), k2 at
    (theta + dt/2 omega, w2 = omega + dt/2 a1), and so on; st and sw sum the stages' velocities
    and accelerations with the weights 1, 2, 2, 1.
    """
    n = theta.shape[0]
    fd, a, ts, ws, st, sw = work
    half = 0.5 * dt
    forward_dynamics_into(m, L, Lg, I, B, gravity, theta, omega, tau[0], fd, a)  # a1
    for i in range(n):
        st[i] = omega[i]
        sw[i] = a[i]
        ts[i] = theta[i] + half * omega[i]
        ws[i] = omega[i] + half * a[i]  # w2
    forward_dynamics_into(m, L, Lg, I, B, gravity, ts, ws, tau[1], fd, a)  # a2
    rk4_stage_into(theta, omega, a, half, ts, ws, st, sw)  # w3
    forward_dynamics_into(m, L, Lg, I, B, gravity, ts, ws, tau[1], fd, a)  # a3
    rk4_stage_into(theta, omega, a, dt, ts, ws, st, sw)  # w4
    forward_dynamics_into(m, L, Lg, I, B, gravity, ts, ws, tau[2], fd, a)  # a4
    sixth = dt / 6.0
    for i in range(n):
        theta_out[i] = theta[i] + sixth * (st[i] + ws[i])
        omega_out[i] = omega[i] + sixth * (sw[i] + a[i])


def rk4_links(m, L, Lg, I, B, gravity, theta, omega, tau, dt):  # noqa: E741
    """One classical RK4 step of eq. 1, link-first: theta, omega (n, ...) -> the same after dt,
    new arrays (``rk4_into``; tau (3, n) the stage torques). Returns (theta, omega)."""
    theta_out = np.zeros(theta.shape, theta.dtype)
    omega_out = np.zeros(theta.shape, theta.dtype)
    rk4_into(m, L, Lg, I, B, gravity, theta, omega, tau, dt, rk4_work(theta), theta_out,
             omega_out)
    return theta_out, omega_out


def kinetic_energy_links(m, L, Lg, I, theta, omega):  # noqa: E741
    """T = sum_l 0.5 m_l |v_cl|^2 + 0.5 I_l w_l^2 from the links' velocities (...,)."""
    n = theta.shape[0]
    c, s, px, py = frames_links(L, theta)
    zero = theta[0] * 0.0
    w, vx, vy, T = zero, zero, zero, zero
    for i in range(n):
        w = w + omega[i]
        cx = vx - w * Lg[i] * s[i]
        cy = vy + w * Lg[i] * c[i]
        T = T + 0.5 * m[i] * (cx * cx + cy * cy) + 0.5 * I[i] * w * w
        vx = vx - w * L[i] * s[i]
        vy = vy + w * L[i] * c[i]
    return T


def potential_energy_links(m, L, Lg, gravity, theta):
    """V = sum_l m_l g y_cl, the centres of mass' heights (...,); zero when g = 0."""
    n = theta.shape[0]
    c, s, px, py = frames_links(L, theta)
    V = theta[0] * 0.0
    for i in range(n):
        V = V + m[i] * gravity * (py[i] + Lg[i] * s[i])
    return V


def hand_jacobian_links(L, theta):
    """d(hand)/d(theta) as its x and y rows (n, ...) each: column j = z x (hand - p_j)."""
    n = theta.shape[0]
    c, s, px, py = frames_links(L, theta)
    jx = np.zeros(theta.shape, theta.dtype)
    jy = np.zeros(theta.shape, theta.dtype)
    for j in range(n):
        jx[j] = -(py[n] - py[j])
        jy[j] = px[n] - px[j]
    return jx, jy


#: The link-first functions, the one copy of the chain's maths: numba compiles exactly these
#: (``numba.extending.register_jitable`` on each, as armlib.compiled.jit does for armlib.arm):
#: the ``*_into`` forms that write into given arrays, their scratch makers (``*_work``) and the
#: ``*_links`` forms that make their arrays and call them.
LINK_FORMS = (frames_into, frames_links, rnea_into, rnea_links, crba_into, crba_links,
              coriolis_links, cholesky_solve_into, cholesky_solve_links, forward_dynamics_work,
              forward_dynamics_into, forward_dynamics_links, rk4_work, rk4_stage_into, rk4_into,
              rk4_links, kinetic_energy_links, potential_energy_links, hand_jacobian_links)


# --- the public functions: batch first, (..., n) -----------------------------------------------


def _links(chain: Chain, *arrays: Any) -> tuple[np.ndarray, ...]:
    """The arrays (..., n) as one dtype (complex if any is), link axis first: (n, ...) each."""
    complex_ = any(np.iscomplexobj(a) for a in arrays)
    out = []
    for a in arrays:
        a = np.asarray(a, dtype=complex if complex_ else float)
        if a.ndim == 0 or a.shape[-1] != chain.n:
            raise ValueError(f"expected arrays (..., {chain.n}) for this {chain.n}-link chain, "
                             f"got shape {a.shape}")
        out.append(a)
    if len({a.shape for a in out}) > 1:
        out = np.broadcast_arrays(*out)
    return tuple(np.moveaxis(a, -1, 0) for a in out)


def _batch_last(a: np.ndarray, axes: int) -> np.ndarray:
    """(n, [n,] ...) -> (..., n[, n]): the first ``axes`` axes moved to the end."""
    return np.moveaxis(a, tuple(range(axes)), tuple(range(-axes, 0)))


def mass_matrix(chain: Chain, theta: np.ndarray) -> np.ndarray:
    """M(theta) by the composite rigid body algorithm. theta: (..., n). Returns (..., n, n)."""
    (th,) = _links(chain, theta)
    m, L, Lg, I = chain.arrays()  # noqa: E741
    return _batch_last(crba_links(m, L, Lg, I, th), 2)


def inverse_dynamics(
    chain: Chain, theta: np.ndarray, omega: np.ndarray, omega_dot: np.ndarray
) -> np.ndarray:
    """M omega_dot + C omega + g(theta) by RNEA, without the viscous B omega. Inputs (..., n).

    Eq. 1's torque is ``inverse_dynamics(...) + omega @ B.T`` (B symmetric). Returns (..., n).
    """
    th, w, wd = _links(chain, theta, omega, omega_dot)
    m, L, Lg, I = chain.arrays()  # noqa: E741
    return _batch_last(rnea_links(m, L, Lg, I, chain.gravity, th, w, wd), 1)


def bias_forces(chain: Chain, theta: np.ndarray, omega: np.ndarray) -> np.ndarray:
    """h = C omega + g(theta) (Coriolis, centrifugal, gravity): RNEA at omega_dot = 0.

    theta, omega: (..., n). Returns (..., n).
    """
    return inverse_dynamics(chain, theta, omega, np.zeros_like(np.asarray(omega)))


def gravity_forces(chain: Chain, theta: np.ndarray) -> np.ndarray:
    """g(theta), the joint torques that hold the arm still: RNEA at omega = omega_dot = 0.

    theta: (..., n). Returns (..., n) (zeros when chain.gravity = 0).
    """
    zero = np.zeros_like(np.asarray(theta))
    return inverse_dynamics(chain, theta, zero, zero)


def coriolis_matrix(chain: Chain, theta: np.ndarray, omega: np.ndarray) -> np.ndarray:
    """C(theta, omega), the Christoffel one: C omega = h - g, dM/dt - 2 C skew-symmetric.

    theta, omega: (..., n). Returns (..., n, n); for n = 2 the paper's C (armlib.arm).
    """
    th, w = _links(chain, theta, omega)
    m, L, Lg, _ = chain.arrays()
    return _batch_last(coriolis_links(m, L, Lg, th, w), 2)


def forward_dynamics(
    chain: Chain, theta: np.ndarray, omega: np.ndarray, tau: np.ndarray | None = None
) -> np.ndarray:
    """omega_dot = M^-1 (tau - h - B omega): eq. 1 solved. Inputs (..., n), tau None = 0.

    Returns (..., n).
    """
    tau = np.zeros_like(np.asarray(omega)) if tau is None else tau
    th, w, t = _links(chain, theta, omega, tau)
    m, L, Lg, I = chain.arrays()  # noqa: E741
    out = forward_dynamics_links(m, L, Lg, I, chain.B_matrix, chain.gravity, th, w, t)
    return _batch_last(out, 1)


def kinetic_energy(chain: Chain, theta: np.ndarray, omega: np.ndarray) -> np.ndarray:
    """Kinetic energy (J) from the links' velocities (= 0.5 omega^T M omega). (..., n) -> (...,)."""
    th, w = _links(chain, theta, omega)
    m, L, Lg, I = chain.arrays()  # noqa: E741
    return kinetic_energy_links(m, L, Lg, I, th, w)


def potential_energy(chain: Chain, theta: np.ndarray) -> np.ndarray:
    """Gravitational potential energy (J), zero at y = 0 (and for g = 0). (..., n) -> (...,)."""
    (th,) = _links(chain, theta)
    m, L, Lg, _ = chain.arrays()
    return potential_energy_links(m, L, Lg, chain.gravity, th)


def joint_positions(chain: Chain, theta: np.ndarray) -> np.ndarray:
    """The base, every joint and the hand (m). theta: (..., n). Returns (..., n + 1, 2)."""
    (th,) = _links(chain, theta)
    _, _, px, py = frames_links(chain.arrays()[1], th)
    return np.stack([_batch_last(px, 1), _batch_last(py, 1)], -1)


def hand_jacobian(chain: Chain, theta: np.ndarray) -> np.ndarray:
    """The hand Jacobian d(hand)/d(theta). theta: (..., n). Returns (..., 2, n)."""
    (th,) = _links(chain, theta)
    jx, jy = hand_jacobian_links(chain.arrays()[1], th)
    return np.stack([_batch_last(jx, 1), _batch_last(jy, 1)], -2)


def rk4_arguments(chain: Chain, x: np.ndarray, tau: np.ndarray | None) -> np.ndarray:
    """An RK4 step's arguments checked: x (..., 2n) (a one-line ValueError otherwise) and the
    stage torques, tau (3, n) or None, as a C-contiguous float (3, n) array (zeros for None)."""
    n = chain.n
    if x.shape[-1:] != (2 * n,):
        raise ValueError(f"the {n}-link chain's state is (..., {2 * n}), got {x.shape}")
    stages = np.zeros((3, n)) if tau is None else np.ascontiguousarray(tau, dtype=float)
    if stages.shape != (3, n):
        raise ValueError(f"tau must be (3, {n}) (the RK4 stage torques), got {stages.shape}")
    return stages


def rk4_chain(x: np.ndarray, chain: Chain, dt: float, tau: np.ndarray | None = None) -> np.ndarray:
    """One RK4 step of the chain for states x (..., 2n) = (theta, omega), numpy.

    tau: the stage torques (3, n) at t, t + dt/2, t + dt, or None (tau = 0). ``rk4_links`` over
    the whole batch. Returns a new (..., 2n) array, complex for a complex x (complex-step
    derivatives of the transition work, as for ``armlib.arm.rk4_arm``).
    """
    n = chain.n
    x = np.asarray(x, dtype=complex if np.iscomplexobj(x) else float)
    stages = rk4_arguments(chain, x, tau)
    th, w = _links(chain, x[..., :n], x[..., n:])
    m, L, Lg, I = chain.arrays()  # noqa: E741
    t, v = rk4_links(m, L, Lg, I, chain.B_matrix, chain.gravity, th, w, stages.astype(x.dtype),
                     float(dt))
    return np.concatenate([_batch_last(t, 1), _batch_last(v, 1)], -1)


@dataclass(frozen=True, eq=False)
class ChainTransition:
    """f of eq. 4 for the n-link arm: one RK4 step, x_k -> x_{k+1}, for any batch (..., 2n).

    As ``armlib.arm.ArmTransition``: called as ``transition(x, k)``, k selecting the stage
    torques (3, n) of step k in tau_stages (steps, 3, n) (None: tau = 0), or
    ``transition(x, k, tau=...)`` with one step's (3, n). rk4: ``rk4_chain`` (numpy, the
    default) or armlib.compiled.chain's ``rk4_chain`` (the same to rounding; real states only).
    """

    chain: Chain
    dt: float
    tau_stages: np.ndarray | None = None
    rk4: Callable[..., np.ndarray] = rk4_chain

    def __call__(self, x: np.ndarray, k: int, tau: np.ndarray | None = None) -> np.ndarray:
        """x (..., 2n) at step k -> (..., 2n) at step k + 1; tau: (3, n) stage torques of this
        step instead of tau_stages[k], or None."""
        if tau is None and self.tau_stages is not None:
            tau = self.tau_stages[k]
        return self.rk4(x, self.chain, self.dt, tau)
