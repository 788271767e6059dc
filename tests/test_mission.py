"""The baseline capture mission end to end (issue 3 acceptance 4, issue 4 acceptance 1 and 3)."""
from __future__ import annotations

import json

import numpy as np
import pytest

from agents.cli import main
from flexcapture_env import load_config
from flexcapture_env.mission import (
    INTERCEPT_RETRY_ANGLE_RAD,
    MIN_APPROACH_S,
    MISSION_FAILURE_CODES,
    NOT_STABILISED,
    TIMEOUT,
    CaptureMission,
    Phase,
)
from flexcapture_env.model.target import TargetBody
from flexcapture_env.planning.handle_matching import standoff_point

CONFIGS = ("three_link", "paper_2link")


def run_mission(name, capture_controller="impedance"):
    cfg = load_config(name, overrides={"mission": {"capture_controller": capture_controller}})
    mission = CaptureMission(cfg)
    P0 = mission.world.total_momentum()
    momenta = [P0]
    while not mission.finished and mission.t < mission.time_limit_s:
        mission.apply(mission.baseline_torque())
        momenta.append(mission.world.total_momentum())
    return mission, mission.result(), np.array(momenta)


@pytest.fixture(scope="module", params=CONFIGS)
def missions(request):
    return request.param, run_mission(request.param), run_mission(request.param, "computed_torque")


def test_baseline_mission_goes_through_every_phase(missions):
    name, (mission, result, _), _ = missions
    assert result.success, result.failure
    assert result.failure is None and result.failure_code is None
    phases = set(result.history["phase"])
    assert {Phase.APPROACH, Phase.CAPTURE, Phase.STABILISE, Phase.DONE} <= phases
    m = result.metrics
    assert m["peak_impact_force_N"] > 0, "the hand must meet the handle moving (an impact)"
    assert np.isfinite(m["capture_time_s"]) and m["capture_time_s"] > mission.plan.duration_s * 0.5
    assert m["tracking_rms_m"] < 1e-3, "computed torque tracks the planned hand path within 1 mm RMS"


def test_momentum_of_robot_and_target_is_conserved_through_the_mission(missions):
    """Joint torques and the contact are internal: total p and L_z stay constant (at zero) through
    approach, impact, grasp and stabilisation, within 1e-6 of the momentum scale. The total is zero,
    so the scale is that of the base's own momentum over the run (m0 |v0|, and I0 |w0| + m0 |r0 x v0|)."""
    _, (mission, result, momenta), _ = missions
    q, qd = result.history["q"], result.history["qd"]
    m0, I0 = mission.plant.params.base_mass_kg, mission.plant.params.base_inertia_kgm2
    lin = m0 * np.max(np.hypot(qd[:, 0], qd[:, 1]))
    ang = np.max(I0 * np.abs(qd[:, 2]) + m0 * np.abs(q[:, 0] * qd[:, 1] - q[:, 1] * qd[:, 0]))
    drift = np.max(np.abs(momenta - momenta[0]), axis=0)
    assert lin > 1e-4 and ang > 1e-5, "the base must move for the test to mean something"
    assert drift[0] <= 1e-6 * lin and drift[1] <= 1e-6 * lin and drift[2] <= 1e-6 * ang, (drift, lin, ang)


def test_capture_impedance_lowers_the_peak_impact_force(missions):
    """Issue 4 acceptance 3: the eq. 17-18 capture law against plain tracking, same approach speed."""
    name, (_, impedance, _), (_, tracking, _) = missions
    assert impedance.success and tracking.success
    f_imp, f_ct = impedance.metrics["peak_impact_force_N"], tracking.metrics["peak_impact_force_N"]
    assert f_imp < 0.95 * f_ct, (name, f_imp, f_ct)


def test_paper_robot_base_rotates_three_link_reactionless_does_not(missions):
    """Fig. 2: the non-redundant paper arm turns its base during the approach; the reactionless
    three_link approach keeps it within 1e-3 rad until the impact."""
    name, (mission, result, _), _ = missions
    h = result.history
    approach = h["phase"] == Phase.APPROACH
    dev = np.max(np.abs(h["q"][approach, 2] - h["q"][0, 2]))
    if name == "three_link":
        assert dev < 1e-3
    else:
        assert dev > 1e-2


def test_cli_baseline_writes_plots_and_data(tmp_path):
    out = tmp_path / "bl"
    assert main(["baseline", "--config", "paper_2link", "--out", str(out)]) == 0
    for name in ("fig2_base_displacement.png", "fig3_joint_torques.png", "hand_path.png", "tracking_error.png",
                 "tip_deflection.png", "contact_force.png", "timeseries.csv", "contact.csv", "metrics.json"):
        assert (out / name).stat().st_size > 0, name
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["success"] is True and metrics["peak_impact_force_N"] > 0


def test_cli_errors_are_one_line(capsys, monkeypatch):
    """A bad --config is one line on stderr, before anything compiles: on a cold cache the first run
    announced a minute of compiling and only then the typo."""
    from flexcapture_env import compile as kernels

    monkeypatch.setattr(kernels, "cold_kernels", lambda: ["flexcapture_env.model._kernel.dynamics"])
    monkeypatch.setattr(kernels, "warm_up", lambda report=None: pytest.fail("compiled before the config error"))
    assert main(["baseline", "--config", "no_such_config"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no_such_config" in err[0]


# ------------------------------------------------------------------ failures the mission reports
#: the env's 5 ms physics step: these tests check how a mission ends, not the physics
FAST_STEP = {"simulation": {"dt_s": 0.005}}
#: the intercept planner alone: no handle match (the rest-to-rest approach to where the handle will be)
UNMATCHED = {**FAST_STEP, "mission": {"match_duration_s": 0.0}}


def test_no_grasp_within_the_capture_timeout_fails_with_timeout():
    """A grasp that cannot close (relative-speed condition 1e-9 m/s) ends in TIMEOUT, with its message."""
    cfg = load_config("three_link", overrides={**FAST_STEP, "capture": {"max_relative_speed_m_s": 1e-9},
                                               "mission": {"capture_timeout_s": 0.2}})
    result = CaptureMission(cfg).run()
    assert not result.success and result.failure_code == TIMEOUT == "timeout"
    assert result.failure == "no grasp within 0.2 s of the planned arrival"
    assert result.metrics["peak_impact_force_N"] > 0 and np.isnan(result.metrics["capture_time_s"])


def test_joints_still_moving_after_stabilisation_fail_with_not_stabilised():
    cfg = load_config("three_link", overrides={**FAST_STEP, "mission": {"stabilised_joint_rate_rad_s": 1e-12,
                                                                        "stabilise_duration_s": 0.1}})
    result = CaptureMission(cfg).run()
    assert not result.success and result.failure_code == NOT_STABILISED == "not_stabilised"
    assert result.failure.startswith("not stabilised: a joint still turns at") and "after 0.1 s" in result.failure
    assert np.isfinite(result.metrics["capture_time_s"])


def test_run_to_the_time_limit_fails_with_timeout(monkeypatch):
    mission = CaptureMission(load_config("three_link", overrides=FAST_STEP))
    monkeypatch.setattr(CaptureMission, "time_limit_s", property(lambda self: 0.05))
    result = mission.run()
    assert result.failure_code == TIMEOUT and result.failure == "time limit" and mission.phase == Phase.FAILED
    assert MISSION_FAILURE_CODES == ("force_limit", "escaped", "collision", "timeout", "not_stabilised")


# ------------------------------------------------------------------ a moving target (issue 13)
def _moving_target(cfg, vx: float, vy: float, spin: float):
    from flexcapture_env.model.target import TargetBody

    target = TargetBody.at_rest(cfg.target)
    target.velocity = np.array([vx, vy, spin])
    return target


def test_a_moving_target_is_intercepted_where_its_handle_will_be():
    """The plan of a drifting, spinning target ends where the coasting handle will be at the plan's
    end (less the gripper and handle radii along the approach, plus the overlap: the same aim as for a
    target at rest), with the duration that aim's length takes at the approach speed; and the
    capture at 1.5 deg/s (the handle slower than the grasp's limit: not matched) succeeds (aiming at
    the handle's start position, none in 20 seeds did at 2 deg/s)."""
    cfg = load_config("three_link", overrides=FAST_STEP)
    target = _moving_target(cfg, 0.001, -0.0005, np.deg2rad(1.5))
    mission = CaptureMission(cfg, target=target)
    assert mission.match is None
    duration = mission.plan.duration_s
    hand0 = mission.plant.end_effector(mission.world.q)[:2]
    predicted = target.handle_point_at(duration)
    u = (predicted - hand0) / np.hypot(*(predicted - hand0))
    reach = cfg.contact.gripper_radius_m + cfg.target.handle_radius_m
    aim = predicted - (reach - cfg.mission.contact_overlap_m) * u
    np.testing.assert_allclose(mission.capture_point, aim, rtol=0, atol=1e-7)  # INTERCEPT_TOL_S x handle speed
    assert duration == pytest.approx(np.hypot(*(aim - hand0)) / cfg.mission.approach_speed_m_s, abs=1e-6)
    np.testing.assert_allclose(mission.plan.cartesian_reference(duration)[0], aim, rtol=0, atol=1e-7)  # spline
    result = mission.run()
    assert result.success, result.failure


def test_a_target_at_rest_is_planned_as_before():
    """No motion, no iteration: the aim is the handle's position now (the static mission's plan)."""
    cfg = load_config("three_link", overrides=FAST_STEP)
    mission = CaptureMission(cfg)
    hand0 = mission.plant.end_effector(mission.world.q)[:2]
    assert np.array_equal(mission._aim(mission.target.handle_point(), hand0)[0], mission.capture_point)


def test_the_baseline_gives_up_on_a_target_it_cannot_intercept():
    """A handle running away faster than the approach speed (0.05 m/s) has no intercept: the
    mission refuses to start with a message that says so."""
    cfg = load_config("three_link", overrides=FAST_STEP)
    with pytest.raises(ValueError, match="no intercept"):
        CaptureMission(cfg, target=_moving_target(cfg, -0.06, 0.04, 0.0))  # away from the hand


def _needed_s(mission, t: float) -> float:
    """The approach time [s] to the aim at the handle where it will be at t."""
    hand0 = mission.history.hand[0]
    return mission._aim(mission.target.handle_point_at(t), hand0)[1]


def test_a_handle_faster_than_the_approach_is_met_at_the_earliest_capture_time():
    """At 15 deg/s the handle (0.3 m from the centre of mass) moves at 0.079 m/s, faster than the
    0.05 m/s approach, so the fixed point of the approach time does not attract; the intercept is
    the first root of needed(T) - T: no earlier capture time is reachable in time (checked every
    10 ms from the shortest approach), and at T the approach takes T (the intercept planner of
    unmatched missions: ``match_duration_s: 0``)."""
    cfg = load_config("three_link", overrides=UNMATCHED)
    target = _moving_target(cfg, 0.0, 0.0, np.deg2rad(15.0))
    mission = CaptureMission(cfg, target=target)
    T = mission.plan.duration_s
    assert T > 5.0  # the handle first runs away from the hand
    assert _needed_s(mission, T) == pytest.approx(T, abs=1e-5)
    earlier = np.arange(MIN_APPROACH_S, T - 1e-3, 0.01)
    assert all(_needed_s(mission, t) > t for t in earlier)
    np.testing.assert_allclose(mission.capture_point,
                               mission._aim(target.handle_point_at(T), mission.history.hand[0])[0], atol=1e-12)


def test_an_intercept_out_of_reach_waits_for_the_handle_to_come_round():
    """At -12 deg/s the earliest intercept puts the handle out of the reactionless arm's reach (the
    planner refuses it); the baseline takes the first later capture time, every 10 deg of the
    target's turn, whose aim the planner accepts and the approach reaches in time (unmatched)."""
    from flexcapture_env.planning import plan_capture_trajectory

    cfg = load_config("three_link", overrides=UNMATCHED)
    target = _moving_target(cfg, 0.0, 0.0, np.deg2rad(-12.0))
    mission = CaptureMission(cfg, target=target)
    hand0 = mission.history.hand[0]
    (first_aim, first_t), *_ = mission._intercepts(hand0)
    with pytest.raises(ValueError, match="out of reach"):
        plan_capture_trajectory(mission.model, mission.history.q[0], first_aim, first_t, mode=cfg.mission.plan_mode)
    step = INTERCEPT_RETRY_ANGLE_RAD / np.deg2rad(12.0)
    k = (mission.plan.duration_s - first_t) / step
    assert k >= 1 and k == pytest.approx(round(k), abs=1e-9)
    assert _needed_s(mission, mission.plan.duration_s) <= mission.plan.duration_s
    np.testing.assert_allclose(mission.capture_point,
                               mission._aim(target.handle_point_at(mission.plan.duration_s), hand0)[0], atol=1e-12)


def _first_contact_relative_speed(mission) -> tuple[float, bool]:
    """(hand - handle relative speed at the first contact [m/s], grasped) of a mission run to its end."""
    speed = None
    while not mission.finished:
        mission.apply(mission.baseline_torque())
        w = mission.world
        if speed is None and w.last_contact is not None and w.last_contact.gap_m <= 0.0 and not w.grasped:
            _, _, hand_v = w.hand_state()
            speed = w._relative_speed(hand_v)
    return (np.nan if speed is None else speed), mission.result().success


def test_the_hand_matches_a_fast_handle_from_outside_and_the_grasp_closes():
    """At 20 deg/s the handle moves at 0.105 m/s, 10x the grasp's relative-speed limit (0.01 m/s).
    The rest-to-rest intercept (``match_duration_s: 0``) waits where the handle will pass: the
    handle or the body strikes the hand and the capture fails. The matched mission arrives at rest on
    the standoff outside the body, turns with the target down the stem and creeps onto the handle:
    the grasp closes with the hand within the limit of the handle, and the gripper stays clear of
    the body throughout."""
    cfg = load_config("three_link", overrides=FAST_STEP)
    spin = np.deg2rad(20.0)
    target = _moving_target(cfg, 0.0, 0.0, spin)
    handle_speed = float(np.hypot(*target.point_velocity(target.handle_point())))
    assert handle_speed == pytest.approx(spin * 0.3, rel=1e-9)
    plain = CaptureMission(load_config("three_link", overrides={**FAST_STEP, "mission": {"match_duration_s": 0.0}}),
                           target=_moving_target(cfg, 0.0, 0.0, spin))
    assert plain.match is None
    plain_speed, plain_ok = _first_contact_relative_speed(plain)
    assert not plain_ok and plain.failure_code in ("timeout", "collision")
    matched = CaptureMission(cfg, target=target)
    assert matched.match is not None and matched.match.start_s == matched.plan.duration_s
    np.testing.assert_allclose(matched.plan.cartesian_reference(matched.plan.duration_s)[0],
                               standoff_point(matched.aimed, matched.plan.duration_s, cfg.mission.match_standoff_m),
                               rtol=0, atol=1e-12)
    speed, ok = _first_contact_relative_speed(matched)
    assert ok, matched.failure
    assert np.isnan(speed) or speed < cfg.capture.max_relative_speed_m_s
    result = matched.result()
    h = result.history
    clearance = [TargetBody(cfg.target, np.asarray(pose, float)).body_distance_m(hand)
                 for pose, hand, phase in zip(h["target_pose"], h["hand"], h["phase"]) if phase < 3]
    assert min(clearance) > cfg.contact.gripper_radius_m
    # the history records the reference the hand was steered to: until the grasp the hand is within
    # 1 mm of it (measured 0.46 mm), also while the reference turns with the target after the plan
    before = np.asarray(h["phase"]) < 3
    deviation = np.hypot(*(np.asarray(h["hand"]) - np.asarray(h["hand_reference"])).T)
    assert np.max(deviation[before]) < 1e-3


@pytest.mark.parametrize("spin_deg_s", [20.0, -40.0])  # at +40 deg/s no arrival keeps the arm clear here
def test_a_matched_capture_timeout_counts_from_the_end_of_the_blend(spin_deg_s):
    """A matched mission's planned arrival is the end of its blend: the co-rotating approach
    (``match_duration_s``, or shorter, the time the target takes to turn ``match_max_turn_rad``)
    and ``match_blend_s`` after the plan's end T; the capture timeout and the time limit count
    from it."""
    cfg = load_config("three_link", overrides=FAST_STEP)
    omega = np.deg2rad(spin_deg_s)
    mission = CaptureMission(cfg, target=_moving_target(cfg, 0.0, 0.0, omega))
    T, match, s = mission.plan.duration_s, mission.match, cfg.mission
    assert match.duration_s == min(s.match_duration_s, s.match_max_turn_rad / abs(omega))
    assert match.end_s == pytest.approx(T + match.duration_s + s.match_blend_s, rel=1e-12)
    assert mission.arrival_s == match.end_s
    assert mission.time_limit_s == pytest.approx(match.end_s + s.capture_timeout_s + s.stabilise_duration_s,
                                                 rel=1e-12)
    result = mission.run()
    assert result.success, mission.failure
    assert T < result.metrics["capture_time_s"] < mission.arrival_s + s.capture_timeout_s


def test_handle_points_at_equals_handle_point_at():
    """The vectorised prediction of the coasting handle (the matched mission's clearance checks)
    equals the scalar one to 1e-15 m (numpy's and libm's trigonometry may differ in the last bit)."""
    cfg = load_config("three_link", overrides=FAST_STEP)
    target = _moving_target(cfg, 0.002, -0.001, np.deg2rad(70.0))
    t = np.linspace(0.0, 40.0, 97)
    np.testing.assert_allclose(target.handle_points_at(t), [target.handle_point_at(tk) for tk in t], rtol=0, atol=1e-15)
