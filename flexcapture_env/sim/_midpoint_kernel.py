"""The projected implicit-midpoint step (``integrator="midpoint"``), compiled.

The implicit midpoint rule on eq. 2 in (q, p), p = M(q) q_dot, with qm = (q0 + q1)/2 and the
chord rate vm = (q1 - q0)/h:

    R(q1) = 2 M(qm) vm - 2 p0 - h (dT/dq(qm, vm) - dV/dq(qm) + Q) + D (q1 - q0) = 0,
    p1 = p0 + h (dT/dq(qm, vm) - dV/dq(qm) + Q) - D (q1 - q0)    (= 2 M(qm) vm - p0 at R = 0),

solved by Newton iterations to |dq| <= tol (``stepper.NEWTON_TOL``, at most ``max_iter``) with
the AVF's Newton matrix 2M/h + D + h K_T/2 + (C - C^T) (``model._kernel.avf_step``) evaluated
once per step at the predictor q1* = q0 + h v + h^2/2 a on the rigid coordinates (v the last rate, a the last mean
acceleration) and q1* = q0 on the flexible ones (extrapolating the unresolved fast link modes,
h omega >> 1, throws the first iterate far off). For a linear system one iteration is exactly the
midpoint rule: A-stable, energy-conserving at any step. Iterated to convergence the result is
the midpoint rule's whatever the predictor (symplectic; a fixed count of two iterations costs
less but leaves a predictor-dependent residual that makes the result depend on how a period is
cut into calls). The base rows are then projected onto the conserved quantities of eq. 2 (the
AVF's, see ``avf_step``):

    p_x0,1 = p_x0,0 + h Q_x0,   p_y0,1 = p_y0,0 + h Q_y0,
    p_th0,1 = L1 - x0,1 p_y0,1 + y0,1 p_x0,1,   L1 = L0 + h (Q_th0 + x0,0 Q_y0 - y0,0 Q_x0),

so linear and angular momentum are conserved to round-off, and a force held at a point over the
step (a contact substep, Q = J(q0)^T F) changes them by exactly its impulse and moment - the
negative of what the target receives when its position is advanced with its new velocity
(``_contact_kernel``), so the contact exchange is exact too. q_dot solves M(q) q_dot = p.

Measured. The issue-12 integrator study (FlexCapture-v0 zero residual, seeds 0..19, against
the AVF at 0.5 ms, ``benchmarks/bench_env.py --integrator-study``): at 2.5 ms the same successes
and peak force, capture time, base drift and effort within 0.14 %, the max base attitude deviation
within 0.70 % (the error of every second-order scheme at that step, accumulated in STABILISE where
the loaded arm's ~10 Hz modes have h omega = 0.15; the AVF at 5 ms: 1.006 %, at 10 ms 6.3 %);
the iterated midpoint kept the energy within 4e-3 of its peak over 60 s of undamped free flight.
The strain energy left after the capture (~3e-8 J, a sensitive small number) is within 3.1 %.
Here: 4 steps of 2.5 ms cost 39 us against 67 us for the AVF's 2 steps of 5 ms (one
three_link period, warm, same run); momentum drift over a whole baseline capture 1.1e-14 of the
momentum scale against 1.5e-9 for the AVF at 5 ms (``tests/test_batched_core.py``).

p1 is taken in the force form, with the forces of the last Newton evaluation (|dq| <= tol from
the converged midpoint; evaluating them again there cost one more chain walk per step): the
equivalent chord form 2 M vm - p0 divides the round-off of q1 by h, ~6e-12 in the rates per
50 us contact substep, which the impact and the controllers turned into ~1e-7 differences
between the batched core and the readable path (a helper's diagnosis); with the force form they
agree like the AVF (``tests/test_batched_core.py``). This step at 2.5 ms is ``FlexCapture-v0``'s
default (``registration``); the shipped configs keep the AVF.
"""
from __future__ import annotations

import numpy as np
from numba import njit

from flexcapture_env.model._kernel import _chain, _free_indices, elastic
from flexcapture_env.model._linalg import lu_factor, lu_solve
from flexcapture_env.model.parameters import F_GEOMETRIC, I_N_DOF, I_N_LINKS, N_BASE

#: ``_chain`` want flags: mass matrix, dT/dq, Coriolis matrix
_WANT_M, _WANT_DTDQ, _WANT_CORIOLIS = 1, 4, 16
#: status of a step whose matrix was singular or whose state went non-finite (``avf_step``'s)
SINGULAR = -2


@njit(cache=True)
def _midpoint_solve(fpar, ipar, D, q0, p0, v, acc, Q, h, free, fi, q1, p1, M, Cm, K, c, dTdq, fel, mom, ee, qm, vm,
                    r, Jac, piv, tol, max_iter):
    """q1 and p1 of one step from (q0, p0) with the predictor rate v and acceleration acc
    (module docstring); the Newton iterations spent, or a negative status: -1 not converged in
    max_iter, ``SINGULAR``."""
    n = ipar[I_N_DOF]
    nf = fi.shape[0]
    n_rigid = N_BASE + ipar[I_N_LINKS]
    geometric = fpar[F_GEOMETRIC] != 0.0
    noC = np.zeros((1, 1))
    for i in range(n):
        if not free[i] or i >= n_rigid:
            q1[i] = q0[i]
        else:
            q1[i] = q0[i] + h * v[i] + 0.5 * h * h * acc[i]
    iterations = -1
    for it in range(max_iter):
        for i in range(n):
            qm[i] = 0.5 * (q0[i] + q1[i])
            vm[i] = (q1[i] - q0[i]) / h
        M[:, :] = 0.0
        dTdq[:] = 0.0
        fel[:] = 0.0
        if it == 0:
            Cm[:, :] = 0.0
            K[:, :] = 0.0
            _chain(fpar, ipar, qm, vm, M, c, dTdq, mom, _WANT_M | _WANT_DTDQ | _WANT_CORIOLIS, ee, Cm)
            elastic(fpar, ipar, qm, fel, K, True, geometric)
        else:
            _chain(fpar, ipar, qm, vm, M, c, dTdq, mom, _WANT_M | _WANT_DTDQ, ee, noC)
            elastic(fpar, ipar, qm, fel, noC, False, geometric)
        for a in range(nf):
            i = fi[a]
            acc_r = -2.0 * p0[i] - h * (dTdq[i] - fel[i] + Q[i])
            for j in range(n):
                acc_r += 2.0 * M[i, j] * vm[j] + D[i, j] * (q1[j] - q0[j])
            r[a] = -acc_r
        if it == 0:
            for a in range(nf):
                ia = fi[a]
                for b in range(nf):
                    ib = fi[b]
                    Jac[a, b] = 2.0 / h * M[ia, ib] + D[ia, ib] + 0.5 * h * K[ia, ib] + Cm[ia, ib] - Cm[ib, ia]
            if not lu_factor(Jac, piv):
                return SINGULAR
        lu_solve(Jac, piv, r)
        dmax = 0.0
        for a in range(nf):
            q1[fi[a]] += r[a]
            dmax = max(dmax, abs(r[a]))
        if not np.isfinite(dmax):
            return SINGULAR
        if dmax <= tol:
            iterations = it + 1
            break
    if iterations < 0:
        return -1
    # p1 from the force form p0 + h (dT/dq - dV/dq + Q)(qm) - D (q1 - q0), the forces those of the
    # last Newton evaluation (at the midpoint before the final update, |dq| <= tol: a difference
    # of O(h K tol) against the converged midpoint, well below the step's own error; evaluating
    # them once more costs a chain walk per step). The chord form 2 M vm - p0 instead puts the
    # round-off of q1 (~eps |q|) into p divided by h - 6e-12 in the rates per contact substep of
    # 50 us - which the contact and the controllers amplified to ~1e-7 between two evaluation
    # orders. Then the base projection.
    for a in range(nf):
        i = fi[a]
        s = p0[i] + h * (dTdq[i] - fel[i] + Q[i])
        for j in range(n):
            s -= D[i, j] * (q1[j] - q0[j])
        p1[i] = s
    for i in range(n):
        if not free[i]:
            p1[i] = p0[i]
    if free[0] and free[1] and free[2]:
        L0 = p0[2] + q0[0] * p0[1] - q0[1] * p0[0]
        p1[0] = p0[0] + h * Q[0]
        p1[1] = p0[1] + h * Q[1]
        L1 = L0 + h * (Q[2] + q0[0] * Q[1] - q0[1] * Q[0])
        p1[2] = L1 - q1[0] * p1[1] + q1[1] * p1[0]
    return iterations


@njit(cache=True)
def _rates(fpar, ipar, q, p, free, fi, qd, M, c, dTdq, mom, ee):
    """q_dot from M(q) q_dot = p on the free rows (constrained coordinates at rest); False when
    M is singular or the state is not finite."""
    nf = fi.shape[0]
    M[:, :] = 0.0
    _chain(fpar, ipar, q, qd, M, c, dTdq, mom, _WANT_M, ee, np.zeros((1, 1)))
    Mf = np.empty((nf, nf))
    pivf = np.empty(nf, np.int64)
    r = np.empty(nf)
    for a in range(nf):
        r[a] = p[fi[a]]
        for b in range(nf):
            Mf[a, b] = M[fi[a], fi[b]]
    if not lu_factor(Mf, pivf):
        return False
    lu_solve(Mf, pivf, r)
    qd[:] = 0.0
    for a in range(nf):
        qd[fi[a]] = r[a]
    return np.all(np.isfinite(q)) and np.all(np.isfinite(qd))


@njit(cache=True)
def midpoint_run(fpar, ipar, D, q, qd, p, Q, h, n_steps, free, tol, max_iter, work):
    """``n_steps`` projected midpoint steps of h [s] with the generalized force Q held; updates
    q, qd, p in place. q_dot is solved from p once, at the end (inside the call the predictor
    takes the last chord rate plus h/2 of the acceleration estimate ``work.acc``, which carries
    to the next call). Returns the Newton iterations spent, or a negative status (-1: Newton did
    not converge, ``SINGULAR``; the state is then left mid-way)."""
    n = ipar[I_N_DOF]
    fi = _free_indices(free)
    nf = fi.shape[0]
    acc = work.acc
    M = np.zeros((n, n))
    Cm = np.zeros((n, n))
    K = np.zeros((n, n))
    c = np.zeros(n)
    dTdq = np.zeros(n)
    fel = np.zeros(n)
    mom = np.zeros(3)
    ee = np.zeros(3 + 4 * n)
    q0 = np.empty(n)
    p0 = np.empty(n)
    qm = np.empty(n)
    vm = np.empty(n)
    r = np.empty(nf)
    v = qd.copy()
    total = 0
    for k in range(n_steps):
        q0[:] = q
        p0[:] = p
        status = _midpoint_solve(fpar, ipar, D, q0, p0, v, acc, Q, h, free, fi, q, p, M, Cm, K, c, dTdq, fel, mom, ee,
                                 qm, vm, r, work.jac, work.piv, tol, max_iter)
        if status < 0:
            return status
        total += status
        for i in range(n):
            vm[i] = (q[i] - q0[i]) / h
            if k == 0:
                acc[i] = 2.0 * (vm[i] - v[i]) / h
            else:  # v = the last chord rate + h/2 acc
                acc[i] = (vm[i] - v[i] + 0.5 * h * acc[i]) / h
            v[i] = vm[i] + 0.5 * h * acc[i]
    if not _rates(fpar, ipar, q, p, free, fi, qd, M, c, dTdq, mom, ee):
        return SINGULAR
    return total
