"""The hand reference that matches a moving handle at the grasp (the capture law of a tumbling target).

The approach plan is rest-to-rest: it ends where the handle will be at its arrival time T, at
rest. A handle moving at v_h then strikes the hand at v_h and bounces off whenever v_h exceeds
the grasp's relative-speed limit (``capture.max_relative_speed_m_s``, 0.01 m/s; a handle 0.3 m
from the centre of a target spinning at 20 deg/s moves at 0.105 m/s). For a moving target the
capture controller (phase 4, the hand impedance of eq. 17) therefore takes over at
t_s = max(T - lead, 0) and follows

    x_d(t) = h(t) + r(t),

h the handle of the coasting target as phase 1 estimated it (``TargetBody.handle_motion_at``:
centre c0 + v t, angle theta0 + omega t, h = c + R(theta) o, h' = v + omega E (h - c),
h'' = -omega^2 (h - c)), and r the
hand's position relative to the handle, a cubic Hermite over [t_s, t_s + tau], tau = K (T - t_s):

    r(t_s) = x_plan(t_s) - h(t_s),      r'(t_s) = v_plan(t_s) - h'(t_s)   (continuous with the plan),
    r(t_s + tau) = r_f = x_aim - h(T),  r'(t_s + tau) = 0,                r = r_f afterwards,

x_aim the plan's end (the capture point, ``contact_overlap_m`` into the handle). Relative to the
handle the hand so starts at the handle's sweep speed and comes to rest on the plan's own aim
offset; after that it moves with the handle. With K = 3 and r_f - r(t_s) ~ r'(t_s) (T - t_s) (the
hand nearly at rest near the aim, the handle sweeping towards it) the Hermite is
r_f - (r_f - r(t_s)) (1 - u)^3: the relative speed falls as (1 - u)^2, so the gripper meets the
handle surface, ``contact_overlap_m`` short of r_f, at (overlap / |r_f - r(t_s)|)^(2/3) of the
initial relative speed - a few cm/s, like the static approach's last centimetres - instead of the
handle's full speed. Defaults ``mission.match_lead_s`` = 2 s and ``match_settle_factor`` = 3,
measured on ``FlexCaptureTumbling-v0`` (20 seeds per rate): with them 20 of 20 captures at 2, 5,
10, 15, 20 and 30 deg/s, against 10 of 20 at 20 deg/s with a lead of 1 s (the relative approach
then still fast at contact), and 10 % of 40 at 20 deg/s without matching. The hand so arrives at
the handle at t_s + tau (:attr:`HandleMatch.end_s`), up to (K - 1) lead = 4 s after the plan's
arrival T (:func:`overrun_bound_s`): a matched mission's capture timeout counts from there
(``CaptureMission.arrival_s``). Counted from T, it cut the relative approach of every handle
faster than ~45 deg/s short (the handle starting up to half a metre round its circle: no contact
at all at 48 deg/s and above). The Cartesian impedance that follows the handle is not
reactionless: the base turns by up to ~0.15 rad during the chase of a fast handle.

:class:`HandleMatch` is the readable law (scalar math, the order of the compiled twin
``planning._reference_kernel.matched_reference``; ``tests/test_planning.py`` holds them equal).
Only a handle faster at the arrival than the grasp's relative-speed limit is matched
(:func:`needs_match`); a slower one (a drift of mm/s, a slow spin) and a target at rest are met
by the rest-to-rest approach, the paper's mission unchanged.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from flexcapture_env.model.target import TargetBody

#: the packed parameters (``HandleMatch.packed``; ``_reference_kernel.matched_reference`` reads them)
MATCH_FIELDS = ("start_s", "duration_s", "r0_x", "r0_y", "v0_x", "v0_y", "rf_x", "rf_y",
                "centre_x", "centre_y", "angle", "velocity_x", "velocity_y", "spin", "offset_x", "offset_y")
N_MATCH = len(MATCH_FIELDS)


def needs_match(aimed: TargetBody, arrival_s: float, max_relative_speed_m_s: float) -> bool:
    """Whether the handle of ``aimed`` will move faster at the planned arrival [s] than the grasp
    closes at (``capture.max_relative_speed_m_s``): only then does a hand at rest miss it. A slower
    handle (a drift of mm/s, a slow spin) is met at rest, like a target at rest."""
    _, velocity, _ = aimed.handle_motion_at(arrival_s)
    return math.hypot(*velocity) > max_relative_speed_m_s


def overrun_bound_s(lead_s: float, settle_factor: float) -> float:
    """How long after the plan's arrival T a match's relative approach can end, at most [s]:
    tau - (T - t_s) = (K - 1)(T - t_s) with T - t_s <= ``lead_s`` (``mission.match_lead_s``),
    K = ``settle_factor`` (``mission.match_settle_factor``); 0 when K <= 1."""
    return max(settle_factor - 1.0, 0.0) * lead_s


@dataclass(frozen=True)
class HandleMatch:
    """The matched hand reference of one mission (module docstring); times from the mission start [s].

    ``target`` is a copy of the estimated target at the mission start (the world moves its own):
    its ``handle_motion_at`` is the predicted handle h.
    """

    start_s: float
    duration_s: float
    r0_x: float
    r0_y: float
    v0_x: float
    v0_y: float
    rf_x: float
    rf_y: float
    target: TargetBody = field(compare=False)

    @classmethod
    def for_plan(cls, plan, aimed: TargetBody, capture_point, lead_s: float, settle_factor: float) -> HandleMatch:
        """The match of ``plan`` (a ``CapturePlan``) onto the handle of ``aimed`` (the estimated
        ``TargetBody`` at the mission start), aiming at ``capture_point`` relative to the handle."""
        T = plan.duration_s
        ts = max(T - lead_s, 0.0)
        target = TargetBody(aimed.config, aimed.pose.astype(float), aimed.velocity.astype(float))
        p, v, _ = (np.asarray(z, dtype=float) for z in plan.cartesian_reference(ts))
        h, hv, _ = target.handle_motion_at(ts)
        hT = target.handle_motion_at(T)[0]
        return cls(ts, settle_factor * (T - ts), float(p[0] - h[0]), float(p[1] - h[1]), float(v[0] - hv[0]),
                   float(v[1] - hv[1]), float(capture_point[0] - hT[0]), float(capture_point[1] - hT[1]), target)

    @property
    def end_s(self) -> float:
        """When the relative approach ends, the hand at rest on the aim relative to the handle [s]."""
        return self.start_s + self.duration_s

    @property
    def packed(self) -> np.ndarray:
        """The parameters in ``MATCH_FIELDS`` order, for the compiled twin."""
        t = self.target
        return np.array([self.start_s, self.duration_s, self.r0_x, self.r0_y, self.v0_x, self.v0_y, self.rf_x,
                         self.rf_y, *t.pose, *t.velocity, *t.config.handle_offset_m], dtype=float)

    def relative(self, t: float):
        """(r, r', r'') of the hand relative to the handle at t >= start_s, each a pair of floats."""
        tau = self.duration_s
        u = (t - self.start_s) / tau
        if u >= 1.0:
            return (self.rf_x, self.rf_y), (0.0, 0.0), (0.0, 0.0)
        u2 = u * u
        u3 = u2 * u
        h00, h10, h01 = 2.0 * u3 - 3.0 * u2 + 1.0, u3 - 2.0 * u2 + u, -2.0 * u3 + 3.0 * u2
        d00, d10, d01 = (6.0 * u2 - 6.0 * u) / tau, 3.0 * u2 - 4.0 * u + 1.0, (-6.0 * u2 + 6.0 * u) / tau
        a00, a10, a01 = (12.0 * u - 6.0) / (tau * tau), (6.0 * u - 4.0) / tau, (-12.0 * u + 6.0) / (tau * tau)
        r = (h00 * self.r0_x + h10 * tau * self.v0_x + h01 * self.rf_x,
             h00 * self.r0_y + h10 * tau * self.v0_y + h01 * self.rf_y)
        rd = (d00 * self.r0_x + d10 * self.v0_x + d01 * self.rf_x, d00 * self.r0_y + d10 * self.v0_y + d01 * self.rf_y)
        rdd = (a00 * self.r0_x + a10 * self.v0_x + a01 * self.rf_x, a00 * self.r0_y + a10 * self.v0_y + a01 * self.rf_y)
        return r, rd, rdd

    def reference(self, plan):
        """``reference(t) -> (x_d, x_d_dot, x_d_ddot)`` [m, m/s, m/s^2]: the plan's hand path before
        start_s, the handle plus the relative Hermite from it on (module docstring)."""
        def evaluate(t):
            t = float(t)
            if t < self.start_s:
                return plan.cartesian_reference(t)
            h, hv, ha = self.target.handle_motion_at(t)
            r, rd, rdd = self.relative(t)
            return (np.array([h[0] + r[0], h[1] + r[1]]), np.array([hv[0] + rd[0], hv[1] + rd[1]]),
                    np.array([ha[0] + rdd[0], ha[1] + rdd[1]]))
        return evaluate
