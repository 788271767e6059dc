"""Trajectory planning (``flexcapture_env.planning``): the trigonometric splines, the free-floating
inverse kinematics at the knots, and the whole capture plan executed in the flexible simulation
(acceptance 2 of issue 3).
"""
from __future__ import annotations

import functools

import numpy as np
import pytest

from flexcapture_env import FlexibleSpaceRobot, load_config, simulate
from flexcapture_env.model.momentum import NotRedundantError
from flexcapture_env.planning import (
    CartesianTrigSpline,
    JointSpline,
    cycloidal,
    cycloidal_inverse,
    joint_interpolated_plan,
    plan_capture_trajectory,
    predict_base_motion,
)
from flexcapture_env.planning.inverse_kinematics import _Task, rigid_configuration, solve_ik_along_path

#: Acceptance 2 move: three_link hand 0.3 m in -x (towards the base), in 3 s, then 1 s at rest.
MOVE_3L = np.array([-0.3, 0.0])
T_3L, HOLD = 3.0, 1.0
#: paper_2link: 5 cm in -x in 2 s (its light base limits the free-floating workspace, see below).
MOVE_2L = np.array([-0.05, 0.0])
T_2L = 2.0


@functools.cache
def robot_for(name: str) -> FlexibleSpaceRobot:
    return FlexibleSpaceRobot(load_config(name))


def start_and_target(name: str, move: np.ndarray):
    robot = robot_for(name)
    q0, qd0 = robot.zero_state()
    return robot, q0, qd0, robot.end_effector(q0)[:2] + move


@functools.cache
def plan_for(name: str, mode: str):
    move, T = (MOVE_3L, T_3L) if name == "three_link" else (MOVE_2L, T_2L)
    robot, q0, _, target = start_and_target(name, move)
    if mode == "naive":
        return joint_interpolated_plan(robot, q0, target, T)
    if mode == "naive_same_joint_ends":
        return joint_interpolated_plan(robot, q0, target, T, end="reactionless")
    return plan_capture_trajectory(robot, q0, target, T, mode=mode)


def central_difference(f, t, h=1e-5):
    return (f(t + h) - f(t - h)) / (2 * h)


# ============================================================================================
# trigonometric splines
# ============================================================================================
def test_cycloidal_boundary_conditions_exact():
    s, ds, dds = cycloidal(np.array([0.0, 1.0]))
    assert s[0] == 0.0 and abs(s[1] - 1.0) < 1e-15
    assert np.all(ds == 0.0) and np.all(dds == 0.0)
    tau = np.linspace(0, 1, 1001)
    s = cycloidal(tau)[0]
    assert np.all(np.diff(s) > 0)
    np.testing.assert_allclose(cycloidal(cycloidal_inverse(s))[0], s, rtol=0, atol=2e-15)
    np.testing.assert_allclose(cycloidal_inverse(s)[100:-100], tau[100:-100], rtol=0, atol=1e-13)
    assert cycloidal_inverse(0.0) == 0.0 and cycloidal_inverse(1.0) == 1.0
    with pytest.raises(ValueError):
        cycloidal_inverse(1.5)


def test_cartesian_spline_boundaries_and_derivatives():
    path = CartesianTrigSpline([1.0, 0.5], [0.8, 0.7], 0.3, 2.5)
    p, v, a = path.evaluate(np.array([0.0, 2.5]))
    np.testing.assert_allclose(p, [[1.0, 0.5], [0.8, 0.7]], rtol=0, atol=1e-15)
    assert np.all(v == 0.0) and np.all(a == 0.0)
    t = np.linspace(0.05, 2.45, 37)
    p, v, a = path.evaluate(t)
    assert p.shape == v.shape == a.shape == (37, 2)
    np.testing.assert_allclose(v, central_difference(lambda x: path.evaluate(x)[0], t), rtol=0, atol=1e-9)
    np.testing.assert_allclose(a, central_difference(lambda x: path.evaluate(x)[1], t), rtol=0, atol=1e-9)
    # straight line, peak speed 2 L / T at mid-time, constant hand angle, rest outside [0, T]
    assert abs(np.linalg.norm(path.evaluate(1.25)[1]) - 2 * path.length_m / 2.5) < 1e-14
    np.testing.assert_allclose(path.pose(t)[:, 2], 0.3)
    p_after, v_after, a_after = path.evaluate(3.0)
    np.testing.assert_allclose(p_after, path.end_xy, atol=1e-15)
    assert np.all(v_after == 0.0) and np.all(a_after == 0.0)
    with pytest.raises(ValueError, match="duration_s"):
        CartesianTrigSpline([0, 0], [1, 0], 0.0, -1.0)
    with pytest.raises(ValueError, match="end_xy"):
        CartesianTrigSpline([0, 0], [1, 0, 0], 0.0, 1.0)


def test_joint_spline_hits_knots_and_is_c2():
    rng = np.random.default_rng(3)
    s_k = np.linspace(0, 1, 7)
    values = np.cumsum(rng.normal(0, 0.1, (7, 3)), axis=0)
    T = 2.0
    spline = JointSpline(s_k, values, T, end_slopes=(np.zeros(3), np.ones(3)))
    t_k = T * cycloidal_inverse(s_k)
    np.testing.assert_allclose(spline.evaluate(t_k)[0], values, rtol=0, atol=1e-12)
    th, thd, thdd = spline.evaluate(np.array([0.0, T]))
    assert np.all(thd == 0.0) and np.all(thdd == 0.0)
    t = np.linspace(0.03, 1.97, 41)
    t = t[np.min(np.abs(t[:, None] - t_k[None, :]), axis=1) > 1e-3]  # the jerk jumps at the knots
    _, thd, thdd = spline.evaluate(t)
    fd_v, fd_a = (central_difference(lambda x, i=i: spline.evaluate(x)[i], t) for i in (0, 1))
    np.testing.assert_allclose(thd, fd_v, rtol=0, atol=1e-8 * np.abs(thd).max())
    np.testing.assert_allclose(thdd, fd_a, rtol=0, atol=1e-8 * np.abs(thdd).max())
    # C2 at the interior knots: acceleration continuous (left and right limits agree)
    eps = 1e-9
    for tk in t_k[1:-1]:
        left, right = spline.evaluate(tk - eps)[2], spline.evaluate(tk + eps)[2]
        assert np.max(np.abs(left - right)) < 1e-6
    # two knots without slopes: a straight joint-space line
    line = JointSpline(np.array([0.0, 1.0]), values[[0, -1]], T)
    np.testing.assert_allclose(line.of_path(0.4), 0.6 * values[0] + 0.4 * values[-1], atol=1e-15)
    with pytest.raises(ValueError, match="knot_s"):
        JointSpline(np.array([0.0, 0.5]), values[:2], T)


def test_scalar_evaluation_equals_the_array_path():
    """The per-control-step path (one float time: math and the spline's cubic by hand) equals
    the numpy / scipy path at every time, knots and both ends included, to 1e-15."""
    rng = np.random.default_rng(4)
    s_k = np.linspace(0, 1, 6)
    T = 1.7
    joint = JointSpline(s_k, np.cumsum(rng.normal(0, 0.1, (6, 3)), axis=0), T)
    hand = CartesianTrigSpline(np.array([0.1, 0.2]), np.array([0.5, -0.3]), 0.2, T)
    times = np.concatenate([np.linspace(-0.3, T + 0.3, 301), T * cycloidal_inverse(s_k)])
    for t in times:
        for spline in (joint, hand):
            for fast, reference in zip(spline.evaluate(float(t)), spline.evaluate(np.array(t))):
                np.testing.assert_allclose(fast, reference, rtol=0, atol=1e-15 * max(1.0, np.abs(reference).max()))


# ============================================================================================
# free-floating inverse kinematics at the knots
# ============================================================================================
@pytest.mark.parametrize(
    "name, mode",
    [("three_link", "reactionless"), ("three_link", "generalized_jacobian"), ("paper_2link", "generalized_jacobian")],
)
def test_knots_are_hit_and_base_poses_are_consistent(name, mode):
    robot = robot_for(name)
    plan = plan_for(name, mode)
    assert plan.knot_joint_angles.shape == (plan.knot_s.size, robot.n_joints)
    assert plan.knot_base_poses.shape == (plan.knot_s.size, 3)
    for s, base, angles in zip(plan.knot_s, plan.knot_base_poses, plan.knot_joint_angles):
        hand = robot.end_effector(rigid_configuration(robot, base, angles))
        assert np.linalg.norm(hand[:2] - plan.cartesian.point(s)) < 1e-9  # brief: < 1e-6 m
        if mode == "generalized_jacobian" and robot.n_joints == 3:
            assert abs(hand[2] - plan.cartesian.angle_rad) < 1e-9  # hand angle held
    np.testing.assert_allclose(plan.knot_times, plan.duration_s * cycloidal_inverse(plan.knot_s))
    # the joint reference passes the knots at the knot times
    np.testing.assert_allclose(plan.joint_reference(plan.knot_times)[0], plan.knot_joint_angles, atol=1e-12)
    # the base poses the IK predicts are what the zero-momentum kinematics give along the spline
    base = predict_base_motion(robot, rigid_configuration(robot, plan.knot_base_poses[0], plan.knot_joint_angles[0]),
                               plan.joint_spline.of_path, plan.knot_s)
    np.testing.assert_allclose(base, plan.knot_base_poses, rtol=0, atol=1e-8)
    # between the knots the C2 joint spline keeps the hand on the line (rigid model, 11 knots)
    s = np.linspace(0, 1, 61)
    start = rigid_configuration(robot, plan.knot_base_poses[0], plan.knot_joint_angles[0])
    bases = predict_base_motion(robot, start, plan.joint_spline.of_path, s)
    hands = np.array([robot.end_effector(rigid_configuration(robot, b, plan.joint_spline.of_path(si)))[:2]
                      for b, si in zip(bases, s)])
    assert np.linalg.norm(hands - plan.cartesian.point(s), axis=1).max() < 1e-6
    if mode == "reactionless":
        np.testing.assert_allclose(plan.knot_base_poses[:, 2], plan.knot_base_poses[0, 2], rtol=0, atol=1e-12)
    else:
        assert abs(plan.predicted_base_rotation_rad) > 1e-2


@pytest.mark.parametrize("name, mode", [("three_link", "reactionless"), ("three_link", "generalized_jacobian"),
                                        ("three_link", "fixed_base"), ("paper_2link", "generalized_jacobian"),
                                        ("paper_2link", "fixed_base")])
def test_compiled_ik_step_equals_the_readable_one(name, mode):
    """The compiled resolved-rate step (``_ik_kernel``, what the numba backend plans with) equals
    ``_Task.system`` + ``solve`` (readable, maps from ``free_floating_maps`` of the numpy-backend
    robot, i.e. the independent equations of ``equations.py``) at random configurations, rates and
    Newton steps, to 1e-12; the whole knot plan of both paths agrees to 1e-12."""
    robot = robot_for(name)
    reference_robot = FlexibleSpaceRobot(load_config(name), backend="numpy")
    move = MOVE_3L if name == "three_link" else MOVE_2L
    _, q0, _, target = start_and_target(name, move)
    hand0 = robot.end_effector(q0)
    path = CartesianTrigSpline(hand0[:2], target, float(hand0[2]), 1.0)
    fast, slow = _Task(robot, path, mode), _Task(reference_robot, path, mode)
    assert fast.compiled and not slow.compiled
    rng = np.random.default_rng(11)
    x0 = np.concatenate([q0[robot.base_slice], q0[robot.joint_slice]])
    for _ in range(20):
        x = x0 + rng.normal(0.0, 0.05, x0.shape)
        s = float(rng.uniform(0, 1))
        for gain in (0.0, 10.0):
            np.testing.assert_allclose(fast.rates(x, s, gain), slow.rates(x, s, gain), rtol=0, atol=1e-12)
        step_fast, e_fast, p_fast = fast._newton_step(x, s, 0.0)
        step_slow, e_slow, p_slow = slow._newton_step(x, s, 0.0)
        np.testing.assert_allclose(step_fast, step_slow, rtol=0, atol=1e-12)
        assert e_fast == pytest.approx(e_slow, rel=1e-12) and p_fast == pytest.approx(p_slow, rel=1e-12)
    if mode != "fixed_base":
        knots = np.linspace(0.0, 1.0, 4)
        a = solve_ik_along_path(robot, q0, path, knots, mode=mode)
        b = solve_ik_along_path(reference_robot, q0, path, knots, mode=mode)
        for u, v in ((a.joint_angles, b.joint_angles), (a.base_poses, b.base_poses), (a.joint_slopes, b.joint_slopes)):
            np.testing.assert_allclose(u, v, rtol=0, atol=1e-12)


def test_rigid_simulation_follows_the_predicted_base_motion():
    """Rigid links (flexible coordinates fixed), joints prescribed along the reference: the base of
    the simulated free-floating robot ends where the planner predicted it, the hand on the target."""
    robot, q0, qd0, target = start_and_target("paper_2link", MOVE_2L)
    plan = plan_for("paper_2link", "generalized_jacobian")
    fixed = list(range(robot.flex_slice.start, robot.n_dof))
    res = simulate(robot, q0, qd0, T_2L, 1e-3, fixed=fixed, prescribed=plan.prescribed())
    np.testing.assert_allclose(res.q[-1, robot.base_slice], plan.knot_base_poses[-1], rtol=0, atol=1e-5)
    assert np.linalg.norm(robot.end_effector(res.q[-1])[:2] - target) < 1e-5


def test_plan_rejects_bad_requests():
    robot, q0, _, target = start_and_target("three_link", MOVE_3L)
    with pytest.raises(ValueError, match="out of reach"):
        plan_capture_trajectory(robot, q0, [5.0, 0.0], 3.0)
    with pytest.raises(ValueError, match="target_xy"):
        plan_capture_trajectory(robot, q0, [1.0, 0.0, 0.0], 3.0)
    with pytest.raises(ValueError, match="duration_s"):
        plan_capture_trajectory(robot, q0, target, 0.0)
    with pytest.raises(ValueError, match="n_knots"):
        plan_capture_trajectory(robot, q0, target, 3.0, n_knots=1)
    with pytest.raises(ValueError, match="mode"):
        plan_capture_trajectory(robot, q0, target, 3.0, mode="magic")
    with pytest.raises(ValueError, match="q0"):
        plan_capture_trajectory(robot, q0[:-1], target, 3.0)
    robot2, q2, _, target2 = start_and_target("paper_2link", MOVE_2L)
    with pytest.raises(NotRedundantError):
        plan_capture_trajectory(robot2, q2, target2, 2.0, mode="reactionless")


def test_paper_2link_free_floating_workspace_is_smaller_than_the_arm_reach():
    """Within the arm's reach of the (initial) shoulder, but the generalized Jacobian of the light
    paper_2link base turns singular 11 mm down the line: reported as out of reach, not a blow-up."""
    robot, q0, _, target = start_and_target("paper_2link", np.array([0.0, -0.05]))
    assert np.linalg.norm(target - robot.point_on_link(q0, 0, 0.0)) < 0.4
    with pytest.raises(ValueError, match="out of reach.*singular"):
        plan_capture_trajectory(robot, q0, target, 2.0, mode="generalized_jacobian")


# ============================================================================================
# Acceptance 2: executed in the flexible simulation
# ============================================================================================
def execute(name: str, mode: str, t_final: float, rigid: bool = False):
    """Joints prescribed along the plan's reference; base and (unless ``rigid``) links free."""
    robot, q0, qd0, target = start_and_target(name, MOVE_3L if name == "three_link" else MOVE_2L)
    plan = plan_for(name, mode)
    fixed = list(range(robot.flex_slice.start, robot.n_dof)) if rigid else None
    res = simulate(robot, q0, qd0, t_final, 1e-3, fixed=fixed, prescribed=plan.prescribed())
    theta0 = res.q[:, 2] - res.q[0, 2]
    miss = np.linalg.norm(robot.end_effector(res.q[-1])[:2] - target)
    tip = max(np.abs(res.q[:, robot.tip_indices(k)[1]]).max() for k in range(robot.n_links))
    return plan, res, theta0, miss, tip


def test_three_link_reactionless_move_keeps_base_attitude():
    _, _, theta0, miss, tip = execute("three_link", "reactionless", T_3L + HOLD)
    _, _, theta0_rigid, _, _ = execute("three_link", "reactionless", T_3L + HOLD, rigid=True)
    _, _, theta0_naive, miss_naive, _ = execute("three_link", "naive", T_3L + HOLD)
    _, _, theta0_same, miss_same, _ = execute("three_link", "naive_same_joint_ends", T_3L + HOLD)
    rl, nv, same, rl_rigid = (np.abs(x).max() for x in (theta0, theta0_naive, theta0_same, theta0_rigid))
    print(f"\nthree_link 0.3 m move in {T_3L} s (+{HOLD} s at rest), flexible links free "
          f"(max tip deflection {tip * 1e3:.2f} mm):\n"
          f"  reactionless plan:          max |theta0 - theta0(0)| = {rl:.3e} rad, hand miss {miss * 1e3:.3f} mm\n"
          f"    (same plan, links rigid: {rl_rigid:.1e} rad: the rest is the flexible disturbance a_f q_f_dot)\n"
          f"  naive fixed-base IK + joint line: {nv:.3e} rad ({nv / rl:.0f}x), hand miss {miss_naive * 1e3:.1f} mm\n"
          f"  naive joint line, same joint end points: {same:.3e} rad ({same / rl:.1f}x), "
          f"hand miss {miss_same * 1e3:.3f} mm")
    assert tip > 1e-4, "the links must actually deflect"
    assert rl < 1e-3
    assert rl_rigid < 1e-6
    assert nv > 5 * rl
    assert same > 2 * rl
    assert miss < 1e-3  # the flexible arm still puts the hand on the target (rigid plan)


def test_paper_2link_base_rotates():
    """Two joints cannot hold the base attitude while the hand follows the line (paper Fig. 2)."""
    plan, res, theta0, miss, _ = execute("paper_2link", "generalized_jacobian", T_2L + 0.5)
    print(f"\npaper_2link 5 cm move: base rotates {theta0[-1]:.4f} rad "
          f"(planned {plan.predicted_base_rotation_rad:.4f}), "
          f"base moves {np.linalg.norm(res.q[-1, :2] - res.q[0, :2]) * 1e3:.2f} mm, hand miss {miss:.2e} m")
    assert abs(theta0[-1]) > 0.05
    assert abs(theta0[-1] - plan.predicted_base_rotation_rad) < 1e-3 * abs(plan.predicted_base_rotation_rad)
    assert miss < 1e-4


# ------------------------------------------------------------------ the moving handle's match (issue 13)
def _matched_mission(spin_deg: float = 15.0, drift=(0.001, -0.0005)):
    from flexcapture_env.mission import CaptureMission
    from flexcapture_env.model.target import TargetBody

    cfg = load_config("three_link", overrides={"simulation": {"dt_s": 0.005}})
    target = TargetBody.at_rest(cfg.target)
    target.velocity = np.array([drift[0], drift[1], np.deg2rad(spin_deg)])
    return CaptureMission(cfg, target=target)


def test_the_matched_reference_kernel_equals_the_readable_law():
    """``_reference_kernel.matched_reference`` gives bitwise the values of ``HandleMatch.reference``
    from its start on: the co-rotating Hermite, the blend, the creep and after it."""
    from flexcapture_env.planning._reference_kernel import matched_reference

    mission = _matched_mission()
    match = mission.match
    readable = match.reference(mission.plan)
    packed = match.packed
    p, v, a = np.empty(2), np.empty(2), np.empty(2)
    for t in np.linspace(match.start_s, match.end_s + 1.0, 301):
        matched_reference(t, packed, p, v, a)
        for got, want in zip((p, v, a), readable(t)):
            assert np.array_equal(got, want), t


def test_the_matched_reference_starts_at_rest_on_the_standoff_turns_with_the_target_and_creeps_onto_the_handle():
    """At its start (the plan's arrival T) the reference sits at rest on the plan's end, the standoff
    ``match_standoff_m`` out along the stem; until t1 = T + ``match_duration_s`` it turns with the
    target and ends ``match_gap_m`` from the handle's surface on the stem's axis, moving with the
    target's material point there plus the creep; after the blend it moves with the handle's centre
    plus the creep (``match_creep_m_s``), then rests on the handle, ``contact_overlap_m`` into it; its
    derivatives are those of its position (central differences)."""
    mission = _matched_mission()
    match, plan, aimed, cfg = mission.match, mission.plan, mission.aimed, mission.config
    s = cfg.mission
    ref = match.reference(plan)
    T = plan.duration_s
    assert match.start_s == T
    x, xv, _ = ref(T)
    np.testing.assert_allclose(x, plan.cartesian_reference(T)[0], rtol=0, atol=1e-12)
    np.testing.assert_allclose(xv, 0.0, rtol=0, atol=1e-12)
    h, _, _ = aimed.handle_motion_at(T)
    c = (aimed.pose + T * aimed.velocity)[:2]
    np.testing.assert_allclose(x - h, s.match_standoff_m * (h - c) / np.linalg.norm(h - c), rtol=0, atol=1e-12)
    contact = cfg.contact.gripper_radius_m + cfg.target.handle_radius_m
    t1 = T + s.match_duration_s
    x, xv, _ = ref(t1)
    h, hv, _ = aimed.handle_motion_at(t1)
    c = (aimed.pose + t1 * aimed.velocity)[:2]
    n = (h - c) / np.linalg.norm(h - c)
    np.testing.assert_allclose(x - h, (contact + s.match_gap_m) * n, rtol=0, atol=1e-12)
    omega = aimed.velocity[2]
    turning = aimed.velocity[:2] + omega * np.array([-(x - c)[1], (x - c)[0]])  # v + omega E (x - c)
    np.testing.assert_allclose(xv, turning - s.match_creep_m_s * n, rtol=0, atol=1e-12)
    t = match.end_s + 0.1
    x, xv, _ = ref(t)
    h, hv, _ = aimed.handle_motion_at(t)
    np.testing.assert_allclose(np.linalg.norm(xv - hv), s.match_creep_m_s, rtol=1e-12)
    late = match.end_s + 10.0
    x, xv, _ = ref(late)
    h, hv, _ = aimed.handle_motion_at(late)
    np.testing.assert_allclose(np.linalg.norm(x - h), contact - s.contact_overlap_m, rtol=0, atol=1e-12)
    np.testing.assert_allclose(xv, hv, rtol=0, atol=1e-12)
    dt = 1e-5
    for t in np.linspace(T + 0.05, match.end_s + 1.0, 23):
        x0, v0, a0 = ref(t)
        (xm, vm, _), (xp, vp, _) = ref(t - dt), ref(t + dt)
        np.testing.assert_allclose(v0, (xp - xm) / (2 * dt), rtol=0, atol=1e-7)
        np.testing.assert_allclose(a0, (vp - vm) / (2 * dt), rtol=0, atol=1e-6)


def test_a_target_at_rest_has_no_match():
    from flexcapture_env.mission import CaptureMission

    assert CaptureMission(load_config("three_link", overrides={"simulation": {"dt_s": 0.005}})).match is None
