"""Compile the numba kernels once, while the environment is built, into numba's on-disk cache.

Every later process (a notebook's kernel, the tests, the bench) loads them from the cache in a
fraction of a second instead of compiling them inside its first run, so no run's timing ever
includes compilation. A short run of each method through each scenario reaches every kernel.
"""

import time

from armlib import experiment
from armlib.pipeline import params

start = time.perf_counter()
setup = params.load()
for scenario in ("free", "reach"):
    for method in ("enkf", "enkf_sr"):
        experiment.run(setup, scenario, method, 20, 0, duration=0.05)
        experiment.run_batch(setup, scenario, method, 20, [0, 1], duration=0.05)
print(f"[env]   kernels ready in {time.perf_counter() - start:.1f} s")
