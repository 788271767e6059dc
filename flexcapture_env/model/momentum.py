"""Momentum-based kinematics of the free-floating robot (paper section II.D, eq. 5-6).

Pure functions of a ``FlexibleSpaceRobot`` and a configuration ``q``, through its public methods
and its evaluator (``robot.evaluator``, ``backends.py``: the compiled kernel or the readable
equations); the robot itself does not use this module.

Notation (q = [q_b, theta, q_f], q_b = (x0, y0, theta0)):

* ``M`` the mass matrix of eq. 2 in blocks M_bb (3x3), M_bj (3 x n_joints), M_bf (3 x n_flex);
* ``J = [J_b, J_j, J_f]`` the end-effector Jacobian d(x, y, angle)/dq (``end_effector_jacobian``),
  split the same way. The angle row is the inertial angle of the hand, theta0 included.

Eq. 5: the base rows of the generalized momentum
------------------------------------------------
The first three rows of M q_dot are dT/dq_b_dot = (p_x, p_y, p_theta0). Because theta0 turns the
whole robot about the base centre of mass r0, p_theta0 is the angular momentum about r0, so the
momenta of eq. 3-4 about the inertial origin are (p_x, p_y, L_z = p_theta0 + x0 p_y - y0 p_x).
Hence

    M_bb q_b_dot + M_bj theta_dot + M_bf q_f_dot = h_b,   h_b = (p_x, p_y, L_z - x0 p_y + y0 p_x),

and with no external force and zero initial momentum (the paper's assumption) h_b = 0: this is
eq. 5, J_b q_dot + J_m theta_dot + J_f q_f_dot = 0, with the paper's J_b, J_m, J_f being our
M_bb, M_bj, M_bf (momentum Jacobians, not end-effector Jacobians).

Eq. 6: the base velocity
------------------------
M_bb is the inertia of the whole robot locked into one rigid body seen from the base coordinates
(positive definite), so

    q_b_dot = -M_bb^-1 (M_bj theta_dot + M_bf q_f_dot)                                   (eq. 6)

The paper prints eq. 6 with a trailing "= 0": that is a typo. The right-hand side is the base
velocity the arm induces; it is zero only for the special joint (and deformation) rates that the
paper calls zero-disturbance motion, which is the reaction null space below.

Generalized Jacobian (Umetani & Yoshida 1989)
---------------------------------------------
Substituting eq. 6 into x_ee_dot = J_b q_b_dot + J_j theta_dot + J_f q_f_dot:

    x_ee_dot = J* theta_dot + J*_f q_f_dot,
    J*   = J_j - J_b M_bb^-1 M_bj        (rows x, y[, angle]; n_joints columns)
    J*_f = J_f - J_b M_bb^-1 M_bf        (n_flex columns)

This is the planar form of SpaceDyn's J* = J_m - J_s H_b^-1 H_bm: our J_b already contains the
[I, -(p_e - r_0)x; 0, I] map J_s, and M_bb, M_bj play H_b, H_bm. It holds at zero momentum only.

Reaction null space (Nenchev)
-----------------------------
The theta0 row of eq. 6 reads

    theta0_dot = a_j theta_dot + a_f q_f_dot,   a_j = -e3^T M_bb^-1 M_bj,  a_f = -e3^T M_bb^-1 M_bf.

Joint rates in the null space of the row a_j leave the base attitude undisturbed (the reaction
null space; n_joints - 1 dimensional when a_j != 0). The flexible rates enter the same row as a
disturbance a_f q_f_dot that no choice of joint rate in the null space removes; to cancel it, a
joint rate outside the null space with a_j theta_dot = -a_f q_f_dot is needed, which
``reactionless_joint_velocity`` does when given ``qd_flex``. In the rigid planning model
(q_f = q_f_dot = 0, as the paper plans) the disturbance vanishes.

Reactionless end-effector motion
--------------------------------
A Cartesian hand velocity v (2D position) with zero base rotation solves

    [ J*_pos ] theta_dot = [ v - J*_f,pos q_f_dot ]
    [  a_j   ]             [    - a_f q_f_dot     ]

three equations. For three joints (``three_link``) the system is square and, away from
singularities, has one solution; for more joints the minimum-norm solution is returned. For two
joints (``paper_2link``) the two position rows already fix theta_dot = J*^-1 v, and the base turns
at a_j theta_dot: a reactionless hand motion is impossible in general (paper Fig. 2).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import scipy.linalg

from flexcapture_env.model.backends import base_coupling
from flexcapture_env.model.validation import as_finite_vector

if TYPE_CHECKING:
    from flexcapture_env.model.robot import FlexibleSpaceRobot

#: Index of theta0 in the base coordinates.
_THETA0 = 2
#: Condition number beyond which a square solve is reported as singular.
SINGULAR_CONDITION = 1e10


class NotRedundantError(ValueError):
    """The arm has too few joints to move the hand without rotating the base."""


_vector = as_finite_vector


def _n_flex(robot: FlexibleSpaceRobot) -> int:
    return robot.flex_slice.stop - robot.flex_slice.start


def _coupling(robot: FlexibleSpaceRobot, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(B_j, B_f) = (-M_bb^-1 M_bj, -M_bb^-1 M_bf): the base velocity map of eq. 6."""
    return base_coupling(robot.mass_matrix(q), robot.n_joints)


@dataclass(frozen=True)
class FreeFloatingMaps:
    """Every zero-momentum velocity map at one configuration, from one mass-matrix evaluation.

    :param B_j: -M_bb^-1 M_bj (3, n_joints): base velocity (x0_dot, y0_dot, theta0_dot) per joint rate.
    :param B_f: -M_bb^-1 M_bf (3, n_flex): base velocity per flexible rate.
    :param J_star: generalized Jacobian (3, n_joints), rows x [m], y [m], angle [rad] per rad.
    :param J_star_f: its flexible part (3, n_flex).
    """

    B_j: np.ndarray
    B_f: np.ndarray
    J_star: np.ndarray
    J_star_f: np.ndarray

    @property
    def attitude_joint_row(self) -> np.ndarray:
        """a_j: theta0_dot per unit joint rate."""
        return self.B_j[_THETA0]

    @property
    def attitude_flex_row(self) -> np.ndarray:
        """a_f: theta0_dot per unit flexible rate."""
        return self.B_f[_THETA0]


def free_floating_maps(robot: FlexibleSpaceRobot, q) -> FreeFloatingMaps:
    """B_j, B_f of eq. 6 and the generalized Jacobian J*, J*_f at q (module docstring).

    The numba backend evaluates them in one compiled call (``_momentum_kernel``)."""
    return FreeFloatingMaps(*robot.evaluator.free_floating_maps(robot._q(q)))


def base_velocity_map(robot: FlexibleSpaceRobot, q) -> tuple[np.ndarray, np.ndarray]:
    """Matrices (B_j, B_f) with q_b_dot = B_j theta_dot + B_f q_f_dot at zero momentum (eq. 6).

    B_j = -M_bb^-1 M_bj, shape (3, n_joints); B_f = -M_bb^-1 M_bf, shape (3, n_flex).
    Rows: x0_dot [m/s], y0_dot [m/s], theta0_dot [rad/s] per unit joint / flexible rate.
    """
    return _coupling(robot, robot._q(q))


def base_velocity(robot: FlexibleSpaceRobot, q, qd_joint, qd_flex=None, momentum=None) -> np.ndarray:
    """Base velocity (x0_dot [m/s], y0_dot [m/s], theta0_dot [rad/s]) from eq. 5-6:
    ``robot.base_velocity`` (its docstring has the parameters and units)."""
    return robot.base_velocity(q, qd_joint, qd_flex, momentum=momentum)


def generalized_jacobian(robot: FlexibleSpaceRobot, q, include_flex: bool = False, rows: int = 3):
    """Generalized Jacobian of the end-effector under zero momentum (Umetani-Yoshida):
    ``robot.generalized_jacobian``.

    J* = J_ee,j - J_ee,b M_bb^-1 M_bj, shape (rows, n_joints), rows (x [m], y [m][, angle [rad]])
    per rad of joint motion.

    :param include_flex: also return J*_f = J_ee,f - J_ee,b M_bb^-1 M_bf, shape (rows, n_flex),
        as a tuple (J*, J*_f); then x_ee_dot = J* theta_dot + J*_f q_f_dot.
    :param rows: 2 (position) or 3 (position and hand angle).
    """
    return robot.generalized_jacobian(q, include_flex=include_flex, rows=rows)


@dataclass(frozen=True)
class ReactionNullSpace:
    """Joint rates that leave the base attitude undisturbed at zero momentum.

    :param basis: orthonormal columns (n_joints, n_joints - 1) spanning {theta_dot : a_j theta_dot = 0}.
    :param attitude_joint_row: a_j (n_joints,), theta0_dot per unit joint rate [rad/s per rad/s].
    :param attitude_flex_row: a_f (n_flex,), the flexible disturbance: theta0_dot = a_j theta_dot
        + a_f q_f_dot; joint rates in ``basis`` do nothing about the a_f q_f_dot part.
    """

    basis: np.ndarray
    attitude_joint_row: np.ndarray
    attitude_flex_row: np.ndarray

    def base_rotation_rate(self, qd_joint, qd_flex=None) -> float:
        """theta0_dot [rad/s] = a_j theta_dot + a_f q_f_dot."""
        rate = float(self.attitude_joint_row @ np.asarray(qd_joint, dtype=float))
        if qd_flex is not None:
            rate += float(self.attitude_flex_row @ np.asarray(qd_flex, dtype=float))
        return rate


def reaction_null_space(robot: FlexibleSpaceRobot, q) -> ReactionNullSpace:
    """Nenchev's reaction null space of the base attitude at configuration q (module docstring)."""
    B_j, B_f = _coupling(robot, robot._q(q))
    a_j, a_f = B_j[_THETA0].copy(), B_f[_THETA0].copy()
    return ReactionNullSpace(scipy.linalg.null_space(a_j[None, :], rcond=0.0), a_j, a_f)


def reactionless_joint_velocity(
    robot: FlexibleSpaceRobot,
    q,
    xdot_ee,
    qd_flex=None,
    allow_base_rotation: bool = False,
) -> np.ndarray:
    """Joint rates [rad/s] moving the hand at ``xdot_ee`` = (x_dot, y_dot) [m/s] with theta0_dot = 0.

    Solves the 3-row system of the module docstring. With ``qd_flex`` the flexible contribution
    J*_f q_f_dot to the hand and a_f q_f_dot to the base attitude are compensated; without it the
    rigid (q_f_dot = 0) relation is used.

    :param allow_base_rotation: for arms with fewer than 3 joints (``paper_2link``) a reactionless
        hand motion is impossible in general; by default that raises ``NotRedundantError``.
        With True the generalized-Jacobian solution J*^-1 (v - J*_f q_f_dot) is returned instead:
        the hand velocity is exact and the base turns at a_j theta_dot.
    :raises NotRedundantError: fewer than 3 joints and ``allow_base_rotation`` False.
    :raises ValueError: bad shapes, or a singular configuration.
    """
    q = robot._q(q)
    v = _vector(xdot_ee, 2, "xdot_ee")
    n_f = _n_flex(robot)
    qd_flex = np.zeros(n_f) if qd_flex is None else _vector(qd_flex, n_f, "qd_flex")
    maps = free_floating_maps(robot, q)
    J_star, J_star_f = maps.J_star[:2], maps.J_star_f[:2]
    task = v - J_star_f @ qd_flex
    if robot.n_joints < 3:
        if not allow_base_rotation:
            raise NotRedundantError(
                f"{robot.n_joints} joints cannot realise a 2D hand velocity and hold the base attitude "
                "(3 constraints); pass allow_base_rotation=True for the generalized-Jacobian solution"
            )
        return _solve_square(J_star, task, "generalized Jacobian")
    A = np.vstack([J_star, maps.attitude_joint_row[None, :]])
    rhs = np.concatenate([task, [-maps.attitude_flex_row @ qd_flex]])
    if robot.n_joints == 3:
        return _solve_square(A, rhs, "reactionless (J*, a_j) system")
    return np.linalg.pinv(A) @ rhs


def _solve_square(A: np.ndarray, b: np.ndarray, what: str) -> np.ndarray:
    cond = np.linalg.cond(A)
    if not np.isfinite(cond) or cond > SINGULAR_CONDITION:
        raise ValueError(f"singular configuration: the {what} has condition number {cond:.3g}")
    return np.linalg.solve(A, b)
