"""Compiled (numba) evaluation of the planned references at one time, for the batched core.

The same formulas as the readable scalar paths of :mod:`flexcapture_env.planning.trig_spline`
(``cycloidal_scalar``, ``CartesianTrigSpline.evaluate`` and ``JointSpline.evaluate`` for one
float time), on arrays the batched core keeps per robot: the cycloidal timing
s(tau) = tau - sin(2 pi tau) / (2 pi) of the path parameter, the straight hand path
p0 + s (p1 - p0), the joint spline's cubic pieces in s (descending powers, scipy's
``CubicSpline.c`` layout), and the hand reference matched to a moving handle
(``handle_matching.HandleMatch``). ``tests/test_batched_core.py`` holds each equal to its readable twin.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

TWO_PI = 2.0 * math.pi


@njit(cache=True)
def cycloidal(tau):
    """(s, ds/dtau, d^2 s/dtau^2) of the cycloidal profile; rest outside (0, 1)."""
    tc = min(max(tau, 0.0), 1.0)
    angle = TWO_PI * tc
    s = tc - math.sin(angle) / TWO_PI
    if 0.0 < tau < 1.0:
        return s, 1.0 - math.cos(angle), TWO_PI * math.sin(angle)
    return s, 0.0, 0.0


@njit(cache=True)
def cartesian_reference(t, duration_s, start_xy, displacement, p, v, a):
    """Hand reference (p [m], v [m/s], a [m/s^2]) of the straight path at time t [s] into p, v, a (2,)."""
    s, ds, dds = cycloidal(t / duration_s)
    sd = ds / duration_s
    sdd = dds / duration_s**2
    for k in range(2):
        p[k] = start_xy[k] + s * displacement[k]
        v[k] = sd * displacement[k]
        a[k] = sdd * displacement[k]


@njit(cache=True)
def matched_reference(t, match, p, v, a):
    """``handle_matching.HandleMatch.reference`` at t >= its start (``match``: ``HandleMatch.packed``)
    into p, v, a (2,): the predicted handle plus the hand's relative Hermite, in the readable order."""
    ts, tau = match[0], match[1]
    th = match[10] + match[13] * t
    c = math.cos(th)
    s = math.sin(th)
    rx = c * match[14] - s * match[15]
    ry = s * match[14] + c * match[15]
    hx = match[8] + t * match[11] + rx
    hy = match[9] + t * match[12] + ry
    hvx = match[11] - match[13] * ry
    hvy = match[12] + match[13] * rx
    hax = -match[13] * match[13] * rx
    hay = -match[13] * match[13] * ry
    u = (t - ts) / tau
    if u >= 1.0:
        p[0] = hx + match[6]
        p[1] = hy + match[7]
        v[0] = hvx + 0.0
        v[1] = hvy + 0.0
        a[0] = hax + 0.0
        a[1] = hay + 0.0
        return
    u2 = u * u
    u3 = u2 * u
    h00 = 2.0 * u3 - 3.0 * u2 + 1.0
    h10 = u3 - 2.0 * u2 + u
    h01 = -2.0 * u3 + 3.0 * u2
    d00 = (6.0 * u2 - 6.0 * u) / tau
    d10 = 3.0 * u2 - 4.0 * u + 1.0
    d01 = (-6.0 * u2 + 6.0 * u) / tau
    a00 = (12.0 * u - 6.0) / (tau * tau)
    a10 = (6.0 * u - 4.0) / tau
    a01 = (-12.0 * u + 6.0) / (tau * tau)
    for k in range(2):
        r0 = match[2 + k]
        v0 = match[4 + k]
        rf = match[6 + k]
        r = h00 * r0 + h10 * tau * v0 + h01 * rf
        rd = d00 * r0 + d10 * v0 + d01 * rf
        rdd = a00 * r0 + a10 * v0 + a01 * rf
        if k == 0:
            p[0] = hx + r
            v[0] = hvx + rd
            a[0] = hax + rdd
        else:
            p[1] = hy + r
            v[1] = hvy + rd
            a[1] = hay + rdd


@njit(cache=True)
def joint_reference(t, duration_s, breaks, coefficients, th, v, a):
    """Joint reference (theta_d [rad], rate [rad/s], acceleration [rad/s^2]) at time t [s].

    :param breaks: the spline's knots in s (K,), 0 .. 1.
    :param coefficients: (K - 1, 4, n_joints) cubic coefficients in descending powers of s - s_i.
    """
    s, ds, dds = cycloidal(t / duration_s)
    sd = ds / duration_s
    sdd = dds / duration_s**2
    n_pieces = breaks.shape[0] - 1
    i = 0  # bisect_right(breaks, s) - 1, clipped to the pieces
    while i + 1 < n_pieces and breaks[i + 1] <= s:
        i += 1
    u = s - breaks[i]
    for j in range(th.shape[0]):
        c0 = coefficients[i, 0, j]
        c1 = coefficients[i, 1, j]
        c2 = coefficients[i, 2, j]
        c3 = coefficients[i, 3, j]
        d1 = (3.0 * c0 * u + 2.0 * c1) * u + c2
        th[j] = ((c0 * u + c1) * u + c2) * u + c3
        v[j] = d1 * sd
        a[j] = (6.0 * c0 * u + 2.0 * c1) * (sd * sd) + d1 * sdd


def spline_arrays(spline) -> tuple[np.ndarray, np.ndarray]:
    """(breaks (K,), coefficients (K - 1, 4, n_joints)) of a ``JointSpline`` for :func:`joint_reference`."""
    breaks = np.ascontiguousarray(spline._spline.x, dtype=float)
    coefficients = np.ascontiguousarray(np.transpose(np.asarray(spline._spline.c, dtype=float), (1, 0, 2)))
    return breaks, coefficients
