"""The bench's ``observations`` section: the ensemble analyses where m, the number of
observations, is large, against a plain numpy EnKF and DAPPER.

A linear model of m variables, every one observed (x <- F x with a fixed, stable, random F;
Q = 0.01 I, R = 0.1 I), N = 40 members: the time per step (transition, noise and analysis) of
armlib's numpy path and its compiled per-step path (enkf, and enkf_sr with exact R), of a plain
numpy perturbed-observation EnKF written here (one numpy expression per equation), and of
DAPPER's EnKF 'PertObs' and 'Sqrt' if DAPPER is importable (bench.bench's ``_dapper``).
Targets: the compiled path at least as fast as the plain one at every m, the numpy path
within 3 x of it.
"""

from __future__ import annotations

from functools import partial

import numpy as np

from armlib import filters

TARGET_NUMPY_OVER_PLAIN = 3.0  # armlib's numpy enkf at most 3 x the plain numpy EnKF


class Linear:
    """The m-variable problem: F (m, m), H = I, Q, R, a truth's observations, a first guess."""

    def __init__(self, m: int, n_members: int, steps: int, seed: int):
        rng = np.random.default_rng(seed)
        self.F = 0.95 * np.eye(m) + 0.02 * rng.standard_normal((m, m))
        self.H, self.Q, self.R = np.eye(m), 0.01 * np.eye(m), 0.1 * np.eye(m)
        x, z = rng.standard_normal(m), np.empty((steps, m))
        for k in range(steps):
            x = self.F @ x + 0.1 * rng.standard_normal(m)
            z[k] = x + np.sqrt(0.1) * rng.standard_normal(m)
        self.observations, self.steps = z, steps
        self.ensemble = x + rng.standard_normal((n_members, m))

    def transition(self, x: np.ndarray, k: int) -> np.ndarray:
        return x @ self.F.T

    def armlib(self, method: str, backend: str, seed: int) -> None:
        filters.assimilate(method, self.transition, self.H, self.Q, self.R, self.ensemble,
                           self.observations, np.random.default_rng(seed), backend=backend,
                           whole_run=False, exact_obs_cov=True)

    def plain_enkf(self, seed: int) -> None:
        """The perturbed-observation EnKF, one numpy expression per equation (eqs. 7-16)."""
        rng, x = np.random.default_rng(seed), self.ensemble.copy()
        n_members, m = x.shape
        lq, lr = np.linalg.cholesky(self.Q), np.linalg.cholesky(self.R)
        for z in self.observations:
            x = self.transition(x, 0) + rng.standard_normal((n_members, m)) @ lq.T
            a = x - x.mean(axis=0)
            s = a @ self.H.T
            gain = a.T @ s @ np.linalg.inv(s.T @ s + (n_members - 1) * self.R)
            v = rng.standard_normal((n_members, m)) @ lr.T
            x = x + (z + v - x @ self.H.T) @ gain.T

    def dapper(self, modelling, da, kind: str, n_members: int):
        """DAPPER's EnKF of ``kind`` on this problem: a callable running it."""
        m = self.F.shape[0]
        dyn = {"M": m, "model": lambda E, t, dt: E @ self.F.T,
               "noise": modelling.GaussRV(C=np.diag(self.Q), M=m)}
        obs = {"M": m, "model": lambda E: E, "noise": modelling.GaussRV(C=self.R)}
        hmm = modelling.HiddenMarkovModel(
            dyn, obs, modelling.Chronology(dt=1.0, dko=1, K=self.steps),
            modelling.GaussRV(mu=self.ensemble.mean(axis=0), C=1.0, M=m))
        xx = np.zeros((self.steps + 1, m))
        return lambda: da.EnKF(kind, N=n_members).assimilate(hmm, xx, self.observations)


def section_observations(setup, cfg, out, *, alternating_us, dapper) -> None:
    """Per step at each m of ``cfg["observations"]`` (N = ``cfg["observations_N"]``)."""
    found = dapper()
    rows = {}
    for m in cfg["observations"]:
        p = Linear(m, cfg["observations_N"], cfg["observations_steps"], cfg["seed"])
        fns = {f"{backend}_{method}": (partial(p.armlib, method, backend, cfg["seed"]), p.steps)
               for backend in ("numpy", "numba") for method in ("enkf", "enkf_sr")}
        fns["plain_enkf"] = (partial(p.plain_enkf, cfg["seed"]), p.steps)
        if not isinstance(found, str):
            modelling, da = found[0], found[1]
            found[2].Stats.assess = lambda self, *a, **k: None  # the filter alone
            for kind in ("PertObs", "Sqrt"):
                fns[f"dapper_{kind}"] = (p.dapper(modelling, da, kind, cfg["observations_N"]),
                                         p.steps)
        for fn, _ in fns.values():  # compiled, warm
            fn()
        r = alternating_us(fns, p.steps, cfg["repeats"])
        r["numba_over_plain"] = r["numba_enkf"]["min_us"] / r["plain_enkf"]["min_us"]
        r["numpy_over_plain"] = r["numpy_enkf"]["min_us"] / r["plain_enkf"]["min_us"]
        rows[str(m)] = r
    out["observations"] = {"N": cfg["observations_N"], "points": rows,
                           "dapper": found if isinstance(found, str) else found[3]}
    print(f"\nmany observations: m variables, every one observed, N = {cfg['observations_N']}, "
          "us per step, best of alternating rounds")
    names = [k for k in next(iter(rows.values())) if isinstance(rows[next(iter(rows))][k], dict)]
    print(f"{'m':>4s}" + "".join(f"{k:>16s}" for k in names))
    for m, r in rows.items():
        print(f"{m:>4s}" + "".join(f"{r[k]['min_us']:16.1f}" for k in names))
    if isinstance(found, str):
        print(f"(DAPPER not importable: {found})")


def verdicts(out, check) -> None:
    """The section's targets, through bench.bench's ``check(target, passed, detail)``."""
    for m, r in out["observations"]["points"].items():
        check(f"m = {m}: the compiled enkf at least as fast as the plain numpy EnKF",
              r["numba_over_plain"] <= 1.0, f"{r['numba_over_plain']:.2f} x its time")
        check(f"m = {m}: the numpy enkf within {TARGET_NUMPY_OVER_PLAIN:g} x of the plain one",
              r["numpy_over_plain"] <= TARGET_NUMPY_OVER_PLAIN,
              f"{r['numpy_over_plain']:.2f} x its time")
