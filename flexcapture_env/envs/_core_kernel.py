"""The batched core's compiled control period: N robots advanced by one call.

One call of :func:`core_step` does, for every active robot i (``numba.prange`` over robots),
what the readable per-robot path does in Python (``CaptureTask.step`` over ``CaptureMission``
and ``CaptureWorld``):

1. action -> torque: tau = clip(tau_b + residual_gain a, -L, L) (residual) or L a (torque), a
   clipped to [-1, 1] (residual: a = 0 outside the episode's phases ``M_RESIDUAL_PHASES``);
2. the world over the control period (``sim._world_kernel.world_period``);
3. the phase machine (``CaptureMission._advance_phase``) and the history the metrics need, kept
   as running sums (``CaptureMission.metrics``): max base attitude deviation, tracking error
   sums over the approach rows, control effort, and a ring of the last second of strain energy;
4. the episode end (``CaptureTask.step``: mission finished, time limit, divergence) and the next
   baseline torque of the new phase (``control._laws_kernel``);
5. the reward inputs (``rewards.INPUTS``) and the raw observation (``CaptureTask.raw_observation``).

Only the scaling and noise of the observation, the reward's weighted sum and the info dicts
stay in Python (``envs.batched``), vectorised over the robots. The per-robot state lives in
arrays with a leading robot axis; the scalars of the world in ``ws`` (``W_*`` of the world
kernel), those of the mission in ``ms`` (``M_*`` below), shared settings in ``settings``
(``S_*``) and per-joint gains in ``gains`` (``G_*`` rows).
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from flexcapture_env.control import _laws_kernel as laws
from flexcapture_env.control import _wheel_kernel as wl
from flexcapture_env.control.capture import REACTIONLESS_CONDITION
from flexcapture_env.envs.rewards import (
    _ATT,
    _CAPTURED,
    _EFFORT,
    _FAILED,
    _PEAK,
    _POS,
    _PROGRESS,
    _RATE,
    _SPEED,
    _STEP_F,
    _STRAIN,
    _SUCCEEDED,
)
from flexcapture_env.model._kernel import AVFWorkspace, dynamics, elastic
from flexcapture_env.model.parameters import (
    F_GEOMETRIC,
    F_PAYLOAD_INERTIA,
    F_PAYLOAD_MASS,
    F_PAYLOAD_OFFSET_X,
    F_PAYLOAD_OFFSET_Y,
    I_N_DOF,
)
from flexcapture_env.planning._reference_kernel import (
    cartesian_reference,
    hold_reference,
    joint_reference,
    matched_reference,
)
from flexcapture_env.planning.handle_matching import N_MATCH
from flexcapture_env.planning.standoff import N_HOLD
from flexcapture_env.sim import _world_kernel as wk
from flexcapture_env.sim.stepper import NEWTON_MAX_ITER, NEWTON_TOL
from flexcapture_env.standoff_mission import (
    DETUMBLE_TIME_LIMIT_S,
    REST_BASE_RATE_RAD_S,
    REST_HOLD_S,
    REST_JOINT_RATE_RAD_S,
    REST_STRAIN_ENERGY_J,
)

# ---- phases (``mission.Phase``)
P_OBSERVE, P_APPROACH, P_CAPTURE, P_STABILISE, P_DONE, P_FAILED = range(6)

# ---- the mission's scalars per robot
(M_PHASE, M_PLAN_T, M_TIME_LIMIT, M_CAP_X, M_CAP_Y, M_CART_X0, M_CART_Y0, M_CART_DX, M_CART_DY, M_Q0_X, M_Q0_Y,
 M_Q0_TH, M_D0, M_D_PREV, M_WAS_GRASPED, M_PREV_PEAK, M_TRUNCATED, M_ENDED, M_MAX_ATT, M_TRACK_SQ, M_TRACK_N,
 M_EFFORT, M_RING_HEAD, M_RING_N, M_LAST_T, M_LAST_QX, M_LAST_QY, M_STRAIN, M_HAND_X, M_HAND_Y, M_HAND_VX,
 M_HAND_VY, M_HAND_ANGLE, M_STATUS, M_TTH0, M_HAND_W, M_MATCH_ON, M_ARRIVAL, M_RESIDUAL_PHASES) = range(39)
#: the moving handle's match (``planning.handle_matching.HandleMatch.packed``, its start first) from here
M_MATCH = 39
#: the standoff plan's hold reference (``planning.standoff.HoldReference.packed``) from here, and its flag
M_HOLD = M_MATCH + N_MATCH
(M_HOLD_ON, M_CHASE_ON, M_THETA_REF, M_CHASE_KP, M_CHASE_KD, M_ATT_BEFORE, M_CONDITIONING,
 # phase 5 with the reaction wheel (``standoff_mission.StandoffMission``)
 M_DETUMBLE_ON, M_WHEEL_TAU, M_WHEEL_HOLD, M_STACK_I, M_REST_SINCE, M_TIME_TO_REST, M_PEAK_WHEEL, M_PEAK_DET_TAU,
 M_ATT_AFTER,
 # v1's approach by the reactionless hand impedance about the planned hand path (``StandoffMission.approach``)
 M_APPROACH_ON) = range(M_HOLD + N_HOLD, M_HOLD + N_HOLD + 17)
N_MISSION = M_HOLD + N_HOLD + 17
#: M_STATUS: how a divergence came about (the readable path's exception), 0 none
STATUS_NONE, STATUS_SINGULAR_BASE, STATUS_SINGULAR_TASK = 0, 1, 2

#: the base attitude's position in the base coordinates (x0, y0, theta0)
_ATTITUDE = 2

# ---- shared settings
(S_DT, S_PERIOD, S_N_STEPS, S_N_SUB, S_SWITCH_GAP, S_TIMEOUT, S_STABILISE_T, S_STABILISED_RATE, S_MASS_SCALE,
 S_CAP_INERTIA_X, S_CAP_INERTIA_Y, S_CAP_DAMPING_X, S_CAP_DAMPING_Y, S_CAP_STIFFNESS_X, S_CAP_STIFFNESS_Y,
 S_NULL_DAMPING, S_SINGULAR, S_IMPEDANCE, S_RESIDUAL, S_REACH_LIMIT, S_MOUNT_X, S_MOUNT_Y, S_VIBRATION_WINDOW,
 S_TIME_TOL, S_INTEGRATOR, S_TARGET_MOTION) = range(26)
#: the wheel law's settings row (``control.attitude.WheelSettings.packed``) from here
S_WHEEL = 26
N_SETTINGS = S_WHEEL + wl.N_WHEEL_SETTINGS

# ---- per-joint gains (rows)
G_KP, G_KD, G_STAB_KP, G_STAB_KD, G_VIBRATION, G_LIMIT, G_RESIDUAL = range(7)
N_GAINS = 7


@njit(cache=True)
def _hand(fpar, ipar, angle_row, q, qd, ms):
    """Hand pose and velocity of the world robot into ms[M_HAND_*]."""
    n = ipar[I_N_DOF]
    ee = dynamics(fpar, ipar, q, qd, 0)[4]
    vx = 0.0
    vy = 0.0
    w = 0.0
    for k in range(n):
        vx += ee[3 + k] * qd[k]
        vy += ee[3 + n + k] * qd[k]
        w += angle_row[k] * qd[k]
    ms[M_HAND_W] = w
    ms[M_HAND_X] = ee[0]
    ms[M_HAND_Y] = ee[1]
    ms[M_HAND_ANGLE] = ee[2]
    ms[M_HAND_VX] = vx
    ms[M_HAND_VY] = vy


@njit(cache=True)
def baseline_torque(model_fpar, ipar, angle_row, q, qd, joints, base, flex, ms, ws, theta_hold, breaks,
                    coefficients, gains, settings, tau):
    """``CaptureMission.baseline_torque`` for the current phase into ``tau``; the law's status."""
    nj = joints.shape[0]
    phase = int(ms[M_PHASE])
    t = ws[wk.W_T]
    T = ms[M_PLAN_T]
    ms[M_WHEEL_TAU] = 0.0
    limit = gains[G_LIMIT]
    approach_impedance = phase == P_APPROACH and ms[M_APPROACH_ON] != 0.0
    tracking = (phase == P_APPROACH and not approach_impedance) or (phase == P_CAPTURE and settings[S_IMPEDANCE] == 0.0)
    if tracking:
        th = np.empty(nj)
        v = np.empty(nj)
        a = np.empty(nj)
        joint_reference(t, T, breaks, coefficients, th, v, a)
        return laws.tracking_torque(model_fpar, ipar, q, qd, joints, base, flex, th, v, a, gains[G_KP], gains[G_KD],
                                    limit, tau)
    if phase == P_CAPTURE or approach_impedance:
        x = np.empty(2)
        xv = np.empty(2)
        xa = np.empty(2)
        capture = phase == P_CAPTURE
        if capture and ms[M_MATCH_ON] != 0.0 and t >= ms[M_MATCH]:
            matched_reference(t, ms[M_MATCH:M_MATCH + N_MATCH], x, xv, xa)
        elif capture and ms[M_HOLD_ON] != 0.0:
            hold_reference(t, ms[M_HOLD:M_HOLD + N_HOLD], x, xv, xa)
        else:  # the planned hand path (``CapturePlan.cartesian_reference``): v0's capture, v1's approach
            start = np.array([ms[M_CART_X0], ms[M_CART_Y0]])
            disp = np.array([ms[M_CART_DX], ms[M_CART_DY]])
            cartesian_reference(t, T, start, disp, x, xv, xa)
        force = np.array([ws[wk.W_FX], ws[wk.W_FY]])
        inertia = np.array([settings[S_CAP_INERTIA_X], settings[S_CAP_INERTIA_Y]])
        damping = np.array([settings[S_CAP_DAMPING_X], settings[S_CAP_DAMPING_Y]])
        stiffness = np.array([settings[S_CAP_STIFFNESS_X], settings[S_CAP_STIFFNESS_Y]])
        if ms[M_CHASE_ON] != 0.0:
            conditioning = ms[M_CONDITIONING:M_CONDITIONING + 1]
            unlimited = np.full(nj, np.inf)
            wanted = np.empty(nj)
            status = laws.reactionless_impedance_torque(model_fpar, ipar, angle_row, q, qd, joints, base, flex, x,
                                                        xv, xa, force, inertia, damping, stiffness,
                                                        settings[S_NULL_DAMPING], settings[S_SINGULAR], _ATTITUDE,
                                                        ms[M_THETA_REF], ms[M_CHASE_KP], ms[M_CHASE_KD],
                                                        REACTIONLESS_CONDITION, unlimited, wanted, conditioning)
            if status != laws.OK:
                return status
            saturated = False
            for j in range(nj):
                saturated = saturated or abs(wanted[j]) >= limit[j]
            if not saturated:
                tau[:] = wanted
                return status
            # ``StandoffMission.baseline_torque``: a saturated reactionless torque is scaled back
            # towards v0's law as far as the limits need
            within = np.empty(nj)
            status = laws.impedance_torque(model_fpar, ipar, angle_row, q, qd, joints, base, flex, x, xv, xa, force,
                                           inertia, damping, stiffness, settings[S_NULL_DAMPING],
                                           settings[S_SINGULAR], unlimited, within)
            if status == laws.OK:
                laws.saturation_blend(within, wanted, limit, tau)
            return status
        return laws.impedance_torque(model_fpar, ipar, angle_row, q, qd, joints, base, flex, x, xv, xa, force,
                                     inertia, damping, stiffness, settings[S_NULL_DAMPING], settings[S_SINGULAR],
                                     limit, tau)
    if phase == P_STABILISE:
        if ms[M_DETUMBLE_ON] != 0.0:
            ms[M_WHEEL_TAU] = wl.wheel_torque(q[2] - ms[M_WHEEL_HOLD], qd[2], ws[wk.W_WHEEL_H], ms[M_STACK_I],
                                              settings[S_WHEEL:S_WHEEL + wl.N_WHEEL_SETTINGS])
        return laws.stabilise_torque(model_fpar, ipar, q, qd, joints, base, flex, theta_hold, gains[G_STAB_KP],
                                     gains[G_STAB_KD], gains[G_VIBRATION], limit, tau)
    tau[:] = 0.0
    return laws.OK


@njit(cache=True)
def locked_inertia(M):
    """``standoff_mission.locked_inertia_kgm2``: the locked robot's inertia about its centre of mass [kg m^2]."""
    m00, m01, m02 = M[0, 0], M[0, 1], M[0, 2]
    m10, m11, m12 = M[1, 0], M[1, 1], M[1, 2]
    m20, m21, m22 = M[2, 0], M[2, 1], M[2, 2]
    det = m00 * m11 - m01 * m10
    return m22 - (m20 * (m11 * m02 - m01 * m12) + m21 * (m00 * m12 - m10 * m02)) / det


@njit(cache=True)
def _detumble_phase(plant_fpar, ipar, q, qd, joints, ms, ws):
    """``StandoffMission._advance_phase`` in phase 5 with the wheel: the peaks, the rest held, the limit."""
    ms[M_PEAK_WHEEL] = max(ms[M_PEAK_WHEEL], abs(ws[wk.W_WHEEL_H]))
    ms[M_ATT_AFTER] = max(ms[M_ATT_AFTER], abs(q[2] - ms[M_WHEEL_HOLD]))
    rate = 0.0
    for a in range(joints.shape[0]):
        rate = max(rate, abs(qd[joints[a]]))
    t = ws[wk.W_T]
    still = abs(qd[2]) <= REST_BASE_RATE_RAD_S and rate <= REST_JOINT_RATE_RAD_S
    if still:
        n = ipar[I_N_DOF]
        strain = elastic(plant_fpar, ipar, q, np.zeros(n), np.zeros((1, 1)), False, plant_fpar[F_GEOMETRIC] != 0.0)
        still = strain <= REST_STRAIN_ENERGY_J
    if not still:
        ms[M_REST_SINCE] = np.nan
    elif math.isnan(ms[M_REST_SINCE]):
        ms[M_REST_SINCE] = t
    if not math.isnan(ms[M_REST_SINCE]) and t >= ms[M_REST_SINCE] + REST_HOLD_S - 1e-9:
        ms[M_TIME_TO_REST] = ms[M_REST_SINCE] - ws[wk.W_CAPTURE_T]
        ms[M_PHASE] = P_DONE
    elif t >= ws[wk.W_CAPTURE_T] + DETUMBLE_TIME_LIMIT_S - 1e-9:
        ms[M_PHASE] = P_FAILED
        wk._fail(ws, wk.FAIL_NOT_STABILISED, rate, t)


@njit(cache=True)
def _advance_phase(plant_fpar, model_fpar, ipar, q, qd, joints, ms, ws, theta_hold, settings):
    """``CaptureMission._advance_phase`` (the held model of phase 5 gets the grasped payload)."""
    if ws[wk.W_FAILURE] != wk.FAIL_NONE:
        ms[M_PHASE] = P_FAILED
        return
    t = ws[wk.W_T]
    if ms[M_PHASE] == P_APPROACH:
        if ws[wk.W_GAP] <= settings[S_SWITCH_GAP] or t >= ms[M_PLAN_T]:  # a match starts at the plan's end
            ms[M_PHASE] = P_CAPTURE
    if ms[M_PHASE] == P_CAPTURE:
        if ws[wk.W_GRASPED] != 0.0:
            scale = settings[S_MASS_SCALE]
            model_fpar[F_PAYLOAD_MASS] = plant_fpar[F_PAYLOAD_MASS] * scale
            model_fpar[F_PAYLOAD_INERTIA] = plant_fpar[F_PAYLOAD_INERTIA] * scale
            model_fpar[F_PAYLOAD_OFFSET_X] = plant_fpar[F_PAYLOAD_OFFSET_X]
            model_fpar[F_PAYLOAD_OFFSET_Y] = plant_fpar[F_PAYLOAD_OFFSET_Y]
            for a in range(joints.shape[0]):
                theta_hold[a] = q[joints[a]]
            ms[M_PHASE] = P_STABILISE
            if ms[M_DETUMBLE_ON] != 0.0:
                ms[M_WHEEL_HOLD] = q[2]
                ms[M_STACK_I] = locked_inertia(dynamics(model_fpar, ipar, q, qd, 1)[0])
        elif t > ms[M_ARRIVAL] + settings[S_TIMEOUT]:
            ms[M_PHASE] = P_FAILED
            wk._fail(ws, wk.FAIL_TIMEOUT, 0.0, t)
    elif ms[M_PHASE] == P_STABILISE and ms[M_DETUMBLE_ON] != 0.0:
        _detumble_phase(plant_fpar, ipar, q, qd, joints, ms, ws)
    elif ms[M_PHASE] == P_STABILISE and t >= ws[wk.W_CAPTURE_T] + settings[S_STABILISE_T] - 1e-9:
        rate = 0.0
        for a in range(joints.shape[0]):
            rate = max(rate, abs(qd[joints[a]]))
        if rate <= settings[S_STABILISED_RATE]:
            ms[M_PHASE] = P_DONE
        else:
            ms[M_PHASE] = P_FAILED
            wk._fail(ws, wk.FAIL_NOT_STABILISED, rate, t)


@njit(cache=True)
def _record(plant_fpar, ipar, q, tau, ms, ws, ring, settings):
    """``CaptureMission._record`` as running sums (the metrics' history)."""
    t = ws[wk.W_T]
    ms[M_LAST_T] = t
    ms[M_LAST_QX] = q[0]
    ms[M_LAST_QY] = q[1]
    ms[M_MAX_ATT] = max(ms[M_MAX_ATT], abs(q[2] - ms[M_Q0_TH]))
    if ms[M_PHASE] < P_STABILISE:  # before the grasp
        ms[M_ATT_BEFORE] = max(ms[M_ATT_BEFORE], abs(q[2] - ms[M_Q0_TH]))
    if ms[M_PHASE] <= P_APPROACH:
        x = np.empty(2)
        xv = np.empty(2)
        xa = np.empty(2)
        start = np.array([ms[M_CART_X0], ms[M_CART_Y0]])
        disp = np.array([ms[M_CART_DX], ms[M_CART_DY]])
        cartesian_reference(min(t, ms[M_PLAN_T]), ms[M_PLAN_T], start, disp, x, xv, xa)
        ex = ms[M_HAND_X] - x[0]
        ey = ms[M_HAND_Y] - x[1]
        ms[M_TRACK_SQ] += ex * ex + ey * ey
        ms[M_TRACK_N] += 1.0
    acc = 0.0
    for a in range(tau.shape[0]):
        acc += tau[a] * tau[a]
    ms[M_EFFORT] += acc
    n = ipar[I_N_DOF]
    energy = elastic(plant_fpar, ipar, q, np.zeros(n), np.zeros((1, 1)), False, plant_fpar[F_GEOMETRIC] != 0.0)
    ms[M_STRAIN] = energy
    head = int(ms[M_RING_HEAD])
    ring[head, 0] = t
    ring[head, 1] = energy
    ms[M_RING_HEAD] = (head + 1) % ring.shape[0]
    ms[M_RING_N] = min(ms[M_RING_N] + 1.0, ring.shape[0])


@njit(cache=True)
def _raw_observation(q, qd, joints, tip_v, inv_length, ms, ws, tgt, tau_b, target_motion, out):
    """``CaptureTask.raw_observation`` into ``out`` (the layout of ``observation.entry_sizes``)."""
    nj = joints.shape[0]
    out[0] = q[0] - ms[M_Q0_X]
    out[1] = q[1] - ms[M_Q0_Y]
    out[2] = q[2] - ms[M_Q0_TH]
    out[3] = qd[0]
    out[4] = qd[1]
    out[5] = qd[2]
    k = 6
    for a in range(nj):
        out[k + a] = q[joints[a]]
        out[k + nj + a] = qd[joints[a]]
        out[k + 2 * nj + a] = q[tip_v[a]] * inv_length[a]
        out[k + 3 * nj + a] = qd[tip_v[a]] * inv_length[a]
    k += 4 * nj
    hx, hy = ms[M_HAND_X], ms[M_HAND_Y]
    out[k] = hx - ms[M_CAP_X]
    out[k + 1] = hy - ms[M_CAP_Y]
    out[k + 2] = ms[M_HAND_VX]
    out[k + 3] = ms[M_HAND_VY]
    if ws[wk.W_GRASPED] == 0.0:
        px, py, pth = ws[wk.W_TX], ws[wk.W_TY], ws[wk.W_TTH]
    else:  # where the hand holds it (``CaptureWorld.target_pose``)
        ca, sa = math.cos(ms[M_HAND_ANGLE]), math.sin(ms[M_HAND_ANGLE])
        px = hx + ca * ws[wk.W_OFFSET_X] - sa * ws[wk.W_OFFSET_Y]
        py = hy + sa * ws[wk.W_OFFSET_X] + ca * ws[wk.W_OFFSET_Y]
        pth = ms[M_HAND_ANGLE] + ws[wk.W_REL_ANGLE]
    c, s = math.cos(pth), math.sin(pth)
    ox, oy = tgt[wk.ck.TGT_OFFSET_X], tgt[wk.ck.TGT_OFFSET_Y]
    out[k + 4] = px + c * ox - s * oy - hx
    out[k + 5] = py + s * ox + c * oy - hy
    out[k + 6] = ws[wk.W_FX]
    out[k + 7] = ws[wk.W_FY]
    out[k + 8] = ws[wk.W_GRASPED]
    phase = int(ms[M_PHASE])
    for b in range(3):
        out[k + 9 + b] = 0.0
    if P_APPROACH <= phase <= P_STABILISE and ms[M_ENDED] == 0.0:
        out[k + 9 + phase - P_APPROACH] = 1.0
    limit = ms[M_TIME_LIMIT]
    out[k + 12] = max(0.0, (limit - ws[wk.W_T]) / limit)
    for a in range(nj):
        out[k + 13 + a] = tau_b[a]
    if target_motion:  # ``CaptureTask._target_motion``
        k += 13 + nj
        out[k] = pth - ms[M_TTH0]
        if ws[wk.W_GRASPED] == 0.0:
            hvx, hvy = wk._handle_velocity(ws, px + (c * ox - s * oy), py + (s * ox + c * oy))
            out[k + 1] = hvx
            out[k + 2] = hvy
            out[k + 3] = ws[wk.W_TW]
        else:
            rx = px + c * ox - s * oy - hx
            ry = py + s * ox + c * oy - hy
            w = ms[M_HAND_W]
            out[k + 1] = ms[M_HAND_VX] - w * ry
            out[k + 2] = ms[M_HAND_VY] + w * rx
            out[k + 3] = w


@njit(cache=True)
def robot_period(action, plant_fpar, model_fpar, ipar, D, free, angle_row, joints, base, flex, tip_v, inv_length,
                 q, qd, p, tgt, con, cap, ws, ms, tau_b, tau_applied, theta_hold, breaks, coefficients, ring, gains,
                 settings, forces, contact, work, reward_row, raw):
    """One control period of one robot (module docstring, steps 1-5)."""
    nj = joints.shape[0]
    limit = gains[G_LIMIT]
    residual = settings[S_RESIDUAL] != 0.0
    # the residual acts in the phases of the episode's bit mask (bit p: phase p;
    # ``CaptureTask.residual_phases``), else a = 0
    acting = not residual or ((int(ms[M_RESIDUAL_PHASES]) >> int(ms[M_PHASE])) & 1) == 1
    a = np.empty(nj)
    effort = 0.0
    for j in range(nj):
        a[j] = min(max(action[j], -1.0), 1.0) if acting else 0.0
        if residual:
            tau_applied[j] = min(max(tau_b[j] + gains[G_RESIDUAL, j] * a[j], -limit[j]), limit[j])
            effort += a[j] * a[j]
        else:
            tau_applied[j] = limit[j] * a[j]
            r = tau_applied[j] / limit[j]
            effort += r * r
    if ms[M_PHASE] == P_STABILISE:
        for j in range(nj):
            ms[M_PEAK_DET_TAU] = max(ms[M_PEAK_DET_TAU], abs(tau_applied[j]))
    wk.world_period(plant_fpar, ipar, D, free, angle_row, settings[S_MOUNT_X:S_MOUNT_Y + 1], settings[S_REACH_LIMIT],
                    q, qd, p, tau_applied, joints, settings[S_DT], int(settings[S_N_STEPS]), int(settings[S_N_SUB]),
                    con, tgt, cap, ws, forces, contact, NEWTON_TOL, NEWTON_MAX_ITER, work, int(settings[S_INTEGRATOR]),
                    ms[M_WHEEL_TAU])
    diverged = ws[wk.W_FAILURE] == wk.FAIL_DIVERGED
    _hand(plant_fpar, ipar, angle_row, q, qd, ms)
    if not diverged:  # the readable path raises out of the world: no phase update, no history row
        _advance_phase(plant_fpar, model_fpar, ipar, q, qd, joints, ms, ws, theta_hold, settings)
        _record(plant_fpar, ipar, q, tau_applied, ms, ws, ring, settings)
    else:
        ms[M_STRAIN] = elastic(plant_fpar, ipar, q, np.zeros(ipar[I_N_DOF]), np.zeros((1, 1)), False,
                               plant_fpar[F_GEOMETRIC] != 0.0)
    finished = ms[M_PHASE] == P_DONE or ms[M_PHASE] == P_FAILED
    if not diverged and not finished and ws[wk.W_T] >= ms[M_TIME_LIMIT] - settings[S_TIME_TOL]:
        ms[M_TRUNCATED] = 1.0
    ended = diverged or finished or ms[M_TRUNCATED] != 0.0
    if not ended:
        status = baseline_torque(model_fpar, ipar, angle_row, q, qd, joints, base, flex, ms, ws, theta_hold, breaks,
                                 coefficients, gains, settings, tau_b)
        if status != laws.OK:
            ms[M_STATUS] = status
            wk._fail(ws, wk.FAIL_DIVERGED, 0.0, ws[wk.W_T])
            ended = True
    if ended:
        tau_b[:] = 0.0
        ms[M_ENDED] = 1.0
    # reward inputs (``CaptureTask._reward_inputs``)
    grasped = ws[wk.W_GRASPED] != 0.0
    if ms[M_WAS_GRASPED] == 0.0:
        d = math.hypot(ms[M_HAND_X] - ms[M_CAP_X], ms[M_HAND_Y] - ms[M_CAP_Y])
        reward_row[_PROGRESS] = (ms[M_D_PREV] - d) / ms[M_D0]
        ms[M_D_PREV] = d
    else:
        reward_row[_PROGRESS] = 0.0
    reward_row[_ATT] = abs(q[2] - ms[M_Q0_TH])
    reward_row[_POS] = math.hypot(q[0] - ms[M_Q0_X], q[1] - ms[M_Q0_Y])
    reward_row[_SPEED] = math.hypot(qd[0], qd[1])
    reward_row[_RATE] = abs(qd[2])
    reward_row[_PEAK] = ws[wk.W_PEAK] - ms[M_PREV_PEAK]
    ms[M_PREV_PEAK] = ws[wk.W_PEAK]
    reward_row[_STEP_F] = ws[wk.W_STEP_FORCE]
    reward_row[_STRAIN] = ms[M_STRAIN]
    reward_row[_EFFORT] = effort / nj
    reward_row[_CAPTURED] = 1.0 if grasped and ms[M_WAS_GRASPED] == 0.0 else 0.0
    ms[M_WAS_GRASPED] = 1.0 if grasped else 0.0
    reward_row[_SUCCEEDED] = 1.0 if ms[M_PHASE] == P_DONE else 0.0
    reward_row[_FAILED] = 1.0 if ws[wk.W_FAILURE] != wk.FAIL_NONE else 0.0
    _raw_observation(q, qd, joints, tip_v, inv_length, ms, ws, tgt, tau_b, settings[S_TARGET_MOTION] != 0.0, raw)


@njit(cache=True)
def _robot(i, actions, plant_fpar, model_fpar, ipar, D, free, angle_row, joints, base, flex, tip_v, inv_length, q, qd,
           p, tgt, con, cap, ws, ms, tau_b, last_tau_b, tau_applied, theta_hold, breaks, coefficients, ring, gains,
           settings, forces, contact, jac, piv, acc, reward_inputs, raw):
    """Robot i of the batch (row i of every per-robot array) by one control period; ``last_tau_b``
    keeps the baseline torque the period applied (``tau_b`` becomes the next one)."""
    last_tau_b[i, :] = tau_b[i]
    robot_period(actions[i], plant_fpar[i], model_fpar[i], ipar, D[i], free, angle_row, joints, base, flex, tip_v,
                 inv_length, q[i], qd[i], p[i], tgt[i], con, cap, ws[i], ms[i], tau_b[i], tau_applied[i],
                 theta_hold[i], breaks[i], coefficients[i], ring[i], gains, settings, forces[i], contact[i],
                 AVFWorkspace(jac[i], piv[i], acc[i]), reward_inputs[i], raw[i])


#: ``core_step``'s status: an active robot has no running episode (never reset, or ended: M_ENDED
#: is 1 from the allocation on); nothing was stepped
NOT_RUNNING = -1


@njit(cache=True)
def _not_running(active, ms):
    for i in range(active.shape[0]):
        if active[i] and ms[i, M_ENDED] != 0.0:
            return True
    return False


# The serial and the threaded loop are two functions on purpose: numba keys its on-disk cache on
# the Python function (module, name, line), not on the ``parallel`` flag, so two dispatchers of one
# function share one cache entry and whichever compiled first is what both load - the threaded
# core then ran serially from the cache (measured: CPU time / wall time 1.00 instead of 1.9).
# ``tests/test_compile.py`` checks that no two cached kernels share a cache index.
@njit(cache=True, parallel=True)
def core_step_parallel(actions, active, plant_fpar, model_fpar, ipar, D, free, angle_row, joints, base, flex, tip_v,
                       inv_length, q, qd, p, tgt, con, cap, ws, ms, tau_b, last_tau_b, tau_applied, theta_hold,
                       breaks, coefficients, ring, gains, settings, forces, contact, jac, piv, acc, reward_inputs,
                       raw):
    """Advance every robot with ``active[i]`` by one control period (module docstring), the robots
    over numba's threads; the leading axis of every per-robot array is the robot. Returns 0, or
    ``NOT_RUNNING`` (nothing stepped) when an active robot has no running episode."""
    if _not_running(active, ms):
        return NOT_RUNNING
    for i in prange(actions.shape[0]):
        if active[i]:
            _robot(i, actions, plant_fpar, model_fpar, ipar, D, free, angle_row, joints, base, flex, tip_v,
                   inv_length, q, qd, p, tgt, con, cap, ws, ms, tau_b, last_tau_b, tau_applied, theta_hold, breaks,
                   coefficients, ring, gains, settings, forces, contact, jac, piv, acc, reward_inputs, raw)
    return 0


@njit(cache=True)
def core_step_serial(actions, active, plant_fpar, model_fpar, ipar, D, free, angle_row, joints, base, flex, tip_v,
                     inv_length, q, qd, p, tgt, con, cap, ws, ms, tau_b, last_tau_b, tau_applied, theta_hold,
                     breaks, coefficients, ring, gains, settings, forces, contact, jac, piv, acc, reward_inputs, raw):
    """``core_step_parallel`` one robot after the other in the calling thread (no thread team to
    wake: the single env and small batches)."""
    if _not_running(active, ms):
        return NOT_RUNNING
    for i in range(actions.shape[0]):
        if active[i]:
            _robot(i, actions, plant_fpar, model_fpar, ipar, D, free, angle_row, joints, base, flex, tip_v,
                   inv_length, q, qd, p, tgt, con, cap, ws, ms, tau_b, last_tau_b, tau_applied, theta_hold, breaks,
                   coefficients, ring, gains, settings, forces, contact, jac, piv, acc, reward_inputs, raw)
    return 0


#: fewer robots than this step serially (a thread team's wake-up costs more than it saves)
PARALLEL_MIN_ROBOTS = 8


def core_step(actions, active, *arrays):
    """``core_step_serial`` for few robots, ``core_step_parallel`` (numba's threads) for many."""
    step = core_step_parallel if actions.shape[0] >= PARALLEL_MIN_ROBOTS else core_step_serial
    return step(actions, active, *arrays)


@njit(cache=True)
def start_episode(plant_fpar, model_fpar, ipar, angle_row, joints, base, flex, tip_v, inv_length, q, qd, tgt, ws, ms,
                  tau_b, theta_hold, breaks, coefficients, ring, gains, settings, raw):
    """The start of an episode (``CaptureMission.__init__``'s first history row, the first
    baseline torque of ``CaptureTask.reset``) and its raw observation; the law's status."""
    _hand(plant_fpar, ipar, angle_row, q, qd, ms)
    _record(plant_fpar, ipar, q, np.zeros(joints.shape[0]), ms, ws, ring, settings)
    status = baseline_torque(model_fpar, ipar, angle_row, q, qd, joints, base, flex, ms, ws, theta_hold, breaks,
                             coefficients, gains, settings, tau_b)
    _raw_observation(q, qd, joints, tip_v, inv_length, ms, ws, tgt, tau_b, settings[S_TARGET_MOTION] != 0.0, raw)
    return status
