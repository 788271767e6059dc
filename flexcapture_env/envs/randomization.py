"""Episode randomisation of ``FlexCaptureEnv``: the target and the plant's model error.

Each reset draws, from the env's ``np_random`` only and always in this order,

1. the target's handle position: uniform in the box ``config.target.handle_position_m +-
   target_position_range_m`` (per axis; a float or an (x, y) pair of half-widths) [m];
2. the target mass scale: log-uniform in ``target_mass_scale_range``; the target's mass and
   inertia are both multiplied by it (the same body, denser or lighter);
3. per link, the plant's Young's modulus scale: log-uniform in ``link_stiffness_scale_range``;
4. per link, the plant's tip-mass scale: log-uniform in ``tip_mass_scale_range``;
5. the target's translational velocity (its centre of mass) [m/s]: uniform in the box
   +-``target_velocity_range_m_s`` (per axis; a float or an (x, y) pair of half-widths), drawn
   only when a half-width is positive;
6. the target's spin rate [rad/s]: magnitude uniform in ``target_spin_rate_range_rad_s``
   (low, high), sign +- with equal odds, drawn only when high > 0.

7. with a noisy target tracker (the env's ``target_tracking_noise``), the tracker's measurement
   errors: 3 N standard normals for the N pose samples of phase 1
   (``planning.target_estimation``), after items 1-6 (or after the reset options that replace
   them).

Items 5-7 draw nothing at their default of zero (a target at rest, exact tracking), so the
episodes of the default options, and their random streams, are those of the static task. The target then moves
freely (no external force) until the hand meets it (``sim.capture``).

Log-uniform, so a range like (0.8, 1.25) is symmetric about the nominal 1. Items 3-4 are the
model error: the plant (the world) is built from the scaled robot config, while the controller's
model stays ``estimated_model(config)`` of the nominal config (which carries the config's own
``control.model_error``). With ``mission_kind="intercept"`` (the v0 ids) a handle position the
planner cannot reach (``CaptureMission`` raises ``ValueError``) is rejected and the whole draw
repeated, up to :data:`MAX_DRAWS` times - so those ids' episodes are the baseline's plannable ones.
With ``mission_kind="standoff"`` (``FlexCaptureTumbling-v1``: ``standoff_mission.StandoffMission``)
nothing is redrawn: the draw is the registered law's, whatever the baseline makes of it, and a draw
the baseline has no plan for is an error that names it (the baseline plans every target of the
registered ranges: ``tests/test_tumbling_v1.py``). Its tracker keeps measuring through the approach
(``target_estimation.OnlineTracker``: item 7's draws, then one integer from the generator seeds the
later samples').

The defaults are modest (+-5 cm, mass x0.8-1.25, stiffness and tip masses +-10 %): the
zero-residual baseline still captures the target in most episodes (measured by
``benchmarks/bench_env.py --success-rate``), and the residual policy has room to do better.
``randomize=False`` gives the nominal episode (config values, exact plant).
"""
from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from flexcapture_env.config import Config, RobotConfig
from flexcapture_env.mission import CaptureMission
from flexcapture_env.model.robot import FlexibleSpaceRobot
from flexcapture_env.model.target import TargetBody
from flexcapture_env.planning.target_estimation import OnlineTracker, TrackingSensor, estimate_target
from flexcapture_env.standoff_mission import NO_PLAN, StandoffMission

#: handle positions drawn before giving up on a reachable one
MAX_DRAWS = 25
#: the baselines a factory builds: v0's ``CaptureMission`` (redraws what it cannot plan) or v1's
#: ``StandoffMission`` (never redraws)
MISSION_KINDS = ("intercept", "standoff")

DEFAULT_TARGET_POSITION_RANGE_M = 0.05
DEFAULT_TARGET_MASS_SCALE_RANGE = (0.8, 1.25)
DEFAULT_LINK_STIFFNESS_SCALE_RANGE = (0.9, 1.1)
DEFAULT_TIP_MASS_SCALE_RANGE = (0.9, 1.1)
#: a target at rest (the paper's task): no velocity, no spin
DEFAULT_TARGET_VELOCITY_RANGE_M_S = 0.0
DEFAULT_TARGET_SPIN_RATE_RANGE_RAD_S = (0.0, 0.0)


def _pair_range(name: str, value, what: str = "positive factors", zero_allowed: bool = False,
                unit: str = "") -> tuple[float, float]:
    """(low, high) of a range kwarg: finite, low <= high, low > 0 (or >= 0 with ``zero_allowed``)."""
    units = f" [{unit}]" if unit else ""
    try:
        lo, hi = (float(v) for v in value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a pair (low, high) of {what}{units}, got {value!r}") from None
    if not (np.isfinite(lo) and np.isfinite(hi) and (0 <= lo if zero_allowed else 0 < lo) and lo <= hi):
        raise ValueError(f"{name} must satisfy 0 {'<=' if zero_allowed else '<'} low <= high (finite){units}, "
                         f"got {value!r}")
    return lo, hi


def _half_widths(value, name: str = "target_position_range_m", unit: str = "m") -> tuple[float, float]:
    try:
        arr = np.asarray(value, dtype=float) if not isinstance(value, str) else np.array([np.nan])
    except (TypeError, ValueError):
        arr = np.array([np.nan])
    if arr.ndim == 0:
        arr = np.array([float(arr), float(arr)])
    if arr.shape != (2,) or not np.all(np.isfinite(arr)) or np.any(arr < 0):
        raise ValueError(f"{name} must be a half-width >= 0 [{unit}] or a pair (x, y) of them, got {value!r}")
    return float(arr[0]), float(arr[1])


@dataclass(frozen=True)
class RandomizationRanges:
    """The ranges of the draws (module docstring); validated on construction."""

    target_position_range_m: tuple[float, float] = (DEFAULT_TARGET_POSITION_RANGE_M,) * 2
    target_mass_scale_range: tuple[float, float] = DEFAULT_TARGET_MASS_SCALE_RANGE
    link_stiffness_scale_range: tuple[float, float] = DEFAULT_LINK_STIFFNESS_SCALE_RANGE
    tip_mass_scale_range: tuple[float, float] = DEFAULT_TIP_MASS_SCALE_RANGE
    target_velocity_range_m_s: tuple[float, float] = (DEFAULT_TARGET_VELOCITY_RANGE_M_S,) * 2
    target_spin_rate_range_rad_s: tuple[float, float] = DEFAULT_TARGET_SPIN_RATE_RANGE_RAD_S

    def __post_init__(self):
        object.__setattr__(self, "target_position_range_m", _half_widths(self.target_position_range_m))
        object.__setattr__(self, "target_velocity_range_m_s",
                           _half_widths(self.target_velocity_range_m_s, "target_velocity_range_m_s", "m/s"))
        object.__setattr__(self, "target_spin_rate_range_rad_s",
                           _pair_range("target_spin_rate_range_rad_s", self.target_spin_rate_range_rad_s,
                                       "rates >= 0", zero_allowed=True, unit="rad/s"))
        for name in ("target_mass_scale_range", "link_stiffness_scale_range", "tip_mass_scale_range"):
            object.__setattr__(self, name, _pair_range(name, getattr(self, name)))


@dataclass(frozen=True)
class EpisodeParameters:
    """What one reset drew (or the nominal values)."""

    handle_position_m: tuple[float, float]
    target_mass_scale: float = 1.0
    link_stiffness_scale: tuple[float, ...] = ()
    tip_mass_scale: tuple[float, ...] = ()
    #: the target's centre-of-mass velocity at reset [m/s] and its spin rate [rad/s]
    target_velocity_m_s: tuple[float, float] = (0.0, 0.0)
    target_spin_rate_rad_s: float = 0.0

    @classmethod
    def nominal(cls, config: Config) -> EpisodeParameters:
        n = config.robot.n_links
        return cls(tuple(float(x) for x in config.target.handle_position_m), 1.0, (1.0,) * n, (1.0,) * n)

    def as_dict(self) -> dict:
        return dataclasses.asdict(self)


def _log_uniform(rng: np.random.Generator, lo: float, hi: float, size=None):
    return np.exp(rng.uniform(np.log(lo), np.log(hi), size=size))


def sample_parameters(rng: np.random.Generator, config: Config, ranges: RandomizationRanges) -> EpisodeParameters:
    """One draw (module docstring, items 1-4), from ``rng`` only."""
    n = config.robot.n_links
    centre = np.asarray(config.target.handle_position_m, dtype=float)
    half = np.asarray(ranges.target_position_range_m)
    handle = centre + rng.uniform(-1.0, 1.0, size=2) * half
    mass = float(_log_uniform(rng, *ranges.target_mass_scale_range))
    stiffness = _log_uniform(rng, *ranges.link_stiffness_scale_range, size=n)
    tip = _log_uniform(rng, *ranges.tip_mass_scale_range, size=n)
    velocity = (0.0, 0.0)
    if max(ranges.target_velocity_range_m_s) > 0.0:
        v = rng.uniform(-1.0, 1.0, size=2) * np.asarray(ranges.target_velocity_range_m_s)
        velocity = (float(v[0]), float(v[1]))
    spin = 0.0
    lo, hi = ranges.target_spin_rate_range_rad_s
    if hi > 0.0:
        spin = float(rng.uniform(lo, hi)) * (1.0 if rng.uniform() < 0.5 else -1.0)
    return EpisodeParameters((float(handle[0]), float(handle[1])), mass, tuple(float(s) for s in stiffness),
                             tuple(float(s) for s in tip), velocity, spin)


def plant_robot_config(robot: RobotConfig, stiffness_scale: Sequence[float],
                       tip_mass_scale: Sequence[float]) -> RobotConfig:
    """``robot`` with link k's Young's modulus times ``stiffness_scale[k]`` and its tip mass times
    ``tip_mass_scale[k]`` (the true plant of a model-error episode)."""
    if len(stiffness_scale) != robot.n_links or len(tip_mass_scale) != robot.n_links:
        raise ValueError(f"need {robot.n_links} stiffness and tip-mass scales, got {len(stiffness_scale)} and "
                         f"{len(tip_mass_scale)}")
    links = tuple(
        link.replace(youngs_modulus_Pa=link.youngs_modulus_Pa * float(s), tip_mass_kg=link.tip_mass_kg * float(m))
        for link, s, m in zip(robot.links, stiffness_scale, tip_mass_scale)
    )
    return robot.replace(links=links)


def episode_config(config: Config, params: EpisodeParameters) -> Config:
    """The mission's config: the target's mass and inertia scaled."""
    if params.target_mass_scale == 1.0:
        return config
    target = config.target.replace(mass_kg=config.target.mass_kg * params.target_mass_scale,
                                   inertia_kgm2=config.target.inertia_kgm2 * params.target_mass_scale)
    return config.replace(target=target)


class MissionFactory:
    """Builds the mission of an episode; caches the nominal plant and the controller's model.

    :param sensor: the baseline's target tracker (item 7 of the module docstring); None: exact.
    :param kind: one of ``MISSION_KINDS`` (module docstring).
    """

    def __init__(self, config: Config, model: FlexibleSpaceRobot, sensor: TrackingSensor | None = None,
                 kind: str = "intercept"):
        if kind not in MISSION_KINDS:
            raise ValueError(f"mission kind must be one of {MISSION_KINDS}, got {kind!r}")
        self.config = config
        self.model = model
        self.kind = kind
        self.sensor = None if sensor is None or sensor.exact else sensor
        self._nominal_plant: FlexibleSpaceRobot | None = None

    def plant(self, params: EpisodeParameters) -> FlexibleSpaceRobot:
        n = self.config.robot.n_links
        if tuple(params.link_stiffness_scale) in ((), (1.0,) * n) and tuple(params.tip_mass_scale) in ((), (1.0,) * n):
            if self._nominal_plant is None:
                self._nominal_plant = FlexibleSpaceRobot(self.config)
            return self._nominal_plant
        return FlexibleSpaceRobot(plant_robot_config(self.config.robot, params.link_stiffness_scale,
                                                     params.tip_mass_scale))

    def build(self, params: EpisodeParameters, rng: np.random.Generator | None = None) -> CaptureMission:
        """The mission; ValueError from the planner when the handle is out of reach. With a noisy
        ``sensor`` the plan aims at the target estimated from its track (item 7, from ``rng``)."""
        cfg = episode_config(self.config, params)
        target = TargetBody.at_rest(cfg.target, handle_position_m=params.handle_position_m)
        vx, vy = params.target_velocity_m_s
        target.velocity = np.array([float(vx), float(vy), float(params.target_spin_rate_rad_s)])
        aimed = None
        if self.sensor is not None and rng is None:
            raise ValueError("a noisy target tracker needs the episode's random generator (rng)")
        if self.kind == "standoff":
            tracker = None
            if self.sensor is not None:
                tracker = OnlineTracker(target, self.sensor, rng)
                aimed = dataclasses.replace(target, pose=tracker.initial[0], velocity=tracker.initial[1])
            mission = StandoffMission(cfg, target=target, plant=self.plant(params), model=self.model, aimed=aimed,
                                      tracker=tracker)
            if mission.failure_code == NO_PLAN:
                raise ValueError(mission.failure)
            return mission
        if self.sensor is not None:
            aimed = estimate_target(target, self.sensor, rng)
        return CaptureMission(cfg, target=target, plant=self.plant(params), model=self.model, aimed=aimed)

    def sample(self, rng: np.random.Generator, ranges: RandomizationRanges) -> tuple[EpisodeParameters, CaptureMission]:
        """Draw until the planner accepts the target (module docstring); the standoff kind draws once."""
        if self.kind == "standoff":
            params = sample_parameters(rng, self.config, ranges)
            try:
                return params, self.build(params, rng)
            except ValueError as err:
                raise RuntimeError(f"the v1 baseline has no plan for the drawn target {params.as_dict()} ({err}); "
                                   f"it plans every target of the registered ranges, so this is a bug of the "
                                   f"planner or ranges outside them: narrow target_position_range_m") from err
        last: Exception | None = None
        for _ in range(MAX_DRAWS):
            params = sample_parameters(rng, self.config, ranges)
            try:
                return params, self.build(params, rng)
            except ValueError as err:
                last = err
        raise RuntimeError(f"{MAX_DRAWS} randomised targets in a row could not be planned (last: {last}); "
                           f"narrow target_position_range_m") from last
