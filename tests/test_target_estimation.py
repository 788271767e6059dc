"""Phase 1's target tracker (``planning.target_estimation``) against the least-squares theory."""
from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from flexcapture_env import load_config
from flexcapture_env.model.target import TargetBody
from flexcapture_env.planning.target_estimation import TrackingSensor, estimate_target, fit_track, measure_track
from flexcapture_env.registration import register_envs

register_envs()


def _coasting_target() -> TargetBody:
    target = TargetBody.at_rest(load_config("three_link").target)
    target.velocity = np.array([0.0015, -0.001, np.deg2rad(10.0)])
    return target


def test_an_exact_tracker_recovers_the_coasting_target():
    target = _coasting_target()
    estimate = estimate_target(target, TrackingSensor(0.0, 0.0), np.random.default_rng(0))
    np.testing.assert_allclose(estimate.pose, target.pose, rtol=0, atol=1e-12)
    np.testing.assert_allclose(estimate.velocity, target.velocity, rtol=0, atol=1e-13)


def test_the_tracker_is_unbiased_with_the_least_squares_standard_errors():
    """Over 400 seeded tracks the estimates scatter about the truth with the Gauss-Markov standard
    errors sigma sqrt(1/N + mean(t)^2 / S_tt) (pose at t = 0) and sigma / sqrt(S_tt) (rates): the
    sample std within 4 of its own standard errors (1 / sqrt(2 n) = 3.5 % relative), the mean
    within 4 standard errors of the mean."""
    target = _coasting_target()
    sensor = TrackingSensor(0.002, np.deg2rad(0.5))
    rng = np.random.default_rng(11)
    fits = [fit_track(*measure_track(target, sensor, rng)) for _ in range(400)]
    poses, rates = np.array([f[0] for f in fits]), np.array([f[1] for f in fits])
    se_pose, se_rate = sensor.standard_errors()
    n = len(fits)
    for values, truth, se in ((poses, target.pose, se_pose), (rates, target.velocity, se_rate)):
        np.testing.assert_array_less(np.abs(values.mean(axis=0) - truth), 4 * se / np.sqrt(n))
        np.testing.assert_array_less(np.abs(values.std(axis=0, ddof=1) / se - 1.0), 4 / np.sqrt(2 * n))
    assert se_rate[2] == pytest.approx(np.deg2rad(0.5) * 0.03413, rel=1e-3)  # the module docstring's figure


def test_the_tumbling_id_plans_on_the_estimate_and_moves_the_truth():
    env = gym.make("flexcapture_env:FlexCaptureTumbling-v0")
    _, info = env.reset(seed=3)
    mission = env.unwrapped.mission
    truth = [*info["episode_parameters"]["target_velocity_m_s"], info["episode_parameters"]["target_spin_rate_rad_s"]]
    np.testing.assert_array_equal(mission.world.target.velocity, truth)
    assert mission.aimed is not mission.target
    se_pose, se_rate = env.unwrapped.options.tracking_sensor().standard_errors()
    assert 0 < np.max(np.abs(mission.aimed.velocity - mission.target.velocity) / se_rate) < 5
    static = gym.make("flexcapture_env:FlexCapture-v0")
    static.reset(seed=3)
    assert static.unwrapped.mission.aimed is static.unwrapped.mission.target  # exact: the static task as before


@pytest.mark.parametrize("bad", [(0.001,), (-0.001, 0.01), ("a", 0.01), 0.002, (0.001, float("nan"))])
def test_bad_tracking_noise_says_what_is_wrong(bad):
    with pytest.raises(ValueError, match="target_tracking_noise"):
        gym.make("flexcapture_env:FlexCapture-v0", target_tracking_noise=bad)
