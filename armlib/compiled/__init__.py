"""The compiled (numba) backend: the library's maths compiled, a whole run (or a step) per call.

Importing it registers the backend "numba" in ``filters.BACKENDS`` (the fused ``Stepper``),
in ``filters.WHOLE_RUNS`` (``assimilate_whole``, the arm's whole run) and in
``scenario.RK4_BACKENDS`` (the arm's ``rk4_arm``); armlib.experiment imports it. Modules:

- ``trig``: fdlibm's sin and cos, which vectorize, and libm's fallback;
- ``jit``: the library's scalar-form maths (armlib.arm, armlib.algebra, the filters'
  thresholds) made callable from kernels, and one-signature compilation;
- ``arm``: the arm's RK4 (armlib.arm.arm_rk4) over the members of an ensemble;
- ``threads``: the pool and how a step is split (results independent of the thread count);
- ``linalg``: m x m symmetric eigen-decomposition and inverse without LAPACK;
- ``analysis`` (and ``unrolled``, its n = 4, m = 2 member passes): both analyses' passes;
- ``stepper``: the fused step and the drop-in compiled analyses;
- ``whole_run``: the arm's whole assimilation, noise drawn inside, one call per batch member.
"""

from __future__ import annotations

import warnings

from numba.core.errors import NumbaIRAssumptionWarning

from armlib import filters, scenario
from armlib.compiled import threads
from armlib.compiled.arm import arm_parameters, rk4_arm
from armlib.compiled.stepper import Stepper, analysis_enkf, analysis_enkf_sr
from armlib.compiled.whole_run import assimilate_whole, prepare

__all__ = ["Stepper", "analysis_enkf", "analysis_enkf_sr", "arm_parameters",
           "assimilate_whole", "prepare", "rk4_arm", "threads"]

# numba's internal "pedantic check" about the inlined maths' loop variables: harmless, and
# it would bury the first run's output under a page of text.
warnings.filterwarnings("ignore", category=NumbaIRAssumptionWarning)

filters.BACKENDS["numba"] = Stepper
filters.WHOLE_RUNS["numba"] = assimilate_whole
scenario.RK4_BACKENDS["numba"] = rk4_arm
