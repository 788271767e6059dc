"""The Gymnasium environment (issue 5): API checks, determinism, baseline equivalence, bad input,
vector env, rendering. Short episodes where possible; the full-episode tests run ~1-2 s each."""
from __future__ import annotations

import dataclasses
import warnings

import gymnasium as gym
import numpy as np
import pytest

from flexcapture_env import FlexibleSpaceRobot, SimulationDiverged, load_config
from flexcapture_env.control.model_error import estimated_model
from flexcapture_env.envs import FAILURE_CODES, FlexCaptureEnv, FlexCaptureVectorEnv
from flexcapture_env.envs.capture_env import max_episode_steps_for, rigid_hand_start
from flexcapture_env.envs.observation import ObservationLayout
from flexcapture_env.envs.rewards import COL, DEFAULT_WEIGHTS, INPUTS, TERMS, RewardFunction
from flexcapture_env.mission import CaptureMission, Phase
from flexcapture_env.model.target import TargetBody
from flexcapture_env.registration import ENV_CONFIGS, ENV_KWARGS, register_envs

register_envs()

IDS = ("FlexCapture-v0", "FlexCapturePaper-v0", "FlexCaptureTumbling-v0")
METRIC_KEYS = ("is_success", "peak_impact_force_N", "max_base_attitude_dev_rad", "base_position_drift_m",
               "tracking_rms_m", "residual_vibration_J", "capture_time_s", "control_effort_N2m2s", "duration_s",
               "impulse_Ns")


def make(env_id="FlexCapture-v0", **kwargs):
    return gym.make(f"flexcapture_env:{env_id}", **kwargs)


def zeros(env):
    return np.zeros(env.action_space.shape, dtype=np.float32)


# ------------------------------------------------------------------------------ registration
def test_registration_specs():
    for env_id, config in ENV_CONFIGS.items():
        spec = gym.spec(env_id)
        assert spec.entry_point == "flexcapture_env.envs.capture_env:FlexCaptureEnv"
        assert spec.vector_entry_point == "flexcapture_env.envs.vector_env:FlexCaptureVectorEnv"
        assert spec.kwargs == {"config": config, **ENV_KWARGS[env_id]}
        assert spec.max_episode_steps == max(max_episode_steps_for(**{**spec.kwargs, "config": c})
                                             for c in ENV_CONFIGS.values())
    sim = gym.make("FlexCapture-v0").unwrapped.config.simulation
    assert (sim.integrator, sim.dt_s) == ("midpoint", 0.0025)
    register_envs()  # idempotent


def _attitude_scale(env) -> float:
    layout = env.unwrapped.layout
    return 1.0 / float(layout.inv_scale[layout.slices["base_attitude"]][0])


@pytest.mark.parametrize("env_id", IDS)
@pytest.mark.parametrize("config", ["paper_2link", "three_link"])
def test_config_kwarg_takes_that_configs_step_and_scales(env_id, config):
    """An id's own settings (FlexCapture-v0: the midpoint step of 2.5 ms, fitted attitude scales) apply to its own
    config only: ``config=`` another one runs with that config's step, period and scales."""
    env = make(env_id, config=config)
    own = load_config(config)
    cfg = env.unwrapped.config
    registered_own = ENV_CONFIGS[env_id] == config
    overrides = ENV_KWARGS[env_id].get("config_defaults", {}).get(config, {}) if registered_own else {}
    assert cfg.name == config
    assert cfg.mission.control_period_s == own.mission.control_period_s
    assert cfg.simulation.dt_s == overrides.get("physics_dt_s", own.simulation.dt_s)
    expected_scale = overrides.get("observation_scales", {}).get("base_attitude", 0.05)
    assert _attitude_scale(env) == pytest.approx(expected_scale, rel=1e-12)
    episode = max_episode_steps_for(config=config, **ENV_KWARGS[env_id])
    assert env.spec.max_episode_steps >= episode
    env.reset(seed=0)
    for _ in range(3):
        _, reward, terminated, truncated, _ = env.step(zeros(env))
        assert np.isfinite(reward) and not terminated and not truncated


def test_config_kwarg_runs_a_whole_episode():
    """FlexCapture-v0 with config="paper_2link" (the issue's failing call) captures and ends by
    itself, before the registered TimeLimit."""
    env = make("FlexCapture-v0", config="paper_2link", randomize=False)
    env.reset(seed=0)
    steps, terminated, truncated = 0, False, False
    while not (terminated or truncated):
        _, _, terminated, truncated, info = env.step(zeros(env))
        steps += 1
    assert terminated and info["is_success"] and info["failure"] is None
    assert steps < env.spec.max_episode_steps


@pytest.mark.parametrize(("env_id", "other_id"), [("FlexCapture-v0", "FlexCapturePaper-v0"),
                                                  ("FlexCapturePaper-v0", "FlexCapture-v0")])
def test_config_kwarg_gives_the_other_ids_env(env_id, other_id):
    """config= the other id's config gives that id's env: the same observations and rewards, bit
    for bit, except for the other id's own settings (FlexCapture-v0's step and scales)."""
    config = ENV_CONFIGS[other_id]
    own = ENV_KWARGS[other_id].get("config_defaults", {}).get(config, {})
    env, other = make(env_id, config=config, **own), make(other_id)
    actions = np.random.default_rng(2).uniform(-1, 1, (20, *env.action_space.shape)).astype(np.float32)
    for e in (env, other):
        e.reset(seed=7)
    for a in actions:
        obs, r, *_ = env.step(a)
        obs_other, r_other, *_ = other.step(a)
        assert obs.tobytes() == obs_other.tobytes() and r == r_other


@pytest.mark.parametrize("config", ["paper_2link", "three_link"])
def test_explicit_physics_step_wins_over_the_ids_setting(config):
    env = make("FlexCapture-v0", config=config, physics_dt_s=0.002)
    assert env.unwrapped.config.simulation.dt_s == 0.002
    # None: the config's own step, also for the id's own config
    env = make("FlexCapture-v0", config=config, physics_dt_s=None)
    assert env.unwrapped.config.simulation.dt_s == load_config(config).simulation.dt_s
    # the other settings of the id stay
    if config == "three_link":
        assert _attitude_scale(env) == pytest.approx(2.0e-3, rel=1e-12)


def test_config_defaults_are_checked():
    with pytest.raises(ValueError, match="cannot be set per config"):
        make("FlexCapture-v0", config_defaults={"three_link": {"config": "paper_2link"}})
    with pytest.raises(TypeError, match="must be a dict"):
        make("FlexCapture-v0", config_defaults={"three_link": 0.005})
    # a setting for a config the env does not run is not applied
    env = make("FlexCapturePaper-v0", config_defaults={"three_link": {"physics_dt_s": 0.005}})
    assert env.unwrapped.config.simulation.dt_s == 0.001


@pytest.mark.parametrize("env_id", IDS)
def test_time_limit_covers_the_mission(env_id):
    """The registered TimeLimit is longer than the mission of the farthest randomised target."""
    env = make(env_id)
    cfg = env.unwrapped.config
    robot = FlexibleSpaceRobot(cfg)
    np.testing.assert_allclose(rigid_hand_start(cfg), robot.end_effector(robot.zero_state()[0])[:2], atol=1e-12)
    centre, hand0 = np.asarray(cfg.target.handle_position_m), rigid_hand_start(cfg)
    corners = [centre + 0.05 * np.array([sx, sy]) for sx in (-1, 1) for sy in (-1, 1)]
    corner = max(corners, key=lambda c: np.hypot(*(c - hand0)))
    _, info = env.reset(seed=0, options={"handle_position_m": corner})
    steps = int(np.ceil(env.unwrapped.mission.time_limit_s / cfg.mission.control_period_s))
    assert steps <= env.spec.max_episode_steps


# ------------------------------------------------------------------------------ checkers
#: a drifting, spinning target observed (issue 13)
MOVING_TARGET = {"target_velocity_range_m_s": 0.001, "target_spin_rate_range_rad_s": (0.005, 0.02),
                 "observe_target_motion": True}


@pytest.mark.parametrize("env_id, kwargs", [*((i, {}) for i in IDS), ("FlexCapture-v0", MOVING_TARGET)])
def test_env_checkers(env_id, kwargs):
    from gymnasium.utils.env_checker import check_env as gym_check_env
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    env = make(env_id, render_mode="rgb_array", **kwargs)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        gym_check_env(env.unwrapped, skip_render_check=False)
        sb3_check_env(env, warn=True, skip_render_check=False)
    env.close()
    checker = [str(w.message) for w in caught if "gymnasium" in w.filename or "stable_baselines3" in w.filename]
    assert not checker  # no checker warning either


# ------------------------------------------------------------------------------ determinism
def _rollout(seed, n_steps=200, **kwargs):
    env = make(**kwargs)
    obs, _ = env.reset(seed=seed)
    rng = np.random.default_rng(123)
    observations, rewards = [obs], []
    for _ in range(n_steps):
        obs, r, term, trunc, _ = env.step(rng.uniform(-1, 1, env.action_space.shape).astype(np.float32))
        observations.append(obs)
        rewards.append(r)
        assert not (term or trunc)
    return np.array(observations), np.array(rewards), env.unwrapped.episode_parameters


def test_same_seed_same_actions_is_bitwise_identical():
    o1, r1, p1 = _rollout(7)  # default kwargs: randomised target, model error and observation noise
    o2, r2, p2 = _rollout(7)
    assert o1.tobytes() == o2.tobytes()
    assert r1.tobytes() == r2.tobytes()
    assert p1 == p2
    o3, _, p3 = _rollout(8, n_steps=1)
    assert p3.handle_position_m != p1.handle_position_m
    assert p3.target_mass_scale != p1.target_mass_scale
    assert not np.array_equal(o3[0], o1[0])


def test_nominal_episode_is_the_config():
    env = make(randomize=False)
    _, info = env.reset(seed=3)
    p = env.unwrapped.episode_parameters
    cfg = env.unwrapped.config
    assert p.handle_position_m == tuple(cfg.target.handle_position_m)
    assert p.target_mass_scale == 1.0 and set(p.link_stiffness_scale) == {1.0} and set(p.tip_mass_scale) == {1.0}
    assert env.unwrapped.options.noise_std == 0.0
    handle = env.unwrapped.mission.target.handle_point()
    np.testing.assert_allclose(handle, cfg.target.handle_position_m, atol=1e-15)


def test_randomisation_within_ranges():
    env = make(target_position_range_m=0.03, target_mass_scale_range=(0.9, 1.1))
    cfg = env.unwrapped.config
    for seed in range(5):
        env.reset(seed=seed)
        p = env.unwrapped.episode_parameters
        assert np.all(np.abs(np.subtract(p.handle_position_m, cfg.target.handle_position_m)) <= 0.03)
        assert 0.9 <= p.target_mass_scale <= 1.1
        assert all(0.9 <= s <= 1.1 for s in p.link_stiffness_scale + p.tip_mass_scale)
        m = env.unwrapped.mission
        assert m.target.config.mass_kg == pytest.approx(cfg.target.mass_kg * p.target_mass_scale)
        links = m.plant.robot_config.links
        for k, link in enumerate(links):  # plant scaled, controller model nominal
            assert link.youngs_modulus_Pa == pytest.approx(
                cfg.robot.links[k].youngs_modulus_Pa * p.link_stiffness_scale[k])
            assert link.tip_mass_kg == pytest.approx(cfg.robot.links[k].tip_mass_kg * p.tip_mass_scale[k])
        assert m.model.robot_config.links == cfg.robot.links


# ------------------------------------------------------------------------------ phase-gated residual
@pytest.mark.parametrize("engine", ["compiled", "reference"])
def test_residual_acts_only_in_its_phases(engine):
    """``residual_phases=["CAPTURE"]``: a full-scale action leaves the approach to the baseline
    (tau = tau_b, no effort cost) and moves the torque away from it in the capture phase."""
    env = make(randomize=False, engine=engine, residual_phases=["capture"])
    env.reset(seed=0)
    one = np.ones(env.action_space.shape, dtype=np.float32)
    seen = set()
    for _ in range(2000):
        phase = env.unwrapped.mission.phase.name if engine == "reference" else None
        _, _, term, trunc, info = env.step(one)
        phase = phase or info["phase"]
        gap = float(np.max(np.abs(info["tau_applied"] - info["tau_baseline"])))
        if info["reward_terms"]["effort"] == 0.0:
            assert gap == 0.0
        if phase == "APPROACH":
            assert gap == 0.0 and info["reward_terms"]["effort"] == 0.0
        seen.add((phase, gap == 0.0))
        if term or trunc:
            break
    assert ("APPROACH", True) in seen and ("CAPTURE", False) in seen, seen


@pytest.mark.parametrize("phases, message", [
    (["GRASP"], "unknown 'GRASP'"), ([], "no phase"), (["CAPTURE", "capture"], "a repeated phase"),
    (3, "must be None or a list"),
])
def test_residual_phases_refuses_bad_values(phases, message):
    with pytest.raises(ValueError, match=message):
        make(residual_phases=phases)
    with pytest.raises(ValueError, match="action_mode='residual' only"):
        make(action_mode="torque", residual_phases=["CAPTURE"])


@pytest.mark.parametrize("engine", ["compiled", "reference"])
def test_residual_acts_only_for_a_target_spinning_fast_enough(engine):
    """``residual_min_spin_rate_rad_s``: with the target's spin fixed below the gate a full-scale
    action leaves every step to the baseline (tau = tau_b, no effort cost); at the gate it moves
    the torque from the first step on."""
    gate = 0.01
    env = make(randomize=False, engine=engine, residual_min_spin_rate_rad_s=gate)
    one = np.ones(env.action_space.shape, dtype=np.float32)
    for spin, acts in ((0.5 * gate, False), (-gate, True), (0.0, False)):
        env.reset(seed=0, options={"target_spin_rate_rad_s": spin})
        for _ in range(50):
            _, _, term, trunc, info = env.step(one)
            gap = float(np.max(np.abs(info["tau_applied"] - info["tau_baseline"])))
            assert (gap > 0.0) == acts and (info["reward_terms"]["effort"] != 0.0) == acts, (spin, gap)
            assert not (term or trunc)


@pytest.mark.parametrize("gate", [-0.1, float("nan"), "fast", True])
def test_residual_min_spin_rate_refuses_bad_values(gate):
    with pytest.raises(ValueError, match="residual_min_spin_rate_rad_s must be a spin rate >= 0"):
        make(residual_min_spin_rate_rad_s=gate)
    with pytest.raises(ValueError, match="action_mode='residual' only"):
        make(action_mode="torque", residual_min_spin_rate_rad_s=0.5)


# ------------------------------------------------------------------------------ baseline equivalence
def test_zero_residual_equals_the_baseline_mission():
    """A full randomised episode with zero actions equals CaptureMission run directly on the same
    target, plant and model: states and torques at every control period, and the metrics."""
    env = make()
    env.reset(seed=11)
    u = env.unwrapped
    p = u.episode_parameters
    nominal = load_config("three_link")
    # the registered integrator and physics step
    nominal = dataclasses.replace(nominal, simulation=dataclasses.replace(
        nominal.simulation, dt_s=u.config.simulation.dt_s, integrator=u.config.simulation.integrator))
    assert (nominal.simulation.integrator, nominal.simulation.dt_s) == ("midpoint", 0.0025)
    # the same episode, built independently from the public API
    target_cfg = dataclasses.replace(nominal.target, mass_kg=nominal.target.mass_kg * p.target_mass_scale,
                                     inertia_kgm2=nominal.target.inertia_kgm2 * p.target_mass_scale)
    cfg = dataclasses.replace(nominal, target=target_cfg)
    links = tuple(dataclasses.replace(link, youngs_modulus_Pa=link.youngs_modulus_Pa * s,
                                      tip_mass_kg=link.tip_mass_kg * m)
                  for link, s, m in zip(nominal.robot.links, p.link_stiffness_scale, p.tip_mass_scale))
    plant = FlexibleSpaceRobot(dataclasses.replace(nominal.robot, links=links))
    direct = CaptureMission(cfg, target=TargetBody.at_rest(target_cfg, handle_position_m=p.handle_position_m),
                            plant=plant, model=estimated_model(nominal))
    worst = 0.0
    while True:
        tau_direct = direct.baseline_torque()
        direct.apply(tau_direct, tau_baseline=tau_direct)
        _, reward, term, trunc, info = env.step(zeros(env))
        w, d = u.mission.world, direct.world
        worst = max(worst, np.max(np.abs(w.q - d.q)), np.max(np.abs(w.qd - d.qd)),
                    np.max(np.abs(info["tau_applied"] - tau_direct)), np.max(np.abs(info["tau_baseline"] - tau_direct)))
        assert u.mission.phase == direct.phase
        if term or trunc:
            break
    assert direct.finished
    assert worst <= 1e-9
    assert term and not trunc and info["is_success"] and info["failure"] is None
    expected = direct.metrics()
    for key in METRIC_KEYS:
        assert key in info
        np.testing.assert_allclose(info[key], expected[key], rtol=0, atol=1e-9)
    assert info["capture_time_s"] > 0 and info["reward_terms"]["success"] == DEFAULT_WEIGHTS["success"]


def test_action_mapping():
    env = make(randomize=False)
    env.reset(seed=0)
    limit = np.asarray(env.unwrapped.config.control.torque_limit_Nm)
    for _ in range(30):
        env.step(zeros(env))
    a = np.array([1.0, -0.5, 3.0], dtype=np.float32)  # 3.0 is clipped to 1
    tau_b = env.unwrapped.baseline_torque
    _, _, _, _, info = env.step(a)
    np.testing.assert_array_equal(info["tau_baseline"], tau_b)
    np.testing.assert_allclose(info["tau_applied"], np.clip(tau_b + 0.2 * limit * np.clip(a, -1, 1), -limit, limit))

    env = make(action_mode="torque", residual_scale=0.5, randomize=False)
    env.reset(seed=0)
    _, _, _, _, info = env.step(np.array([0.1, -1.0, 0.5], dtype=np.float32))
    np.testing.assert_allclose(info["tau_applied"], limit * np.array([0.1, -1.0, 0.5], dtype=np.float32))


def test_reward_terms_sum_to_the_reward():
    env = make(reward_weights={"effort": 1.0, "progress": 2.0})
    env.reset(seed=2)
    rng = np.random.default_rng(0)
    for _ in range(50):
        _, r, _, _, info = env.step(rng.uniform(-1, 1, 3).astype(np.float32))
        terms = info["reward_terms"]
        assert tuple(terms) == TERMS
        assert sum(terms.values()) == pytest.approx(r, abs=1e-12)
        assert terms["effort"] < 0 and all(terms[k] <= 0 for k in ("base_attitude", "base_position", "vibration"))
    assert env.unwrapped.reward_function.weights["progress"] == 2.0


def test_observation_layout_is_documented():
    layout = ObservationLayout.build(3, [20.0, 10.0, 5.0])
    assert layout.size == 34 == len(layout.names())
    assert ObservationLayout.build(2, [2.0, 1.0]).size == 29
    env = make(randomize=False)
    obs, _ = env.reset(seed=0)
    sl = env.unwrapped.layout.slices
    assert obs.dtype == np.float32 and obs.shape == (34,)
    np.testing.assert_allclose(obs[sl["joint_angle"]], load_config("three_link").robot.initial_joint_angles_rad,
                               atol=1e-6)
    assert obs[sl["phase"]].tolist() == [1.0, 0.0, 0.0] and obs[sl["time_left"]][0] == 1.0
    assert obs[sl["grasped"]][0] == 0.0
    assert np.all(obs[sl["base_position"]] == 0) and np.all(obs[sl["contact_force"]] == 0)
    assert 1.0 < np.hypot(*obs[sl["hand_to_capture"]]) < 5.0  # ~0.29 m over the 0.1 m scale


def test_compiled_reward_equals_the_documented_formulas():
    """``RewardFunction.evaluate`` (one compiled pass) against the table of ``rewards``'s docstring
    written out in numpy, on random inputs of 50 robots with non-default weights and scales:
    bitwise equal (the same IEEE operations in the same order), and the total is the sum of the
    terms in TERMS order."""
    rng = np.random.default_rng(0)
    typical = np.array([0.01, 1e-3, 1e-3, 1e-3, 1e-3, 1.0, 100.0, 1e-3, 0.5, 1.0, 1.0, 1.0])
    x = np.abs(rng.standard_normal((50, len(INPUTS)))) * typical
    rf = RewardFunction({"base_attitude": 3.0, "impact_over": 2.0}, 0.01, 200.0, {"base_attitude": 2e-3})
    terms, total = rf.evaluate(x)
    w, dt, ref, c = rf.weights, rf.dt, rf.scales, COL

    def sat(u):
        return (u * u) / (1.0 + u * u)

    rate = np.sqrt((x[:, c["base_speed"]] / ref["base_velocity"]) ** 2 + (x[:, c["base_rate"]] / ref["base_rate"]) ** 2)
    over = np.minimum(np.maximum((x[:, c["step_force_N"]] - 50.0) / (200.0 - 50.0), 0.0), 1.0)
    expected = {
        "progress": w["progress"] * x[:, c["progress"]],
        "base_attitude": -w["base_attitude"] * dt * sat(x[:, c["base_attitude_dev"]] / ref["base_attitude"]),
        "base_position": -w["base_position"] * dt * sat(x[:, c["base_position_dev"]] / ref["base_position"]),
        "base_rate": -w["base_rate"] * dt * sat(rate),
        "impact_peak": -w["impact_peak"] * x[:, c["peak_rise_N"]] / 200.0,
        "impact_over": -w["impact_over"] * over,
        "vibration": -w["vibration"] * dt * sat(x[:, c["strain_energy_J"]] / 1e-3),
        "effort": -w["effort"] * dt * x[:, c["effort"]],
        "capture": w["capture"] * x[:, c["captured"]],
        "success": w["success"] * x[:, c["succeeded"]],
        "failure": -w["failure"] * x[:, c["failed"]],
    }
    assert tuple(terms) == TERMS
    for name in TERMS:
        assert np.array_equal(terms[name], expected[name]), name
    assert np.array_equal(total, RewardFunction.total(terms))
    assert 0.0 < over.mean() < 1.0  # the clipped force term is exercised on both sides


def test_observation_scales_set_the_entries_and_the_base_costs():
    """observation_scales divides the raw quantity by the given scale, and the reward's base
    cost takes the same reference: with the registered 2e-3 rad an attitude deviation of 1e-3 rad
    reads 0.5 and costs w dt s(0.5) = w dt 0.2, against 0.02 and w dt 4e-4 at the shared 0.05."""
    layout = ObservationLayout.build(3, [20.0, 10.0, 5.0], {"base_attitude": 2e-3})
    raw = np.zeros(layout.size)
    raw[layout.slices["base_attitude"]] = 1e-3
    assert layout.scale(raw)[layout.slices["base_attitude"]][0] == pytest.approx(0.5, rel=1e-6)
    default = ObservationLayout.build(3, [20.0, 10.0, 5.0])
    assert default.scale(raw)[default.slices["base_attitude"]][0] == pytest.approx(0.02, rel=1e-6)
    x = np.zeros((1, len(INPUTS)))
    x[0, COL["base_attitude_dev"]] = 1e-3
    for scales, s in (({"base_attitude": 2e-3}, 0.25 / 1.25), (None, 4e-4 / (1 + 4e-4))):
        terms = RewardFunction({"base_attitude": 1.0}, 0.01, 200.0, scales).evaluate(x)[0]
        assert terms["base_attitude"][0] == pytest.approx(-0.01 * s, rel=1e-12)
    env = gym.make("flexcapture_env:FlexCapture-v0")
    assert env.unwrapped.reward_function.scales["base_attitude"] == 2e-3
    assert env.unwrapped.layout.inv_scale[env.unwrapped.layout.slices["base_rate"]][0] == pytest.approx(200.0)


# ------------------------------------------------------------------------------ episode ends
def test_failure_codes():
    """The env's codes: the mission's (each from the mission itself, tests/test_mission.py and
    tests/test_contact.py), then its own."""
    assert FAILURE_CODES == ("force_limit", "escaped", "collision", "timeout", "not_stabilised", "diverged",
                             "time_limit")


def test_force_limit_failure_terminates_with_metrics():
    cfg = load_config("paper_2link", overrides={"capture": {"max_contact_force_N": 0.5}})
    env = make("FlexCapturePaper-v0", config=cfg, randomize=False)
    env.reset(seed=0)
    while True:
        _, r, term, trunc, info = env.step(zeros(env))
        if term or trunc:
            break
    assert term and not trunc
    assert info["failure"] == "force_limit" and "above the limit" in info["failure_detail"]
    assert info["is_success"] is False and info["reward_terms"]["failure"] == -DEFAULT_WEIGHTS["failure"]
    assert np.isnan(info["capture_time_s"]) and info["peak_impact_force_N"] > 0.5
    assert set(METRIC_KEYS) <= set(info)


def test_divergence_ends_the_episode(monkeypatch):
    env = make(randomize=False, engine="reference")  # patches the readable world
    env.reset(seed=0)
    env.step(zeros(env))

    def broken(*args, **kwargs):
        raise SimulationDiverged("t = 0.01 s: step failed")

    monkeypatch.setattr(env.unwrapped.mission.world, "step", broken)
    obs, r, term, trunc, info = env.step(zeros(env))
    assert term and not trunc and info["failure"] == "diverged"
    assert "SimulationDiverged" in info["failure_detail"] and np.all(np.isfinite(obs))
    assert set(METRIC_KEYS) <= set(info) and info["is_success"] is False
    with pytest.raises(RuntimeError, match="reset"):
        env.step(zeros(env))


def test_divergence_ends_the_episode_compiled():
    """The core's physics breaking down (a non-finite state: every AVF retry fails) ends the
    episode as "diverged" with finite observations and the metrics (the reward of a state made
    NaN by hand is NaN, as on the readable path)."""
    env = make(randomize=False)
    env.reset(seed=0)
    env.step(zeros(env))
    env.unwrapped._core.q[0, 5] = np.nan
    obs, r, term, trunc, info = env.step(zeros(env))
    assert term and not trunc and info["failure"] == "diverged"
    assert "SimulationDiverged" in info["failure_detail"] and np.all(np.isfinite(obs))
    assert set(METRIC_KEYS) <= set(info) and info["is_success"] is False
    with pytest.raises(RuntimeError, match="reset"):
        env.step(zeros(env))


def test_time_limit_truncates():
    env = make(max_episode_steps=5)
    env.reset(seed=0)
    for _ in range(5):
        _, _, term, trunc, _ = env.step(zeros(env))
    assert trunc and not term
    assert set(METRIC_KEYS) <= set(env.unwrapped.episode_metrics())


def test_time_limit_of_the_mission_truncates_with_its_code(monkeypatch):
    """The per-robot path (``engine="reference"``, CaptureTask) ends at the mission's time limit."""
    env = make(randomize=False, engine="reference")
    env.reset(seed=0)
    monkeypatch.setattr(env.unwrapped.task, "time_limit_s", 0.02)  # two control periods of 10 ms
    _, _, term, trunc, info = env.step(zeros(env))
    assert not (term or trunc) and info["failure"] is None
    _, _, term, trunc, info = env.step(zeros(env))
    assert trunc and not term and info["failure"] == "time_limit"
    assert info["failure_detail"] == "time limit 0.020 s reached" and info["is_success"] is False


@pytest.mark.parametrize("engine", ["compiled", "reference"])
def test_mission_failure_code_reaches_info(engine):
    """The env passes the mission's code on as it is: a grasp that cannot close ends in timeout."""
    cfg = load_config("three_link", overrides={"capture": {"max_relative_speed_m_s": 1e-9},
                                               "mission": {"capture_timeout_s": 0.2}})
    env = make(config=cfg, randomize=False, engine=engine)
    env.reset(seed=0)
    term = trunc = False
    while not (term or trunc):
        _, _, term, trunc, info = env.step(zeros(env))
    assert term and not trunc and info["failure"] == "timeout" == env.unwrapped.mission.failure_code
    assert info["failure_detail"].startswith("no grasp within 0.2 s")


# ------------------------------------------------------------------------------ bad input
def test_bad_actions_raise_value_error():
    env = make(randomize=False)
    env.reset(seed=0)
    for bad, match in [(np.array([np.nan, 0, 0]), "NaN"), (np.array([0, np.inf, 0]), "NaN or infinity"),
                       (np.zeros(2), "shape"), (np.zeros((1, 3)), "shape"), (np.array(["a", "b", "c"]), "dtype"),
                       (np.array([True, False, True]), "dtype"), (None, "dtype"), ("abc", "dtype")]:
        with pytest.raises(ValueError, match=match):
            env.unwrapped.step(bad)
    env.unwrapped.step([0, 0, 0])  # a list of numbers is fine
    env.unwrapped.step(np.zeros(3, dtype=np.float64))


def test_bad_kwargs():
    with pytest.raises(TypeError, match=r"valid ones: config, .*residual_scale") as err:
        make(residual_scal=0.1)
    assert "did you mean 'residual_scale'" in str(err.value)
    for kwargs, match in [({"action_mode": "velocity"}, "action_mode"), ({"residual_scale": -1}, "residual_scale"),
                          ({"reward_weights": {"speed": 1.0}}, "valid terms: progress"),
                          ({"reward_weights": {"failure": -1.0}}, ">= 0"),
                          ({"config": "no_such_config"}, "unknown config name"),
                          ({"control_frequency_hz": 300.0}, "whole multiple"),
                          ({"target_mass_scale_range": (1.2, 0.8)}, "low <= high"),
                          ({"target_position_range_m": -0.1}, "half-width"),
                          ({"obs_noise_std": -1.0}, "obs_noise_std"), ({"render_mode": "ansi"}, "render_mode"),
                          ({"observation_scales": {"attitude": 1e-3}}, "scaled entries: base_position"),
                          ({"observation_scales": {"base_rate": 0.0}}, "> 0"),
                          ({"observation_scales": [1e-3]}, "dict of entry")]:
        with pytest.raises(ValueError, match=match), warnings.catch_warnings():
            warnings.simplefilter("ignore")  # gym.make's own warning about render_mode="ansi"
            make(**kwargs)
    env = make()
    with pytest.raises(RuntimeError, match="reset"):
        env.unwrapped.step(np.zeros(3))
    with pytest.raises(ValueError, match="valid keys"):
        env.reset(seed=0, options={"handle": (2.8, 0.4)})


def test_overrides_of_rates():
    env = make(control_frequency_hz=50.0, physics_dt_s=0.002, randomize=False)
    env.reset(seed=0)
    m = env.unwrapped.mission
    assert m.settings.control_period_s == pytest.approx(0.02) and m.n_sub == 10
    env.step(zeros(env))
    assert env.unwrapped.mission.t == pytest.approx(0.02)


# ------------------------------------------------------------------------------ vector env
def _single_rollouts(seeds, actions, **kwargs):
    out_obs, out_rew = [], []
    for i, seed in enumerate(seeds):
        env = make(**kwargs)
        obs, _ = env.reset(seed=seed)
        o, r = [obs], []
        for a in actions:
            obs, rew, term, trunc, _ = env.step(a[i])
            o.append(obs)
            r.append(rew)
            if term or trunc:  # the vector env autoresets at the next step (NEXT_STEP)
                raise AssertionError("episode ended in a short rollout")
        out_obs.append(o)
        out_rew.append(r)
    return np.array(out_obs).transpose(1, 0, 2), np.array(out_rew).T


def test_make_vec_matches_single_envs():
    n, steps = 3, 60
    actions = np.random.default_rng(5).uniform(-1, 1, (steps, n, 3)).astype(np.float32)
    venv = gym.make_vec("flexcapture_env:FlexCapture-v0", num_envs=n, vectorization_mode="vector_entry_point")
    assert isinstance(venv.unwrapped, FlexCaptureVectorEnv)
    assert venv.metadata["autoreset_mode"] == gym.vector.AutoresetMode.NEXT_STEP
    assert venv.single_observation_space.shape == (34,) and venv.action_space.shape == (n, 3)
    obs, info = venv.reset(seed=20)
    vo, vr = [obs], []
    for a in actions:
        obs, rew, term, trunc, info = venv.step(a)
        vo.append(obs)
        vr.append(rew)
    so, sr = _single_rollouts([20, 21, 22], actions)
    assert np.array(vo).tobytes() == so.tobytes()
    assert np.array(vr).tobytes() == sr.tobytes()
    assert info["tau_applied"].shape == (n, 3) and set(info["reward_terms"]) >= set(TERMS)
    np.testing.assert_allclose(sum(info["reward_terms"][k] for k in TERMS), rew, atol=1e-12)
    venv.close()
    # robots sharded over worker processes: the same numbers
    venv = FlexCaptureVectorEnv(num_envs=n, num_workers=2, **ENV_KWARGS["FlexCapture-v0"])
    obs, _ = venv.reset(seed=20)
    wo, wr = [obs], []
    for a in actions[:20]:
        obs, rew, _, _, _ = venv.step(a)
        wo.append(obs)
        wr.append(rew)
    venv.close()
    assert np.array(wo).tobytes() == so[:21].tobytes()
    assert np.array(wr).tobytes() == sr[:20].tobytes()


def test_vector_env_autoreset_next_step_and_same_step():
    venv = FlexCaptureVectorEnv(num_envs=2, max_episode_steps=4, randomize=False)
    venv.reset(seed=0)
    zero = np.zeros((2, 3), dtype=np.float32)
    for _ in range(3):
        venv.step(zero)
    obs, rew, term, trunc, info = venv.step(zero)
    assert trunc.all() and not term.any() and info["_is_success"].all()
    obs, rew, term, trunc, info = venv.step(zero)  # NEXT_STEP: the reset step
    assert np.all(rew == 0) and not (term.any() or trunc.any()) and np.all(info["t"] == 0.0)
    first, _ = FlexCaptureVectorEnv(num_envs=2, randomize=False).reset(seed=0)
    np.testing.assert_array_equal(obs, first)

    venv = FlexCaptureVectorEnv(num_envs=2, max_episode_steps=2, autoreset_mode="SameStep", randomize=False)
    venv.reset(seed=0)
    venv.step(zero)
    obs, rew, term, trunc, info = venv.step(zero)
    assert trunc.all() and info["_final_obs"].all() and "final_info" in info
    np.testing.assert_array_equal(obs, first)
    assert not np.array_equal(info["final_obs"][0], first[0])
    with pytest.raises(ValueError, match="shape"):
        venv.step(np.zeros((3, 3)))
    with pytest.raises(TypeError, match="valid ones"):
        FlexCaptureVectorEnv(num_envs=2, colour="red")


# ------------------------------------------------------------------------------ rendering
def test_rendered_frame():
    env = make(render_mode="rgb_array", randomize=False)
    env.reset(seed=0)
    for _ in range(100):
        env.step(zeros(env))
    frame = env.render()
    assert frame.shape == (480, 640, 3) and frame.dtype == np.uint8
    colours = {tuple(c) for c in frame.reshape(-1, 3)[::7]}
    assert len(colours) > 20

    def share(rgb, tol=12):
        return np.mean(np.all(np.abs(frame.astype(int) - rgb) <= tol, axis=-1))

    assert share((0xB8, 0xBC, 0xC6)) > 0.02  # the base
    assert share((0xF4, 0xB2, 0x66)) > 0.005  # the target box
    assert share((0x1F, 0x4E, 0x9C), tol=30) > 0.002  # the links
    env.close()


def test_human_mode_headless_does_not_crash():
    env = make(render_mode="human", randomize=False)
    env.reset(seed=0)
    env.step(zeros(env))
    assert env.render() is None
    env.close()


def test_record_video(tmp_path):
    """RecordVideo (moviepy: the dev and video extras) writes the rgb_array frames as an MP4."""
    env = gym.wrappers.RecordVideo(make(render_mode="rgb_array", randomize=False, max_episode_steps=20),
                                   str(tmp_path / "videos"), episode_trigger=lambda k: True, disable_logger=True)
    env.reset(seed=0)
    for _ in range(20):
        _, _, term, trunc, _ = env.step(np.zeros(3, dtype=np.float32))
        if term or trunc:
            break
    env.close()
    videos = list((tmp_path / "videos").glob("*.mp4"))
    assert videos and videos[0].stat().st_size > 1000


def test_plain_constructor():
    env = FlexCaptureEnv(config="paper_2link", randomize=False)
    obs, _ = env.reset(seed=0)
    assert obs.shape == (29,) and env.action_space.shape == (2,)
    assert env.metadata["render_fps"] == 500
    obs, r, term, trunc, info = env.step(np.zeros(2))
    assert info["phase"] == Phase.APPROACH.name


@pytest.mark.parametrize("noise_std", [0.0, 0.01, 3.0])
def test_compiled_observation_scaling_equals_the_layouts(noise_std):
    """``envs._observation_kernel.scale_row`` (the single env's compiled step) equals the readable
    ``ObservationLayout.scale`` bitwise, from the same generator state: ordinary rows, and rows
    with NaN, +-inf and entries beyond the bound."""
    from flexcapture_env.envs._observation_kernel import scale_row
    from flexcapture_env.envs.observation import OBS_BOUND, ObservationLayout

    layout = ObservationLayout.build(3, [1.0, 2.0, 0.5])
    rows = np.random.default_rng(7).normal(0.0, 0.1, (50, layout.size))
    rows[1, 4], rows[2, 0], rows[3, 7], rows[4, 2] = np.nan, np.inf, -np.inf, 1e9
    noisy = layout.noisy.astype(float)
    for k, raw in enumerate(rows):
        readable = layout.scale(raw, noise_std, np.random.default_rng(k) if noise_std > 0 else None)
        rng = np.random.default_rng(k)
        noise = rng.standard_normal(raw.shape) if noise_std > 0 else raw
        out = np.empty(layout.size, dtype=np.float32)
        scale_row(raw, layout.inv_scale, noisy, noise_std, noise, OBS_BOUND, out)
        assert out.tobytes() == readable.tobytes(), k


# ------------------------------------------------------------------------------ a moving target (issue 13)
def test_a_target_at_rest_draws_nothing_more():
    """The target-motion draws (randomization items 5-6) take nothing from the generator at their
    default of zero, so the static task's episodes and random streams are unchanged."""
    from flexcapture_env.envs.randomization import RandomizationRanges, sample_parameters

    cfg = load_config("three_link")
    n = cfg.robot.n_links
    drawn = np.random.default_rng(3)
    params = sample_parameters(drawn, cfg, RandomizationRanges())
    by_hand = np.random.default_rng(3)
    by_hand.uniform(-1.0, 1.0, size=2), by_hand.uniform(), by_hand.uniform(size=n), by_hand.uniform(size=n)
    assert drawn.bit_generator.state == by_hand.bit_generator.state
    assert params.target_velocity_m_s == (0.0, 0.0) and params.target_spin_rate_rad_s == 0.0


def test_target_motion_is_drawn_within_its_ranges_and_fixed_by_reset_options():
    env = make("FlexCapture-v0", target_velocity_range_m_s=(0.002, 0.001), target_spin_rate_range_rad_s=(0.01, 0.02))
    signs = set()
    for seed in range(12):
        _, info = env.reset(seed=seed)
        p = info["episode_parameters"]
        assert abs(p["target_velocity_m_s"][0]) <= 0.002 and abs(p["target_velocity_m_s"][1]) <= 0.001
        assert 0.01 <= abs(p["target_spin_rate_rad_s"]) <= 0.02
        signs.add(np.sign(p["target_spin_rate_rad_s"]))
        world = env.unwrapped.mission.world
        assert world.target.velocity == pytest.approx([*p["target_velocity_m_s"], p["target_spin_rate_rad_s"]], abs=0)
    assert signs == {-1.0, 1.0}
    _, info = env.reset(seed=0, options={"target_velocity_m_s": (0.001, -0.0005), "target_spin_rate_rad_s": 0.015})
    assert info["episode_parameters"]["target_velocity_m_s"] == (0.001, -0.0005)
    assert env.unwrapped.mission.world.target.velocity.tolist() == [0.001, -0.0005, 0.015]


@pytest.mark.parametrize("kwargs, match", [
    ({"target_spin_rate_range_rad_s": (0.02, 0.01)}, "target_spin_rate_range_rad_s"),
    ({"target_spin_rate_range_rad_s": (-0.01, 0.01)}, "target_spin_rate_range_rad_s"),
    ({"target_spin_rate_range_rad_s": 0.01}, "target_spin_rate_range_rad_s"),
    ({"target_velocity_range_m_s": -0.001}, "target_velocity_range_m_s"),
    ({"target_velocity_range_m_s": (0.001, 0.002, 0.003)}, "target_velocity_range_m_s"),
])
def test_bad_target_motion_ranges_say_what_is_wrong(kwargs, match):
    with pytest.raises(ValueError, match=match):
        make("FlexCapture-v0", **kwargs)


@pytest.mark.parametrize("spin_rad_s", [0.005, np.deg2rad(20.0)])
@pytest.mark.parametrize("engine", ["compiled", "reference"])
def test_system_momentum_is_kept_through_a_tumbling_capture(engine, spin_rad_s):
    """Issue 13, acceptance 1: a drifting, spinning target, the zero-residual baseline through
    approach, grasp and stabilisation - slow enough to be met at rest (through an impact), and at
    20 deg/s, where the hand turns with the target and creeps onto the handle (the grasp closes
    before the gripper touches it: the target's spin goes into the robot at the grasp):
    ``system_momentum()`` of robot + target stays at its reset value to 1e-9 of the momentum
    scale (the largest of the robot's generalized momenta and the target's momentum), with the
    default integrator, in the compiled core and on the readable path."""
    env = make("FlexCapture-v0", engine=engine)
    env.reset(seed=0, options={"target_velocity_m_s": (0.0005, -0.0003), "target_spin_rate_rad_s": spin_rad_s})
    u = env.unwrapped
    assert (u.task.mission.match is not None) == (spin_rad_s > 0.01)
    start = u.system_momentum()
    drift, scale = 0.0, float(np.max(np.abs(u.mission.world.target.momentum())))
    grasped = False
    while True:
        _, _, terminated, truncated, info = env.step(zeros(env))
        world = u.mission.world
        drift = max(drift, float(np.max(np.abs(u.system_momentum() - start))))
        scale = max(scale, float(np.max(np.abs(world.state[2]))))
        grasped = grasped or bool(world.grasped)
        if terminated or truncated:
            break
    assert grasped, info
    assert (info["peak_impact_force_N"] > 1.0) == (u.task.mission.match is None), info  # the slow one: an impact
    assert drift <= 1e-9 * scale, f"momentum drift {drift:.3e} > 1e-9 x {scale:.3e}"


def test_target_motion_entries_follow_the_coasting_target():
    """``observe_target_motion``: before the hand meets it, the free target's attitude grows as
    omega t and its handle point moves at the observed handle velocity (the central difference of
    the handle's position, hand + handle_to_hand, over two periods agrees to the O(omega^2 r dt^2)
    of a point on a circle); the 34 entries before them are the static layout's."""
    kwargs = dict(obs_noise_std=0.0, observe_target_motion=True)
    env = make("FlexCapture-v0", **kwargs)
    plain = make("FlexCapture-v0", obs_noise_std=0.0)
    options = {"target_velocity_m_s": (0.002, -0.001), "target_spin_rate_rad_s": 0.02}
    obs, _ = env.reset(seed=0, options=options)
    obs_plain, _ = plain.reset(seed=0, options=options)
    layout = env.unwrapped.layout
    assert layout.size == plain.unwrapped.layout.size + 4
    np.testing.assert_array_equal(obs[:plain.unwrapped.layout.size], obs_plain)
    sl, inv = layout.slices, layout.inv_scale
    period = env.unwrapped.config.mission.control_period_s
    handles = []
    for k in range(1, 21):
        obs, *_ = env.step(zeros(env))
        raw = obs.astype(float) / inv
        u = env.unwrapped
        handle = u.mission.world.target.handle_point()
        handles.append((handle, raw[sl["handle_velocity"]]))
        assert raw[sl["target_spin_rate"]][0] == pytest.approx(0.02, rel=1e-6)
        assert raw[sl["target_attitude"]][0] == pytest.approx(0.02 * k * period, rel=1e-6)
    for (h0, _), (_, v1), (h2, _) in zip(handles, handles[1:], handles[2:]):
        np.testing.assert_allclose((h2 - h0) / (2 * period), v1, rtol=0, atol=1e-6)


# ------------------------------------------------------------------------------ FlexCaptureTumbling-v0
def _baseline_episode(env, seed: int) -> dict:
    env.reset(seed=seed)
    while True:
        _, _, terminated, truncated, info = env.step(zeros(env))
        if terminated or truncated:
            return info


def test_tumbling_id_at_rest_reproduces_flexcapture_v0():
    """Issue 13, acceptance 2: ``FlexCaptureTumbling-v0`` with its motion ranges at zero (and its
    tracker exact, as the static task's) draws the same episodes as ``FlexCapture-v0`` from the
    same seeds (the motion draws come last and take nothing at zero), and the zero-residual
    baseline ends them with the same metrics, to 1e-9 (seeds 0..19); only the observation
    differs, by the target-motion entries."""
    still = make("FlexCaptureTumbling-v0", target_spin_rate_range_rad_s=(0.0, 0.0), target_velocity_range_m_s=0.0,
                 target_tracking_noise=None)
    static = make("FlexCapture-v0")
    assert still.observation_space.shape[0] == static.observation_space.shape[0] + 4
    for seed in range(20):
        a, b = _baseline_episode(still, seed), _baseline_episode(static, seed)
        assert a["episode_parameters"] == b["episode_parameters"]
        assert a["failure"] == b["failure"] and a["is_success"] == b["is_success"]
        for key in METRIC_KEYS[1:]:
            assert a[key] == pytest.approx(b[key], rel=1e-9, abs=1e-12), (seed, key)


def test_tumbling_id_draws_a_drifting_spinning_target_and_observes_it():
    """The registered ranges: spin magnitude in [0, 100 deg/s] of either sign, drift within
    +-2 mm/s per axis; the observation carries the target's motion (docstring)."""
    from flexcapture_env.registration import TUMBLING_SPIN_RATE_RANGE_RAD_S, TUMBLING_VELOCITY_RANGE_M_S

    env = make("FlexCaptureTumbling-v0")
    assert TUMBLING_SPIN_RATE_RANGE_RAD_S == pytest.approx((0.0, np.deg2rad(100.0)), rel=1e-15)
    assert set(env.unwrapped.layout.slices) >= {"target_attitude", "handle_velocity", "target_spin_rate"}
    spins = []
    for seed in range(10):
        _, info = env.reset(seed=seed)
        p = info["episode_parameters"]
        assert max(abs(v) for v in p["target_velocity_m_s"]) <= TUMBLING_VELOCITY_RANGE_M_S
        assert abs(p["target_spin_rate_rad_s"]) <= TUMBLING_SPIN_RATE_RANGE_RAD_S[1]
        spins.append(p["target_spin_rate_rad_s"])
    assert min(spins) < 0 < max(spins) and max(np.abs(spins)) > np.deg2rad(5.0)


def test_tumbling_time_limit_covers_an_intercept_that_waits():
    """At 15 deg/s the intercept may wait for the handle to come round (later capture times,
    ``mission.INTERCEPT_MAX_WAIT_S``); the registered TimeLimit still covers that mission."""
    env = make("FlexCaptureTumbling-v0")
    period = env.unwrapped.config.mission.control_period_s
    longest, waited = 0.0, 0
    for seed in range(8):
        for sign in (1.0, -1.0):
            _, info = env.reset(seed=seed)
            options = {**info["episode_parameters"], "target_spin_rate_rad_s": sign * np.deg2rad(15.0)}
            try:
                env.reset(seed=seed, options=options)
            except ValueError:  # given up: nothing to cover
                continue
            mission = env.unwrapped.mission
            _, earliest_s = next(mission._intercepts(mission.history.hand[0]))
            waited += mission.plan.duration_s > earliest_s + 1e-9
            longest = max(longest, mission.time_limit_s)
    assert waited >= 1
    assert int(np.ceil(longest / period)) <= env.spec.max_episode_steps
