"""The reactionless chase (issue 24): the capture law with the redundancy holding the base attitude.

Known answers used:

* the model's own forward dynamics (links frozen, i.e. a rigid arm; the same plant as
  ``test_controllers.test_capture_law_exact_on_rigid_arm``): the law's torque gives the hand the
  impedance acceleration AND the base the commanded angular acceleration
  theta0_dd = -k_d,b theta0_dot - k_p,b (theta0 - theta0_ref), both to round-off;
* the compiled twin ``_laws_kernel.reactionless_impedance_torque`` equals the readable
  ``CaptureController.torque`` (deformed, moving links, hand force, inside and outside the
  fallback band);
* at a configuration where the base row lies in the span of the hand rows (found by root
  search on the base row's component along the hand's null space, computed here from
  ``ReducedDynamics`` independently of the law) the fallback gives the law without the mode;
* mode off: the compiled law's bits at a seeded state as commit 237a04b (before the mode) gave them;
* the saturation blend (``capture.saturation_blend``): on the segment between its two torques,
  within the limits, the binding joint at its limit, and its compiled twin bit for bit.
"""
from __future__ import annotations

import numpy as np
import pytest
import scipy.optimize

from flexcapture_env import FlexibleSpaceRobot, load_config
from flexcapture_env.config import ConfigError
from flexcapture_env.control import CaptureController, ReducedDynamics
from flexcapture_env.control import _laws_kernel as laws
from flexcapture_env.control.capture import (
    BASE_ATTITUDE,
    REACTIONLESS_CONDITION,
    SINGULAR_CONDITION,
    SingularConfigurationError,
    saturation_blend,
)

#: Base attitude gains of the tests [1/s^2], [1/s] (critically damped at 1 rad/s).
ATTITUDE_KP_1_S2 = 1.0
ATTITUDE_KD_1_S = 2.0
#: Hold attitude offset from the state's attitude [rad], so that k_p,b acts.
HOLD_OFFSET_RAD = 0.02
#: Relative round-off tolerance of the law identities: the frozen-link plant is a 6-dof solve
#: (condition number ~2e2 at the start configuration), the law a chain of 2x2 / 3x3 solves with
#: condition numbers <= ~1e2 here: round-off ~1e-13 of the largest term; 1e-9 leaves a margin.
LAW_REL_TOL = 1e-9
#: readable == compiled, relative to the largest torque (measured ~2e-15 over 50 seeded states).
TWIN_REL_TOL = 1e-12
#: Joint 3 offsets from the start between which the base row turns parallel to the hand rows
#: (g = A_theta n changes sign; measured on a 25-point sweep of joint 3 with joints 1, 2 at start).
DEGENERATE_BRACKET_RAD = (-1.6, -1.3)
#: Joint 3 step across the fallback band's edge [rad] and the torque change allowed per radian
#: there [N m/rad] (continuity: the torque is Lipschitz across the edge; ~1e2 N m/rad measured in
#: the band, 1e4 allows for any smooth variation while a jump of the size of the torque fails).
EDGE_STEP_RAD = 1e-7
EDGE_LIPSCHITZ_NM_RAD = 1e4
#: The compiled impedance_torque (mode off) at the seeded state of test_mode_off_is_the_old_law,
#: as hex floats, from commit 237a04b (before the reactionless mode and the kernel's refactor).
OLD_COMPILED_TORQUE = ("0x1.153163d2e637cp+3", "0x1.0991de8b326b1p+4", "0x1.4cceb72b68766p+0")


def _robot() -> FlexibleSpaceRobot:
    return FlexibleSpaceRobot(load_config("three_link"))


def _controller(robot: FlexibleSpaceRobot, reference, theta0_ref: float | None,
                reactionless: bool = True) -> CaptureController:
    """The config's impedance and null damping, no torque limit (the identities need it unclipped)."""
    control = load_config("three_link").control
    gains = dict(attitude_kp_1_s2=ATTITUDE_KP_1_S2, attitude_kd_1_s=ATTITUDE_KD_1_S,
                 attitude_hold_rad=theta0_ref) if reactionless else {}
    return CaptureController(robot, reference, control.capture_inertia_kg, control.capture_damping_Ns_m,
                             control.capture_stiffness_N_m, control.null_space_damping_1_s, **gains)


def _state(robot: FlexibleSpaceRobot, seed: int, moving: bool = True, rigid: bool = True):
    """Joints near the config's start, base displaced; links undeformed and at rest if ``rigid``."""
    rng = np.random.default_rng(seed)
    q, qd = robot.zero_state()
    q = q + 0.1 * rng.standard_normal(robot.n_dof)
    qd = 0.2 * rng.standard_normal(robot.n_dof) if moving else np.zeros(robot.n_dof)
    q[robot.flex_slice] *= 0.0 if rigid else 0.01
    qd[robot.flex_slice] *= 0.0 if rigid else 0.1
    return q, qd


def _reference(x0):
    """A hand reference near ``x0`` with a velocity and an acceleration [m, m/s, m/s^2]."""
    x_d = np.asarray(x0, float) + np.array([0.01, -0.005])
    x_d_dot, x_d_ddot = np.array([0.05, 0.02]), np.array([-0.1, 0.2])
    return lambda t: (x_d, x_d_dot, x_d_ddot)


def _rigid_plant_accelerations(robot: FlexibleSpaceRobot, q, qd, tau, f_ee) -> np.ndarray:
    """qdd of the robot with the links frozen (free rows: base and joints) from eq. 2."""
    free = np.arange(robot.flex_slice.start)
    M = robot.mass_matrix(q)
    rhs = (robot.generalized_forces(q, tau, f_ee) - robot.velocity_forces(q, qd)
           - robot.elastic_forces(q) - robot.damping @ qd)
    qdd = np.zeros(robot.n_dof)
    qdd[free] = np.linalg.solve(M[np.ix_(free, free)], rhs[free])
    return qdd


def _kernel_indices(robot: FlexibleSpaceRobot):
    n = np.arange(robot.n_dof)
    return tuple(np.ascontiguousarray(n[s], dtype=np.int64)
                 for s in (robot.joint_slice, robot.base_slice, robot.flex_slice))


def _compiled(robot: FlexibleSpaceRobot, controller: CaptureController, q, qd, f_hand, theta0_ref: float):
    """(status, tau, kappa) of ``reactionless_impedance_torque`` with the controller's gains."""
    tau, kappa = np.empty(robot.n_joints), np.empty(1)
    x_d, x_d_dot, x_d_ddot = controller.reference(0.0)
    status = laws.reactionless_impedance_torque(
        robot.fpar, robot.ipar, np.ascontiguousarray(robot._hand_angle_row), q, qd, *_kernel_indices(robot),
        x_d, x_d_dot, x_d_ddot, f_hand, controller.inertia, controller.damping, controller.stiffness,
        controller.null_damping, SINGULAR_CONDITION, BASE_ATTITUDE, theta0_ref, ATTITUDE_KP_1_S2,
        ATTITUDE_KD_1_S, REACTIONLESS_CONDITION, np.full(robot.n_joints, np.inf), tau, kappa)
    return status, tau, float(kappa[0])


def _base_row_along_null_space(robot: FlexibleSpaceRobot, q) -> float:
    """sin of the angle between the base row A_theta and the hand rows' span (W^-1 metric), signed:
    A_theta n / |A_theta|_W with n the null vector of J* scaled to n^T W n = 1 (0: degenerate)."""
    flex = list(range(robot.n_dof)[robot.flex_slice])
    state = ReducedDynamics(robot, flex).evaluate(q, np.zeros(robot.n_dof))
    J_star = state.generalized_jacobian(robot.end_effector_jacobian(q)[:2])
    W = state.M_red
    _, _, vt = np.linalg.svd(J_star)
    n = vt[-1] / np.sqrt(vt[-1] @ W @ vt[-1])
    A_theta = state.A[BASE_ATTITUDE]
    return float(A_theta @ n / np.sqrt(A_theta @ np.linalg.solve(W, A_theta)))


def _joint3(robot: FlexibleSpaceRobot, offset_rad: float) -> np.ndarray:
    q, _ = robot.zero_state()
    q[robot.joint_slice.stop - 1] += offset_rad
    return q


# --------------------------------------------------------------------------------------------
@pytest.mark.parametrize("moving", [True, False], ids=["moving", "at rest"])
@pytest.mark.parametrize("f_ee", [np.array([2.0, -1.5]), np.array([2.0, -1.5, 0.3]), None],
                         ids=["force", "wrench", "no force"])
def test_hand_and_base_accelerations_realised_on_rigid_arm(moving: bool, f_ee) -> None:
    """Links undeformed and frozen: the plant's hand acceleration is the impedance command and its
    base angular acceleration is -k_d,b theta0_dot - k_p,b (theta0 - theta0_ref), to round-off."""
    robot = _robot()
    q, qd = _state(robot, seed=11, moving=moving)
    theta0_ref = q[2] + HOLD_OFFSET_RAD
    controller = _controller(robot, _reference(robot.end_effector(q)[:2]), theta0_ref)
    tau = controller.torque(0.0, q, qd, f_ee)
    assert controller.reaction_conditioning < REACTIONLESS_CONDITION  # the exact branch, not the fallback
    qdd = _rigid_plant_accelerations(robot, q, qd, tau, f_ee)
    _, J, J_dot = robot.end_effector_state(q, qd)
    hand = J[:2] @ qdd + J_dot[:2] @ qd
    command = controller.commanded_acceleration(0.0, q, qd, f_ee)
    np.testing.assert_allclose(hand, command, rtol=0, atol=LAW_REL_TOL * np.abs(command).max())
    attitude_command = -ATTITUDE_KD_1_S * qd[2] - ATTITUDE_KP_1_S2 * (q[2] - theta0_ref)
    scale = max(abs(attitude_command), np.abs(qdd[robot.joint_slice]).max())
    assert abs(qdd[2] - attitude_command) < LAW_REL_TOL * scale
    # without the mode the same state turns the base otherwise (the test can tell the two apart)
    old = _controller(robot, controller.reference, None, reactionless=False)
    qdd_old = _rigid_plant_accelerations(robot, q, qd, old.torque(0.0, q, qd, f_ee), f_ee)
    assert abs(qdd_old[2] - attitude_command) > 1e3 * LAW_REL_TOL * scale


@pytest.mark.parametrize("seed", range(4))
def test_compiled_twin_equals_readable_law(seed: int) -> None:
    """Deformed, vibrating links, a hand force: reactionless_impedance_torque == torque, and the
    same kappa, to TWIN_REL_TOL; also in the fallback band and at the degenerate configuration."""
    robot = _robot()
    states = [_state(robot, seed, rigid=False)]
    degenerate = _degenerate_configuration(robot)
    edge = _edge_configuration(robot)
    states += [(degenerate, 0.1 * _state(robot, seed)[1]), (edge, 0.1 * _state(robot, seed)[1])]
    force = np.array([1.0, -0.4]) * (seed + 1)
    for k, (q, qd) in enumerate(states):
        theta0_ref = q[2] - HOLD_OFFSET_RAD
        controller = _controller(robot, _reference(robot.end_effector(q)[:2]), theta0_ref)
        readable = controller.torque(0.0, q, qd, force)
        status, compiled, kappa = _compiled(robot, controller, q, qd, force, theta0_ref)
        assert status == laws.OK
        np.testing.assert_allclose(compiled, readable, rtol=0, atol=TWIN_REL_TOL * np.abs(readable).max(),
                                   err_msg=f"state {k}")
        # 1 / kappa (the sine of the base row's angle to the hand rows) to round-off: kappa
        # itself is 1 / round-off at the degenerate configuration
        assert abs(1.0 / kappa - 1.0 / controller.reaction_conditioning) < TWIN_REL_TOL


def _degenerate_configuration(robot: FlexibleSpaceRobot) -> np.ndarray:
    """Joints 1, 2 at their start, joint 3 where the base row lies in the hand rows' span."""
    offset = scipy.optimize.brentq(lambda d: _base_row_along_null_space(robot, _joint3(robot, d)),
                                   *DEGENERATE_BRACKET_RAD, xtol=1e-15)
    return _joint3(robot, offset)


def _edge_configuration(robot: FlexibleSpaceRobot) -> np.ndarray:
    """Joint 3 at the fallback band's edge kappa = REACTIONLESS_CONDITION (start side of the root)."""
    root = _degenerate_configuration(robot)[robot.joint_slice.stop - 1] - robot.zero_state()[0][
        robot.joint_slice.stop - 1]
    edge = scipy.optimize.brentq(
        lambda d: abs(_base_row_along_null_space(robot, _joint3(robot, d))) - 1.0 / REACTIONLESS_CONDITION,
        root, DEGENERATE_BRACKET_RAD[1], xtol=1e-15)
    return _joint3(robot, edge)


def _stretched_arm(robot: FlexibleSpaceRobot) -> np.ndarray:
    """Joint 1 at its start, the arm stretched (joints 2 and 3 at 0)."""
    q, _ = robot.zero_state()
    q[robot.joint_slice.start + 1:robot.joint_slice.stop] = 0.0
    return q


@pytest.mark.parametrize("configuration", [_degenerate_configuration, _stretched_arm],
                         ids=["joint 3 root", "stretched arm"])
def test_fallback_at_degenerate_configuration(configuration) -> None:
    """Where the base row lies in the hand rows' span the 3x3 is singular (kappa beyond 1e10); the
    law falls back to the hand rows with null damping: finite torque, equal to the law without the
    mode to round-off; across the band's edge the torque is continuous."""
    robot = _robot()
    q = configuration(robot)
    qd = 0.1 * _state(robot, seed=3)[1]
    qd[robot.flex_slice] = 0.0
    reference = _reference(robot.end_effector(q)[:2])
    controller = _controller(robot, reference, q[2] - HOLD_OFFSET_RAD)
    flex = list(range(robot.n_dof)[robot.flex_slice])
    state = ReducedDynamics(robot, flex).evaluate(q, np.zeros(robot.n_dof))
    square = np.vstack([state.generalized_jacobian(robot.end_effector_jacobian(q)[:2]),
                        state.A[BASE_ATTITUDE]])
    assert np.linalg.cond(square) > 1e10
    tau = controller.torque(0.0, q, qd)
    assert np.all(np.isfinite(tau))
    assert controller.reaction_conditioning > 1e10
    old = _controller(robot, reference, None, reactionless=False).torque(0.0, q, qd)
    np.testing.assert_allclose(tau, old, rtol=0, atol=1e-9 * np.abs(old).max())
    # continuity across kappa = REACTIONLESS_CONDITION
    edge = _edge_configuration(robot)
    torques = []
    for step in (-EDGE_STEP_RAD, EDGE_STEP_RAD):
        q_k = edge.copy()
        q_k[robot.joint_slice.stop - 1] += step
        law = _controller(robot, _reference(robot.end_effector(edge)[:2]), edge[2] - HOLD_OFFSET_RAD)
        torques.append(law.torque(0.0, q_k, qd))
    assert np.abs(torques[1] - torques[0]).max() < EDGE_LIPSCHITZ_NM_RAD * 2 * EDGE_STEP_RAD


def test_hand_task_singularity_still_raises(monkeypatch: pytest.MonkeyPatch) -> None:
    """The hand rows keep priority: a hand task beyond the singular bound raises as without the
    mode (the bound lowered below the task's own condition number; the stretched arm is no
    singularity of the free-floating three_link, condition number ~3e2), and the compiled twin
    reports SINGULAR_TASK."""
    import flexcapture_env.control.capture as capture

    robot = _robot()
    q, qd = _state(robot, seed=5)
    reference = _reference(robot.end_effector(q)[:2])
    controller = _controller(robot, reference, q[2])
    assert _compiled(robot, controller, q, qd, np.zeros(2), q[2])[0] == laws.OK
    monkeypatch.setattr(capture, "SINGULAR_CONDITION", 1.0)
    with pytest.raises(SingularConfigurationError):
        controller.torque(0.0, q, qd)
    tau, kappa = np.empty(3), np.empty(1)
    args = (robot.fpar, robot.ipar, np.ascontiguousarray(robot._hand_angle_row), q, qd, *_kernel_indices(robot),
            *reference(0.0), np.zeros(2), controller.inertia, controller.damping, controller.stiffness,
            controller.null_damping, 1.0, BASE_ATTITUDE, q[2], ATTITUDE_KP_1_S2, ATTITUDE_KD_1_S,
            REACTIONLESS_CONDITION, np.full(3, np.inf), tau, kappa)
    assert laws.reactionless_impedance_torque(*args) == laws.SINGULAR_TASK


def test_mode_off_is_the_old_law() -> None:
    """Gains None (the shipped configs): from_config builds the old law, whose compiled twin gives
    the bits commit 237a04b gave; the readable law equals it to round-off."""
    robot = _robot()
    config = load_config("three_link")
    assert config.control.chase_attitude_kp_1_s2 is None and config.control.chase_attitude_kd_1_s is None
    rng = np.random.default_rng(24)
    q, qd = robot.zero_state()
    q = q + 0.1 * rng.standard_normal(robot.n_dof)
    q[robot.flex_slice] *= 0.01
    qd = 0.2 * rng.standard_normal(robot.n_dof)
    qd[robot.flex_slice] *= 0.1
    force = np.array([1.5, -0.5])
    reference = _reference(robot.end_effector(q)[:2])
    assert not CaptureController.from_config(config, reference, model=robot).reactionless
    controller = _controller(robot, reference, None, reactionless=False)
    tau = np.empty(3)
    status = laws.impedance_torque(robot.fpar, robot.ipar, np.ascontiguousarray(robot._hand_angle_row), q, qd,
                                   *_kernel_indices(robot), *reference(0.0), force, controller.inertia,
                                   controller.damping, controller.stiffness, controller.null_damping,
                                   SINGULAR_CONDITION, np.full(3, np.inf), tau)
    assert status == laws.OK
    assert [float(x).hex() for x in tau] == list(OLD_COMPILED_TORQUE)
    readable = controller.torque(0.0, q, qd, force)
    np.testing.assert_allclose(readable, tau, rtol=0, atol=TWIN_REL_TOL * np.abs(tau).max())
    assert controller.reaction_conditioning is None


def test_from_config_and_hold_attitude() -> None:
    """The config's gains switch the mode on; theta0_ref is latched at the first evaluation unless
    given; bad combinations say what to do."""
    robot = _robot()
    config = load_config("three_link", overrides={"control": {"chase_attitude_kp_1_s2": 0.5,
                                                              "chase_attitude_kd_1_s": 1.5}})
    q, qd = _state(robot, seed=2)
    controller = CaptureController.from_config(config, _reference(robot.end_effector(q)[:2]), model=robot)
    assert controller.reactionless and controller.attitude_gains == (0.5, 1.5)
    assert controller.attitude_hold_rad is None
    controller.torque(0.0, q, qd)
    assert controller.attitude_hold_rad == q[2]
    controller.hold_attitude(0.1)
    assert controller.attitude_hold_rad == 0.1
    with pytest.raises(ConfigError, match="given together"):
        load_config("three_link", overrides={"control": {"chase_attitude_kp_1_s2": 0.5}})
    with pytest.raises(ValueError, match="given together"):
        CaptureController(robot, controller.reference, 1.0, 1.0, 1.0, attitude_kp_1_s2=1.0)
    two_link = FlexibleSpaceRobot(load_config("paper_2link"))
    with pytest.raises(ValueError, match="needs exactly 3 joints"):
        CaptureController(two_link, controller.reference, 1.0, 1.0, 1.0, attitude_kp_1_s2=1.0,
                          attitude_kd_1_s=1.0)
    with pytest.raises(ValueError, match="free base attitude"):
        CaptureController(robot, controller.reference, 1.0, 1.0, 1.0, frozen=[2], attitude_kp_1_s2=1.0,
                          attitude_kd_1_s=1.0)


@pytest.mark.parametrize("seed", range(6))
def test_saturation_blend_is_the_furthest_point_within_the_limits(seed: int) -> None:
    """From a torque within the limits towards one beyond them: the result lies on the segment,
    within every limit, at one joint's limit (the binding one), and equals the compiled twin."""
    rng = np.random.default_rng(seed)
    limit = np.array([10.0, 10.0, 5.0])
    within = rng.uniform(-0.9, 0.9, 3) * limit
    wanted = within + rng.normal(0.0, 1.0, 3) * limit
    wanted[seed % 3] = np.copysign(1.5, wanted[seed % 3]) * limit[seed % 3]  # at least one beyond
    tau = saturation_blend(within, wanted, limit)
    assert np.all(np.abs(tau) <= limit)
    alpha = (tau - within) @ (wanted - within) / ((wanted - within) @ (wanted - within))
    np.testing.assert_allclose(tau, within + alpha * (wanted - within), rtol=0.0, atol=1e-12)
    assert 0.0 <= alpha < 1.0
    assert np.isclose(np.max(np.abs(tau) / limit), 1.0, rtol=0.0, atol=1e-12)
    compiled = np.empty(3)
    laws.saturation_blend(within, wanted, limit, compiled)
    np.testing.assert_array_equal(compiled, tau)


def test_saturation_blend_keeps_a_torque_within_and_clips_what_is_already_saturated() -> None:
    limit = np.array([10.0, 10.0, 5.0])
    wanted = np.array([9.0, -9.5, 4.0])
    np.testing.assert_array_equal(saturation_blend(np.zeros(3), wanted, limit), wanted)
    # joint 3 beyond its limit in both: clipped, and it does not constrain the others
    tau = saturation_blend(np.array([1.0, 1.0, 7.0]), np.array([12.0, 1.0, 8.0]), limit)
    np.testing.assert_allclose(tau, [10.0, 1.0, 5.0], rtol=0.0, atol=1e-12)
