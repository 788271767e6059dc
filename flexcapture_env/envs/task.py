"""The env's options and its readable per-robot path: ``EnvOptions`` (every ``gym.make`` kwarg,
validated), ``CaptureTask`` (one robot's mission, action mapping, raw observation and reward inputs)
and the checks of reset options and actions.

``FlexCaptureEnv`` (``envs.capture_env``) steps an episode in the batched compiled core
(``envs.batched.BatchedCapture``) or, with ``engine="reference"``, in a ``CaptureTask``; the core
draws and plans each episode with ``CaptureTask.reset`` and is tested against it, and the native
vector env (``vector_env.FlexCaptureVectorEnv``) shares both. This module sits below the three, so
each imports it and none imports another's caller.
"""
from __future__ import annotations

import dataclasses
import math
import os
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from flexcapture_env.config import Config, load_config
from flexcapture_env.control.capture import SingularConfigurationError
from flexcapture_env.control.model_error import estimated_model
from flexcapture_env.envs.observation import ObservationLayout, resolve_scales
from flexcapture_env.envs.randomization import (
    DEFAULT_LINK_STIFFNESS_SCALE_RANGE,
    DEFAULT_TARGET_MASS_SCALE_RANGE,
    DEFAULT_TARGET_POSITION_RANGE_M,
    DEFAULT_TARGET_SPIN_RATE_RANGE_RAD_S,
    DEFAULT_TARGET_VELOCITY_RANGE_M_S,
    DEFAULT_TIP_MASS_SCALE_RANGE,
    MISSION_KINDS,
    EpisodeParameters,
    MissionFactory,
    RandomizationRanges,
)
from flexcapture_env.envs.rewards import COL
from flexcapture_env.mission import (
    INTERCEPT_MAX_WAIT_S,
    MIN_APPROACH_S,
    MISSION_FAILURE_CODES,
    CaptureMission,
    Phase,
    aim_offset_m,
    intercept_horizon_s,
)
from flexcapture_env.naming import quote_with_hints
from flexcapture_env.planning.handle_matching import overrun_bound_s
from flexcapture_env.planning.standoff import HOLD_SETTLE_S
from flexcapture_env.planning.target_estimation import TrackingSensor
from flexcapture_env.sim.capture import ContactTooStiff
from flexcapture_env.sim.stepper import INTEGRATORS, SimulationDiverged
from flexcapture_env.standoff_mission import REPLAN_SLACK_S

#: failure codes of the env besides the mission's: the physics or a controller broke down; truncated
#: at the mission's time limit
DIVERGED, TIME_LIMIT = "diverged", "time_limit"
#: short failure codes in ``info["failure"]``: the mission's (``MISSION_FAILURE_CODES``), then the env's
FAILURE_CODES = (*MISSION_FAILURE_CODES, DIVERGED, TIME_LIMIT)
#: exceptions of the physics / controllers that end an episode with failure "diverged"
DIVERGENCE_ERRORS = (SimulationDiverged, ContactTooStiff, SingularConfigurationError, np.linalg.LinAlgError,
                     FloatingPointError)
ACTION_MODES = ("residual", "torque")
#: the phases an env step can run in, where ``residual_phases`` may let the residual act
RESIDUAL_PHASES = ("APPROACH", "CAPTURE", "STABILISE")
#: how the env steps its episode: the batched compiled core (``envs.batched``) or the readable
#: per-robot path it is tested against (``CaptureTask`` over ``CaptureMission``)
ENGINES = ("compiled", "reference")
RENDER_MODES = ("human", "rgb_array")
DEFAULT_RESIDUAL_SCALE = 0.2
#: observation noise std (in observation units) of a randomised episode when obs_noise_std is None
DEFAULT_RANDOMIZED_NOISE_STD = 0.01
METRIC_KEYS = ("is_success", "peak_impact_force_N", "max_base_attitude_dev_rad", "max_base_attitude_before_grasp_rad",
               "base_position_drift_m",
               "tracking_rms_m", "residual_vibration_J", "capture_time_s", "control_effort_N2m2s",
               "duration_s", "impulse_Ns")
RESET_OPTION_KEYS = tuple(f.name for f in dataclasses.fields(EpisodeParameters))
#: options that ``config_defaults`` cannot set (they choose the config, or are always given)
_NOT_CONFIG_DEFAULTS = ("config", "config_defaults", "render_mode")
#: the phase names by value (``mission.Phase``)
PHASE_NAMES = tuple(p.name for p in Phase)


# ------------------------------------------------------------------------------ options
@dataclass(frozen=True)
class EnvOptions:
    """Every ``gym.make`` kwarg of the env (see ``FlexCaptureEnv``), validated."""

    config: object = "three_link"
    control_frequency_hz: float | None = None
    physics_dt_s: float | None = None
    integrator: str | None = None
    action_mode: str = "residual"
    residual_scale: float = DEFAULT_RESIDUAL_SCALE
    #: the phases (names of ``RESIDUAL_PHASES``) in which the residual acts; None: all of them
    residual_phases: object = None
    #: the residual acts only in episodes whose target spins at least this fast at reset
    #: (|omega_T|, rad/s); in the others a = 0 throughout. 0: every episode
    residual_min_spin_rate_rad_s: float = 0.0
    reward_weights: Mapping | None = None
    randomize: bool = True
    target_position_range_m: object = DEFAULT_TARGET_POSITION_RANGE_M
    target_mass_scale_range: tuple = DEFAULT_TARGET_MASS_SCALE_RANGE
    link_stiffness_scale_range: tuple = DEFAULT_LINK_STIFFNESS_SCALE_RANGE
    tip_mass_scale_range: tuple = DEFAULT_TIP_MASS_SCALE_RANGE
    target_velocity_range_m_s: object = DEFAULT_TARGET_VELOCITY_RANGE_M_S
    target_spin_rate_range_rad_s: tuple = DEFAULT_TARGET_SPIN_RATE_RANGE_RAD_S
    observe_target_motion: bool = False
    #: the baseline's target tracker in phase 1: None (exact) or (position std [m], angle std [rad])
    target_tracking_noise: object = None
    obs_noise_std: float | None = None
    observation_scales: Mapping | None = None
    render_mode: str | None = None
    render_deformation_scale: float = 100.0
    render_size: tuple = (640, 480)
    engine: str = "compiled"
    #: the baseline mission (``randomization.MISSION_KINDS``): v0's "intercept" (an unplannable draw is
    #: redrawn) or v1's "standoff" (``standoff_mission``: never gives up, re-plans, reactionless chase,
    #: phase 5 brought to rest; nothing is redrawn)
    mission_kind: str = "intercept"
    #: config name -> {option: value}: the options' values for that config where the caller does not
    #: give them (a registered id's own settings, which must not follow another config)
    config_defaults: Mapping | None = None

    @classmethod
    def valid_names(cls) -> tuple[str, ...]:
        return tuple(f.name for f in dataclasses.fields(cls))

    @classmethod
    def from_kwargs(cls, kwargs: Mapping, owner: str = "FlexCaptureEnv") -> EnvOptions:
        valid = cls.valid_names()
        unknown = [k for k in kwargs if k not in valid]
        if unknown:
            raise TypeError(f"{owner}: unknown keyword argument(s) {quote_with_hints(unknown, valid)}; "
                            f"valid ones: {', '.join(valid)}")
        opts = cls(**kwargs)
        defaults = opts._defaults_for_config()
        given = {k: v for k, v in defaults.items() if k not in kwargs}
        if given:
            opts = dataclasses.replace(opts, **given)
        opts._validate()
        return opts

    def _defaults_for_config(self) -> Mapping:
        """``config_defaults`` of this config's name ({} if none), checked."""
        if not self.config_defaults:
            return {}
        if not isinstance(self.config_defaults, Mapping):
            raise TypeError(f"config_defaults must be a dict of config name -> {{option: value}}, got "
                            f"{self.config_defaults!r}")
        settable = tuple(n for n in self.valid_names() if n not in _NOT_CONFIG_DEFAULTS)
        for name, options in self.config_defaults.items():
            if not isinstance(options, Mapping):
                raise TypeError(f"config_defaults[{name!r}] must be a dict of option -> value, got {options!r}")
            wrong = [k for k in options if k not in settable]
            if wrong:
                raise ValueError(f"config_defaults[{name!r}]: {', '.join(map(repr, wrong))} cannot be set per config; "
                                 f"these can: {', '.join(settable)}")
        return self.config_defaults.get(self._load_config().name, {})

    def _load_config(self) -> Config:
        spec = self.config
        if isinstance(spec, Config):
            return spec
        if isinstance(spec, (str, os.PathLike, Mapping)):
            return load_config(spec)
        raise ValueError(f"config must be a config name, a path to a YAML file, a dict or a Config, got "
                         f"{type(spec).__name__}")

    def _validate(self) -> None:
        if self.action_mode not in ACTION_MODES:
            raise ValueError(f"action_mode must be one of {ACTION_MODES}, got {self.action_mode!r}")
        if self.mission_kind not in MISSION_KINDS:
            raise ValueError(f"mission_kind must be one of {MISSION_KINDS}, got {self.mission_kind!r}")
        if self.engine not in ENGINES:
            raise ValueError(f"engine must be one of {ENGINES}, got {self.engine!r}")
        if self.integrator is not None and self.integrator not in INTEGRATORS:
            raise ValueError(f"integrator must be None (the config's) or one of {INTEGRATORS}, got {self.integrator!r}")
        if not (isinstance(self.residual_scale, (int, float)) and np.isfinite(self.residual_scale)
                and 0 < self.residual_scale <= 2):
            raise ValueError(f"residual_scale must be a fraction of the torque limit in (0, 2], got "
                             f"{self.residual_scale!r}")
        self.residual_phase_mask()  # validates residual_phases
        gate = self.residual_min_spin_rate_rad_s
        if not (isinstance(gate, (int, float)) and not isinstance(gate, bool) and np.isfinite(gate) and gate >= 0):
            raise ValueError(f"residual_min_spin_rate_rad_s must be a spin rate >= 0 [rad/s] (0: the residual acts in "
                             f"every episode), got {gate!r}")
        if gate > 0 and self.action_mode != "residual":
            raise ValueError(f"residual_min_spin_rate_rad_s applies to action_mode='residual' only, not "
                             f"{self.action_mode!r}")
        if not isinstance(self.randomize, (bool, np.bool_)):
            raise ValueError(f"randomize must be True or False, got {self.randomize!r}")
        if not isinstance(self.observe_target_motion, (bool, np.bool_)):
            raise ValueError(f"observe_target_motion must be True or False, got {self.observe_target_motion!r}")
        self.tracking_sensor()  # validates target_tracking_noise
        if self.obs_noise_std is not None and not (isinstance(self.obs_noise_std, (int, float))
                                                   and np.isfinite(self.obs_noise_std) and self.obs_noise_std >= 0):
            raise ValueError(f"obs_noise_std must be None or a number >= 0, got {self.obs_noise_std!r}")
        resolve_scales(self.observation_scales)
        if self.render_mode is not None and self.render_mode not in RENDER_MODES:
            raise ValueError(f"render_mode must be None or one of {RENDER_MODES}, got {self.render_mode!r}")
        if not (isinstance(self.render_deformation_scale, (int, float)) and self.render_deformation_scale >= 0):
            raise ValueError(f"render_deformation_scale must be a number >= 0, got {self.render_deformation_scale!r}")
        try:
            w, h = (int(v) for v in self.render_size)
        except (TypeError, ValueError):
            raise ValueError(f"render_size must be (width, height) in pixels, got {self.render_size!r}") from None
        if not (16 <= w <= 4096 and 16 <= h <= 4096):
            raise ValueError(f"render_size must be (width, height) in 16..4096 pixels, got {self.render_size!r}")
        for name in ("control_frequency_hz", "physics_dt_s"):
            value = getattr(self, name)
            if value is not None and not (isinstance(value, (int, float)) and np.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be None or a positive number, got {value!r}")
        self.ranges()  # validates the ranges

    def residual_phase_mask(self) -> int:
        """``residual_phases`` as a bit mask over ``mission.Phase`` values (bit p: the residual acts in
        phase p); ValueError for an unknown or repeated name, an empty list, or phases in torque mode."""
        if self.residual_phases is None:
            return sum(1 << Phase[name] for name in RESIDUAL_PHASES)
        names = [self.residual_phases] if isinstance(self.residual_phases, str) else self.residual_phases
        try:
            names = [str(n).upper() for n in names]
        except TypeError:
            raise ValueError(f"residual_phases must be None or a list of phase names from {RESIDUAL_PHASES}, "
                             f"got {self.residual_phases!r}") from None
        if self.action_mode != "residual":
            raise ValueError(f"residual_phases applies to action_mode='residual' only, not {self.action_mode!r}")
        unknown = [n for n in names if n not in RESIDUAL_PHASES]
        if not names or unknown or len(set(names)) < len(names):
            why = f"unknown {quote_with_hints(unknown, RESIDUAL_PHASES)}" if unknown else \
                "no phase" if not names else "a repeated phase"
            raise ValueError(f"residual_phases: {why}; give a list of phase names from {RESIDUAL_PHASES} "
                             f"(or None for all), got {self.residual_phases!r}")
        return sum(1 << Phase[name] for name in names)

    def ranges(self) -> RandomizationRanges:
        return RandomizationRanges(self.target_position_range_m, self.target_mass_scale_range,
                                   self.link_stiffness_scale_range, self.tip_mass_scale_range,
                                   self.target_velocity_range_m_s, self.target_spin_rate_range_rad_s)

    def tracking_sensor(self) -> TrackingSensor | None:
        """The baseline's phase-1 target tracker of ``target_tracking_noise`` (None: exact)."""
        if self.target_tracking_noise is None:
            return None
        try:
            position, angle = (float(v) for v in self.target_tracking_noise)
            return TrackingSensor(position, angle)
        except (TypeError, ValueError) as err:
            raise ValueError(f"target_tracking_noise must be None (exact tracking) or (position std [m], angle std "
                             f"[rad]), both >= 0, got {self.target_tracking_noise!r} ({err})") from None

    @property
    def noise_std(self) -> float:
        if self.obs_noise_std is not None:
            return float(self.obs_noise_std)
        return DEFAULT_RANDOMIZED_NOISE_STD if self.randomize else 0.0

    def resolve_config(self) -> Config:
        """The config with the control-period and physics-step overrides, checked for the mission."""
        cfg = self._load_config()
        if cfg.control is None or cfg.target is None:
            raise ValueError(f"{cfg.source}: the env needs a config with 'control' and 'target' sections")
        if self.control_frequency_hz is not None:
            cfg = dataclasses.replace(cfg, mission=dataclasses.replace(
                cfg.mission, control_period_s=1.0 / float(self.control_frequency_hz)))
        if self.physics_dt_s is not None:
            cfg = dataclasses.replace(cfg, simulation=dataclasses.replace(cfg.simulation,
                                                                          dt_s=float(self.physics_dt_s)))
        if self.integrator is not None:
            cfg = dataclasses.replace(cfg, simulation=dataclasses.replace(cfg.simulation, integrator=self.integrator))
        dt, period = cfg.simulation.dt_s, cfg.mission.control_period_s
        n_sub = int(round(period / dt))
        if n_sub < 1 or abs(n_sub * dt - period) > 1e-9:
            raise ValueError(f"the control period {period:g} s (control_frequency_hz = {1 / period:g}) must be a "
                             f"whole multiple of the physics step {dt:g} s (physics_dt_s); e.g. control_frequency_hz "
                             f"= {1 / (max(n_sub, 1) * dt):g}")
        return cfg


def rigid_hand_start(config: Config) -> np.ndarray:
    """The hand's start (x, y) [m] from the undeformed kinematics (no kernel call)."""
    robot = config.robot
    p = np.asarray(robot.base.joint1_mount_m, dtype=float).copy()
    angle = 0.0
    for link, theta in zip(robot.links, robot.initial_joint_angles_rad):
        angle += theta
        p += link.length_m * np.array([math.cos(angle), math.sin(angle)])
    return p


def time_limit_bound_s(config: Config, position_range_m=(0.0, 0.0), ranges: RandomizationRanges | None = None) -> float:
    """Upper bound of ``CaptureMission.time_limit_s`` over the handle box (the planned duration
    from the hand's start to the farthest corner, plus capture timeout and stabilisation); with
    ``ranges`` of a moving target, the latest intercept at the fastest drift
    (``mission.intercept_horizon_s`` plus ``INTERCEPT_MAX_WAIT_S``) where that is longer, plus
    the latest end of a handle match after it (``handle_matching.overrun_bound_s``)."""
    m = config.mission
    hand0 = rigid_hand_start(config)
    half = np.broadcast_to(np.asarray(position_range_m, dtype=float), (2,))
    centre = np.asarray(config.target.handle_position_m, dtype=float)
    c = abs(aim_offset_m(config))
    far = max(float(np.hypot(*(centre + np.array([sx, sy]) * half - hand0))) for sx in (-1, 1) for sy in (-1, 1))
    approach = max((far + c) / m.approach_speed_m_s, MIN_APPROACH_S)
    moving = ranges is not None and (max(ranges.target_velocity_range_m_s) > 0.0
                                     or ranges.target_spin_rate_range_rad_s[1] > 0.0)
    if moving:
        drift = float(np.hypot(*ranges.target_velocity_range_m_s))
        if drift >= m.approach_speed_m_s:
            raise ValueError(f"{config.source}: target_velocity_range_m_s {ranges.target_velocity_range_m_s} allows "
                             f"a drift of {drift:.4g} m/s, at least the approach speed {m.approach_speed_m_s:g} m/s: "
                             f"the baseline would give up on such targets (no bounded intercept); narrow the range")
        approach = max(approach, intercept_horizon_s(config, far + m.match_standoff_m, drift) + INTERCEPT_MAX_WAIT_S)
        if m.capture_controller == "impedance" and m.match_duration_s > 0:  # a matched arrival is later
            approach += overrun_bound_s(m.match_duration_s, m.match_blend_s)
    return approach + m.capture_timeout_s + m.stabilise_duration_s


def standoff_time_limit_bound_s(config: Config, position_range_m=(0.0, 0.0),
                                ranges: RandomizationRanges | None = None) -> float:
    """Upper bound of ``StandoffMission.time_limit_s`` (``mission_kind="standoff"``): v0's bound
    (:func:`time_limit_bound_s`: the targets it meets by the intercept) where that is longer, else
    the standoff plan's latest meeting - the entry line to the circle's farthest point, half the
    circle round at the approach speed, the settling, one turn of the slowest target it matches
    (a handle faster than ``capture.max_relative_speed_m_s`` at the fastest drift d:
    |omega| >= (v_max - d) / |o|) - plus the match's overrun, ``REPLAN_SLACK_S``, the timeout and
    the stabilisation."""
    v0 = time_limit_bound_s(config, position_range_m, ranges)
    if ranges is None or ranges.target_spin_rate_range_rad_s[1] == 0.0:
        return v0
    m = config.mission
    half = np.broadcast_to(np.asarray(position_range_m, dtype=float), (2,))
    hand0 = rigid_hand_start(config)
    centre = np.asarray(config.target.handle_position_m, dtype=float) - np.asarray(config.target.handle_offset_m)
    offset = float(np.hypot(*config.target.handle_offset_m))
    radius = offset + m.match_standoff_m
    drift = float(np.hypot(*ranges.target_velocity_range_m_s))
    far = float(np.hypot(*(np.abs(centre - hand0) + half + offset))) + radius
    slowest = (config.capture.max_relative_speed_m_s - drift) / offset
    if slowest <= 0.0:
        raise ValueError(f"{config.source}: a drift of {drift:.4g} m/s alone is faster than the grasp closes at "
                         f"({config.capture.max_relative_speed_m_s:g} m/s): the standoff plan needs a spin; narrow "
                         f"target_velocity_range_m_s")
    wait = (far + math.pi * radius) / m.approach_speed_m_s + HOLD_SETTLE_S + 2.0 * math.pi / slowest
    standoff = wait + overrun_bound_s(m.match_duration_s, m.match_blend_s) + REPLAN_SLACK_S + m.capture_timeout_s + \
        m.stabilise_duration_s
    return max(v0, standoff)


def max_episode_steps_for(options: EnvOptions | None = None, **kwargs) -> int:
    """Steps that cover the longest episode of these options (for the registered TimeLimit)."""
    opts = options if options is not None else EnvOptions.from_kwargs(kwargs)
    cfg = opts.resolve_config()
    ranges = opts.ranges()
    half = ranges.target_position_range_m if opts.randomize else (0.0, 0.0)
    bound_of = standoff_time_limit_bound_s if opts.mission_kind == "standoff" else time_limit_bound_s
    bound = bound_of(cfg, half, ranges if opts.randomize else None)
    return int(math.ceil(bound / cfg.mission.control_period_s)) + 1


# ------------------------------------------------------------------------------ reset options
def max_target_spin_rate_rad_s(config: Config) -> float:
    """The fastest target spin |omega| [rad/s] the env accepts (reset options and
    ``target_spin_rate_range_rad_s``): the world checks the gripper and the last link against the
    target's body at the start of every control period (``sim.capture.CaptureWorld._check_collision``;
    after every physics step only near the handle), and between two checks the body's farthest point
    (a corner, or the handle) moves |omega| r x the control period. Up to the gripper's radius
    (``contact.gripper_radius_m``) per check, a body that reaches the gripper is seen before it has
    passed it; faster, it can pass through the gripper unseen and the capture model no longer holds.
    three_link: 20 mm / (0.354 m x 10 ms) = 5.66 rad/s (324 deg/s; ``FlexCaptureTumbling-v0`` draws up
    to 100 deg/s); paper_2link, at 2 ms: 47 rad/s."""
    target = config.target
    reach = max(0.5 * math.hypot(*target.size_m), math.hypot(*target.handle_offset_m) + target.handle_radius_m)
    return config.contact.gripper_radius_m / (reach * config.mission.control_period_s)


def _numbers(key: str, value, shape: tuple[int, ...], what: str) -> np.ndarray:
    """``value`` as finite floats of ``shape``; ValueError naming ``key`` and ``what`` it must be."""
    arr = None
    if not isinstance(value, (str, bytes, bool, np.bool_)):
        try:
            arr = np.asarray(value, dtype=float)
        except (TypeError, ValueError):
            arr = None
    if arr is None or arr.shape != shape or not np.all(np.isfinite(arr)):
        raise ValueError(f"reset options: {key} must be {what}, got {value!r}")
    return arr


def reset_parameters(options, config: Config) -> EpisodeParameters | None:
    """The episode parameters of ``reset(options=...)``, checked: None for no options (or {});
    ``TypeError`` for options that are not a mapping, ``ValueError`` naming the key for an unknown
    key or a value of the wrong type, shape or range. Missing keys take the config's nominal values
    (the target at rest)."""
    if options is None:
        return None
    if not isinstance(options, Mapping):
        raise TypeError(f"reset options must be a dict of episode parameters (keys: {', '.join(RESET_OPTION_KEYS)}) "
                        f"or None, got {type(options).__name__} {options!r}; e.g. "
                        f"reset(options={{'target_spin_rate_rad_s': 0.5}})")
    if not options:
        return None
    unknown = [k for k in options if k not in RESET_OPTION_KEYS]
    if unknown:
        names = quote_with_hints([str(k) for k in unknown], RESET_OPTION_KEYS)
        raise ValueError(f"reset options: unknown key(s) {names}; valid keys: {', '.join(RESET_OPTION_KEYS)}")
    n = config.robot.n_links
    base = dataclasses.asdict(EpisodeParameters.nominal(config))
    for key, value in options.items():
        if key == "handle_position_m":
            xy = _numbers(key, value, (2,), "(x, y) [m], the handle's inertial position (finite)")
            base[key] = (float(xy[0]), float(xy[1]))
        elif key in ("link_stiffness_scale", "tip_mass_scale"):
            what = "Young's modulus" if key == "link_stiffness_scale" else "tip mass"
            factors = _numbers(key, value, (n,), f"{n} factors > 0 (one per link) on the plant's {what}")
            if np.any(factors <= 0):
                raise ValueError(f"reset options: {key} must be {n} factors > 0 (one per link) on the plant's "
                                 f"{what}, got {value!r}")
            base[key] = tuple(float(f) for f in factors)
        elif key == "target_mass_scale":
            scale = float(_numbers(key, value, (), "a factor > 0 on the target's mass and inertia"))
            if scale <= 0:
                raise ValueError(f"reset options: target_mass_scale must be a factor > 0 on the target's mass and "
                                 f"inertia, got {value!r}")
            base[key] = scale
        elif key == "target_velocity_m_s":
            v = _numbers(key, value, (2,), "(vx, vy) [m/s], the target's centre-of-mass velocity (finite)")
            speed, limit = float(np.hypot(*v)), config.mission.approach_speed_m_s
            if speed >= limit:  # as time_limit_bound_s refuses such a target_velocity_range_m_s
                raise ValueError(f"reset options: target_velocity_m_s {tuple(v.tolist())} is a drift of {speed:.4g} "
                                 f"m/s, at least the approach speed mission.approach_speed_m_s = {limit:g} m/s: the "
                                 f"hand could not catch the target (no bounded intercept); give |v| < {limit:g} m/s")
            base[key] = (float(v[0]), float(v[1]))
        else:  # target_spin_rate_rad_s
            omega = float(_numbers(key, value, (), "a spin rate [rad/s] (a finite number, either sign)"))
            limit = max_target_spin_rate_rad_s(config)
            if abs(omega) > limit:
                raise ValueError(f"reset options: target_spin_rate_rad_s = {omega:g} rad/s is faster than the env "
                                 f"resolves; give |omega| <= {limit:.4g} rad/s ({math.degrees(limit):.0f} deg/s) for "
                                 f"{_period_text(config)}: the world checks the gripper against the target's body "
                                 f"once per control period, and faster the body moves more than the gripper's radius "
                                 f"between two checks (max_target_spin_rate_rad_s)")
            base[key] = omega
    return EpisodeParameters(**base)


def check_spin_range(config: Config, ranges: RandomizationRanges) -> None:
    """ValueError for a ``target_spin_rate_range_rad_s`` above ``max_target_spin_rate_rad_s``."""
    high, limit = ranges.target_spin_rate_range_rad_s[1], max_target_spin_rate_rad_s(config)
    if high > limit:
        raise ValueError(f"target_spin_rate_range_rad_s {ranges.target_spin_rate_range_rad_s} reaches {high:g} rad/s, "
                         f"faster than the env resolves for {_period_text(config)}: at most {limit:.4g} rad/s "
                         f"({math.degrees(limit):.0f} deg/s; max_target_spin_rate_rad_s: the body must not move more "
                         f"than the gripper's radius between two collision checks); narrow the range")


def _period_text(config: Config) -> str:
    return f"{config.name} at a {1e3 * config.mission.control_period_s:g} ms control period"


# ------------------------------------------------------------------------------ the per-robot core
class CaptureTask:
    """One robot: its mission, the action mapping, the raw observation and the reward inputs."""

    def __init__(self, options: EnvOptions, config: Config | None = None):
        self.options = options
        self.config = options.resolve_config() if config is None else config
        self.n_joints = self.config.robot.n_links
        self.limit = np.asarray(self.config.control.torque_limit_Nm, dtype=float)
        self.residual_gain = options.residual_scale * self.limit
        self.residual_phase_mask = options.residual_phase_mask()
        self.layout = ObservationLayout.build(self.n_joints, self.limit, options.observation_scales,
                                              bool(options.observe_target_motion))
        self.model = estimated_model(self.config)
        self.factory = MissionFactory(self.config, self.model, options.tracking_sensor(), options.mission_kind)
        self.ranges = options.ranges()
        check_spin_range(self.config, self.ranges)
        self.period = self.config.mission.control_period_s
        self.handle_offset = np.asarray(self.config.target.handle_offset_m, dtype=float)
        self.mission: CaptureMission | None = None
        self.params: EpisodeParameters | None = None
        self.ended = True  # no episode yet
        self._tip_v = None

    # ---------------------------------------------------------------- reset
    def reset(self, rng: np.random.Generator, options: Mapping | None = None) -> None:
        params = reset_parameters(options, self.config)
        if params is not None:
            self.params = params
            try:
                self.mission = self.factory.build(self.params, rng)
            except ValueError as err:  # the planner: out of reach, or no intercept of the moving target
                raise ValueError(f"reset options {dict(options)}: the baseline cannot plan this episode ({err}); "
                                 f"move handle_position_m or slow the target (target_velocity_m_s, "
                                 f"target_spin_rate_rad_s)") from err
        elif self.options.randomize:
            self.params, self.mission = self.factory.sample(rng, self.ranges)
        else:
            self.params = EpisodeParameters.nominal(self.config)
            self.mission = self.factory.build(self.params, rng)
        m = self.mission
        plant = m.plant
        if self._tip_v is None:
            self._tip_v = np.array([plant.tip_indices(k)[1] for k in range(self.n_joints)])
            self._inv_length = 1.0 / np.asarray(plant.params.length_m, dtype=float)
            self._joints = plant.joint_slice
        self.q0 = m.world.q.copy()
        #: the phases this episode's residual acts in (bit mask over ``Phase``): none for a target
        #: spinning slower than ``residual_min_spin_rate_rad_s``
        fast = abs(self.params.target_spin_rate_rad_s) >= self.options.residual_min_spin_rate_rad_s
        self.residual_phases = self.residual_phase_mask if fast else 0
        self.target_angle0 = float(m.world.target.pose[2])
        self.time_limit_s = m.time_limit_s
        self.failure: str | None = None
        self.failure_detail: str | None = None
        self.truncated = False
        self.ended = False
        self.was_grasped = False
        self.prev_peak = 0.0
        self.n_contact_records = 0
        self.tau_applied = np.zeros(self.n_joints)
        self._tau_baseline = None  # the baseline's torque at the start, evaluated when first read
        self._last_tau_baseline = None
        self._hand_state()
        self.d0 = max(float(np.hypot(*(self.hand - m.capture_point))), 1e-9)
        self.d_prev = self.d0

    @property
    def tau_baseline(self) -> np.ndarray:
        """The baseline's joint torques for the next period [N m] (after a reset: evaluated when
        first read - the compiled core evaluates its own, ``envs.batched``, so its resets skip it)."""
        if self._tau_baseline is None:
            self._tau_baseline = self.mission.baseline_torque()
        return self._tau_baseline

    @tau_baseline.setter
    def tau_baseline(self, value: np.ndarray) -> None:
        self._tau_baseline = value

    @property
    def last_tau_baseline(self) -> np.ndarray:
        """The baseline's torques of the period last applied [N m] (after a reset: ``tau_baseline``)."""
        return self.tau_baseline if self._last_tau_baseline is None else self._last_tau_baseline

    @last_tau_baseline.setter
    def last_tau_baseline(self, value: np.ndarray) -> None:
        self._last_tau_baseline = value

    def _hand_state(self) -> None:
        pose, _, velocity = self.mission.world.hand_state()
        self.hand = pose[:2]
        self.hand_velocity = velocity[:2]
        self.hand_rate = float(velocity[2])

    # ---------------------------------------------------------------- actions
    def acting_action(self, action: np.ndarray) -> np.ndarray:
        """The clipped action; in residual mode zero in a phase outside ``residual_phases`` and
        throughout an episode whose target spins slower than ``residual_min_spin_rate_rad_s``."""
        a = np.minimum(np.maximum(action, -1.0), 1.0)  # np.clip's ufuncs, without its overhead
        if self.options.action_mode == "residual" and not (self.residual_phases >> int(self.mission.phase)) & 1:
            return np.zeros_like(a)
        return a

    def torque(self, a: np.ndarray) -> np.ndarray:
        """The applied torque of the acting action ``a`` (``acting_action``)."""
        if self.options.action_mode == "residual":
            return np.minimum(np.maximum(self.tau_baseline + self.residual_gain * a, -self.limit), self.limit)
        return self.limit * a

    def check_action(self, action) -> np.ndarray:
        return check_action(action, (self.n_joints,))

    # ---------------------------------------------------------------- step
    def step(self, action: np.ndarray, reward_row: np.ndarray) -> None:
        """Advance one control period with the (validated) action; fill ``reward_row`` (len(INPUTS))."""
        if self.ended:
            raise RuntimeError("no episode is running (not reset yet, or it has ended): call reset() before step()")
        m, w = self.mission, self.mission.world
        action = self.acting_action(action)
        tau = self.torque(action)
        self.tau_applied = tau
        tau_b = self.tau_baseline
        self.last_tau_baseline = tau_b
        try:
            m.apply(tau, tau_baseline=tau_b)
        except DIVERGENCE_ERRORS as err:
            self._diverged(err)
        except ValueError as err:  # NaN in the state (the robot's input checks)
            if np.all(np.isfinite(w.q)) and np.all(np.isfinite(w.qd)):
                raise
            self._diverged(err)
        if self.failure is None and m.finished:
            self.failure = m.failure_code
            self.failure_detail = m.failure
        if not self.ended and not m.finished and m.t >= self.time_limit_s - 1e-9:
            self.truncated = True
            self.failure, self.failure_detail = TIME_LIMIT, f"time limit {self.time_limit_s:.3f} s reached"
        self.ended = self.failure is not None or m.finished
        if not self.ended:
            try:
                self.tau_baseline = m.baseline_torque()
            except DIVERGENCE_ERRORS as err:
                self._diverged(err)
                self.ended = True
        if self.ended:
            self.tau_baseline = np.zeros(self.n_joints)
        self._hand_state()
        self._reward_inputs(action, reward_row)

    def _diverged(self, err: Exception) -> None:
        self.failure = DIVERGED
        self.failure_detail = f"{type(err).__name__}: {err}"

    def _reward_inputs(self, action, row: np.ndarray) -> None:
        m, w = self.mission, self.mission.world
        q, qd, rec = w.q, w.qd, w.record
        grasped = bool(w.grasped)
        if not self.was_grasped:
            d = float(np.hypot(*(self.hand - m.capture_point)))
            row[COL["progress"]] = (self.d_prev - d) / self.d0
            self.d_prev = d
        else:
            row[COL["progress"]] = 0.0
        row[COL["base_attitude_dev"]] = abs(q[2] - self.q0[2])
        row[COL["base_position_dev"]] = math.hypot(q[0] - self.q0[0], q[1] - self.q0[1])
        row[COL["base_speed"]] = math.hypot(qd[0], qd[1])
        row[COL["base_rate"]] = abs(qd[2])
        peak = float(rec.peak_contact_force_N)
        row[COL["peak_rise_N"]] = peak - self.prev_peak
        self.prev_peak = peak
        n = len(rec.contact_force)
        if n > self.n_contact_records:
            f = np.asarray(rec.contact_force[self.n_contact_records:])
            row[COL["step_force_N"]] = float(np.max(np.hypot(f[:, 0], f[:, 1])))
            self.n_contact_records = n
        else:
            row[COL["step_force_N"]] = 0.0
        row[COL["strain_energy_J"]] = m.history.strain_energy[-1] if self.failure != DIVERGED else \
            _safe_strain(w)
        a = action if self.options.action_mode == "residual" else self.tau_applied / self.limit
        sq = 0.0
        for value in a:  # mean(a^2): numpy's small-array summation order, without its overhead
            sq += value * value
        row[COL["effort"]] = float(sq) / a.size
        row[COL["captured"]] = float(grasped and not self.was_grasped)
        self.was_grasped = grasped
        row[COL["succeeded"]] = float(m.phase == Phase.DONE)
        row[COL["failed"]] = float(self.failure is not None and self.failure != TIME_LIMIT)

    # ---------------------------------------------------------------- observation
    def raw_observation(self, out: np.ndarray) -> np.ndarray:
        """The unscaled observation (observation.py's table) into ``out`` (layout.size,)."""
        m, w, sl = self.mission, self.mission.world, self.layout.slices
        q, qd = w.q, w.qd
        out[sl["base_position"]] = q[:2] - self.q0[:2]
        out[sl["base_attitude"]] = q[2] - self.q0[2]
        out[sl["base_velocity"]] = qd[:2]
        out[sl["base_rate"]] = qd[2]
        out[sl["joint_angle"]] = q[self._joints]
        out[sl["joint_rate"]] = qd[self._joints]
        out[sl["tip_deflection"]] = q[self._tip_v] * self._inv_length
        out[sl["tip_deflection_rate"]] = qd[self._tip_v] * self._inv_length
        out[sl["hand_to_capture"]] = self.hand - m.capture_point
        out[sl["hand_velocity"]] = self.hand_velocity
        pose = w.target_pose()
        c, s = math.cos(pose[2]), math.sin(pose[2])
        ox, oy = self.handle_offset
        out[sl["handle_to_hand"]] = (pose[0] + c * ox - s * oy - self.hand[0], pose[1] + s * ox + c * oy - self.hand[1])
        out[sl["contact_force"]] = w.contact_force
        out[sl["grasped"]] = float(w.grasped)
        phase = sl["phase"]
        out[phase] = 0.0
        if m.phase in (Phase.APPROACH, Phase.CAPTURE, Phase.STABILISE) and not self.ended:
            out[phase.start + int(m.phase) - int(Phase.APPROACH)] = 1.0
        out[sl["time_left"]] = max(0.0, (self.time_limit_s - m.t) / self.time_limit_s)
        out[sl["baseline_torque"]] = self.tau_baseline
        if "target_spin_rate" in sl:
            self._target_motion(out, pose, sl)
        return out

    def _target_motion(self, out: np.ndarray, pose: np.ndarray, sl: dict) -> None:
        """The target-motion entries (``observation``): before the grasp the free target's, after
        it the held target's (rigid with the hand: the hand's velocity and rate carried to the
        handle, ``handle_to_hand`` of ``out`` away)."""
        w = self.mission.world
        out[sl["target_attitude"]] = pose[2] - self.target_angle0
        if not w.grasped:
            handle = w.target.handle_point()
            out[sl["handle_velocity"]] = w.target.point_velocity(handle)
            out[sl["target_spin_rate"]] = w.target.velocity[2]
        else:
            rx, ry = out[sl["handle_to_hand"]]
            omega = self.hand_rate
            out[sl["handle_velocity"]] = (self.hand_velocity[0] - omega * ry, self.hand_velocity[1] + omega * rx)
            out[sl["target_spin_rate"]] = omega

    # ---------------------------------------------------------------- info
    def end_info(self) -> dict:
        """The mission metrics (``METRIC_KEYS``) and the failure detail, for the last step."""
        info = dict(self.mission.metrics())
        info["is_success"] = bool(self.mission.phase == Phase.DONE and self.failure is None)
        info["failure_detail"] = self.failure_detail
        info["episode_parameters"] = self.params.as_dict()
        return info


def _safe_strain(world) -> float:
    try:
        return float(world.robot.strain_energy(world.q))
    except ValueError:
        return 0.0


def check_action(action, shape: tuple[int, ...]) -> np.ndarray:
    """``action`` as a float64 array of ``shape``; ValueError for a wrong shape, dtype or a NaN/inf."""
    try:
        arr = np.asarray(action)
    except Exception as err:  # noqa: BLE001 - anything that is not array-like
        raise ValueError(f"action must be an array of shape {shape}, got {type(action).__name__}: {err}") from None
    if arr.dtype.kind not in "fiu":
        raise ValueError(f"action must be a numeric (float) array of shape {shape}, got dtype {arr.dtype}")
    if arr.shape != shape:
        raise ValueError(f"action must have shape {shape}, got {arr.shape}")
    arr = arr.astype(np.float64, copy=False)
    if not np.isfinite(arr).all():
        raise ValueError(f"action contains NaN or infinity: {arr}")
    return arr
