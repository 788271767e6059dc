"""Compiled (numba) twins of the mission's three baseline laws, one call per control period.

The readable laws are the controllers' ``torque`` methods; each function here evaluates the
same equations for the numba model backend, for the batched core that advances many robots in
one compiled call (``tests/test_batched_core.py`` holds each equal to its readable twin):

* :func:`tracking_torque` - ``ComputedTorqueController.torque`` with ``output="rigid_equivalent"``
  and no hand force (phase APPROACH): u = theta_d_dd + K_d (theta_d_dot - w) + K_p (theta_d - y),
  tau = Mt_jj u + bias (``rigid_equivalent`` module docstring, law (*));
* :func:`impedance_torque` - ``CaptureController.torque`` (phase CAPTURE): the hand impedance
  (eq. 17) posed on the rigid-equivalent arm, realised through its reduced dynamics (eq. 16,
  dynamically consistent inverse, null-space damping) and the law (*) with the hand reaction
  compensated (eq. 18 corrected) - ``capture`` module docstring;
* :func:`stabilise_torque` - ``StabilizationController.torque`` (phase STABILISE): the hold
  u = K_p (theta_hold - y) - K_d w through law (*), minus c_v (theta_dot - w).

Every torque is clipped to the actuator limit as ``TorqueLimit`` does. Each returns a status:
``OK``, ``SINGULAR_BASE`` (M_bb or Mt_jj singular: the readable path raises
``numpy.linalg.LinAlgError``) or ``SINGULAR_TASK`` (the hand task's condition number above
``capture.SINGULAR_CONDITION``: ``SingularConfigurationError``).
"""
from __future__ import annotations

import numpy as np
from numba import njit

from flexcapture_env.control._kernel import rigid_equivalent_state
from flexcapture_env.model._kernel import _lu_factor, _lu_solve, dynamics

OK = 0
SINGULAR_BASE = 1
SINGULAR_TASK = 2
#: ``want`` flags of ``model._kernel.dynamics`` (mass matrix, velocity forces) and its outputs
_WANT_M = 1
_WANT_C = 2
_OUT_M = 0
_OUT_C = 1
_OUT_EE = 4
#: hand task rows (x, y): ``control.reduced.POSITION_ROWS``
_ROWS = 2


@njit(cache=True)
def _clip(tau, limit):
    for a in range(tau.shape[0]):
        tau[a] = min(max(tau[a], -limit[a]), limit[a])


@njit(cache=True)
def _law_torque(Mt_jj, bias, u, tau):
    """tau = Mt_jj u + bias (law (*) without hand force)."""
    nj = tau.shape[0]
    for a in range(nj):
        acc = 0.0
        for c in range(nj):
            acc += Mt_jj[a, c] * u[c]
        tau[a] = acc + bias[a]


@njit(cache=True)
def tracking_torque(fpar, ipar, q, qd, joints, base, flex, theta_d, theta_d_dot, theta_d_ddot, kp, kd, limit,
                    tau):
    """Computed torque on the rigid-equivalent coordinates into ``tau`` [N m]; returns the status."""
    ok, y, w, Mt_jj, bias, _, _ = rigid_equivalent_state(fpar, ipar, q, qd, joints, base, flex)
    if not ok:
        return SINGULAR_BASE
    nj = joints.shape[0]
    u = np.empty(nj)
    for a in range(nj):
        u[a] = theta_d_ddot[a] + kd[a] * (theta_d_dot[a] - w[a]) + kp[a] * (theta_d[a] - y[a])
    _law_torque(Mt_jj, bias, u, tau)
    _clip(tau, limit)
    return OK


@njit(cache=True)
def stabilise_torque(fpar, ipar, q, qd, joints, base, flex, theta_hold, kp, kd, vibration_damping, limit, tau):
    """Hold ``theta_hold`` and damp the links (held model's ``fpar``) into ``tau`` [N m]; the status."""
    ok, y, w, Mt_jj, bias, _, _ = rigid_equivalent_state(fpar, ipar, q, qd, joints, base, flex)
    if not ok:
        return SINGULAR_BASE
    nj = joints.shape[0]
    u = np.empty(nj)
    for a in range(nj):
        u[a] = kd[a] * (0.0 - w[a]) + kp[a] * (theta_hold[a] - y[a])
    _law_torque(Mt_jj, bias, u, tau)
    for a in range(nj):
        tau[a] -= vibration_damping[a] * (qd[joints[a]] - w[a])
    _clip(tau, limit)
    return OK


@njit(cache=True)
def _hand_rows(ee, angle_row, n, J, J_dot):
    """J (3, n), J_dot (2, n) of the hand from the chain walk's ``ee`` output."""
    for k in range(n):
        J[0, k] = ee[3 + k]
        J[1, k] = ee[3 + n + k]
        J[2, k] = angle_row[k]
        J_dot[0, k] = ee[3 + 2 * n + k]
        J_dot[1, k] = ee[3 + 3 * n + k]


@njit(cache=True)
def _condition_2x2(A):
    """2-norm condition number of a 2x2 matrix (sigma_max / sigma_min; inf when singular)."""
    a, b, c, d = A[0, 0], A[0, 1], A[1, 0], A[1, 1]
    s1 = a * a + b * b + c * c + d * d
    det = abs(a * d - b * c)
    disc = max(s1 * s1 - 4.0 * det * det, 0.0)
    big = np.sqrt(0.5 * (s1 + np.sqrt(disc)))
    if det == 0.0:
        return np.inf
    small = det / big
    return big / small


@njit(cache=True)
def _solve_2x2(A, b, x):
    det = A[0, 0] * A[1, 1] - A[0, 1] * A[1, 0]
    x0 = (A[1, 1] * b[0] - A[0, 1] * b[1]) / det
    x1 = (A[0, 0] * b[1] - A[1, 0] * b[0]) / det
    x[0] = x0
    x[1] = x1


@njit(cache=True)
def impedance_torque(fpar, ipar, angle_row, q, qd, joints, base, flex, x_d, x_d_dot, x_d_ddot, f_hand,
                     inertia, damping, stiffness, null_damping, singular_condition, limit, tau):
    """Hand impedance torque into ``tau`` [N m] (module docstring); the status.

    :param angle_row: d(hand angle)/dq (n,) (``FlexibleSpaceRobot._hand_angle_row``).
    :param x_d, x_d_dot, x_d_ddot: hand reference (2,) each [m, m/s, m/s^2].
    :param f_hand: measured force on the hand (2,) [N].
    :param inertia, damping, stiffness: D_pc [kg], K_dc [N s/m], K_pc [N/m] per axis (2,).
    :param null_damping: k_null [1/s] (self-motion damping of a redundant arm).
    """
    n = ipar[1]
    nj = joints.shape[0]
    nb = base.shape[0]
    ok, y, w, Mt_jj, bias, coupling, p = rigid_equivalent_state(fpar, ipar, q, qd, joints, base, flex)
    if not ok:
        return SINGULAR_BASE
    # the rigid-equivalent arm: joints y, rates w, links undeformed, base with the actual momentum
    q_r = q.copy()
    qd_r = qd.copy()
    for a in range(nj):
        q_r[joints[a]] = y[a]
        qd_r[joints[a]] = w[a]
    for c in range(flex.shape[0]):
        q_r[flex[c]] = 0.0
        qd_r[flex[c]] = 0.0
    M = dynamics(fpar, ipar, q_r, qd_r, _WANT_M)[_OUT_M]
    lu_bb = np.empty((nb, nb))
    piv_bb = np.empty(nb, np.int64)
    if nb > 0:
        for k in range(nb):
            for m in range(nb):
                lu_bb[k, m] = M[base[k], base[m]]
        if not _lu_factor(lu_bb, piv_bb):
            return SINGULAR_BASE
        rhs = np.empty(nb)
        for k in range(nb):
            acc = p[base[k]]
            for a in range(nj):
                acc -= M[base[k], joints[a]] * w[a]
            rhs[k] = acc
        _lu_solve(lu_bb, piv_bb, rhs)
        for k in range(nb):
            qd_r[base[k]] = rhs[k]
    # reduced dynamics of the rigid arm (passive = base): h on those rows is the velocity force
    out = dynamics(fpar, ipar, q_r, qd_r, _WANT_C)
    h = out[_OUT_C]
    J = np.empty((3, n))
    J_dot = np.empty((2, n))
    _hand_rows(out[_OUT_EE], angle_row, n, J, J_dot)
    pose_x = out[_OUT_EE][0]
    pose_y = out[_OUT_EE][1]
    # X = M_bb^-1 [M_bj, h_b]: A = -X_j, a_r0 = -X_h
    A = np.empty((nb, nj))
    a_r0 = np.empty(nb)
    col = np.empty(nb)
    for a in range(nj + 1):
        for k in range(nb):
            col[k] = M[base[k], joints[a]] if a < nj else h[base[k]]
        if nb > 0:
            _lu_solve(lu_bb, piv_bb, col)
        for k in range(nb):
            if a < nj:
                A[k, a] = -col[k]
            else:
                a_r0[k] = -col[k]
    M_red = np.empty((nj, nj))
    for a in range(nj):
        for c in range(nj):
            acc = M[joints[a], joints[c]]
            for k in range(nb):
                acc += M[joints[a], base[k]] * A[k, c]
            M_red[a, c] = acc
    for a in range(nj):
        for c in range(a + 1, nj):
            mean = 0.5 * (M_red[a, c] + M_red[c, a])
            M_red[a, c] = mean
            M_red[c, a] = mean
    # impedance (eq. 17) on the rigid-equivalent hand
    x_cmd = np.empty(_ROWS)
    for r in range(_ROWS):
        pos = pose_x if r == 0 else pose_y
        vel = 0.0
        for k in range(n):
            vel += J[r, k] * qd_r[k]
        e = pos - x_d[r]
        e_dot = vel - x_d_dot[r]
        x_cmd[r] = x_d_ddot[r] + (f_hand[r] - damping[r] * e_dot - stiffness[r] * e) / inertia[r]
    # J* = J_j + J_b A; drift = J_b (a_r0 + M_bb^-1 J_b^T F) + J_dot qd~
    J_star = np.empty((_ROWS, nj))
    for r in range(_ROWS):
        for a in range(nj):
            acc = J[r, joints[a]]
            for k in range(nb):
                acc += J[r, base[k]] * A[k, a]
            J_star[r, a] = acc
    a_r = np.empty(nb)
    for k in range(nb):
        acc = 0.0
        for r in range(_ROWS):
            acc += J[r, base[k]] * f_hand[r]
        a_r[k] = acc
    if nb > 0:
        _lu_solve(lu_bb, piv_bb, a_r)
    drift = np.empty(_ROWS)
    for r in range(_ROWS):
        acc = 0.0
        for k in range(nb):
            acc += J[r, base[k]] * (a_r0[k] + a_r[k])
        for k in range(n):
            acc += J_dot[r, k] * qd_r[k]
        drift[r] = acc
    # eq. 16 with the reduced inertia as weight: a_j = W^-1 J*^T (J* W^-1 J*^T)^-1 (x_cmd - drift)
    lu_w = M_red.copy()
    piv_w = np.empty(nj, np.int64)
    if not _lu_factor(lu_w, piv_w):
        return SINGULAR_BASE
    W_inv_Jt = np.empty((nj, _ROWS))
    colj = np.empty(nj)
    for r in range(_ROWS):
        for a in range(nj):
            colj[a] = J_star[r, a]
        _lu_solve(lu_w, piv_w, colj)
        for a in range(nj):
            W_inv_Jt[a, r] = colj[a]
    task = np.empty((_ROWS, _ROWS))
    for r in range(_ROWS):
        for s in range(_ROWS):
            acc = 0.0
            for a in range(nj):
                acc += J_star[r, a] * W_inv_Jt[a, s]
            task[r, s] = acc
    cond = _condition_2x2(task)
    if not np.isfinite(cond) or cond > singular_condition:
        return SINGULAR_TASK
    rhs2 = np.empty(_ROWS)
    lam = np.empty(_ROWS)
    for r in range(_ROWS):
        rhs2[r] = x_cmd[r] - drift[r]
    _solve_2x2(task, rhs2, lam)
    a_j = np.empty(nj)
    for a in range(nj):
        a_j[a] = W_inv_Jt[a, 0] * lam[0] + W_inv_Jt[a, 1] * lam[1]
    if null_damping > 0.0 and nj > _ROWS:
        a_0 = np.empty(nj)
        for a in range(nj):
            a_0[a] = -null_damping * w[a]
        for r in range(_ROWS):
            acc = 0.0
            for a in range(nj):
                acc += J_star[r, a] * a_0[a]
            rhs2[r] = acc
        _solve_2x2(task, rhs2, lam)
        for a in range(nj):
            a_j[a] = a_j[a] + a_0[a] - (W_inv_Jt[a, 0] * lam[0] + W_inv_Jt[a, 1] * lam[1])
    # law (*) at w_dot = a_j, the hand reaction through J_b* of the actual state
    _law_torque(Mt_jj, bias, a_j, tau)
    ee = dynamics(fpar, ipar, q, np.zeros(n), 0)[_OUT_EE]
    for a in range(nj):
        acc = 0.0
        for r in range(_ROWS):
            jr = ee[3 + r * n + joints[a]]
            for k in range(nb):
                jr -= ee[3 + r * n + base[k]] * coupling[k, a]
            acc += jr * f_hand[r]
        tau[a] -= acc
    _clip(tau, limit)
    return OK
