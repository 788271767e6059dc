"""Reduced joint-space dynamics of the free-floating flexible robot (paper eq. 7-10, done properly).

Partition of eq. 2
------------------
Write eq. 2, ``M qdd + c + dV/dq + D qd = Q``, with the bias ``h = c + dV/dq + D qd`` (Coriolis
and centrifugal forces, elastic forces - the paper's K_ff q_f of eq. 8, geometric stiffening
included - and structural damping), and split q into the actuated joints j (theta) and the
passive coordinates r: the base b = (x0, y0, theta0) and the flexible coordinates f. A free-floating
base has F_b = 0 and the flexible rows have no input, so with a force F on the hand
(generalized force J^T F, J = d(x, y[, angle])/dq) eq. 2 reads

    M_jj a_j + M_jr a_r + h_j = tau + J_j^T F                                 (joint rows, eq. 7)
    M_rj a_j + M_rr a_r + h_r =       J_r^T F                                 (passive rows, eq. 8)

Elimination of the passive accelerations
----------------------------------------
M_rr is a diagonal block of the positive definite M, hence positive definite, so the passive
rows give (eq. 9 generalised from f to r = [b, f])

    a_r = A a_j + a_r0 + M_rr^-1 J_r^T F,     A = -M_rr^-1 M_rj,   a_r0 = -M_rr^-1 h_r.

Substituting into the joint rows (eq. 10) gives the reduced joint-space dynamics

    M_red a_j + h_red = tau + J*^T F,
    M_red = M_jj - M_jr M_rr^-1 M_rj            (Schur complement of M_rr in M; symmetric p.d.)
    h_red = h_j  - M_jr M_rr^-1 h_r
    J*    = J_j  - J_r  M_rr^-1 M_rj = J_j + J_r A.

J* is the generalized Jacobian of the hand at the acceleration level: the hand acceleration is

    x_dd = J qdd + Jdot qd = J* a_j + J_r (a_r0 + M_rr^-1 J_r^T F) + Jdot qd,

and J*^T F is the reaction of the hand force on the joints once the base and the links have
yielded to it. With the flexible coordinates frozen (r = b only), J* = J_j - J_b M_bb^-1 M_bj is
Umetani and Yoshida's generalized Jacobian (``flexcapture_env.model.momentum``); eliminating the
flexible accelerations too adds their instantaneous (inertial) response to the joints.

Eq. 10 of the paper writes this for r = f only (a fixed base); eq. 11 then mixes x and q and
eq. 14 drops the flexible terms. Coordinates can also be *frozen* (``frozen=``): they take no
part (zero acceleration; their rows are held by constraint forces), which models a clamped base
(frozen = base) or a rigid arm (frozen = flex) - the controller's model must match the plant's
constraints for the closed loop to be exact.
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import scipy.linalg

from flexcapture_env.model.robot import FlexibleSpaceRobot
from flexcapture_env.model.validation import as_finite_vector

#: Hand task rows of the end-effector Jacobian: x, y (position) or x, y, angle (wrench).
POSITION_ROWS = 2
POSE_ROWS = 3


def index_set(indices: np.ndarray) -> slice | np.ndarray:
    """A slice when ``indices`` are contiguous and ascending (cheap views), else the array."""
    indices = np.asarray(indices, dtype=int)
    if len(indices) and np.array_equal(indices, np.arange(indices[0], indices[0] + len(indices))):
        return slice(int(indices[0]), int(indices[0]) + len(indices))
    return indices


def block(M: np.ndarray, rows: slice | np.ndarray, cols: slice | np.ndarray) -> np.ndarray:
    """M[rows, cols] as a 2-D block for any mix of slices and index arrays."""
    if isinstance(rows, slice) and isinstance(cols, slice):
        return M[rows, cols]
    return M[rows][:, cols]


as_vector = as_finite_vector


def as_wrench(f_ee) -> np.ndarray | None:
    """Hand force (f_x, f_y) [N] or wrench (f_x, f_y, m_z) [N, N m]; None stays None."""
    if f_ee is None:
        return None
    arr = np.asarray(f_ee, dtype=float)
    if arr.shape not in ((POSITION_ROWS,), (POSE_ROWS,)):
        raise ValueError(f"f_ee must have shape (2,) or (3,), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"f_ee contains NaN or infinity: {arr}")
    return arr


@dataclass(frozen=True)
class ReducedState:
    """The reduced dynamics at one state (q, qd); see the module docstring for the symbols.

    :param M_red: reduced joint inertia (n_joints, n_joints).
    :param h_red: reduced bias (n_joints,).
    :param A: passive acceleration per joint acceleration, -M_rr^-1 M_rj (n_passive, n_joints).
    :param a_r0: passive acceleration at zero joint acceleration and no hand force (n_passive,).
    """

    robot: FlexibleSpaceRobot
    q: np.ndarray
    qd: np.ndarray
    joints: np.ndarray
    passive: np.ndarray
    M: np.ndarray
    M_rr_factor: tuple
    M_red: np.ndarray
    h_red: np.ndarray
    A: np.ndarray
    a_r0: np.ndarray

    def generalized_jacobian(self, J: np.ndarray) -> np.ndarray:
        """J* = J_j + J_r A for rows J (k, n_dof) of a hand Jacobian; shape (k, n_joints)."""
        return J[:, self.joints] + J[:, self.passive] @ self.A

    def joint_force(self, J: np.ndarray, f_ee: np.ndarray | None) -> np.ndarray:
        """J*^T F: the hand force seen by the joints through the reduced dynamics (n_joints,)."""
        if f_ee is None:
            return np.zeros(len(self.joints))
        return self.generalized_jacobian(J[: f_ee.shape[0]]).T @ f_ee

    def torque(self, a_j: np.ndarray, J: np.ndarray | None = None,
               f_ee: np.ndarray | None = None) -> np.ndarray:
        """Joint torque giving joint acceleration ``a_j`` under the hand force ``f_ee``:
        tau = M_red a_j + h_red - J*^T F (J: hand Jacobian, needed only with a force)."""
        tau = self.M_red @ a_j + self.h_red
        if f_ee is not None:
            if J is None:
                J = self.robot.end_effector_jacobian(self.q)
            tau = tau - self.joint_force(J, f_ee)
        return tau

    def passive_acceleration(self, a_j: np.ndarray, J: np.ndarray | None = None,
                             f_ee: np.ndarray | None = None) -> np.ndarray:
        """a_r = A a_j + a_r0 + M_rr^-1 J_r^T F (n_passive,)."""
        a_r = self.A @ a_j + self.a_r0
        if f_ee is not None and len(self.passive):
            if J is None:
                J = self.robot.end_effector_jacobian(self.q)
            J_r = J[: f_ee.shape[0], self.passive]
            a_r = a_r + scipy.linalg.cho_solve(self.M_rr_factor, J_r.T @ f_ee)
        return a_r

    def hand_drift(self, J: np.ndarray, J_dot: np.ndarray, f_ee: np.ndarray | None,
                   rows: int = POSITION_ROWS) -> np.ndarray:
        """Hand acceleration at zero joint acceleration, first ``rows`` rows:
        J_r (a_r0 + M_rr^-1 J_r^T F) + Jdot qd. J, J_dot: the full (3, n_dof) hand Jacobian
        and its rate (the force may be a 3-wrench)."""
        a_r = self.passive_acceleration(np.zeros(len(self.joints)), J, f_ee)
        return J[:rows, self.passive] @ a_r + J_dot[:rows] @ self.qd


class ReducedDynamics:
    """Evaluates :class:`ReducedState` for a model robot.

    :param robot: the controller's (estimated) model.
    :param frozen: coordinate indices held fixed in the model (base and/or flexible indices;
        empty for the free-floating flexible robot, the default).
    """

    def __init__(self, robot: FlexibleSpaceRobot, frozen: Sequence[int] = ()) -> None:
        self.robot = robot
        joints = np.arange(robot.n_dof)[robot.joint_slice]
        frozen_set = {int(i) for i in frozen}
        for i in frozen_set:
            if not 0 <= i < robot.n_dof:
                raise ValueError(f"frozen index {i} out of range 0..{robot.n_dof - 1}")
            if i in set(joints.tolist()):
                raise ValueError(f"frozen index {i} is a joint; only base and flexible "
                                 "coordinates can be frozen")
        self.frozen = np.array(sorted(frozen_set), dtype=int)
        self.joints = joints
        self.passive = np.array(
            [i for i in range(robot.n_dof) if i not in frozen_set and i not in set(joints.tolist())],
            dtype=int,
        )
        self._j, self._r = index_set(self.joints), index_set(self.passive)

    @property
    def n_joints(self) -> int:
        return len(self.joints)

    def evaluate(self, q, qd) -> ReducedState:
        """The reduced dynamics at (q, qd); raises ValueError on wrong shapes."""
        robot = self.robot
        return self._evaluate(as_vector(q, robot.n_dof, "q"), as_vector(qd, robot.n_dof, "qd"))

    def _evaluate(self, q: np.ndarray, qd: np.ndarray, M: np.ndarray | None = None) -> ReducedState:
        """:meth:`evaluate` for a checked state; ``M``, when given, must be the model's
        ``mass_matrix(q)`` (a caller that already has it saves its evaluation)."""
        robot = self.robot
        if M is None:
            M = robot.mass_matrix(q)
        h = robot.velocity_forces(q, qd) + robot.elastic_forces(q) + robot.damping @ qd
        j, r, n_j = self._j, self._r, len(self.joints)
        M_jj = block(M, j, j)
        if len(self.passive) == 0:
            return ReducedState(robot, q, qd, self.joints, self.passive, M,
                                (np.zeros((0, 0)), False), M_jj, h[j], np.zeros((0, n_j)),
                                np.zeros(0))
        M_jr = block(M, j, r)
        factor = scipy.linalg.cho_factor(block(M, r, r))
        X = scipy.linalg.cho_solve(factor, np.column_stack([M_jr.T, h[r]]))
        A, a_r0 = -X[:, :n_j], -X[:, n_j]
        M_red = M_jj + M_jr @ A
        M_red = 0.5 * (M_red + M_red.T)
        h_red = h[j] + M_jr @ a_r0
        return ReducedState(robot, q, qd, self.joints, self.passive, M, factor, M_red, h_red,
                            A, a_r0)
