"""Compiled (numba) zero-momentum maps of eq. 5-6: the fast path of ``momentum.free_floating_maps``.

The same equations as ``momentum.py`` (its docstring defines them), from one pass of the model
kernel's chain walk (mass matrix and end-effector Jacobian together, where the readable path
calls the kernel twice and solves with scipy):

    B   = -M_bb^-1 [M_bj, M_bf]                      (3, n_joints + n_flex), eq. 6
    J*  = J_ee,[j f] + J_ee,b B                       (3, n_joints + n_flex), generalized Jacobian

with the hand-angle row of J_ee the constant ``angle_row``. M_bb (3 x 3, the base block) is SPD;
it is solved by the shared LU with partial pivoting (``_linalg``). ``tests/test_planning.py``
holds this path equal to the readable one.
"""
from __future__ import annotations

import numpy as np
from numba import njit

from flexcapture_env.model._kernel import _chain
from flexcapture_env.model._linalg import lu_factor, lu_solve
from flexcapture_env.model.parameters import I_N_DOF, N_BASE

#: ``want`` flag of the chain walk: the mass matrix (the end-effector rows come with every walk)
_WANT_M = 1


@njit(cache=True)
def free_floating_maps_kernel(fpar, ipar, q, angle_row):
    """(hand pose (3,), hand Jacobian J_ee (3, n_dof), B (3, n_dof - 3), J* (3, n_dof - 3)) at q."""
    n = ipar[I_N_DOF]
    M = np.zeros((n, n))
    c = np.zeros(1)
    dTdq = np.zeros(1)
    mom = np.zeros(3)
    ee = np.zeros(3 + 4 * n)
    noC = np.zeros((1, 1))
    zero = np.zeros(n)
    _chain(fpar, ipar, q, zero, M, c, dTdq, mom, _WANT_M, ee, noC)
    J = np.empty((3, n))
    for k in range(n):
        J[0, k] = ee[3 + k]
        J[1, k] = ee[3 + n + k]
        J[2, k] = angle_row[k]
    Mbb = np.empty((N_BASE, N_BASE))
    for a in range(N_BASE):
        for b in range(N_BASE):
            Mbb[a, b] = M[a, b]
    piv = np.empty(N_BASE, np.int64)
    ok = lu_factor(Mbb, piv)
    m = n - N_BASE
    B = np.empty((N_BASE, m))
    rhs = np.empty(N_BASE)
    for k in range(m):
        for a in range(N_BASE):
            rhs[a] = -M[a, N_BASE + k]
        if ok:
            lu_solve(Mbb, piv, rhs)
        else:  # a singular base block (not SPD: a bad parameter set) poisons the maps
            rhs[:] = np.nan
        for a in range(N_BASE):
            B[a, k] = rhs[a]
    Jst = np.empty((3, m))
    for r in range(3):
        for k in range(m):
            acc = J[r, N_BASE + k]
            for a in range(N_BASE):
                acc += J[r, a] * B[a, k]
            Jst[r, k] = acc
    pose = ee[:3].copy()
    return pose, J, B, Jst
