"""Compiled (numba) resolved-rate step of the free-floating IK: the fast path of
``inverse_kinematics._Task`` for the numba backend.

One call evaluates what ``_Task.system`` and ``_Task.solve`` do together (same equations, module
docstring of ``inverse_kinematics``): at the rigid configuration of x = (q_b, theta),

    A = [J*_xy; a_j]  (reactionless),  [J*_xy (; J*_angle)]  (generalized Jacobian),
        [J_ee,j,xy (; J_ee,j,angle)]  (fixed base, B_j = 0),
    d theta = A^-1 (feed + gain * error)  (minimum-norm for more joints than rows),
    dx = (B_j d theta, d theta),

and returns the 2-norm condition number of A (the caller refuses a singular path) and the
norms of the task error. ``tests/test_planning.py`` holds it equal to the readable path.
"""
from __future__ import annotations

import numpy as np
from numba import njit

from flexcapture_env.model._momentum_kernel import free_floating_maps_kernel
from flexcapture_env.model.parameters import I_N_DOF, I_N_LINKS, N_BASE

#: mode codes (``inverse_kinematics.IK_MODES`` in order)
MODE_CODES = {"reactionless": 0, "generalized_jacobian": 1, "fixed_base": 2}
_REACTIONLESS = 0
_FIXED_BASE = 2
#: the base attitude row of B_j (theta0_dot per joint rate)
_THETA0 = 2


@njit(cache=True)
def task_direction(fpar, ipar, angle_row, x, point_xy, feed_xy, mode, hold_angle, angle_ref, gain, max_cond, out):
    """Fill ``out`` (3 + n_joints) with dx; return (cond(A), |task error|, |hand position error|).

    ``out`` is left untouched when cond(A) is not finite or exceeds ``max_cond``."""
    n = ipar[I_N_DOF]
    nj = ipar[I_N_LINKS]
    q = np.zeros(n)
    for k in range(N_BASE + nj):
        q[k] = x[k]
    pose, J, B, Jst = free_floating_maps_kernel(fpar, ipar, q, angle_row)
    Jj = np.empty((3, nj))
    Bj = np.zeros((3, nj))
    for r in range(3):
        for k in range(nj):
            if mode == _FIXED_BASE:
                Jj[r, k] = J[r, N_BASE + k]
            else:
                Jj[r, k] = Jst[r, k]
                Bj[r, k] = B[r, k]
    extra = mode == _REACTIONLESS or hold_angle
    rows = 3 if extra else 2
    A = np.empty((rows, nj))
    rhs = np.empty(rows)
    err = np.zeros(rows)
    for r in range(2):
        err[r] = point_xy[r] - pose[r]
        rhs[r] = feed_xy[r] + gain * err[r]
        for k in range(nj):
            A[r, k] = Jj[r, k]
    if mode == _REACTIONLESS:  # theta0_dot = a_j theta_dot = 0
        for k in range(nj):
            A[2, k] = Bj[_THETA0, k]
        rhs[2] = 0.0
    elif hold_angle:  # hand angle held at angle_ref
        for k in range(nj):
            A[2, k] = Jj[2, k]
        err[2] = angle_ref - pose[2]
        rhs[2] = gain * err[2]
    e_all = 0.0
    for r in range(rows):
        e_all += err[r] * err[r]
    e_pos = np.sqrt(err[0] * err[0] + err[1] * err[1])
    if not np.all(np.isfinite(A)):
        return np.inf, np.sqrt(e_all), e_pos
    cond = np.linalg.cond(A)
    if not np.isfinite(cond) or cond > max_cond:
        return cond, np.sqrt(e_all), e_pos
    if rows == nj:
        dtheta = np.linalg.solve(A, rhs)
    else:  # more joints than task rows: minimum-norm rates
        dtheta = np.linalg.pinv(A) @ rhs
    for a in range(N_BASE):
        acc = 0.0
        for k in range(nj):
            acc += Bj[a, k] * dtheta[k]
        out[a] = acc
    for k in range(nj):
        out[N_BASE + k] = dtheta[k]
    return cond, np.sqrt(e_all), e_pos
