"""``FlexCaptureEnv``: the Gymnasium environment of the flexible space robot capturing a target.

One env step is one control period of the capture mission (``flexcapture_env.mission``: plant,
baseline controllers, phase machine); the env adds the policy's action, the observation, the
reward, episode randomisation and rendering. The default ``engine="compiled"`` steps the episode
in the batched compiled core (``envs.batched.BatchedCapture``, N = 1; one compiled call per
period); ``engine="reference"`` in the readable per-robot path, ``CaptureTask`` over a
``CaptureMission``, which the core is tested against. Both draw and plan each episode with
``CaptureTask.reset``, which the native vector env (``vector_env.FlexCaptureVectorEnv``) shares;
``reset_parameters`` checks the reset options. ``CaptureTask``, ``EnvOptions`` and those checks are
``envs.task``'s, the module below the env and its core.
"""
from __future__ import annotations

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from flexcapture_env.envs._observation_kernel import scale_row
from flexcapture_env.envs.batched import BatchedCapture
from flexcapture_env.envs.observation import OBS_BOUND
from flexcapture_env.envs.randomization import EpisodeParameters
from flexcapture_env.envs.rewards import INPUTS, RewardFunction

# the options and the per-robot path, from the module below the env and its core (``envs.task``);
# the names this module gave them before stay importable from here
from flexcapture_env.envs.task import FAILURE_CODES as FAILURE_CODES
from flexcapture_env.envs.task import PHASE_NAMES, RENDER_MODES, CaptureTask, EnvOptions
from flexcapture_env.envs.task import check_action as check_action
from flexcapture_env.envs.task import max_episode_steps_for as max_episode_steps_for
from flexcapture_env.envs.task import max_target_spin_rate_rad_s as max_target_spin_rate_rad_s
from flexcapture_env.envs.task import reset_parameters as reset_parameters
from flexcapture_env.envs.task import rigid_hand_start as rigid_hand_start
from flexcapture_env.mission import CaptureMission, Phase


# ------------------------------------------------------------------------------ the env
class FlexCaptureEnv(gym.Env):
    """A free-floating space robot with flexible links captures a target (paper phases): at rest
    (``FlexCapture-v0``, ``FlexCapturePaper-v0``) or drifting and tumbling (``FlexCaptureTumbling-v0``).

    ## Description
    A rigid base satellite carries a planar serial arm of flexible Euler-Bernoulli links
    (``FlexibleSpaceRobot``). At reset the mission observes the target's handle, plans a
    reactionless (or generalized-Jacobian) hand path to it and then runs: APPROACH (computed
    torque tracking), CAPTURE (hand impedance; the hand meets the handle with an impact, the grasp
    closes by the capture condition), STABILISE (hold the joints, damp the links), DONE or FAILED
    (``flexcapture_env.mission``). One env step is one control period of the mission
    (10 ms for ``three_link``, 2 ms for ``paper_2link``); the physics runs at ``physics_dt_s``
    under a zero-order hold. The policy acts on top of the baseline controller (residual RL) or
    alone (direct torques).

    ``FlexCaptureTumbling-v0`` (the non-cooperative task, ``flexcapture_env.registration``):
    ``FlexCapture-v0``'s robot, physics and scales, the target's spin magnitude drawn uniformly in
    [0, 100 deg/s] (random sign) and its drift within +-2 mm/s per axis, the target's motion
    observed (``observe_target_motion=True``). The baseline estimates the target's motion from
    noisy tracking (``target_tracking_noise``) and, for a handle faster than the grasp closes at,
    arrives at rest on a standoff outside the target's body, turns with the target down the
    handle's stem and creeps onto it (``mission``, ``planning.handle_matching``); the faster the
    spin, the harder the chase: ``python
    benchmarks/spin_sweep.py --task-episodes 100`` gives the curve (the README's "A tumbling
    target").

    ## Action space
    ``Box(-1, 1, (n_joints,), float32)``; values outside [-1, 1] are clipped. With tau_b the
    baseline torque and L the actuator limit ``config.control.torque_limit_Nm``:

    * ``action_mode="residual"`` (default): tau = clip(tau_b + residual_scale * L * a, -L, L);
      ``residual_scale`` (default 0.2) is the residual's full scale as a fraction of the limit.
      A zero action reproduces the baseline controller exactly. ``residual_phases`` (default
      None: all) lists the phases in which the residual acts (of ``"APPROACH"``, ``"CAPTURE"``,
      ``"STABILISE"``, the phase at the start of the step); in the others a = 0 (tau = tau_b,
      no effort). ``residual_min_spin_rate_rad_s`` (default 0: every episode) lets it act only
      in episodes whose target spins at least that fast at reset (|omega_T| >= the gate, the
      drawn or reset-option spin rate, which the observation's ``target_spin_rate`` shows); in
      the others the episode is the baseline's, whatever the action. A residual for the fast
      spins where the baseline fails, leaving it the targets it already captures.
    * ``action_mode="torque"``: tau = L * a, pure RL.

    A NaN or infinite action, a wrong shape or a non-numeric dtype raises ``ValueError``.

    ## Observation space
    ``Box(-1e4, 1e4, (19 + 5 n,), float32)`` (23 + 5 n with the target's motion), each physical
    quantity divided by a fixed scale (``observation.SCALES``) so entries are of order one (clipped
    to the bounds, NaN -> 0):

    | Num            | Observation                                          | Unit   | Scale     |
    |----------------|------------------------------------------------------|--------|-----------|
    | 0-1            | base position minus its start (x0, y0)               | m      | 0.01      |
    | 2              | base attitude minus its start                        | rad    | 0.05      |
    | 3-4            | base velocity                                        | m/s    | 0.005     |
    | 5              | base angular rate                                    | rad/s  | 0.05      |
    | 6 .. 5+n       | joint angles theta_i                                 | rad    | 1         |
    | next n         | joint rates                                          | rad/s  | 0.2       |
    | next n         | tip deflection of each link v_tip / L_i (strain gauge) | -    | 1e-3      |
    | next n         | tip deflection rate d(v_tip / L_i)/dt                | 1/s    | 0.1       |
    | next 2         | hand position minus the capture point                | m      | 0.1       |
    | next 2         | hand velocity                                        | m/s    | 0.05      |
    | next 2         | target handle minus hand position                    | m      | 0.1       |
    | next 2         | measured contact force on the hand (period mean)     | N      | 10        |
    | next 1         | grasp closed (0 / 1)                                 | -      | -         |
    | next 3         | phase one-hot: APPROACH, CAPTURE, STABILISE          | -      | -         |
    | next 1         | time left over the time limit, 1 -> 0                | -      | -         |
    | next n         | the baseline torque over the actuator limit          | -      | limit     |

    With ``observe_target_motion=True`` four more (after the grasp, of the held target):

    | Num            | Observation                                          | Unit   | Scale     |
    |----------------|------------------------------------------------------|--------|-----------|
    | next 1         | target angle minus its angle at reset                | rad    | 1         |
    | next 2         | inertial velocity of the target's handle point       | m/s    | 0.05      |
    | last 1         | the target's spin rate                               | rad/s  | 0.05      |

    (n = 3 joints: 34 entries, 38 with the target's motion - ``FlexCaptureTumbling-v0``; n = 2:
    29.) The relative pose of the handle is entries "target handle minus hand position" and the
    target angle; before the grasp the handle velocity is the target's point velocity
    v + omega x r, so a policy sees the handle's motion and the spin. The scales are ``observation.SCALES``;
    ``observation_scales`` overrides some of them (``FlexCapture-v0`` is registered with
    base_attitude 2e-3 rad and base_rate 5e-3 rad/s for three_link, its own baseline excursions; see
    ``flexcapture_env.registration``). ``obs_noise_std`` adds Gaussian noise of that std
    (in these units, so a noise of std x scale in physical units) to every measured entry (not
    the flags, phase, time and baseline torque), from ``np_random``; None (default) means 0.01
    when ``randomize`` else 0.

    ## Rewards
    A weighted sum of the terms in ``info["reward_terms"]`` (progress to the capture point, base
    attitude / position / rate, impact peak and over-threshold force, link strain energy, control
    effort, capture bonus, success bonus, failure penalty); weights ``reward_weights`` - defaults
    and reasoning in ``flexcapture_env.envs.rewards``.

    ## Starting state
    Base at the origin at rest, joints at ``robot.initial_joint_angles_rad``, links undeformed;
    the target with its handle drawn in a box around ``target.handle_position_m``, at rest by
    default or drifting and spinning (``target_velocity_range_m_s``, ``target_spin_rate_range_rad_s``;
    it then moves freely until the hand meets it, and the grasp keeps the momentum of robot +
    target: ``system_momentum()``); target mass and the plant's link stiffness and tip masses (vs.
    the controller's model) drawn per episode (``randomization``). ``randomize=False``: the
    config's nominal episode. ``reset(options={...})`` sets episode parameters directly (keys:
    handle_position_m, target_mass_scale, link_stiffness_scale, tip_mass_scale,
    target_velocity_m_s, target_spin_rate_rad_s; missing ones nominal, the target at rest):
    options that are not a dict raise ``TypeError``, a wrong key, type, shape or range
    ``ValueError`` naming the key (``reset_parameters``); the drift must stay below
    ``mission.approach_speed_m_s`` and the spin within ``max_target_spin_rate_rad_s(config)``
    (324 deg/s for three_link; ``target_spin_rate_range_rad_s`` too).

    ## Episode end
    *terminated* when the mission is DONE (captured and stabilised, ``info["is_success"]``) or
    FAILED; *truncated* at the mission's time limit (planned arrival, ``CaptureMission.arrival_s``,
    + capture timeout + stabilisation).
    ``info["failure"]``: ``force_limit`` (contact force over ``capture.max_contact_force_N``),
    ``escaped`` (target beyond the reach), ``collision`` (before the grasp the gripper touched the
    target's body or the last link crossed it: the body is no contact surface, only its handle
    is), ``timeout`` (no grasp within
    the capture timeout),
    ``not_stabilised`` (joints still moving after phase 5), ``diverged`` (the simulator or a
    controller broke down: ``SimulationDiverged``, ``ContactTooStiff``, a singular hand Jacobian),
    ``time_limit`` (truncated); None otherwise. The registered ``max_episode_steps`` covers the
    longest episode of the default options, so the env's own end comes first; with a higher
    ``control_frequency_hz`` or a wider ``target_position_range_m`` pass ``max_episode_steps``
    to ``gym.make`` (``capture_env.max_episode_steps_for(**kwargs)``, or -1 for none): a
    ``TimeLimit`` cut carries no metrics (``episode_metrics()`` gives them).

    ## Info
    Every step: ``t`` [s], ``phase`` (name), ``tau_baseline``, ``tau_applied`` [N m],
    ``reward_terms``, ``failure``. At the end of an episode also the mission metrics
    ``is_success``, ``peak_impact_force_N``, ``max_base_attitude_dev_rad``,
    ``base_position_drift_m``, ``tracking_rms_m``, ``residual_vibration_J``, ``capture_time_s``
    (NaN if no capture), ``control_effort_N2m2s``, ``duration_s``, ``impulse_Ns``, plus
    ``failure_detail`` (the mission's message) and ``episode_parameters``.

    ## Arguments (all ``gym.make`` kwargs)
    * ``config``: shipped config name, YAML path, dict or ``Config`` (default ``"three_link"``);
    * ``control_frequency_hz``, ``physics_dt_s``: override ``mission.control_period_s`` (as
      1 / f) and ``simulation.dt_s`` (None: the config's); the period must be a multiple of
      the step. ``FlexCapture-v0`` is registered with ``integrator="midpoint"`` and
      ``physics_dt_s=0.0025`` for ``three_link`` (four physics steps per control period;
      ``flexcapture_env.registration`` gives its accuracy against the AVF at 0.5 ms),
      ``FlexCapturePaper-v0`` with the config's AVF at 1 ms;
    * ``action_mode``, ``residual_scale``, ``residual_phases``, ``residual_min_spin_rate_rad_s``:
      above; ``reward_weights``: dict of term -> weight;
    * ``randomize`` (True), ``target_position_range_m`` (0.05, half-width per axis),
      ``target_mass_scale_range`` ((0.8, 1.25)), ``link_stiffness_scale_range`` ((0.9, 1.1)),
      ``tip_mass_scale_range`` ((0.9, 1.1)), ``target_velocity_range_m_s`` (0: at rest; half-width
      per axis of the target's velocity [m/s]), ``target_spin_rate_range_rad_s`` ((0, 0); (low,
      high) of the spin rate's magnitude, random sign): ``randomization``;
    * ``observe_target_motion`` (False): append the target's attitude, handle velocity and spin
      rate to the observation (``observation``; 4 entries);
    * ``target_tracking_noise`` (None: the baseline plans on the target's true state): (position
      std [m], angle std [rad]) of the baseline's phase-1 tracker, whose least-squares fit of
      10 s of pose samples at 10 Hz the intercept is planned on (``planning.target_estimation``;
      ``FlexCaptureTumbling-v0``: 2 mm, 0.5 deg);
    * ``obs_noise_std``, ``observation_scales`` (dict entry -> scale, also the references of
      the base costs of the reward): above;
    * ``render_mode`` (None, "rgb_array", "human"), ``render_deformation_scale`` (100: link
      bending drawn magnified), ``render_size`` ((640, 480) pixels): ``rendering``;
    * ``config_defaults``: {config name: {option: value}}, values of the options above for that
      config where they are not passed. The registered ids keep their settings here
      (``FlexCapture-v0``: ``{"three_link": {"integrator": "midpoint", "physics_dt_s": 0.0025,
      "observation_scales": ...}}``),
      so ``gym.make("flexcapture_env:FlexCapture-v0", config="paper_2link")`` runs paper_2link
      with its own step and scales, and an explicit ``physics_dt_s`` (even None: the config's)
      wins over them;
    * ``integrator``: the robot's integrator, ``"avf"`` or ``"midpoint"`` (None: the config's
      ``simulation.integrator``, ``avf`` in the shipped configs; ``flexcapture_env.sim.stepper``);
    * ``engine``: ``"compiled"`` (default) steps the episode in the batched compiled core
      (``envs.batched``: one compiled call per control period, this env is N = 1 of it);
      ``"reference"`` in the readable per-robot path (``CaptureTask`` over ``CaptureMission``),
      which the core is tested against (same observations, rewards and metrics to 1e-10 with
      either integrator). With the compiled engine ``env.unwrapped.mission`` is synced from the core when read
      (world state, phase, contact record; not the per-step ``history``).

    * ``mission_kind``: the baseline, ``"intercept"`` (default; v0's ``CaptureMission``, a target
      it cannot plan is redrawn) or ``"standoff"`` (v1's ``StandoffMission``: no redraw).

    An unknown kwarg raises ``TypeError`` naming the valid ones; invalid values ``ValueError``.

    ## Version history
    * v0 (this version): the paper's static target; ``engine`` (compiled core by default) since
      the batched core (the same episodes as before, to 1e-10). Since 2026-12-16 (before any
      release) ``FlexCapture-v0`` steps its physics with the projected midpoint rule at 2.5 ms
      instead of the AVF at 5 ms: momentum exact (1e-14 of its scale against 1.5e-9) and the
      baseline's metrics within 0.7 % of the AVF at 0.5 ms (the AVF at 5 ms: 1.0 %), at less
      cost per period. Results made before reproduce with ``integrator="avf",
      physics_dt_s=0.005``. The target-motion kwargs and ``observe_target_motion`` are new and
      off by default (the same episodes); so are ``residual_phases`` (default: every phase, as
      before) and ``residual_min_spin_rate_rad_s`` (default 0: every episode).
    * ``FlexCaptureTumbling-v0`` (2026-12-16, new): the tumbling target above; with its motion
      ranges at zero it reproduces ``FlexCapture-v0``'s baseline episodes (test). Before any
      release, the same day: the baseline matches the hand to a fast handle at the grasp, and
      the spin range went from [0, 20 deg/s] to [0, 60 deg/s] (the rest-to-rest baseline caught
      74 of the first 100 episodes of the old range, the matching one 79 of the new); then a
      matched capture's timeout counted from the end of the hand's relative approach (range
      [0, 120 deg/s], 81 of the first 100 captured); then the target's body became solid to the
      gripper and the last link (``collision``: the gripper had passed through the body's outline
      in nearly every capture from 8 deg/s, the last link in most from 40 deg/s), the matched
      baseline approaches from outside it and turns with the target, and the range went to
      [0, 100 deg/s].
    * ``FlexCaptureTumbling-v1`` (2026-12-20, new; v0 unchanged): v0's task drawn from its law
      alone - ``mission_kind="standoff"`` (``standoff_mission``): nothing is redrawn, the baseline
      never gives up (the standoff circle outside the swept disc, the hand round it, a hold until
      the stem comes round, re-plans on the running tracker's estimate), its hand follows the plan
      by the capture impedance from t = 0 with the base attitude held (the reactionless capture
      law; the match ends 2 mm from the handle), and phase 5 brings the stack to rest with the
      base's reaction wheel (``DONE`` only at rest: new ``info`` entries ``time_to_rest_s``,
      ``max_base_attitude_after_grasp_rad``, ``peak_wheel_momentum_Nms``,
      ``peak_detumble_joint_torque_Nm``, ``wheel_momentum_Nms``). Every id's ``info`` gains
      ``max_base_attitude_before_grasp_rad`` (v0's numbers unchanged).
    """

    metadata = {"render_modes": list(RENDER_MODES), "render_fps": 25}

    def __init__(self, render_mode: str | None = None, **kwargs):
        self.options = EnvOptions.from_kwargs({"render_mode": render_mode, **kwargs})
        self.render_mode = self.options.render_mode
        if self.options.engine == "compiled":
            self._core = BatchedCapture(self.options, 1)
            self.task = self._core.tasks[0]
        else:
            self._core = None
            self.task = CaptureTask(self.options)
        self.config = self.task.config
        n = self.task.n_joints
        self.action_space = spaces.Box(-1.0, 1.0, shape=(n,), dtype=np.float32)
        self.layout = self.task.layout
        self.observation_space = spaces.Box(-OBS_BOUND, OBS_BOUND, shape=(self.layout.size,), dtype=np.float32)
        self.reward_function = RewardFunction(self.options.reward_weights, self.task.period,
                                              self.config.capture.max_contact_force_N,
                                              self.options.observation_scales)
        self._raw = np.zeros(self.layout.size)
        self._noisy = self.layout.noisy.astype(float)
        self._reward_row = np.zeros((1, len(INPUTS)))
        self._active = np.ones(1, dtype=bool)
        self._renderer = None
        self.metadata = dict(self.metadata, render_fps=self._render_fps())

    def _render_fps(self) -> int:
        return max(1, int(round(1.0 / self.config.mission.control_period_s)))

    # ---------------------------------------------------------------- accessors
    @property
    def mission(self) -> CaptureMission | None:
        """The current episode's mission (its ``world``, ``plan``, ``history``). With the compiled
        engine the world's state, the phase and the contact record are those of the core, synced on
        access; the ``history`` is kept by the reference engine only (``episode_metrics()`` holds the
        metrics either way)."""
        if self._core is not None and self.task.mission is not None:
            self._core.sync_mission(0)
        return self.task.mission

    @property
    def baseline_torque(self) -> np.ndarray:
        """The baseline controller's torque [N m] for the next step (zeros once the episode ended)."""
        tau = self._core.tau_b[0] if self._core is not None else self.task.tau_baseline
        return np.array(tau, dtype=float)

    @property
    def episode_parameters(self) -> EpisodeParameters | None:
        return self.task.params

    def system_momentum(self) -> np.ndarray:
        """(p_x [kg m/s], p_y [kg m/s], L_z [kg m^2/s]) of robot + target (after the grasp: robot
        with the grasped payload), about the inertial origin. Constant without actions' external
        effects: the joint torques are internal, so it stays at its reset value through the
        approach, the impact and the grasp (the integrator's momentum conservation)."""
        mission = self.mission  # synced from the core
        if mission is None:
            raise RuntimeError("call reset() first")
        return mission.world.total_momentum()

    def episode_metrics(self) -> dict:
        """The current episode's metrics so far (the end-of-episode info)."""
        if self.task.mission is None:
            raise RuntimeError("call reset() first")
        return self._core.end_info(0) if self._core is not None else self.task.end_info()

    # ---------------------------------------------------------------- gym API
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if self._core is not None:
            core = self._core
            core.reset_robot(0, self.np_random, options)
            obs = self._scaled(core.raw[0])
            info = {"t": 0.0, "phase": PHASE_NAMES[core.phase_of(0)], "tau_baseline": core.tau_b[0].copy(),
                    "episode_parameters": self.task.params.as_dict()}
        else:
            self.task.reset(self.np_random, options)
            obs = self._observe()
            info = {"t": self.task.mission.t, "phase": Phase(self.task.mission.phase).name,
                    "tau_baseline": self.task.tau_baseline.copy(), "episode_parameters": self.task.params.as_dict()}
        if self.render_mode == "human":
            self.render()
        return obs, info

    def step(self, action):
        a = self.task.check_action(action)
        if self._core is not None:
            return self._step_compiled(a)
        task = self.task
        task.step(a, self._reward_row[0])
        terms, total = self.reward_function.evaluate(self._reward_row)
        reward = float(total[0])
        obs = self._observe()
        info = {"t": task.mission.t, "phase": Phase(task.mission.phase).name,
                "tau_baseline": task.last_tau_baseline.copy(),
                "tau_applied": task.tau_applied.copy(), "reward_terms": {k: float(v[0]) for k, v in terms.items()},
                "failure": task.failure}
        terminated = task.ended and not task.truncated
        truncated = task.truncated
        if task.ended:
            info.update(task.end_info())
        if self.render_mode == "human":
            self.render()
        return obs, reward, terminated, truncated, info

    def _step_compiled(self, a: np.ndarray):
        core = self._core
        core.step(a[None, :], self._active)  # raises if no episode is running
        terms, total = self.reward_function.evaluate(core.reward_inputs)
        obs = self._scaled(core.raw[0])
        ended, truncated = core.ended_truncated(0)
        info = {"t": core.time(0), "phase": PHASE_NAMES[core.phase_of(0)],
                "tau_baseline": core.last_tau_b[0].copy(), "tau_applied": core.tau_applied[0].copy(),
                "reward_terms": {k: float(v[0]) for k, v in terms.items()}, "failure": core.failure(0)}
        if ended:
            info.update(core.end_info(0))
        if self.render_mode == "human":
            self.render()
        return obs, float(total[0]), ended and not truncated, truncated, info

    def _scaled(self, raw: np.ndarray) -> np.ndarray:
        std = self.options.noise_std
        if self._core is None:  # the readable path: the layout's numpy law
            return self.layout.scale(raw, std, self.np_random if std > 0 else None)
        # its compiled twin (one call instead of ~10 small numpy operations), the same draw
        noise = self.np_random.standard_normal(raw.shape) if std > 0 else raw
        out = np.empty(raw.shape[0], dtype=np.float32)
        scale_row(raw, self.layout.inv_scale, self._noisy, std, noise, OBS_BOUND, out)
        return out

    def _observe(self) -> np.ndarray:
        self.task.raw_observation(self._raw)
        return self._scaled(self._raw)

    def render(self):
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode='rgb_array' or 'human'")
            return None
        if self.task.mission is None:
            raise RuntimeError("call reset() before render()")
        if self._renderer is None:
            from flexcapture_env.envs.rendering import CaptureRenderer

            self._renderer = CaptureRenderer(self.config, size=self.options.render_size,
                                             deformation_scale=self.options.render_deformation_scale,
                                             human=self.render_mode == "human", fps=self.metadata["render_fps"])
        tau = self._core.tau_applied[0] if self._core is not None else self.task.tau_applied
        frame = self._renderer.draw(self.mission, tau)
        return frame if self.render_mode == "rgb_array" else None

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        super().close()
