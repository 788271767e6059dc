"""Rigid-equivalent joint coordinates: the output a sampled joint controller can track exactly.

Why not the joint angle itself
------------------------------
Eliminating the base and flexible accelerations gives theta_dd = M_red^-1 (tau + J*^T F - h_red)
(:mod:`~flexcapture_env.control.reduced`), and the paper's computed torque tracks theta with
it. That law compensates, through h_red, the elastic forces of every link mode with the
*model's* stiffness, and it leaves the locked-joint vibration modes as its zero dynamics.
Measured on the shipped configs (1 ms hold, exact model otherwise):

* a stiffness over-estimate of 5 % (``three_link``) or 20 % (``paper_2link``) in the model makes
  the closed loop diverge within 0.5-2.5 s - the compensation turns into positive feedback on
  the link modes;
* with the exact model it tracks, but the links keep ringing after a move in their locked-joint
  modes (1.4 Hz, 0.9 % damped in ``three_link``; 23 Hz, undamped in ``paper_2link``);
* without joint armature (``joint_armature_kgm2`` = 0) the joint inertia seen at high frequency,
  M_red, is only the beam mass the deformation cannot hold in place (6e-5 and 3e-3 kg m^2,
  500-4000 times less than the rigid arm's), the joint answers a torque on the time scale of
  the joint-free modes (up to 4.4 kHz), and no 1 ms hold realises the law at all.

Joint-space momentum
--------------------
Lagrange's equations in momentum form, p = M qd, read p_dot = g + Q with
g = dT/dq - dV/dq - D qd = Mdot qd - h. The strain energy and the damping act on the flexible
coordinates only, so on the joint and base rows g holds only velocity terms. With the base
momentum p_b eliminated through S = M_jb M_bb^-1 (F_b = 0),

    pi    = p_j - S p_b = Mt_jj theta_dot + Mt_jf q_f_dot,
    Mt_jj = M_jj - S M_bj,    Mt_jf = M_jf - S M_bf          (the base-eliminated inertia)
    pi_dot = tau + g_j - S g_b - S_dot p_b + J_b*^T F,       J_b* = J_j - J_b M_bb^-1 M_bj,

i.e. the torque drives pi through the *rigid* inertia, and no elastic force enters. The
rigid-equivalent joint rate and angle are

    w = Mt_jj^-1 pi = theta_dot + G q_f_dot,    y = theta + G q_f,    G = Mt_jj^-1 Mt_jf:

the joint motion of a rigid arm with the same momentum (at rest and undeformed, y = theta).
The law

    tau = Mt_jj a + Mt_jj_dot w - g_j + S g_b + S_dot p_b - J_b*^T F                    (*)

gives w_dot = a exactly, in continuous time, with every term a smooth function of (q, qd) (Mdot
= C + C^T from the model's Coriolis matrix), so a 1 ms zero-order hold realises it to O(dt),
and it contains no stiffness at all: a stiffness error of the model does not enter it.
y_dot = w + G_dot q_f differs from w by a product of the flexible deflection and the rates.

Zero dynamics: with y held, the momentum pi vanishes and the links vibrate in their joint-free
modes (fast, structurally damped only). The slow locked-joint modes (1.4 Hz for ``three_link``,
23 Hz for ``paper_2link``) are *not* zero dynamics of y: they appear in y and w and are damped
by the tracking loop, so a joint loop on (y, w) is also a vibration damper.
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from flexcapture_env.control import _kernel
from flexcapture_env.control.reduced import as_vector, block, index_set
from flexcapture_env.model.robot import FlexibleSpaceRobot

#: Model backend whose packed parameters the compiled path (``control/_kernel.py``) evaluates.
COMPILED_BACKEND = "numba"


@dataclass(frozen=True)
class RigidEquivalentState:
    """The momentum quantities at one state (module docstring for the symbols).

    :param y: rigid-equivalent joint angles (n_joints,) [rad].
    :param w: rigid-equivalent joint rates (n_joints,) [rad/s].
    :param Mt_jj: base-eliminated joint inertia (n_joints, n_joints).
    :param bias: Mt_jj_dot w - g_j + S g_b + S_dot p_b: the torque at a = 0 without force.
    :param base_coupling: M_bb^-1 M_bj (n_base, n_joints), for the generalized Jacobian.
    :param p: generalized momentum M qd (n_dof,).
    """

    q: np.ndarray
    qd: np.ndarray
    y: np.ndarray
    w: np.ndarray
    Mt_jj: np.ndarray
    bias: np.ndarray
    joints: np.ndarray
    base: np.ndarray
    base_coupling: np.ndarray
    p: np.ndarray

    def generalized_jacobian(self, J: np.ndarray) -> np.ndarray:
        """J_b* = J_j - J_b M_bb^-1 M_bj for Jacobian rows J (k, n_dof): (k, n_joints)."""
        J_star = J[:, self.joints]
        if len(self.base):
            J_star = J_star - J[:, self.base] @ self.base_coupling
        return J_star

    def torque(self, a: np.ndarray, J: np.ndarray | None = None,
               f_ee: np.ndarray | None = None) -> np.ndarray:
        """Law (*): the torque giving w_dot = a under the hand force f_ee (J: hand Jacobian
        (>= len(f_ee) rows, n_dof), required with a force)."""
        tau = self.Mt_jj @ a + self.bias
        if f_ee is not None:
            if J is None:
                raise ValueError("the hand Jacobian J is required with a hand force")
            tau = tau - self.generalized_jacobian(J[: f_ee.shape[0]]).T @ f_ee
        return tau


class RigidEquivalent:
    """Evaluates :class:`RigidEquivalentState` for a model robot.

    With the robot's ``"numba"`` backend :meth:`evaluate` and :meth:`outputs` run one compiled
    call (``flexcapture_env/control/_kernel.py``, ~20 us instead of ~150 us for 15 dof); the
    numpy code (:meth:`_evaluate_numpy`, :meth:`_outputs_numpy`) is the readable reference
    and runs for the ``"numpy"`` backend.

    :param robot: the controller's model.
    :param frozen: coordinates held fixed in the model and the plant (base and/or flexible
        indices), e.g. the base of a clamped robot; they drop out of the momentum balance.
    """

    def __init__(self, robot: FlexibleSpaceRobot, frozen: Sequence[int] = ()) -> None:
        self.robot = robot
        frozen_set = {int(i) for i in frozen}
        joints = np.arange(robot.n_dof)[robot.joint_slice]
        for i in frozen_set:
            if not 0 <= i < robot.n_dof or i in set(joints.tolist()):
                raise ValueError(f"frozen index {i} must be a base or flexible coordinate "
                                 f"in 0..{robot.n_dof - 1}")
        self.joints = joints
        self.base = np.array([i for i in range(robot.n_dof)[robot.base_slice]
                              if i not in frozen_set], dtype=int)
        self.flex = np.array([i for i in range(robot.n_dof)[robot.flex_slice]
                              if i not in frozen_set], dtype=int)
        self._j, self._b, self._f = (index_set(self.joints), index_set(self.base),
                                     index_set(self.flex))
        self._jf = index_set(np.concatenate([self.joints, self.flex]))
        self._n_dof = robot.n_dof
        #: (joints, base, flex) as contiguous int64 arrays for the compiled kernel.
        self._kernel_indices = tuple(np.ascontiguousarray(a, dtype=np.int64)
                                     for a in (self.joints, self.base, self.flex))

    @property
    def compiled(self) -> bool:
        """Whether :meth:`evaluate` and :meth:`outputs` run the compiled kernel (the robot's
        backend is ``"numba"``) rather than the numpy reference path."""
        return self.robot.backend == COMPILED_BACKEND

    def _check_state(self, q, qd) -> tuple[np.ndarray, np.ndarray]:
        """(q, qd) as finite contiguous float vectors (n_dof,); ValueError otherwise."""
        return as_vector(q, self._n_dof, "q"), as_vector(qd, self._n_dof, "qd")

    def _singular(self, q: np.ndarray) -> np.linalg.LinAlgError:
        """The error of the compiled path for a singular M_bb or Mt_jj (numpy's type)."""
        return np.linalg.LinAlgError(
            f"singular base or base-eliminated joint inertia (M_bb or Mt_jj) at q = {q}")

    def outputs(self, q, qd) -> tuple[np.ndarray, np.ndarray]:
        """(y, w): rigid-equivalent joint angles [rad] and rates [rad/s] (cheaper than
        :meth:`evaluate`: no Coriolis matrix); ValueError on wrong shapes."""
        q, qd = self._check_state(q, qd)
        if not self.compiled:
            return self._outputs_numpy(q, qd)
        robot = self.robot
        ok, y, w = _kernel.rigid_equivalent_outputs(robot.fpar, robot.ipar, q, qd,
                                                    *self._kernel_indices)
        if not ok:
            raise self._singular(q)
        return y, w

    def _outputs_numpy(self, q: np.ndarray, qd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Reference path of :meth:`outputs` (readable numpy; q, qd already checked)."""
        Mt_jj, Mt_jf, _ = self._base_eliminated(self.robot.mass_matrix(q))
        return self._y_w(q, qd, Mt_jj, Mt_jf)

    def rigid_inertia(self, q) -> np.ndarray:
        """Mt_jj(q): the joint inertia of the rigid arm on the free base (n_joints, n_joints)."""
        q = as_vector(q, self.robot.n_dof, "q")
        return self._base_eliminated(self.robot.mass_matrix(q))[0]

    def _base_eliminated(self, M: np.ndarray):
        j, b, f, n_j = self._j, self._b, self._f, len(self.joints)
        M_jj, M_jf = block(M, j, j), block(M, j, f)
        if not len(self.base):
            return M_jj, M_jf, np.zeros((0, n_j))
        coupling = np.linalg.solve(block(M, b, b), block(M, b, self._jf))
        M_jb = block(M, j, b)
        Mt_jj = M_jj - M_jb @ coupling[:, :n_j]
        Mt_jf = M_jf - M_jb @ coupling[:, n_j:]
        return 0.5 * (Mt_jj + Mt_jj.T), Mt_jf, coupling[:, :n_j]

    def _y_w(self, q, qd, Mt_jj, Mt_jf):
        j, f = self._j, self._f
        if not len(self.flex):
            return q[j].copy(), qd[j].copy()
        corr = np.linalg.solve(Mt_jj, Mt_jf @ np.column_stack([q[f], qd[f]]))
        return q[j] + corr[:, 0], qd[j] + corr[:, 1]

    def evaluate(self, q, qd) -> RigidEquivalentState:
        """All quantities of the law (*) at (q, qd); ValueError on wrong shapes.

        With the ``"numba"`` model backend one compiled call (``control/_kernel.py``) evaluates
        them; otherwise :meth:`_evaluate_numpy`, the readable reference, does.
        """
        q, qd = self._check_state(q, qd)
        if not self.compiled:
            return self._evaluate_numpy(q, qd)
        return self._evaluate_compiled(q, qd)

    def _evaluate_compiled(self, q: np.ndarray, qd: np.ndarray) -> RigidEquivalentState:
        """:meth:`evaluate` by the compiled kernel (q, qd already checked)."""
        robot = self.robot
        ok, y, w, Mt_jj, bias, coupling, p = _kernel.rigid_equivalent_state(
            robot.fpar, robot.ipar, q, qd, *self._kernel_indices)
        if not ok:
            raise self._singular(q)
        return RigidEquivalentState(q, qd, y, w, Mt_jj, bias, self.joints, self.base, coupling, p)

    def _evaluate_numpy(self, q: np.ndarray, qd: np.ndarray) -> RigidEquivalentState:
        """Reference path of :meth:`evaluate`: the module docstring's equations in numpy
        (q, qd already checked)."""
        robot = self.robot
        M = robot.mass_matrix(q)
        C = robot.coriolis_matrix(q, qd)
        M_dot = C + C.T
        h = C @ qd + robot.elastic_forces(q) + robot.damping @ qd
        g = M_dot @ qd - h
        p = M @ qd
        j, b = self._j, self._b
        Mt_jj, Mt_jf, coupling = self._base_eliminated(M)
        y, w = self._y_w(q, qd, Mt_jj, Mt_jf)
        Mt_jj_dot = block(M_dot, j, j)
        bias_momentum = -g[j]
        if len(self.base):
            # S = M_jb M_bb^-1 = coupling^T; S_dot = (Mdot_jb - S Mdot_bb) M_bb^-1 (M_bb symmetric).
            S = coupling.T
            S_dot = np.linalg.solve(block(M, b, b),
                                    (block(M_dot, j, b) - S @ block(M_dot, b, b)).T).T
            Mt_jj_dot = Mt_jj_dot - S_dot @ block(M, b, j) - S @ block(M_dot, b, j)
            bias_momentum = bias_momentum + S @ g[b] + S_dot @ p[b]
        bias = Mt_jj_dot @ w + bias_momentum
        return RigidEquivalentState(q, qd, y, w, Mt_jj, bias, self.joints, self.base, coupling, p)
