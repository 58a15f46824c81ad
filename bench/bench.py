"""Benchmark of one assimilation step: armlib's compiled path against honest baselines.

    python bench/bench.py [--quick] [--section single|scaling|batch|pipeline ...] [--out PATH]

The arm's ``free`` scenario from params/, the paper's 300 members and 1000 steps. Sections:

- single:  time per step (transition + analysis, what ``assimilate`` does per step) of enkf and
           enkf_sr through armlib's compiled path ("fast") and its pure-numpy path, a plain
           vectorized numpy EnKF / EnKF-SR written here (one numpy expression per equation of
           the paper; the arm's RK4 is armlib.arm's, numpy, on the (N, 4) ensemble), and
           filterpy's EnsembleKalmanFilter (a Python loop over members: fewer steps, scaled
           per step); the ratios, measured in the same run.
- scaling: fast path time per step and peak traced memory at N = 100 .. 1e5, and the growth
           from N = 1e3 to 1e5.
- batch:   B seeds at once, (B, N, 4): time per run-step.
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
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from armlib import compiled, filters  # noqa: E402
from armlib.arm import rk4_arm  # noqa: E402
from armlib.experiment import generators  # noqa: E402
from armlib.pipeline import params  # noqa: E402
from armlib.scenario import first_guess, simulate  # noqa: E402

METHODS = tuple(filters.METHODS)
TARGET_STEP_US = 100.0       # one step, N = 300, single run
TARGET_SPEEDUP = 5.0         # against the plain vectorized numpy baseline
TARGET_BATCH_US = 50.0       # per run-step, batched
TARGET_GROWTH = 1.3          # t(1e5) / t(1e3) at most 1.3 x (1e5 / 1e3)

# ----------------------------------------------------------------- the two armlib paths
def assimilate_fast(method, transition, H, Q, R, ensemble, observations, rng, *,
                    exact_obs_cov=False):
    return filters.assimilate(method, transition, H, Q, R, ensemble, observations, rng,
                              exact_obs_cov=exact_obs_cov, backend="numba")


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
        self.exact = setup.options["filter"]["sr_obs_cov"] == "exact"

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


def warm_up(setup):
    p = Problem(setup, 8, [0], 3)
    for method in METHODS:
        assimilate_fast(method, *p.args(3))
        compiled.rk4_arm(np.zeros((2, 4)), setup.arm, 0.01)


def section_single(setup, cfg, out):
    n_members, steps, repeats = cfg["N"], cfg["steps"], cfg["repeats"]
    fp_steps = cfg["filterpy_steps"]
    p = Problem(setup, n_members, [cfg["seed"]], steps)
    n, sc = setup.noise, p.sc
    rows = {}
    for method in METHODS:
        ex = {"exact_obs_cov": p.exact}
        r = {
            "fast": per_step_us(lambda m=method, ex=ex: assimilate_fast(m, *p.args(steps), **ex),
                                steps, repeats),
            "numpy": per_step_us(lambda m=method, ex=ex: assimilate_numpy(m, *p.args(steps), **ex),
                                 steps, repeats),
            "plain_numpy": per_step_us(
                lambda m=method, ex=ex: plain_filter(m, sc.arm, sc.dt, n.H, n.Q, n.R, p.ens[0],
                                                     p.obs[0, :steps], np.random.default_rng(0),
                                                     **ex),
                steps, repeats),
        }
        if method == "enkf":  # filterpy has the stochastic EnKF only
            r["filterpy"] = per_step_us(
                lambda: filterpy_filter(sc.arm, sc.transition, n.H, n.Q, n.R, p.ens[0],
                                        p.obs[0, :fp_steps]), fp_steps, max(1, repeats // 2))
        base = r["fast"]["median_us"]
        r["ratios"] = {f"{k}_over_fast": v["median_us"] / base for k, v in r.items()
                       if k != "fast"}
        rows[method] = r
        # a sanity check that the fast path is the numpy path, on this very problem
        a = assimilate_fast(method, *p.args(min(steps, 50)), **ex).mean
        b = assimilate_numpy(method, *p.args(min(steps, 50)), **ex).mean
        r["max_rel_diff_vs_numpy"] = float(np.abs(a - b).max() / np.abs(b).max())
    out["single"] = {"N": n_members, "steps": steps, "filterpy_steps": fp_steps,
                     "methods": rows}
    print(f"\nsingle run, free arm, N = {n_members}, {steps} steps "
          f"(filterpy {fp_steps}); us per step, median (min)")
    names = ["fast", "numpy", "plain_numpy", "filterpy"]
    print(f"{'method':9s}" + "".join(f"{k:>20s}" for k in names))
    for method, r in rows.items():
        cells = [f"{r[k]['median_us']:10.1f} ({r[k]['min_us']:6.1f})" if k in r else
                 f"{'-':>19s}" for k in names]
        print(f"{method:9s}" + "".join(f"{c:>20s}" for c in cells))
    for method, r in rows.items():
        print(f"{method:9s} ratios: " + ", ".join(f"{k} {v:.1f}x" for k, v in
                                                   r["ratios"].items())
              + f"; fast vs numpy max rel diff {r['max_rel_diff_vs_numpy']:.1e}")


def _scaling_point(method, n_members, steps, repeats, trace):
    setup = params.load(ROOT / "params")
    warm_up(setup)
    p = Problem(setup, n_members, [1], steps)
    ex = {"exact_obs_cov": p.exact}
    r = per_step_us(lambda: assimilate_fast(method, *p.args(steps), **ex), steps, repeats)
    if trace:
        args = p.args(steps)
        tracemalloc.start()
        assimilate_fast(method, *args, **ex)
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
        t_lo, t_hi = res[method][lo]["median_us"], res[method][hi]["median_us"]
        m_lo, m_hi = res[method][lo]["peak_traced_bytes"], res[method][hi]["peak_traced_bytes"]
        growth[method] = {"time_ratio": t_hi / t_lo, "n_ratio": hi / lo,
                          "exponent": float(np.log(t_hi / t_lo) / np.log(hi / lo)),
                          "memory_ratio": m_hi / m_lo}
    out["scaling"] = {"points": {m: {str(k): v for k, v in r.items()} for m, r in res.items()},
                      "growth": growth, "from": lo, "to": hi}
    print("\nscaling, fast path: us per step, median; peak traced memory (tracemalloc)")
    print(f"{'N':>8s}" + "".join(f"{m + ' us':>14s}{m + ' MB':>12s}{'B/member':>10s}"
                                   for m in METHODS))
    for n_members, _ in cfg["scaling"]:
        cells = ""
        for m in METHODS:
            r = res[m][n_members]
            cells += (f"{r['median_us']:14.1f}{r['peak_traced_bytes'] / 1e6:12.2f}"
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
        rows[method] = {
            "fast": per_step_us(lambda m=method, ex=ex: assimilate_fast(m, *p.args(steps), **ex),
                                steps, repeats, n_batch),
            "numpy": per_step_us(
                lambda m=method, ex=ex: assimilate_numpy(m, *p.args(np_steps), **ex),
                np_steps, max(1, repeats // 2), n_batch),
        }
    out["batch"] = {"B": n_batch, "N": n_members, "steps": steps, "numpy_steps": np_steps,
                    "threads": compiled.threads.THREADS, "methods": rows}
    print(f"\nbatched, B = {n_batch} seeds x N = {n_members}, {steps} steps "
          f"(numpy {np_steps}), {compiled.threads.THREADS} threads: us per run-step, median (min)")
    for method, r in rows.items():
        print(f"{method:9s} fast {r['fast']['median_us']:8.1f} ({r['fast']['min_us']:.1f})"
              f"   numpy {r['numpy']['median_us']:8.1f} ({r['numpy']['min_us']:.1f})")


# ----------------------------------------------------------------- the whole pipeline
_CATEGORIES = (("simulation and filtering", ("experiment.run(", "experiment.monte_carlo(")),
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


def section_pipeline(setup, cfg, out):
    """A full `make report` from a warm environment into a fresh folder, then a no-op one."""
    import subprocess

    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        extra = []
        params_dir = ROOT / "params"
        if cfg.get("pipeline_quick"):
            params_dir = params.write_quick_copy(ROOT / "params", tmp / "params")
            extra = ["--duration", "1"]
        cmd = [sys.executable, "-m", "armlib.pipeline", "report", "--params", str(params_dir),
               "--out", str(tmp / "reports"), *extra]
        start = time.perf_counter()
        subprocess.run(cmd, check=True, capture_output=True, cwd=ROOT)
        full = time.perf_counter() - start
        start = time.perf_counter()
        subprocess.run(cmd, check=True, capture_output=True, cwd=ROOT)
        noop = time.perf_counter() - start
        timings = json.loads((tmp / "reports" / "timings.json").read_text())
        split = _split(tmp / "reports", timings)
    study = [v for k, v in timings["executions"].items() if k.startswith("study/")]
    out["pipeline"] = {"full_seconds": full, "noop_seconds": noop, "quick": bool(extra),
                       "executions": len(timings["executions"]), "jobs": timings["jobs"],
                       "work_seconds": split,
                       "study": {"executions": len(study), "seconds": sum(study),
                                 "per_minute": 60 * len(study) / max(sum(study), 1e-9)}}
    print(f"\nmake report, warm environment: full rebuild {full:.1f} s wall "
          f"({len(timings['executions'])} executions, {timings['jobs']} at a time), "
          f"nothing changed {noop:.2f} s")
    total = sum(split.values())
    for k, v in split.items():
        print(f"  {k:32s} {v:7.1f} s of work ({100 * v / total:4.1f} %)")


def verdicts(out):
    lines = []

    def check(name, ok, detail):
        lines.append({"target": name, "pass": bool(ok), "detail": detail})

    if "single" in out:
        for m, r in out["single"]["methods"].items():
            t = r["fast"]["median_us"]
            check(f"{m} step <= {TARGET_STEP_US:g} us (N = {out['single']['N']})",
                  t <= TARGET_STEP_US, f"{t:.1f} us")
            sp = r["ratios"]["plain_numpy_over_fast"]
            check(f"{m} >= {TARGET_SPEEDUP:g}x the plain numpy baseline", sp >= TARGET_SPEEDUP,
                  f"{sp:.1f}x ({r['plain_numpy']['median_us']:.1f} us vs {t:.1f} us)")
    if "batch" in out:
        for m, r in out["batch"]["methods"].items():
            t = r["fast"]["median_us"]
            check(f"{m} batched <= {TARGET_BATCH_US:g} us per run-step (B = "
                  f"{out['batch']['B']})", t <= TARGET_BATCH_US, f"{t:.1f} us")
    if "scaling" in out:
        for m, g in out["scaling"]["growth"].items():
            limit = TARGET_GROWTH * g["n_ratio"]
            check(f"{m} time grows <= {TARGET_GROWTH}x faster than N "
                  f"({out['scaling']['from']} -> {out['scaling']['to']})",
                  g["time_ratio"] <= limit, f"x{g['time_ratio']:.1f} (limit x{limit:.0f})")
            check(f"{m} memory linear in N", g["memory_ratio"] <= limit,
                  f"x{g['memory_ratio']:.1f} (limit x{limit:.0f})")
    if "pipeline" in out:
        p = out["pipeline"]
        check("make report with nothing changed < 2 s", p["noop_seconds"] < 2.0,
              f"{p['noop_seconds']:.2f} s")
        if not p["quick"]:
            check("full warm rebuild < 2 minutes", p["full_seconds"] < 120.0,
                  f"{p['full_seconds']:.1f} s")
    return lines


def write_atomically(path: Path, data) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.name + ".", suffix=".tmp")
    try:
        with os.fdopen(fd, "w") as f:
            json.dump(data, f, indent=2)
            f.write("\n")
        os.replace(tmp, path)
    except BaseException:
        os.unlink(tmp)
        raise


FULL = {"N": 300, "steps": 1000, "filterpy_steps": 40, "repeats": 5, "seed": 1,
        "scaling": [(100, 1000), (1000, 1000), (10_000, 640), (100_000, 320)],
        "growth_from": 1000, "growth_to": 100_000,
        "B": 100, "batch_N": 300, "batch_steps": 200, "batch_numpy_steps": 50,
        "pipeline_quick": False}
QUICK = {"N": 30, "steps": 20, "filterpy_steps": 3, "repeats": 1, "seed": 1,
         "scaling": [(100, 10), (1000, 10), (10_000, 5)],
         "growth_from": 1000, "growth_to": 10_000,
         "B": 4, "batch_N": 30, "batch_steps": 10, "batch_numpy_steps": 5,
         "pipeline_quick": True}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="tiny sizes, one repeat (CI)")
    ap.add_argument("--section", action="append",
                    choices=["single", "scaling", "batch", "pipeline"],
                    help="run only this section (repeatable); default: all")
    ap.add_argument("--repeats", type=int, help="override the number of repeats")
    ap.add_argument("--out", type=Path, default=ROOT / "reports" / "bench.json")
    a = ap.parse_args(argv)
    cfg = dict(QUICK if a.quick else FULL)
    if a.repeats:
        cfg["repeats"] = a.repeats
    sections = a.section or ["single", "scaling", "batch", "pipeline"]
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
    for name in sections:
        {"single": section_single, "scaling": section_scaling, "batch": section_batch,
         "pipeline": section_pipeline}[name](setup, cfg, out)
    out["targets"] = verdicts(out)
    out["seconds"] = time.perf_counter() - start
    print()
    for v in out["targets"]:
        print(f"{'PASS' if v['pass'] else 'FAIL'}  {v['target']}: {v['detail']}")
    write_atomically(a.out, out)
    print(f"\nwrote {a.out.relative_to(ROOT) if a.out.is_relative_to(ROOT) else a.out} "
          f"({out['seconds']:.1f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
