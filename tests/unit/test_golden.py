"""One small Table 1 cell pinned to its numbers: free arm, EnKF-SR, N = 20, seed 3, 2 s.

Any change of the numbers, intended or not (the seed streams, the draws' order, the model, the
analysis), fails here first; an intended one updates these values in the same commit, saying
why. The values were computed by the code before the compiled backend was split into modules,
and the code after it gives them to the last bit. rtol 1e-12 leaves room only for rounding.
"""

import numpy as np
import pytest

from armlib import experiment

RMSE = [0.0012602719017592498, 0.0019824326966235155, 0.05685891529047837, 0.1027476269629355]
SPREAD = [0.0014827600806945332, 0.0013765583546749935, 0.05994241129904023, 0.06759071798565583]
CONSISTENCY = [0.7224149694514076, 2.0739947407122856, 0.8997642262038771, 2.3108378959476457]
ACCURACY = [99.92057157508891, 99.77572796240847, 91.54383089137336, 84.28979735011802]
LAST_MEAN = [2.079943015989209, 0.39641690390883283, 0.3907018255392587, -0.16651276937974288]


@pytest.mark.parametrize("backend", ["numba", "numpy"])
def test_free_enkf_sr_20_seed_3(setup, backend):
    out = experiment.run(setup, "free", "enkf_sr", 20, 3, duration=2.0, backend=backend)
    assert out.scenario.steps == 200
    np.testing.assert_allclose(out.scores["rmse"], RMSE, rtol=1e-12)
    np.testing.assert_allclose(out.scores["spread"], SPREAD, rtol=1e-12)
    np.testing.assert_allclose(out.scores["consistency"], CONSISTENCY, rtol=1e-12)
    np.testing.assert_allclose(out.scores["accuracy"], ACCURACY, rtol=1e-12)
    np.testing.assert_allclose(out.result.mean[-1], LAST_MEAN, rtol=1e-12)
