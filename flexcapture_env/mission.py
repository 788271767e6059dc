"""The baseline capture mission: the paper's phases as a state machine over ``CaptureWorld``.

Phases (paper section II.E) and what drives the joints in each, one decision per control period
(``mission.control_period_s``, zero-order hold over the physics steps):

1. ``OBSERVE`` (t = 0): read the target's handle position and motion (the telescope of phase 1;
   the baseline's sensors are exact).
2. plan (instantly, phases 2-3): a trigonometric-spline hand path from the hand's start to the
   capture point - the handle, less the gripper and handle radii along the approach direction,
   plus ``contact_overlap_m`` - knots, free-floating inverse
   kinematics, joint reference (``planning.plan_capture_trajectory``, ``mission.plan_mode``).
   A moving target is intercepted: the handle is predicted where it will be at the end of the
   approach, coasting (``TargetBody.handle_point_at``), and the approach's duration (its length
   over ``approach_speed_m_s``) and the aim point are iterated to a fixed point (to
   ``INTERCEPT_TOL_S``). The baseline gives up - ``ValueError`` before the mission starts - when
   the iteration does not settle (the handle runs away faster than the approach closes in) or
   the predicted handle is out of the arm's reach (the planner's check). A target at rest is
   planned exactly as before.
3. ``APPROACH``: computed torque (eq. 7-14) tracks the joint reference.
4. ``CAPTURE`` (phase 4), from a gripper-handle gap below ``capture_switch_gap_m`` (or the end of
   the plan): the hand impedance law (eq. 15-18) about the rest of the planned hand path (so
   the hand meets the handle at the same speed as under tracking), fed the measured contact
   force - or, with ``capture_controller: computed_torque``, plain tracking continues (the
   comparison of issue 4). The plan ends ``contact_overlap_m`` inside the handle, so the hand
   touches it still moving: an impact, as in the paper. The grasp closes by the world's
   capture condition.
5. ``STABILISE`` (phase 5): hold the joints where the grasp left them and damp the links, with a
   model that includes the grasped target, for ``stabilise_duration_s``; then ``DONE`` if every
   joint has come to rest (``stabilised_joint_rate_rad_s``), else ``FAILED``.

``FAILED`` ends the mission on a world failure (force limit, escaped target) or when no grasp
closes within ``capture_timeout_s`` of the planned arrival; ``failure`` says why for people,
``failure_code`` (``MISSION_FAILURE_CODES``) for programs. The controllers use the estimated
model (the config's model error); the world is the true plant.

Use: ``m = CaptureMission(config)``; ``while not m.finished: m.apply(m.baseline_torque())``;
``m.result()``. An RL residual changes only what is passed to ``apply``.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from enum import IntEnum

import numpy as np

from flexcapture_env.config import Config
from flexcapture_env.control import CaptureController, ComputedTorqueController, StabilizationController
from flexcapture_env.control.model_error import estimated_model
from flexcapture_env.model.robot import FlexibleSpaceRobot
from flexcapture_env.model.target import TargetBody
from flexcapture_env.planning import plan_capture_trajectory
from flexcapture_env.sim.capture import WORLD_FAILURE_CODES, CaptureWorld

#: failure codes of the mission besides the world's (``WORLD_FAILURE_CODES``): no grasp within
#: ``capture_timeout_s`` of the planned arrival (or ``run()`` reached the time limit); a joint
#: still moving after the stabilisation
TIMEOUT, NOT_STABILISED = "timeout", "not_stabilised"
MISSION_FAILURE_CODES = (*WORLD_FAILURE_CODES, TIMEOUT, NOT_STABILISED)
#: the shortest planned approach [s]
MIN_APPROACH_S = 0.5
#: intercept of a moving target: the approach duration's fixed point to this [s], in at most so
#: many iterations (each contracts by the handle's speed along the approach over the approach speed)
INTERCEPT_TOL_S = 1e-6
INTERCEPT_MAX_ITERATIONS = 50


class Phase(IntEnum):
    OBSERVE = 0
    APPROACH = 1
    CAPTURE = 2
    STABILISE = 3
    DONE = 4
    FAILED = 5


@dataclass
class MissionHistory:
    """One row per control period (first row: the initial state)."""

    t: list = field(default_factory=list)
    q: list = field(default_factory=list)
    qd: list = field(default_factory=list)
    tau: list = field(default_factory=list)
    tau_baseline: list = field(default_factory=list)
    phase: list = field(default_factory=list)
    contact_force: list = field(default_factory=list)
    hand: list = field(default_factory=list)
    hand_reference: list = field(default_factory=list)
    target_pose: list = field(default_factory=list)
    strain_energy: list = field(default_factory=list)

    def arrays(self) -> dict[str, np.ndarray]:
        return {k: np.asarray(v) for k, v in self.__dict__.items()}


@dataclass
class MissionResult:
    success: bool
    failure: str | None  # the message
    failure_code: str | None  # one of MISSION_FAILURE_CODES
    metrics: dict
    history: dict
    contact_t: np.ndarray
    contact_force: np.ndarray


class CaptureMission:
    """The baseline mission for one configuration and target (module docstring).

    :param config: a loaded ``Config`` with ``control`` and ``target`` sections.
    :param target: the target (default: at rest where the config puts it).
    :param plant: the true robot (default: built from the config).
    :param model: the controllers' model (default: ``estimated_model(config)``).
    """

    def __init__(self, config: Config, target: TargetBody | None = None,
                 plant: FlexibleSpaceRobot | None = None, model: FlexibleSpaceRobot | None = None):
        if config.control is None or config.target is None:
            raise ValueError(f"{config.source}: the mission needs the 'control' and 'target' sections")
        self.config = config
        self.settings = config.mission
        self.plant = plant if plant is not None else FlexibleSpaceRobot(config)
        self.model = model if model is not None else estimated_model(config)
        self.target = target if target is not None else TargetBody.at_rest(config.target)
        dt = config.simulation.dt_s
        self.n_sub = int(round(self.settings.control_period_s / dt))
        if self.n_sub < 1 or abs(self.n_sub * dt - self.settings.control_period_s) > 1e-9:
            raise ValueError(f"{config.source}: mission.control_period_s = {self.settings.control_period_s} must be "
                             f"a multiple of simulation.dt_s = {dt}")
        q0, qd0 = self.plant.zero_state()
        self.world = CaptureWorld(self.plant, self.target, config.contact, config.capture, dt, q0, qd0,
                                  integrator=config.simulation.integrator)
        self.phase = Phase.OBSERVE
        self.failure: str | None = None  # what ended the mission, for people
        self.failure_code: str | None = None  # the same as one of MISSION_FAILURE_CODES
        self.history = MissionHistory()
        self._plan_and_build(q0)
        self._record(np.zeros(self.plant.n_joints), np.zeros(self.plant.n_joints))

    # ------------------------------------------------------------------ phases 1-3
    def _aim(self, handle: np.ndarray, hand0: np.ndarray) -> tuple[np.ndarray, float]:
        """(capture point, approach duration [s]) for the handle at ``handle``."""
        approach = handle - hand0
        distance = float(np.hypot(*approach))
        if distance == 0:
            raise ValueError("the hand starts on the handle: nothing to approach")
        u = approach / distance
        reach = self.config.contact.gripper_radius_m + self.config.target.handle_radius_m
        capture_point = handle - (reach - self.settings.contact_overlap_m) * u
        travel = float(np.hypot(*(capture_point - hand0)))
        return capture_point, max(travel / self.settings.approach_speed_m_s, MIN_APPROACH_S)

    def _plan_and_build(self, q0: np.ndarray) -> None:
        hand0 = self.plant.end_effector(q0)[:2]
        self.capture_point, duration = self._aim(self.target.handle_point(), hand0)  # phase 1: observation
        if self.target.moving:  # intercept: aim where the handle will be at the end of the approach
            for _ in range(INTERCEPT_MAX_ITERATIONS):
                self.capture_point, new = self._aim(self.target.handle_point_at(duration), hand0)
                settled = abs(new - duration) <= INTERCEPT_TOL_S
                duration = new
                if settled:
                    break
            else:
                raise ValueError(f"no intercept: the target's handle runs away faster than the approach "
                                 f"({self.settings.approach_speed_m_s:g} m/s) closes in; the baseline gives up")
        self.plan = plan_capture_trajectory(self.model, q0, self.capture_point, duration,
                                            mode=self.settings.plan_mode)
        self.tracking = ComputedTorqueController.from_config(self.config, self.plan.joint_reference, model=self.model)
        # the impedance law follows the rest of the planned hand path (same approach speed as tracking)
        self.capture = CaptureController.from_config(self.config, self.plan.cartesian_reference, model=self.model)
        self.stabilise: StabilizationController | None = None
        self.phase = Phase.APPROACH

    # ------------------------------------------------------------------ stepping
    @property
    def t(self) -> float:
        return self.world.t

    @property
    def finished(self) -> bool:
        return self.phase in (Phase.DONE, Phase.FAILED)

    @property
    def time_limit_s(self) -> float:
        """Longest the mission can last: plan, capture timeout, stabilisation."""
        s = self.settings
        return self.plan.duration_s + s.capture_timeout_s + s.stabilise_duration_s

    def measured_force(self) -> np.ndarray:
        """The wrist force sensor: the contact force on the hand over the last control period [N]."""
        return self.world.contact_force.copy()

    def baseline_torque(self) -> np.ndarray:
        """The baseline controller's joint torques [N m] for the current state and phase."""
        q, qd, t = self.world.q, self.world.qd, self.world.t
        if self.phase == Phase.APPROACH or (self.phase == Phase.CAPTURE and self.settings.capture_controller
                                            == "computed_torque"):
            return self.tracking.torque(t, q, qd)
        if self.phase == Phase.CAPTURE:
            return self.capture.torque(t, q, qd, f_ee=self.measured_force())
        if self.phase == Phase.STABILISE:
            return self.stabilise.torque(t, q, qd)
        return np.zeros(self.plant.n_joints)

    def apply(self, tau: np.ndarray, tau_baseline: np.ndarray | None = None) -> None:
        """Hold ``tau`` [N m] over one control period and advance the phase machine."""
        if self.finished:
            raise RuntimeError("the mission has finished; build a new one")
        tau = np.asarray(tau, dtype=float)
        self.world.step(tau, self.n_sub)
        self._advance_phase()
        self._record(tau, tau if tau_baseline is None else tau_baseline)

    def _advance_phase(self) -> None:
        w, s = self.world, self.settings
        if w.record.failure is not None:
            self._fail(w.record.failure_code, w.record.failure)
            return
        if self.phase == Phase.APPROACH:
            gap = w.last_contact.gap_m if w.last_contact is not None else np.inf
            if gap <= s.capture_switch_gap_m or w.t >= self.plan.duration_s:
                self.phase = Phase.CAPTURE
        if self.phase == Phase.CAPTURE:
            if w.grasped:
                self._start_stabilise()
            elif w.t > self.plan.duration_s + s.capture_timeout_s:
                self._fail(TIMEOUT, f"no grasp within {s.capture_timeout_s:g} s of the planned arrival")
        elif self.phase == Phase.STABILISE and w.t >= w.record.capture_time_s + s.stabilise_duration_s - 1e-9:
            rate = float(np.max(np.abs(w.qd[self.plant.joint_slice])))
            if rate <= s.stabilised_joint_rate_rad_s:
                self.phase = Phase.DONE
            else:
                self._fail(NOT_STABILISED, f"not stabilised: a joint still turns at {rate:.3g} rad/s after "
                                           f"{s.stabilise_duration_s:g} s "
                                           f"(limit {s.stabilised_joint_rate_rad_s:g} rad/s)")

    def _fail(self, code: str, message: str) -> None:
        if code not in MISSION_FAILURE_CODES:
            raise ValueError(f"unknown failure code {code!r}; one of {MISSION_FAILURE_CODES}")
        self.phase, self.failure, self.failure_code = Phase.FAILED, message, code

    def _start_stabilise(self) -> None:
        payload = self.world.robot.params
        scale = self.config.control.model_error.mass_scale
        held = self.model.with_payload(payload.payload_mass_kg * scale, payload.payload_inertia_kgm2 * scale,
                                       payload.payload_offset_m)
        self.stabilise = StabilizationController.from_config(self.config, self.world.q[self.plant.joint_slice],
                                                             model=held)
        self.phase = Phase.STABILISE

    def _record(self, tau, tau_baseline) -> None:
        h, w = self.history, self.world
        h.t.append(w.t)
        h.q.append(w.q.copy())
        h.qd.append(w.qd.copy())
        h.tau.append(np.array(tau, dtype=float))
        h.tau_baseline.append(np.array(tau_baseline, dtype=float))
        h.phase.append(int(self.phase))
        h.contact_force.append(w.contact_force.copy())
        h.hand.append(w.hand_state()[0][:2].copy())
        h.hand_reference.append(self.plan.cartesian_reference(min(w.t, self.plan.duration_s))[0])
        h.target_pose.append(w.target_pose())
        h.strain_energy.append(w.robot.strain_energy(w.q))

    # ------------------------------------------------------------------ the whole mission
    def run(self) -> MissionResult:
        """Run the baseline to the end (or the time limit) and return the result."""
        while not self.finished and self.t < self.time_limit_s - 1e-9:
            self.apply(self.baseline_torque())
        if not self.finished:
            self._fail(TIMEOUT, "time limit")
        return self.result()

    def metrics(self) -> dict:
        """The episode metrics (keys shared with the Gymnasium env's ``info``)."""
        h = self.history.arrays()
        q = h["q"]
        rec = self.world.record
        approach = h["phase"] <= Phase.APPROACH
        tracking = np.hypot(*(h["hand"][approach] - h["hand_reference"][approach]).T) if approach.any() else np.zeros(1)
        after = h["t"] >= (rec.capture_time_s if np.isfinite(rec.capture_time_s) else np.inf)
        last = h["t"] >= h["t"][-1] - 1.0
        return {
            "is_success": self.phase == Phase.DONE,
            "peak_impact_force_N": float(rec.peak_contact_force_N),
            "impulse_Ns": float(rec.impulse_Ns),
            "max_base_attitude_dev_rad": float(np.max(np.abs(q[:, 2] - q[0, 2]))),
            "base_position_drift_m": float(np.hypot(*(q[-1, :2] - q[0, :2]))),
            "tracking_rms_m": float(np.sqrt(np.mean(tracking**2))),
            "residual_vibration_J": float(np.mean(h["strain_energy"][after & last])) if (after & last).any()
            else float("nan"),
            "capture_time_s": float(rec.capture_time_s),
            "control_effort_N2m2s": float(np.sum(h["tau"] ** 2) * self.settings.control_period_s),
            "duration_s": float(h["t"][-1]),
        }

    def result(self) -> MissionResult:
        rec = self.world.record
        return MissionResult(
            success=self.phase == Phase.DONE,
            failure=self.failure,
            failure_code=self.failure_code,
            metrics=self.metrics(),
            history=self.history.arrays(),
            contact_t=np.asarray(rec.contact_t),
            contact_force=np.asarray(rec.contact_force).reshape(-1, 2),
        )
