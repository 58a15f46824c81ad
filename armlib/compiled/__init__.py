"""The backend "numba": the library's maths compiled with numba, a whole run (or a step) per call.

``backend="numba"`` of ``filters.assimilate``, ``scenario.simulate`` and armlib.experiment's
runs is this package: ``armlib.backends`` imports it on first use and takes from it the fused
step (``Stepper``), the whole run of the two-link arm or an n-link chain
(``assimilate_whole``), the online estimator's fused step (``fused_online_step``) and its
draws (``normal_draws``), the arm's RK4 (``rk4_arm``) and the n-link arm's (``rk4_chain``).
Importing it registers nothing anywhere. Modules:

- ``trig``: fdlibm's sin and cos, which vectorize, and libm's fallback;
- ``jit``: the library's scalar-form maths (armlib.arm, armlib.algebra, armlib.analysis'
  thresholds) made callable from kernels, and one-signature compilation;
- ``arm``: the arm's RK4 (armlib.arm.rk4_arm_scalar) over the members of an ensemble;
- ``threads``: the pool and how a step is split (results independent of the thread count);
- ``linalg``: m x m symmetric eigen-decomposition and inverse, loops up to m = 8, LAPACK
  and BLAS above;
- ``analysis`` (and ``unrolled``, its n = 4, m = 2 member passes): both analyses' passes;
- ``stepper``: the fused step and the drop-in compiled analyses;
- ``whole_run``: the whole assimilation of the two-link arm or an n-link chain, noise drawn
  inside, one call per batch member;
- ``online_step``: one step of the arm's assimilation in one call (armlib.online's latency);
- ``normals``: a Generator's standard normals in compiled code, numpy's bit for bit;
- ``chain``: the n-link arm's dynamics (armlib.chain) for one state.
"""

from __future__ import annotations

import warnings

from numba.core.errors import NumbaIRAssumptionWarning

from armlib.compiled import threads
from armlib.compiled.arm import arm_parameters, rk4_arm
from armlib.compiled.chain import rk4_chain
from armlib.compiled.normals import normal_draws
from armlib.compiled.online_step import fused_online_step, prepare
from armlib.compiled.stepper import Stepper, analysis_enkf, analysis_enkf_sr
from armlib.compiled.whole_run import assimilate_whole

__all__ = ["Stepper", "analysis_enkf", "analysis_enkf_sr", "arm_parameters",
           "assimilate_whole", "fused_online_step", "normal_draws", "prepare", "rk4_arm",
           "rk4_chain", "threads"]

# numba's internal "pedantic check" about the inlined maths' loop variables: harmless, and
# it would bury the first run's output under a page of text.
warnings.filterwarnings("ignore", category=NumbaIRAssumptionWarning)
