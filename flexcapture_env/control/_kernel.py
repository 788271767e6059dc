"""Compiled (numba) evaluation of the rigid-equivalent momentum quantities.

The same equations as the readable path of :class:`~flexcapture_env.control.rigid_equivalent.
RigidEquivalent` (its module docstring defines the symbols), in one compiled call per control
step instead of ~40 small numpy operations:

    M, C                  from the model kernel (``dynamics`` with want = M | Coriolis matrix),
    Mdot = C + C^T,       p = M qd,
    g_r  = (Mdot qd - C qd)_r = (C^T qd)_r                 on the joint and base rows r only,
    X    = M_bb^-1 [M_bj, M_bf],   coupling = M_bb^-1 M_bj,   S = M_jb M_bb^-1 = coupling^T,
    Mt_jj = sym(M_jj - M_jb M_bb^-1 M_bj),   Mt_jf = M_jf - M_jb M_bb^-1 M_bf,
    y = theta + Mt_jj^-1 Mt_jf q_f,   w = theta_dot + Mt_jj^-1 Mt_jf q_f_dot,
    S_dot = (Mdot_jb - S Mdot_bb) M_bb^-1,
    Mt_jj_dot = Mdot_jj - S_dot M_bj - S Mdot_bj,
    bias = Mt_jj_dot w - g_j + S g_b + S_dot p_b.

g = Mdot qd - h with h = C qd + dV/dq + D qd; the strain energy V and the structural damping
D = beta K_0 act on the flexible coordinates only (``model._kernel.elastic`` writes the rows of
the link nodes, ``damping_matrix`` is beta times its stiffness), so on the joint and base rows,
the only rows of g the law uses, g = Mdot qd - C qd = C^T qd and no elastic force is evaluated.
``tests/test_control_kernel.py`` checks that structure and the agreement with the numpy path.

Frozen coordinates are simply absent from the index arrays (``base`` empty for a clamped base);
without base coordinates Mt_jj = M_jj (not symmetrised, as in the numpy path) and coupling is
(0, n_joints). The small dense solves use the shared LU with partial pivoting (``model._linalg``).
"""
from __future__ import annotations

import numpy as np
from numba import njit

from flexcapture_env.model._kernel import dynamics
from flexcapture_env.model._linalg import lu_factor, lu_solve
from flexcapture_env.model.parameters import I_N_DOF

#: ``want`` flags of :func:`flexcapture_env.model._kernel.dynamics`: mass matrix, Coriolis matrix.
_WANT_M = 1
_WANT_CORIOLIS = 16
#: Positions of M and C in the tuple returned by ``dynamics``.
_OUT_M = 0
_OUT_C = 5


@njit(cache=True)
def _base_eliminated(M, joints, base, flex):
    """Base-eliminated inertia of the rigid-equivalent arm.

    Returns (ok, Mt_jj, Mt_jf, X, lu_bb, piv_bb) with X = M_bb^-1 [M_bj, M_bf]
    (n_base, n_joints + n_flex), Mt_jj = 0.5 (T + T^T), T = M_jj - M_jb X_j,
    Mt_jf = M_jf - M_jb X_f, and the LU factors of M_bb; ok is False when M_bb is singular.
    Without base coordinates Mt_jj = M_jj and Mt_jf = M_jf.
    """
    nj = joints.shape[0]
    nb = base.shape[0]
    nf = flex.shape[0]
    Mt_jj = np.empty((nj, nj))
    Mt_jf = np.empty((nj, nf))
    X = np.empty((nb, nj + nf))
    lu_bb = np.empty((nb, nb))
    piv_bb = np.empty(nb, np.int64)
    for a in range(nj):
        for c in range(nj):
            Mt_jj[a, c] = M[joints[a], joints[c]]
        for c in range(nf):
            Mt_jf[a, c] = M[joints[a], flex[c]]
    if nb == 0:
        return True, Mt_jj, Mt_jf, X, lu_bb, piv_bb
    for k in range(nb):
        for m in range(nb):
            lu_bb[k, m] = M[base[k], base[m]]
    if not lu_factor(lu_bb, piv_bb):
        return False, Mt_jj, Mt_jf, X, lu_bb, piv_bb
    col = np.empty(nb)
    for c in range(nj + nf):
        i = joints[c] if c < nj else flex[c - nj]
        for k in range(nb):
            col[k] = M[base[k], i]
        lu_solve(lu_bb, piv_bb, col)
        for k in range(nb):
            X[k, c] = col[k]
    for a in range(nj):
        for c in range(nj):
            acc = 0.0
            for k in range(nb):
                acc += M[joints[a], base[k]] * X[k, c]
            Mt_jj[a, c] -= acc
        for c in range(nf):
            acc = 0.0
            for k in range(nb):
                acc += M[joints[a], base[k]] * X[k, nj + c]
            Mt_jf[a, c] -= acc
    for a in range(nj):
        for c in range(a + 1, nj):
            mean = 0.5 * (Mt_jj[a, c] + Mt_jj[c, a])
            Mt_jj[a, c] = mean
            Mt_jj[c, a] = mean
    return True, Mt_jj, Mt_jf, X, lu_bb, piv_bb


@njit(cache=True)
def _y_w(q, qd, joints, flex, Mt_jj, Mt_jf):
    """(ok, y, w): y = theta + G q_f, w = theta_dot + G q_f_dot, G = Mt_jj^-1 Mt_jf; ok is
    False when Mt_jj is singular."""
    nj = joints.shape[0]
    nf = flex.shape[0]
    y = np.empty(nj)
    w = np.empty(nj)
    for a in range(nj):
        y[a] = q[joints[a]]
        w[a] = qd[joints[a]]
    if nf == 0:
        return True, y, w
    lu = Mt_jj.copy()
    piv = np.empty(nj, np.int64)
    if not lu_factor(lu, piv):
        return False, y, w
    corr_y = np.empty(nj)
    corr_w = np.empty(nj)
    for a in range(nj):
        acc_y = 0.0
        acc_w = 0.0
        for c in range(nf):
            acc_y += Mt_jf[a, c] * q[flex[c]]
            acc_w += Mt_jf[a, c] * qd[flex[c]]
        corr_y[a] = acc_y
        corr_w[a] = acc_w
    lu_solve(lu, piv, corr_y)
    lu_solve(lu, piv, corr_w)
    for a in range(nj):
        y[a] += corr_y[a]
        w[a] += corr_w[a]
    return True, y, w


@njit(cache=True)
def rigid_equivalent_outputs(fpar, ipar, q, qd, joints, base, flex):
    """(ok, y [rad], w [rad/s]) of the rigid-equivalent arm from M(q) alone; ok is False when
    M_bb or Mt_jj is singular (y, w then undefined)."""
    n = ipar[I_N_DOF]
    M = dynamics(fpar, ipar, q, np.zeros(n), _WANT_M)[_OUT_M]
    ok, Mt_jj, Mt_jf, _, _, _ = _base_eliminated(M, joints, base, flex)
    if not ok:
        return False, np.zeros(joints.shape[0]), np.zeros(joints.shape[0])
    return _y_w(q, qd, joints, flex, Mt_jj, Mt_jf)


@njit(cache=True)
def _transpose_times(C, x, rows):
    """(C^T x)[rows]."""
    out = np.empty(rows.shape[0])
    for a in range(rows.shape[0]):
        acc = 0.0
        for k in range(x.shape[0]):
            acc += C[k, rows[a]] * x[k]
        out[a] = acc
    return out


@njit(cache=True)
def rigid_equivalent_state(fpar, ipar, q, qd, joints, base, flex):
    """All quantities of the momentum law (*) at (q, qd) (module docstring for the equations).

    :param fpar, ipar: the model's packed parameters (``FlexibleSpaceRobot.fpar``, ``.ipar``).
    :param q, qd: state (n_dof,), contiguous float64 [m, rad; m/s, rad/s].
    :param joints, base, flex: int64 indices of the joint, free base and free flexible
        coordinates (frozen ones left out).
    :returns: (ok, y, w, Mt_jj, bias, coupling, p): rigid-equivalent angles (n_j,) [rad] and
        rates (n_j,) [rad/s], base-eliminated inertia (n_j, n_j), bias torque at a = 0
        without force (n_j,) [N m], M_bb^-1 M_bj (n_b, n_j), momentum M qd (n_dof,); ok is
        False when M_bb or Mt_jj is singular (the rest then undefined).
    """
    n = ipar[I_N_DOF]
    nj = joints.shape[0]
    nb = base.shape[0]
    out = dynamics(fpar, ipar, q, qd, _WANT_M | _WANT_CORIOLIS)
    M = out[_OUT_M]
    C = out[_OUT_C]
    p = np.empty(n)
    for i in range(n):
        acc = 0.0
        for k in range(n):
            acc += M[i, k] * qd[k]
        p[i] = acc
    bias = np.zeros(nj)
    ok, Mt_jj, Mt_jf, X, lu_bb, piv_bb = _base_eliminated(M, joints, base, flex)
    coupling = np.empty((nb, nj))
    if not ok:
        return False, bias, bias, Mt_jj, bias, coupling, p
    for k in range(nb):
        for a in range(nj):
            coupling[k, a] = X[k, a]
    ok, y, w = _y_w(q, qd, joints, flex, Mt_jj, Mt_jf)
    if not ok:
        return False, y, w, Mt_jj, bias, coupling, p
    # g on the joint and base rows: (Mdot qd - C qd)_r = (C^T qd)_r (no elastic, no damping there)
    g_j = _transpose_times(C, qd, joints)
    # Mt_jj_dot starts as Mdot_jj; bias_momentum as -g_j
    Mt_jj_dot = np.empty((nj, nj))
    for a in range(nj):
        for c in range(nj):
            Mt_jj_dot[a, c] = C[joints[a], joints[c]] + C[joints[c], joints[a]]
        bias[a] = -g_j[a]
    if nb > 0:
        g_b = _transpose_times(C, qd, base)
        # S_dot^T = M_bb^-1 (Mdot_bj - Mdot_bb coupling): column a of it is row a of S_dot
        S_dot = np.empty((nj, nb))
        col = np.empty(nb)
        for a in range(nj):
            for k in range(nb):
                acc = C[base[k], joints[a]] + C[joints[a], base[k]]
                for m in range(nb):
                    acc -= (C[base[k], base[m]] + C[base[m], base[k]]) * coupling[m, a]
                col[k] = acc
            lu_solve(lu_bb, piv_bb, col)
            for k in range(nb):
                S_dot[a, k] = col[k]
        # Mt_jj_dot -= S_dot M_bj + S Mdot_bj, S = coupling^T; bias += S g_b + S_dot p_b
        for a in range(nj):
            for c in range(nj):
                acc = 0.0
                for k in range(nb):
                    acc += S_dot[a, k] * M[base[k], joints[c]]
                    acc += coupling[k, a] * (C[base[k], joints[c]] + C[joints[c], base[k]])
                Mt_jj_dot[a, c] -= acc
            acc = 0.0
            for k in range(nb):
                acc += coupling[k, a] * g_b[k] + S_dot[a, k] * p[base[k]]
            bias[a] += acc
    for a in range(nj):
        acc = 0.0
        for c in range(nj):
            acc += Mt_jj_dot[a, c] * w[c]
        bias[a] += acc
    return True, y, w, Mt_jj, bias, coupling, p
