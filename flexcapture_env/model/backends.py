"""The two evaluators of the model behind ``FlexibleSpaceRobot``: compiled kernel or readable equations.

``FlexibleSpaceRobot`` picks one in its constructor (``backend="numba"`` or ``"numpy"``) and
forwards every evaluation to it, so no method branches on the backend. Both classes have the
same methods, each taking validated float vectors q, qd of length n_dof (the robot checks its
inputs) and returning SI quantities (see the robot's method of the same name):

* :class:`NumbaBackend`: the compiled kernels (``_kernel``, ``_momentum_kernel``), the default;
* :class:`NumpyBackend`: the readable equations of ``equations.py`` (slow; for reading and for
  cross-checking the kernel, ``tests/test_kernel_agreement.py``).

``free_floating_maps`` returns the zero-momentum maps of eq. 6 as (B_j, B_f, J*, J*_f) (module
docstring of ``momentum.py``).
"""
from __future__ import annotations

import numpy as np
import scipy.linalg

from flexcapture_env.model import equations
from flexcapture_env.model._kernel import dynamics, elastic
from flexcapture_env.model._momentum_kernel import free_floating_maps_kernel
from flexcapture_env.model.parameters import N_BASE, RobotParameters

#: ``want`` flags of ``_kernel.dynamics`` and the positions of its outputs
_WANT_M, _WANT_C, _WANT_DTDQ, _WANT_MOMENTUM, _WANT_CORIOLIS = 1, 2, 4, 8, 16
_OUT_M, _OUT_C, _OUT_DTDQ, _OUT_MOMENTUM, _OUT_EE, _OUT_CORIOLIS = range(6)
#: the end-effector block of ``dynamics``: x, y, angle, then the rows J_x, J_y, J_dot_x, J_dot_y
_EE_POSE = 3


def base_coupling(M: np.ndarray, n_joints: int) -> tuple[np.ndarray, np.ndarray]:
    """(B_j, B_f) = (-M_bb^-1 M_bj, -M_bb^-1 M_bf) of eq. 6 from the mass matrix M (dense solve)."""
    b, j, f = slice(0, N_BASE), slice(N_BASE, N_BASE + n_joints), slice(N_BASE + n_joints, M.shape[0])
    B = -scipy.linalg.solve(M[b, b], np.hstack([M[b, j], M[b, f]]), assume_a="pos")
    return B[:, :n_joints], B[:, n_joints:]


class NumbaBackend:
    """The compiled kernel on the packed parameters ``fpar``, ``ipar`` (``RobotParameters.packed``).

    :param angle_row: d(hand angle)/dq (n_dof,), constant; the kernel's end-effector block has
        only the position rows.
    """

    name = "numba"

    def __init__(self, params: RobotParameters, fpar: np.ndarray, ipar: np.ndarray, angle_row: np.ndarray):
        self.fpar, self.ipar = fpar, ipar
        self.n_dof = params.n_dof
        self.n_joints = params.n_links
        self.geometric_stiffening = params.geometric_stiffening
        self.angle_row = angle_row

    def mass_matrix(self, q):
        return dynamics(self.fpar, self.ipar, q, np.zeros(self.n_dof), _WANT_M)[_OUT_M]

    def velocity_forces(self, q, qd):
        return dynamics(self.fpar, self.ipar, q, qd, _WANT_C)[_OUT_C]

    def coriolis_matrix(self, q, qd):
        return dynamics(self.fpar, self.ipar, q, qd, _WANT_CORIOLIS)[_OUT_CORIOLIS]

    def kinetic_energy_gradient(self, q, qd):
        return dynamics(self.fpar, self.ipar, q, qd, _WANT_DTDQ)[_OUT_DTDQ]

    def mass_matrix_and_velocity_forces(self, q, qd):
        return dynamics(self.fpar, self.ipar, q, qd, _WANT_M | _WANT_C)[:2]

    def momentum(self, q, qd):
        return dynamics(self.fpar, self.ipar, q, qd, _WANT_MOMENTUM)[_OUT_MOMENTUM]

    def elastic_forces(self, q):
        f = np.zeros(self.n_dof)
        elastic(self.fpar, self.ipar, q, f, np.zeros((1, 1)), False, self.geometric_stiffening)
        return f

    def stiffness_matrix(self, q):
        K = np.zeros((self.n_dof, self.n_dof))
        elastic(self.fpar, self.ipar, q, np.zeros(self.n_dof), K, True, self.geometric_stiffening)
        return K

    def strain_energy(self, q) -> float:
        return float(elastic(self.fpar, self.ipar, q, np.zeros(self.n_dof), np.zeros((1, 1)), False,
                             self.geometric_stiffening))

    def end_effector(self, q):
        return dynamics(self.fpar, self.ipar, q, np.zeros(self.n_dof), 0)[_OUT_EE][:_EE_POSE].copy()

    def end_effector_state(self, q, qd):
        ee = dynamics(self.fpar, self.ipar, q, qd, 0)[_OUT_EE]
        n = self.n_dof
        J = np.zeros((3, n))
        J_dot = np.zeros((3, n))
        J[0], J[1] = ee[3 : 3 + n], ee[3 + n : 3 + 2 * n]
        J_dot[0], J_dot[1] = ee[3 + 2 * n : 3 + 3 * n], ee[3 + 3 * n : 3 + 4 * n]
        J[2] = self.angle_row
        return ee[:_EE_POSE].copy(), J, J_dot

    def free_floating_maps(self, q):
        _, _, B, J_star = free_floating_maps_kernel(self.fpar, self.ipar, q, self.angle_row)
        nj = self.n_joints
        return B[:, :nj], B[:, nj:], J_star[:, :nj], J_star[:, nj:]


class NumpyBackend:
    """The readable equations of ``equations.py`` on ``params``."""

    name = "numpy"

    def __init__(self, params: RobotParameters):
        self.params = params
        self.n_joints = params.n_links

    def mass_matrix(self, q):
        return equations.mass_matrix(self.params, q)

    def velocity_forces(self, q, qd):
        return equations.velocity_forces(self.params, q, qd)

    def coriolis_matrix(self, q, qd):
        return equations.coriolis_matrix(self.params, q, qd)

    def kinetic_energy_gradient(self, q, qd):
        return equations.kinetic_energy_gradient(self.params, q, qd)

    def mass_matrix_and_velocity_forces(self, q, qd):
        return equations.mass_matrix(self.params, q), equations.velocity_forces(self.params, q, qd)

    def momentum(self, q, qd):
        return equations.momentum(self.params, q, qd)

    def elastic_forces(self, q):
        return equations.elastic_forces(self.params, q)

    def stiffness_matrix(self, q):
        return equations.stiffness_matrix(self.params, q)

    def strain_energy(self, q) -> float:
        return float(equations.strain_energy(self.params, q))

    def end_effector(self, q):
        return equations.end_effector(self.params, q)[0]

    def end_effector_state(self, q, qd):
        return equations.end_effector(self.params, q, qd)

    def free_floating_maps(self, q):
        B_j, B_f = base_coupling(self.mass_matrix(q), self.n_joints)
        J = self.end_effector_state(q, np.zeros(q.shape[0]))[1]
        b, j, f = slice(0, N_BASE), slice(N_BASE, N_BASE + self.n_joints), slice(N_BASE + self.n_joints, q.shape[0])
        J_b = J[:, b]
        return B_j, B_f, J[:, j] + J_b @ B_j, J[:, f] + J_b @ B_f
