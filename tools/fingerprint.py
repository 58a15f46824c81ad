"""The numbers of a few small runs as one SHA-256, to compare Pythons (or machines) bit for bit.

    python tools/fingerprint.py      prints e.g. "fingerprint 3f1c...  (python 3.13.0)"

Both backends, both methods, both scenarios, a batch of seeds: the truth, every analysis mean
and spread. CI prints it under two Python versions and requires the same line.
"""

import hashlib
import platform

from armlib import experiment
from armlib.pipeline import params

setup = params.load()
h = hashlib.sha256()
for backend in ("numba", "numpy"):
    for scenario in ("free", "reach"):
        for method in ("enkf", "enkf_sr"):
            out = experiment.run_batch(setup, scenario, method, 30, [3, 4, 5], duration=1.0,
                                       backend=backend)
            for array in (out.truth.x, out.truth.z, out.result.mean, out.result.spread):
                h.update(array.tobytes())
print(f"fingerprint {h.hexdigest()}  (python {platform.python_version()})")
