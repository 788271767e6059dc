"""Momentum-based kinematics (``flexcapture_env.model.momentum``): eq. 5-6, the generalized
Jacobian, the reaction null space and reactionless joint rates.

Truths used: the model's own momentum (``robot.momentum``, eq. 3-4) for the algebra; simulated
free-floating motions (``simulate`` with prescribed joints) for acceptance 1; the rigid closed form
of shared/REFERENCES.md ("Free-floating robots") for one link.
"""
from __future__ import annotations

import functools

import numpy as np
import pytest

from flexcapture_env import FlexibleSpaceRobot, load_config, simulate
from flexcapture_env.model.momentum import (
    NotRedundantError,
    base_velocity,
    base_velocity_map,
    free_floating_maps,
    generalized_jacobian,
    reaction_null_space,
    reactionless_joint_velocity,
)

CONFIGS = ("three_link", "paper_2link")


@functools.cache
def robot_for(name: str) -> FlexibleSpaceRobot:
    return FlexibleSpaceRobot(load_config(name))


def random_state(robot: FlexibleSpaceRobot, seed: int, flex_scale: float = 1e-3):
    """A configuration with deformed links and random joint / flexible rates."""
    rng = np.random.default_rng(seed)
    q, _ = robot.zero_state()
    q[robot.base_slice] = rng.normal(0.0, [0.3, 0.3, 0.5])
    q[robot.joint_slice] += rng.normal(0.0, 0.3, robot.n_joints)
    n_f = robot.flex_slice.stop - robot.flex_slice.start
    q[robot.flex_slice] = rng.normal(0.0, flex_scale, n_f)
    return q, rng.normal(0.0, 0.5, robot.n_joints), rng.normal(0.0, 0.05, n_f)


def assemble(robot, qd_base, qd_joint, qd_flex):
    qd = np.zeros(robot.n_dof)
    qd[robot.base_slice], qd[robot.joint_slice], qd[robot.flex_slice] = qd_base, qd_joint, qd_flex
    return qd


# ============================================================================================
# eq. 5-6 and the generalized Jacobian, algebraically
# ============================================================================================
@pytest.mark.parametrize("name", CONFIGS)
@pytest.mark.parametrize("seed", range(4))
def test_base_velocity_gives_zero_momentum(name, seed):
    robot = robot_for(name)
    q, qd_j, qd_f = random_state(robot, seed)
    qd = assemble(robot, base_velocity(robot, q, qd_j, qd_f), qd_j, qd_f)
    scale = np.abs(robot.mass_matrix(q)).max() * np.abs(qd).max()
    np.testing.assert_allclose(robot.momentum(q, qd), 0.0, atol=1e-13 * scale)
    # the map form agrees, and a rigid call (no flexible rates) is the q_f_dot = 0 case
    B_j, B_f = base_velocity_map(robot, q)
    np.testing.assert_allclose(B_j @ qd_j + B_f @ qd_f, qd[robot.base_slice], rtol=0, atol=1e-14 * np.abs(qd).max())
    np.testing.assert_allclose(base_velocity(robot, q, qd_j), B_j @ qd_j, rtol=0, atol=1e-15)


@pytest.mark.parametrize("name", CONFIGS)
def test_base_velocity_with_given_momentum(name):
    robot = robot_for(name)
    q, qd_j, qd_f = random_state(robot, 7)
    h = np.array([0.3, -0.2, 0.15])
    qd = assemble(robot, base_velocity(robot, q, qd_j, qd_f, momentum=h), qd_j, qd_f)
    np.testing.assert_allclose(robot.momentum(q, qd), h, rtol=0, atol=1e-12)


@pytest.mark.parametrize("name", CONFIGS)
@pytest.mark.parametrize("seed", range(3))
def test_generalized_jacobian_is_eq6_substituted(name, seed):
    robot = robot_for(name)
    q, qd_j, qd_f = random_state(robot, seed)
    qd = assemble(robot, base_velocity(robot, q, qd_j, qd_f), qd_j, qd_f)
    J_star, J_star_f = generalized_jacobian(robot, q, include_flex=True)
    assert J_star.shape == (3, robot.n_joints) and J_star_f.shape == (3, qd_f.size)
    v = robot.end_effector_jacobian(q) @ qd
    np.testing.assert_allclose(J_star @ qd_j + J_star_f @ qd_f, v, rtol=0, atol=1e-13 * np.abs(v).max())
    np.testing.assert_array_equal(generalized_jacobian(robot, q, rows=2), J_star[:2])
    maps = free_floating_maps(robot, q)
    np.testing.assert_array_equal(maps.J_star, J_star)


def test_bad_inputs_raise_value_errors():
    robot = robot_for("three_link")
    q, qd_j, qd_f = random_state(robot, 0)
    with pytest.raises(ValueError, match="qd_joint"):
        base_velocity(robot, q, qd_j[:2])
    with pytest.raises(ValueError, match="qd_flex"):
        base_velocity(robot, q, qd_j, qd_f[:-1])
    with pytest.raises(ValueError, match="q must have shape"):
        generalized_jacobian(robot, q[:-1])
    with pytest.raises(ValueError, match="rows"):
        generalized_jacobian(robot, q, rows=1)
    with pytest.raises(ValueError, match="xdot_ee"):
        reactionless_joint_velocity(robot, q, [0.1, 0.0, 0.0])
    with pytest.raises(ValueError, match="NaN"):
        base_velocity(robot, q, [np.nan, 0.0, 0.0])


# ============================================================================================
# Acceptance 1: the generalized Jacobian against simulated free-floating motion
# ============================================================================================
def smooth_joint_motion(robot: FlexibleSpaceRobot, q0: np.ndarray):
    """theta_k(t) = theta_k(0) + a_k (1 - cos w_k t)^2 / 4: starts at rest with zero acceleration
    (a jump in the prescribed acceleration would ring the kHz axial modes, which the 1e-4 s
    midpoint samples do not resolve, and spoil finite differences of the positions)."""
    amp, w = np.array([0.3, -0.4, 0.5]), np.array([2.0, 3.0, 2.5])

    def joint(k: int):
        a, om, th0 = amp[k], w[k], q0[robot.joint_slice.start + k]

        def f(t):
            c, s = np.cos(om * t), np.sin(om * t)
            return th0 + a * (1 - c) ** 2 / 4, a * om * (1 - c) * s / 2, a * om**2 * (s**2 + (1 - c) * c) / 2

        return f

    return {robot.joint_slice.start + k: joint(k) for k in range(robot.n_joints)}


@pytest.mark.parametrize("name", CONFIGS)
@pytest.mark.parametrize("flexible", [False, True], ids=["rigid", "flexible"])
def test_generalized_jacobian_against_simulated_free_floating_motion(name, flexible):
    """Zero momentum start, joints prescribed, base (and links if flexible) free. The hand velocity
    J* theta_dot (+ J*_f q_f_dot) must match (a) central differences of the simulated hand positions
    and (b) J_ee qd of the simulated state, both to 1e-6 of the peak hand speed."""
    robot = robot_for(name)
    q0, qd0 = robot.zero_state()
    dt, t_final = 1e-4, 0.6
    fixed = None if flexible else list(range(robot.flex_slice.start, robot.n_dof))
    res = simulate(robot, q0, qd0, t_final, dt, fixed=fixed, prescribed=smooth_joint_motion(robot, q0))
    hand = np.array([robot.end_effector(q)[:2] for q in res.q])
    fd = (hand[2:] - hand[:-2]) / (2 * dt)
    err_fd, err_state, speed = [], [], []
    for k in range(1, len(res.t) - 1, 20):
        q, qd = res.q[k], res.qd[k]
        if flexible:
            J_star, J_star_f = generalized_jacobian(robot, q, include_flex=True, rows=2)
            v = J_star @ qd[robot.joint_slice] + J_star_f @ qd[robot.flex_slice]
        else:
            v = generalized_jacobian(robot, q, rows=2) @ qd[robot.joint_slice]
        err_fd.append(np.linalg.norm(v - fd[k - 1]))
        err_state.append(np.linalg.norm(v - robot.end_effector_jacobian(q)[:2] @ qd))
        speed.append(np.linalg.norm(v))
    peak = max(speed)
    assert peak > 0.05, "the motion must actually move the hand"
    rel_fd, rel_state = max(err_fd) / peak, max(err_state) / peak
    print(f"\n{name} {'flexible' if flexible else 'rigid'}: peak hand speed {peak:.3f} m/s, "
          f"GJ vs finite differences {rel_fd:.2e}, GJ vs J_ee qd {rel_state:.2e} (relative to peak)")
    assert rel_fd < 1e-6
    assert rel_state < 1e-6
    if flexible:
        assert np.abs(res.q[:, robot.flex_slice]).max() > 1e-6, "the links must actually deform"


# ============================================================================================
# Reaction null space
# ============================================================================================
@pytest.mark.parametrize("name", CONFIGS)
@pytest.mark.parametrize("seed", range(4))
def test_reaction_null_space_leaves_attitude_undisturbed(name, seed):
    robot = robot_for(name)
    q, _, qd_f = random_state(robot, seed)
    rns = reaction_null_space(robot, q)
    assert rns.basis.shape == (robot.n_joints, robot.n_joints - 1)
    np.testing.assert_allclose(rns.basis.T @ rns.basis, np.eye(robot.n_joints - 1), atol=1e-14)
    for column in rns.basis.T:
        assert abs(base_velocity(robot, q, column)[2]) < 1e-12
        assert abs(rns.base_rotation_rate(column)) < 1e-12
    # flexible rates disturb the attitude through a_f, and the null space does nothing about it
    theta0_dot = base_velocity(robot, q, rns.basis[:, 0], qd_f)[2]
    assert abs(theta0_dot - rns.attitude_flex_row @ qd_f) < 1e-12
    assert abs(rns.base_rotation_rate(rns.basis[:, 0], qd_f) - theta0_dot) < 1e-12


def test_attitude_coupling_matches_rigid_closed_form_for_one_link():
    """REFERENCES.md: a base (m0, I0) and one rigid link with the joint at the base centre of mass:
    theta0_dot = -(I1 + mu l1^2) / (I0 + I1 + mu l1^2) q_dot, mu = m0 m1 / (m0 + m1)."""
    d = load_config("three_link").to_dict()
    d["robot"]["links"] = d["robot"]["links"][:1]
    d["robot"]["initial_joint_angles_rad"] = [0.7]
    d["robot"]["base"]["joint1_mount_m"] = [0.0, 0.0]
    robot = FlexibleSpaceRobot(load_config(d))
    link = robot.link_properties(0)
    L, rho, m_tip, J_tip = link["length_m"], link["mass_per_length_kg_m"], link["tip_mass_kg"], link["tip_inertia_kgm2"]
    m0, I0 = robot.params.base_mass_kg, robot.params.base_inertia_kgm2
    m1 = rho * L + m_tip
    l1 = (rho * L**2 / 2 + m_tip * L) / m1
    I1 = rho * L**3 / 3 + m_tip * L**2 + J_tip - m1 * l1**2
    mu = m0 * m1 / (m0 + m1)
    expected = -(I1 + mu * l1**2) / (I0 + I1 + mu * l1**2)
    q, _ = robot.zero_state()
    q[:3] = [0.2, -0.1, 0.4]
    rns = reaction_null_space(robot, q)
    assert rns.basis.shape == (1, 0)
    assert abs(rns.attitude_joint_row[0] - expected) < 1e-12
    assert abs(base_velocity(robot, q, [1.0])[2] - expected) < 1e-12


# ============================================================================================
# Reactionless end-effector motion
# ============================================================================================
@pytest.mark.parametrize("seed", range(3))
def test_reactionless_joint_velocity_three_link(seed):
    robot = robot_for("three_link")
    q, _, qd_f = random_state(robot, seed)
    v = np.array([0.05, -0.03])
    qd_j = reactionless_joint_velocity(robot, q, v)
    J_star = generalized_jacobian(robot, q, rows=2)
    np.testing.assert_allclose(J_star @ qd_j, v, rtol=0, atol=1e-14)
    assert abs(base_velocity(robot, q, qd_j)[2]) < 1e-14
    # rigid solution lies in the reaction null space
    rns = reaction_null_space(robot, q)
    np.testing.assert_allclose(rns.basis @ (rns.basis.T @ qd_j), qd_j, atol=1e-14)
    # with flexible rates: both the hand velocity and the base attitude rate are compensated
    qd_j = reactionless_joint_velocity(robot, q, v, qd_flex=qd_f)
    qd = assemble(robot, base_velocity(robot, q, qd_j, qd_f), qd_j, qd_f)
    np.testing.assert_allclose(robot.end_effector_jacobian(q)[:2] @ qd, v, rtol=0, atol=1e-13)
    assert abs(qd[2]) < 1e-14


def test_reactionless_joint_velocity_impossible_for_two_joints():
    robot = robot_for("paper_2link")
    q, _, _ = random_state(robot, 1)
    v = np.array([0.02, 0.01])
    with pytest.raises(NotRedundantError, match="allow_base_rotation"):
        reactionless_joint_velocity(robot, q, v)
    qd_j = reactionless_joint_velocity(robot, q, v, allow_base_rotation=True)
    np.testing.assert_allclose(generalized_jacobian(robot, q, rows=2) @ qd_j, v, rtol=0, atol=1e-14)
    assert abs(base_velocity(robot, q, qd_j)[2]) > 1e-3, "the base turns (paper Fig. 2)"


def test_reactionless_singular_configuration_raises():
    robot = robot_for("three_link")
    q, _ = robot.zero_state()
    q[robot.joint_slice] = 0.0  # arm stretched: position rows of J* drop rank
    with pytest.raises(ValueError, match="singular"):
        reactionless_joint_velocity(robot, q, [0.1, 0.0])
