"""Contact, impact and grasp: known answers and conservation (issue 4 acceptance 1, 2, 4)."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from flexcapture_env import FlexibleSpaceRobot, load_config
from flexcapture_env.config import CaptureConfig, ContactConfig, TargetConfig
from flexcapture_env.model.contact import evaluate_contact, hunt_crossley_normal_force, restitution
from flexcapture_env.model.target import TargetBody
from flexcapture_env.sim.capture import (
    COLLISION,
    ESCAPED,
    FORCE_LIMIT,
    WORLD_FAILURE_CODES,
    CaptureWorld,
    ContactTooStiff,
)

NO_GRASP = CaptureConfig(max_relative_speed_m_s=1e-9)


# ------------------------------------------------------------------ the restitution formula
@pytest.mark.parametrize("chi,v,n", [(8.0, 0.05, 1.5), (2.0, 0.2, 1.0), (20.0, 0.03, 1.5), (0.5, 0.5, 2.0)])
def test_restitution_formula_matches_direct_integration(chi, v, n):
    """The closed-form e(chi, v) against integrating m delta_dd = -F_n of a point mass (tight DOP853):
    e does not depend on k, n or m, and the two agree to 1e-6."""
    cfg = ContactConfig(stiffness_N_m_exp=1e5, exponent=n, damping_s_m=chi)
    m = 2.0

    def rhs(_, y):
        return [y[1], -hunt_crossley_normal_force(y[0], y[1], cfg) / m]

    leave = lambda t, y: y[0] if t > 0 else 1.0  # noqa: E731
    leave.terminal, leave.direction = True, -1
    sol = solve_ivp(rhs, (0, 1.0), [0.0, v], method="DOP853", rtol=1e-12, atol=1e-15, events=leave, max_step=1e-4)
    e_sim = -sol.y_events[0][0][1] / v
    assert restitution(chi, v) == pytest.approx(e_sim, rel=1e-6)


# ------------------------------------------------------------------ an impact with a known answer
def world_for_impact(name, anchored, speed, friction=0.0, stiffness=None, substep_s=None):
    """Rigid-limit robot at rest (flex fixed), target moving at ``speed`` onto the hand along the
    hand-handle normal; or, anchored, the whole robot translating at ``speed`` onto the handle."""
    cfg = load_config(name)
    robot = FlexibleSpaceRobot(cfg)
    q0, qd0 = robot.zero_state()
    contact = dataclasses.replace(cfg.contact, friction_coefficient=friction,
                                  **({} if stiffness is None else {"stiffness_N_m_exp": stiffness}),
                                  **({} if substep_s is None else {"substep_s": substep_s}))
    hand = robot.end_effector(q0)
    direction = np.array([np.cos(hand[2]), np.sin(hand[2])])  # handle straight ahead of the hand
    gap0 = 5e-4
    handle = hand[:2] + direction * (contact.gripper_radius_m + 0.01 + gap0)
    # a handle without a body to speak of (1 mm square inside the pin): the gripper never meets it
    tcfg = TargetConfig(mass_kg=20.0, inertia_kgm2=2.0, size_m=(0.001, 0.001), handle_position_m=tuple(handle),
                        handle_offset_m=(0.0, 0.0), handle_radius_m=0.01, anchored=anchored)
    target = TargetBody.at_rest(tcfg)
    if anchored:
        qd0[:2] = speed * direction  # the whole robot translates rigidly
    else:
        target.velocity[:2] = -speed * direction
    free = np.ones(robot.n_dof, bool)
    free[robot.flex_slice] = False
    world = CaptureWorld(robot, target, contact, NO_GRASP, cfg.simulation.dt_s, q0, qd0, free=free)
    return world, direction


def normal_relative_speed(world, direction):
    pose, v, _ = world.hand_and_handle()
    return float((v[:2] - world.target.velocity[:2]) @ direction)


@pytest.mark.parametrize("name", ["three_link", "paper_2link"])
@pytest.mark.parametrize("anchored", [False, True])
def test_impact_impulse_and_rebound_follow_restitution(name, anchored):
    """Impulse mu (1 + e) v- and rebound speed e v- within 2 % (the acceptance), e from the contact
    parameters, mu the reduced mass of hand (rigid-limit arm, free base) and target along the normal."""
    speed = 0.04
    world, n = world_for_impact(name, anchored, speed)
    v_before = normal_relative_speed(world, n)
    pose, J, _ = world.robot.end_effector_state(world.q, world.qd)
    mu = world.effective_mass_kg(-n, J, world.target.handle_point())
    e = restitution(world.contact_cfg.damping_s_m, abs(v_before))
    v_after = None
    for _ in range(200):  # 0.2 s: approach (12 ms), contact (~80 ms), separation
        world.step(np.zeros(world.robot.n_joints), 1)
        if world.record.peak_contact_force_N > 0 and not world.last_contact.active and v_after is None:
            v_after = normal_relative_speed(world, n)  # at separation, before the free arm turns away
    assert world.record.peak_contact_force_N > 0 and world.record.failure is None and v_after is not None
    assert v_before == pytest.approx(speed, rel=1e-9)
    assert world.record.impulse_Ns == pytest.approx(mu * (1 + e) * speed, rel=0.02)
    assert -v_after == pytest.approx(e * speed, rel=0.02)


# ------------------------------------------------------------------ momentum across impact and grasp
def approach_world(name, speed=0.008):
    cfg = load_config(name)
    robot = FlexibleSpaceRobot(cfg)
    q0, qd0 = robot.zero_state()
    hand = robot.end_effector(q0)
    direction = np.array([np.cos(hand[2]), np.sin(hand[2])])
    handle = hand[:2] + direction * (cfg.contact.gripper_radius_m + 0.01 + 5e-4)
    tcfg = TargetConfig(mass_kg=10.0, inertia_kgm2=0.5, size_m=(0.3, 0.3), handle_position_m=tuple(handle),
                        handle_offset_m=(0.15, 0.05), handle_radius_m=0.01)
    target = TargetBody.at_rest(tcfg, angle_rad=float(hand[2]) + np.pi)
    target.velocity[:2] = -speed * direction
    target.velocity[2] = 0.002
    qd0[robot.joint_slice] = 0.0005  # slow enough (hand-handle < 0.01 m/s) for the jaws to close
    # jaws that close 20 ms after touching (envelope 0) at the slow approach speed
    capture = dataclasses.replace(cfg.capture, envelope_m=0.0, closing_time_s=0.02)
    return CaptureWorld(robot, target, cfg.contact, capture, cfg.simulation.dt_s, q0, qd0), robot


@pytest.mark.parametrize("name", ["three_link", "paper_2link"])
def test_momentum_conserved_across_impact_and_grasp(name):
    """Free-floating flexible robot + free target: contact, then the grasp closes; the total linear and
    angular momentum stay at their initial values within 1e-6 of their scale (the acceptance)."""
    world, robot = approach_world(name)
    P0 = world.total_momentum()
    scale = np.array([max(abs(P0[0]), abs(P0[1]), 1e-3)] * 2 + [max(abs(P0[2]), 1e-3)])
    history = [P0]
    for _ in range(150):
        world.step(np.zeros(robot.n_joints), 10)
        history.append(world.total_momentum())
    assert world.record.peak_contact_force_N > 0, "the run must contain contact"
    assert world.grasped, "the run must end in a grasp"
    drift = np.max(np.abs(np.array(history) - P0), axis=0)
    assert np.all(drift <= 1e-6 * scale), (drift, scale)


def test_grasp_itself_conserves_momentum_exactly():
    """The inelastic attachment q_dot+ = M+^-1 (M q_dot + J_t^T p_t): p and L_z to round-off (1e-12)."""
    world, robot = approach_world("three_link")
    world.target.velocity[:] = (0.03, -0.01, 0.2)
    before = world.total_momentum()
    pose, J, _ = robot.end_effector_state(world.q, world.qd)
    world.attach(pose, J)
    after = world.total_momentum()
    np.testing.assert_allclose(after, before, rtol=0, atol=1e-12 * np.max(np.abs(before)))
    np.testing.assert_allclose(world.target_pose(), world.target.pose, atol=1e-12)


def test_momentum_conserved_through_impact_on_reference_path():
    """The same impact integrated as one ODE (robot eq. 2 + target + contact force, DOP853 rtol 1e-11):
    momentum within 1e-9 of its scale; and the fast CaptureWorld path follows it (hand within 0.1 mm)."""
    world, n = world_for_impact("three_link", anchored=False, speed=0.04)
    robot, target, cfg = world.robot, world.target, world.contact_cfg
    nq = robot.n_dof
    free = world.free
    tcfg = target.config

    def rhs(_, y):
        q, qd, tp, tv = y[:nq], y[nq:2 * nq], y[2 * nq:2 * nq + 3], y[2 * nq + 3:]
        pose, J, _ = robot.end_effector_state(q, qd)
        v = J @ qd
        handle = tp[:2]  # handle at the target's centre of mass here
        cs = evaluate_contact(cfg, tcfg.handle_radius_m, pose[:2], v[:2], v[2], handle, tp[:2], tv[:2], tv[2])
        F = cs.force_on_hand_N
        arm = cs.point - pose[:2]
        wrench = np.array([F[0], F[1], arm[0] * F[1] - arm[1] * F[0]])
        Q = J.T @ wrench
        M = robot.mass_matrix(q)
        rhs_q = Q - robot.velocity_forces(q, qd) - robot.elastic_forces(q)
        qdd = np.zeros(nq)
        qdd[free] = np.linalg.solve(M[np.ix_(free, free)], rhs_q[free])
        r = cs.point - tp[:2]
        acc_t = np.array([-F[0] / tcfg.mass_kg, -F[1] / tcfg.mass_kg, -(r[0] * F[1] - r[1] * F[0]) / tcfg.inertia_kgm2])
        return np.concatenate([qd, qdd, tv, acc_t])

    y0 = np.concatenate([world.q, world.qd, target.pose, target.velocity])
    t_end = 0.06
    sol = solve_ivp(rhs, (0, t_end), y0, method="DOP853", rtol=1e-11, atol=1e-13, max_step=2e-4,
                    t_eval=np.linspace(0, t_end, 61))

    def momentum(y):
        tb = TargetBody(tcfg, y[2 * nq:2 * nq + 3].copy(), y[2 * nq + 3:].copy())
        return robot.momentum(y[:nq], y[nq:2 * nq]) + tb.momentum()

    P = np.array([momentum(y) for y in sol.y.T])
    scale = np.max(np.abs(P), axis=0)
    assert np.all(np.max(np.abs(P - P[0]), axis=0) <= 1e-9 * np.maximum(scale, 1e-3))
    fast_hand = []
    for _ in range(60):
        world.step(np.zeros(robot.n_joints), 1)
        fast_hand.append(robot.end_effector(world.q)[:2])
    ref_hand = np.array([robot.end_effector(y[:nq])[:2] for y in sol.y.T[1:]])
    assert np.max(np.abs(np.array(fast_hand) - ref_hand)) < 1e-4


# ------------------------------------------------------------------ stiffness too large for the step
def test_contact_too_stiff_for_the_substep_is_reported():
    world, _ = world_for_impact("three_link", anchored=True, speed=0.04, stiffness=1e12, substep_s=1e-3)
    with pytest.raises(ContactTooStiff, match=r"contact too stiff.*substep_s <= \S+ s"):
        world.step(np.zeros(world.robot.n_joints), 100)


@pytest.mark.parametrize("name", ["three_link", "paper_2link"])
def test_shipped_contact_parameters_do_not_diverge(name):
    """At 5x the grasp speed onto an anchored handle (a hard impact), with friction, the shipped contact
    parameters run clean: no exception, finite state, the impact recorded."""
    world, _ = world_for_impact(name, anchored=True, speed=0.25, friction=0.3)
    world.capture_cfg = dataclasses.replace(world.capture_cfg, max_contact_force_N=1000.0)
    world.step(np.zeros(world.robot.n_joints), 100)
    assert np.all(np.isfinite(world.q)) and world.record.peak_contact_force_N > 0


# ------------------------------------------------------------------ compiled substeps = Python loop
@pytest.mark.parametrize("name, dt", [("three_link", 0.005), ("paper_2link", 0.001)])
def test_compiled_contact_substeps_equal_the_python_loop(name, dt):
    """The whole baseline mission (approach, impact, grasp, stabilisation) with the compiled
    contact substeps and with the Python loop: the same states, contact history and grasp, to
    rounding (the two differ only in the order of floating-point sums)."""
    from flexcapture_env.mission import CaptureMission

    cfg = load_config(name, overrides={"simulation": {"dt_s": dt}})
    results = []
    for compiled in (True, False):
        mission = CaptureMission(cfg)
        mission.world.compiled_contact = compiled
        results.append(mission.run())
    fast, slow = results
    assert fast.success and slow.success
    assert len(fast.contact_t) == len(slow.contact_t) > 10
    np.testing.assert_allclose(fast.contact_force, slow.contact_force, rtol=0, atol=1e-9)
    np.testing.assert_allclose(fast.history["q"], slow.history["q"], rtol=0, atol=1e-12)
    np.testing.assert_allclose(fast.history["tau"], slow.history["tau"], rtol=0, atol=1e-9)
    assert fast.metrics["capture_time_s"] == slow.metrics["capture_time_s"]


def test_target_kinematics_scalar_paths():
    """The per-step target helpers (scalar math) against their matrix definitions: handle point
    com + R(theta) offset and point velocity v + omega E (point - com) to 1e-15; coast(h) is
    advance(h) with no force, bitwise (the force-free exact update)."""
    from flexcapture_env.model.equations import E, rotation

    cfg = load_config("three_link").target
    rng = np.random.default_rng(3)
    for _ in range(20):
        body = TargetBody(cfg, rng.normal(0.0, 1.0, 3), rng.normal(0.0, 0.1, 3))
        offset = np.asarray(cfg.handle_offset_m, float)
        np.testing.assert_allclose(body.handle_point(), body.pose[:2] + rotation(body.pose[2]) @ offset,
                                   rtol=0, atol=1e-15)
        point = rng.normal(0.0, 1.0, 2)
        np.testing.assert_allclose(body.point_velocity(point),
                                   body.velocity[:2] + body.velocity[2] * (E @ (point - body.pose[:2])),
                                   rtol=0, atol=1e-15)
        other = TargetBody(cfg, body.pose.copy(), body.velocity.copy())
        body.coast(0.005)
        other.advance(np.zeros(2), other.com, 0.005)
        assert np.array_equal(body.pose, other.pose) and np.array_equal(body.velocity, other.velocity)


def test_scalar_contact_evaluation_equals_the_vector_form():
    """``evaluate_contact`` (scalar, per step) against the module doc's vector formulas with E
    (``_evaluate_contact_vectors``), in and out of contact, with friction and spin: 1e-12 of the
    force and 1e-15 m of the geometry."""
    from flexcapture_env.model.contact import _evaluate_contact_vectors

    cfg = dataclasses.replace(load_config("three_link").contact, friction_coefficient=0.3)
    rng = np.random.default_rng(5)
    active = 0
    for _ in range(200):
        handle = rng.normal(0.0, 1.0, 2)
        direction = rng.normal(0.0, 1.0, 2)
        gap = rng.uniform(-2e-3, 2e-3)
        hand = handle + (cfg.gripper_radius_m + 0.01 + gap) * direction / np.linalg.norm(direction)
        args = (cfg, 0.01, hand, rng.normal(0, 0.05, 2), float(rng.normal(0, 0.1)), handle,
                handle + rng.normal(0, 0.3, 2), rng.normal(0, 0.05, 2), float(rng.normal(0, 0.1)))
        a, b = evaluate_contact(*args), _evaluate_contact_vectors(*args)
        active += a.active
        assert a.active == b.active and a.gap_m == pytest.approx(b.gap_m, abs=1e-15)
        for u, v in ((a.normal, b.normal), (a.point, b.point)):
            np.testing.assert_allclose(u, v, rtol=0, atol=1e-15)
        np.testing.assert_allclose(a.force_on_hand_N, b.force_on_hand_N, rtol=1e-12, atol=1e-12)
        assert a.penetration_rate_m_s == pytest.approx(b.penetration_rate_m_s, rel=1e-12, abs=1e-15)
        assert a.slip_speed_m_s == pytest.approx(b.slip_speed_m_s, rel=1e-12, abs=1e-15)
    assert 50 < active < 150  # both sides of the contact are exercised


# ------------------------------------------------------------------ failures the world records
def test_force_over_the_limit_is_recorded_with_its_code():
    """A contact force over ``capture.max_contact_force_N`` ends the run: code and message together."""
    world, _ = world_for_impact("three_link", anchored=True, speed=0.04)
    limit = 0.5
    world.capture_cfg = dataclasses.replace(world.capture_cfg, max_contact_force_N=limit)
    for _ in range(100):
        world.step(np.zeros(world.robot.n_joints), 1)
        if world.done:
            break
    rec = world.record
    assert world.done and rec.failure_code == FORCE_LIMIT == "force_limit"
    assert rec.failure.startswith("contact force") and f"above the limit {limit:g} N" in rec.failure
    assert rec.peak_contact_force_N > limit


def test_target_beyond_the_reach_is_recorded_as_escaped():
    """A target drifting away past the reach + ``escape_margin_m`` ends the run as escaped."""
    world, _ = world_for_impact("paper_2link", anchored=False, speed=-2.0)  # moving away at 2 m/s
    margin = world.capture_cfg.escape_margin_m
    steps = int(np.ceil((margin + 0.05) / 2.0 / world.dt))  # 2 m/s: beyond the margin within these steps
    for _ in range(steps):
        world.step(np.zeros(world.robot.n_joints), 1)
        if world.done:
            break
    rec = world.record
    assert world.done and rec.failure_code == ESCAPED == "escaped"
    assert rec.failure.startswith("target escaped") and rec.peak_contact_force_N == 0.0


def test_unknown_failure_code_is_refused():
    world, _ = world_for_impact("three_link", anchored=True, speed=0.04)
    with pytest.raises(ValueError, match="unknown failure code"):
        world.record.fail("broke", "something")
    assert WORLD_FAILURE_CODES == ("force_limit", "escaped", "collision") and world.record.failure_code is None


# ------------------------------------------------------------------ the target's body (issue 13)
def test_body_distance_is_the_rectangle_s_signed_distance_and_the_kernel_s_twin():
    """``body_distance_m``: the signed distance to the turned rectangle (exact values: a face, a
    corner, the centre), and ``_contact_kernel.body_distance`` equals it to 1e-15 m on random points
    and poses (trigonometry may differ in its last bit between numpy and libm)."""
    from flexcapture_env.model.target import body_distance_m
    from flexcapture_env.sim import _contact_kernel as ck

    size = (0.5, 0.3)
    assert body_distance_m(size, (1.0, 2.0, 0.0), (1.4, 2.0)) == pytest.approx(0.15, abs=1e-15)  # face
    assert body_distance_m(size, (0.0, 0.0, 0.0), (0.55, 0.55)) == pytest.approx(np.hypot(0.3, 0.4), abs=1e-15)
    assert body_distance_m(size, (0.0, 0.0, 0.3), (0.0, 0.0)) == pytest.approx(-0.15, abs=1e-15)  # the depth
    turned = (0.0, 0.0, np.pi / 2)  # the long side along y now
    assert body_distance_m(size, turned, (0.0, 0.3)) == pytest.approx(0.05, abs=1e-15)
    rng = np.random.default_rng(3)
    tgt = np.array([20.0, 1.0, 0.0, 0.0, -0.3, 0.5 * size[0], 0.5 * size[1]])
    for _ in range(200):
        pose = rng.uniform([-1, -1, -7], [1, 1, 7])
        point = rng.uniform(-1.5, 1.5, 2)
        want = body_distance_m(size, pose, point)
        assert ck.body_distance(tgt, pose, point[0], point[1]) == pytest.approx(want, abs=1e-15)
    poses = rng.uniform([-1, -1, -7], [1, 1, 7], (50, 3))
    points = rng.uniform(-1.5, 1.5, (50, 2))
    np.testing.assert_array_equal(body_distance_m(size, poses, points),
                                  [body_distance_m(size, a, b) for a, b in zip(poses, points)])


def test_the_body_moving_into_the_gripper_fails_the_capture_when_geometry_says():
    """A target translating at v with its face d0 beyond the gripper's surface: the collision is
    recorded at the first check at or after t* = d0 / v (the start of a control period, the hand far
    from the handle), with the overlap v t - d0 it then has."""
    cfg = load_config("three_link")
    robot = FlexibleSpaceRobot(cfg)
    q0, qd0 = robot.zero_state()
    hand = robot.end_effector(q0)[:2]
    d0, v, period, n_sub = 0.0037, 0.05, 0.01, 10  # t* = 74 ms: the check at 80 ms sees 0.3 mm
    half = 0.25
    com = hand + np.array([half + cfg.contact.gripper_radius_m + d0, 0.0])
    tcfg = TargetConfig(mass_kg=20.0, inertia_kgm2=0.83, size_m=(2 * half, 2 * half), handle_position_m=(0.0, 0.0),
                        handle_offset_m=(0.0, 0.3), handle_radius_m=0.01)
    target = TargetBody(tcfg, np.array([com[0], com[1], 0.0]), np.array([-v, 0.0, 0.0]))
    world = CaptureWorld(robot, target, cfg.contact, cfg.capture, period / n_sub, q0, qd0)
    while not world.done:
        world.step(np.zeros(robot.n_joints), n_sub)
        assert world.t < 0.2, "no collision"
    t_check = np.ceil(d0 / v / period - 1e-9) * period
    assert world.record.failure_code == COLLISION == "collision"
    assert world.t == pytest.approx(t_check, abs=1e-12)
    overlap = float(world.record.failure.split(" mm deep")[0].split()[-1]) * 1e-3
    assert overlap == pytest.approx(v * t_check - d0, abs=5e-6)  # the message gives it to 0.01 mm


def test_segment_crosses_body_is_the_slab_test_and_the_kernel_s_twin():
    """``segment_crosses_body``: a segment through the body, one that ends short of it, one beside
    it parallel to a face, one that passes a corner, one inside it, and the turned body; the
    compiled twin agrees on 500 random segments and poses."""
    from flexcapture_env.model.target import segment_crosses_body
    from flexcapture_env.sim import _contact_kernel as ck

    size, pose = (0.5, 0.3), (1.0, 0.0, 0.0)
    assert segment_crosses_body(size, pose, (0.0, 0.0), (2.0, 0.0))  # through
    assert not segment_crosses_body(size, pose, (0.0, 0.0), (0.74, 0.0))  # ends short of the face at x = 0.75
    assert not segment_crosses_body(size, pose, (0.0, 0.16), (2.0, 0.16))  # beside, parallel (half height 0.15)
    assert not segment_crosses_body(size, pose, (0.7, 0.25), (0.8, 0.17))  # passes above the corner (0.75, 0.15)
    assert segment_crosses_body(size, pose, (0.9, 0.0), (1.1, 0.1))  # inside
    assert segment_crosses_body(size, (1.0, 0.0, np.pi / 2), (1.0, 0.2), (1.0, 0.3))  # turned: half height 0.25 on y
    rng = np.random.default_rng(5)
    tgt = np.array([20.0, 1.0, 0.0, 0.0, -0.3, 0.5 * size[0], 0.5 * size[1]])
    hits = 0
    for _ in range(500):
        p = rng.uniform([-1, -1, -7], [1, 1, 7])
        a, b = rng.uniform(-1.2, 1.2, 2), rng.uniform(-1.2, 1.2, 2)
        want = segment_crosses_body(size, p, a, b)
        hits += want
        assert ck.segment_crosses_body(tgt, p, a[0], a[1], b[0], b[1]) == want
    assert 50 < hits < 450  # both outcomes covered
