"""The compiled free-floating IK along the path (``solve_ik_along_path(..., backend="compiled")``,
``_ik_kernel.ik_along_path``) against the readable scipy path (``backend="reference"``).

The truth is scipy's ``solve_ivp(method="DOP853")`` on the same resolved-rate equations, and
numpy's LAPACK condition number and solve for the kernel's closed-form ones.

Tolerances. Both backends run the DOP853 algorithm with the same tableau, step control and
rtol = 1e-10 / atol = 1e-12; they differ by round-off in the stage sums (and the LU / closed-form
condition number against LAPACK's). If that round-off never flips an accept / reject decision
the knot states agree to ~1e-14; if it does, the two take different step sequences and each is
only within its own global error of the exact flow: ~(number of steps ~30) x rtol x |x| (~3 rad)
~ 1e-8. Hence 1e-8 rad (and m) on joint angles, base poses and knot slopes (rad per unit s,
scale ~1). The knots are polished by Newton to the same tol = 1e-10 m on both paths, so both
hit them to 1e-10 m.
"""
from __future__ import annotations

import functools

import numpy as np
import pytest

from flexcapture_env import FlexibleSpaceRobot, load_config
from flexcapture_env.planning import (
    CartesianTrigSpline,
    _ik_kernel,
    cycloidal,
    cycloidal_inverse,
    plan_capture_trajectory,
    trig_spline,
)
from flexcapture_env.planning.inverse_kinematics import rigid_configuration, solve_ik_along_path

#: agreement of the knot states of the two integrators (module docstring) [rad, m]
STATE_TOLERANCE = 1e-8
#: the Newton polish tolerance of both paths = how well the knots are hit [m]
KNOT_TOLERANCE_M = 1e-10
#: random start configurations and targets per robot
N_CASES = 20
#: start joints spread about the config's initial angles [rad]
JOINT_SPREAD_RAD = 0.3
#: hand displacement to the target, up to [m] (paper_2link's light base limits its workspace to cm)
MAX_MOVE_M = {"three_link": 0.4, "paper_2link": 0.08}
MODE = {"three_link": "reactionless", "paper_2link": "generalized_jacobian"}
N_KNOTS = 11
EPS = np.finfo(float).eps


@functools.cache
def robot_for(name: str) -> FlexibleSpaceRobot:
    return FlexibleSpaceRobot(load_config(name))


def random_cases(name: str):
    """(q0, path) of N_CASES random start configurations and straight hand paths (seeded)."""
    robot = robot_for(name)
    rng = np.random.default_rng(2024 if name == "three_link" else 7)
    q_init, _ = robot.zero_state()
    for _ in range(N_CASES):
        q0 = q_init.copy()
        q0[robot.joint_slice] += rng.uniform(-JOINT_SPREAD_RAD, JOINT_SPREAD_RAD, robot.n_joints)
        hand = robot.end_effector(q0)
        angle = rng.uniform(0.0, 2.0 * np.pi)
        move = rng.uniform(0.2, 1.0) * MAX_MOVE_M[name] * np.array([np.cos(angle), np.sin(angle)])
        yield q0, CartesianTrigSpline(hand[:2], hand[:2] + move, float(hand[2]), 1.0)


def solve_or_error(robot, q0, path, mode, backend):
    try:
        return solve_ik_along_path(robot, q0, path, np.linspace(0.0, 1.0, N_KNOTS), mode=mode, backend=backend)
    except ValueError as error:
        return str(error)


@pytest.mark.parametrize("name", ["three_link", "paper_2link"])
def test_compiled_ik_along_the_path_equals_the_scipy_path(name):
    """Over random starts and targets: the same knot joints, base poses, slopes and hand poses to
    STATE_TOLERANCE, both hit the knots to KNOT_TOLERANCE_M, and the same refusals with the same
    message (out of reach / singular along the line)."""
    robot, mode = robot_for(name), MODE[name]
    solved = refused = 0
    worst = 0.0
    for q0, path in random_cases(name):
        ref = solve_or_error(robot, q0, path, mode, "reference")
        fast = solve_or_error(robot, q0, path, mode, "compiled")
        if isinstance(ref, str):
            assert fast == ref
            refused += 1
            continue
        assert not isinstance(fast, str), fast
        solved += 1
        for a, b in ((fast.joint_angles, ref.joint_angles), (fast.base_poses, ref.base_poses),
                     (fast.joint_slopes, ref.joint_slopes), (fast.end_effector, ref.end_effector)):
            worst = max(worst, float(np.max(np.abs(a - b))))
            np.testing.assert_allclose(a, b, rtol=0, atol=STATE_TOLERANCE)
        assert np.all(fast.position_error_m < KNOT_TOLERANCE_M) and np.all(ref.position_error_m < KNOT_TOLERANCE_M)
        # the knots are hit: the hand of the compiled knot states (readable kinematics) on the line
        for k, s in enumerate(fast.knot_s):
            hand = robot.end_effector(rigid_configuration(robot, fast.base_poses[k], fast.joint_angles[k]))
            assert np.linalg.norm(hand[:2] - path.point(s)) < KNOT_TOLERANCE_M
        if mode == "reactionless":  # the base attitude held (to the integration accuracy)
            assert np.max(np.abs(fast.base_poses[:, 2] - fast.base_poses[0, 2])) < STATE_TOLERANCE
    # the random set exercises both outcomes
    assert solved >= N_CASES // 4, f"{solved} solved, {refused} refused"
    assert refused >= 1 or name == "three_link", f"{solved} solved, {refused} refused"
    print(f"\n{name}: {solved} solved, {refused} refused alike, worst |compiled - scipy| {worst:.2e}")


def test_compiled_plan_equals_the_reference_plan():
    """The acceptance move of three_link (0.3 m in -x, 11 knots, reactionless) through
    ``plan_capture_trajectory``: the same knots and joint reference."""
    robot = robot_for("three_link")
    q0, _ = robot.zero_state()
    target = robot.end_effector(q0)[:2] + np.array([-0.3, 0.0])
    ref = plan_capture_trajectory(robot, q0, target, 3.0)
    fast = plan_capture_trajectory(robot, q0, target, 3.0, backend="compiled")
    np.testing.assert_allclose(fast.knot_joint_angles, ref.knot_joint_angles, rtol=0, atol=STATE_TOLERANCE)
    np.testing.assert_allclose(fast.knot_base_poses, ref.knot_base_poses, rtol=0, atol=STATE_TOLERANCE)
    for t in np.linspace(0.0, 3.0, 7):
        for a, b in zip(fast.joint_reference(float(t)), ref.joint_reference(float(t))):
            np.testing.assert_allclose(a, b, rtol=0, atol=STATE_TOLERANCE)


#: how far v1's looser integration tolerances (``standoff_mission.IK_RTOL``, ``IK_ATOL``) may move the
#: knots from v0's [rad, m]: the Newton polish holds the hand at the knots to KNOT_TOLERANCE_M either
#: way; the redundant drift between knots is integrated to rtol 1e-6 over s in [0, 1] (~1e-6 of its
#: scale ~1 rad): its bound, measured at ~1e-10 on the round's chords
LOOSE_STATE_TOLERANCE = 1e-6


def test_v1_tolerances_move_the_knots_within_their_integration_accuracy():
    """``rtol`` / ``atol`` (v1's plans and arm chains): the acceptance move of three_link planned at
    ``IK_RTOL``, ``IK_ATOL`` on both backends hits the same knots to KNOT_TOLERANCE_M, stays within
    LOOSE_STATE_TOLERANCE of the default plan, and the two backends agree; bad tolerances are refused."""
    from flexcapture_env.standoff_mission import IK_ATOL, IK_RTOL

    robot = robot_for("three_link")
    q0, _ = robot.zero_state()
    target = robot.end_effector(q0)[:2] + np.array([-0.3, 0.0])
    ref = plan_capture_trajectory(robot, q0, target, 3.0, backend="compiled")
    loose = {backend: plan_capture_trajectory(robot, q0, target, 3.0, backend=backend, rtol=IK_RTOL, atol=IK_ATOL)
             for backend in ("reference", "compiled")}
    for plan in loose.values():
        np.testing.assert_allclose(plan.knot_joint_angles, ref.knot_joint_angles, rtol=0, atol=LOOSE_STATE_TOLERANCE)
        np.testing.assert_allclose(plan.knot_end_effector[:, :2], ref.knot_end_effector[:, :2], rtol=0,
                                   atol=KNOT_TOLERANCE_M)
    np.testing.assert_allclose(loose["compiled"].knot_joint_angles, loose["reference"].knot_joint_angles, rtol=0,
                               atol=LOOSE_STATE_TOLERANCE)
    path = CartesianTrigSpline(robot.end_effector(q0)[:2], target, float(robot.end_effector(q0)[2]), 1.0)
    for bad in ({"rtol": 0.0}, {"rtol": 1.0}, {"atol": -1e-9}):
        with pytest.raises(ValueError, match="rtol must be in"):
            solve_ik_along_path(robot, q0, path, [0.0, 1.0], **bad)


def test_the_paper_2link_singular_line_is_refused_alike():
    """The line whose generalized Jacobian turns singular 11 mm down (tests/test_planning.py):
    the compiled path raises the reference path's ValueError, word for word."""
    robot = robot_for("paper_2link")
    q0, _ = robot.zero_state()
    target = robot.end_effector(q0)[:2] + np.array([0.0, -0.05])
    messages = []
    for backend in ("reference", "compiled"):
        with pytest.raises(ValueError, match="out of reach.*singular") as error:
            plan_capture_trajectory(robot, q0, target, 2.0, mode="generalized_jacobian", backend=backend)
        messages.append(str(error.value))
    assert messages[0] == messages[1]


@pytest.mark.parametrize("n", [2, 3])
def test_closed_form_condition_and_solve_equal_lapack(n):
    """``_lean_condition_and_solve`` (LU + closed-form eigenvalues) against ``np.linalg.cond`` (SVD)
    and ``np.linalg.solve`` on random matrices of condition 1 to 1e8: cond computed from the LU
    inverse is good to ~cond x eps relative (bound 100 cond eps), the solve to ~cond x eps of |x|."""
    rng = np.random.default_rng(n)
    for target_cond in np.logspace(0.0, 8.0, 17):
        U, _ = np.linalg.qr(rng.normal(size=(n, n)))
        V, _ = np.linalg.qr(rng.normal(size=(n, n)))
        sigma = np.geomspace(1.0, 1.0 / target_cond, n) * rng.uniform(0.1, 10.0)
        A = U @ np.diag(sigma) @ V.T
        b = rng.normal(size=n)
        x = np.empty(n)
        cond = _ik_kernel._lean_condition_and_solve(A, b, x)
        exact = np.linalg.cond(A)
        assert abs(cond - exact) <= 100.0 * exact * EPS * exact
        x_ref = np.linalg.solve(A, b)
        assert np.max(np.abs(x - x_ref)) <= 100.0 * exact * EPS * np.max(np.abs(x_ref))
    assert _ik_kernel._lean_condition_and_solve(np.zeros((n, n)), np.ones(n), np.empty(n)) == np.inf


def test_backend_is_checked():
    robot = robot_for("three_link")
    q0, _ = robot.zero_state()
    hand = robot.end_effector(q0)
    path = CartesianTrigSpline(hand[:2], hand[:2] + np.array([-0.1, 0.0]), float(hand[2]), 1.0)
    with pytest.raises(ValueError, match="backend must be one of"):
        solve_ik_along_path(robot, q0, path, [0.0, 1.0], backend="fast")
    numpy_robot = FlexibleSpaceRobot(load_config("three_link"), backend="numpy")
    with pytest.raises(ValueError, match="numba backend"):
        solve_ik_along_path(numpy_robot, q0, path, [0.0, 1.0], backend="compiled")


def test_memoised_knot_times_are_the_bisection_and_not_shared():
    """``cycloidal_inverse`` memoises small requests (the planner's knots at every re-plan): the
    answer is bitwise the bisection's, inverts the cycloidal profile to round-off (|s(tau) - s| of
    a few ulps), and the caller's copy can be changed without changing the next answer."""
    s = np.linspace(0.0, 1.0, N_KNOTS)
    tau = cycloidal_inverse(s)
    assert tau.tobytes() == trig_spline._bisect_cycloidal(s, 1e-15).tobytes()
    assert np.max(np.abs(cycloidal(tau)[0] - s)) < 8 * EPS
    tau[:] = -1.0
    assert cycloidal_inverse(s).tobytes() == trig_spline._bisect_cycloidal(s, 1e-15).tobytes()
