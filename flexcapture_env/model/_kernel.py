"""Compiled (numba) evaluation of the equations of ``equations.py`` and of the time step.

Same algorithm as the readable model, restructured for speed: every Jacobian is kept
sparse (only the columns that move a point), all work arrays are preallocated, and the
implicit-midpoint step with its Newton iteration runs inside one compiled call.
Tests check it against ``equations.py`` to round-off. The packed parameters fpar, ipar
(``RobotParameters.packed``) are read through the named offsets of ``parameters.py``
(``F_*`` head entries, ``FL_*`` per-link entries, ``I_*`` integer entries).
"""
from __future__ import annotations

from collections import namedtuple

import numpy as np
from numba import njit

from flexcapture_env.model._linalg import lu_factor, lu_solve
from flexcapture_env.model.beam import GAUSS_W, GAUSS_XI
from flexcapture_env.model.parameters import (
    F_BASE_INERTIA,
    F_BASE_MASS,
    F_BETA_S,
    F_GEOMETRIC,
    F_MOUNT_X,
    F_MOUNT_Y,
    F_PAYLOAD_INERTIA,
    F_PAYLOAD_MASS,
    F_PAYLOAD_OFFSET_X,
    F_PAYLOAD_OFFSET_Y,
    FL_ARMATURE,
    FL_EA,
    FL_EI,
    FL_LENGTH,
    FL_RHOA,
    FL_TIP_INERTIA,
    FL_TIP_MASS,
    I_N_DOF,
    I_N_ELEMENTS,
    I_N_LINKS,
    N_BASE,
    N_FPAR_HEAD,
    N_LINK_PAR,
)

_GXI = np.ascontiguousarray(GAUSS_XI)
_GW = np.ascontiguousarray(GAUSS_W)

#: Per-simulation scratch of the AVF step: Newton matrix (LU), its pivots, and the
#: acceleration estimate of the predictor.
AVFWorkspace = namedtuple("AVFWorkspace", ["jac", "piv", "acc"])


def avf_workspace(n_dof: int, n_free: int) -> AVFWorkspace:
    return AVFWorkspace(np.zeros((n_free, n_free)), np.zeros(n_free, np.int64), np.zeros(n_dof))


@njit(cache=True)
def _link_par(fpar, link, k):
    """Entry k (an ``FL_*`` offset) of ``link``'s block of fpar."""
    return fpar[N_FPAR_HEAD + N_LINK_PAR * link + k]


@njit(cache=True)
def _hermite(xi, l, N):
    """Fill N (2, 6) with the element shape functions at xi."""
    N[0, 0] = 1.0 - xi
    N[0, 3] = xi
    N[1, 1] = 1.0 - 3.0 * xi * xi + 2.0 * xi ** 3
    N[1, 2] = l * (xi - 2.0 * xi * xi + xi ** 3)
    N[1, 4] = 3.0 * xi * xi - 2.0 * xi ** 3
    N[1, 5] = l * (xi ** 3 - xi * xi)


@njit(cache=True)
def _assemble_coriolis(C, nt, t_idx, t_dir, t_rate, nr, r_idx, r_piv, r_rate, nfl, f0, U, Y, Z,
                       m_tot, Sx, Sy, Px, Py, R1, phid):
    """Rigid-column blocks of C = sum m J^T J_dot of one link from its moments
    (J_dot columns: d_dot for translations, E (r_dot - p_dot) for rotations, phi_dot E e_j)."""
    for a in range(nt):
        ia = t_idx[a]
        dax = t_dir[a, 0]
        day = t_dir[a, 1]
        for b in range(nt):
            C[ia, t_idx[b]] += m_tot * (dax * t_rate[b, 0] + day * t_rate[b, 1])
        for b in range(nr):
            gx = Px - m_tot * r_rate[b, 0]
            gy = Py - m_tot * r_rate[b, 1]
            C[ia, r_idx[b]] += dax * (-gy) + day * gx
        for j in range(nfl):
            C[ia, f0 + j] += phid * (dax * (-U[j, 1]) + day * U[j, 0])
            C[f0 + j, ia] += U[j, 0] * t_rate[a, 0] + U[j, 1] * t_rate[a, 1]
    for a in range(nr):
        ia = r_idx[a]
        pax = r_piv[a, 0]
        pay = r_piv[a, 1]
        for b in range(nt):
            C[ia, t_idx[b]] += -(Sy - m_tot * pay) * t_rate[b, 0] + (Sx - m_tot * pax) * t_rate[b, 1]
        for b in range(nr):
            pbx = r_rate[b, 0]
            pby = r_rate[b, 1]
            C[ia, r_idx[b]] += R1 - (Sx * pbx + Sy * pby) - (pax * Px + pay * Py) + m_tot * (pax * pbx + pay * pby)
        for j in range(nfl):
            C[ia, f0 + j] += phid * (Y[j] - (pax * U[j, 0] + pay * U[j, 1]))
            C[f0 + j, ia] += Z[j] - (U[j, 0] * (-r_rate[a, 1]) + U[j, 1] * r_rate[a, 0])


@njit(cache=True)
def _assemble_link(M, c, dTdq, C, want, nt, t_idx, t_dir, t_rate, nr, r_idx, r_piv, r_rate, nfl, f0,
                   U, W, Y, Z, m_tot, Sx, Sy, Q2, Ax, Ay, B, Px, Py, R1, phid):
    """Add one link's (or the payload's) rigid-column blocks of M, C, c and dT/dq from its mass
    moments; see ``_chain``. The flexible-flexible blocks are added point by point there."""
    want_M = (want & 1) != 0
    want_c = (want & 2) != 0
    want_T = (want & 4) != 0
    want_C = (want & 16) != 0
    if want_M:
        for a in range(nt):
            ia = t_idx[a]
            dax = t_dir[a, 0]
            day = t_dir[a, 1]
            for b in range(nt):
                M[ia, t_idx[b]] += m_tot * (dax * t_dir[b, 0] + day * t_dir[b, 1])
            for b in range(nr):
                # d . E (S - m p) ; E v = (-v_y, v_x)
                gx = Sx - m_tot * r_piv[b, 0]
                gy = Sy - m_tot * r_piv[b, 1]
                val = dax * (-gy) + day * gx
                M[ia, r_idx[b]] += val
                M[r_idx[b], ia] += val
            for j in range(nfl):
                val = dax * U[j, 0] + day * U[j, 1]
                M[ia, f0 + j] += val
                M[f0 + j, ia] += val
        for a in range(nr):
            ia = r_idx[a]
            pax = r_piv[a, 0]
            pay = r_piv[a, 1]
            for b in range(nr):
                pbx = r_piv[b, 0]
                pby = r_piv[b, 1]
                M[ia, r_idx[b]] += Q2 - (pax + pbx) * Sx - (pay + pby) * Sy + m_tot * (pax * pbx + pay * pby)
            for j in range(nfl):
                # W_j - (E p) . U_j
                val = W[j] - (-pay * U[j, 0] + pax * U[j, 1])
                M[ia, f0 + j] += val
                M[f0 + j, ia] += val
    if want_C:
        _assemble_coriolis(C, nt, t_idx, t_dir, t_rate, nr, r_idx, r_piv, r_rate, nfl, f0, U, Y, Z,
                           m_tot, Sx, Sy, Px, Py, R1, phid)
    if want_c:
        for a in range(nt):
            c[t_idx[a]] += t_dir[a, 0] * Ax + t_dir[a, 1] * Ay
        for a in range(nr):
            c[r_idx[a]] += B - (-r_piv[a, 1] * Ax + r_piv[a, 0] * Ay)
    if want_T:
        for a in range(nt):
            dTdq[t_idx[a]] += t_rate[a, 0] * Px + t_rate[a, 1] * Py
        for a in range(nr):
            # -(E p_dot) . P
            dTdq[r_idx[a]] -= -r_rate[a, 1] * Px + r_rate[a, 0] * Py


@njit(cache=True)
def _payload(fpar, q, qd, M, c, dTdq, mom, C, want, nt, t_idx, t_dir, t_rate, nr, r_idx, r_piv, r_rate,
             tip, phi, phid, cp, sp, tip_rx, tip_ry, tip_vx, tip_vy, tip_ax, tip_ay, ng, g_idx, f0, U, W, Y, Z):
    """A rigid payload held by the hand (a grasped target): mass fpar[F_PAYLOAD_MASS] with its centre
    of mass at the offset (fpar[F_PAYLOAD_OFFSET_X], fpar[F_PAYLOAD_OFFSET_Y]) in the frame of the
    last tip body (angle phi + psi_tip), and inertia fpar[F_PAYLOAD_INERTIA] about it. Its frame adds
    the tip's u, v (translations) and psi (rotation about the tip) to the last link's contributors;
    it is assembled as a rigid link with one point."""
    for k in range(2):
        dx = cp if k == 0 else -sp
        dy = sp if k == 0 else cp
        t_idx[nt + k] = tip + k
        t_dir[nt + k, 0] = dx
        t_dir[nt + k, 1] = dy
        t_rate[nt + k, 0] = -phid * dy
        t_rate[nt + k, 1] = phid * dx
    r_idx[nr] = tip + 2
    r_piv[nr, 0] = tip_rx
    r_piv[nr, 1] = tip_ry
    r_rate[nr, 0] = tip_vx
    r_rate[nr, 1] = tip_vy
    php = phi + q[tip + 2]
    phpd = phid + qd[tip + 2]
    c2 = np.cos(php)
    s2 = np.sin(php)
    wx = c2 * fpar[F_PAYLOAD_OFFSET_X] - s2 * fpar[F_PAYLOAD_OFFSET_Y]
    wy = s2 * fpar[F_PAYLOAD_OFFSET_X] + c2 * fpar[F_PAYLOAD_OFFSET_Y]
    rx = tip_rx + wx
    ry = tip_ry + wy
    vx = tip_vx - phpd * wy
    vy = tip_vy + phpd * wx
    ax = tip_ax - phpd * phpd * wx
    ay = tip_ay - phpd * phpd * wy
    m = fpar[F_PAYLOAD_MASS]
    if (want & 8) != 0:
        mom[0] += m * vx
        mom[1] += m * vy
        mom[2] += m * (rx * vy - ry * vx)
    _assemble_link(M, c, dTdq, C, want, nt + 2, t_idx, t_dir, t_rate, nr + 1, r_idx, r_piv, r_rate, 0, f0,
                   U, W, Y, Z, m, m * rx, m * ry, m * (rx * rx + ry * ry), m * ax, m * ay,
                   m * (-ry * ax + rx * ay), m * vx, m * vy, m * (rx * vx + ry * vy), phpd)
    I_p = fpar[F_PAYLOAD_INERTIA]
    if I_p != 0.0:
        if (want & 1) != 0:
            for a in range(ng):
                for b in range(ng):
                    M[g_idx[a], g_idx[b]] += I_p
        if (want & 8) != 0:
            wt = 0.0
            for a in range(ng):
                wt += qd[g_idx[a]]
            mom[2] += I_p * wt


@njit(cache=True)
def _chain(fpar, ipar, q, qd, M, c, dTdq, mom, want, ee, C):
    """Walk the chain once and add to M, c, dT/dq, momentum what ``want`` asks
    (bit flags 1 = M, 2 = c, 4 = dT/dq, 8 = momentum, 16 = the Coriolis matrix
    C = sum m J^T J_dot into ``C``).

    Per link, the point sums are reduced to mass moments before assembly (the
    floating-frame inertia invariants): with J_k = [d_t | E (r_k - p_r) | e_j] for the
    link's translation, rotation and own-deformation coordinates (see ``equations.py``),

        sum m J_t.J_t' = m_tot d.d',   sum m J_t.J_r = d.E(S - m_tot p),
        sum m J_r.J_r' = Q2 - (p + p').S + m_tot p.p',   sum m J_r.e_j = W_j - E p.U_j,

    with S = sum m r, Q2 = sum m r.r, U_j = sum m e_j, W_j = sum m (E r).e_j, so each point
    costs O(1) and each link one assembly. Point accelerations with q_ddot = 0 (the
    bias a = J_dot q_dot) follow the chain recursively: a = a_o - phi_dot^2 R p + 2 phi_dot E R p_dot.

    ee (3 + 4 n_dof) receives x, y, angle of the last link's tip and the dense rows
    J_x, J_y, J_dot_x, J_dot_y there.
    """
    n_links = ipar[I_N_LINKS]
    n_dof = ipar[I_N_DOF]
    max_c = 4 * n_links + 8
    t_idx = np.empty(max_c, np.int64)
    t_dir = np.empty((max_c, 2))
    t_rate = np.empty((max_c, 2))
    r_idx = np.empty(max_c, np.int64)
    r_piv = np.empty((max_c, 2))
    r_rate = np.empty((max_c, 2))
    g_idx = np.empty(2 * n_links + 1, np.int64)
    N = np.zeros((2, 6))
    nidx = np.empty(6, np.int64)
    ex = np.empty(6)
    ey = np.empty(6)
    want_M = (want & 1) != 0
    want_c = (want & 2) != 0
    want_T = (want & 4) != 0
    want_p = (want & 8) != 0
    want_C = (want & 16) != 0
    max_f = 0
    for link in range(n_links):
        if ipar[I_N_ELEMENTS + link] > max_f:
            max_f = ipar[I_N_ELEMENTS + link]
    max_f = 3 * max_f
    U = np.zeros((max_f, 2))
    W = np.zeros(max_f)
    Y = np.zeros(max_f)
    Z = np.zeros(max_f)

    m0 = fpar[F_BASE_MASS]
    x0 = q[0]
    y0 = q[1]
    th0 = q[2]
    vx0 = qd[0]
    vy0 = qd[1]
    w0 = qd[2]
    if want_M:
        M[0, 0] += m0
        M[1, 1] += m0
        M[2, 2] += fpar[F_BASE_INERTIA]
    if want_p:
        mom[0] += m0 * vx0
        mom[1] += m0 * vy0
        mom[2] += m0 * (x0 * vy0 - y0 * vx0) + fpar[F_BASE_INERTIA] * w0
    c0 = np.cos(th0)
    s0 = np.sin(th0)
    mx = c0 * fpar[F_MOUNT_X] - s0 * fpar[F_MOUNT_Y]
    my = s0 * fpar[F_MOUNT_X] + c0 * fpar[F_MOUNT_Y]
    ox = x0 + mx
    oy = y0 + my
    ovx = vx0 - w0 * my
    ovy = vy0 + w0 * mx
    oax = -w0 * w0 * mx
    oay = -w0 * w0 * my
    phi = th0 + q[N_BASE]
    phid = w0 + qd[N_BASE]
    nt = 2
    t_idx[0] = 0
    t_dir[0, 0] = 1.0
    t_dir[0, 1] = 0.0
    t_rate[0, 0] = 0.0
    t_rate[0, 1] = 0.0
    t_idx[1] = 1
    t_dir[1, 0] = 0.0
    t_dir[1, 1] = 1.0
    t_rate[1, 0] = 0.0
    t_rate[1, 1] = 0.0
    nr = 2
    r_idx[0] = 2
    r_piv[0, 0] = x0
    r_piv[0, 1] = y0
    r_rate[0, 0] = vx0
    r_rate[0, 1] = vy0
    r_idx[1] = N_BASE
    r_piv[1, 0] = ox
    r_piv[1, 1] = oy
    r_rate[1, 0] = ovx
    r_rate[1, 1] = ovy
    g_idx[0] = 2
    ng = 1
    for link in range(n_links):
        L = _link_par(fpar, link, FL_LENGTH)
        rhoA = _link_par(fpar, link, FL_RHOA)
        m_tip = _link_par(fpar, link, FL_TIP_MASS)
        J_tip = _link_par(fpar, link, FL_TIP_INERTIA)
        n_el = ipar[I_N_ELEMENTS + link]
        f0 = ipar[I_N_ELEMENTS + n_links + link]
        nfl = 3 * n_el
        l = L / n_el
        cp = np.cos(phi)
        sp = np.sin(phi)
        g_idx[ng] = N_BASE + link
        ng += 1
        if want_M:
            # armature: reflected rotor inertia on the joint coordinate (T = 1/2 B theta_dot^2)
            M[N_BASE + link, N_BASE + link] += _link_par(fpar, link, FL_ARMATURE)
        # link moments
        m_tot = 0.0
        Sx = 0.0
        Sy = 0.0
        Q2 = 0.0
        Ax = 0.0
        Ay = 0.0
        B = 0.0
        Px = 0.0
        Py = 0.0
        R1 = 0.0
        for j in range(nfl):
            U[j, 0] = 0.0
            U[j, 1] = 0.0
            W[j] = 0.0
            Y[j] = 0.0
            Z[j] = 0.0
        tip_rx = 0.0
        tip_ry = 0.0
        tip_vx = 0.0
        tip_vy = 0.0
        tip_ax = 0.0
        tip_ay = 0.0
        n_pts = 4 * n_el + 1
        for p in range(n_pts):
            if p < 4 * n_el:
                el = p // 4
                xi = _GXI[p % 4]
                m = rhoA * l * _GW[p % 4]
            else:
                el = n_el - 1
                xi = 1.0
                m = m_tip
            s = (el + xi) * l
            _hermite(xi, l, N)
            lx = s
            ly = 0.0
            ldx = 0.0
            ldy = 0.0
            for k in range(6):
                if el == 0 and k < 3:
                    nidx[k] = -1
                else:
                    jj = f0 + 3 * (el - 1) + k
                    nidx[k] = jj
                    lx += N[0, k] * q[jj]
                    ly += N[1, k] * q[jj]
                    ldx += N[0, k] * qd[jj]
                    ldy += N[1, k] * qd[jj]
                ex[k] = cp * N[0, k] - sp * N[1, k]
                ey[k] = sp * N[0, k] + cp * N[1, k]
            wx = cp * lx - sp * ly
            wy = sp * lx + cp * ly
            udx = cp * ldx - sp * ldy
            udy = sp * ldx + cp * ldy
            rx = ox + wx
            ry = oy + wy
            vx = ovx - phid * wy + udx
            vy = ovy + phid * wx + udy
            ax = oax - phid * phid * wx - 2.0 * phid * udy
            ay = oay - phid * phid * wy + 2.0 * phid * udx
            if p == n_pts - 1:
                tip_rx = rx
                tip_ry = ry
                tip_vx = vx
                tip_vy = vy
                tip_ax = ax
                tip_ay = ay
            if m == 0.0:
                continue
            m_tot += m
            Sx += m * rx
            Sy += m * ry
            Q2 += m * (rx * rx + ry * ry)
            Ax += m * ax
            Ay += m * ay
            B += m * (-ry * ax + rx * ay)
            Px += m * vx
            Py += m * vy
            R1 += m * (rx * vx + ry * vy)
            if want_p:
                mom[2] += m * (rx * vy - ry * vx)
            for a in range(6):
                ia = nidx[a]
                if ia < 0:
                    continue
                ja = ia - f0
                eax = m * ex[a]
                eay = m * ey[a]
                U[ja, 0] += eax
                U[ja, 1] += eay
                W[ja] += -ry * eax + rx * eay
                Y[ja] += rx * eax + ry * eay
                Z[ja] += -eax * vy + eay * vx
                if want_C:
                    for b in range(6):
                        ib = nidx[b]
                        if ib >= 0:
                            C[ia, ib] += phid * (-eax * ey[b] + eay * ex[b])
                if want_M:
                    for b in range(6):
                        ib = nidx[b]
                        if ib >= 0:
                            M[ia, ib] += eax * ex[b] + eay * ey[b]
                if want_c:
                    c[ia] += eax * ax + eay * ay
                if want_T:
                    # e_dot = phi_dot E e
                    dTdq[ia] += phid * (-eay * vx + eax * vy)
        if want_p:
            mom[0] += Px
            mom[1] += Py
        # assembly over the link's rigid columns
        _assemble_link(M, c, dTdq, C, want, nt, t_idx, t_dir, t_rate, nr, r_idx, r_piv, r_rate, nfl, f0,
                       U, W, Y, Z, m_tot, Sx, Sy, Q2, Ax, Ay, B, Px, Py, R1, phid)
        # tip rotary inertia turns with phi + psi_tip
        tip = f0 + 3 * (n_el - 1)
        g_idx[ng] = tip + 2
        ng += 1
        if J_tip != 0.0:
            if want_M:
                for a in range(ng):
                    for b in range(ng):
                        M[g_idx[a], g_idx[b]] += J_tip
            if want_p:
                wt = 0.0
                for a in range(ng):
                    wt += qd[g_idx[a]]
                mom[2] += J_tip * wt
        if link == n_links - 1:
            # dense end-effector Jacobian and its rate at the tip
            ee[0] = tip_rx
            ee[1] = tip_ry
            ang = 0.0
            for a in range(ng):
                ang += q[g_idx[a]]
            ee[2] = ang
            for k in range(4 * n_dof):
                ee[3 + k] = 0.0
            for a in range(nt):
                ia = t_idx[a]
                ee[3 + ia] += t_dir[a, 0]
                ee[3 + n_dof + ia] += t_dir[a, 1]
                ee[3 + 2 * n_dof + ia] += t_rate[a, 0]
                ee[3 + 3 * n_dof + ia] += t_rate[a, 1]
            for a in range(nr):
                ia = r_idx[a]
                ee[3 + ia] += -(tip_ry - r_piv[a, 1])
                ee[3 + n_dof + ia] += tip_rx - r_piv[a, 0]
                ee[3 + 2 * n_dof + ia] += -(tip_vy - r_rate[a, 1])
                ee[3 + 3 * n_dof + ia] += tip_vx - r_rate[a, 0]
            for k in range(2):
                ia = tip + k
                dx = cp if k == 0 else -sp
                dy = sp if k == 0 else cp
                ee[3 + ia] += dx
                ee[3 + n_dof + ia] += dy
                ee[3 + 2 * n_dof + ia] += -phid * dy
                ee[3 + 3 * n_dof + ia] += phid * dx
            if fpar[F_PAYLOAD_MASS] != 0.0 or fpar[F_PAYLOAD_INERTIA] != 0.0:
                _payload(fpar, q, qd, M, c, dTdq, mom, C, want, nt, t_idx, t_dir, t_rate, nr, r_idx, r_piv,
                         r_rate, tip, phi, phid, cp, sp, tip_rx, tip_ry, tip_vx, tip_vy, tip_ax, tip_ay,
                         ng, g_idx, f0, U, W, Y, Z)
        else:
            # the next frame: the tip's translations and rotations join the chain
            for k in range(2):
                t_idx[nt] = tip + k
                dx = cp if k == 0 else -sp
                dy = sp if k == 0 else cp
                t_dir[nt, 0] = dx
                t_dir[nt, 1] = dy
                t_rate[nt, 0] = -phid * dy
                t_rate[nt, 1] = phid * dx
                nt += 1
            for k in range(2):
                r_idx[nr] = tip + 2 if k == 0 else N_BASE + link + 1
                r_piv[nr, 0] = tip_rx
                r_piv[nr, 1] = tip_ry
                r_rate[nr, 0] = tip_vx
                r_rate[nr, 1] = tip_vy
                nr += 1
            ox = tip_rx
            oy = tip_ry
            ovx = tip_vx
            ovy = tip_vy
            oax = tip_ax
            oay = tip_ay
            phi = phi + q[tip + 2] + q[N_BASE + link + 1]
            phid = phid + qd[tip + 2] + qd[N_BASE + link + 1]


@njit(cache=True)
def dynamics(fpar, ipar, q, qd, want):
    """Return (M, c, dT/dq, momentum, ee, C) for the flags in ``want`` (see ``_chain``)."""
    n = ipar[I_N_DOF]
    M = np.zeros((n, n))
    c = np.zeros(n)
    dTdq = np.zeros(n)
    mom = np.zeros(3)
    ee = np.zeros(3 + 4 * n)
    C = np.zeros((n, n)) if want & 16 else np.zeros((1, 1))
    _chain(fpar, ipar, q, qd, M, c, dTdq, mom, want, ee, C)
    return M, c, dTdq, mom, ee, C


@njit(cache=True)
def elastic(fpar, ipar, q, f, K, want_K, geometric):
    """Add dV/dq to f and (want_K) its Jacobian to K; geometric: stiffening on (1) / off (0)."""
    n_links = ipar[I_N_LINKS]
    energy = 0.0
    w = np.zeros(4)
    Gw = np.zeros(4)
    G = np.zeros((4, 4))
    Kb = np.zeros((4, 4))
    idx = np.empty(6, np.int64)
    bend = (1, 2, 4, 5)
    for link in range(n_links):
        L = _link_par(fpar, link, FL_LENGTH)
        EI = _link_par(fpar, link, FL_EI)
        EA = _link_par(fpar, link, FL_EA)
        n_el = ipar[I_N_ELEMENTS + link]
        f0 = ipar[I_N_ELEMENTS + n_links + link]
        l = L / n_el
        a = EI / l ** 3
        Kb[0, 0] = 12 * a
        Kb[0, 1] = 6 * l * a
        Kb[0, 2] = -12 * a
        Kb[0, 3] = 6 * l * a
        Kb[1, 1] = 4 * l * l * a
        Kb[1, 2] = -6 * l * a
        Kb[1, 3] = 2 * l * l * a
        Kb[2, 2] = 12 * a
        Kb[2, 3] = -6 * l * a
        Kb[3, 3] = 4 * l * l * a
        g = 1.0 / (30.0 * l)
        G[0, 0] = 36 * g
        G[0, 1] = 3 * l * g
        G[0, 2] = -36 * g
        G[0, 3] = 3 * l * g
        G[1, 1] = 4 * l * l * g
        G[1, 2] = -3 * l * g
        G[1, 3] = -l * l * g
        G[2, 2] = 36 * g
        G[2, 3] = -3 * l * g
        G[3, 3] = 4 * l * l * g
        for i in range(4):
            for j in range(i):
                Kb[i, j] = Kb[j, i]
                G[i, j] = G[j, i]
        for el in range(n_el):
            for k in range(6):
                idx[k] = -1 if (el == 0 and k < 3) else f0 + 3 * (el - 1) + k
            ua = q[idx[0]] if idx[0] >= 0 else 0.0
            ub = q[idx[3]]
            for k in range(4):
                w[k] = q[idx[bend[k]]] if idx[bend[k]] >= 0 else 0.0
            eps = (ub - ua) / l
            wGw = 0.0
            for i in range(4):
                acc = 0.0
                for j in range(4):
                    acc += G[i, j] * w[j]
                Gw[i] = acc
                wGw += w[i] * acc
            if geometric:
                eps += wGw / (2.0 * l)
            P = EA * eps
            energy += 0.5 * EA * l * eps * eps
            if idx[0] >= 0:
                f[idx[0]] -= P
            f[idx[3]] += P
            for i in range(4):
                ii = idx[bend[i]]
                acc = 0.0
                for j in range(4):
                    acc += Kb[i, j] * w[j]
                energy += 0.5 * w[i] * acc
                if ii >= 0:
                    f[ii] += acc + (P * Gw[i] if geometric else 0.0)
            if want_K:
                ka = EA / l
                for i in (0, 3):
                    for j in (0, 3):
                        if idx[i] >= 0 and idx[j] >= 0:
                            K[idx[i], idx[j]] += ka if i == j else -ka
                for i in range(4):
                    ii = idx[bend[i]]
                    if ii < 0:
                        continue
                    for j in range(4):
                        jj = idx[bend[j]]
                        if jj < 0:
                            continue
                        kij = Kb[i, j]
                        if geometric:
                            kij += P * G[i, j] + EA / l * Gw[i] * Gw[j]
                        K[ii, jj] += kij
                    if geometric:
                        # axial-bending coupling EA/l * (d eps/du) (G w)
                        cross = EA / l * Gw[i]
                        if idx[0] >= 0:
                            K[idx[0], ii] -= cross
                            K[ii, idx[0]] -= cross
                        K[idx[3], ii] += cross
                        K[ii, idx[3]] += cross
    return energy


@njit(cache=True)
def damping_matrix(fpar, ipar):
    """D = beta K_0 on the flexible coordinates (constant)."""
    n = ipar[I_N_DOF]
    K0 = np.zeros((n, n))
    f = np.zeros(n)
    elastic(fpar, ipar, np.zeros(n), f, K0, True, False)
    return fpar[F_BETA_S] * K0


#: Gauss-Legendre nodes/weights on [0, 1] for the average-vector-field integral. Two nodes
#: integrate the strain-energy part exactly (dV/dq is cubic in q along a straight line);
#: the kinetic part is smooth and its quadrature error is O(h^4) per step.
_AVF_XI = np.array([0.5 - 0.5 / np.sqrt(3.0), 0.5 + 0.5 / np.sqrt(3.0)])
_AVF_W = np.array([0.5, 0.5])


@njit(cache=True)
def _free_indices(free):
    nf = 0
    for i in range(free.shape[0]):
        if free[i]:
            nf += 1
    fi = np.empty(nf, np.int64)
    k = 0
    for i in range(free.shape[0]):
        if free[i]:
            fi[k] = i
            k += 1
    return fi


@njit(cache=True)
def avf_step(fpar, ipar, D, q0, qd0, p0, Q, h, free, q1c, qd1c, tol, max_iter, q1, p1, qd1, work):
    """One step of the average-vector-field method on the Hamiltonian form of eq. 2.

    With z = (q, p), p = M(q) q_dot, and the straight line z(xi) = (1 - xi) z0 + xi z1:

        q1 = q0 + h int_0^1 v(xi) dxi,                   v = M(q)^-1 p = dH/dp
        p1 = p0 + h int_0^1 F(xi) dxi - D (q1 - q0),     F = dT/dq|_v - dV/dq + Q = -dH/dq + Q

    (Quispel & McLaren 2008; the integral by 2-point Gauss-Legendre, exact for the
    strain-energy part). Without damping and external force it conserves the energy H up
    to the quadrature error of the kinetic part, O(h^5) per step; and because dH/dx0 =
    dH/dy0 = 0 and dH/dtheta0 = x0_dot p_y0 - y0_dot p_x0 hold pointwise along the line, it
    conserves the linear momentum (p_x0, p_y0) and the angular momentum
    p_theta0 + x0 p_y0 - y0 p_x0 exactly, whatever the quadrature: the base drift of eq. 5-6
    is physics, not integration error. Conserved energy bounds the state, so the scheme stays
    stable for finite-element modes far above 1/h (axial modes of stiff links) that it cannot
    resolve; for a quadratic H it is the implicit midpoint rule (A-stable, second order).
    Damping acts on the chord rate (q1 - q0)/h, which equals the mean velocity at the solution.

    Solution: for a given q1 the first equation is linear in p1, p1 = A^-1 ((q1 - q0)/h - b),
    A = sum_g w_g xi_g M_g^-1 - eliminated exactly (without forming an inverse); Newton on q1 then uses the Jacobian
    2M/h + D + h K_T/2 + (C - C^T) at the midpoint (C = sum m J^T J_dot; the skew part is the
    gyroscopic coupling of the light slope coordinates), refreshed when convergence slows.
    Fixed/prescribed coordinates (free[i] False) follow q1c, qd1c, their rate interpolated
    linearly along the step; their momentum rows are not solved (the reaction is implicit).
    Returns the iteration count, -1 if Newton did not converge, -2 if the state went
    non-finite or a matrix was singular. qd1 solves M(q1) qd1 = p1 on the free rows.

    ``work`` (from ``avf_workspace``) holds the Newton matrix and carries between steps the last
    acceleration estimate for the predictor q1 = q0 + h qd0 + h^2/2 qdd (one Newton iteration
    fewer on smooth motion; a Jacobian reused across steps cost more iterations than it saved).
    """
    n = ipar[I_N_DOF]
    fi = _free_indices(free)
    nf = fi.shape[0]
    ng = _AVF_XI.shape[0]
    geometric = fpar[F_GEOMETRIC] != 0.0
    acc_est = work.acc
    for i in range(n):
        q1[i] = q0[i] + h * qd0[i] + 0.5 * h * h * acc_est[i] if free[i] else q1c[i]
    qg = np.empty((ng, n))
    vg = np.empty((ng, n))
    Mg = np.empty((ng, nf, nf))
    LUg = np.empty((ng, nf, nf))
    pivg = np.empty((ng, nf), np.int64)
    off = np.empty((ng, nf))
    y = np.empty(nf)
    tmp = np.empty(nf)
    Mf = np.empty((nf, nf))
    A = np.empty((nf, nf))
    p1f = np.empty(nf)
    Jac = work.jac
    pivJ = work.piv
    piv = np.empty(nf, np.int64)
    pivA = np.empty(nf, np.int64)
    r = np.empty(nf)
    Fbar = np.empty(n)
    K = np.zeros((n, n))
    M = np.zeros((n, n))
    Cm = np.zeros((n, n))
    ee = np.zeros(3 + 4 * n)
    mom = np.zeros(3)
    c = np.zeros(n)
    dTdq = np.zeros(n)
    fel = np.zeros(n)
    qm = np.empty(n)
    vm = np.empty(n)
    noC = np.zeros((1, 1))
    status = -1
    refresh = True
    dprev = np.inf
    for it in range(max_iter):
        # --- p1 from q1, exactly: q1 - q0 = h sum_g w_g v_g, v_g = M_g^-1 (p_g - M_FC v_C).
        # With two nodes, A = a M_1^-1 + b M_2^-1 (a, b = w_g xi_g) has the inverse
        # A^-1 = M_2 (a M_2 + b M_1)^-1 M_1, so no explicit inverse is formed.
        for g in range(ng):
            xi = _AVF_XI[g]
            for i in range(n):
                qg[g, i] = (1.0 - xi) * q0[i] + xi * q1[i]
                vg[g, i] = (1.0 - xi) * qd0[i] + xi * qd1c[i]
            M[:, :] = 0.0
            _chain(fpar, ipar, qg[g], vg[g], M, c, dTdq, mom, 1, ee, noC)
            for a in range(nf):
                acc = 0.0
                for j in range(n):
                    if not free[j]:
                        acc += M[fi[a], j] * vg[g, j]
                off[g, a] = acc
                for bb in range(nf):
                    Mg[g, a, bb] = M[fi[a], fi[bb]]
                    LUg[g, a, bb] = M[fi[a], fi[bb]]
            if not lu_factor(LUg[g], pivg[g]):
                return -2
        # b_vec = sum_g w_g (1 - xi_g) M_g^-1 p0 - w_g M_g^-1 off_g ;  y = (q1 - q0)/h - b_vec
        for a in range(nf):
            y[a] = (q1[fi[a]] - q0[fi[a]]) / h
        for g in range(ng):
            xi = _AVF_XI[g]
            for a in range(nf):
                tmp[a] = (1.0 - xi) * p0[fi[a]] - off[g, a]
            lu_solve(LUg[g], pivg[g], tmp)
            for a in range(nf):
                y[a] -= _AVF_W[g] * tmp[a]
        # p1 = M_2 (a M_2 + b M_1)^-1 M_1 y
        ca = _AVF_W[0] * _AVF_XI[0]
        cb = _AVF_W[1] * _AVF_XI[1]
        for a in range(nf):
            acc = 0.0
            for bb in range(nf):
                acc += Mg[0, a, bb] * y[bb]
                A[a, bb] = ca * Mg[1, a, bb] + cb * Mg[0, a, bb]
            tmp[a] = acc
        if not lu_factor(A, pivA):
            return -2
        lu_solve(A, pivA, tmp)
        for a in range(nf):
            acc = 0.0
            for bb in range(nf):
                acc += Mg[1, a, bb] * tmp[bb]
            p1f[a] = acc
        # --- forces along the line
        for i in range(n):
            acc = 0.0
            for j in range(n):
                acc += D[i, j] * (q1[j] - q0[j])
            Fbar[i] = Q[i] - acc / h
        for g in range(ng):
            xi = _AVF_XI[g]
            for a in range(nf):
                tmp[a] = (1.0 - xi) * p0[fi[a]] + xi * p1f[a] - off[g, a]
            lu_solve(LUg[g], pivg[g], tmp)
            for a in range(nf):
                vg[g, fi[a]] = tmp[a]
            dTdq[:] = 0.0
            _chain(fpar, ipar, qg[g], vg[g], M, c, dTdq, mom, 4, ee, noC)
            fel[:] = 0.0
            elastic(fpar, ipar, qg[g], fel, noC, False, geometric)
            w = _AVF_W[g]
            for i in range(n):
                Fbar[i] += w * (dTdq[i] - fel[i])
        for a in range(nf):
            i = fi[a]
            r[a] = -(p1f[a] - p0[i] - h * Fbar[i])
        if not np.all(np.isfinite(r)):
            status = -2
            break
        if refresh:
            for i in range(n):
                qm[i] = 0.5 * (q0[i] + q1[i])
                vm[i] = (q1[i] - q0[i]) / h
            M[:, :] = 0.0
            Cm[:, :] = 0.0
            _chain(fpar, ipar, qm, vm, M, c, dTdq, mom, 17, ee, Cm)
            K[:, :] = 0.0
            elastic(fpar, ipar, qm, fel, K, True, geometric)
            for a in range(nf):
                for bb in range(nf):
                    ia = fi[a]
                    ib = fi[bb]
                    Jac[a, bb] = 2.0 / h * M[ia, ib] + D[ia, ib] + 0.5 * h * K[ia, ib] + Cm[ia, ib] - Cm[ib, ia]
            if not lu_factor(Jac, pivJ):
                status = -2
                break
            refresh = False
        lu_solve(Jac, pivJ, r)
        dmax = 0.0
        for a in range(nf):
            if abs(r[a]) > dmax:
                dmax = abs(r[a])
        if dmax <= tol:
            status = it + 1
            break
        for a in range(nf):
            q1[fi[a]] += r[a]
        if dmax > 0.25 * dprev:
            refresh = True
        dprev = dmax
    if status < 0:
        return status
    # end state of the last evaluation: q1 - q0 = h vbar holds by construction; p1 = p0 + h Fbar
    for i in range(n):
        p1[i] = p0[i] + h * Fbar[i]
        qd1[i] = qd1c[i]
    M[:, :] = 0.0
    _chain(fpar, ipar, q1, qd1, M, c, dTdq, mom, 1, ee, noC)
    for a in range(nf):
        acc = p1[fi[a]]
        for j in range(n):
            if not free[j]:
                acc -= M[fi[a], j] * qd1c[j]
        r[a] = acc
        for bb in range(nf):
            Mf[a, bb] = M[fi[a], fi[bb]]
    if not lu_factor(Mf, piv):
        return -2
    lu_solve(Mf, piv, r)
    for a in range(nf):
        qd1[fi[a]] = r[a]
    if not (np.all(np.isfinite(q1)) and np.all(np.isfinite(qd1))):
        return -2
    for i in range(n):
        acc_est[i] = (qd1[i] - qd0[i]) / h
    return status


@njit(cache=True)
def generalized_momentum(fpar, ipar, q, qd):
    """p = M(q) qd."""
    M = dynamics(fpar, ipar, q, qd, 1)[0]
    return M @ qd


@njit(cache=True)
def avf_run(fpar, ipar, D, q, qd, p, Q, h, n_steps, free, tol, max_iter, q_out, qd_out, iters, work):
    """``n_steps`` AVF steps with constant generalized force Q and no prescribed motion
    (constrained coordinates, free[i] False, stay where they are). Updates q, qd, p in place
    and writes every state to q_out, qd_out (n_steps, n_dof). Returns the number of steps
    done: fewer than n_steps means step (return value) failed with status iters[k]."""
    n = ipar[I_N_DOF]
    q1 = np.empty(n)
    p1 = np.empty(n)
    qd1 = np.empty(n)
    q1c = q.copy()
    qd1c = np.zeros(n)
    for k in range(n_steps):
        status = avf_step(fpar, ipar, D, q, qd, p, Q, h, free, q1c, qd1c, tol, max_iter, q1, p1, qd1, work)
        iters[k] = status
        if status < 0:
            return k
        for i in range(n):
            q[i] = q1[i]
            qd[i] = qd1[i]
            p[i] = p1[i]
            q_out[k, i] = q1[i]
            qd_out[k, i] = qd1[i]
    return n_steps
