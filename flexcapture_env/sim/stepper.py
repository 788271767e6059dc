"""``Stepper``: advances a robot state with a compiled momentum-conserving integrator.

The state is (q, qd, p) with p = M(q) qd the generalized momentum the integrators work on:

* ``"avf"``: the average-vector-field step (``model._kernel.avf_step``): momentum exact,
  energy to the quadrature error, Newton to ``NEWTON_TOL``;
* ``"midpoint"``: the projected implicit-midpoint step (``sim._midpoint_kernel``): simplified
  Newton (one matrix per step) to ``NEWTON_TOL``, base momentum rows projected onto the
  conserved quantities (exact), symplectic; cheaper per step than the AVF.

``advance`` runs many steps of constant generalized force in one compiled call (what a
controller with zero-order hold needs between two updates); a step that fails (Newton not
converged, a singular matrix, a non-finite state) is retried as 2, 4, ... 2**MAX_HALVINGS
substeps before ``SimulationDiverged``.
"""
from __future__ import annotations

from collections.abc import Callable

import numpy as np

from flexcapture_env.model import _kernel
from flexcapture_env.model.robot import FlexibleSpaceRobot
from flexcapture_env.sim import _midpoint_kernel

#: Newton tolerance on the correction of q [m or rad] of one step.
NEWTON_TOL = 1e-12
NEWTON_MAX_ITER = 30
#: A failed step is retried with 2**k substeps, k = 1 .. MAX_HALVINGS.
MAX_HALVINGS = 4
#: the integrators (module docstring); their number in the compiled core is the index here
INTEGRATORS = ("avf", "midpoint")

#: constraint(t, q, qd) writes the constrained coordinates' values and rates at time t.
ConstraintFn = Callable[[float, np.ndarray, np.ndarray], None]


class SimulationDiverged(RuntimeError):
    """The integration broke down; the message names the time and the cause."""


class Stepper:
    """Time stepping of one robot with a fixed set of free coordinates.

    :param free: boolean mask of the coordinates that are integrated; the others follow
        ``constraint`` (default: held where they are).
    """

    def __init__(self, robot: FlexibleSpaceRobot, free: np.ndarray | None = None,
                 constraint: ConstraintFn | None = None, integrator: str = "avf"):
        if integrator not in INTEGRATORS:
            raise ValueError(f"integrator must be one of {INTEGRATORS}, got {integrator!r}")
        if integrator != "avf" and constraint is not None:
            raise ValueError("prescribed coordinates (constraint) need integrator='avf'")
        self.integrator = integrator
        self.robot = robot
        n = robot.n_dof
        self.free = np.ones(n, dtype=np.bool_) if free is None else np.asarray(free, dtype=np.bool_).copy()
        if self.free.shape != (n,) or not self.free.any():
            raise ValueError(f"free must be a boolean mask of shape ({n},) with at least one True")
        self.constraint = constraint
        self.work = _kernel.avf_workspace(n, int(self.free.sum()))
        self.iterations = 0  # Newton iterations of the last call

    def start(self, q: np.ndarray, qd: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """State (q, qd, p) from positions and velocities."""
        q = np.array(q, dtype=float)
        qd = np.array(qd, dtype=float)
        p = _kernel.generalized_momentum(self.robot.fpar, self.robot.ipar, q, qd)
        self.work.acc[:] = 0.0
        return q, qd, p

    def advance(self, state, Q: np.ndarray, t0: float, dt: float, n_steps: int = 1,
                q_out: np.ndarray | None = None, qd_out: np.ndarray | None = None,
                iterations_out: np.ndarray | None = None):
        """``n_steps`` steps of ``dt`` seconds with the generalized force Q held constant.

        Writes each intermediate state into q_out, qd_out (n_steps, n_dof) and the Newton
        iterations of each step into iterations_out (n_steps,) when given. Returns the new
        state; ``self.iterations`` holds the total Newton iterations spent.
        """
        r = self.robot
        n = r.n_dof
        Q = np.ascontiguousarray(Q, dtype=float)
        iters = np.zeros(n_steps, dtype=np.int64) if iterations_out is None else iterations_out
        self.iterations = 0
        if self.integrator == "midpoint":
            return self._advance_midpoint(state, Q, t0, dt, n_steps, q_out, qd_out, iters)
        q_out = np.empty((n_steps, n)) if q_out is None else q_out
        qd_out = np.empty((n_steps, n)) if qd_out is None else qd_out
        if self.constraint is None:
            q, qd, p = (a.copy() for a in state)
            done = _kernel.avf_run(r.fpar, r.ipar, r.damping, q, qd, p, Q, dt, n_steps, self.free,
                                   NEWTON_TOL, NEWTON_MAX_ITER, q_out, qd_out, iters, self.work)
            self.iterations = int(iters[:done].sum())
            if done == n_steps:
                return q, qd, p
            state, start = (q, qd, p), done
        else:
            start = 0
        for k in range(start, n_steps):
            before = self.iterations
            state = self._step_with_retries(state, Q, t0 + k * dt, dt)
            iters[k] = self.iterations - before
            q_out[k], qd_out[k] = state[0], state[1]
        return state

    def _advance_midpoint(self, state, Q, t0, dt, n_steps, q_out, qd_out, iters):
        """``advance`` with the projected midpoint step: the whole run in one call when no
        intermediate state is asked for, else step by step; a failed call is retried by halving."""
        r = self.robot
        per_step = q_out is not None or qd_out is not None
        chunks = [(k, 1) for k in range(n_steps)] if per_step else [(0, n_steps)]
        for k, count in chunks:
            q, qd, p = (a.copy() for a in state)
            status = _midpoint_kernel.midpoint_run(r.fpar, r.ipar, r.damping, q, qd, p, Q, dt, count, self.free,
                                                   NEWTON_TOL, NEWTON_MAX_ITER, self.work)
            if status >= 0:
                state = (q, qd, p)
            else:
                state = self._midpoint_retries(state, Q, t0 + k * dt, dt, count)
            iters[k] = max(status, 0)
            self.iterations += int(iters[k])
            if per_step:
                if q_out is not None:
                    q_out[k] = state[0]
                if qd_out is not None:
                    qd_out[k] = state[1]
        return state

    def _midpoint_retries(self, state, Q, t0, dt, n_steps):
        """``n_steps`` midpoint steps of dt, each retried as 2**k substeps (k = 1 .. MAX_HALVINGS)."""
        r = self.robot
        for k in range(n_steps):
            for halvings in range(1, MAX_HALVINGS + 1):
                self.work.acc[:] = 0.0
                n_sub = 2**halvings
                q, qd, p = (a.copy() for a in state)
                if _midpoint_kernel.midpoint_run(r.fpar, r.ipar, r.damping, q, qd, p, Q, dt / n_sub, n_sub, self.free,
                                                 NEWTON_TOL, NEWTON_MAX_ITER, self.work) >= 0:
                    state = (q, qd, p)
                    break
            else:
                self._diverged(state, t0 + k * dt, dt, "Newton iteration did not converge, or a singular matrix or a "
                                                       "non-finite state")
        return state

    def _diverged(self, state, t0: float, dt: float, cause: str):
        q, qd, _ = state
        raise SimulationDiverged(
            f"t = {t0:.6f} s: step of dt = {dt} s failed ({cause}) even as {2**MAX_HALVINGS} substeps; "
            f"max |q| = {np.max(np.abs(q)):.3g}, max |qd| = {np.max(np.abs(qd)):.3g}. "
            "Check the torque input, the initial state and the config's stiffness."
        )

    def _try(self, state, Q, t0, dt, n_sub):
        r, n = self.robot, self.robot.n_dof
        q, qd, p = state
        q1c, qd1c = q.copy(), np.zeros(n)
        total = 0
        for j in range(n_sub):
            h = dt / n_sub
            if self.constraint is not None:
                self.constraint(t0 + (j + 1) * h, q1c, qd1c)
            q1, p1, qd1 = np.empty(n), np.empty(n), np.empty(n)
            status = _kernel.avf_step(r.fpar, r.ipar, r.damping, q, qd, p, Q, h, self.free, q1c, qd1c,
                                      NEWTON_TOL, NEWTON_MAX_ITER, q1, p1, qd1, self.work)
            if status < 0:
                return None, status
            total += status
            q, qd, p = q1, qd1, p1
        return (q, qd, p), total

    def _step_with_retries(self, state, Q, t0, dt):
        status = 0
        for halvings in range(MAX_HALVINGS + 1):
            new_state, status = self._try(state, Q, t0, dt, 2**halvings)
            if new_state is not None:
                self.iterations += status
                return new_state
            self.work.acc[:] = 0.0
        cause = "Newton iteration did not converge" if status == -1 else "state became non-finite or singular"
        self._diverged(state, t0, dt, cause)
