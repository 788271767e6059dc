"""The compiled kernel and the readable equations agree; the payload (a grasped target) is right.

The kernel reduces point sums to per-link mass moments and walks the chain once; the readable
model (``backend="numpy"``) builds a dense Jacobian for every mass point. They share no code
beyond the shape functions, so agreement to round-off (1e-12 of each quantity's scale; the
observed level is ~1e-16) checks the moment algebra, the bias-acceleration recursion and the
payload frame, with the geometric stiffening of the beams on (the shipped configs) and off.
"""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from flexcapture_env import FlexibleSpaceRobot, load_config

QUANTITIES_Q = ("mass_matrix", "end_effector", "end_effector_jacobian", "elastic_forces", "stiffness_matrix")
QUANTITIES_QQD = ("velocity_forces", "coriolis_matrix", "kinetic_energy_gradient", "momentum")
PAYLOAD = dict(mass_kg=5.0, inertia_kgm2=0.3, offset_m=(0.2, -0.1))


def random_state(robot, seed):
    rng = np.random.default_rng(seed)
    q, _ = robot.zero_state()
    q[:3] = rng.normal(size=3)
    q[robot.joint_slice] = rng.uniform(-np.pi, np.pi, robot.n_links)
    q[robot.flex_slice] = 5e-3 * rng.normal(size=q[robot.flex_slice].shape)
    return q, rng.normal(size=robot.n_dof)


def config(name, geometric_stiffening):
    return load_config(name, overrides={"robot": {"geometric_stiffening": geometric_stiffening}})


def pair(name, n_elements, payload, geometric_stiffening=True):
    cfg = config(name, geometric_stiffening)
    fast = FlexibleSpaceRobot(cfg, n_elements=n_elements)
    slow = FlexibleSpaceRobot(cfg, n_elements=n_elements, backend="numpy")
    if payload:
        fast, slow = fast.with_payload(**PAYLOAD), slow.with_payload(**PAYLOAD)
    return fast, slow


@pytest.mark.parametrize("geometric_stiffening", [True, False])
@pytest.mark.parametrize("payload", [False, True])
@pytest.mark.parametrize("name,n_elements", [("three_link", None), ("paper_2link", 3)])
def test_kernel_equals_readable_equations(name, n_elements, payload, geometric_stiffening):
    fast, slow = pair(name, n_elements, payload, geometric_stiffening)
    for seed in range(3):
        q, qd = random_state(fast, seed)
        for quantity in QUANTITIES_Q:
            a, b = getattr(fast, quantity)(q), getattr(slow, quantity)(q)
            assert np.max(np.abs(a - b)) <= 1e-12 * max(np.max(np.abs(b)), 1.0), quantity
        for quantity in QUANTITIES_QQD:
            a, b = getattr(fast, quantity)(q, qd), getattr(slow, quantity)(q, qd)
            assert np.max(np.abs(a - b)) <= 1e-12 * max(np.max(np.abs(b)), 1.0), quantity


@pytest.mark.parametrize("name,n_elements", [("three_link", None), ("paper_2link", 3)])
def test_geometric_stiffening_switch_changes_the_elastic_terms(name, n_elements):
    """At the random states of the agreement test the switch changes both evaluators' elastic terms
    by >= 2e-3 of their scale (observed), far above the agreement tolerance of 1e-12: agreement with
    stiffening off checks each evaluator's off branch, not the on branch twice."""
    for backend in ("numba", "numpy"):
        on, off = (FlexibleSpaceRobot(config(name, g), n_elements=n_elements, backend=backend) for g in (True, False))
        q, _ = random_state(on, 0)
        for quantity in ("elastic_forces", "stiffness_matrix"):
            a, b = getattr(on, quantity)(q), getattr(off, quantity)(q)
            assert np.max(np.abs(a - b)) > 1e-6 * np.max(np.abs(b)), (backend, quantity)


def test_payload_at_the_tip_equals_a_heavier_tip_body():
    """A payload with zero offset is the same as adding its mass and inertia to the last tip body."""
    cfg = load_config("three_link")
    last = cfg.robot.links[-1]
    heavier_links = cfg.robot.links[:-1] + (
        dataclasses.replace(last, tip_mass_kg=last.tip_mass_kg + 5.0, tip_inertia_kgm2=last.tip_inertia_kgm2 + 0.3),
    )
    heavier = FlexibleSpaceRobot(dataclasses.replace(cfg.robot, links=heavier_links))
    held = FlexibleSpaceRobot(cfg).with_payload(5.0, 0.3, (0.0, 0.0))
    q, qd = random_state(held, 7)
    np.testing.assert_allclose(held.mass_matrix(q), heavier.mass_matrix(q), rtol=0, atol=1e-12)
    np.testing.assert_allclose(held.velocity_forces(q, qd), heavier.velocity_forces(q, qd), rtol=0, atol=1e-12)
    np.testing.assert_allclose(held.momentum(q, qd), heavier.momentum(q, qd), rtol=0, atol=1e-12)


def test_payload_velocity_forces_are_lagrangian():
    """c from the payload robot equals sum_jk (dM_ij/dq_k - 1/2 dM_jk/dq_i) qd_j qd_k (central FD, h=1e-6:
    truncation ~1e-12 relative, round-off ~1e-10 of |M|/h)."""
    robot = FlexibleSpaceRobot(load_config("three_link")).with_payload(**PAYLOAD)
    q, qd = random_state(robot, 3)
    n, h = robot.n_dof, 1e-6
    dM = np.stack([(robot.mass_matrix(q + h * e) - robot.mass_matrix(q - h * e)) / (2 * h) for e in np.eye(n)], axis=2)
    c_lagrange = np.einsum("ijk,j,k->i", dM, qd, qd) - 0.5 * np.einsum("jki,j,k->i", dM, qd, qd)
    c = robot.velocity_forces(q, qd)
    assert np.max(np.abs(c - c_lagrange)) <= 1e-6 * np.max(np.abs(c))
