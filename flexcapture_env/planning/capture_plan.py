"""The capture approach plan (paper section II.E phases 2-3, III.A): hand line -> knots -> joint reference.

``plan_capture_trajectory`` chains the three steps of the paper:

1. Cartesian path: a rest-to-rest straight line from the hand's initial position (undeformed arm)
   to the capture point, cycloidal trigonometric timing, hand angle held (``trig_spline``);
2. knot points equally spaced along the line (in path parameter s, i.e. in arc length: the joint
   path is a function of s, and equal spacing in s keeps the spline's interpolation error even;
   equal spacing in time would crowd the knots at the ends where the hand barely moves), and the
   free-floating inverse kinematics at them (``inverse_kinematics``), which also predicts the
   base pose at each knot;
3. a C2 joint reference through the knots with zero end velocity and acceleration
   (``trig_spline.JointSpline``), to be tracked by the joint controller or prescribed in
   ``simulate``.

``joint_interpolated_plan`` is the naive comparison: the joints move on a straight line in joint
space (same cycloidal timing) from the start to end angles chosen by ``end``:

* ``"fixed_base"`` (default): the IK a fixed-base arm would use - base assumed not to move, hand
  angle held with 3 joints (the paper's constant orientation) - i.e. the planner that ignores the
  free-floating base altogether. The base rotates and the hand misses the target;
* ``"reactionless"`` / ``"generalized_jacobian"``: the end angles of that free-floating plan, so
  both plans share their joint end points and differ only in the joint path between them. Since
  theta0 is non-holonomic, the straight joint line then turns the base on the way (and a little
  at the end), the reactionless path does not.
"""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from flexcapture_env.planning.inverse_kinematics import (
    ATOL,
    IK_MODES,
    MODES,
    RTOL,
    predict_base_motion,
    rigid_configuration,
    solve_ik_along_path,
)
from flexcapture_env.planning.trig_spline import CartesianTrigSpline, JointSpline, cycloidal_inverse

if TYPE_CHECKING:
    from flexcapture_env.model.robot import FlexibleSpaceRobot

DEFAULT_KNOTS = 11


@dataclass(frozen=True)
class CapturePlan:
    """A planned approach: hand path, knots, predicted base poses and the joint reference.

    :param mode: ``"reactionless"``, ``"generalized_jacobian"`` or ``"joint_interpolated"``.
    :param cartesian: the planned hand path (for ``"joint_interpolated"``: the straight line the
        naive plan is meant to replace; the hand does not follow it).
    :param knot_s: path parameters of the knots (K,); ``knot_times`` their times [s].
    :param knot_joint_angles: (K, n_joints) [rad]; ``knot_base_poses`` (K, 3) predicted
        (x0 [m], y0 [m], theta0 [rad]); ``knot_end_effector`` (K, 3) predicted hand pose; all of
        the rigid planning model (q_f = 0).
    :param joint_spline: the joint reference; ``joint_indices`` where the joints sit in q.
    """

    mode: str
    cartesian: CartesianTrigSpline
    knot_s: np.ndarray
    knot_times: np.ndarray
    knot_joint_angles: np.ndarray
    knot_base_poses: np.ndarray
    knot_end_effector: np.ndarray
    joint_spline: JointSpline
    joint_indices: tuple[int, ...]

    @property
    def duration_s(self) -> float:
        return self.cartesian.duration_s

    @property
    def target_xy(self) -> np.ndarray:
        return self.cartesian.end_xy

    @property
    def end_joint_angles(self) -> np.ndarray:
        return self.knot_joint_angles[-1]

    @property
    def predicted_base_rotation_rad(self) -> float:
        """theta0(end) - theta0(start) of the rigid planning model [rad]."""
        return float(self.knot_base_poses[-1, 2] - self.knot_base_poses[0, 2])

    def cartesian_reference(self, t):
        """(p [m], v [m/s], a [m/s^2]) of the planned hand path at time(s) t [s]."""
        return self.cartesian.evaluate(t)

    def joint_reference(self, t):
        """(theta_d [rad], theta_d_dot [rad/s], theta_d_ddot [rad/s^2]) at time(s) t [s]; C2, at rest
        outside [0, duration_s]."""
        return self.joint_spline.evaluate(t)

    def prescribed(self) -> dict[int, Callable[[float], tuple[float, float, float]]]:
        """``{q index: f(t) -> (pos, vel, acc)}`` for ``simulate(..., prescribed=...)``."""

        def joint(k: int):
            def f(t: float) -> tuple[float, float, float]:
                th, thd, thdd = self.joint_spline.evaluate(t)
                return float(th[k]), float(thd[k]), float(thdd[k])

            return f

        return {index: joint(k) for k, index in enumerate(self.joint_indices)}


def _check_request(robot: FlexibleSpaceRobot, q0, target_xy, duration_s, n_knots):
    q0 = robot._q(q0, "q0")
    target = np.asarray(target_xy, dtype=float)
    if target.shape != (2,) or not np.all(np.isfinite(target)):
        raise ValueError(f"target_xy must be 2 finite numbers (x, y) [m], got {target_xy!r}")
    if int(n_knots) != n_knots or n_knots < 2:
        raise ValueError(f"n_knots must be an integer >= 2, got {n_knots!r}")
    q_rigid = rigid_configuration(robot, q0[robot.base_slice], q0[robot.joint_slice])
    shoulder = robot.joint1_position(q_rigid)
    reach = float(np.sum(robot.params.length_m))
    distance = float(np.linalg.norm(target - shoulder))
    if distance >= reach:
        raise ValueError(
            f"target {target} m out of reach: {distance:.4g} m from the first joint at {shoulder} m, "
            f"the arm is {reach:.4g} m long (and the base recoils as the arm extends)"
        )
    pose0 = robot.end_effector(q_rigid)
    path = CartesianTrigSpline(pose0[:2], target, pose0[2], duration_s)
    return q_rigid, path, int(n_knots)


def _knots(n_knots: int, duration_s: float) -> tuple[np.ndarray, np.ndarray]:
    s = np.linspace(0.0, 1.0, n_knots)
    return s, duration_s * cycloidal_inverse(s)


def plan_capture_trajectory(
    robot: FlexibleSpaceRobot,
    q0,
    target_xy,
    duration_s: float,
    n_knots: int = DEFAULT_KNOTS,
    mode: str = "reactionless",
    backend: str = "reference",
    rtol: float = RTOL,
    atol: float = ATOL,
) -> CapturePlan:
    """Plan the approach from configuration q0 (at rest, zero momentum) to the capture point.

    :param q0: start configuration (n_dof,); planned with its flexible coordinates set to zero.
    :param target_xy: capture point (x, y) [m], inertial frame.
    :param duration_s: T [s] of the move.
    :param n_knots: knots equally spaced in path parameter, ends included (>= 2).
    :param mode: ``"reactionless"`` (>= 3 joints: zero base attitude change) or
        ``"generalized_jacobian"`` (any arm: hand follows the line, hand angle held with 3 joints,
        base rotates); see ``inverse_kinematics``.
    :param backend: how the knots' IK is integrated: ``"reference"`` (scipy, default) or
        ``"compiled"`` (one numba call, for re-planning); ``inverse_kinematics.solve_ik_along_path``.
    :param rtol: relative, ``atol`` absolute tolerance of the knots' integration
        (``solve_ik_along_path``; the defaults are v0's).
    :raises ValueError: target out of reach, bad shapes; ``NotRedundantError`` (a ValueError)
        for ``"reactionless"`` with fewer than 3 joints.
    """
    if mode not in MODES:
        raise ValueError(f"mode must be one of {MODES}, got {mode!r}")
    q_rigid, path, n_knots = _check_request(robot, q0, target_xy, duration_s, n_knots)
    knot_s, knot_t = _knots(n_knots, path.duration_s)
    ik = solve_ik_along_path(robot, q_rigid, path, knot_s, mode=mode, backend=backend, rtol=rtol, atol=atol)
    spline = JointSpline(knot_s, ik.joint_angles, path.duration_s, end_slopes=(ik.joint_slopes[0], ik.joint_slopes[-1]))
    return CapturePlan(
        mode, path, knot_s, knot_t, ik.joint_angles, ik.base_poses, ik.end_effector, spline, _joint_indices(robot)
    )


def joint_interpolated_plan(
    robot: FlexibleSpaceRobot,
    q0,
    target_xy,
    duration_s: float,
    end: str = "fixed_base",
    end_joint_angles=None,
    n_knots: int = DEFAULT_KNOTS,
) -> CapturePlan:
    """The naive plan: a straight joint-space line from q0's joints to end angles (module docstring).

    :param end: ``"fixed_base"`` (fixed-base IK of the target), ``"reactionless"`` or
        ``"generalized_jacobian"`` (the end angles of that free-floating plan).
    :param end_joint_angles: (n_joints,) [rad]; overrides ``end``.
    The knot base poses and hand poses are predicted with the rigid zero-momentum kinematics.
    """
    q_rigid, path, n_knots = _check_request(robot, q0, target_xy, duration_s, n_knots)
    if end_joint_angles is None:
        if end not in IK_MODES:
            raise ValueError(f"end must be one of {IK_MODES}, got {end!r}")
        end_angles = solve_ik_along_path(robot, q_rigid, path, np.array([0.0, 1.0]), end).joint_angles[-1]
    else:
        end_angles = np.asarray(end_joint_angles, dtype=float)
        if end_angles.shape != (robot.n_joints,) or not np.all(np.isfinite(end_angles)):
            raise ValueError(f"end_joint_angles must be {robot.n_joints} finite angles [rad], got {end_joint_angles!r}")
    start = q_rigid[robot.joint_slice]
    spline = JointSpline(np.array([0.0, 1.0]), np.vstack([start, end_angles]), path.duration_s)
    knot_s, knot_t = _knots(n_knots, path.duration_s)
    angles = spline.of_path(knot_s)
    bases = predict_base_motion(robot, q_rigid, spline.of_path, knot_s)
    hands = np.array([robot.end_effector(rigid_configuration(robot, b, a)) for b, a in zip(bases, angles)])
    return CapturePlan("joint_interpolated", path, knot_s, knot_t, angles, bases, hands, spline, _joint_indices(robot))


def _joint_indices(robot: FlexibleSpaceRobot) -> tuple[int, ...]:
    return tuple(range(robot.joint_slice.start, robot.joint_slice.stop))
