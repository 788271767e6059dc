"""Inverse kinematics at knot points along the free-floating motion (paper section II.E, phase 3).

Why the IK is integrated, not solved point by point
---------------------------------------------------
With zero momentum the base moves as the joints move (eq. 6). Its position follows the fixed
system centre of mass, but its attitude theta0 is non-holonomic: the base pose at a knot depends
on the whole joint path taken to it, so "the" joint angles that put the hand on a knot are only
defined together with the motion from the start. We therefore integrate the zero-momentum
kinematics of the rigid planning model (flexible coordinates q_f = 0 throughout, as the paper
plans with the undeformed arm, section III.A) along the Cartesian line p(s) = p0 + s (p1 - p0),
s in [0, 1], by resolved rate:

    d theta / ds = A(q)^-1 [ dp/ds + k_e (p(s) - p_ee(q)) ; c(q, s) ],     d q_b / ds = B_j(q) d theta / ds,

with B_j = -M_bb^-1 M_bj (eq. 6) and the task matrix A and extra rows c chosen by the mode:

* ``"reactionless"`` (needs >= 3 joints; ``three_link``): A = [J*_xy; a_j], c = 0. The third row
  a_j theta_dot = theta0_dot = 0 picks, among the one-parameter family of joint motions that move
  the hand along the line, the one in the reaction null space: zero base attitude change. This is
  the rule for choosing among the multiple solutions of the redundant arm.
* ``"generalized_jacobian"``: A = J* (Umetani-Yoshida). With 2 joints (``paper_2link``) only the
  position rows, A = J*_xy: the solution is unique given continuity, i.e. the elbow branch of the
  start configuration is kept (a branch change would have to pass the singularity det J* = 0,
  which is refused). With 3 joints the hand-angle row is added (A = J*, c = k_e (angle0 - angle)),
  holding the hand orientation constant as the paper does, and the base rotates freely.
* ``"fixed_base"`` (only for the naive comparison plan): the IK a fixed-base robot would use,
  A = J_ee,j (hand-angle row added with 3 joints), B_j = 0: the base is assumed not to move.

Because the kinematics are driftless, the joint path depends on s only, not on the timing, so the
integration runs in s (adaptive DOP853, rtol 1e-10, knot interval by knot interval; feedback gain
k_e = 10 per unit s). At every knot the residual hand error is removed by Newton steps with the same A
(each a small free-floating move: joints by delta, base by B_j delta), to below ``tol`` (1e-10 m by
default), so the knots are hit to far better than 1e-6 m. A singular A (condition number over
``MAX_CONDITION``) along the way means the target is out of reach along the line (or the
reactionless path meets an algorithmic singularity) and raises ``ValueError``.

Two backends run ``solve_ik_along_path``: ``"reference"`` (the default) integrates with scipy's
``solve_ivp`` step by step from Python; ``"compiled"`` runs the whole solve - the same DOP853
algorithm (tableau, step control, tolerances), Newton polish, refusals and slopes - in one numba
call (``_ik_kernel.ik_along_path``, for re-planning), equal to the reference to round-off in the
integrator's stage sums (``tests/test_planning_ik_compiled.py``; ``benchmarks/bench_planner.py``
times the two).

``predict_base_motion`` integrates the same base kinematics along a GIVEN joint path, e.g. the
naive joint-interpolated move, to predict the base pose it produces.
"""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from scipy.integrate import solve_ivp

from flexcapture_env.model.momentum import NotRedundantError, free_floating_maps
from flexcapture_env.planning import _ik_kernel
from flexcapture_env.planning.trig_spline import CartesianTrigSpline

if TYPE_CHECKING:
    from flexcapture_env.model.robot import FlexibleSpaceRobot

#: Modes of the free-floating plan.
MODES = ("reactionless", "generalized_jacobian")
#: ... plus the naive fixed-base IK (base assumed not to move), for the comparison plan.
IK_MODES = MODES + ("fixed_base",)
#: Position/angle error feedback gain of the resolved-rate integration [1 per unit path parameter].
ERROR_GAIN = 10.0
#: Condition number of the task matrix beyond which the path is declared singular / out of reach.
MAX_CONDITION = 1e4
NEWTON_MAX_ITER = 20
#: Tolerances of the adaptive integration in path parameter [rad, m].
RTOL, ATOL = 1e-10, 1e-12
#: How ``solve_ik_along_path`` integrates: scipy from Python (the readable reference) or one compiled call.
BACKENDS = ("reference", "compiled")


@dataclass(frozen=True)
class FreeFloatingIK:
    """Joint angles and predicted base poses at the knots, rigid planning model (q_f = 0).

    :param mode: see the module docstring.
    :param knot_s: path parameters of the knots, shape (K,).
    :param joint_angles: (K, n_joints) [rad].
    :param joint_slopes: d theta / ds at the knots, (K, n_joints) [rad per unit s].
    :param base_poses: predicted (x0 [m], y0 [m], theta0 [rad]) at the knots, (K, 3).
    :param end_effector: predicted hand pose (x, y, angle) at the knots, (K, 3).
    :param position_error_m: |p(s_k) - p_ee| after the Newton polish, (K,) [m].
    """

    mode: str
    knot_s: np.ndarray
    joint_angles: np.ndarray
    joint_slopes: np.ndarray
    base_poses: np.ndarray
    end_effector: np.ndarray
    position_error_m: np.ndarray


def rigid_configuration(robot: FlexibleSpaceRobot, base_pose, joint_angles) -> np.ndarray:
    """q with the given base pose and joint angles and the links undeformed (q_f = 0)."""
    q = np.zeros(robot.n_dof)
    q[robot.base_slice] = base_pose
    q[robot.joint_slice] = joint_angles
    return q


class _Task:
    """Resolved-rate right-hand side of the module docstring for one mode and one path."""

    def __init__(self, robot: FlexibleSpaceRobot, path: CartesianTrigSpline, mode: str):
        if mode not in IK_MODES:
            raise ValueError(f"mode must be one of {IK_MODES}, got {mode!r}")
        n = robot.n_joints
        if n < 2:
            raise ValueError(f"a 2D hand path needs at least 2 joints, the robot has {n}")
        if mode == "reactionless" and n < 3:
            raise NotRedundantError(
                f"mode 'reactionless' needs at least 3 joints (2D hand path + base attitude), the robot has {n}; "
                "use mode='generalized_jacobian' (the base then rotates)"
            )
        self.robot, self.path, self.mode = robot, path, mode
        self.hold_angle = mode in ("generalized_jacobian", "fixed_base") and n >= 3
        self.n = n
        #: the numba backend takes the compiled step (``_ik_kernel``); ``system`` / ``solve`` stay
        #: the readable reference (tests hold the two equal)
        self.compiled = robot.backend == "numba"
        self._start = np.asarray(path.start_xy, dtype=float)
        self._feed = np.ascontiguousarray(path.displacement, dtype=float)
        self._zero_feed = np.zeros(2)

    def system(self, q: np.ndarray, s: float):
        """(A, feed-forward d(task)/ds, task error, B_j) at configuration q and path parameter s."""
        pose = self.robot.end_effector(q)
        if self.mode == "fixed_base":
            J, B_j = self.robot.end_effector_jacobian(q)[:, self.robot.joint_slice], np.zeros((3, self.n))
        else:
            maps = free_floating_maps(self.robot, q)
            J, B_j = maps.J_star, maps.B_j
        rows, feed, error = [J[:2]], [self.path.displacement], [self.path.point(s) - pose[:2]]
        if self.mode == "reactionless":  # theta0_dot = a_j theta_dot = 0
            rows.append(maps.attitude_joint_row[None, :])
            feed.append([0.0])
            error.append([0.0])
        elif self.hold_angle:  # hand angle held at its start value
            rows.append(J[2:3])
            feed.append([0.0])
            error.append([self.path.angle_rad - pose[2]])
        return np.vstack(rows), np.concatenate(feed), np.concatenate(error), B_j

    def _check_condition(self, cond: float, s: float) -> None:
        if not np.isfinite(cond) or cond > MAX_CONDITION:
            raise ValueError(
                f"target out of reach along the straight hand path: the {self.mode} task matrix is singular "
                f"(condition number {cond:.3g}) at path parameter s = {s:.4f} "
                f"(hand at {self.path.point(s)} m on the way to {self.path.end_xy} m)"
            )

    def solve(self, A: np.ndarray, b: np.ndarray, s: float) -> np.ndarray:
        self._check_condition(np.linalg.cond(A), s)
        if A.shape[0] == A.shape[1]:
            return np.linalg.solve(A, b)
        return np.linalg.pinv(A) @ b  # more joints than task rows: minimum-norm rates

    def _direction(self, x: np.ndarray, s: float, feed: np.ndarray,
                   gain: float) -> tuple[np.ndarray, float, float, float]:
        """Compiled (dx, cond(A), |task error|, |hand error|), d theta = A^-1 (feed + gain error);
        dx is not filled when A is singular (the caller checks cond)."""
        out = np.empty(3 + self.n)
        robot = self.robot
        cond, e_all, e_pos = _ik_kernel.task_direction(
            robot.fpar, robot.ipar, robot._hand_angle_row, np.asarray(x, dtype=float), self._start + s * self._feed,
            feed, _ik_kernel.MODE_CODES[self.mode], self.hold_angle, float(self.path.angle_rad), float(gain),
            MAX_CONDITION, out)
        return out, cond, e_all, e_pos

    def rates(self, x: np.ndarray, s: float, gain: float = ERROR_GAIN) -> np.ndarray:
        """d(q_b, theta)/ds at state x = (q_b, theta)."""
        if self.compiled:
            dx, cond, _, _ = self._direction(x, s, self._feed, gain)
            self._check_condition(cond, s)
            return dx
        A, feed, error, B_j = self.system(rigid_configuration(self.robot, x[:3], x[3:]), s)
        dtheta = self.solve(A, feed + gain * error, s)
        return np.concatenate([B_j @ dtheta, dtheta])

    def _newton_step(self, x: np.ndarray, s: float, tol: float) -> tuple[np.ndarray | None, float, float]:
        """(Newton step on the task error, or None once |task error| < tol; |task error|; |hand error|)."""
        if self.compiled:
            dx, cond, e_all, e_pos = self._direction(x, s, self._zero_feed, 1.0)
            if e_all < tol:
                return None, e_all, e_pos
            self._check_condition(cond, s)
            return dx, e_all, e_pos
        A, _, error, B_j = self.system(rigid_configuration(self.robot, x[:3], x[3:]), s)
        e_all, e_pos = float(np.linalg.norm(error)), float(np.linalg.norm(error[:2]))
        if e_all < tol:
            return None, e_all, e_pos
        delta = self.solve(A, error, s)
        return np.concatenate([B_j @ delta, delta]), e_all, e_pos

    def polish(self, x: np.ndarray, s: float, tol: float) -> tuple[np.ndarray, float]:
        """Newton steps on the task error until it is below tol; returns (x, hand error [m])."""
        x = x.copy()
        for _ in range(NEWTON_MAX_ITER):
            step, e_all, e_pos = self._newton_step(x, s, tol)
            if step is None:
                return x, e_pos
            x += step
        raise ValueError(f"inverse kinematics did not converge at s = {s:.4f}: task error {e_all:.3g}")


def _integrate(f: Callable[[np.ndarray, float], np.ndarray], x: np.ndarray, s0: float, s1: float,
               rtol: float = RTOL, atol: float = ATOL) -> np.ndarray:
    """x(s1) from dx/ds = f(x, s), x(s0) = x: adaptive DOP853 (steps shrink where the rates grow)."""
    sol = solve_ivp(lambda s, y: f(y, s), (s0, s1), x, method="DOP853", rtol=rtol, atol=atol)
    if not sol.success:
        raise ValueError(f"zero-momentum kinematics integration failed between s = {s0:.4f} and {s1:.4f}: "
                         f"{sol.message}")
    return sol.y[:, -1]


def _check_knots(knot_s) -> np.ndarray:
    s = np.asarray(knot_s, dtype=float)
    if s.ndim != 1 or s.size < 2 or s[0] != 0.0 or s[-1] != 1.0 or np.any(np.diff(s) <= 0):
        raise ValueError("knot_s must be a 1-D array increasing strictly from 0 to 1 (at least 2 knots)")
    return s


#: how far the path may start from the hand of q0 [m]
START_TOLERANCE_M = 1e-9


def solve_ik_along_path(
    robot: FlexibleSpaceRobot,
    q0,
    path: CartesianTrigSpline,
    knot_s,
    mode: str = "reactionless",
    tol: float = 1e-10,
    backend: str = "reference",
    rtol: float = RTOL,
    atol: float = ATOL,
) -> FreeFloatingIK:
    """Joint angles and base poses at the knots of ``path`` under zero momentum (module docstring).

    :param mode: ``"reactionless"``, ``"generalized_jacobian"`` or ``"fixed_base"`` (module docstring).
    :param q0: start configuration (n_dof,); its flexible coordinates are ignored (q_f = 0).
    :param path: the hand path; its start must be the hand position of q0 (rigid).
    :param knot_s: increasing path parameters from 0 to 1.
    :param tol: hand position (and angle) tolerance of the knot polish [m, rad].
    :param backend: ``"reference"`` (scipy, default) or ``"compiled"`` (one numba call, needs the
        robot's numba backend); see the module docstring.
    :param rtol: relative, ``atol`` absolute tolerance of the integration between knots [rad, m]
        (``RTOL``, ``ATOL``: a plan's; the knots' polish to ``tol`` holds the hand whatever they are,
        so looser ones move only the path's redundant drift - for a check, not a plan).
    :raises ValueError: out of reach / singular along the path, bad input.
    """
    if backend not in BACKENDS:
        raise ValueError(f"backend must be one of {BACKENDS}, got {backend!r}")
    if not (0.0 < rtol < 1.0 and atol > 0.0):
        raise ValueError(f"rtol must be in (0, 1) and atol > 0, got rtol={rtol!r}, atol={atol!r}")
    q0 = robot._q(q0)
    knot_s = _check_knots(knot_s)
    task = _Task(robot, path, mode)
    q_start = rigid_configuration(robot, q0[robot.base_slice], q0[robot.joint_slice])
    start_error = np.linalg.norm(robot.end_effector(q_start)[:2] - path.start_xy)
    if start_error > START_TOLERANCE_M:
        raise ValueError(f"path must start at the hand position of q0 (rigid); it is {start_error:.3g} m away")
    x = np.concatenate([q_start[robot.base_slice], q_start[robot.joint_slice]])
    if backend == "compiled":
        return _solve_compiled(task, x, knot_s, tol, rtol, atol)
    states, errors = [x], [0.0]
    for s_a, s_b in zip(knot_s[:-1], knot_s[1:]):
        x = _integrate(task.rates, x, s_a, s_b, rtol, atol)
        x, err = task.polish(x, s_b, tol)
        states.append(x)
        errors.append(err)
    states = np.array(states)
    slopes = np.array([task.rates(xk, sk, gain=0.0)[3:] for xk, sk in zip(states, knot_s)])
    poses = np.array([robot.end_effector(rigid_configuration(robot, xk[:3], xk[3:])) for xk in states])
    return FreeFloatingIK(mode, knot_s, states[:, 3:], slopes, states[:, :3], poses, np.array(errors))


def _solve_compiled(task: _Task, x0: np.ndarray, knot_s: np.ndarray, tol: float, rtol: float = RTOL,
                    atol: float = ATOL) -> FreeFloatingIK:
    """``solve_ik_along_path`` by ``_ik_kernel.ik_along_path``; its statuses raise the reference's errors."""
    robot = task.robot
    if not task.compiled:
        raise ValueError(f"backend='compiled' needs the robot's numba backend, this robot's is {robot.backend!r}; "
                         "build it with FlexibleSpaceRobot(cfg, backend='numba') or use backend='reference'")
    n_knots, n = knot_s.size, x0.size
    states, slopes = np.empty((n_knots, n)), np.empty((n_knots, n - 3))
    poses, errors, info = np.empty((n_knots, 3)), np.empty(n_knots), np.zeros(2)
    status = _ik_kernel.ik_along_path(
        robot.fpar, robot.ipar, robot._hand_angle_row, x0, task._start, task._feed, knot_s,
        _ik_kernel.MODE_CODES[task.mode], task.hold_angle, float(task.path.angle_rad), ERROR_GAIN, MAX_CONDITION,
        float(rtol), float(atol), float(tol), NEWTON_MAX_ITER, states, slopes, poses, errors, info)
    s, value = float(info[0]), float(info[1])
    if status == _ik_kernel.STATUS_SINGULAR:
        task._check_condition(value, s)  # raises the reference path's message
        raise RuntimeError(f"ik_along_path reported a singular task matrix (cond {value:.3g}) the check accepts")
    elif status == _ik_kernel.STATUS_STEP_TOO_SMALL:
        raise ValueError(f"zero-momentum kinematics integration failed between s = {s:.4f} and {value:.4f}: "
                         "Required step size is less than spacing between numbers.")
    elif status == _ik_kernel.STATUS_NOT_CONVERGED:
        raise ValueError(f"inverse kinematics did not converge at s = {s:.4f}: task error {value:.3g}")
    return FreeFloatingIK(task.mode, knot_s, states[:, 3:], slopes, states[:, :3], poses, errors)


def predict_base_motion(
    robot: FlexibleSpaceRobot,
    q0,
    joint_path: Callable[[float, int], np.ndarray],
    s_grid,
) -> np.ndarray:
    """Base poses (len(s_grid), 3) produced by a given joint path under zero momentum (rigid model).

    :param q0: start configuration; only its base pose is used (the joints come from joint_path).
    :param joint_path: ``joint_path(s, derivative)`` -> theta(s) (derivative 0) or d theta/ds (1),
        e.g. ``JointSpline.of_path``; its value at s_grid[0] must be the joints of q0.
    :param s_grid: increasing path parameters.
    """
    q0 = robot._q(q0)
    s_grid = np.asarray(s_grid, dtype=float)
    if s_grid.ndim != 1 or s_grid.size < 1 or np.any(np.diff(s_grid) <= 0):
        raise ValueError("s_grid must be a 1-D increasing array")

    def rate(base: np.ndarray, s: float) -> np.ndarray:
        q = rigid_configuration(robot, base, joint_path(s, 0))
        return free_floating_maps(robot, q).B_j @ joint_path(s, 1)

    base = q0[robot.base_slice].copy()
    out = [base]
    for s_a, s_b in zip(s_grid[:-1], s_grid[1:]):
        base = _integrate(rate, base, s_a, s_b)
        out.append(base)
    return np.array(out)
