"""The online estimator: one measurement at a time, as a robot's control loop needs it.

``filters.assimilate`` takes a whole measurement record; ``Estimator`` runs the same estimator
step by step::

    est = Estimator("enkf_sr", sc.transition, noise, 300, rng, z0, backend="numba")
    for z, tau in loop:                       # z (m,): the measured angles at t_{k+1}
        mean, spread = est.step(z, tau)       # tau: the torque applied over t_k .. t_{k+1}

Over the same measurements (and torques) it gives ``assimilate``'s numbers bit for bit, for
every method of the registry and both backends, because it runs the same code: the ensemble
filters through the backend's step (``assimilation.NumpyStep``, armlib.compiled's
``Stepper``) with the noise of ``assimilation.NoiseStream``; the references (pf, ekf, ukf,
baseline) through their per-step forms (``Method.online``), of which their whole runs are
loops.

The horizon. The ensemble filters' noise is drawn in chunks of ``NOISE_CHUNK`` = 64 steps,
the last one cut to the run's T steps (all w normals of a chunk, then all v normals). An
estimator built with ``horizon=T`` draws exactly ``assimilate``'s numbers for T observations
(and refuses a step past T); ``horizon=None`` (a real-time loop of unknown length) draws
chunks of 64 forever: the same numbers as ``assimilate`` whenever T is a multiple of 64, and
over any first 64 * floor(T / 64) steps; the last partial chunk of a T that is not differs.
The references draw no chunks: for them the horizon only bounds the steps.

Latency. The first chunk is drawn when the estimator is made (and at ``reset``); each step
draws its share of the next chunk once it has succeeded (``NoiseStream(ahead=True)``: the
same normals in the same order, spread evenly over the steps), so no step pays for a whole
chunk. The Generator hence runs up to a chunk ahead of ``assimilate``'s at the same step. A
control loop can take even those draws off the step: ``idle()`` after a step (in the time
left until the next measurement) draws the next step's share. With backend "numba" the
normals are drawn in compiled code (armlib.compiled's ``normal_draws``: numpy's numbers, at
about half the cost), and for the arm (an ``arm.ArmTransition`` of two links, diagonal Q and R)
a step is one compiled call (armlib.compiled's ``fused_online_step``: the step's normals
scaled, the RK4 forecast, the analysis, mean and spread, the whole run's functions, then the
share's draws); otherwise the backend's step runs with the noise scaled in numpy.

The torque. ``step(z, tau)`` hands tau to the arm's transition for that one step: shape
(n_joints,) held over the interval (zero-order hold, what a controller applies), or
(3, n_joints) the RK4's stage torques at t_k, t_k + dt/2, t_k + dt (what
``Scenario.tau_stages[k]`` holds). tau=None uses the transition's own schedule
(``ArmTransition.tau_stages[k]``; a ValueError past its end), or no torque.

Bad input (z not finite or not (m,), tau not finite or of a wrong shape, a step past the
horizon) is a one-line ValueError raised before anything changes; a FilterError inside a step
(or any other exception) leaves the estimator as it was before the call: the ensemble (or the
filter's state), the step count and the noise stream with its Generator. No step changes
anything before it has succeeded (the ensemble filters' analysis goes to a second buffer,
their next chunk's share is drawn after it); a reference that draws (``Online.draws``: pf)
has its Generator's state put back.
"""

from __future__ import annotations

import functools
import math
from typing import NamedTuple

import numpy as np

from armlib import backends
from armlib.analysis import check_sampled_rank
from armlib.arm import ArmTransition
from armlib.assimilation import NoiseStream, Transition, checked_problem
from armlib.filters import method_entry
from armlib.scenario import Noise, first_guess

__all__ = ["Estimate", "Estimator"]


class Estimate(NamedTuple):
    """One step's result: the analysis mean (n,) and spread (n,), as ``assimilate``'s row k."""

    mean: np.ndarray
    spread: np.ndarray


def _array(value: object, name: str) -> np.ndarray:
    """value as a float array, or a one-line ValueError naming it."""
    try:
        return np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be an array of numbers, got {type(value).__name__} "
                         f"{value!r:.60}") from None


class Estimator:
    """An estimator of the registry run online, one measurement at a time (module docstring).

    method: a name of ``methods.METHODS`` ("enkf", "enkf_sr", "pf", "ekf", "ukf",
    "baseline") or a Method; transition: the arm, as its ``arm.ArmTransition`` (arm, dt and
    optionally a torque schedule), or any ``f(x (..., N, n), k)``; noise: ``scenario.Noise``
    (H (m, n), Q, R, guess_sigma); n_members: N (the particles of pf; the first guess's size
    for ekf and ukf, which start from its mean and covariance); rng: the filter's Generator
    (drawn from as ``assimilate`` draws from it, after the first guess); z0 (m,): the first
    measurement, the first guess is ``scenario.first_guess(z0, noise, N, rng)`` (eq. 7), as
    ``experiment.run`` makes it; or ensemble (N, n): a first guess of your own instead.
    backend: "numpy" or "numba" (the ensemble filters' step; the references run numpy);
    horizon: the number of steps, or None (unknown; see the module docstring);
    exact_obs_cov: enkf_sr with C = S S^T + (N - 1) R, as ``assimilate``'s.
    """

    def __init__(self, method: str, transition: Transition, noise: Noise, n_members: int,
                 rng: np.random.Generator, z0: np.ndarray | None = None, *,
                 ensemble: np.ndarray | None = None, backend: str = "numpy",
                 horizon: int | None = None, exact_obs_cov: bool = False):
        self.spec = method_entry(method)
        backends.check(backend)
        if not isinstance(rng, np.random.Generator):
            raise ValueError(f"rng must be a numpy Generator, got {type(rng).__name__}")
        if horizon is not None and (not isinstance(horizon, int | np.integer) or horizon < 1):
            raise ValueError(f"horizon must be a positive number of steps or None, got "
                             f"{horizon!r}")
        if (z0 is None) == (ensemble is None):
            raise ValueError("give the first measurement z0 (m,) or a first-guess ensemble "
                             "(N, n), not both and not neither")
        H = np.asarray(noise.H, dtype=float)
        self.m, self.n = H.shape
        if ensemble is None:
            z0 = _array(z0, "z0")
            if z0.shape != (self.m,) or not np.all(np.isfinite(z0)):
                raise ValueError(f"z0 must be a finite measurement of shape ({self.m},), got "
                                 f"shape {z0.shape}")
            ensemble = first_guess(z0, noise, n_members, rng)
        ensemble = np.array(ensemble, dtype=float)
        if ensemble.shape != (n_members, self.n):
            raise ValueError(f"the first guess must be ({n_members}, {self.n}) (N, n), got "
                             f"{ensemble.shape}")
        self.transition, self.noise, self.backend = transition, noise, backend
        self.horizon = None if horizon is None else int(horizon)
        self.first_guess = ensemble
        self.rng = rng
        self._torqued = isinstance(transition, ArmTransition)
        self._schedule = transition.tau_stages if self._torqued else None
        self.n_joints = self.n // 2
        self._fused = None
        if self.spec.analysis is not None:
            problem = checked_problem(ensemble, np.empty((0, self.m)), H, noise.Q, noise.R,
                                      rng)
            self._problem = problem
            check_sampled_rank(self.spec.analysis, n_members, problem.H.shape[0], exact_obs_cov)
            self._step = backends.step_factory(backend)(
                self.spec, transition, problem.H, problem.R, exact_obs_cov=exact_obs_cov)
            normals = backends.normals(backend)  # numpy's normals, drawn faster in numba
            self._draws = None if normals is None else [normals(g) for g in problem.rngs]
            fused = backends.online_step(backend)
            self._fused = None if fused is None else fused(
                self.spec, transition, problem.H, problem.R, problem.q_factor,
                problem.r_factor, rng, exact_obs_cov=exact_obs_cov)
        elif self.spec.online is not None:
            # the transition the reference steps evaluate (the backend's RK4 for many states)
            self._reference = (backends.transition(transition, backend)
                               if self.spec.many_states else transition)
            self._online = self.spec.online(transition, H, noise.Q, noise.R, ensemble, rng)
            self._online_draws = getattr(self._online, "draws", True)  # Online.draws
        else:
            raise ValueError(f"method {self.spec.name!r} has no per-step form: it cannot run "
                             "online")
        self._rng_state = rng.bit_generator.state   # after the first guess, before any noise
        self.reset()

    # ------------------------------------------------------------------------- state
    def reset(self) -> None:
        """Back to step 0: the first guess and the Generator's state when the estimator was
        made; the steps that follow give the same numbers again."""
        self.rng.bit_generator.state = self._rng_state
        self._k = 0
        if self.spec.analysis is not None:
            p = self._problem
            self._x = self.first_guess.copy()
            self._spare = np.empty_like(self._x)  # the fused step's out: swapped on success
            self._noise = NoiseStream(p.rngs, (), self.first_guess.shape[0], p.q_factor,
                                      p.r_factor, self.horizon, ahead=True, draws=self._draws)
        else:
            self._state = self._online.start()

    @property
    def method(self) -> str:
        """The method's name."""
        return self.spec.name

    @property
    def k(self) -> int:
        """The number of steps taken (the next step is step k)."""
        return self._k

    @property
    def ensemble(self) -> np.ndarray | None:
        """A copy of the current analysed ensemble (N, n) (pf: its particles; None for ekf,
        ukf and baseline, which keep no members)."""
        if self.spec.analysis is not None:
            return self._x.copy()
        members = self._online.members(self._state)
        return None if members is None else np.array(members)

    def idle(self) -> None:
        """Use a control loop's idle time: draw the next step's share of the noise now (the
        ensemble filters; nothing for the references), so that the next ``step`` only scales
        it. The same normals in the same order: the numbers do not change."""
        if self.spec.analysis is not None and (self.horizon is None or self._k < self.horizon):
            self._noise.draw_ahead(self._k)

    # -------------------------------------------------------------------------- step
    def _checked_z(self, z: object) -> np.ndarray:
        z = _array(z, "z")
        if z.shape != (self.m,):
            raise ValueError(f"z must be one measurement of shape ({self.m},), got shape "
                             f"{z.shape}")
        values = z.tolist()
        if not all(map(math.isfinite, values)):  # m numbers: cheaper than numpy's isfinite
            raise ValueError(f"z must be finite, got {values}")
        return z if z.flags.writeable else z.copy()  # the compiled step takes writeable ones

    def _stage_torques(self, tau: object, k: int) -> np.ndarray | None:
        """The (3, n_joints) stage torques of step k, or None (the transition's own)."""
        if tau is None:
            if self._schedule is not None and k >= len(self._schedule):
                raise ValueError(f"the transition's torque schedule has {len(self._schedule)} "
                                 f"steps; step {k} needs tau")
            return None
        if not self._torqued:
            raise ValueError("tau given, but the transition takes no torque (an "
                             "arm.ArmTransition does)")
        tau = _array(tau, "tau")
        j = self.n_joints
        if tau.shape == (j,):
            stages = np.repeat(tau[None, :], 3, axis=0)            # held over the interval
        elif tau.shape == (3, j):
            stages = np.array(tau, order="C")
        else:
            raise ValueError(f"tau must be ({j},) (held over the interval) or (3, {j}) (the "
                             f"RK4 stage torques), got shape {tau.shape}")
        if not np.all(np.isfinite(stages)):
            raise ValueError(f"tau must be finite, got {tau.tolist()}")
        return stages

    def step(self, z: np.ndarray, tau: np.ndarray | None = None) -> Estimate:
        """Step k: the forecast over t_k .. t_{k+1} (with the torque tau applied over it),
        then the analysis with z, the measurement (m,) at t_{k+1}. tau: (n_joints,) held over
        the interval, (3, n_joints) the RK4's stage torques, or None (module docstring).

        Returns the Estimate (mean (n,), spread (n,)), ``assimilate``'s row k. Raises a
        one-line ValueError on bad input, FilterError as ``assimilate`` does; either way the
        estimator's state is as before the call.
        """
        k = self._k
        if self.horizon is not None and k >= self.horizon:
            raise ValueError(f"the estimator's horizon of {self.horizon} steps is used up; "
                             "reset() it, or make it with horizon=None")
        z = self._checked_z(z)
        stages = self._stage_torques(tau, k)
        # Whatever fails below leaves the state as it was: a step changes nothing before it
        # succeeds (the noise stream draws its share of the next chunk in ``done``, after it;
        # ``normals`` may make the next chunk current, which its steps would do anyway).
        if self._fused is not None:  # one compiled call: the analysed ensemble into _spare,
            noise = self._noise      # then (if it succeeds) the share of the next chunk drawn
            raw_w, raw_v = noise.normals(k)
            stats = np.empty((2, self.n))
            self._fused(self._x, self._spare, raw_w[0], raw_v[0], z, stages, stats, k,
                        *noise.share(k))
            self._x, self._spare = self._spare, self._x
            noise.done(k, drawn=True)
            self._k = k + 1
            return Estimate(stats[0], stats[1])
        if self.spec.analysis is not None:
            w, v = self._noise.at(k)
            x, mean, spread = self._step(self._x, k, w, v, z, tau=stages)
            np.copyto(self._x, x)
            out = Estimate(mean.copy(), spread.copy())
            self._noise.done(k)
        else:
            f = (self._reference if stages is None
                 else functools.partial(self._reference, tau=stages))
            state = self.rng.bit_generator.state if self._online_draws else None
            try:
                self._state, mean, spread = self._online(self._state, f, k, z)
            except BaseException:
                if state is not None:
                    self.rng.bit_generator.state = state
                raise
            out = Estimate(np.array(mean), np.array(spread))
        self._k = k + 1
        return out
