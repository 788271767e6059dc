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
* :func:`reactionless_impedance_torque` - ``CaptureController.torque`` with the reactionless chase
  (``attitude_kp_1_s2``/``attitude_kd_1_s`` given): the same hand rows, the redundancy holding the
  base attitude (the square hand-and-base task, damped least squares where it degenerates);
* :func:`stabilise_torque` - ``StabilizationController.torque`` (phase STABILISE): the hold
  u = K_p (theta_hold - y) - K_d w through law (*), minus c_v (theta_dot - w);
* :func:`saturation_blend` - ``capture.saturation_blend``: a saturated reactionless torque scaled
  back towards v0's law as far as the joint limits need (``standoff_mission``).

Every torque is clipped to the actuator limit as ``TorqueLimit`` does. Each returns a status:
``OK``, ``SINGULAR_BASE`` (M_bb or Mt_jj singular: the readable path raises
``numpy.linalg.LinAlgError``) or ``SINGULAR_TASK`` (the hand task's condition number above
``capture.SINGULAR_CONDITION``: ``SingularConfigurationError``).
"""
from __future__ import annotations

import numpy as np
from numba import njit

from flexcapture_env.control._kernel import rigid_equivalent_state
from flexcapture_env.model._kernel import dynamics
from flexcapture_env.model._linalg import lu_factor, lu_solve
from flexcapture_env.model.parameters import I_N_DOF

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
def saturation_blend(tau_within, tau_wanted, limit, tau):
    """``capture.saturation_blend`` into ``tau`` [N m]: tau_within + alpha (tau_wanted - tau_within),
    alpha in [0, 1] the largest keeping the joints tau_within keeps within their limits, clipped."""
    alpha = 1.0
    for a in range(tau.shape[0]):
        f = tau_within[a]
        w = tau_wanted[a]
        if abs(f) <= limit[a] < abs(w):
            alpha = min(alpha, (np.copysign(limit[a], w) - f) / (w - f))
    for a in range(tau.shape[0]):
        tau[a] = tau_within[a] + alpha * (tau_wanted[a] - tau_within[a])
    _clip(tau, limit)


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
def _rigid_arm(fpar, ipar, angle_row, q, qd, joints, base, flex, w, p):
    """The rigid-equivalent arm (joints y, rates w, links undeformed, base with the actual momentum)
    and its reduced dynamics with the base passive: (ok, qd~, hand x~ (2,), J (3, n), J_dot (2, n),
    LU of M_bb, its pivots, A = -M_bb^-1 M_bj, a_r0 = -M_bb^-1 h_b, M_red); ok False: M_bb singular.
    ``q`` must already hold the joints y (``_rigid_arm_state``)."""
    n = ipar[I_N_DOF]
    nj = joints.shape[0]
    nb = base.shape[0]
    qd_r = qd.copy()
    for a in range(nj):
        qd_r[joints[a]] = w[a]
    for c in range(flex.shape[0]):
        qd_r[flex[c]] = 0.0
    M = dynamics(fpar, ipar, q, qd_r, _WANT_M)[_OUT_M]
    lu_bb = np.empty((nb, nb))
    piv_bb = np.empty(nb, np.int64)
    J = np.empty((3, n))
    J_dot = np.empty((2, n))
    pose = np.empty(_ROWS)
    A = np.empty((nb, nj))
    a_r0 = np.empty(nb)
    M_red = np.empty((nj, nj))
    if nb > 0:
        for k in range(nb):
            for m in range(nb):
                lu_bb[k, m] = M[base[k], base[m]]
        if not lu_factor(lu_bb, piv_bb):
            return False, qd_r, pose, J, J_dot, lu_bb, piv_bb, A, a_r0, M_red
        rhs = np.empty(nb)
        for k in range(nb):
            acc = p[base[k]]
            for a in range(nj):
                acc -= M[base[k], joints[a]] * w[a]
            rhs[k] = acc
        lu_solve(lu_bb, piv_bb, rhs)
        for k in range(nb):
            qd_r[base[k]] = rhs[k]
    # reduced dynamics of the rigid arm (passive = base): h on those rows is the velocity force
    out = dynamics(fpar, ipar, q, qd_r, _WANT_C)
    h = out[_OUT_C]
    _hand_rows(out[_OUT_EE], angle_row, n, J, J_dot)
    pose[0] = out[_OUT_EE][0]
    pose[1] = out[_OUT_EE][1]
    # X = M_bb^-1 [M_bj, h_b]: A = -X_j, a_r0 = -X_h
    col = np.empty(nb)
    for a in range(nj + 1):
        for k in range(nb):
            col[k] = M[base[k], joints[a]] if a < nj else h[base[k]]
        if nb > 0:
            lu_solve(lu_bb, piv_bb, col)
        for k in range(nb):
            if a < nj:
                A[k, a] = -col[k]
            else:
                a_r0[k] = -col[k]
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
    return True, qd_r, pose, J, J_dot, lu_bb, piv_bb, A, a_r0, M_red


@njit(cache=True)
def _rigid_arm_state(q, joints, flex, y):
    """q~: joints y, links undeformed."""
    q_r = q.copy()
    for a in range(joints.shape[0]):
        q_r[joints[a]] = y[a]
    for c in range(flex.shape[0]):
        q_r[flex[c]] = 0.0
    return q_r


@njit(cache=True)
def _hand_command(pose, J, qd_r, x_d, x_d_dot, x_d_ddot, f_hand, inertia, damping, stiffness):
    """x_dd_cmd of the impedance (eq. 17) on the rigid-equivalent hand (2,) [m/s^2]."""
    n = qd_r.shape[0]
    x_cmd = np.empty(_ROWS)
    for r in range(_ROWS):
        vel = 0.0
        for k in range(n):
            vel += J[r, k] * qd_r[k]
        e = pose[r] - x_d[r]
        e_dot = vel - x_d_dot[r]
        x_cmd[r] = x_d_ddot[r] + (f_hand[r] - damping[r] * e_dot - stiffness[r] * e) / inertia[r]
    return x_cmd


@njit(cache=True)
def _hand_task(J, J_dot, qd_r, joints, base, lu_bb, piv_bb, A, a_r0, f_hand):
    """(J* = J_j + J_b A (2, nj), a_r = M_bb^-1 J_b^T F (nb,), drift = J_b (a_r0 + a_r) + J_dot qd~ (2,))."""
    n = qd_r.shape[0]
    nj = joints.shape[0]
    nb = base.shape[0]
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
        lu_solve(lu_bb, piv_bb, a_r)
    drift = np.empty(_ROWS)
    for r in range(_ROWS):
        acc = 0.0
        for k in range(nb):
            acc += J[r, base[k]] * (a_r0[k] + a_r[k])
        for k in range(n):
            acc += J_dot[r, k] * qd_r[k]
        drift[r] = acc
    return J_star, a_r, drift


@njit(cache=True)
def _hand_solve(M_red, J_star, x_cmd, drift, singular_condition):
    """Eq. 16's hand part a_h = W^-1 J*^T (J* W^-1 J*^T)^-1 (x_cmd - drift), W = M_red:
    (status, a_h, W^-1 J*^T, J* W^-1 J*^T, LU of W, its pivots)."""
    nj = M_red.shape[0]
    lu_w = M_red.copy()
    piv_w = np.empty(nj, np.int64)
    W_inv_Jt = np.empty((nj, _ROWS))
    task = np.empty((_ROWS, _ROWS))
    a_j = np.empty(nj)
    if not lu_factor(lu_w, piv_w):
        return SINGULAR_BASE, a_j, W_inv_Jt, task, lu_w, piv_w
    colj = np.empty(nj)
    for r in range(_ROWS):
        for a in range(nj):
            colj[a] = J_star[r, a]
        lu_solve(lu_w, piv_w, colj)
        for a in range(nj):
            W_inv_Jt[a, r] = colj[a]
    for r in range(_ROWS):
        for s in range(_ROWS):
            acc = 0.0
            for a in range(nj):
                acc += J_star[r, a] * W_inv_Jt[a, s]
            task[r, s] = acc
    cond = _condition_2x2(task)
    if not np.isfinite(cond) or cond > singular_condition:
        return SINGULAR_TASK, a_j, W_inv_Jt, task, lu_w, piv_w
    rhs2 = np.empty(_ROWS)
    lam = np.empty(_ROWS)
    for r in range(_ROWS):
        rhs2[r] = x_cmd[r] - drift[r]
    _solve_2x2(task, rhs2, lam)
    for a in range(nj):
        a_j[a] = W_inv_Jt[a, 0] * lam[0] + W_inv_Jt[a, 1] * lam[1]
    return OK, a_j, W_inv_Jt, task, lu_w, piv_w


@njit(cache=True)
def _add_null_damping(a_j, w, null_damping, J_star, W_inv_Jt, task):
    """a_j += N a_0, a_0 = -k_null w, N = I - W^-1 J*^T (J* W^-1 J*^T)^-1 J* (redundant arms)."""
    nj = a_j.shape[0]
    if null_damping > 0.0 and nj > _ROWS:
        a_0 = np.empty(nj)
        for a in range(nj):
            a_0[a] = -null_damping * w[a]
        rhs2 = np.empty(_ROWS)
        lam = np.empty(_ROWS)
        for r in range(_ROWS):
            acc = 0.0
            for a in range(nj):
                acc += J_star[r, a] * a_0[a]
            rhs2[r] = acc
        _solve_2x2(task, rhs2, lam)
        for a in range(nj):
            a_j[a] = a_j[a] + a_0[a] - (W_inv_Jt[a, 0] * lam[0] + W_inv_Jt[a, 1] * lam[1])


@njit(cache=True)
def _reaction_torque(fpar, ipar, q, joints, base, Mt_jj, bias, coupling, a_j, f_hand, limit, tau):
    """Law (*) at w_dot = a_j, the hand reaction through J_b* of the actual state, clipped."""
    n = ipar[I_N_DOF]
    nj = joints.shape[0]
    nb = base.shape[0]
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
    ok, y, w, Mt_jj, bias, coupling, p = rigid_equivalent_state(fpar, ipar, q, qd, joints, base, flex)
    if not ok:
        return SINGULAR_BASE
    q_r = _rigid_arm_state(q, joints, flex, y)
    ok, qd_r, pose, J, J_dot, lu_bb, piv_bb, A, a_r0, M_red = _rigid_arm(fpar, ipar, angle_row, q_r, qd, joints,
                                                                         base, flex, w, p)
    if not ok:
        return SINGULAR_BASE
    x_cmd = _hand_command(pose, J, qd_r, x_d, x_d_dot, x_d_ddot, f_hand, inertia, damping, stiffness)
    J_star, _, drift = _hand_task(J, J_dot, qd_r, joints, base, lu_bb, piv_bb, A, a_r0, f_hand)
    status, a_j, W_inv_Jt, task, _, _ = _hand_solve(M_red, J_star, x_cmd, drift, singular_condition)
    if status != OK:
        return status
    _add_null_damping(a_j, w, null_damping, J_star, W_inv_Jt, task)
    _reaction_torque(fpar, ipar, q, joints, base, Mt_jj, bias, coupling, a_j, f_hand, limit, tau)
    return OK


@njit(cache=True)
def _reactionless_step(a_j, w, null_damping, J_star, lu_w, piv_w, M_red, A_theta, residual, condition):
    """a_j += n s meeting the base row A_theta n s = residual (``capture._reactionless``: n the
    W-normalised null vector of J*, damped least squares beyond ``condition``); returns kappa."""
    nj = a_j.shape[0]
    n = np.empty(nj)
    n[0] = J_star[0, 1] * J_star[1, 2] - J_star[0, 2] * J_star[1, 1]
    n[1] = J_star[0, 2] * J_star[1, 0] - J_star[0, 0] * J_star[1, 2]
    n[2] = J_star[0, 0] * J_star[1, 1] - J_star[0, 1] * J_star[1, 0]
    nWn = 0.0
    for a in range(nj):
        for c in range(nj):
            nWn += n[a] * M_red[a, c] * n[c]
    scale = np.sqrt(nWn)
    for a in range(nj):
        n[a] /= scale
    g = 0.0
    for a in range(nj):
        g += A_theta[a] * n[a]
    x = A_theta.copy()
    lu_solve(lu_w, piv_w, x)
    size_sq = 0.0
    for a in range(nj):
        size_sq += A_theta[a] * x[a]
    floor_sq = size_sq / (condition * condition)
    kappa = np.sqrt(size_sq) / abs(g) if g != 0.0 else np.inf
    if g * g >= floor_sq:
        s = residual / g
    else:
        s_0 = 0.0
        for a in range(nj):
            acc = 0.0
            for c in range(nj):
                acc += M_red[a, c] * (-null_damping * w[c])
            s_0 += n[a] * acc
        s = (g * residual + (floor_sq - g * g) * s_0) / floor_sq
    for a in range(nj):
        a_j[a] += n[a] * s
    return kappa


@njit(cache=True)
def reactionless_impedance_torque(fpar, ipar, angle_row, q, qd, joints, base, flex, x_d, x_d_dot, x_d_ddot,
                                  f_hand, inertia, damping, stiffness, null_damping, singular_condition,
                                  attitude_index, theta0_ref, attitude_kp, attitude_kd, reactionless_condition,
                                  limit, tau, conditioning):
    """:func:`impedance_torque` with the redundancy holding the base attitude (the reactionless
    chase, ``capture`` module docstring) into ``tau`` [N m]; the status. Three joints only.

    :param attitude_index: position of theta0 in ``base`` (2 for a free base x0, y0, theta0).
    :param theta0_ref: hold attitude [rad].
    :param attitude_kp, attitude_kd: k_p,b [1/s^2], k_d,b [1/s] of theta0_dd_cmd.
    :param reactionless_condition: kappa_max (``capture.REACTIONLESS_CONDITION``).
    :param conditioning: (1,) out: kappa of the base row (inf: degenerate); above
        ``reactionless_condition`` the law blended towards :func:`impedance_torque`.
    """
    ok, y, w, Mt_jj, bias, coupling, p = rigid_equivalent_state(fpar, ipar, q, qd, joints, base, flex)
    if not ok:
        return SINGULAR_BASE
    q_r = _rigid_arm_state(q, joints, flex, y)
    ok, qd_r, pose, J, J_dot, lu_bb, piv_bb, A, a_r0, M_red = _rigid_arm(fpar, ipar, angle_row, q_r, qd, joints,
                                                                         base, flex, w, p)
    if not ok:
        return SINGULAR_BASE
    x_cmd = _hand_command(pose, J, qd_r, x_d, x_d_dot, x_d_ddot, f_hand, inertia, damping, stiffness)
    J_star, a_r, drift = _hand_task(J, J_dot, qd_r, joints, base, lu_bb, piv_bb, A, a_r0, f_hand)
    status, a_j, _, _, lu_w, piv_w = _hand_solve(M_red, J_star, x_cmd, drift, singular_condition)
    if status != OK:
        return status
    # theta0_dd = A_theta a_j + b_theta, b_theta = (a_r0 + M_bb^-1 J_b^T F)_theta0
    k = attitude_index
    theta0 = q[base[k]]
    theta0_dot = qd_r[base[k]]
    command = -attitude_kd * theta0_dot - attitude_kp * (theta0 - theta0_ref)
    A_theta = A[k].copy()
    residual = command - (a_r0[k] + a_r[k])
    for a in range(a_j.shape[0]):
        residual -= A_theta[a] * a_j[a]
    conditioning[0] = _reactionless_step(a_j, w, null_damping, J_star, lu_w, piv_w, M_red, A_theta, residual,
                                         reactionless_condition)
    _reaction_torque(fpar, ipar, q, joints, base, Mt_jj, bias, coupling, a_j, f_hand, limit, tau)
    return OK
