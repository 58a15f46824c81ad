"""The bench's ``chain`` section: the n-link chain's RK4 step of a whole ensemble against n,
compiled (armlib.compiled.chain, its members in threads; and on one thread) and numpy
(armlib.chain), and a Python loop over the members calling pinocchio's aba at n = 3 and 7
(what a user would otherwise write). Target: the compiled step (as a user calls it, threads
included) at least 10 x the pinocchio loop at n = 7; the one-thread ratio is printed beside it.

Then the whole filter step (enkf, N members, the multi-DOF study's free chain and noise at n
links, ``dofgrid.dof_setup``) against n: the compiled whole run (``whole_run=True``), the
compiled per-step path (``whole_run=False``) and the numpy path, each one's growth in n; at
n = 2 also the two-link arm's own whole run (the paper's arm, its closed-form RK4 and
unrolled analysis), which says what the two-link specialisation is worth.
"""

from __future__ import annotations

import numpy as np

TARGET_CHAIN_PINOCCHIO = 10.0  # the compiled chain RK4 against the pinocchio loop, n = 7


def bench_chain(n):
    """n equal links (1 kg, 0.3 m, the centre of mass halfway, I = m L^2 / 12), B = 0.05 I, in
    a vertical plane: the chain of the tests' n-link filter problem (tests/unit/test_chain.py)."""
    from armlib.chain import Chain

    return Chain(m=np.full(n, 1.0), L=np.full(n, 0.3), Lg=np.full(n, 0.15),
                 I=np.full(n, 0.0075), B=0.05 * np.eye(n), gravity=9.81)


def pinocchio_model(chain):
    """The chain built in pinocchio joint by joint (revolute about z, no URDF); the inertia
    about x and y does not enter a motion about z. tests/unit/test_chain_reference.py checks
    armlib.chain against this model (CRBA, RNEA, Coriolis, gravity, ABA, n = 2..20)."""
    import pinocchio as pin

    model, parent = pin.Model(), 0
    for i in range(chain.n):
        placement = pin.SE3(np.eye(3), np.array([chain.L[i - 1] if i else 0.0, 0.0, 0.0]))
        parent = model.addJoint(parent, pin.JointModelRZ(), placement, f"joint{i + 1}")
        model.appendBodyToJoint(parent, pin.Inertia(chain.m[i], np.array([chain.Lg[i], 0.0, 0.0]),
                                                    np.diag([1.0, 1.0, chain.I[i]])),
                                pin.SE3.Identity())
    model.gravity = pin.Motion(np.array([0.0, -chain.gravity, 0.0]), np.zeros(3))
    return model


def pinocchio_rk4(model, data, B, x, dt, tau):
    """One RK4 step of every member (row of x) by a Python loop over them, four ``pin.aba`` a
    member (on tau - B omega: pinocchio has no joint damping); the stages of rk4_chain's."""
    import pinocchio as pin

    n, half, sixth = model.nq, 0.5 * dt, dt / 6.0
    out = np.empty_like(x)
    for r, row in enumerate(x):
        q, v = row[:n], row[n:]
        a1 = pin.aba(model, data, q, v, tau[0] - B @ v)
        v2 = v + half * a1
        a2 = pin.aba(model, data, q + half * v, v2, tau[1] - B @ v2)
        v3 = v + half * a2
        a3 = pin.aba(model, data, q + half * v2, v3, tau[1] - B @ v3)
        v4 = v + dt * a3
        a4 = pin.aba(model, data, q + dt * v3, v4, tau[2] - B @ v4)
        out[r, :n] = q + sixth * (v + 2.0 * v2 + 2.0 * v3 + v4)
        out[r, n:] = v + sixth * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
    return out


def _pinocchio():
    """pinocchio's version, or None and the reason it is not importable."""
    try:
        import pinocchio
    except ImportError as exc:
        return None, f"{type(exc).__name__}: {exc}"
    return pinocchio.__version__, None


def _growth(rows: dict, paths: tuple[str, ...]) -> dict[str, float]:
    """Each path's growth in n: the least-squares slope of log(best us) on log n over rows."""
    log_n = np.log(np.array(list(rows), dtype=float))
    return {p: float(np.polyfit(log_n, np.log([r[p]["min_us"] for r in rows.values()]), 1)[0])
            for p in paths}


def _print_rows(rows: dict, names: tuple[str, ...], digits: int, growth: dict) -> None:
    """A table of rows {n: alternating_us figures of names, with "ratios" k_over_<names[0]>}:
    each column's best (median) us, then each one's ratio to the first column; then the
    growth exponents (``_growth``)."""
    base = names[0]
    print(f"{'n':>3s}" + "".join(f"{k:>22s}" for k in names)
          + "".join(f"{k + '/' + base:>22s}" for k in names[1:]))
    for n, r in rows.items():
        cells = [f"{r[k]['min_us']:10.1f} ({r[k]['median_us']:8.1f})" if k in r else "-"
                 for k in names]
        ratios = [f"{r['ratios'][f'{k}_over_{base}']:.{digits}f}x" if k in r else "-"
                  for k in names[1:]]
        print(f"{n:3d}" + "".join(f"{c:>22s}" for c in cells)
              + "".join(f"{c:>22s}" for c in ratios))
    print(f"growth in n (least-squares slope of log cost on log n, n = {min(rows)}..{max(rows)}): "
          + ", ".join(f"{p} {g:.2f}" for p, g in growth.items()))


def _one_thread(fn):
    """fn() with the compiled kernels' threads set to one (``threads.THREADS``), restored."""
    from armlib.compiled import threads

    kept, threads.THREADS = threads.THREADS, 1
    try:
        return fn()
    finally:
        threads.THREADS = kept


def _steps(fn, k):
    """An ``alternating_us`` entry: a callable that runs fn k times, and k (its steps)."""
    return (lambda: [fn() for _ in range(k)]), k


def _filter_problem(setup, n, steps, n_members):
    """(transition by backend, noise, observations (T, m), first guess (N, 2n)) of the study's
    free chain at n links over ``steps`` steps; n = 0: the two-link arm's free scenario."""
    from armlib.pipeline.dofgrid import dof_setup
    from armlib.scenario import first_guess, simulate

    point = setup if n == 0 else dof_setup(setup, n)
    sc = point.scenario("free", (steps + 0.5) * setup.dt)  # steps whole steps
    truth = simulate(sc, point.noise, np.random.default_rng(n))
    ens = first_guess(truth.z[0], point.noise, n_members, np.random.default_rng(100 + n))
    return sc.transition_on, point.noise, truth.z[1:steps + 1], ens


def filter_steps(setup, cfg, alternating_us) -> dict:
    """The enkf filter step at N = chain_N against n (chain_links): the compiled whole run, the
    compiled per-step path, the numpy path; the two-link arm's whole run beside n = 2."""
    from armlib import filters

    n_members, steps, repeats = cfg["chain_N"], cfg["chain_filter_steps"], cfg["repeats"]

    def run(problem, backend, whole_run, k):
        transition_on, noise, obs, ens = problem
        return lambda: filters.assimilate("enkf", transition_on(backend), noise.H, noise.Q,
                                          noise.R, ens, obs[:k], np.random.default_rng(0),
                                          backend=backend, whole_run=whole_run)

    rows = {}
    for n in cfg["chain_links"]:
        problem = _filter_problem(setup, n, steps["compiled"], n_members)
        fns = {"whole": (run(problem, "numba", True, steps["compiled"]), steps["compiled"]),
               "per_step": (run(problem, "numba", False, steps["compiled"]), steps["compiled"]),
               "numpy": (run(problem, "numpy", None, steps["numpy"]), steps["numpy"])}
        if n == 2:
            arm = _filter_problem(setup, 0, steps["compiled"], n_members)
            fns["two_link"] = (run(arm, "numba", True, steps["compiled"]), steps["compiled"])
        for fn, _ in fns.values():  # compiled, warm
            fn()
        r = alternating_us(fns, 1, repeats)
        r["ratios"] = {f"{k}_over_whole": r[k]["min_us"] / r["whole"]["min_us"]
                       for k in fns if k != "whole"}
        rows[n] = r
    growth = _growth(rows, ("whole", "per_step", "numpy"))
    print(f"\nthe enkf filter step of the study's free chain (N = {n_members}, n angles "
          "measured): whole = the compiled whole run, per_step = whole_run=False, numpy = the "
          "numpy path; two_link = the paper's arm's own whole run (closed forms); alternating "
          "rounds, us per step, best (median)")
    _print_rows(rows, ("whole", "per_step", "numpy", "two_link"), digits=2, growth=growth)
    return {"N": n_members, "method": "enkf", "points": {str(n): r for n, r in rows.items()},
            "growth_exponent": growth}


def section_chain(setup, cfg, out, *, alternating_us) -> None:
    """The n-link chain's RK4 step of a whole ensemble against n: armlib.compiled.chain's
    (a loop over the members inside the kernel) and armlib.chain's (numpy on the (N, 2n)
    batch), with each one's growth in n, and a Python loop over the members calling
    pinocchio's aba at a few n (skipped, with a line saying so, if pinocchio is missing)."""
    from armlib import chain as ch
    from armlib.compiled import chain as fast

    n_members, steps, repeats = cfg["chain_N"], cfg["chain_steps"], cfg["repeats"]
    dt = setup.scenario("free").dt
    pin_version, pin_missing = _pinocchio()
    rows = {}
    for n in cfg["chain_links"]:
        chain = bench_chain(n)
        rng = np.random.default_rng(n)
        x = np.concatenate([rng.uniform(-np.pi, np.pi, (n_members, n)),
                            rng.uniform(-3.0, 3.0, (n_members, n))], -1)
        tau = rng.normal(size=(3, n))
        want = fast.rk4_chain(x, chain, dt, tau)  # the kernel loaded before the timing, too
        fns = {"compiled": _steps(lambda c=chain, x=x, t=tau: fast.rk4_chain(x, c, dt, t),
                                  steps["compiled"]),
               "one_thread": _steps(lambda c=chain, x=x, t=tau: _one_thread(
                   lambda: fast.rk4_chain(x, c, dt, t)), steps["compiled"]),
               "numpy": _steps(lambda c=chain, x=x, t=tau: ch.rk4_chain(x, c, dt, t),
                               steps["numpy"])}
        diff = {"numpy": float(np.abs(ch.rk4_chain(x, chain, dt, tau) - want).max())}
        if pin_version is not None and n in cfg["chain_pinocchio_links"]:
            model = pinocchio_model(chain)
            data, b = model.createData(), chain.B_matrix
            fns["pinocchio"] = _steps(lambda m=model, d=data, b=b, x=x, t=tau:
                                      pinocchio_rk4(m, d, b, x, dt, t), steps["pinocchio"])
            diff["pinocchio"] = float(np.abs(pinocchio_rk4(model, data, b, x, dt, tau)
                                             - want).max())
        r = alternating_us(fns, 1, repeats)
        r["ratios"] = {f"{k}_over_compiled": r[k]["min_us"] / r["compiled"]["min_us"]
                       for k in fns if k != "compiled"}
        if "pinocchio" in r:
            r["ratios"]["pinocchio_over_one_thread"] = (r["pinocchio"]["min_us"]
                                                        / r["one_thread"]["min_us"])
        r["max_abs_diff_vs_compiled"] = diff
        rows[n] = r
    growth = _growth(rows, ("compiled", "one_thread", "numpy"))
    out["chain"] = {"N": n_members, "dt": dt, "links": list(rows),
                    "threads": fast.threads.THREADS, "parallel_members": fast.PARALLEL_MEMBERS,
                    "pinocchio_links": [n for n in rows if "pinocchio" in rows[n]],
                    "pinocchio": ({"version": pin_version} if pin_version is not None
                                  else {"skipped": pin_missing}),
                    "points": {str(n): r for n, r in rows.items()}, "growth_exponent": growth}
    print(f"\nn-link chain, one RK4 step of N = {n_members} members (equal links, B = 0.05 I, "
          "gravity, driven): compiled = armlib.compiled.chain.rk4_chain (its members in "
          f"{fast.threads.THREADS} threads from {fast.PARALLEL_MEMBERS} on), one_thread = the "
          "same on one thread, numpy = armlib.chain.rk4_chain on the batch, pinocchio = a "
          "Python loop over the members, four aba each; alternating rounds, us per step, best "
          "(median)")
    _print_rows(rows, ("compiled", "one_thread", "numpy", "pinocchio"), digits=1, growth=growth)
    if pin_version is None:
        print(f"pinocchio: skipped, not importable ({pin_missing})")
    else:
        print(f"pinocchio {pin_version}; largest difference from compiled: "
              + ", ".join(f"n = {n} {r['max_abs_diff_vs_compiled']['pinocchio']:.1e}"
                          for n, r in rows.items() if "pinocchio" in r)
              + "; numpy's: " + ", ".join(f"{r['max_abs_diff_vs_compiled']['numpy']:.1e}"
                                          for r in rows.values()))
    out["chain"]["filter_step"] = filter_steps(setup, cfg, alternating_us)


def verdicts(out, check) -> None:
    """The section's target, through bench.bench's ``check(target, passed, detail)``."""
    if "7" in out["chain"]["points"]:
        r = out["chain"]["points"]["7"]
        if "pinocchio" in r:
            got = r["ratios"]["pinocchio_over_compiled"]
            one = r["ratios"]["pinocchio_over_one_thread"]
            check(f"chain RK4 compiled >= {TARGET_CHAIN_PINOCCHIO:g}x a Python loop over "
                  f"pinocchio's aba (n = 7, N = {out['chain']['N']}, best round)",
                  got >= TARGET_CHAIN_PINOCCHIO,
                  f"{got:.1f}x ({r['pinocchio']['min_us']:.0f} us vs "
                  f"{r['compiled']['min_us']:.0f} us per step, {out['chain']['threads']} "
                  f"threads; on one thread {one:.1f}x, {r['one_thread']['min_us']:.0f} us)")
