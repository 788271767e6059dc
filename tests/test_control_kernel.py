"""The compiled rigid-equivalent kernel (flexcapture_env/control/_kernel.py) against the numpy path.

Known answers used:

* the readable numpy path of :class:`RigidEquivalent` (``_evaluate_numpy``, ``_outputs_numpy``)
  evaluates the same equations (rigid_equivalent's module docstring) with numpy and LAPACK; the
  compiled path must agree with it to round-off, 1e-12 of the scale of each quantity, on random
  states of both configs, with a payload in the hand and with frozen coordinates;
* the kernel skips the strain energy and the damping because they act on the flexible rows only;
  that structure of the model is checked here directly;
* the three controllers built on it give the same torques with either path;
* the public entry points keep their input checks (ValueError on a wrong shape or a NaN).
"""
from __future__ import annotations

import functools
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from flexcapture_env import FlexibleSpaceRobot, load_config
from flexcapture_env.control import (
    CaptureController,
    ComputedTorqueController,
    RigidEquivalent,
    StabilizationController,
    TorqueLimit,
)
from flexcapture_env.control._common import evaluate_reference
from flexcapture_env.control.reduced import as_vector

CONFIGS = ("three_link", "paper_2link")
#: Agreement of the compiled and the numpy path, relative to the scale of each quantity.
REL_TOL = 1e-12
#: Payload of the "payload" variant: mass [kg], inertia [kg m^2], offset in the hand frame [m].
PAYLOAD = (4.0, 0.3, (0.08, -0.03))
#: Variants of the model: (payload?, which coordinates are frozen).
VARIANTS = ("free", "payload", "frozen_base", "frozen_links")
#: Random-state magnitudes: base position [m], link deflection per link length (u, v) and
#: slope psi [rad], generalized velocities (unit scale).
BASE_POSITION_M = 5.0
AXIAL_PER_LENGTH, TRANSVERSE_PER_LENGTH, SLOPE_RAD = 1e-4, 2e-2, 2e-2
SETTINGS = settings(derandomize=True, max_examples=25, deadline=None,
                    suppress_health_check=[HealthCheck.too_slow])
#: States per case of the controller comparison (seeded), their spread about the start
#: configuration [rad], link deflection [m] and rates [rad/s, m/s].
N_CONTROLLER_STATES = 4
ANGLE_SPREAD_RAD, DEFLECTION_M, RATE = 0.1, 1e-3, 0.2
#: Hand force and wrench of the controller comparison [N, N m].
FORCES = (None, np.array([3.0, -2.0]), np.array([3.0, -2.0, 0.4]))
#: Capture impedance of the comparison: D_pc [kg], K_dc [N s/m], K_pc [N/m], k_null [1/s].
CAPTURE_GAINS = (5.0, 50.0, 200.0, 0.5)
#: Stabilisation gains: K_p [1/s^2], K_d [1/s], c_v [N m s/rad].
STABILISATION_GAINS = (4.0, 4.0, 0.3)
#: References of the comparison (t in s): joint swing theta0 + a sin t [rad] and hand circle of
#: radius r [m] about the start hand position.
JOINT_SWING_RAD = 0.1
HAND_CIRCLE_M = 0.01


@functools.cache
def _base_robot(name: str) -> FlexibleSpaceRobot:
    return FlexibleSpaceRobot(load_config(name))


@functools.cache
def model(name: str, variant: str) -> tuple[FlexibleSpaceRobot, tuple[int, ...]]:
    """(robot, frozen) of a variant."""
    robot = _base_robot(name)
    if variant == "payload":
        robot = robot.with_payload(*PAYLOAD)
    frozen: tuple[int, ...] = ()
    if variant == "frozen_base":
        frozen = tuple(range(robot.n_dof)[robot.base_slice])
    elif variant == "frozen_links":
        frozen = tuple(range(robot.n_dof)[robot.flex_slice])
    return robot, frozen


def draw_state(data, robot: FlexibleSpaceRobot) -> tuple[np.ndarray, np.ndarray]:
    """Random state: base pose, joint angles in [-pi, pi], link deflection u ~ 1e-4 L,
    v ~ 2e-2 L, psi ~ 2e-2, velocities O(1)."""
    n = robot.n_dof
    unit = st.floats(-1.0, 1.0, allow_nan=False, allow_infinity=False)
    angle = st.floats(-math.pi, math.pi)
    q = np.zeros(n)
    q[0:2] = BASE_POSITION_M * np.array(data.draw(st.lists(unit, min_size=2, max_size=2),
                                                  label="base xy"))
    q[2] = data.draw(angle, label="base angle")
    q[robot.joint_slice] = data.draw(st.lists(angle, min_size=robot.n_joints,
                                              max_size=robot.n_joints), label="joints")
    scale = np.concatenate([
        np.tile([AXIAL_PER_LENGTH * L, TRANSVERSE_PER_LENGTH * L, SLOPE_RAD], k)
        for L, k in zip(robot.params.length_m, robot.params.n_elements)])
    n_flex = n - robot.flex_slice.start
    q[robot.flex_slice] = scale * np.array(data.draw(st.lists(unit, min_size=n_flex,
                                                              max_size=n_flex), label="flex"))
    qd = np.array(data.draw(st.lists(unit, min_size=n, max_size=n), label="qd"))
    return q, qd


def assert_close(name: str, compiled: np.ndarray, reference: np.ndarray, scale: float) -> None:
    """|compiled - reference| <= REL_TOL * max(scale, max |reference|), same shape."""
    assert compiled.shape == reference.shape, (name, compiled.shape, reference.shape)
    bound = REL_TOL * max(scale, float(np.max(np.abs(reference), initial=0.0)))
    err = float(np.max(np.abs(compiled - reference), initial=0.0))
    assert err <= bound, f"{name}: |compiled - numpy| = {err:.3e} > {bound:.3e}"


class NumpyRigidEquivalent(RigidEquivalent):
    """:class:`RigidEquivalent` held on its numpy reference path."""

    compiled = False


# --------------------------------------------------------------------------------------------
# The structure the kernel relies on
# --------------------------------------------------------------------------------------------
@pytest.mark.parametrize("name", CONFIGS)
@SETTINGS
@given(data=st.data())
def test_elastic_forces_and_damping_act_on_flexible_rows_only(name: str, data) -> None:
    """dV/dq and D qd vanish on the base and joint rows, so g = Mdot qd - h = C^T qd there."""
    robot = _base_robot(name)
    q, qd = draw_state(data, robot)
    rigid = slice(0, robot.flex_slice.start)
    assert np.all(robot.elastic_forces(q)[rigid] == 0.0)
    assert np.all(robot.damping[rigid, :] == 0.0) and np.all(robot.damping[:, rigid] == 0.0)
    assert np.all(robot.damping_forces(qd)[rigid] == 0.0)


# --------------------------------------------------------------------------------------------
# Compiled vs numpy path
# --------------------------------------------------------------------------------------------
@pytest.mark.parametrize("variant", VARIANTS)
@pytest.mark.parametrize("name", CONFIGS)
@SETTINGS
@given(data=st.data())
def test_compiled_state_matches_numpy_path(name: str, variant: str, data) -> None:
    """y, w, Mt_jj, bias, M_bb^-1 M_bj and p agree to 1e-12 of their scale.

    Scales: the largest |value|, and at least |q| for y, |qd| for w, |M| for Mt_jj, |M| |qd| for
    p and |C| |qd| (the size of Mdot qd) for the bias.
    """
    robot, frozen = model(name, variant)
    rigid_equivalent = RigidEquivalent(robot, frozen)
    assert rigid_equivalent.compiled
    q, qd = draw_state(data, robot)
    compiled = rigid_equivalent.evaluate(q, qd)
    reference = rigid_equivalent._evaluate_numpy(q, qd)
    M_max = float(np.abs(robot.mass_matrix(q)).max())
    C_max = float(np.abs(robot.coriolis_matrix(q, qd)).max())
    qd_max = float(np.abs(qd).max(initial=0.0))
    scales = {"y": float(np.abs(q).max()), "w": qd_max, "Mt_jj": M_max,
              "bias": C_max * qd_max, "base_coupling": 0.0, "p": M_max * qd_max}
    for field, scale in scales.items():
        assert_close(field, getattr(compiled, field), getattr(reference, field), scale)
    for field in ("q", "qd", "joints", "base"):
        np.testing.assert_array_equal(getattr(compiled, field), getattr(reference, field))


@pytest.mark.parametrize("variant", VARIANTS)
@pytest.mark.parametrize("name", CONFIGS)
@SETTINGS
@given(data=st.data())
def test_compiled_outputs_match_numpy_path(name: str, variant: str, data) -> None:
    """(y, w) of ``outputs`` agree with the numpy path and with ``evaluate``."""
    robot, frozen = model(name, variant)
    rigid_equivalent = RigidEquivalent(robot, frozen)
    q, qd = draw_state(data, robot)
    y, w = rigid_equivalent.outputs(q, qd)
    y_ref, w_ref = rigid_equivalent._outputs_numpy(q, qd)
    state = rigid_equivalent.evaluate(q, qd)
    qd_max = float(np.abs(qd).max(initial=0.0))
    assert_close("y", y, y_ref, float(np.abs(q).max()))
    assert_close("w", w, w_ref, qd_max)
    np.testing.assert_array_equal(y, state.y)
    np.testing.assert_array_equal(w, state.w)


def test_numpy_backend_uses_numpy_path() -> None:
    """A robot with the readable numpy backend is evaluated by the numpy path; it agrees with
    the compiled kernel on the numba robot to the model kernels' own agreement."""
    name = "three_link"
    robot = FlexibleSpaceRobot(load_config(name), backend="numpy")
    rigid_equivalent = RigidEquivalent(robot)
    assert not rigid_equivalent.compiled
    compiled = RigidEquivalent(_base_robot(name))
    rng = np.random.default_rng(3)
    q, qd = robot.zero_state()
    q = q + ANGLE_SPREAD_RAD * rng.standard_normal(robot.n_dof)
    q[robot.flex_slice] *= DEFLECTION_M
    qd = RATE * rng.standard_normal(robot.n_dof)
    a, b = rigid_equivalent.evaluate(q, qd), compiled.evaluate(q, qd)
    for field in ("y", "w", "Mt_jj", "bias", "p"):
        ref = getattr(b, field)
        np.testing.assert_allclose(getattr(a, field), ref, rtol=0,
                                   atol=1e-9 * np.abs(ref).max(), err_msg=field)


# --------------------------------------------------------------------------------------------
# Controllers: same torques on either path
# --------------------------------------------------------------------------------------------
def _controllers(robot: FlexibleSpaceRobot, frozen: tuple[int, ...], name: str):
    """The three controllers on smooth references about the start configuration."""
    control = load_config(name).control
    q0, _ = robot.zero_state()
    theta0 = q0[robot.joint_slice]
    hand0 = robot.end_effector(q0)[:2]

    def joint_reference(t: float):
        a = JOINT_SWING_RAD
        return (theta0 + a * np.sin(t), np.full_like(theta0, a * np.cos(t)),
                np.full_like(theta0, -a * np.sin(t)))

    def hand_reference(t: float):
        r = HAND_CIRCLE_M
        return (hand0 + r * np.array([np.sin(t), np.cos(t)]), r * np.array([np.cos(t), -np.sin(t)]),
                r * np.array([-np.sin(t), -np.cos(t)]))

    return {
        "computed_torque": ComputedTorqueController(robot, joint_reference, control.joint_kp_1_s2,
                                                    control.joint_kd_1_s, frozen=frozen),
        "capture": CaptureController(robot, hand_reference, *CAPTURE_GAINS, frozen=frozen),
        "stabilisation": StabilizationController(robot, theta0, *STABILISATION_GAINS, frozen=frozen),
    }


@pytest.mark.parametrize("variant", ("free", "payload", "frozen_base"))
@pytest.mark.parametrize("name", CONFIGS)
def test_controller_torques_match_numpy_path(name: str, variant: str) -> None:
    """ComputedTorqueController, CaptureController and StabilizationController: the torque with
    the compiled kernel equals the one with the numpy path to 1e-12 of its size, with no hand
    force, a force and a wrench."""
    robot, frozen = model(name, variant)
    compiled = _controllers(robot, frozen, name)
    reference = _controllers(robot, frozen, name)
    for controller in reference.values():
        controller.rigid_equivalent = NumpyRigidEquivalent(robot, frozen)
    rng = np.random.default_rng(11)
    q0, _ = robot.zero_state()
    for k in range(N_CONTROLLER_STATES):
        q = q0 + ANGLE_SPREAD_RAD * rng.standard_normal(robot.n_dof)
        q[robot.flex_slice] = DEFLECTION_M * rng.standard_normal(robot.n_dof - robot.flex_slice.start)
        qd = RATE * rng.standard_normal(robot.n_dof)
        t = 0.1 * k
        for f_ee in FORCES:
            for label, controller in compiled.items():
                tau = controller.torque(t, q, qd, f_ee)
                tau_ref = reference[label].torque(t, q, qd, f_ee)
                assert_close(f"{label} torque (state {k}, f_ee {f_ee})", tau, tau_ref, 0.0)


# --------------------------------------------------------------------------------------------
# Input checks kept on the public entry points
# --------------------------------------------------------------------------------------------
@pytest.mark.parametrize("bad, message", [(np.zeros(4), "must have shape"),
                                          (None, "NaN or infinity")], ids=["shape", "nan"])
def test_public_entry_points_check_their_inputs(bad, message: str) -> None:
    robot = _base_robot("three_link")
    q, qd = robot.zero_state()
    if bad is None:
        bad = q.copy()
        bad[robot.joint_slice.start] = np.nan
    rigid_equivalent = RigidEquivalent(robot)
    controllers = _controllers(robot, (), "three_link")
    calls = [lambda x: rigid_equivalent.evaluate(x, qd), lambda x: rigid_equivalent.evaluate(q, x),
             lambda x: rigid_equivalent.outputs(x, qd), lambda x: rigid_equivalent.outputs(q, x)]
    for controller in controllers.values():
        calls += [lambda x, c=controller: c.torque(0.0, x, qd),
                  lambda x, c=controller: c.torque(0.0, q, x)]
    for call in calls:
        with pytest.raises(ValueError, match=message):
            call(bad)


def test_as_vector_check() -> None:
    """A contiguous finite float vector is passed through; NaN, inf and wrong shapes are refused
    with the model's messages."""
    big = np.full(3, 1e200)
    assert as_vector(big, 3, "v") is big
    np.testing.assert_array_equal(as_vector([1, 2, 3], 3, "v"), [1.0, 2.0, 3.0])
    for value in (np.nan, np.inf, -np.inf):
        with pytest.raises(ValueError, match="v contains NaN or infinity"):
            as_vector([0.0, value, 1.0], 3, "v")
    with pytest.raises(ValueError, match=r"v must have shape \(3,\)"):
        as_vector(np.zeros(2), 3, "v")


def test_reference_and_torque_limit_checks() -> None:
    """A reference of the wrong shape is named; the limit clips exactly like np.clip."""
    def reference(t: float):
        return np.zeros(3), np.zeros(2), np.zeros(3)

    with pytest.raises(ValueError, match="joint reference velocity must have shape"):
        evaluate_reference(reference, 0.0, 3, "joint")
    with pytest.raises(ValueError, match="must return"):
        evaluate_reference(lambda t: (np.zeros(3),) * 2, 0.0, 3, "joint")
    limit = TorqueLimit([1.0, 2.0, 3.0], 3)
    tau = np.array([-5.0, 1.5, np.nan])
    np.testing.assert_array_equal(limit(tau), np.clip(tau, -limit.limit_Nm, limit.limit_Nm))
    assert limit.saturated
    limit(np.array([0.5, -1.0, 2.0]))
    assert not limit.saturated
