"""Tests of the controllers (flexcapture_env/control): each law on a case with a known answer.

Known answers used:

* law identities at a single state, checked with the model's own forward dynamics: the
  paper's joint-space computed torque gives theta_dd = u; the rigid-equivalent law gives
  w_dot = u; the capture law gives the impedance hand acceleration on a rigid arm;
* closed loops against their analytic solutions: e_dd + K_d e_dot + K_p e = 0 (eq. 13) and the
  hand impedance D e_dd + K_d e_dot + K_p e = 0 (eq. 17 with F_h = 0), with a zero-order-hold
  tolerance omega dt (justified at ZOH_RELATIVE_ERROR below);
* model error: the error bound of a critically damped loop driven by the model mismatch, and the
  hand position of the ideal (joints prescribed) motion as the target.

The simulations are short (<= 4 s at dt = 1 ms).
"""
from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import pytest
import scipy.linalg

from flexcapture_env import FlexibleSpaceRobot, load_config, simulate
from flexcapture_env.control import (
    CaptureController,
    ComputedTorqueController,
    PDController,
    ReducedDynamics,
    RigidEquivalent,
    StabilizationController,
    TorqueLimit,
    constant_reference,
    estimated_model,
    sampled_rate_gain_limit,
    scaled_robot_config,
)

CONFIGS = ("three_link", "paper_2link")
#: CONFIGS with the three_link case marked slow (its flexible runs take 10-17 s)
CONFIGS_SLOW_THREE_LINK = (pytest.param("three_link", marks=pytest.mark.slow), "paper_2link")
DT_S = 1e-3
#: Initial joint error of the tracking tests [rad].
INITIAL_ERROR_RAD = 0.05
#: Joint move of the tracking tests: size [rad] and duration per config [s].
MOVE_RAD = {"three_link": np.array([0.3, -0.4, 0.3]), "paper_2link": np.array([0.3, -0.4])}
MOVE_DURATION_S = {"three_link": 3.0, "paper_2link": 1.0}
#: Settling time after the move: two time constants 2 / omega_n of the tracking loop [s].
SETTLE_TIME_CONSTANTS = 2.0
#: Relative round-off tolerance of the law identities (forward dynamics of an 11-15 dof model
#: whose mass matrix has a condition number ~1e7).
LAW_REL_TOL = 1e-8
#: Directional finite-difference step for w_dot [s] and its tolerance (relative).
FD_STEP_S = 1e-5
FD_REL_TOL = 1e-6
#: Model error of the robustness test: masses and stiffness scaled by these factors.
MODEL_ERROR_SCALES = (1.2, 0.8)
#: Acceptance: the hand reaches within this distance of the target despite the model error [m].
TARGET_TOLERANCE_M = 5e-3
#: "PD measurably worse": at least this factor on the final hand error and the RMS joint error.
PD_WORSE_FACTOR = 1.5
#: Initial hand offset from the impedance set point [m] (paper_2link: towards the base; moving
#: outwards drives its light-based arm into a dynamic singularity of the generalized Jacobian).
HAND_OFFSET_M = {"three_link": np.array([0.02, -0.015]), "paper_2link": np.array([-0.015, 0.01])}
#: Initial link deflection of the stabilisation test: largest tip deflection, 0.5 % of a link.
DEFLECTION_FRACTION_OF_LENGTH = 0.005


# --------------------------------------------------------------------------------------------
# Helpers
# --------------------------------------------------------------------------------------------
def _robot(name: str) -> FlexibleSpaceRobot:
    return FlexibleSpaceRobot(load_config(name))


def _flex_indices(robot: FlexibleSpaceRobot) -> list[int]:
    return list(range(robot.n_dof)[robot.flex_slice])


def quintic_reference(start, end, duration_s: float) -> Callable[[float], tuple]:
    """Rest-to-rest quintic in joint space, s = 10 u^3 - 15 u^4 + 6 u^5, held after the end."""
    start, delta = np.asarray(start, float), np.asarray(end, float) - np.asarray(start, float)

    def reference(t: float):
        u = min(max(t / duration_s, 0.0), 1.0)
        if t >= duration_s:
            return start + delta, 0.0 * delta, 0.0 * delta
        s = 10 * u**3 - 15 * u**4 + 6 * u**5
        s_dot = (30 * u**2 - 60 * u**3 + 30 * u**4) / duration_s
        s_ddot = (60 * u - 180 * u**2 + 120 * u**3) / duration_s**2
        return start + delta * s, delta * s_dot, delta * s_ddot

    return reference


def quintic_peak_acceleration(delta, duration_s: float) -> float:
    """max |s_ddot| = 10 / sqrt(3) delta / T^2 of the quintic above."""
    return 10.0 / math.sqrt(3.0) * float(np.max(np.abs(delta))) / duration_s**2


def second_order_response(stiffness: float, damping: float, e0: float, e_dot0: float,
                          t: np.ndarray) -> np.ndarray:
    """e(t) of e_dd + damping e_dot + stiffness e = 0, exact (matrix exponential)."""
    A = np.array([[0.0, 1.0], [-stiffness, -damping]])
    return np.array([(scipy.linalg.expm(A * tk) @ [e0, e_dot0])[0] for tk in t])


def zoh_relative_error(omega_rad_s: float) -> float:
    """Tolerance on a sampled closed loop, relative to the initial error.

    The zero-order hold applies each command for dt, i.e. on average dt/2 late: a phase lag of
    omega dt / 2 at the loop frequency omega, whose effect on the error history is bounded by
    the order of omega dt (relative). The law itself is exact; everything else is round-off.
    """
    return omega_rad_s * DT_S


def zoh_closed_loop(stiffness: float, damping: float, e0: float, e_dot0: float, n_steps: int,
                    dt: float = DT_S) -> np.ndarray:
    """e_k, k = 0..n_steps, of e_dd = -(stiffness e + damping e_dot) with the right-hand side
    sampled and held over each dt: the exact sampled-data version of eq. 13."""
    A = np.array([[1.0, dt], [0.0, 1.0]]) - np.array([[dt**2 / 2], [dt]]) @ np.array([[stiffness, damping]])
    x = np.array([e0, e_dot0])
    out = np.empty(n_steps + 1)
    for k in range(n_steps + 1):
        out[k] = x[0]
        x = A @ x
    return out


def decay_rate(t: np.ndarray, e: np.ndarray) -> float:
    """Least-squares rate lambda of e = c exp(-lambda t)."""
    return float(-np.polyfit(t, np.log(e), 1)[0])


def random_state(robot: FlexibleSpaceRobot, seed: int, flex_scale: float = 1e-3):
    """A generic state: joints near the config's start, small link deflection, moving."""
    rng = np.random.default_rng(seed)
    q, qd = robot.zero_state()
    q = q + 0.1 * rng.standard_normal(robot.n_dof)
    q[robot.flex_slice] = flex_scale * rng.standard_normal(robot.n_dof - robot.flex_slice.start)
    qd = 0.2 * rng.standard_normal(robot.n_dof)
    qd[robot.flex_slice] *= 0.1
    return q, qd


def rigid_arm_accelerations(robot: FlexibleSpaceRobot, q, qd, tau, f_ee) -> np.ndarray:
    """qdd of the robot with the links frozen (q_f = q_f_dot = 0 held by constraint forces):
    the free rows (base, joints) of eq. 2."""
    free = np.arange(robot.flex_slice.start)
    M = robot.mass_matrix(q)
    rhs = (robot.generalized_forces(q, tau, f_ee) - robot.velocity_forces(q, qd)
           - robot.elastic_forces(q) - robot.damping @ qd)
    qdd = np.zeros(robot.n_dof)
    qdd[free] = np.linalg.solve(M[np.ix_(free, free)], rhs[free])
    return qdd


def w_rate(rigid_equivalent: RigidEquivalent, q, qd, qdd) -> np.ndarray:
    """dw/dt = (dw/dq) qd + w(q, qdd) (w is linear in qd), the first term by central differences
    along the smooth position direction (the fast link dynamics are in qdd, taken exactly)."""
    plus = rigid_equivalent.outputs(q + FD_STEP_S * qd, qd)[1]
    minus = rigid_equivalent.outputs(q - FD_STEP_S * qd, qd)[1]
    return (plus - minus) / (2 * FD_STEP_S) + rigid_equivalent.outputs(q, qdd)[1]


def zero_momentum_velocity(robot: FlexibleSpaceRobot, q, theta_dot) -> np.ndarray:
    """qd with the given joint rates, links at rest and the base velocity of zero momentum
    (eq. 6: qd_b = -M_bb^-1 M_bj theta_dot)."""
    M = robot.mass_matrix(q)
    b, j = robot.base_slice, robot.joint_slice
    qd = np.zeros(robot.n_dof)
    qd[j] = theta_dot
    qd[b] = -np.linalg.solve(M[b, b], M[b, j] @ qd[j])
    return qd


def _gains(name: str) -> tuple[np.ndarray, np.ndarray]:
    control = load_config(name).control
    return np.array(control.joint_kp_1_s2), np.array(control.joint_kd_1_s)


# --------------------------------------------------------------------------------------------
# Law identities (single state, exact)
# --------------------------------------------------------------------------------------------
@pytest.mark.parametrize("name", CONFIGS)
@pytest.mark.parametrize("f_ee", [None, np.array([3.0, -2.0]), np.array([3.0, -2.0, 0.4])],
                         ids=["no force", "force", "wrench"])
def test_joint_law_gives_commanded_joint_acceleration(name: str, f_ee) -> None:
    """Paper eq. 10-13 with base and links eliminated: theta_dd = u exactly, hand force
    compensated through J*^T F."""
    robot = _robot(name)
    q, qd = random_state(robot, seed=1)
    reference = quintic_reference(q[robot.joint_slice] + 0.1, q[robot.joint_slice] + 0.5, 2.0)
    controller = ComputedTorqueController(robot, reference, *_gains(name), output="joint")
    tau = controller.torque(0.3, q, qd, f_ee)
    qdd = robot.forward_dynamics(q, qd, tau, f_ee=f_ee)
    u = controller.command(0.3, q, qd)
    np.testing.assert_allclose(qdd[robot.joint_slice], u, rtol=0, atol=LAW_REL_TOL * np.abs(u).max())


@pytest.mark.parametrize("name", CONFIGS)
def test_reduced_inertia_is_schur_complement(name: str) -> None:
    """M_red = M_jj - M_jr M_rr^-1 M_rj = ((M^-1)_jj)^-1; freeing the links lowers the joint
    inertia below the rigid arm's (Mt_jj - M_red >= 0) but not below the joint armature."""
    robot = _robot(name)
    q, qd = random_state(robot, seed=2)
    state = ReducedDynamics(robot).evaluate(q, qd)
    j = np.arange(robot.n_dof)[robot.joint_slice]
    inverse = np.linalg.inv(np.linalg.inv(robot.mass_matrix(q))[np.ix_(j, j)])
    np.testing.assert_allclose(state.M_red, inverse, rtol=1e-6, atol=1e-12)
    rigid = RigidEquivalent(robot).rigid_inertia(q)
    armature = np.array([link.joint_armature_kgm2 for link in robot.robot_config.links])
    print(f"\n{name}: joint inertia, links free {np.diag(state.M_red).round(5)}, rigid arm "
          f"{np.diag(rigid).round(5)}, armature {armature} kg m^2")
    assert np.linalg.eigvalsh(rigid - state.M_red).min() > -1e-12
    assert np.all(np.diag(state.M_red) >= armature)


@pytest.mark.parametrize("name", CONFIGS)
@pytest.mark.parametrize("f_ee", [None, np.array([3.0, -2.0, 0.4])], ids=["no force", "wrench"])
def test_rigid_equivalent_law_gives_commanded_rate(name: str, f_ee) -> None:
    """w_dot = u exactly for the momentum law, checked against the forward dynamics."""
    robot = _robot(name)
    q, qd = random_state(robot, seed=3)
    reference = quintic_reference(q[robot.joint_slice] - 0.2, q[robot.joint_slice] + 0.2, 2.0)
    controller = ComputedTorqueController(robot, reference, *_gains(name))
    tau = controller.torque(0.7, q, qd, f_ee)
    qdd = robot.forward_dynamics(q, qd, tau, f_ee=f_ee)
    u = controller.command(0.7, q, qd)
    measured = w_rate(controller.rigid_equivalent, q, qd, qdd)
    np.testing.assert_allclose(measured, u, rtol=0, atol=FD_REL_TOL * np.abs(u).max())


def test_rigid_equivalent_coordinates_are_joints_when_undeformed() -> None:
    robot = _robot("three_link")
    q, qd = random_state(robot, seed=4)
    q[robot.flex_slice] = 0.0
    qd[robot.flex_slice] = 0.0
    y, w = RigidEquivalent(robot).outputs(q, qd)
    np.testing.assert_array_equal(y, q[robot.joint_slice])
    np.testing.assert_array_equal(w, qd[robot.joint_slice])


# --------------------------------------------------------------------------------------------
# Computed torque: the closed loop eq. 13
# --------------------------------------------------------------------------------------------
def _tracking_run(name: str, output: str, locked_links: bool):
    robot = _robot(name)
    kp, kd = _gains(name)
    q0, qd0 = robot.zero_state()
    theta0 = q0[robot.joint_slice].copy()
    duration = MOVE_DURATION_S[name]
    reference = quintic_reference(theta0, theta0 + MOVE_RAD[name], duration)
    q0[robot.joint_slice] -= INITIAL_ERROR_RAD
    flex = _flex_indices(robot) if locked_links else []
    controller = ComputedTorqueController(robot, reference, kp, kd, output=output, frozen=flex)
    t_final = duration + SETTLE_TIME_CONSTANTS / math.sqrt(kp.min())
    result = simulate(robot, q0, qd0, t_final, DT_S, torque=controller.torque, fixed=flex or None)
    return robot, controller, reference, result, kp, kd


def _analytic_joint_errors(kp, kd, t) -> np.ndarray:
    return np.column_stack([second_order_response(kp[i], kd[i], INITIAL_ERROR_RAD, 0.0, t)
                            for i in range(len(kp))])


@pytest.mark.parametrize("name", CONFIGS)
def test_joint_law_closed_loop_with_locked_links(name: str) -> None:
    """The paper's joint law is exact where the sampling resolves the dynamics: links locked
    in plant and model, free-floating base, 1 ms hold -> eq. 13 to the ZOH tolerance."""
    robot, controller, reference, result, kp, kd = _tracking_run(name, "joint", locked_links=True)
    every = 10
    t = result.t[::every]
    theta_d = np.array([reference(tk)[0] for tk in t])
    error = theta_d - result.q[::every, robot.joint_slice]
    deviation = np.abs(error - _analytic_joint_errors(kp, kd, t)).max() / INITIAL_ERROR_RAD
    tolerance = zoh_relative_error(math.sqrt(kp.max()))
    print(f"\n{name} joint law, links locked: max |e - e_eq13| / e0 = {deviation:.2e} "
          f"(tolerance {tolerance:.1e})")
    assert deviation < tolerance


def _deviation_from_eq13(robot, controller, reference, result, kp, kd) -> tuple[float, float]:
    """(max |e_tracked - e_eq13|, |e_theta - e_eq13| at the end), relative to e0."""
    every = 10
    t = result.t[::every]
    analytic = _analytic_joint_errors(kp, kd, t)
    e_tracked = np.array([controller.joint_error(tk, q, qd)[0]
                          for tk, q, qd in zip(t, result.q[::every], result.qd[::every])])
    e_theta_end = reference(result.t[-1])[0] - result.q[-1, robot.joint_slice]
    return (float(np.abs(e_tracked - analytic).max() / INITIAL_ERROR_RAD),
            float(np.abs(e_theta_end - analytic[-1]).max() / INITIAL_ERROR_RAD))


@pytest.mark.parametrize("name", CONFIGS)
def test_rigid_equivalent_computed_torque_follows_eq13(name: str) -> None:
    """Rigid-equivalent computed torque on the free-floating flexible robot, exact model, 1 ms
    hold, a joint move from a nonzero initial error: e_y follows eq. 13 to the ZOH tolerance
    omega_n dt (the law's torque is smooth). The joint angle differs from y by the link
    deflection term G q_f while the links bend; at rest it obeys the same tolerance."""
    robot, controller, reference, result, kp, kd = _tracking_run(name, "rigid_equivalent",
                                                                 locked_links=False)
    deviation, deviation_theta_end = _deviation_from_eq13(robot, controller, reference, result,
                                                          kp, kd)
    tolerance = zoh_relative_error(math.sqrt(kp.max()))
    print(f"\n{name} CT (rigid-equivalent): max |e_y - e_eq13| / e0 = {deviation:.2e}, joint "
          f"angle at rest {deviation_theta_end:.2e} (tolerance {tolerance:.1e}); max |tau| "
          f"{np.abs(result.tau).max(axis=0).round(3)} N m")
    assert deviation < tolerance
    assert deviation_theta_end < tolerance
    assert not controller.saturated


@pytest.mark.parametrize("name", CONFIGS_SLOW_THREE_LINK)
def test_rigid_equivalent_computed_torque_needs_no_armature(name: str) -> None:
    """Without joint armature the joint inertia seen at high frequency is ~1e-4..1e-3 kg m^2 and
    neither the paper's law nor a joint PD survives a 1 ms hold; the rigid-equivalent law has no
    elastic or fast term and still follows eq. 13 to the ZOH tolerance (hold at an offset)."""
    n_links = load_config(name).robot.n_links
    config = load_config(name, overrides={"robot": {"links": {
        i: {"joint_armature_kgm2": 0.0} for i in range(n_links)}}})
    robot = FlexibleSpaceRobot(config)
    kp, kd = _gains(name)
    q0, qd0 = robot.zero_state()
    theta_hold = q0[robot.joint_slice].copy()
    q0[robot.joint_slice] -= INITIAL_ERROR_RAD
    controller = ComputedTorqueController(robot, constant_reference(theta_hold), kp, kd)
    result = simulate(robot, q0, qd0, SETTLE_TIME_CONSTANTS / math.sqrt(kp.min()), DT_S,
                      torque=controller.torque)
    e = np.array([controller.joint_error(tk, q, qd)[0]
                  for tk, q, qd in zip(result.t, result.q, result.qd)])
    deviation = np.abs(e - _analytic_joint_errors(kp, kd, result.t)).max() / INITIAL_ERROR_RAD
    tolerance = zoh_relative_error(math.sqrt(kp.max()))
    print(f"\n{name} without armature, rigid-equivalent CT: max |e_y - e_eq13| / e0 = "
          f"{deviation:.2e} (tolerance {tolerance:.1e})")
    assert deviation < tolerance


@pytest.mark.parametrize("name", CONFIGS_SLOW_THREE_LINK)
def test_joint_computed_torque_follows_eq13_to_first_order_in_dt(name: str) -> None:
    """The paper's law (theta tracked, base and links eliminated) on the flexible robot, exact
    model, from a nonzero initial error: its torque carries the link elastic forces, which vary
    within a hold step, so the deviation from eq. 13 is a hold error - first order in dt, below
    1e-2 e0 at 1 ms, and vanishing when extrapolated to dt -> 0 (Richardson: 2 d(dt/2) - d(dt))."""
    robot = _robot(name)
    kp, kd = _gains(name)
    q0, qd0 = robot.zero_state()
    theta_hold = q0[robot.joint_slice].copy()
    q0[robot.joint_slice] -= INITIAL_ERROR_RAD
    controller = ComputedTorqueController(robot, constant_reference(theta_hold), kp, kd,
                                          output="joint")
    t_final = SETTLE_TIME_CONSTANTS / math.sqrt(kp.min())
    deviations = []
    for dt in (DT_S, DT_S / 2):
        result = simulate(robot, q0, qd0, t_final, dt, torque=controller.torque)
        analytic = _analytic_joint_errors(kp, kd, result.t)
        error = theta_hold - result.q[:, robot.joint_slice]
        deviations.append(float(np.abs(error - analytic).max() / INITIAL_ERROR_RAD))
    extrapolated = 2.0 * deviations[1] - deviations[0]
    print(f"\n{name} CT (joint): max |e - e_eq13| / e0 = {deviations[0]:.2e} at dt = {DT_S}, "
          f"{deviations[1]:.2e} at dt/2, extrapolated to dt -> 0: {extrapolated:.1e}")
    assert deviations[0] < 1e-2
    assert abs(extrapolated) < 0.1 * deviations[0]


@pytest.mark.parametrize("name", CONFIGS)
def test_computed_torque_decay_rate_matches_gains(name: str) -> None:
    """Critically damped gains and e_dot(0) = -omega_n e(0): eq. 13 gives e = e0 exp(-omega_n t),
    a pure exponential at the rate sqrt(K_p) = K_d / 2. The 1 ms hold splits the double pole
    into two real ones, omega_n (1 +- O(sqrt(omega_n dt))) (a double root moves by the square
    root of a perturbation), so the fitted rate is compared (a) with the same fit on the exact
    sampled-data loop, to 1e-3, and (b) with sqrt(K_p) to sqrt(omega_n dt)."""
    robot = _robot(name)
    kp, kd = _gains(name)
    omega_n = math.sqrt(kp[0])
    assert np.allclose(kd, 2.0 * np.sqrt(kp)) and np.allclose(kp, kp[0])
    q0, _ = robot.zero_state()
    theta_hold = q0[robot.joint_slice].copy()
    q0[robot.joint_slice] -= INITIAL_ERROR_RAD
    # e = theta_d - y, e_dot = -w = -omega_n e0  ->  theta_dot = omega_n e0 (links at rest).
    qd0 = zero_momentum_velocity(robot, q0, np.full(robot.n_joints, omega_n * INITIAL_ERROR_RAD))
    controller = ComputedTorqueController(robot, constant_reference(theta_hold), kp, kd)
    time_constants = 4.0
    result = simulate(robot, q0, qd0, time_constants / omega_n, DT_S, torque=controller.torque)
    window = result.t > 0.5 / omega_n
    e = np.array([controller.joint_error(tk, q, qd)[0] for tk, q, qd in
                  zip(result.t[window], result.q[window], result.qd[window])])
    rates = np.array([decay_rate(result.t[window], e[:, i]) for i in range(robot.n_joints)])
    sampled = zoh_closed_loop(kp[0], kd[0], INITIAL_ERROR_RAD, -omega_n * INITIAL_ERROR_RAD,
                              len(result.t) - 1)
    sampled_rate = decay_rate(result.t[window], sampled[window])
    print(f"\n{name}: fitted decay rates {rates.round(5)} 1/s; exact sampled-data loop "
          f"{sampled_rate:.5f}; sqrt(K_p) = K_d/2 = {omega_n}")
    np.testing.assert_allclose(rates, sampled_rate, rtol=1e-3)
    np.testing.assert_allclose(rates, omega_n, rtol=math.sqrt(zoh_relative_error(omega_n)))


# --------------------------------------------------------------------------------------------
# Model error: bounded error, hand on target, PD worse
# --------------------------------------------------------------------------------------------
def _prescribed_joint_motion(robot, reference) -> dict:
    start = robot.joint_slice.start
    return {start + i: (lambda t, i=i: tuple(float(x[i]) for x in reference(t)))
            for i in range(robot.n_joints)}


@pytest.mark.parametrize("name", CONFIGS)
def test_model_error_tracking_and_pd_comparison(name: str) -> None:
    """20 % mass and stiffness error in the controller's model: the joint error stays within
    the bound of the perturbed critically damped loop, the hand ends within 5 mm of the target
    (the hand of the ideal motion with the joints prescribed, links at rest), and a matched PD
    without inverse dynamics is measurably worse."""
    config = load_config(name)
    plant = FlexibleSpaceRobot(config)
    kp, kd = _gains(name)
    q0, qd0 = plant.zero_state()
    theta0 = q0[plant.joint_slice].copy()
    duration = MOVE_DURATION_S[name]
    reference = quintic_reference(theta0, theta0 + MOVE_RAD[name], duration)
    t_end = duration + SETTLE_TIME_CONSTANTS / math.sqrt(kp.min())
    k_move = int(round(duration / DT_S))

    ideal = simulate(plant, q0, qd0, t_end, DT_S, prescribed=_prescribed_joint_motion(plant, reference))
    q_target = ideal.q[-1].copy()
    q_target[plant.flex_slice] = 0.0
    target = plant.end_effector(q_target)[:2]

    def run(controller) -> tuple[float, float, float]:
        result = simulate(plant, q0, qd0, t_end, DT_S, torque=controller.torque)
        theta_d = np.array([reference(tk)[0] for tk in result.t])
        error = theta_d - result.q[:, plant.joint_slice]
        rms = float(np.sqrt(np.mean(error[: k_move + 1] ** 2)))
        hand_error = float(np.linalg.norm(plant.end_effector(result.q[-1])[:2] - target))
        return rms, float(np.abs(error).max()), hand_error

    peak_acceleration = quintic_peak_acceleration(MOVE_RAD[name], duration)
    ct_hand_errors, ct_rms = [], []
    print(f"\n{name}: target hand ({target[0]:.4f}, {target[1]:.4f}) m at t = {t_end:.2f} s")
    for scale in MODEL_ERROR_SCALES:
        model = estimated_model(config, mass_scale=scale, stiffness_scale=scale)
        rms, peak, hand = run(ComputedTorqueController(model, reference, kp, kd))
        # The model error leaves e_dd + s K_d e_dot + s K_p e = d, |d| <~ |1 - s| |theta_d_dd|;
        # the peak response of that loop is below 2 |d|max / (s K_p) (zeta >= 0.89).
        bound = 2.0 * abs(1.0 - scale) * peak_acceleration / (scale * kp.min())
        print(f"  CT, masses and stiffness x{scale}: RMS joint error {rms:.2e} rad, max "
              f"{peak:.2e} rad (bound {bound:.2e}), hand error {hand * 1e3:.2f} mm")
        assert peak < bound
        assert hand < TARGET_TOLERANCE_M
        ct_hand_errors.append(hand)
        ct_rms.append(rms)
    model = estimated_model(config, mass_scale=MODEL_ERROR_SCALES[0],
                            stiffness_scale=MODEL_ERROR_SCALES[0])
    rms, peak, hand = run(PDController.matched(model, reference, kp, kd, q0))
    print(f"  PD (matched gains, x{MODEL_ERROR_SCALES[0]} model): RMS joint error {rms:.2e} rad, "
          f"max {peak:.2e} rad, hand error {hand * 1e3:.2f} mm")
    assert hand > PD_WORSE_FACTOR * max(ct_hand_errors)
    assert rms > PD_WORSE_FACTOR * max(ct_rms)


def test_stiffness_error_does_not_enter_rigid_equivalent_law() -> None:
    """The momentum law has no elastic term: a stiffness-only model error changes nothing."""
    config = load_config("three_link")
    plant = FlexibleSpaceRobot(config)
    q, qd = random_state(plant, seed=5)
    reference = constant_reference(q[plant.joint_slice] + 0.1)
    exact = ComputedTorqueController(plant, reference, *_gains("three_link"))
    softer = ComputedTorqueController(estimated_model(config, stiffness_scale=0.8), reference,
                                      *_gains("three_link"))
    np.testing.assert_allclose(softer.torque(0.0, q, qd), exact.torque(0.0, q, qd), rtol=1e-12)


# --------------------------------------------------------------------------------------------
# Capture: impedance law
# --------------------------------------------------------------------------------------------
def _capture_controller(name: str, model: FlexibleSpaceRobot, reference) -> CaptureController:
    """The config's impedance without the torque limit (the law identities need it unclipped)."""
    control = load_config(name).control
    return CaptureController(model, reference, control.capture_inertia_kg,
                             control.capture_damping_Ns_m, control.capture_stiffness_N_m,
                             control.null_space_damping_1_s)


def _moving_hand_reference(x0) -> Callable[[float], tuple]:
    """A hand reference with nonzero position, velocity and acceleration."""
    x0 = np.asarray(x0, float)
    amplitude, omega = np.array([0.01, -0.02]), 1.5

    def reference(t: float):
        s, c = math.sin(omega * t), math.cos(omega * t)
        return x0 + amplitude * s, amplitude * omega * c, -amplitude * omega**2 * s

    return reference


@pytest.mark.parametrize("name", CONFIGS)
@pytest.mark.parametrize("f_ee", [np.array([2.0, -1.5]), np.array([2.0, -1.5, 0.3]), None],
                         ids=["force", "wrench", "no force"])
def test_capture_law_exact_on_rigid_arm(name: str, f_ee) -> None:
    """Links undeformed and at rest, frozen: the hand acceleration J qdd + Jdot qd produced by the
    law's torque under the hand force equals the impedance command x_d_dd + D^-1 (F - K_d e_dot -
    K_p e), to round-off (redundant three_link with null-space damping included)."""
    robot = _robot(name)
    q, qd = random_state(robot, seed=6)
    q[robot.flex_slice] = 0.0
    qd[robot.flex_slice] = 0.0
    reference = _moving_hand_reference(robot.end_effector(q)[:2] + np.array([0.01, 0.005]))
    controller = _capture_controller(name, robot, reference)
    t = 0.4
    tau = controller.torque(t, q, qd, f_ee)
    qdd = rigid_arm_accelerations(robot, q, qd, tau, f_ee)
    _, J, J_dot = robot.end_effector_state(q, qd)
    hand_acceleration = J[:2] @ qdd + J_dot[:2] @ qd
    command = controller.commanded_acceleration(t, q, qd, f_ee)
    np.testing.assert_allclose(hand_acceleration, command, rtol=0,
                               atol=LAW_REL_TOL * np.abs(command).max())
    # ... and that command is the impedance of eq. 17: D e_dd + K_d e_dot + K_p e = F_h.
    e, e_dot = controller.hand_error(t, q, qd)
    x_d_ddot = reference(t)[2]
    force = np.zeros(2) if f_ee is None else f_ee[:2]
    impedance = (controller.inertia * (hand_acceleration - x_d_ddot) + controller.damping * e_dot
                 + controller.stiffness * e)
    np.testing.assert_allclose(impedance, force, rtol=0, atol=1e-7)


@pytest.mark.parametrize("name", CONFIGS)
def test_capture_rigid_jacobian_is_generalized_jacobian(name: str) -> None:
    """The rigid arm's J* of the capture law is Umetani-Yoshida's generalized Jacobian."""
    momentum = pytest.importorskip("flexcapture_env.model.momentum")
    robot = _robot(name)
    q, _ = random_state(robot, seed=7)
    q[robot.flex_slice] = 0.0
    state = ReducedDynamics(robot, _flex_indices(robot)).evaluate(q, np.zeros(robot.n_dof))
    J_star = state.generalized_jacobian(robot.end_effector_jacobian(q)[:2])
    np.testing.assert_allclose(J_star, momentum.generalized_jacobian(robot, q, rows=2),
                               rtol=1e-10, atol=1e-12)


@pytest.mark.parametrize("name", CONFIGS)
def test_capture_law_imposes_joint_acceleration_on_flexible_arm(name: str) -> None:
    """With deformed, vibrating links the law still imposes its joint acceleration exactly as
    w_dot (the hand acceleration then differs from the command by the links' own motion)."""
    robot = _robot(name)
    q, qd = random_state(robot, seed=8)
    f_ee = np.array([1.0, 0.5])
    controller = _capture_controller(name, robot, _moving_hand_reference(robot.end_effector(q)[:2]))
    tau = controller.torque(0.2, q, qd, f_ee)
    a_j = controller.joint_acceleration(0.2, q, qd, f_ee)
    qdd = robot.forward_dynamics(q, qd, tau, f_ee=f_ee)
    measured = w_rate(controller.rigid_equivalent, q, qd, qdd)
    np.testing.assert_allclose(measured, a_j, rtol=0, atol=FD_REL_TOL * np.abs(a_j).max())


@pytest.mark.parametrize("name", CONFIGS)
def test_capture_impedance_closed_loop(name: str) -> None:
    """Hand held by the impedance at a point offset from its start, no contact force, flexible
    free-floating robot: the hand error follows D e_dd + K_d e_dot + K_p e = 0 per axis."""
    config = load_config(name)
    robot = FlexibleSpaceRobot(config)
    control = config.control
    q0, qd0 = robot.zero_state()
    offset = HAND_OFFSET_M[name]
    hold = robot.end_effector(q0)[:2] + offset
    controller = CaptureController.from_config(config, CaptureController.holding(hold), model=robot)
    stiffness = np.array(control.capture_stiffness_N_m) / np.array(control.capture_inertia_kg)
    damping = np.array(control.capture_damping_Ns_m) / np.array(control.capture_inertia_kg)
    omega = float(np.sqrt(stiffness.max()))
    t_final = 6.0 / omega
    result = simulate(robot, q0, qd0, t_final, DT_S, torque=controller.torque)
    every = 10
    t = result.t[::every]
    analytic = np.column_stack([second_order_response(stiffness[i], damping[i], -offset[i], 0.0, t)
                                for i in range(2)])
    rigid_hand = np.array([controller.hand_error(tk, q, qd)[0]
                           for tk, q, qd in zip(t, result.q[::every], result.qd[::every])])
    true_hand = np.array([robot.end_effector(q)[:2] - hold for q in result.q[::every]])
    deviation_rigid = (np.abs(rigid_hand - analytic).max(axis=0) / np.abs(offset)).max()
    deviation_true = (np.abs(true_hand - analytic).max(axis=0) / np.abs(offset)).max()
    tolerance = zoh_relative_error(omega)
    print(f"\n{name} capture impedance: rigid-equivalent hand {deviation_rigid:.2e}, true hand "
          f"{deviation_true:.2e} of the offset (tolerance {tolerance:.1e}, 1e-2); max |tau| "
          f"{np.abs(result.tau).max(axis=0).round(3)} N m")
    assert deviation_rigid < tolerance
    assert deviation_true < 1e-2


# --------------------------------------------------------------------------------------------
# Stabilisation
# --------------------------------------------------------------------------------------------
def _deflected_state(robot: FlexibleSpaceRobot):
    """Zero state with the links bent in the first locked-joint mode, at rest."""
    q0, qd0 = robot.zero_state()
    _, modes = robot.modal_analysis(q0, robot.locked_arm_indices())
    transverse = [robot.tip_indices(i)[1] for i in range(robot.n_links)]
    amplitude = DEFLECTION_FRACTION_OF_LENGTH * robot.params.length_m.min()
    return q0 + modes[:, 0] / np.abs(modes[transverse, 0]).max() * amplitude, qd0


def _mechanical_energy(robot: FlexibleSpaceRobot, q, qd) -> float:
    return robot.strain_energy(q) + robot.kinetic_energy(q, qd)


@pytest.mark.parametrize("name, t_final_s, max_energy_ratio",
                         [("three_link", 3.0, 1e-3), ("paper_2link", 1.0, 0.05)])
def test_stabilization_damps_vibration_and_holds_base(name: str, t_final_s: float,
                                                       max_energy_ratio: float) -> None:
    """Links released bent in their first locked-joint mode: the stabilisation law removes the
    vibration energy, while with the joints simply locked it stays (only structural damping);
    the joints stay at the hold angles and the base attitude moves less than with locked
    joints."""
    config = load_config(name)
    robot = FlexibleSpaceRobot(config)
    q1, qd1 = _deflected_state(robot)
    theta_hold = q1[robot.joint_slice].copy()
    controller = StabilizationController.from_config(config, theta_hold, model=robot)
    held = simulate(robot, q1, qd1, t_final_s, DT_S, torque=controller.torque)
    locked = simulate(robot, q1, qd1, t_final_s, DT_S, fixed=list(range(robot.n_dof)[robot.joint_slice]))
    e0 = _mechanical_energy(robot, q1, qd1)
    ratio_held = _mechanical_energy(robot, held.q[-1], held.qd[-1]) / e0
    ratio_locked = _mechanical_energy(robot, locked.q[-1], locked.qd[-1]) / e0
    attitude_held = np.abs(held.q[:, 2] - q1[2]).max()
    attitude_locked = np.abs(locked.q[:, 2] - q1[2]).max()
    joint_error = np.abs(held.q[-1, robot.joint_slice] - theta_hold).max()
    print(f"\n{name}: vibration energy after {t_final_s} s: {ratio_held:.2e} of the initial "
          f"(joints locked: {ratio_locked:.2e}); base attitude excursion {attitude_held:.2e} rad "
          f"(locked {attitude_locked:.2e}); joint error {joint_error:.2e} rad")
    assert ratio_held < max_energy_ratio
    assert ratio_locked > 10.0 * ratio_held
    assert attitude_held < attitude_locked
    assert joint_error < 1e-3


@pytest.mark.parametrize("name", CONFIGS)
def test_shipped_vibration_damping_is_below_sampled_limit(name: str) -> None:
    config = load_config(name)
    robot = FlexibleSpaceRobot(config)
    limit = sampled_rate_gain_limit(robot, robot.zero_state()[0], config.simulation.dt_s)
    assert np.all(np.array(config.control.vibration_damping_Nms_rad) < 0.5 * limit)


# --------------------------------------------------------------------------------------------
# Model error plumbing, limits, validation
# --------------------------------------------------------------------------------------------
def test_estimated_model_scales_mass_and_stiffness() -> None:
    config = load_config("three_link")
    plant = FlexibleSpaceRobot(config)
    mass_scale, stiffness_scale = 1.2, 0.8
    model = estimated_model(config, mass_scale, stiffness_scale)
    q, qd = random_state(plant, seed=9)
    np.testing.assert_allclose(model.mass_matrix(q), mass_scale * plant.mass_matrix(q),
                               rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(model.elastic_forces(q), stiffness_scale * plant.elastic_forces(q),
                               rtol=1e-10, atol=1e-9)
    np.testing.assert_allclose(model.damping, stiffness_scale * plant.damping, rtol=1e-12, atol=1e-12)
    # The config's model_error is the default; explicit factors override it.
    erroneous = load_config("three_link", overrides={"control": {"model_error": {"mass_scale": 0.8}}})
    np.testing.assert_allclose(estimated_model(erroneous).mass_matrix(q), 0.8 * plant.mass_matrix(q),
                               rtol=1e-12, atol=1e-12)
    assert scaled_robot_config(config.robot) == config.robot
    with pytest.raises(ValueError, match="mass_scale must be > 0"):
        scaled_robot_config(config.robot, mass_scale=0.0)


def test_from_config_uses_model_error_and_gains() -> None:
    config = load_config("paper_2link", overrides={"control": {"model_error": {"mass_scale": 1.2}}})
    plant = FlexibleSpaceRobot(config)
    q, qd = plant.zero_state()
    reference = constant_reference(q[plant.joint_slice] + 0.1)
    controller = ComputedTorqueController.from_config(config, reference)
    exact = ComputedTorqueController(plant, reference, *_gains("paper_2link"))
    np.testing.assert_allclose(controller.torque(0.0, q, qd), 1.2 * exact.torque(0.0, q, qd),
                               rtol=1e-10)
    np.testing.assert_array_equal(controller.kp, config.control.joint_kp_1_s2)
    pd = PDController.from_config(config, reference)
    assert pd.torque(0.0, q, qd).shape == (plant.n_joints,)
    data = config.to_dict()
    del data["control"]
    with pytest.raises(ValueError, match="no 'control' section"):
        ComputedTorqueController.from_config(load_config(data), reference)
    one_link = load_config("three_link").to_dict()
    one_link["robot"]["links"] = one_link["robot"]["links"][:1]
    one_link["robot"]["initial_joint_angles_rad"] = [0.7]
    with pytest.raises(ValueError, match=r"control.joint_kp_1_s2 = \[4.0, 4.0, 4.0\]: expected 1 "
                                         r"values \(one per joint of the robot\), got 3"):
        CaptureController.from_config(load_config(one_link), CaptureController.holding([1.0, 0.0]))


def test_torque_limit_clips_and_reports() -> None:
    robot = _robot("three_link")
    q, qd = robot.zero_state()
    reference = constant_reference(q[robot.joint_slice] + 1.0)
    limit = np.array([0.01, 0.02, 0.03])
    controller = ComputedTorqueController(robot, reference, 100.0, 20.0, torque_limit_Nm=limit)
    tau = controller.torque(0.0, q, qd)
    assert controller.saturated
    np.testing.assert_array_equal(np.abs(tau), limit)
    free = TorqueLimit(None, 3)
    np.testing.assert_array_equal(free(np.array([1e3, -1e3, 0.0])), [1e3, -1e3, 0.0])
    assert not free.saturated


def test_validation_errors() -> None:
    robot = _robot("paper_2link")
    q, qd = robot.zero_state()
    reference = constant_reference(q[robot.joint_slice])
    controller = ComputedTorqueController(robot, reference, 100.0, 20.0)
    with pytest.raises(ValueError, match=r"q must have shape \(11,\)"):
        controller.torque(0.0, q[:5], qd)
    with pytest.raises(ValueError, match=r"f_ee must have shape \(2,\) or \(3,\)"):
        controller.torque(0.0, q, qd, f_ee=np.zeros(4))
    with pytest.raises(ValueError, match="kp_1_s2 must be > 0"):
        ComputedTorqueController(robot, reference, -1.0, 20.0)
    with pytest.raises(ValueError, match=r"kd_1_s must be a scalar or have shape \(2,\)"):
        ComputedTorqueController(robot, reference, 100.0, [1.0, 2.0, 3.0])
    with pytest.raises(ValueError, match="output must be one of"):
        ComputedTorqueController(robot, reference, 100.0, 20.0, output="tip")
    with pytest.raises(ValueError, match="is a joint"):
        ReducedDynamics(robot, frozen=[robot.joint_slice.start])
    bad_reference = ComputedTorqueController(robot, constant_reference([0.0, 0.0, 0.0]), 1.0, 1.0)
    with pytest.raises(ValueError, match=r"joint reference position must have shape \(2,\)"):
        bad_reference.torque(0.0, q, qd)
    with pytest.raises(ValueError, match="needs the model"):
        PDController(2, reference, 1.0, 1.0, feedback="rigid_equivalent")
    with pytest.raises(ValueError, match="x_hold must have shape"):
        CaptureController.holding([0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="inertia_kg must be > 0"):
        CaptureController(robot, CaptureController.holding([0.5, 0.0]), 0.0, 1.0, 1.0)
