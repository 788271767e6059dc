"""``BatchedCapture``: the episodes of N robots in arrays, advanced by one compiled call per period.

The data-oriented core of the env (issue "one compiled control period for N robots"): the state
of every robot - plant and controller-model parameters, robot and target state, phase, grasp,
approach plan as spline coefficients, the running episode metrics - lives in arrays with a
leading robot axis, and :meth:`BatchedCapture.step` advances all active robots by one control
period in one call of ``_core_kernel.core_step`` (action -> baseline torque + residual -> world
-> phase machine -> episode end -> reward inputs -> raw observation). Python keeps what happens
once per episode: :meth:`reset_robot` draws and plans the episode with the readable
``CaptureTask.reset`` (the same random draws as the readable env) and packs the mission into the
arrays; :meth:`end_info` turns the running metrics into the info dict.

The readable per-robot path (``CaptureTask`` over ``CaptureMission`` / ``CaptureWorld`` and the
controllers) is the reference: ``tests/test_batched_core.py`` holds whole seeded episodes of the
core equal to it (observations, rewards, metrics). ``FlexCaptureEnv`` is N = 1 of this core,
``FlexCaptureVectorEnv`` and the SB3 ``VecEnv`` (``envs.sb3``) are N robots of it.
"""
from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from flexcapture_env.config import Config
from flexcapture_env.control.attitude import WheelSettings
from flexcapture_env.control.capture import SINGULAR_CONDITION
from flexcapture_env.envs import _core_kernel as core
from flexcapture_env.envs.randomization import EpisodeParameters
from flexcapture_env.envs.rewards import INPUTS
from flexcapture_env.envs.task import FAILURE_CODES, CaptureTask, EnvOptions
from flexcapture_env.kernel_cache import invalidate_stale_caches
from flexcapture_env.mission import Phase
from flexcapture_env.planning._reference_kernel import spline_arrays
from flexcapture_env.planning.handle_matching import N_MATCH
from flexcapture_env.planning.standoff import N_HOLD
from flexcapture_env.sim import _contact_kernel as ck
from flexcapture_env.sim import _world_kernel as wk
from flexcapture_env.sim.capture import capture_parameters, collision_message, contact_parameters
from flexcapture_env.sim.stepper import INTEGRATORS
from flexcapture_env.standoff_mission import not_at_rest_message


class BatchedCapture:
    """N robots of one set of env options (``EnvOptions``), stepped by the compiled core.

    :param options: the validated env options (every robot shares them).
    :param n_robots: N.
    :param config: the resolved config (default: ``options.resolve_config()``).
    """

    def __init__(self, options: EnvOptions, n_robots: int, config: Config | None = None):
        invalidate_stale_caches()  # before any kernel loads its machine code
        first = CaptureTask(options, config)
        self.tasks = [first] + [CaptureTask(options, first.config) for _ in range(n_robots - 1)]
        for task in self.tasks[1:]:  # share the controller model and the nominal plant
            task.model = first.model
            task.factory = first.factory
        self.options = options
        self.config = cfg = first.config
        self.layout = first.layout
        self.n = n = int(n_robots)
        self.n_joints = nj = first.n_joints
        plant = first.factory.plant(EpisodeParameters.nominal(first.config))
        model = first.model
        self.ipar = plant.ipar
        n_dof = plant.n_dof
        self.n_dof = n_dof
        n_fpar = plant.fpar.shape[0]
        mission_cfg, control = cfg.mission, cfg.control
        n_steps = int(round(mission_cfg.control_period_s / cfg.simulation.dt_s))
        n_sub = max(1, int(np.ceil(cfg.simulation.dt_s / cfg.contact.substep_s - 1e-9)))
        index = np.arange(n_dof)
        self.joints, self.base, self.flex = (np.ascontiguousarray(index[s], dtype=np.int64)
                                             for s in (plant.joint_slice, plant.base_slice, plant.flex_slice))
        self.free = np.ones(n_dof, dtype=np.bool_)
        self.angle_row = np.ascontiguousarray(plant._hand_angle_row, dtype=float)
        self.tip_v = np.array([plant.tip_indices(k)[1] for k in range(nj)], dtype=np.int64)
        self.inv_length = 1.0 / np.asarray(plant.params.length_m, dtype=float)
        # shared settings and gains
        s = np.zeros(core.N_SETTINGS)
        s[core.S_DT] = cfg.simulation.dt_s
        s[core.S_PERIOD] = mission_cfg.control_period_s
        s[core.S_N_STEPS] = n_steps
        s[core.S_N_SUB] = n_sub
        s[core.S_SWITCH_GAP] = mission_cfg.capture_switch_gap_m
        s[core.S_TIMEOUT] = mission_cfg.capture_timeout_s
        s[core.S_STABILISE_T] = mission_cfg.stabilise_duration_s
        s[core.S_STABILISED_RATE] = mission_cfg.stabilised_joint_rate_rad_s
        s[core.S_MASS_SCALE] = control.model_error.mass_scale
        s[core.S_CAP_INERTIA_X:core.S_CAP_INERTIA_Y + 1] = np.broadcast_to(control.capture_inertia_kg, 2)
        s[core.S_CAP_DAMPING_X:core.S_CAP_DAMPING_Y + 1] = np.broadcast_to(control.capture_damping_Ns_m, 2)
        s[core.S_CAP_STIFFNESS_X:core.S_CAP_STIFFNESS_Y + 1] = np.broadcast_to(control.capture_stiffness_N_m, 2)
        s[core.S_NULL_DAMPING] = control.null_space_damping_1_s
        s[core.S_SINGULAR] = SINGULAR_CONDITION
        s[core.S_IMPEDANCE] = float(mission_cfg.capture_controller != "computed_torque")
        s[core.S_RESIDUAL] = float(options.action_mode == "residual")
        s[core.S_REACH_LIMIT] = float(np.sum(plant.params.length_m)) + cfg.capture.escape_margin_m
        s[core.S_MOUNT_X:core.S_MOUNT_Y + 1] = plant.params.joint1_mount_m
        s[core.S_VIBRATION_WINDOW] = VIBRATION_WINDOW_S
        s[core.S_TIME_TOL] = TIME_TOLERANCE_S
        s[core.S_INTEGRATOR] = INTEGRATORS.index(cfg.simulation.integrator)
        s[core.S_TARGET_MOTION] = float(bool(options.observe_target_motion))
        if cfg.wheels is not None:
            s[core.S_WHEEL:] = WheelSettings.from_config(cfg.wheels, mission_cfg.control_period_s).packed()
        self.settings = s
        g = np.zeros((core.N_GAINS, nj))
        g[core.G_KP] = np.broadcast_to(control.joint_kp_1_s2, nj)
        g[core.G_KD] = np.broadcast_to(control.joint_kd_1_s, nj)
        g[core.G_STAB_KP] = np.broadcast_to(control.stabilization_kp_1_s2, nj)
        g[core.G_STAB_KD] = np.broadcast_to(control.stabilization_kd_1_s, nj)
        g[core.G_VIBRATION] = np.broadcast_to(0.0 if control.vibration_damping_Nms_rad is None
                                              else control.vibration_damping_Nms_rad, nj)
        g[core.G_LIMIT] = first.limit
        g[core.G_RESIDUAL] = first.residual_gain
        self.gains = g
        self.con = contact_parameters(cfg.contact, cfg.target.handle_radius_m, plant.params.length_m[-1])
        self.cap = capture_parameters(cfg.capture)
        self.model_fpar0 = np.ascontiguousarray(model.fpar, dtype=float)
        # per-robot state
        self.plant_fpar = np.zeros((n, n_fpar))
        self.model_fpar = np.zeros((n, n_fpar))
        self.D = np.zeros((n, n_dof, n_dof))
        self.q = np.zeros((n, n_dof))
        self.qd = np.zeros((n, n_dof))
        self.p = np.zeros((n, n_dof))
        self.tgt = np.zeros((n, ck.N_TGT))
        self.ws = np.zeros((n, wk.N_WORLD))
        self.ms = np.zeros((n, core.N_MISSION))
        self.ms[:, core.M_ENDED] = 1.0  # no episode before the first reset (the core refuses to step it)
        self.tau_b = np.zeros((n, nj))
        self.last_tau_b = np.zeros((n, nj))
        self.tau_applied = np.zeros((n, nj))
        self.theta_hold = np.zeros((n, nj))
        # the plan's spline arrays, allocated at the first reset (their size is the planner's knot count)
        self.breaks: np.ndarray | None = None
        self.coefficients: np.ndarray | None = None
        ring = int(np.floor(VIBRATION_WINDOW_S / mission_cfg.control_period_s + TIME_TOLERANCE_S)) + 2
        self.ring = np.zeros((n, ring, 2))
        self.forces = np.zeros((n, n_sub, 2))
        self.contact = np.zeros((n, ck.N_CONTACT_OUT))
        self.jac = np.zeros((n, n_dof, n_dof))
        self.piv = np.zeros((n, n_dof), dtype=np.int64)
        self.acc = np.zeros((n, n_dof))
        self.reward_inputs = np.zeros((n, len(INPUTS)))
        self.raw = np.zeros((n, self.layout.size))
        self.params = [None] * n
        #: the robots whose episode re-plans (a standoff mission with a noisy tracker)
        self.replanning = np.zeros(n, dtype=bool)

    # ---------------------------------------------------------------- reset
    def reset_robot(self, i: int, rng: np.random.Generator, options: Mapping | None = None) -> None:
        """A new episode for robot i, drawn from ``rng`` as ``CaptureTask.reset`` draws it."""
        task = self.tasks[i]
        task.reset(rng, options)
        m = task.mission
        w = m.world
        plant = m.plant
        self.params[i] = task.params
        self.plant_fpar[i] = plant.fpar
        self.model_fpar[i] = m.model.fpar
        self.D[i] = plant.damping
        self.q[i], self.qd[i], self.p[i] = w.state
        self.tgt[i] = w._target_par
        ws = self.ws[i]
        ws[:] = 0.0
        ws[[wk.W_SINCE, wk.W_LAST_T, wk.W_LAST_GAP, wk.W_CAPTURE_T]] = np.nan
        ws[wk.W_GAP] = np.inf
        ws[wk.W_TX:wk.W_TX + 3] = w.target.pose
        ws[wk.W_TVX:wk.W_TVX + 3] = w.target.velocity
        ms = self.ms[i]
        ms[:] = 0.0
        ms[core.M_PHASE] = int(m.phase)
        ms[core.M_PLAN_T] = m.plan.duration_s
        ms[core.M_TIME_LIMIT] = m.time_limit_s
        ms[core.M_ARRIVAL] = m.arrival_s
        ms[core.M_RESIDUAL_PHASES] = task.residual_phases
        ms[core.M_CAP_X:core.M_CAP_Y + 1] = m.capture_point
        ms[core.M_CART_X0:core.M_CART_Y0 + 1] = m.plan.cartesian.start_xy
        ms[core.M_CART_DX:core.M_CART_DY + 1] = m.plan.cartesian.displacement
        ms[core.M_Q0_X:core.M_Q0_TH + 1] = w.q[:3]
        ms[core.M_TTH0] = w.target.pose[2]
        ms[core.M_D0] = task.d0
        ms[core.M_D_PREV] = task.d0
        if m.match is not None:
            ms[core.M_MATCH_ON] = 1.0
            ms[core.M_MATCH:core.M_MATCH + N_MATCH] = m.match.packed
        hold = getattr(m, "hold", None)  # a standoff plan (``StandoffMission``)
        if hold is not None:
            ms[core.M_HOLD_ON] = 1.0
            ms[core.M_HOLD:core.M_HOLD + N_HOLD] = hold.packed
        if m.capture.reactionless:  # the reactionless chase, its hold attitude set at planning
            ms[core.M_CHASE_ON] = 1.0
            ms[core.M_THETA_REF] = m.capture.attitude_hold_rad
            ms[core.M_CHASE_KP], ms[core.M_CHASE_KD] = m.capture.attitude_gains
        if getattr(m, "approach", None) is not None:  # v1's approach by the reactionless impedance
            ms[core.M_APPROACH_ON] = 1.0
        self.replanning[i] = bool(getattr(m, "replans_at_all", False))
        if getattr(m, "detumbles", False):  # phase 5 with the reaction wheel
            ms[core.M_DETUMBLE_ON] = 1.0
        ms[core.M_REST_SINCE] = np.nan
        ms[core.M_TIME_TO_REST] = np.nan
        breaks, coefficients = spline_arrays(m.plan.joint_spline)
        if self.breaks is None:
            self.breaks = np.zeros((self.n, *breaks.shape))
            self.coefficients = np.zeros((self.n, *coefficients.shape))
        self.breaks[i], self.coefficients[i] = breaks, coefficients
        self.theta_hold[i] = 0.0
        self.acc[i] = 0.0
        self.tau_applied[i] = 0.0
        status = core.start_episode(self.plant_fpar[i], self.model_fpar[i], self.ipar, self.angle_row, self.joints,
                                    self.base, self.flex, self.tip_v, self.inv_length, self.q[i], self.qd[i],
                                    self.tgt[i], self.ws[i], self.ms[i], self.tau_b[i], self.theta_hold[i],
                                    self.breaks[i], self.coefficients[i], self.ring[i], self.gains, self.settings,
                                    self.raw[i])
        if status != 0:
            raise RuntimeError(f"robot {i}: the baseline controller is singular at the start state")
        self.last_tau_b[i] = self.tau_b[i]

    # ---------------------------------------------------------------- step
    def step(self, actions: np.ndarray, active: np.ndarray) -> None:
        """Advance the robots with ``active[i]`` by one control period with ``actions`` (N, n_joints)
        (validated); fills ``raw`` and ``reward_inputs`` for them."""
        if self.breaks is None:  # no robot was ever reset
            raise RuntimeError(NOT_RUNNING_MESSAGE)
        if self.replanning.any():
            self._replan(active)
        status = core.core_step(np.ascontiguousarray(actions, dtype=float), active, self.plant_fpar,
                                self.model_fpar, self.ipar, self.D, self.free, self.angle_row, self.joints, self.base,
                                self.flex, self.tip_v, self.inv_length, self.q, self.qd, self.p, self.tgt, self.con,
                                self.cap, self.ws, self.ms, self.tau_b, self.last_tau_b, self.tau_applied,
                                self.theta_hold, self.breaks, self.coefficients, self.ring, self.gains, self.settings,
                                self.forces, self.contact, self.jac, self.piv, self.acc, self.reward_inputs, self.raw)
        if status == core.NOT_RUNNING:
            raise RuntimeError(NOT_RUNNING_MESSAGE)

    def _replan(self, active: np.ndarray) -> None:
        """The re-plans of the standoff missions due at the start of this period
        (``StandoffMission.apply``'s order; ``replan`` reads the readable mission's tracker and plan
        only), packed into the mission arrays before the core steps the period."""
        for i in np.flatnonzero(self.replanning & active & (self.ms[:, core.M_ENDED] == 0.0)):
            m, t = self.tasks[i].mission, float(self.ws[i, wk.W_T])
            if m.replan_due(t) and m.replan(t):
                ms = self.ms[i]
                ms[core.M_HOLD:core.M_HOLD + N_HOLD] = m.hold.packed
                ms[core.M_MATCH:core.M_MATCH + N_MATCH] = m.match.packed
                ms[core.M_ARRIVAL] = m.arrival_s
                ms[core.M_CAP_X:core.M_CAP_Y + 1] = m.capture_point

    # ---------------------------------------------------------------- readouts
    def ended(self) -> np.ndarray:
        return self.ms[:, core.M_ENDED] != 0.0

    def truncated(self) -> np.ndarray:
        return self.ms[:, core.M_TRUNCATED] != 0.0

    def t(self) -> np.ndarray:
        return self.ws[:, wk.W_T].copy()

    def phase(self) -> np.ndarray:
        return self.ms[:, core.M_PHASE].astype(np.int64)

    # robot i's scalars, without the arrays (the single env reads these every step)
    def ended_truncated(self, i: int) -> tuple[bool, bool]:
        ms = self.ms[i]
        return bool(ms[core.M_ENDED] != 0.0), bool(ms[core.M_TRUNCATED] != 0.0)

    def time(self, i: int) -> float:
        return float(self.ws[i, wk.W_T])

    def phase_of(self, i: int) -> int:
        return int(self.ms[i, core.M_PHASE])

    def failures(self) -> np.ndarray:
        """The failure code of every robot (object array of ``FAILURE_CODES`` entries or None)."""
        out = _FAILURE_BY_CODE[self.ws[:, wk.W_FAILURE].astype(np.int64)]
        out[(out == None) & self.truncated()] = FAILURE_CODES[-1]  # noqa: E711 - elementwise
        return out

    def failure(self, i: int) -> str | None:
        """The failure code of robot i (``FAILURE_CODES``), None while none."""
        code = int(self.ws[i, wk.W_FAILURE])
        if code != wk.FAIL_NONE:
            return _FAILURE_BY_CODE[code]
        return FAILURE_CODES[-1] if self.ms[i, core.M_TRUNCATED] != 0.0 else None

    def failure_detail(self, i: int) -> str | None:
        """The readable path's message for robot i's failure."""
        code = int(self.ws[i, wk.W_FAILURE])
        value, t = self.ws[i, wk.W_FAIL_VALUE], self.ws[i, wk.W_FAIL_T]
        cfg = self.config
        if code == wk.FAIL_FORCE:
            return (f"contact force {value:.1f} N above the limit {cfg.capture.max_contact_force_N:g} N at "
                    f"t = {t:.4f} s")
        if code == wk.FAIL_ESCAPED:
            reach = float(np.sum(self.tasks[i].mission.plant.params.length_m))
            return (f"target escaped: handle {value:.3f} m from joint 1, beyond the reach {reach:.3f} m + "
                    f"{cfg.capture.escape_margin_m:g} m at t = {t:.3f} s")
        if code == wk.FAIL_COLLISION:
            return collision_message(value, t)
        if code == wk.FAIL_TIMEOUT:
            return f"no grasp within {cfg.mission.capture_timeout_s:g} s of the planned arrival"
        if code == wk.FAIL_NOT_STABILISED and self.ms[i, core.M_DETUMBLE_ON] != 0.0:  # v1's phase 5
            q = self.q[i]
            return not_at_rest_message(float(self.qd[i, 2]), value, self.tasks[i].mission.plant.strain_energy(q))
        if code == wk.FAIL_NOT_STABILISED:
            return (f"not stabilised: a joint still turns at {value:.3g} rad/s after "
                    f"{cfg.mission.stabilise_duration_s:g} s (limit {cfg.mission.stabilised_joint_rate_rad_s:g} "
                    f"rad/s)")
        if code == wk.FAIL_DIVERGED:
            return DIVERGED_DETAILS.get((float(value), int(self.ms[i, core.M_STATUS])),
                                        "the simulation diverged") + f" at t = {t:.6f} s"
        if self.ms[i, core.M_TRUNCATED] != 0.0:
            return f"time limit {self.ms[i, core.M_TIME_LIMIT]:.3f} s reached"
        return None

    def sync_mission(self, i: int) -> None:
        """Write robot i's core state into its ``CaptureMission`` (world state and time, target,
        grasp, contact record, phase, failure), for readers of the mission: the renderer, users.
        The mission's history is not kept by the core (``metrics`` has the metrics)."""
        m = self.tasks[i].mission
        w, ws = m.world, self.ws[i]
        w.state = (self.q[i].copy(), self.qd[i].copy(), self.p[i].copy())
        w.t = float(ws[wk.W_T])
        w.target.pose = ws[wk.W_TX:wk.W_TX + 3].copy()
        w.target.velocity = ws[wk.W_TVX:wk.W_TVX + 3].copy()
        if ws[wk.W_GRASPED] and not w.grasped:
            cfg = w.target.config
            w.grasp_offset = ws[wk.W_OFFSET_X:wk.W_OFFSET_Y + 1].copy()
            w.robot = w.free_robot.with_payload(cfg.mass_kg, cfg.inertia_kgm2, w.grasp_offset)
            w.grasp_relative_angle = float(ws[wk.W_REL_ANGLE])
            w.grasped = True
        w.contact_force = ws[wk.W_FX:wk.W_FY + 1].copy()
        w._wheel_h = float(ws[wk.W_WHEEL_H])
        w.record.peak_contact_force_N = float(ws[wk.W_PEAK])
        w.record.impulse_Ns = float(ws[wk.W_IMPULSE])
        w.record.capture_time_s = float(ws[wk.W_CAPTURE_T])
        m.phase = Phase(int(self.ms[i, core.M_PHASE]))
        failed = int(ws[wk.W_FAILURE]) != wk.FAIL_NONE
        m.failure = self.failure_detail(i) if failed else None
        m.failure_code = self.failure(i) if failed else None

    def metrics(self, i: int) -> dict:
        """``CaptureMission.metrics`` of robot i from the running sums."""
        ms, ws = self.ms[i], self.ws[i]
        ring = self.ring[i, :int(ms[core.M_RING_N])]
        capture_t = ws[wk.W_CAPTURE_T]
        after = ring[:, 0] >= (capture_t if np.isfinite(capture_t) else np.inf)
        last = ring[:, 0] >= ms[core.M_LAST_T] - VIBRATION_WINDOW_S
        window = after & last
        n_track = ms[core.M_TRACK_N]
        return {
            "is_success": bool(ms[core.M_PHASE] == Phase.DONE),
            "peak_impact_force_N": float(ws[wk.W_PEAK]),
            "impulse_Ns": float(ws[wk.W_IMPULSE]),
            "max_base_attitude_dev_rad": float(ms[core.M_MAX_ATT]),
            "max_base_attitude_before_grasp_rad": float(ms[core.M_ATT_BEFORE]),
            "base_position_drift_m": float(np.hypot(ms[core.M_LAST_QX] - ms[core.M_Q0_X],
                                                    ms[core.M_LAST_QY] - ms[core.M_Q0_Y])),
            "tracking_rms_m": float(np.sqrt(ms[core.M_TRACK_SQ] / n_track)) if n_track > 0 else 0.0,
            "residual_vibration_J": float(np.mean(ring[window, 1])) if window.any() else float("nan"),
            "capture_time_s": float(capture_t),
            "control_effort_N2m2s": float(ms[core.M_EFFORT] * self.settings[core.S_PERIOD]),
            "duration_s": float(ms[core.M_LAST_T]),
        } | (self._detumble_metrics(i) if ms[core.M_DETUMBLE_ON] != 0.0 else {})

    def _detumble_metrics(self, i: int) -> dict:
        """``StandoffMission.metrics``' phase-5 entries of robot i."""
        ms, ws = self.ms[i], self.ws[i]
        return {"time_to_rest_s": float(ms[core.M_TIME_TO_REST]),
                "max_base_attitude_after_grasp_rad": float(ms[core.M_ATT_AFTER]) if np.isfinite(ws[wk.W_CAPTURE_T])
                else float("nan"),
                "peak_wheel_momentum_Nms": float(ms[core.M_PEAK_WHEEL]),
                "peak_detumble_joint_torque_Nm": float(ms[core.M_PEAK_DET_TAU]),
                "wheel_momentum_Nms": float(ws[wk.W_WHEEL_H])}

    def end_info(self, i: int) -> dict:
        """The end-of-episode info of robot i (``CaptureTask.end_info``)."""
        info = self.metrics(i)
        info["is_success"] = bool(self.ms[i, core.M_PHASE] == Phase.DONE and self.failure(i) is None)
        info["failure_detail"] = self.failure_detail(i)
        info["episode_parameters"] = self.params[i].as_dict()
        return info


#: failure code by the core's number (``W_FAILURE``: 0 none, then ``FAILURE_CODES`` from 1)
_FAILURE_BY_CODE = np.array([None, *FAILURE_CODES[:-1]], dtype=object)
NOT_RUNNING_MESSAGE = ("no episode is running for some robot (not reset yet, or it has ended): "
                       "call reset() before step()")
#: the residual-vibration metric averages the strain energy over the last second [s]
VIBRATION_WINDOW_S = 1.0
#: time comparisons of the mission (phase ends, time limit) tolerate this much round-off [s]
TIME_TOLERANCE_S = 1e-9
#: what a divergence of the core was, by (W_FAIL_VALUE, M_STATUS)
DIVERGED_DETAILS = {
    (wk.DIVERGED_NEWTON, 0): "SimulationDiverged: the AVF step failed even as 16 substeps",
    (wk.DIVERGED_CONTACT_STIFF, 0): "ContactTooStiff: contact too stiff for the substep contact.substep_s",
    (0.0, core.STATUS_SINGULAR_BASE): "LinAlgError: singular base or base-eliminated joint inertia",
    (0.0, core.STATUS_SINGULAR_TASK): "SingularConfigurationError: hand task singular",
}
