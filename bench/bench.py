"""Benchmark of one assimilation step: armlib's compiled path against honest baselines.

    python bench/bench.py [--quick] [--out PATH]
                          [--section single|scaling|batch|dapper|observations|online|chain|
                                     explorer|pipeline ...]

The arm's ``free`` scenario from params/, the paper's 300 members and 1000 steps. Sections:

- single:  time per step (transition + analysis, what ``assimilate`` does per step) of enkf and
           enkf_sr through armlib's backend "numba" ("numba": the whole run in one compiled
           call), its compiled per-step path ("per_step": ``whole_run=False``, one compiled
           call per step, numpy's noise draws) and its pure-numpy path, a plain
           vectorized numpy EnKF / EnKF-SR written here (one numpy expression per equation of
           the paper; the arm's RK4 is armlib.arm's, numpy, on the (N, 4) ensemble), and
           filterpy's EnsembleKalmanFilter (a Python loop over members: fewer steps, scaled
           per step); the ratios, measured in the same run. And the floor: the arm's RK4 of
           the N members alone, the step's normal draws alone (compiled), the analysis (with
           mean and spread) alone, per step, next to the total.
- scaling: the numba path's time per step and peak traced memory at N = 100 .. 1e5, and the growth
           from N = 1e3 to 1e5.
- batch:   B seeds at once, (B, N, 4): time per run-step.
- dapper:  DAPPER's EnKF ('PertObs', and 'Sqrt' at the smaller N) on the same arm, truth and
           noise, against the numba path at N = 300 and 3000, in alternating rounds (best of
           each). Its statistics are switched off (``Stats.assess`` a no-op): its filter alone.
           Optional: skipped, with a line saying so, if DAPPER is not importable. It is not in
           environment.lock; DAPPER >= 1.8 needs Python 3.12, so on 3.11 install 1.7.1 aside::

               pip download dapper==1.7.1 --no-deps -d /tmp/dapper-dl
               pip install --target /tmp/dapper-site --no-deps /tmp/dapper-dl/dapper-1.7.1-*.whl \
                   "colorama~=0.4.1" "tabulate~=0.8.3" "pathos~=0.3" "dill==0.3.8" \
                   "patlib==0.3.7" "struct-tools==0.2.5" "mpl-tools==0.4.1" \
                   "threadpoolctl>=3,<4" ipdb ppft pox multiprocess
               make bench DAPPER=/tmp/dapper-site
               (or: python bench/bench.py --dapper-path /tmp/dapper-site --section dapper)

           (--no-deps: numpy, scipy and matplotlib stay the environment's.)
- observations: the analyses where m is large (m = 16 and 40 variables, every one observed,
           N = 40) against a plain numpy EnKF and DAPPER (bench/observations.py).
- online:  the online estimator (``armlib.online.Estimator``, backend "numba", two links,
           N = 300, enkf and enkf_sr) one measurement at a time: the latency of each
           ``step(z)`` through the Python call over 10,000 steps (median, p99, max), and a
           simulated 1 kHz control loop (each step starts at its 1 ms tick, sleeping then
           spinning until it; a miss is a step that ends after its tick + 1 ms; after each
           step ``idle()`` draws the next step's noise), its misses. The latency also with
           ``idle()`` between the timed steps (the step without its normal draws), and the
           step's own CPU time (``time.thread_time_ns``, which stops while the process is
           preempted: on a loaded machine, what the latency would be on a free core).
           And the step's latency on the three-link human arm (params' ``human``, the compiled
           chain RK4 as its transition): median, p99, max.
- chain:   the n-link chain's RK4 step of a whole ensemble (N = 300 members, equal links, driven)
           against n = 2 .. 16: ``armlib.compiled.chain.rk4_chain`` (the loop over the members in
           the kernel, split over the threads from 64 members on; and on one thread) and
           ``armlib.chain.rk4_chain`` (numpy on the (N, 2n) batch), each one's growth exponent
           in n (the least-squares slope of log cost on log n), and at n = 3
           and 7 a Python loop over the members calling pinocchio's ``aba`` (an RK4 of four
           calls a member, the chain built joint by joint as the tests build it), its ratio to
           the compiled step; alternating rounds. Optional: pinocchio (a test dependency)
           missing, that part is skipped with a line saying so. Then the enkf filter step
           (N = 300, the multi-DOF study's free chain) against n: the compiled whole run, the
           compiled per-step path and the numpy path, with growth exponents, and at n = 2 the
           two-link arm's own whole run (what its closed forms are worth).
- explorer: the explorer's update (``armlib.pipeline.explorer.View.update``, what one change of
           a control costs in ``make explore``: the controls checked, both methods run on one
           seed, the figure redrawn and rendered to PNG) end to end, 20 times per control
           (each a new value, cycling as a slider moved back and forth) from the defaults
           (the free arm, enkf and enkf_sr, N = 300, 10 s): median and max, and how many
           updates drew the axes anew (new limits or names; the others drew only the data
           over a kept background); then the drawing alone to PNG, both ways.
- pipeline: a full `make report` from a warm environment into a fresh folder (full params), its
           work split into kernel start-up, simulation and filtering, recording, figures and
           report rendering (from the executed notebooks' cell durations), then the same
           command again with nothing changed (--quick: tiny params, 1 s horizon).

Prints a table and PASS/FAIL lines for the targets, writes reports/bench.json
(atomically). ``--quick`` runs a few steps of tiny ensembles once, for CI, in seconds.
Times are medians over repeats of whole runs (time.perf_counter), divided by the steps.
"""

from __future__ import annotations

import argparse
import copy
import json
import os
import platform
import statistics
import sys
import tempfile
import time
import tracemalloc
from functools import partial
from pathlib import Path

import numpy as np

from armlib import compiled, filters
from armlib.arm import rk4_arm
from armlib.experiment import generators
from armlib.pipeline import atomic, params
from armlib.pipeline.paths import ROOT
from armlib.scenario import first_guess, simulate

sys.path.insert(0, str(ROOT))  # bench/ as a package, also when this file is loaded by path
from bench import nlink, observations  # noqa: E402
from bench.quick import write_quick_copy  # noqa: E402

# The ensemble filters (those with a compiled kernel); the reference estimators (pf, ekf, ...)
# have their own whole-run functions and no numba path to measure.
METHODS = tuple(name for name, spec in filters.METHODS.items() if spec.kernel)
TARGET_STEP_US = 30.0        # one step, N = 300, single run
TARGET_SPEEDUP = 5.0         # against the plain vectorized numpy baseline
TARGET_BATCH_US = 20.0       # per run-step, batched
TARGET_GROWTH = 1.3          # t(1e5) / t(1e3) at most 1.3 x (1e5 / 1e3)
TARGET_ONLINE_P99_US = 100.0  # the online estimator's step, p99, N = 300, two links
TARGET_EXPLORER_S = 0.3      # one explorer update end to end, 10 s at N = 300 (median)
#: N -> the least speed-up over DAPPER's EnKF 'PertObs' (its filter alone).
TARGET_DAPPER = {300: 10.0, 3000: 5.0}

# ----------------------------------------------------------------- the two armlib paths
def assimilate_numba(method, transition, H, Q, R, ensemble, observations, rng, *,
                     exact_obs_cov=False):
    """The backend "numba", its default path: the whole run where it has one (the arm's)."""
    return filters.assimilate(method, transition, H, Q, R, ensemble, observations, rng,
                              exact_obs_cov=exact_obs_cov, backend="numba")


def assimilate_per_step(method, transition, H, Q, R, ensemble, observations, rng, *,
                        exact_obs_cov=False):
    """The compiled per-step path: the backend "numba" with ``whole_run=False``."""
    return filters.assimilate(method, transition, H, Q, R, ensemble, observations, rng,
                              exact_obs_cov=exact_obs_cov, backend="numba", whole_run=False)


def assimilate_numpy(method, transition, H, Q, R, ensemble, observations, rng, *,
                     exact_obs_cov=False):
    return filters.assimilate(method, transition, H, Q, R, ensemble, observations, rng,
                              exact_obs_cov=exact_obs_cov)


# ------------------------------------------------------- the plain vectorized numpy baseline


def plain_filter(method, arm, dt, H, Q, R, ensemble, observations, rng, *, exact_obs_cov=False):
    """The paper's filters, one numpy expression per equation, no tricks. Returns the means.

    Deliberately independent of armlib.filters and armlib.algebra (its own analyses, the
    paper's SVD form): a baseline, and a second derivation. The transition is the model's own
    (armlib.arm.rk4_arm, numpy on the whole (N, 4) ensemble, free arm).
    """
    x = np.array(ensemble, dtype=float)
    n_members = x.shape[0]
    lq, lr = filters.noise_factor(Q), filters.noise_factor(R)
    means = np.empty((len(observations), x.shape[1]))
    for k, z in enumerate(observations):
        x = rk4_arm(x, arm, dt) + rng.standard_normal((n_members, lq.shape[1])) @ lq.T  # 9
        v = rng.standard_normal((n_members, lr.shape[1])) @ lr.T
        xm = x.mean(axis=0)                                                      # eq. 10
        a = x - xm
        if method == "enkf":
            p = a.T @ a / (n_members - 1)                                        # eq. 11
            zp = z + v                                                           # eq. 12
            gain = p @ H.T @ np.linalg.inv(H @ p @ H.T + R)                      # eq. 13
            x = x + (zp - x @ H.T) @ gain.T                                      # eq. 14
        else:
            s = a @ H.T                                                          # eq. 28
            e = v - v.mean(axis=0)
            c = s.T @ s + (e.T @ e if not exact_obs_cov else (n_members - 1) * R)
            xm = xm + np.linalg.solve(c, z - H @ xm) @ s.T @ a                   # eq. 29
            lam, u = np.linalg.eigh(c)                                           # eq. 30
            x2 = np.diag(lam ** -0.5) @ u.T @ s.T                                # eq. 31
            _, sig, v2t = np.linalg.svd(x2, full_matrices=False)                 # eq. 32
            a = a - v2t.T @ np.diag(1 - np.sqrt(np.clip(1 - sig ** 2, 0, None))) @ v2t @ a
            x = xm + a                                                           # eq. 34
        means[k] = x.mean(axis=0)                                                # eq. 15
    return means


def filterpy_filter(arm, transition, H, Q, R, ensemble, observations):
    """filterpy 2.0.0's EnsembleKalmanFilter (stochastic EnKF, Python loop over members)."""
    from filterpy.kalman import EnsembleKalmanFilter

    np.random.seed(0)  # noqa: NPY002 (filterpy draws from numpy's global generator)
    f = EnsembleKalmanFilter(x=ensemble.mean(0), P=np.cov(ensemble.T), dim_z=H.shape[0],
                             dt=transition.dt, N=ensemble.shape[0], hx=lambda s: H @ s,
                             fx=lambda s, _dt: transition(s, 0))
    f.sigmas = np.array(ensemble, dtype=float)
    f.Q, f.R = np.array(Q, dtype=float), np.array(R, dtype=float)
    means = np.empty((len(observations), ensemble.shape[1]))
    for k, z in enumerate(observations):
        f.predict()
        f.update(z)
        means[k] = f.x
    return means


# ------------------------------------------------------------------------------ measuring


class Problem:
    """The free arm's truth and first guess for given seeds (one seed: single run)."""

    def __init__(self, setup, n_members, seeds, steps):
        self.setup, self.sc = setup, setup.scenario("free")
        pairs = [generators(s) for s in seeds]
        truth = simulate(self.sc, setup.noise, [p[0] for p in pairs])
        self.ens = np.stack([first_guess(truth.z[i, 0], setup.noise, n_members, p[1])
                             for i, p in enumerate(pairs)])
        self.rngs = [p[1] for p in pairs]
        self.obs = truth.z[:, 1:steps + 1]
        self.single = len(seeds) == 1
        self.exact = setup.filter.sr_obs_cov == "exact"

    def args(self, steps):
        n = self.setup.noise
        rngs = copy.deepcopy(self.rngs)
        if self.single:
            return (self.sc.transition, n.H, n.Q, n.R, self.ens[0], self.obs[0, :steps],
                    rngs[0])
        return self.sc.transition, n.H, n.Q, n.R, self.ens, self.obs[:, :steps], rngs


def median_seconds(fn, repeats):
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return statistics.median(times), min(times)


def per_step_us(fn, steps, repeats, runs=1):
    med, best = median_seconds(fn, repeats)
    return {"median_us": 1e6 * med / steps / runs, "min_us": 1e6 * best / steps / runs,
            "steps": steps, "repeats": repeats}


def alternating_us(fns, steps, repeats, runs=1):
    """{name: per_step_us-like figures} of fns (name -> (callable, steps)), measured in
    alternating rounds (each round runs every fn once), so that a busy spell of the machine
    falls on all of them alike; ``min_us``, the best round, is the least disturbed figure."""
    times = {name: [] for name in fns}
    for _ in range(repeats):
        for name, (fn, _steps) in fns.items():
            start = time.perf_counter()
            fn()
            times[name].append(time.perf_counter() - start)
    return {name: {"median_us": 1e6 * statistics.median(t) / fns[name][1] / runs,
                   "min_us": 1e6 * min(t) / fns[name][1] / runs, "steps": fns[name][1],
                   "repeats": repeats} for name, t in times.items()}


def floor_us(setup, n_members, repeats, exact):
    """The floor of one step at N members, per step (us, best of ``repeats``): the arm's RK4
    of the members alone (the compiled rows kernel), the step's normal draws alone (the whole
    run's compiled draws, a chunk at a time) and each method's analysis (with the mean, spread
    and finiteness checks) alone."""
    from numba import typeof, types

    from armlib.compiled import stepper, whole_run
    from armlib.compiled.arm import RK4_SIG, cached_parameters, rk4_rows
    from armlib.compiled.jit import compiled as compile_once

    sc, noise = setup.scenario("free"), setup.noise
    rng = np.random.default_rng(0)
    x0 = sc.x0 + rng.standard_normal((n_members, 4)) * [0.05, 0.05, 1.0, 1.0]
    prm, tau, w = cached_parameters(sc.arm), np.zeros((3, 2)), np.zeros((n_members, 4))
    q = filters.noise_factor(noise.Q).shape[1]
    r = filters.noise_factor(noise.R).shape[1]
    v = rng.standard_normal((n_members, r)) @ filters.noise_factor(noise.R).T
    z, H, R = x0[0, :2] + 0.01, np.array(noise.H, float), np.array(noise.R, float)
    # each kernel in the signature the library calls it with (arrays of layout 'A'), so that
    # the cache serves it: a call from here with C-contiguous arrays would compile it again
    rk4 = compile_once(rk4_rows, RK4_SIG)
    step = compile_once(stepper._step, stepper._STEP_SIG)
    x, mean, spread = x0.copy(), np.empty(4), np.empty(4)
    draw_w, draw_v = np.empty((filters.NOISE_CHUNK, n_members, q)), np.empty(
        (filters.NOISE_CHUNK, n_members, r))
    g = np.random.default_rng(1)
    draw = compile_once(whole_run._draw, (typeof(g), types.Array(types.float64, 3, "A"),
                                          types.int64))  # as run_member calls it
    reps = max(1, 20_000 // n_members)

    def best(fn, per_call_steps):
        fn()  # the first call: buffers touched, kernels loaded
        out = []
        for _ in range(repeats):
            start = time.perf_counter()
            fn()
            out.append(time.perf_counter() - start)
        return 1e6 * min(out) / per_call_steps

    def rk4_only():
        for _ in range(reps):
            rk4(x, x, w, 0, n_members, sc.dt, tau, prm, True)

    def draws_only():
        for _ in range(max(1, reps // filters.NOISE_CHUNK)):
            draw(g, draw_w, filters.NOISE_CHUNK)
            draw(g, draw_v, filters.NOISE_CHUNK)

    x3, w3, v3, z2 = x[None], w[None], v[None], z[None]  # a batch of one ensemble
    mean2, spread2 = mean[None], spread[None]

    def analysis_only(sr):
        for _ in range(reps):
            np.copyto(x, x0)
            step(x3, w3, v3, z2, H, R, tau, prm, sc.dt, stepper.NO_FORECAST, sr, exact, mean2,
                 spread2)

    def copy_only():
        for _ in range(reps):
            np.copyto(x, x0)

    out = {"N": n_members, "rk4_us": best(rk4_only, reps),
           "draws_us": best(draws_only, max(1, reps // filters.NOISE_CHUNK) *
                            filters.NOISE_CHUNK),
           "draws_per_step": n_members * (q + r)}
    copy = best(copy_only, reps)
    out["analysis_us"] = {m: max(0.0, best(lambda sr=sr: analysis_only(sr), reps) - copy)
                          for m, sr in (("enkf", False), ("enkf_sr", True))}
    out["total_us"] = {m: out["rk4_us"] + out["draws_us"] + a
                       for m, a in out["analysis_us"].items()}
    return out


def warm_up(setup):
    p = Problem(setup, 8, [0], 3)
    for method in METHODS:
        assimilate_numba(method, *p.args(3))
        compiled.rk4_arm(np.zeros((2, 4)), setup.arm, 0.01)


def section_single(setup, cfg, out):
    n_members, steps, repeats = cfg["N"], cfg["steps"], cfg["repeats"]
    fp_steps = cfg["filterpy_steps"]
    p = Problem(setup, n_members, [cfg["seed"]], steps)
    n, sc = setup.noise, p.sc
    rows = {}
    for method in METHODS:
        ex = {"exact_obs_cov": p.exact}
        fns = {
            "numba": (lambda m=method, ex=ex: assimilate_numba(m, *p.args(steps), **ex),
                      steps),
            "per_step": (lambda m=method, ex=ex: assimilate_per_step(m, *p.args(steps), **ex),
                         steps),
            "numpy": (lambda m=method, ex=ex: assimilate_numpy(m, *p.args(steps), **ex), steps),
            "plain_numpy": (
                lambda m=method, ex=ex: plain_filter(m, sc.arm, sc.dt, n.H, n.Q, n.R, p.ens[0],
                                                     p.obs[0, :steps], np.random.default_rng(0),
                                                     **ex), steps),
        }
        if method == "enkf":  # filterpy has the stochastic EnKF only
            fns["filterpy"] = (lambda: filterpy_filter(sc.arm, sc.transition, n.H, n.Q, n.R,
                                                       p.ens[0], p.obs[0, :fp_steps]), fp_steps)
        r = alternating_us(fns, steps, repeats)
        base = r["numba"]["min_us"]
        r["ratios"] = {f"{k}_over_numba": v["min_us"] / base for k, v in r.items()
                       if k != "numba"}
        rows[method] = r
        # a sanity check that the numba path is the numpy path, on this very problem
        a = assimilate_numba(method, *p.args(min(steps, 50)), **ex).mean
        b = assimilate_numpy(method, *p.args(min(steps, 50)), **ex).mean
        r["max_rel_diff_vs_numpy"] = float(np.abs(a - b).max() / np.abs(b).max())
        c = assimilate_per_step(method, *p.args(min(steps, 50)), **ex).mean
        r["equal_to_per_step"] = bool(np.array_equal(a, c))
    floor = floor_us(setup, n_members, max(3, repeats), p.exact)
    out["single"] = {"N": n_members, "steps": steps, "filterpy_steps": fp_steps,
                     "methods": rows, "floor": floor}
    print(f"\nsingle run, free arm, N = {n_members}, {steps} steps "
          f"(filterpy {fp_steps}), alternating rounds; us per step, best (median)")
    names = ["numba", "per_step", "numpy", "plain_numpy", "filterpy"]
    print(f"{'method':9s}" + "".join(f"{k:>20s}" for k in names))
    for method, r in rows.items():
        cells = [f"{r[k]['min_us']:10.1f} ({r[k]['median_us']:6.1f})" if k in r else
                 f"{'-':>19s}" for k in names]
        print(f"{method:9s}" + "".join(f"{c:>20s}" for c in cells))
    for method, r in rows.items():
        print(f"{method:9s} ratios: " + ", ".join(f"{k} {v:.1f}x" for k, v in
                                                   r["ratios"].items())
              + f"; numba vs numpy max rel diff {r['max_rel_diff_vs_numpy']:.1e}, "
              f"numba {'==' if r['equal_to_per_step'] else '!='} per_step (bits)")
    for method in floor["total_us"]:
        r = rows[method]
        print(f"{method:9s} floor per step: RK4 {floor['rk4_us']:.1f} + draws "
              f"{floor['draws_us']:.1f} ({floor['draws_per_step']} normals) + analysis "
              f"{floor['analysis_us'][method]:.1f} = {floor['total_us'][method]:.1f} us; "
              f"the whole run {r['numba']['min_us']:.1f} us")


def _scaling_point(method, n_members, steps, repeats, trace):
    setup = params.load(ROOT / "params")
    warm_up(setup)
    p = Problem(setup, n_members, [1], steps)
    ex = {"exact_obs_cov": p.exact}
    r = per_step_us(lambda: assimilate_numba(method, *p.args(steps), **ex), steps, repeats)
    if trace:
        args = p.args(steps)
        tracemalloc.start()
        assimilate_numba(method, *args, **ex)
        r["peak_traced_bytes"] = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
    return r


def section_scaling(setup, cfg, out):
    res = {}
    for method in METHODS:
        res[method] = {}
        for n_members, steps in cfg["scaling"]:
            res[method][n_members] = _scaling_point(method, n_members, steps, cfg["repeats"],
                                                    True)
    growth = {}
    lo, hi = cfg["growth_from"], cfg["growth_to"]
    for method in METHODS:
        t_lo, t_hi = res[method][lo]["min_us"], res[method][hi]["min_us"]
        m_lo, m_hi = res[method][lo]["peak_traced_bytes"], res[method][hi]["peak_traced_bytes"]
        growth[method] = {"time_ratio": t_hi / t_lo, "n_ratio": hi / lo,
                          "exponent": float(np.log(t_hi / t_lo) / np.log(hi / lo)),
                          "memory_ratio": m_hi / m_lo}
    out["scaling"] = {"points": {m: {str(k): v for k, v in r.items()} for m, r in res.items()},
                      "growth": growth, "from": lo, "to": hi}
    print("\nscaling, numba path: us per step, best of the repeats; peak traced memory "
          "(tracemalloc)")
    print(f"{'N':>8s}" + "".join(f"{m + ' us':>14s}{m + ' MB':>12s}{'B/member':>10s}"
                                   for m in METHODS))
    for n_members, _ in cfg["scaling"]:
        cells = ""
        for m in METHODS:
            r = res[m][n_members]
            cells += (f"{r['min_us']:14.1f}{r['peak_traced_bytes'] / 1e6:12.2f}"
                      f"{r['peak_traced_bytes'] / n_members:10.0f}")
        print(f"{n_members:8d}" + cells)
    for m, g in growth.items():
        print(f"{m:9s} N {lo} -> {hi}: time x{g['time_ratio']:.1f} for N x{g['n_ratio']:.0f} "
              f"(exponent {g['exponent']:.3f}), memory x{g['memory_ratio']:.1f}")


def section_batch(setup, cfg, out):
    n_batch, n_members, steps, repeats = cfg["B"], cfg["batch_N"], cfg["batch_steps"], \
        cfg["repeats"]
    p = Problem(setup, n_members, list(range(n_batch)), steps)
    np_steps = cfg["batch_numpy_steps"]
    rows = {}
    for method in METHODS:
        ex = {"exact_obs_cov": p.exact}
        rows[method] = alternating_us({
            "numba": (lambda m=method, ex=ex: assimilate_numba(m, *p.args(steps), **ex),
                      steps),
            "per_step": (lambda m=method, ex=ex: assimilate_per_step(m, *p.args(steps), **ex),
                         steps),
            "numpy": (lambda m=method, ex=ex: assimilate_numpy(m, *p.args(np_steps), **ex),
                      np_steps),
        }, steps, repeats, n_batch)
    out["batch"] = {"B": n_batch, "N": n_members, "steps": steps, "numpy_steps": np_steps,
                    "threads": compiled.threads.THREADS, "methods": rows}
    print(f"\nbatched, B = {n_batch} seeds x N = {n_members}, {steps} steps "
          f"(numpy {np_steps}), {compiled.threads.THREADS} threads, alternating rounds: us per "
          "run-step, best (median)")
    for method, r in rows.items():
        print(f"{method:9s} " + "   ".join(f"{k} {v['min_us']:8.1f} ({v['median_us']:.1f})"
                                          for k, v in r.items()))


# --------------------------------------------------------------- the online estimator


def _wait_until(t: float) -> None:
    """Sleep, then spin, until time.perf_counter() reaches t (the sleep's wake-up is late by
    up to ~0.1 ms: it ends 0.3 ms early)."""
    ahead = t - time.perf_counter()
    if ahead > 3e-4:
        time.sleep(ahead - 3e-4)
    while time.perf_counter() < t:
        pass


def _online_three_links(setup, cfg):
    """The online step's latency (median, p99, max over ``online_steps`` steps, us) on the
    three-link human arm (params' ``human``, its free motion from rest at a bent posture, its
    three angles measured, the compiled chain RK4 as the transition), per method."""
    from armlib.chain import ChainTransition
    from armlib.compiled.chain import rk4_chain
    from armlib.online import Estimator
    from armlib.scenario import Noise, make_free

    n_members, steps = cfg["online_N"], cfg["online_steps"]
    arm, dt = setup.human_arm, setup.dt
    sc = make_free(arm, [0.3, 1.2, 0.2], [0.5, -0.5, 1.0], dt, (steps + 1) * dt)
    noise = Noise.for_joints(arm.n)
    truth_rng, filter_rng = generators(cfg["seed"])
    truth = simulate(sc, noise, truth_rng)
    transition = ChainTransition(arm, dt, None, rk4=rk4_chain)
    rows = {}
    for method in METHODS:
        est = Estimator(method, transition, noise, n_members, copy.deepcopy(filter_rng),
                        truth.z[0], backend="numba")
        for k in range(min(50, steps)):  # warm
            est.step(truth.z[1 + k])
        est.reset()
        lat = np.empty(steps)
        for k in range(steps):
            start = time.perf_counter_ns()
            est.step(truth.z[1 + k])
            lat[k] = (time.perf_counter_ns() - start) / 1e3
        rows[method] = {"median_us": float(np.median(lat)),
                        "p99_us": float(np.percentile(lat, 99)), "max_us": float(lat.max()),
                        "steps": steps}
    return {"links": arm.n, "N": n_members, "methods": rows}


def section_online(setup, cfg, out):
    """The online estimator's latency per step and a simulated 1 kHz loop's deadline misses."""
    from armlib.online import Estimator

    n_members, steps, loop_steps = cfg["online_N"], cfg["online_steps"], cfg["online_loop"]
    period = 1e-3
    sc = setup.scenario("free", (max(steps, loop_steps) + 1) * setup.scenario("free").dt)
    truth_rng, filter_rng = generators(cfg["seed"])
    truth = simulate(sc, setup.noise, truth_rng)
    z = truth.z[1:]
    rows = {}
    for method in METHODS:
        est = Estimator(method, sc.transition, setup.noise, n_members,
                        copy.deepcopy(filter_rng), truth.z[0], backend="numba")
        for k in range(min(200, steps)):  # warm: kernels loaded, buffers touched
            est.step(z[k])
        est.reset()
        lat, cpu = np.empty(steps), np.empty(steps)
        for k in range(steps):
            cpu_start = time.thread_time_ns()  # this thread's CPU time: not while preempted
            start = time.perf_counter_ns()
            est.step(z[k])
            lat[k] = (time.perf_counter_ns() - start) / 1e3
            cpu[k] = (time.thread_time_ns() - cpu_start) / 1e3
        est.reset()
        lat_idle = np.empty(steps)  # the same with idle() between the steps (not timed)
        for k in range(steps):
            est.idle()
            start = time.perf_counter_ns()
            est.step(z[k])
            lat_idle[k] = (time.perf_counter_ns() - start) / 1e3
        est.reset()
        misses, late_start, worst = 0, 0, 0.0
        t0 = time.perf_counter() + 0.01
        for k in range(loop_steps):
            tick = t0 + k * period
            _wait_until(tick)
            begun = time.perf_counter()
            est.step(z[k])
            end = time.perf_counter()
            est.idle()  # the next step's draws, in the time left until the next tick
            late_start += begun - tick > period  # the previous step ran over this tick
            misses += end > tick + period
            worst = max(worst, end - tick)
        rows[method] = {"median_us": float(np.median(lat)),
                        "p99_us": float(np.percentile(lat, 99)),
                        "max_us": float(lat.max()), "mean_us": float(lat.mean()),
                        "steps": steps,
                        "cpu": {"median_us": float(np.median(cpu)),
                                "p99_us": float(np.percentile(cpu, 99)),
                                "max_us": float(cpu.max())},
                        "with_idle": {"median_us": float(np.median(lat_idle)),
                                      "p99_us": float(np.percentile(lat_idle, 99)),
                                      "max_us": float(lat_idle.max())},
                        "loop": {"rate_hz": 1 / period, "steps": loop_steps, "misses": misses,
                                 "late_starts": late_start,
                                 "worst_finish_after_tick_us": 1e6 * worst}}
    three = _online_three_links(setup, cfg)
    out["online"] = {"N": n_members, "links": 2, "backend": "numba", "methods": rows,
                     "three_links": three, "load_avg": os.getloadavg()}
    print(f"\nonline estimator, Estimator(backend='numba').step(z), two links, N = {n_members}: "
          f"latency per step over {steps} steps (us), and a simulated 1 kHz loop of "
          f"{loop_steps} steps; load average {os.getloadavg()[0]:.2f} (cpu: the step's own CPU "
          "time, what a preempted step's latency would be on a free core)")
    print(f"{'method':22s}{'median':>9s}{'p99':>9s}{'max':>10s}{'cpu p99':>9s}   "
          "1 kHz loop (with idle())")
    for method, r in rows.items():
        lp, idle = r["loop"], r["with_idle"]
        print(f"{method + ' step':22s}{r['median_us']:9.1f}{r['p99_us']:9.1f}{r['max_us']:10.1f}"
              f"{r['cpu']['p99_us']:9.1f}   {lp['misses']} of {lp['steps']} deadlines missed, "
              f"worst finish {lp['worst_finish_after_tick_us']:.0f} us after its tick")
        print(f"{method + ' step after idle()':22s}{idle['median_us']:9.1f}{idle['p99_us']:9.1f}"
              f"{idle['max_us']:10.1f}")
    for method, r in out["online"]["three_links"]["methods"].items():
        print(f"{method + ' step, 3 links':22s}{r['median_us']:9.1f}{r['p99_us']:9.1f}"
              f"{r['max_us']:10.1f}   (the human arm, compiled chain RK4)")


# ------------------------------------------------------------------------ the explorer


def _explorer_values(base, quick):
    """Per control, the values an update cycles through (a slider moved back and forth)."""
    d = base.duration
    return {"scenario": ["reach", "free"],
            "methods": [("enkf_sr", "enkf"), ("enkf", "enkf_sr")],
            "ensemble_size": [base.ensemble_size - 20, base.ensemble_size,
                              base.ensemble_size + 20],
            "r_sd": [0.004, 0.005, 0.006], "q_sd": [0.0008, 0.001, 0.0012],
            "guess_omega_sd": [0.8, 1.0, 1.2], "dt": [0.005, 0.01, 0.0125],
            "duration": [d - 0.1 * (1 + 9 * (not quick)), d, d + 0.1 * (1 + 9 * (not quick))],
            "seed": list(range(2, 102))}


def section_explorer(setup, cfg, out):
    """The explorer's update end to end (``explorer.View.update``: the controls checked, both
    methods run on one seed, the figure redrawn and rendered to PNG), per control, from the
    defaults (the free arm, enkf against enkf_sr, N = 300, 10 s)."""
    import dataclasses

    from armlib.pipeline import explorer

    base = explorer.defaults(setup)
    if cfg["explorer_duration"] is not None:
        base = dataclasses.replace(base, duration=cfg["explorer_duration"],
                                   ensemble_size=cfg["N"])
    view = explorer.View(setup)
    assert view.update(base), view.message  # warm: kernels loaded, the figure drawn once
    repeats = cfg["explorer_repeats"]
    rows = {}
    for control, values in _explorer_values(base, cfg["explorer_duration"] is not None).items():
        total, cpu, runs = [], [], []
        full_before = view.plot.full_draws
        for k in range(repeats):
            v = values[k % len(values)]
            change = ({"method_a": v[0], "method_b": v[1]} if control == "methods"
                      else {control: v})
            c = dataclasses.replace(base, **change)
            start, cpu_start = time.perf_counter(), time.process_time()
            ok = view.update(c)
            total.append(time.perf_counter() - start)
            cpu.append(time.process_time() - cpu_start)
            assert ok, view.message
            runs.append(view.answer.seconds)
        rows[control] = {"median_s": statistics.median(total), "max_s": max(total),
                         "cpu_median_s": statistics.median(cpu),
                         "runs_median_s": statistics.median(runs), "updates": repeats,
                         "full_draws": view.plot.full_draws - full_before}
        assert view.update(base)
    drawing = {}  # the drawing alone (the last answer's data set, rendered to PNG)
    for name, full in (("blit_png_s", False), ("full_draw_png_s", True)):
        times = []
        for _ in range(5):
            start = time.perf_counter()
            view.plot.draw(view.answer)
            view.plot.render(full=full)
            times.append(time.perf_counter() - start)
        drawing[name] = statistics.median(times)
    out["explorer"] = {"N": base.ensemble_size, "duration": base.duration,
                       "steps": round(base.duration / base.dt), "controls": rows, **drawing,
                       "load_avg": os.getloadavg()}
    print(f"\nexplorer: View.update end to end (checks, both methods, figure, PNG), "
          f"{repeats} updates per control from N = {base.ensemble_size}, {base.duration:g} s; "
          f"load average {os.getloadavg()[0]:.2f}")
    print(f"{'control':18s}{'median':>10s}{'max':>10s}{'CPU median':>12s}{'runs alone':>12s}"
          f"{'full draws':>12s}  (s; runs alone: both methods' experiment.run, wall; full "
          "draws: updates that drew the axes anew)")
    for control, r in rows.items():
        print(f"{control:18s}{r['median_s']:10.3f}{r['max_s']:10.3f}{r['cpu_median_s']:12.3f}"
              f"{r['runs_median_s']:12.3f}{r['full_draws']:7d} of {r['updates']}")
    print(f"the drawing alone to PNG: {drawing['blit_png_s']:.3f} s over a kept background, "
          f"{drawing['full_draw_png_s']:.3f} s drawn in full (new axis limits)")


# ------------------------------------------------------------------------ against DAPPER


def _dapper():
    """DAPPER's modules (mods, da_methods, stats, version), or the reason it is not there."""
    import contextlib
    import io

    os.environ.setdefault("MPLBACKEND", "Agg")
    try:
        with contextlib.redirect_stdout(io.StringIO()):  # its notice about live plotting
            import dapper
            import dapper.da_methods as da
            import dapper.mods as modelling
            import dapper.stats
            from dapper.dpr_config import rc
            from dapper.tools import progressbar
    except Exception as exc:  # noqa: BLE001 (any failure to import means: not available)
        return f"{type(exc).__name__}: {exc}"
    rc.liveplotting = False
    progressbar.disable_progbar = True
    return modelling, da, dapper.stats, dapper.__version__


def dapper_hmm(modelling, sc, noise, truth, steps):
    """The arm as a DAPPER HiddenMarkovModel, with armlib's truth and observations (xx, yy).

    DAPPER adds sqrt(dt) * N(0, C) per step: C = Q / dt gives the same per-step noise Q. Its
    first guess is drawn from the same distribution as armlib's (first_guess)."""
    center = np.linalg.pinv(noise.H) @ truth.z[0]
    H = np.array(noise.H, dtype=float)
    dyn = {"M": 4, "model": lambda E, t, dt: rk4_arm(E, sc.arm, dt),
           "noise": modelling.GaussRV(C=np.diag(noise.Q) / sc.dt, M=4)}
    obs = {"M": H.shape[0], "model": lambda E: E @ H.T, "noise": modelling.GaussRV(C=noise.R)}
    hmm = modelling.HiddenMarkovModel(dyn, obs, modelling.Chronology(dt=sc.dt, dko=1, K=steps),
                                      modelling.GaussRV(mu=center, C=noise.guess_sigma ** 2))
    return hmm, truth.x[:steps + 1], truth.z[1:steps + 1]


def _dapper_point(setup, cfg, modelling, da, n_members, steps, sqrt):
    """armlib's numba path and DAPPER's EnKF ('Sqrt' too if ``sqrt``) at N members."""
    p = Problem(setup, n_members, [cfg["seed"]], steps)
    truth = simulate(p.sc, setup.noise, generators(cfg["seed"])[0])
    hmm, xx, yy = dapper_hmm(modelling, p.sc, setup.noise, truth, steps)
    ex = {"exact_obs_cov": p.exact}
    fns = {"armlib_enkf": (lambda: assimilate_numba("enkf", *p.args(steps), **ex), steps),
           "armlib_enkf_sr": (lambda: assimilate_numba("enkf_sr", *p.args(steps), **ex), steps),
           "dapper_pertobs": (lambda: da.EnKF("PertObs", N=n_members).assimilate(hmm, xx, yy),
                              steps)}
    if sqrt:
        fns["dapper_sqrt"] = (lambda: da.EnKF("Sqrt", N=n_members).assimilate(hmm, xx, yy),
                              steps)
    r = alternating_us(fns, steps, cfg["repeats"])
    r["pertobs_over_enkf"] = r["dapper_pertobs"]["min_us"] / r["armlib_enkf"]["min_us"]
    if sqrt:
        r["sqrt_over_enkf_sr"] = r["dapper_sqrt"]["min_us"] / r["armlib_enkf_sr"]["min_us"]
    return r


def section_dapper(setup, cfg, out):
    found = _dapper()
    if isinstance(found, str):
        out["dapper"] = {"skipped": found}
        print(f"\nDAPPER: skipped, not importable ({found}); see this file's docstring to "
              "install it aside")
        return
    modelling, da, dstats, version = found
    dstats.Stats.assess = lambda self, *a, **k: None  # its statistics off: the filter alone
    rows = {str(n_members): _dapper_point(setup, cfg, modelling, da, n_members, steps, sqrt)
            for n_members, steps, sqrt in cfg["dapper"]}
    out["dapper"] = {"version": version, "statistics": "off (Stats.assess a no-op)",
                     "points": rows}
    print(f"\nDAPPER {version} EnKF (its statistics off) on the same arm, truth and noise, "
          "alternating rounds: us per step, best (median)")
    for n_members, r in rows.items():
        cells = "   ".join(f"{k} {v['min_us']:9.1f} ({v['median_us']:.1f})" for k, v in r.items()
                           if isinstance(v, dict))
        ratios = f"PertObs / enkf {r['pertobs_over_enkf']:.1f}x" + (
            f", Sqrt / enkf_sr {r['sqrt_over_enkf_sr']:.1f}x" if "sqrt_over_enkf_sr" in r else "")
        print(f"N = {n_members:>5s}: {cells}\n          {ratios}")


# ----------------------------------------------------------------- the whole pipeline
_CATEGORIES = (("simulation and filtering", ("experiment.run(", "experiment.monte_carlo(",
                                             "monte_carlo_means(")),
               ("recording", ("write_recording",)))


def _split(out_dir: Path, timings: dict) -> dict:
    """Seconds of work per category, from the executed notebooks' cell durations."""
    split = {"kernel start-up and papermill": 0.0, "simulation and filtering": 0.0,
             "recording": 0.0, "figures, tables, outputs": 0.0, "report rendering": 0.0}
    for folder, seconds in timings["executions"].items():
        if folder == "report":
            split["report rendering"] += seconds
            continue
        notebook = next((out_dir / folder).glob("*.ipynb"))
        cells = json.loads(notebook.read_text())["cells"]
        inside = 0.0
        for cell in cells:
            d = (cell.get("metadata", {}).get("papermill", {}) or {}).get("duration") or 0.0
            inside += d
            src = "".join(cell.get("source", ""))
            kind = next((k for k, keys in _CATEGORIES if any(x in src for x in keys)),
                        "figures, tables, outputs")
            split[kind] += d
        split["kernel start-up and papermill"] += seconds - inside
    return split


def execution_groups(timings: dict) -> dict[str, float]:
    """Seconds per group of executions (the first part of each output folder: runs, mc,
    study, dof, calibration, closedloop, timing, report), largest first."""
    groups: dict[str, float] = {}
    for folder, seconds in timings["executions"].items():
        key = folder.split("/")[0]
        groups[key] = groups.get(key, 0.0) + seconds
    return dict(sorted(groups.items(), key=lambda kv: -kv[1]))


def section_pipeline(setup, cfg, out):
    """A full `make report` from a warm environment into a fresh folder, then a no-op one."""
    import subprocess

    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        extra = []
        params_dir = ROOT / "params"
        if cfg.get("pipeline_quick"):
            params_dir = write_quick_copy(ROOT / "params", tmp / "params")
            extra = ["--duration", "1"]
        cmd = [sys.executable, "-m", "armlib.pipeline", "report", "--params", str(params_dir),
               "--out", str(tmp / "reports"), *extra]
        start = time.perf_counter()
        subprocess.run(cmd, check=True, capture_output=True, cwd=ROOT)
        full = time.perf_counter() - start
        start = time.perf_counter()
        subprocess.run(cmd, check=True, capture_output=True, cwd=ROOT)
        noop = time.perf_counter() - start
        out["pipeline"] = pipeline_summary(tmp / "reports", full, noop, quick=bool(extra))


def pipeline_summary(reports: Path, full: float, noop: float, *, quick: bool) -> dict:
    """The bench's record of a build into ``reports`` (full and no-op wall seconds given):
    its executions, the work per category and the study's executions per minute; printed."""
    timings = json.loads((reports / "timings.json").read_text())
    split = _split(reports, timings)
    study = [v for k, v in timings["executions"].items() if k.startswith("study/")]
    print(f"\nmake report, warm environment: full rebuild {full:.1f} s wall "
          f"({len(timings['executions'])} executions, {timings['jobs']} at a time), "
          f"nothing changed {noop:.2f} s")
    total = sum(split.values())
    for k, v in split.items():
        print(f"  {k:32s} {v:7.1f} s of work ({100 * v / total:4.1f} %)")
    groups = execution_groups(timings)
    print("  by execution group (seconds of the executions, their share):")
    whole = sum(groups.values())
    for k, v in groups.items():
        print(f"    {k:30s} {v:7.1f} s ({100 * v / whole:4.1f} %)")
    return {"full_seconds": full, "noop_seconds": noop, "quick": quick,
            "executions": len(timings["executions"]), "jobs": timings["jobs"],
            "work_seconds": split, "group_seconds": groups,
            "study": {"executions": len(study), "seconds": sum(study),
                      "per_minute": 60 * len(study) / max(sum(study), 1e-9)}}


def verdicts(out):
    lines = []

    def check(name, ok, detail):
        lines.append({"target": name, "pass": bool(ok), "detail": detail})

    if "single" in out:
        for m, r in out["single"]["methods"].items():
            t = r["numba"]["min_us"]
            floor = out["single"]["floor"]["total_us"].get(m)
            check(f"{m} step <= {TARGET_STEP_US:g} us (N = {out['single']['N']}, best round)",
                  t <= TARGET_STEP_US, f"{t:.1f} us" + (f" (floor {floor:.1f} us)"
                                                        if floor is not None else ""))
            sp = r["ratios"]["plain_numpy_over_numba"]
            check(f"{m} >= {TARGET_SPEEDUP:g}x the plain numpy baseline", sp >= TARGET_SPEEDUP,
                  f"{sp:.1f}x ({r['plain_numpy']['min_us']:.1f} us vs {t:.1f} us)")
    if "batch" in out:
        for m, r in out["batch"]["methods"].items():
            t = r["numba"]["min_us"]
            check(f"{m} batched <= {TARGET_BATCH_US:g} us per run-step (B = "
                  f"{out['batch']['B']}, best round)", t <= TARGET_BATCH_US, f"{t:.1f} us")
    if "dapper" in out and "points" in out["dapper"]:
        for n_members, r in out["dapper"]["points"].items():
            want = TARGET_DAPPER.get(int(n_members))
            if want is not None:
                got = r["pertobs_over_enkf"]
                check(f"enkf >= {want:g}x DAPPER {out['dapper']['version']} EnKF PertObs "
                      f"(N = {n_members})", got >= want,
                      f"{got:.1f}x ({r['dapper_pertobs']['min_us']:.1f} us vs "
                      f"{r['armlib_enkf']['min_us']:.1f} us)")
    if "scaling" in out:
        for m, g in out["scaling"]["growth"].items():
            limit = TARGET_GROWTH * g["n_ratio"]
            check(f"{m} time grows <= {TARGET_GROWTH}x faster than N "
                  f"({out['scaling']['from']} -> {out['scaling']['to']})",
                  g["time_ratio"] <= limit, f"x{g['time_ratio']:.1f} (limit x{limit:.0f})")
            check(f"{m} memory linear in N", g["memory_ratio"] <= limit,
                  f"x{g['memory_ratio']:.1f} (limit x{limit:.0f})")
    if "online" in out:
        for m, r in out["online"]["methods"].items():
            lp = r["loop"]
            check(f"online {m} step p99 <= {TARGET_ONLINE_P99_US:g} us (N = "
                  f"{out['online']['N']}, two links, through the Python call)",
                  r["p99_us"] <= TARGET_ONLINE_P99_US,
                  f"{r['p99_us']:.1f} us (median {r['median_us']:.1f}, max {r['max_us']:.0f}; "
                  f"1 kHz loop: {lp['misses']} of {lp['steps']} deadlines missed)")
            idle = r["with_idle"]
            check(f"online {m} step p99 <= {TARGET_ONLINE_P99_US:g} us with idle() between "
                  "steps", idle["p99_us"] <= TARGET_ONLINE_P99_US,
                  f"{idle['p99_us']:.1f} us (median {idle['median_us']:.1f})")
    if "chain" in out:
        nlink.verdicts(out, check)
    if "explorer" in out:
        e = out["explorer"]
        worst = max(e["controls"].items(), key=lambda kv: kv[1]["median_s"])
        top = max(r["max_s"] for r in e["controls"].values())
        check(f"explorer update <= {TARGET_EXPLORER_S:g} s end to end (median of each control, "
              f"N = {e['N']}, {e['duration']:g} s)", worst[1]["median_s"] <= TARGET_EXPLORER_S,
              f"slowest median {worst[1]['median_s']:.3f} s ({worst[0]}), max {top:.3f} s, "
              f"load average {e['load_avg'][0]:.2f}")
    if "observations" in out:
        observations.verdicts(out, check)
    if "pipeline" in out:
        p = out["pipeline"]
        check("make report with nothing changed < 2 s", p["noop_seconds"] < 2.0,
              f"{p['noop_seconds']:.2f} s")
        if not p["quick"]:
            check("full warm rebuild, the study, the multi-DOF study and the closed loop "
                  "included, <= 7 minutes", p["full_seconds"] <= 420.0,
                  f"{p['full_seconds']:.1f} s")
    return lines


FULL = {"N": 300, "steps": 1000, "filterpy_steps": 40, "repeats": 5, "seed": 1,
        "scaling": [(100, 1000), (1000, 1000), (10_000, 640), (100_000, 320)],
        "growth_from": 1000, "growth_to": 100_000,
        "B": 100, "batch_N": 300, "batch_steps": 200, "batch_numpy_steps": 50,
        "dapper": [(300, 200, True), (3000, 100, False)],
        "online_N": 300, "online_steps": 10_000, "online_loop": 10_000,
        "chain_N": 300, "chain_links": [2, 3, 4, 7, 12, 16], "chain_pinocchio_links": [3, 7],
        "chain_steps": {"compiled": 50, "numpy": 10, "pinocchio": 3},
        "chain_filter_steps": {"compiled": 50, "numpy": 10},
        "explorer_repeats": 20, "explorer_duration": None,
        "observations": [16, 40], "observations_N": 40, "observations_steps": 100,
        "pipeline_quick": False}
QUICK = {"N": 30, "steps": 20, "filterpy_steps": 3, "repeats": 1, "seed": 1,
         "scaling": [(100, 10), (1000, 10), (10_000, 5)],
         "growth_from": 1000, "growth_to": 10_000,
         "B": 4, "batch_N": 30, "batch_steps": 10, "batch_numpy_steps": 5,
         "dapper": [(30, 10, True)],
         "online_N": 30, "online_steps": 200, "online_loop": 100,
         "chain_N": 30, "chain_links": [2, 3, 7], "chain_pinocchio_links": [3, 7],
         "chain_steps": {"compiled": 2, "numpy": 1, "pinocchio": 1},
         "chain_filter_steps": {"compiled": 3, "numpy": 2},
         "explorer_repeats": 2, "explorer_duration": 0.5,
         "observations": [4], "observations_N": 10, "observations_steps": 5,
         "pipeline_quick": True}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="tiny sizes, one repeat (CI)")
    ap.add_argument("--section", action="append",
                    choices=["single", "scaling", "batch", "dapper", "observations", "online",
                             "chain",
                             "explorer", "pipeline"],
                    help="run only this section (repeatable); default: all")
    ap.add_argument("--repeats", type=int, help="override the number of repeats")
    ap.add_argument("--out", type=Path, default=ROOT / "reports" / "bench.json")
    ap.add_argument("--dapper-path", type=Path,
                    help="a folder DAPPER is installed in aside (pip install --target): "
                         "put on this process's path only, not on the pipeline's")
    a = ap.parse_args(argv)
    if a.dapper_path:
        sys.path.append(str(a.dapper_path.resolve()))
    cfg = dict(QUICK if a.quick else FULL)
    if a.repeats:
        cfg["repeats"] = a.repeats
    sections = a.section or ["single", "scaling", "batch", "dapper", "observations", "online",
                             "chain",
                             "explorer", "pipeline"]
    setup = params.load(ROOT / "params")
    start = time.perf_counter()
    warm_up(setup)
    date = time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())
    out = {"quick": a.quick, "date": date, "config": dict(cfg),
           "machine": {"python": platform.python_version(), "numpy": np.__version__,
                       "numba": __import__("numba").__version__, "cpus": os.cpu_count(),
                       "threads": compiled.threads.THREADS, "platform": platform.platform(),
                       "load_avg": os.getloadavg()},
           "warm_up_seconds": time.perf_counter() - start}
    print(f"armlib bench: assimilate(backend='numba'), "
          f"{compiled.threads.THREADS} threads, load average {os.getloadavg()[0]:.2f}"
          f"{' (quick)' if a.quick else ''}")
    sections_by_name = {
        "single": section_single, "scaling": section_scaling, "batch": section_batch,
        "dapper": section_dapper, "online": section_online, "explorer": section_explorer,
        "pipeline": section_pipeline,
        "chain": partial(nlink.section_chain, alternating_us=alternating_us),
        "observations": partial(observations.section_observations,
                                alternating_us=alternating_us, dapper=_dapper)}
    for name in sections:
        sections_by_name[name](setup, cfg, out)
    out["targets"] = verdicts(out)
    out["seconds"] = time.perf_counter() - start
    print()
    for v in out["targets"]:
        print(f"{'PASS' if v['pass'] else 'FAIL'}  {v['target']}: {v['detail']}")
    atomic.write_bytes(a.out, (json.dumps(out, indent=2) + "\n").encode())
    print(f"\nwrote {a.out.relative_to(ROOT) if a.out.is_relative_to(ROOT) else a.out} "
          f"({out['seconds']:.1f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
