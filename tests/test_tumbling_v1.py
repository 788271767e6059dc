"""FlexCaptureTumbling-v1 (issue 24): the draw is the registered law's, the baseline never gives up
(``standoff_mission.StandoffMission``), the stack is brought to rest with the reaction wheel, and the
compiled core equals the readable path.

Truths nobody here chose: the registered law itself (a Kolmogorov-Smirnov test of the drawn spin
magnitudes against the uniform law and a binomial test of the signs, at the 1 % level, with a
fixed seed: deterministic), momentum conservation of robot + target + wheel (no external force
or torque acts on the three together), and the geometry of the body's swept disc.
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from gymnasium.utils import seeding
from scipy import stats
from test_batched_core import CHAOTIC_REL_TOL, _assert_pairs, _episode_pair

from flexcapture_env.config import load_config
from flexcapture_env.envs.randomization import sample_parameters
from flexcapture_env.envs.task import CaptureTask, EnvOptions
from flexcapture_env.model.robot import FlexibleSpaceRobot
from flexcapture_env.model.target import TargetBody, body_distance_m
from flexcapture_env.planning import _reference_kernel
from flexcapture_env.planning.inverse_kinematics import rigid_configuration, solve_ik_along_path
from flexcapture_env.planning.standoff import HoldReference, StandoffGeometry, standoff_candidates
from flexcapture_env.planning.trig_spline import CartesianTrigSpline
from flexcapture_env.registration import ENV_KWARGS, TUMBLING_SPIN_RATE_RANGE_RAD_S
from flexcapture_env.standoff_mission import IK_ATOL, IK_RTOL, StandoffMission

V1 = {"config": "three_link", **ENV_KWARGS["FlexCaptureTumbling-v1"]}
#: the KS test's size: the acceptance's 10,000 draws
N_DRAWS = 10_000
#: resets the unit test plans (the 10,000 planned resets are ``benchmarks/bench_resets.py``'s)
N_PLANNED_RESETS = 150


def v1_task() -> CaptureTask:
    return CaptureTask(EnvOptions.from_kwargs(V1))


def test_a_reset_draws_exactly_the_registered_law_once() -> None:
    """The env's reset takes one draw of ``sample_parameters`` (no redraw): the same generator gives
    the same parameters, and the generator has moved past that one draw and the tracker's samples."""
    task = v1_task()
    for seed in range(20):
        rng_env, rng_law = seeding.np_random(seed)[0], seeding.np_random(seed)[0]
        task.reset(rng_env)
        assert task.params == sample_parameters(rng_law, task.config, task.ranges), seed


def test_drawn_spins_follow_the_registered_law() -> None:
    """10,000 draws with a fixed seed: |omega| uniform on the registered range (KS statistic under
    its 1 % critical value) and the sign + with probability 1/2 (binomial test p > 0.01)."""
    task = v1_task()
    rng = seeding.np_random(2024)[0]
    spins = np.array([sample_parameters(rng, task.config, task.ranges).target_spin_rate_rad_s
                      for _ in range(N_DRAWS)])
    lo, hi = TUMBLING_SPIN_RATE_RANGE_RAD_S
    ks = stats.kstest(np.abs(spins), stats.uniform(loc=lo, scale=hi - lo).cdf)
    critical = stats.kstwo.ppf(0.99, N_DRAWS)  # the statistic's 1 % critical value for n draws
    assert ks.statistic < critical, (ks.statistic, critical)
    assert stats.binomtest(int(np.sum(spins > 0)), N_DRAWS, 0.5).pvalue > 0.01


def test_the_baseline_plans_every_drawn_target() -> None:
    """Seeded resets of v1 (every target of the registered law, fast and slow, both signs): each
    is planned - a reset the baseline could not plan raises, there is no redraw."""
    task = v1_task()
    rng = seeding.np_random(7)[0]
    signs = set()
    for _ in range(N_PLANNED_RESETS):
        task.reset(rng)
        assert isinstance(task.mission, StandoffMission)
        signs.add(np.sign(task.params.target_spin_rate_rad_s))
    assert signs == {-1.0, 1.0}


def test_the_compiled_match_link_check_equals_the_readable_one() -> None:
    """``StandoffMission._match_links_clear`` by its compiled twin (``_clearance_kernel``) gives the
    readable check's answer for the match of seeded v1 resets and elbows all round the matched hand
    (1.5 link lengths away: chords that cross the body and chords that stay out, both met)."""
    task = v1_task()
    rng = seeding.np_random(11)[0]
    answers = set()
    for _ in range(20):
        task.reset(rng)
        m = task.mission
        if m.hold is None:
            continue
        hand = m.hold.evaluate(m.match.start_s)[0]
        reach = 1.5 * float(m.model.params.length_m[-1])
        for phi in np.linspace(0.0, 2.0 * math.pi, 24, endpoint=False):
            elbow = hand + reach * np.array([math.cos(phi), math.sin(phi)])
            compiled = m._match_links_clear(m.match, elbow)
            assert compiled == m._match_links_clear_readable(m.match, elbow), (phi, elbow)
            answers.add(compiled)
    assert answers == {True, False}


def test_the_round_chain_at_its_loose_tolerance_keeps_the_plans_elbows() -> None:
    """The round's arm chain runs its IK at ``CHAIN_IK_RTOL`` (a check's prediction); re-chained at the
    plans' ``IK_RTOL`` from the same entries, every elbow of 20 seeded resets' chains lies within
    0.1 mm of it (5 thousandths of the 2 cm ``LINK_KEEP_M`` the elbow is checked against)."""
    task = v1_task()
    rng = seeding.np_random(13)[0]
    worst, steps = 0.0, 0
    for _ in range(20):
        task.reset(rng)
        m = task.mission
        for chain in m._chains.values():
            q = chain[0][0]
            for q_loose, elbow, _ in chain[1:]:
                if elbow is None:
                    break
                hand = m.model.end_effector(q)
                target = m.model.end_effector(q_loose)[:2]  # the chord's end (the hand is polished onto it)
                ik = solve_ik_along_path(m.model, q, CartesianTrigSpline(hand[:2], target, hand[2], 1.0),
                                         np.array([0.0, 1.0]), mode=m.settings.plan_mode, backend="compiled",
                                         rtol=IK_RTOL, atol=IK_ATOL)
                q = rigid_configuration(m.model, ik.base_poses[-1], ik.joint_angles[-1])
                pose = m.model.end_effector(q)
                tight = pose[:2] - float(m.model.params.length_m[-1]) * np.array([math.cos(pose[2]), math.sin(pose[2])])
                worst = max(worst, float(np.hypot(*(tight - elbow))))
                steps += 1
    assert steps > 50, steps
    assert worst < 1e-4, worst


def _geometry():
    cfg = load_config("three_link")
    model = FlexibleSpaceRobot(cfg)
    q0, _ = model.zero_state()
    q = rigid_configuration(model, q0[model.base_slice], q0[model.joint_slice])
    return cfg, model, model.end_effector(q)[:2], model.point_on_link(q, 0, 0.0)


@pytest.mark.parametrize("omega", [0.05, -0.05, 0.5, -0.5, 1.7, -1.7])
def test_the_hold_keeps_the_gripper_out_of_the_swept_body(omega: float) -> None:
    """Both spin directions get a plan, and the hold reference (round the circle, wait) keeps the
    gripper ``match_clearance_m`` out of the predicted body at every instant up to the meeting."""
    cfg, model, hand0, shoulder = _geometry()
    target = TargetBody.at_rest(cfg.target)
    target.velocity = np.array([0.002, -0.001, omega])
    geometry = StandoffGeometry.of(cfg, model)
    candidates = list(standoff_candidates(geometry, target.pose, target.velocity, hand0, shoulder,
                                          min(2.0 * abs(omega), 1.0), 2.5))
    assert candidates
    c = candidates[0]
    hold = HoldReference(c.t_entry_s, c.t_round_s, c.phi_entry, c.phi_meet, geometry.standoff_radius_m,
                         *target.pose[:2], *target.velocity[:2])
    t = np.arange(c.t_entry_s, c.arrival_s, 0.01)
    points = np.array([hold.evaluate(tk)[0] for tk in t])
    distance = body_distance_m(cfg.target.size_m, target.pose + t[:, None] * target.velocity, points)
    keep = cfg.contact.gripper_radius_m + cfg.mission.match_clearance_m
    assert np.min(distance) >= keep
    # the stem points at the meeting angle at the meeting: the standoff point arrives at the hand
    offset = cfg.target.handle_offset_m
    beta = target.pose[2] + omega * c.arrival_s + math.atan2(offset[1], offset[0])
    assert abs(math.remainder(beta - c.phi_meet, 2.0 * math.pi)) < 1e-9


def test_compiled_hold_reference_equals_the_readable() -> None:
    rng = np.random.default_rng(3)
    for _ in range(50):
        hold = HoldReference(*rng.uniform(0.5, 5.0, 2), *rng.uniform(-3.0, 3.0, 2), 0.4, *rng.uniform(-1, 3, 2),
                             *rng.uniform(-0.003, 0.003, 2))
        for t in rng.uniform(0.0, 12.0, 5):
            p, v, a = np.empty(2), np.empty(2), np.empty(2)
            _reference_kernel.hold_reference(t, hold.packed, p, v, a)
            for got, want in zip((p, v, a), hold.evaluate(t)):
                np.testing.assert_allclose(got, want, rtol=0, atol=1e-15)


#: v1 seeds with short episodes (fast spins met after a short wait, a slow target by the
#: intercept): their whole episodes, detumble included, in the core and the readable path
CORE_SEEDS = [1, 3, 5]


@pytest.mark.slow
def test_core_equals_the_readable_path_on_v1_episodes() -> None:
    """Acceptance 6: zero residual to 1e-10 (re-plans, the reactionless chase, the wheel's phase 5
    included), and full-scale random residuals to ``CHAOTIC_REL_TOL``."""
    endings: list = []
    _assert_pairs(_episode_pair(V1, CORE_SEEDS, None, max_steps=20_000, endings=endings))
    assert endings.count(None) >= 2, endings
    _assert_pairs(_episode_pair(V1, CORE_SEEDS[:2], 5, max_steps=20_000), CHAOTIC_REL_TOL)


#: momentum drift allowed per unit of its scale over a whole episode: the midpoint rule conserves
#: linear and angular momentum to its Newton tolerance per step (~1e-13 of the scale), the wheel's
#: h_w adds tau_w T_c exactly what the base loses; 1e-9 is the acceptance's bound
MOMENTUM_REL_TOL = 1e-9


@pytest.mark.slow
def test_momentum_of_robot_target_and_wheel_is_kept_through_a_v1_episode() -> None:
    """Acceptance 3: a captured v1 episode with the wheel at work in phase 5 (readable path): the
    momentum of robot + target + wheel stays at its start value to 1e-9 of its scale at every
    control period; the episode ends at rest with the time to rest and the wheel's momentum in its
    metrics."""
    task = v1_task()
    task.reset(seeding.np_random(CORE_SEEDS[0])[0])
    m = task.mission
    w = m.world
    p0 = w.total_momentum()
    scale = float(np.max(np.abs(p0)))
    worst = 0.0
    while not m.finished:
        m.apply(m.baseline_torque())
        worst = max(worst, float(np.max(np.abs(w.total_momentum() - p0))))
    assert m.phase.name == "DONE", m.failure
    assert worst <= MOMENTUM_REL_TOL * scale, (worst, scale)
    metrics = m.metrics()
    assert metrics["time_to_rest_s"] > 0.0 and metrics["peak_wheel_momentum_Nms"] > 0.0
    assert abs(float(w.qd[2])) <= 1e-3


@pytest.mark.slow
def test_momentum_of_robot_target_and_wheel_is_kept_in_the_compiled_core() -> None:
    """Acceptance 3 in the compiled core: the env's ``system_momentum()`` (synced from the core,
    the wheel's h_w included) over the same whole episode, to 1e-9 of its scale."""
    from flexcapture_env.envs.capture_env import FlexCaptureEnv

    env = FlexCaptureEnv(**V1)
    env.reset(seed=CORE_SEEDS[0])
    p0 = env.system_momentum()
    scale = float(np.max(np.abs(p0)))
    worst, info, done = 0.0, {}, False
    while not done:
        _, _, terminated, truncated, info = env.step(np.zeros(3))
        worst = max(worst, float(np.max(np.abs(env.system_momentum() - p0))))
        done = terminated or truncated
    assert info["is_success"], info.get("failure_detail")
    assert info["peak_wheel_momentum_Nms"] > 0.0
    assert worst <= MOMENTUM_REL_TOL * scale, (worst, scale)
