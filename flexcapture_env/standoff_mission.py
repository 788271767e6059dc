"""The tumbling task's baseline without shortcuts (``FlexCaptureTumbling-v1``): ``StandoffMission``.

``mission.CaptureMission`` (the v0 baseline) gives up - ``ValueError`` before the mission starts,
and the env redraws the target - where no straight matched approach keeps clear of a spinning
target within one turn, lets the base turn while the hand chases the handle, and ends 2 s after
the grasp with the stack still carrying the target's momentum. This mission keeps v0's phases,
planner and hand impedance and changes these things:

* **never give up** (``planning.standoff``): a handle faster than the grasp closes at is met from
  the *standoff circle* outside the body's swept disc - the approach line to a point of it, the hand
  round the circle to the meeting angle, a hold there until the stem comes round, then v0's match;
  a slower handle by v0's intercept, and where that finds no aim in reach, by the standoff too.
  There is always a plan for a target whose standoff circle the arm reaches; where none exists the
  mission starts ``FAILED`` with ``NO_PLAN`` (a reported failure, not a redraw).
* **re-planning**: the tracker keeps measuring the target (``OnlineTracker``); every
  ``REPLAN_CHECK_S`` the new estimate is compared with the plan's, and where it moves the predicted
  standoff at the meeting by more than ``REPLAN_BOUND_M``, or ``REPLAN_MAX_INTERVAL_S`` after the
  last re-plan, the hold reference, the meeting time and the match are re-planned on it (until the
  match starts). A re-plan reads the tracker and the plan only, never the simulated state, so the
  compiled core makes it at the same instants with the same numbers (``envs.batched``).
* **a reactionless hand from the start**: v0 tracks the planned joints by computed torque in the
  approach, so the base follows the plant's momentum, not the model's - the plan is reactionless
  for the controller's model, and the id's model error (tip masses +-5 %, link stiffness +-10 %)
  turned the base 0.35-0.57 mrad by the end of the approach at 0 deg/s (seeds 0..2). Here the hand
  follows the planned hand path by the capture impedance from t = 0 (``approach``), and in every
  phase before the grasp (approach, round, hold, match, and the intercept of a slow handle) the
  arm's redundancy holds the base attitude at its value at the start of the episode
  (``control.capture``, ``attitude_kp_1_s2``: the feedback the joint tracking lacks); the plan's
  joint path is the one this law follows (the reactionless IK holds the same hand path and
  attitude), so the planner's clearance checks stand. The same seeds: 0.001-0.002 mrad before the
  grasp. Where that torque saturates a joint (the fast match of a
  spin of 80 deg/s asks ~12 N m of joint 2, whose limit is 10), the hand comes first: that period's
  torque is scaled back from the reactionless one towards v0's law (the redundancy damping the
  self-motion) about the same reference, as far as the limits need (``control.capture.
  saturation_blend``: both laws meet the same hand command, so the blend meets it in full and the
  base row as far as the actuators allow). Clipping instead lost the handle at + 80 deg/s (2 of 20
  captured, the rest struck the body); v0's law in full for the period kept it, with the base
  turning 14.9 mrad before the grasp (median at + 80 deg/s, 40 seeds, the first v1) where this
  mission's turns it 6.1 (the blend, the 2 mm gap and the approach above together).
* **a gentler end of the match**: the co-rotating approach ends ``MATCH_GAP_M`` (2 mm) from the
  handle instead of v0's 1 mm, and creeps the last millimetre.

* **phase 5 brings the stack to rest** (a config with ``wheels:``): from the grasp the joints are
  held and their links damped as in v0 (``StabilizationController``) while the base's reaction
  wheel (``control.attitude.wheel_torque``) holds the base at its attitude at the grasp, scaled
  by the locked stack's inertia about its centre of mass at the grasp (:func:`locked_inertia_kgm2`);
  the mission is ``DONE`` once the base rate, every joint rate and the links' strain energy have
  stayed under ``REST_BASE_RATE_RAD_S``, ``REST_JOINT_RATE_RAD_S`` and ``REST_STRAIN_ENERGY_J``
  for ``REST_HOLD_S``, and ``FAILED`` (``not_stabilised``) ``DETUMBLE_TIME_LIMIT_S`` after the
  grasp otherwise. The stack's angular momentum goes into the wheel: rest needs it within the
  wheel's momentum limit (``control.attitude``). Metrics: ``time_to_rest_s`` (grasp to the start
  of the rest held), ``max_base_attitude_after_grasp_rad`` (from the attitude at the grasp),
  ``peak_wheel_momentum_Nms``, ``peak_detumble_joint_torque_Nm``; ``wheel_momentum_Nms`` at the end.
"""
from __future__ import annotations

import dataclasses
import functools
import math

import numpy as np

from flexcapture_env.config import Config
from flexcapture_env.control import CaptureController
from flexcapture_env.control.attitude import WheelSettings, wheel_torque
from flexcapture_env.control.capture import saturation_blend
from flexcapture_env.mission import (
    CLEARANCE_STEP_S,
    LINK_CLEARANCE_AFTER_S,
    LINK_CLEARANCE_M,
    NOT_STABILISED,
    CaptureMission,
    Phase,
)
from flexcapture_env.model.target import TargetBody
from flexcapture_env.planning import plan_capture_trajectory
from flexcapture_env.planning._clearance_kernel import match_link_crosses_body
from flexcapture_env.planning._reference_kernel import matched_reference
from flexcapture_env.planning.handle_matching import HandleMatch
from flexcapture_env.planning.inverse_kinematics import rigid_configuration, solve_ik_along_path
from flexcapture_env.planning.standoff import (
    LINK_KEEP_M,
    PHI_GRID_STEP_RAD,
    HoldReference,
    StandoffGeometry,
    arrival_near,
    standoff_candidates,
)
from flexcapture_env.planning.target_estimation import OnlineTracker
from flexcapture_env.planning.trig_spline import CartesianTrigSpline
from flexcapture_env.sim._contact_kernel import N_TGT, TGT_HALF_H, TGT_HALF_W

#: the mission's failure code where no plan exists (``result().failure_code``; the env refuses such
#: a reset instead, ``envs.task``)
NO_PLAN = "no_plan"
#: re-planning (module docstring): the estimate is checked this often [s]; a re-plan follows where
#: the predicted standoff at the meeting moved more than this [m] (a fifth of the gripper's radius,
#: a tenth of the circle's clearance of the body), and at the latest this long after the last [s]
REPLAN_CHECK_S = 0.5
REPLAN_BOUND_M = 0.004
REPLAN_MAX_INTERVAL_S = 2.0
#: a re-plan keeps the meeting at least this far ahead [s] (two control periods of three_link)
REPLAN_LEAD_S = 0.02
#: the episode's time limit allows re-plans to move the meeting this much later [s]: the spin's
#: estimate improves from phase 1's 0.017 deg/s (``TUMBLING_TRACKING_NOISE``), which over a wait of
#: one turn at 2 deg/s (180 s) moves the meeting by 0.017 / 2 x 180 = 1.5 s
REPLAN_SLACK_S = 3.0
#: the match ends with the gripper this far from the handle [m] (v0: ``mission.match_gap_m``, 1 mm):
#: 1 mm outside the margin within which the world checks the grasp every physics step
#: (``sim._contact_kernel.CONTACT_MARGIN_M``), so that the last millimetre is crept at
#: ``match_creep_m_s`` (0.2 s, the blend's length) instead of met at the end of the co-rotating
#: Hermite, where 2-7 mm of tracking error at 0.05-0.2 m/s made the hand strike the handle and
#: rebound (v1's + spins at 50-80 deg/s). Chosen on seeds 0..19 at 55, 80 and 85 deg/s, each sign:
#: 1, 2, 2.5, 3 and 4 mm captured 86, 99, -, 96 and 83 of 120 (2.5 mm: 65 of 80 at 55 and 85)
MATCH_GAP_M = 0.002
#: the reactionless chase's base-attitude loop (``CaptureController``'s attitude row), [1/s^2], [1/s]:
#: the impedance's own bandwidth (K / D = 4 1/s^2, C / D = 4 1/s for three_link), so the base row is
#: as stiff as the hand's
CHASE_ATTITUDE_KP_1_S2 = 4.0
CHASE_ATTITUDE_KD_1_S = 4.0


#: phase 5's rest (module docstring): the base rate [rad/s] (0.057 deg/s, a detumbling mode's exit
#: class), every joint rate [rad/s], the links' strain energy [J] (three_link's residual vibration
#: after a capture at rest is ~1e-6 J), held this long [s], reached within this long of the grasp [s]
REST_BASE_RATE_RAD_S = 1.0e-3
REST_JOINT_RATE_RAD_S = 0.01
REST_STRAIN_ENERGY_J = 1.0e-4
REST_HOLD_S = 1.0
DETUMBLE_TIME_LIMIT_S = 60.0
#: the detumble metrics (``StandoffMission.metrics``; NaN / 0 where phase 5 did not run)
DETUMBLE_METRIC_KEYS = ("time_to_rest_s", "max_base_attitude_after_grasp_rad", "peak_wheel_momentum_Nms",
                        "peak_detumble_joint_torque_Nm", "wheel_momentum_Nms")


def not_at_rest_message(base_rate_rad_s: float, joint_rate_rad_s: float, strain_energy_J: float) -> str:  # noqa: N803
    """The ``not_stabilised`` failure's words for phase 5 with the wheel (the readable mission's and
    the compiled core's, ``envs.batched``), from the state at the time limit."""
    return (f"not at rest {DETUMBLE_TIME_LIMIT_S:g} s after the grasp: base rate {abs(base_rate_rad_s):.3g} rad/s, "
            f"joint rate {joint_rate_rad_s:.3g} rad/s, strain energy {strain_energy_J:.3g} J (limits "
            f"{REST_BASE_RATE_RAD_S:g}, {REST_JOINT_RATE_RAD_S:g}, {REST_STRAIN_ENERGY_J:g})")


def locked_inertia_kgm2(M: np.ndarray) -> float:
    """The rotational inertia about the centre of mass of the robot with its joints and links locked
    [kg m^2], from the mass matrix M at the state: the base block's Schur complement
    M_tt - M_tb M_bb^-1 M_bt over the base position (x0, y0) - the inertia the base's wheel torque
    turns (scalar formula, the compiled core's order)."""
    m00, m01, m02 = M[0, 0], M[0, 1], M[0, 2]
    m10, m11, m12 = M[1, 0], M[1, 1], M[1, 2]
    m20, m21, m22 = M[2, 0], M[2, 1], M[2, 2]
    det = m00 * m11 - m01 * m10
    return float(m22 - (m20 * (m11 * m02 - m01 * m12) + m21 * (m00 * m12 - m10 * m02)) / det)


#: the round's arm: each step of the chain is one straight chord of the grid (3.5 cm at r_s = 0.4 m,
#: 0.4 mm from the arc), its ends the IK's only knots
_CHORD_KNOTS = np.array([0.0, 1.0])
#: the IK's integration tolerances of v1's plans (``solve_ik_along_path`` rtol [-], atol [rad, m];
#: v0's are 1e-10, 1e-12): the knots' Newton polish holds the hand to 1e-10 m whatever they are,
#: and they move only the redundant drift between knots - over 955 chords of 150 resets the knots'
#: joints moved at most 1.0e-10 rad from v0's tolerances', for 2.6x less wall time
IK_RTOL = 1e-6
IK_ATOL = 1e-9
#: the round's arm chain's IK tolerances (``_round_clear``): the chain is a prediction for the last
#: link's clearance check (``LINK_KEEP_M``, 2 cm), not a plan; each chord's knot polish still holds
#: the hand to 1e-10 m, so the integration error moves only the redundant drift - over 60 chords
#: at most 2.6e-7 rad from IK_RTOL's, for 28 rate evaluations a chord instead of 52 (a test holds
#: the chained elbows within 0.1 mm of IK_RTOL's)
CHAIN_IK_RTOL = 1e-3
CHAIN_IK_ATOL = 1e-6


def _chord_distance(a: np.ndarray, b: np.ndarray, p: np.ndarray) -> float:
    """Distance [m] from the point p to the segment a -> b."""
    d = b - a
    s = min(max(float(np.dot(p - a, d) / np.dot(d, d)), 0.0), 1.0)
    return float(np.hypot(*(a + s * d - p)))


@functools.lru_cache(maxsize=8)
def _with_match_gap(settings):
    """``settings`` (a ``MissionConfig``) with v1's ``MATCH_GAP_M`` (built once per settings: a
    config section's checks cost ~0.3 ms, every reset asks for it)."""
    return dataclasses.replace(settings, match_gap_m=MATCH_GAP_M)


class ChaseReference:
    """The capture phase's hand reference: the hold (round and wait) before the match, the match
    from its start; both replaced by a re-plan. Callable like a ``Reference``."""

    def __init__(self, hold: HoldReference, match: HandleMatch):
        self.hold, self.match = hold, match
        self._match_reference = match.reference(None)

    def replace(self, hold: HoldReference, match: HandleMatch) -> None:
        self.hold, self.match = hold, match
        self._match_reference = match.reference(None)

    def __call__(self, t):
        t = float(t)
        if t < self.match.start_s:
            return self.hold.evaluate(t)
        return self._match_reference(t)


class StandoffMission(CaptureMission):
    """The v1 baseline (module docstring). Arguments as ``CaptureMission``'s, plus ``tracker``: the
    running target tracker (None: exact sensing, the aimed target is the truth)."""

    planner_backend = "compiled"

    def __init__(self, config: Config, target: TargetBody | None = None, plant=None, model=None,
                 aimed: TargetBody | None = None, tracker: OnlineTracker | None = None):
        self.tracker = tracker
        self._torque_limit = np.asarray(config.control.torque_limit_Nm, dtype=float)
        self.hold: HoldReference | None = None
        self.approach: CaptureController | None = None  # v1's approach law (``_reactionless_laws``)
        self._plain: dict = {}
        self.replans = 0
        self._next_check = REPLAN_CHECK_S
        self._last_replan = 0.0
        self._time_limit_s: float | None = None
        self._chains: dict = {}  # the round's arm chains (``_round_clear``), by entry and direction
        wheels = config.wheels
        self.wheel_settings = None if wheels is None else WheelSettings.from_config(
            wheels, config.mission.control_period_s)
        self.wheel_tau = 0.0  # the wheel torque of the next period [N m]
        self._rest_since: float | None = None
        self.time_to_rest_s = float("nan")
        self._wheel_hold = 0.0
        self._stack_inertia = 0.0
        self._peak_wheel = 0.0
        self._peak_detumble_tau = 0.0
        self._max_att_after = 0.0
        super().__init__(config, target=target, plant=plant, model=model, aimed=aimed)

    # ------------------------------------------------------------------ planning
    def _plan_and_build(self, q0: np.ndarray) -> None:
        self.hold = None
        matched = self.aimed.moving and self._matched() and self.aimed.velocity[2] != 0.0
        if not matched:
            try:
                super()._plan_and_build(q0)
                self._reactionless_laws(q0)
                return
            except ValueError as err:
                if self.aimed.velocity[2] == 0.0 or not self._can_match():
                    self._no_plan(f"v0's intercept found no aim within reach ({err}) and the target does not spin")
                    return
        try:
            self._plan_standoff(q0)
        except ValueError as err:
            self._no_plan(str(err))
            return
        self._reactionless_laws(q0)

    def _reactionless_laws(self, q0: np.ndarray) -> None:
        """v1's laws (module docstring): the approach and the capture by the hand impedance about the
        plan's hand path and the capture's reference, the redundancy holding the base attitude at
        q0's (``attitude_kp_1_s2``); v0's laws where the capture runs computed torque."""
        self.approach = None
        self._plain = {}  # v0's law about each one's reference, built where a period first saturates
        reference = self.reference if self.hold is not None else self.capture.reference
        if self.settings.capture_controller != "impedance":  # v0's laws: joint tracking, then computed torque
            if self.tracking is None:
                self.tracking = self._tracking_controller()
            self.capture = CaptureController.from_config(self.config, reference, model=self.model)
            return
        hold = float(q0[2])
        self.approach = CaptureController.from_config(self.config, self.plan.cartesian_reference, model=self.model,
                                                      attitude_hold_rad=hold, **self._chase_gains())
        self.capture = CaptureController.from_config(self.config, reference, model=self.model,
                                                     attitude_hold_rad=hold, **self._chase_gains())

    def _can_match(self) -> bool:
        s = self.settings
        return s.capture_controller == "impedance" and s.match_duration_s > 0

    def _no_plan(self, why: str) -> None:
        self.plan = None
        self.match = None
        self.capture_point = self.plant.end_effector(self.world.q)[:2].copy()
        self.phase = Phase.FAILED
        self.failure, self.failure_code = f"no plan: {why}", NO_PLAN

    def _plan_standoff(self, q0: np.ndarray) -> None:
        s, model, aimed = self.settings, self.model, self.aimed
        geometry = StandoffGeometry.of(self.config, model)
        q_rigid = rigid_configuration(model, q0[model.base_slice], q0[model.joint_slice])
        hand0 = model.end_effector(q_rigid)[:2]
        shoulder = model.joint1_position(q_rigid)
        probe = HandleMatch.for_arrival(aimed, 0.0, self._match_settings, self.config.contact.gripper_radius_m)
        turn = probe.duration_s * abs(float(aimed.velocity[2]))
        check_end = probe.duration_s + probe.blend_s + self.config.capture.closing_time_s + LINK_CLEARANCE_AFTER_S
        candidates = standoff_candidates(geometry, aimed.pose, aimed.velocity, hand0, shoulder, turn, check_end)
        first: ValueError | None = None
        tried = 0
        entries: dict = {}  # the entry's plan (None: refused) by entry point: candidates share entries
        for c in candidates:
            tried += 1
            key = (c.phi_entry, c.t_entry_s)
            if key not in entries:
                entry = aimed.pose[:2] + c.t_entry_s * aimed.velocity[:2] + geometry.standoff_radius_m * \
                    np.array([math.cos(c.phi_entry), math.sin(c.phi_entry)])
                entries[key] = None
                if self._line_clear(hand0, entry, c.t_entry_s):
                    try:
                        entries[key] = plan_capture_trajectory(model, q0, entry, c.t_entry_s, mode=s.plan_mode,
                                                               backend=self.planner_backend, rtol=IK_RTOL,
                                                               atol=IK_ATOL)
                    except ValueError as err:  # the entry out of reach of the IK: the next meeting angle
                        first = first or err
            plan = entries[key]
            if plan is None:
                continue
            elbow = self._round_clear(plan, c, geometry)
            if elbow is None:
                continue  # the arm's last link would cross the swept disc going round or holding
            if not self._match_links_clear(self._match_at(aimed, c.arrival_s), elbow):
                continue
            self.plan = plan
            self.hold = HoldReference(c.t_entry_s, c.t_round_s, c.phi_entry, c.phi_meet,
                                      geometry.standoff_radius_m, *aimed.pose[:2], *aimed.velocity[:2])
            self.match = self._match_at(aimed, c.arrival_s)
            break
        else:
            raise ValueError(f"no meeting point on the standoff circle ({tried} candidate angles; the "
                             f"first refused by the IK: {first})")
        self.capture_point = self.hold.evaluate(self.match.start_s)[0]
        self.reference = ChaseReference(self.hold, self.match)
        self.tracking = self.capture = None  # ``_reactionless_laws``
        self.stabilise = None
        self.phase = Phase.APPROACH

    def _reactionless_torque(self, name: str) -> np.ndarray:
        """The torque of the reactionless law ``name`` (``"approach"`` or ``"capture"``) this period
        [N m]; where it saturates a joint, scaled back towards v0's law about the same reference
        (``saturation_blend``)."""
        law = getattr(self, name)
        w = self.world
        f_ee = self.measured_force()
        tau = law.unclipped_torque(w.t, w.q, w.qd, f_ee=f_ee)
        if np.any(np.abs(tau) >= self._torque_limit):
            plain = self._plain.get(name)
            if plain is None:
                plain = self._plain[name] = CaptureController.from_config(self.config, law.reference,
                                                                             model=self.model)
            tau = saturation_blend(plain.unclipped_torque(w.t, w.q, w.qd, f_ee=f_ee), tau, self._torque_limit)
        return tau

    def _tracking_controller(self):
        from flexcapture_env.control import ComputedTorqueController

        return ComputedTorqueController.from_config(self.config, self.plan.joint_reference, model=self.model)

    def _chase_gains(self) -> dict:
        return {"attitude_kp_1_s2": CHASE_ATTITUDE_KP_1_S2, "attitude_kd_1_s": CHASE_ATTITUDE_KD_1_S}

    @property
    def _match_settings(self):
        """The mission settings with v1's ``MATCH_GAP_M``."""
        return _with_match_gap(self.settings)

    def _match_at(self, aimed: TargetBody, arrival_s: float) -> HandleMatch:
        """The match of a hand that moves with the target's centre at ``arrival_s`` (the hold's drift)."""
        return HandleMatch.for_arrival(aimed, arrival_s, self._match_settings, self.config.contact.gripper_radius_m,
                                       hand_velocity=(float(aimed.velocity[0]), float(aimed.velocity[1])))

    def _line_clear(self, hand0: np.ndarray, entry: np.ndarray, duration_s: float) -> bool:
        """Whether the entry line keeps the gripper ``match_clearance_m`` from the predicted body
        (v0's ``_body_clear`` along it)."""
        t = np.arange(0.0, duration_s + CLEARANCE_STEP_S, CLEARANCE_STEP_S)
        points = CartesianTrigSpline(hand0, entry, 0.0, duration_s).evaluate(np.minimum(t, duration_s))[0]
        return self._body_clear(t, points)

    def _round_clear(self, plan, c, geometry: StandoffGeometry) -> np.ndarray | None:
        """The elbow (the last link's root) where the hand holds, or None where the planned arm's last
        link would come within ``LINK_KEEP_M`` of the body's swept disc going round the circle or
        holding on it (the body turns under the arm, so the disc, not the body, is the test). The
        arm is predicted by the reactionless IK chained from the entry round the circle in steps of
        the candidates' grid (the capture law's reactionless chase follows the same hand path with
        the base attitude held: the joint path the IK integrates), the centre where the target is
        when a hand going round at the approach speed passes; the chain is kept for the plan's
        other candidates with the same entry and direction, so each step is solved once."""
        sweep = c.phi_meet - c.phi_entry
        steps = int(round(abs(sweep) / PHI_GRID_STEP_RAD))
        direction = 1.0 if sweep >= 0.0 else -1.0
        key = (c.phi_entry, c.t_entry_s, direction if steps else 0.0)
        chain = self._chains.get(key)
        if chain is None:
            q = rigid_configuration(self.model, plan.knot_base_poses[-1], plan.knot_joint_angles[-1])
            pose = self.model.end_effector(q)
            chain = self._chains[key] = [(q, self._link_clear_at(pose, c.t_entry_s, geometry), pose)]
        while len(chain) <= steps and chain[-1][1] is not None:
            q_prev, _, hand = chain[-1]
            j = len(chain)
            phi = c.phi_entry + direction * j * PHI_GRID_STEP_RAD
            t = c.t_entry_s + geometry.standoff_radius_m * j * PHI_GRID_STEP_RAD / geometry.approach_speed_m_s
            point = self.aimed.pose[:2] + t * self.aimed.velocity[:2] + geometry.standoff_radius_m * \
                np.array([math.cos(phi), math.sin(phi)])
            try:
                ik = solve_ik_along_path(self.model, q_prev, CartesianTrigSpline(hand[:2], point, hand[2], 1.0),
                                         _CHORD_KNOTS, mode=self.settings.plan_mode, backend=self.planner_backend,
                                         rtol=CHAIN_IK_RTOL, atol=CHAIN_IK_ATOL)
            except ValueError:
                chain.append((q_prev, None, hand))
                break
            q = rigid_configuration(self.model, ik.base_poses[-1], ik.joint_angles[-1])
            pose = ik.end_effector[-1]  # the hand pose at q (the IK's own evaluation of it)
            chain.append((q, self._link_clear_at(pose, t, geometry), pose))
        if len(chain) <= steps or any(elbow is None for _, elbow, _ in chain[:steps + 1]):
            return None
        return chain[steps][1]

    def _link_clear_at(self, pose: np.ndarray, t: float, geometry: StandoffGeometry) -> np.ndarray | None:
        """The elbow of the rigid arm whose hand is at ``pose`` (x, y, angle), or None where its last
        link comes within ``LINK_KEEP_M`` of the swept disc about the predicted centre at t."""
        model = self.model
        hand = pose[:2]
        # q is rigid (the IK's): the last link is straight along the hand angle from the elbow
        elbow = hand - float(model.params.length_m[-1]) * np.array([math.cos(pose[2]), math.sin(pose[2])])
        centre = self.aimed.pose[:2] + t * self.aimed.velocity[:2]
        keep = geometry.body_half_diagonal_m + LINK_KEEP_M
        return elbow if _chord_distance(hand, elbow, centre) >= keep else None

    def _match_links_clear(self, match: HandleMatch, elbow: np.ndarray) -> bool:
        """v0's check of the last link through the match (``CaptureMission._links_clear``): the chord
        from the matched hand reference towards the holding arm's elbow, against the predicted body;
        by its compiled twin (``_clearance_kernel``) for the compiled planner, ~0.4 ms faster."""
        if self.planner_backend != "compiled":
            return self._match_links_clear_readable(match, elbow)
        t = self._match_check_times(match)
        aimed = self.aimed
        tgt = np.zeros(N_TGT)
        tgt[TGT_HALF_W], tgt[TGT_HALF_H] = (0.5 * (a + 2.0 * LINK_CLEARANCE_M) for a in aimed.config.size_m)
        return not match_link_crosses_body(match.packed, t, np.asarray(elbow, dtype=float),
                                           float(self.model.params.length_m[-1]), tgt,
                                           np.asarray(aimed.pose, dtype=float), np.asarray(aimed.velocity, dtype=float))

    def _match_check_times(self, match: HandleMatch) -> np.ndarray:
        """The times [s] of the match's last-link check: the match, the jaws' closing and
        ``LINK_CLEARANCE_AFTER_S``, every ``CLEARANCE_STEP_S``."""
        return np.arange(match.start_s, match.end_s + self.config.capture.closing_time_s + LINK_CLEARANCE_AFTER_S,
                         CLEARANCE_STEP_S)

    def _match_links_clear_readable(self, match: HandleMatch, elbow: np.ndarray) -> bool:
        """``_match_links_clear`` by v0's readable check (the compiled twin's reference)."""
        t = self._match_check_times(match)
        length = float(self.model.params.length_m[-1])
        hands = np.empty((t.size, 2))
        packed, v, a = match.packed, np.empty(2), np.empty(2)
        for k, tk in enumerate(t):  # the compiled twin of the reference (a check, ~1 us a sample)
            matched_reference(float(tk), packed, hands[k], v, a)
        towards = elbow - hands
        roots = hands + length * towards / np.hypot(*towards.T)[:, None]
        return self._links_clear(t, hands, roots)

    # ------------------------------------------------------------------ re-planning
    @property
    def replans_at_all(self) -> bool:
        """Whether this mission re-plans: a standoff plan with a noisy tracker."""
        return self.hold is not None and self.tracker is not None

    def replan_due(self, t: float) -> bool:
        """Whether a re-plan check falls due at time t [s] (every ``REPLAN_CHECK_S``, before the match)."""
        return self.replans_at_all and t < self.match.start_s - REPLAN_LEAD_S and t >= self._next_check - 1e-9

    def replan(self, t: float) -> bool:
        """The re-plan check at time t [s] (module docstring): reads the tracker and the plan only, so
        the compiled core calls it at the same instants with the same result. True where it re-planned."""
        self._next_check = (math.floor(t / REPLAN_CHECK_S + 1e-9) + 1.0) * REPLAN_CHECK_S
        pose, velocity = self.tracker.estimate(t)
        if velocity[2] == 0.0:
            return False
        aimed = TargetBody(self.aimed.config, pose, velocity)
        hold = self.hold
        offset = self.aimed.config.handle_offset_m
        beta0 = float(pose[2]) + math.atan2(offset[1], offset[0])
        T = arrival_near(hold.phi_meet, beta0, float(velocity[2]), self.match.start_s)
        T = max(T, t + REPLAN_LEAD_S)
        moved = math.hypot(pose[0] + velocity[0] * T - (hold.centre_x + hold.velocity_x * self.match.start_s),
                           pose[1] + velocity[1] * T - (hold.centre_y + hold.velocity_y * self.match.start_s))
        if moved <= REPLAN_BOUND_M and t - self._last_replan < REPLAN_MAX_INTERVAL_S - 1e-9:
            return False
        self.aimed = aimed
        self.hold = HoldReference(hold.t_entry_s, hold.t_round_s, hold.phi_entry, hold.phi_meet, hold.radius_m,
                                  float(pose[0]), float(pose[1]), float(velocity[0]), float(velocity[1]))
        self.match = self._match_at(aimed, T)
        self.reference.replace(self.hold, self.match)
        self.capture_point = self.hold.evaluate(T)[0]
        self._last_replan = t
        self.replans += 1
        return True

    def apply(self, tau: np.ndarray, tau_baseline: np.ndarray | None = None) -> None:
        """v0's period, after the re-plan check at its start (the torque of this period is already
        chosen; the re-plan steers the next ones - the compiled core's order, ``envs.batched``)."""
        if not self.finished and self.replan_due(self.t):
            self.replan(self.t)
        super().apply(tau, tau_baseline)

    @property
    def time_limit_s(self) -> float:
        """The episode's time limit [s], fixed by the first plan: its arrival plus ``REPLAN_SLACK_S``
        (what re-plans may move the meeting by), the capture timeout and the stabilisation."""
        if self._time_limit_s is None:
            s = self.settings
            self._time_limit_s = self.arrival_s + (REPLAN_SLACK_S if self.hold is not None else 0.0) + \
                s.capture_timeout_s + self.phase5_limit_s
        return self._time_limit_s

    @property
    def phase5_limit_s(self) -> float:
        """How long phase 5 may last [s]: ``DETUMBLE_TIME_LIMIT_S`` with a wheel, else v0's stabilisation."""
        return DETUMBLE_TIME_LIMIT_S if self.wheel_settings is not None else self.settings.stabilise_duration_s

    @property
    def arrival_s(self) -> float:
        """v0's planned arrival; 0 for a mission without a plan (``NO_PLAN``)."""
        return 0.0 if self.plan is None else super().arrival_s

    def _hand_reference(self, t: float) -> np.ndarray:
        if self.hold is not None and self.phase >= Phase.CAPTURE:
            return self.reference(t)[0]
        if self.plan is None:
            return self.capture_point.copy()
        return super()._hand_reference(t)

    # ------------------------------------------------------------------ phase 5: the stack brought to rest
    @property
    def detumbles(self) -> bool:
        return self.wheel_settings is not None

    def _start_stabilise(self) -> None:
        super()._start_stabilise()
        if self.detumbles:
            w = self.world
            self._wheel_hold = float(w.q[2])
            self._stack_inertia = locked_inertia_kgm2(self.stabilise.model.mass_matrix(w.q))

    def baseline_torque(self) -> np.ndarray:
        """v0's joint torques; in phase 5 with a wheel also the wheel's (``wheel_tau``) for the period."""
        if self.phase == Phase.APPROACH and self.approach is not None:
            tau = self._reactionless_torque("approach")
        elif self.phase == Phase.CAPTURE and self.approach is not None:
            tau = self._reactionless_torque("capture")
        else:
            tau = super().baseline_torque()
        self.wheel_tau = 0.0
        if self.phase == Phase.STABILISE and self.detumbles:
            w = self.world
            self.wheel_tau = wheel_torque(float(w.q[2]) - self._wheel_hold, float(w.qd[2]), w.wheel_momentum,
                                          self._stack_inertia, self.wheel_settings)
        return tau

    def _step_world(self, tau: np.ndarray) -> None:
        self.world.step(tau, self.n_sub, wheel_torque=self.wheel_tau)
        if self.phase == Phase.STABILISE:
            self._peak_detumble_tau = max(self._peak_detumble_tau, float(np.max(np.abs(tau))))

    def _advance_phase(self) -> None:
        w = self.world
        if not self.detumbles or self.phase != Phase.STABILISE or w.record.failure is not None:
            super()._advance_phase()
            return
        self._peak_wheel = max(self._peak_wheel, abs(w.wheel_momentum))
        self._max_att_after = max(self._max_att_after, abs(float(w.q[2]) - self._wheel_hold))
        joints = float(np.max(np.abs(w.qd[self.plant.joint_slice])))
        still = abs(float(w.qd[2])) <= REST_BASE_RATE_RAD_S and joints <= REST_JOINT_RATE_RAD_S and \
            w.robot.strain_energy(w.q) <= REST_STRAIN_ENERGY_J
        t = w.t
        if not still:
            self._rest_since = None
        elif self._rest_since is None:
            self._rest_since = t
        if self._rest_since is not None and t >= self._rest_since + REST_HOLD_S - 1e-9:
            self.time_to_rest_s = self._rest_since - w.record.capture_time_s
            self.phase = Phase.DONE
        elif t >= w.record.capture_time_s + DETUMBLE_TIME_LIMIT_S - 1e-9:
            self._fail(NOT_STABILISED, not_at_rest_message(float(w.qd[2]), joints, w.robot.strain_energy(w.q)))

    def metrics(self) -> dict:
        out = super().metrics()
        if not self.detumbles:
            return out
        grasped = np.isfinite(self.world.record.capture_time_s)
        out.update({
            "time_to_rest_s": self.time_to_rest_s,
            "max_base_attitude_after_grasp_rad": self._max_att_after if grasped else float("nan"),
            "peak_wheel_momentum_Nms": self._peak_wheel,
            "peak_detumble_joint_torque_Nm": self._peak_detumble_tau,
            "wheel_momentum_Nms": float(self.world.wheel_momentum),
        })
        return out
