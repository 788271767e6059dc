"""Compiled contact substeps of ``CaptureWorld`` (the same algorithm as its Python loop).

One physics step near contact is split into ``n_sub`` substeps of ``h``; in each (module
docstring of :mod:`flexcapture_env.sim.capture`):

1. hand pose, Jacobian and velocity of the current state (``_kernel.dynamics``);
2. the Hunt-Crossley / regularised-Coulomb force of ``model.contact.evaluate_contact``;
3. from the second substep on, the capture condition (envelope entry interpolated in the gap,
   closing time, relative speed) - on success the kernel returns and Python closes the grasp;
4. the force enters the robot as J^T [F; (p* - p_e) x F] for one AVF step, and -F acts on the
   target at p* (exact constant-force update of a rigid body);
5. a force above the limit stops the step.

The kernel hands back to Python (which keeps the bookkeeping, the error messages and the rare
branches) with a status: ``DONE``, ``GRASP`` (the condition held at substep j), ``STIFFNESS``
(first active contact at substep j: Python runs the contact-stiffness check, then calls again
from j), ``FORCE_LIMIT`` (substep j's force was over the limit, after its step), or
``NEWTON_FAILED`` (substep j's AVF step failed: Python redoes it with retries).
Agreement with the Python loop: ``tests/test_contact.py``.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from flexcapture_env.model._kernel import avf_step, dynamics
from flexcapture_env.model.parameters import I_N_DOF
from flexcapture_env.sim._midpoint_kernel import midpoint_run

DONE, GRASP, STIFFNESS, FORCE_LIMIT, NEWTON_FAILED = 0, 1, 2, 3, 4
#: the robot's step in a substep (``stepper.INTEGRATORS``' order): AVF, projected midpoint
AVF, MIDPOINT = 0, 1

# contact parameters (CON_*), target parameters (TGT_*), capture parameters (CAP_*): packed
# float arrays, built by ``CaptureWorld``
CON_K, CON_EXP, CON_CHI, CON_MU, CON_VREG, CON_RG, CON_RH, CON_LAST_LINK = range(8)
TGT_MASS, TGT_INERTIA, TGT_ANCHORED, TGT_OFFSET_X, TGT_OFFSET_Y, TGT_HALF_W, TGT_HALF_H = range(7)
N_TGT = 7
CAP_ENVELOPE, CAP_CLOSING, CAP_REL_SPEED, CAP_FORCE, CAP_SOLID_BODY = range(5)
#: the recorded value of a collision of the last link, not the gripper (``sim.capture.collision_message``)
LINK_COLLISION = -1.0
# grasp timer (in, out): in-envelope-since [s] (NaN: not in the envelope), time and gap of the
# last check (NaN: none)
G_SINCE, G_LAST_T, G_LAST_GAP = range(3)
# the contact of the last substep evaluated (out): gap, normal (2), point (2), force (2),
# normal force, penetration rate, slip speed
N_CONTACT_OUT = 10
#: closing-time tolerance [s] of the capture condition (also used by ``CaptureWorld._check_grasp``)
CLOSING_TOLERANCE_S = 1e-12
#: largest h_sub * omega_contact (and h_sub * c/m) the held contact force resolves: at 0.3 the
#: contact period spans > 20 substeps, and the explicit hold stays far from instability (2).
CONTACT_STABILITY_LIMIT = 0.3
#: extra gap [m] below which a step is treated as possibly in contact
CONTACT_MARGIN_M = 1e-3


@njit(cache=True)
def grasp_closes(timer, gap, t, cap, relative_speed):
    """The capture condition on one state at time t [s] (``CaptureWorld._check_grasp``): updates
    the grasp timer (envelope entry interpolated linearly in the gap between two checks) and
    returns whether the jaws have closed with the hand-handle relative speed [m/s] in bounds."""
    last_t, last_gap = timer[G_LAST_T], timer[G_LAST_GAP]
    timer[G_LAST_T] = t
    timer[G_LAST_GAP] = gap
    envelope = cap[CAP_ENVELOPE]
    if gap > envelope:
        timer[G_SINCE] = np.nan
        return False
    if math.isnan(timer[G_SINCE]):
        timer[G_SINCE] = t
        if not math.isnan(last_t) and last_gap > envelope and last_t < t:
            timer[G_SINCE] = t - (t - last_t) * (envelope - gap) / (last_gap - gap)
    closed = t - timer[G_SINCE] >= cap[CAP_CLOSING] - CLOSING_TOLERANCE_S
    return closed and relative_speed <= cap[CAP_REL_SPEED]


@njit(cache=True)
def _hand(fpar, ipar, angle_row, q, qd, J, pose_v):
    """J (3, n) and pose_v = (x, y, angle, vx, vy, omega) of the hand."""
    n = ipar[I_N_DOF]
    ee = dynamics(fpar, ipar, q, qd, 0)[4]
    for i in range(n):
        J[0, i] = ee[3 + i]
        J[1, i] = ee[3 + n + i]
        J[2, i] = angle_row[i]
    for r in range(3):
        pose_v[r] = ee[r]
        acc = 0.0
        for i in range(n):
            acc += J[r, i] * qd[i]
        pose_v[3 + r] = acc


@njit(cache=True)
def body_distance(tgt, t_pose, px, py):
    """``TargetBody.body_distance_m``: signed distance [m] from (px, py) to the target's body
    rectangle at ``t_pose`` (> 0 outside, < 0 inside)."""
    c, s = math.cos(t_pose[2]), math.sin(t_pose[2])
    dx, dy = px - t_pose[0], py - t_pose[1]
    qx = abs(c * dx + s * dy) - tgt[TGT_HALF_W]
    qy = abs(c * dy - s * dx) - tgt[TGT_HALF_H]
    return math.hypot(max(qx, 0.0), max(qy, 0.0)) + min(max(qx, qy), 0.0)


@njit(cache=True)
def segment_crosses_body(tgt, t_pose, ax, ay, bx, by):
    """``target.segment_crosses_body``: whether the segment (ax, ay) -> (bx, by) enters the target's
    body rectangle at ``t_pose``."""
    c, s = math.cos(t_pose[2]), math.sin(t_pose[2])
    ax, ay = ax - t_pose[0], ay - t_pose[1]
    bx, by = bx - t_pose[0], by - t_pose[1]
    p0, p1 = c * ax + s * ay, c * ay - s * ax
    d0, d1 = c * bx + s * by - p0, c * by - s * bx - p1
    lo, hi = 0.0, 1.0
    for k in range(2):
        h = tgt[TGT_HALF_W] if k == 0 else tgt[TGT_HALF_H]
        p = p0 if k == 0 else p1
        d = d0 if k == 0 else d1
        if d == 0.0:
            if abs(p) > h:
                return False
            continue
        t_a, t_b = (-h - p) / d, (h - p) / d
        if t_a > t_b:
            t_a, t_b = t_b, t_a
        lo, hi = max(lo, t_a), min(hi, t_b)
        if lo > hi:
            return False
    return True


@njit(cache=True)
def _contact(con, tgt, pose_v, t_pose, t_vel, out):
    """``model.contact.evaluate_contact`` into ``out`` (N_CONTACT_OUT,); returns the handle point."""
    c, s = math.cos(t_pose[2]), math.sin(t_pose[2])
    hx = t_pose[0] + c * tgt[TGT_OFFSET_X] - s * tgt[TGT_OFFSET_Y]
    hy = t_pose[1] + s * tgt[TGT_OFFSET_X] + c * tgt[TGT_OFFSET_Y]
    rx, ry = pose_v[0] - hx, pose_v[1] - hy
    dist = math.hypot(rx, ry)
    r_h = con[CON_RH]
    gap = dist - con[CON_RG] - r_h
    if dist > 0:
        nx, ny = rx / dist, ry / dist
    else:
        nx, ny = 1.0, 0.0
    px = hx + (r_h + 0.5 * gap) * nx
    py = hy + (r_h + 0.5 * gap) * ny
    # material point velocities at p*: v + omega E (p* - origin), E (x, y) = (-y, x)
    vhx = pose_v[3] - pose_v[5] * (py - pose_v[1])
    vhy = pose_v[4] + pose_v[5] * (px - pose_v[0])
    vtx = t_vel[0] - t_vel[2] * (py - t_pose[1])
    vty = t_vel[1] + t_vel[2] * (px - t_pose[0])
    vrx, vry = vhx - vtx, vhy - vty
    vn = vrx * nx + vry * ny
    delta_rate = -vn
    delta = -gap
    fn = 0.0
    if delta > 0.0:
        fn = max(0.0, con[CON_K] * delta ** con[CON_EXP] * (1.0 + con[CON_CHI] * delta_rate))
    vtx_, vty_ = vrx - vn * nx, vry - vn * ny
    slip = math.hypot(vtx_, vty_)
    fx, fy = fn * nx, fn * ny
    if fn > 0 and slip > 0 and con[CON_MU] > 0:
        scale = con[CON_MU] * fn * math.tanh(slip / con[CON_VREG]) / slip
        fx -= scale * vtx_
        fy -= scale * vty_
    out[0] = gap
    out[1] = nx
    out[2] = ny
    out[3] = px
    out[4] = py
    out[5] = fx
    out[6] = fy
    out[7] = fn
    out[8] = delta_rate
    out[9] = slip
    return hx, hy


@njit(cache=True)
def push_target(t_pose, t_vel, tgt, px, py, fx, fy, h, integrator):
    """``TargetBody.advance``: the force (fx, fy) [N] held at (px, py) [m] for h [s]. With the
    midpoint robot step the position follows the new velocity (x1 = x0 + h v1), so that the
    target's momentum changes by exactly -(h F, h p* x F): the robot's projected step receives
    the opposite exactly; with the AVF the trapezoid h (v0 + v1)/2."""
    m, inertia = tgt[TGT_MASS], tgt[TGT_INERTIA]
    rx, ry = px - t_pose[0], py - t_pose[1]
    torque = rx * fy - ry * fx
    v0x, v0y, w0 = t_vel[0], t_vel[1], t_vel[2]
    t_vel[0] = v0x + h * (fx / m)
    t_vel[1] = v0y + h * (fy / m)
    t_vel[2] = w0 + h * (torque / inertia)
    if integrator == MIDPOINT:
        t_pose[0] = t_pose[0] + h * t_vel[0]
        t_pose[1] = t_pose[1] + h * t_vel[1]
    else:
        t_pose[0] = t_pose[0] + 0.5 * h * (v0x + t_vel[0])
        t_pose[1] = t_pose[1] + 0.5 * h * (v0y + t_vel[1])
    t_pose[2] = t_pose[2] + 0.5 * h * (w0 + t_vel[2])


@njit(cache=True)
def contact_substeps(fpar, ipar, D, free, angle_row, q, qd, p, Q, h, n_sub, j0, check_from, checked, t0,
                     con, tgt, cap, t_pose, t_vel, timer, forces_out, contact_out, tol, max_iter, work, integrator):
    """Substeps j0 .. n_sub - 1 of one contact step (module docstring); the capture condition is
    checked from substep ``check_from`` on, the stiffness check is due unless ``checked``; the
    robot steps with ``integrator`` (``AVF`` / ``MIDPOINT``). Updates q, qd, p, the target state
    t_pose, t_vel and the grasp timer in place, writes each substep's force on the hand to
    forces_out[j] (rows not stepped are left alone) and the last contact evaluated to
    contact_out. Returns (status, j)."""
    n = ipar[I_N_DOF]
    J = np.empty((3, n))
    pose_v = np.empty(6)
    q1 = np.empty(n)
    p1 = np.empty(n)
    qd1 = np.empty(n)
    q1c = np.empty(n)
    qd1c = np.zeros(n)
    Qc = np.empty(n)
    for j in range(j0, n_sub):
        _hand(fpar, ipar, angle_row, q, qd, J, pose_v)
        hx, hy = _contact(con, tgt, pose_v, t_pose, t_vel, contact_out)
        gap = contact_out[0]
        if j >= check_from and tgt[TGT_ANCHORED] == 0.0:
            # hand velocity minus the handle point's velocity
            ux = pose_v[3] - (t_vel[0] - t_vel[2] * (hy - t_pose[1]))
            uy = pose_v[4] - (t_vel[1] + t_vel[2] * (hx - t_pose[0]))
            if grasp_closes(timer, gap, t0 + j * h, cap, math.hypot(ux, uy)):
                return GRASP, j
        fx, fy = contact_out[5], contact_out[6]
        if contact_out[7] > 0.0 and not checked:
            return STIFFNESS, j
        arm_x, arm_y = contact_out[3] - pose_v[0], contact_out[4] - pose_v[1]
        moment = arm_x * fy - arm_y * fx
        for i in range(n):
            Qc[i] = Q[i] + J[0, i] * fx + J[1, i] * fy + J[2, i] * moment
            q1c[i] = q[i]
        if integrator == MIDPOINT:
            q1[:] = q
            qd1[:] = qd
            p1[:] = p
            if midpoint_run(fpar, ipar, D, q1, qd1, p1, Qc, h, 1, free, tol, max_iter, work) < 0:
                return NEWTON_FAILED, j
        elif avf_step(fpar, ipar, D, q, qd, p, Qc, h, free, q1c, qd1c, tol, max_iter, q1, p1, qd1, work) < 0:
            return NEWTON_FAILED, j
        for i in range(n):
            q[i] = q1[i]
            qd[i] = qd1[i]
            p[i] = p1[i]
        # -F on the target at p*
        if tgt[TGT_ANCHORED] == 0.0:
            push_target(t_pose, t_vel, tgt, contact_out[3], contact_out[4], -fx, -fy, h, integrator)
        forces_out[j, 0] = fx
        forces_out[j, 1] = fy
        if math.hypot(fx, fy) > cap[CAP_FORCE]:
            return FORCE_LIMIT, j
    return DONE, n_sub
