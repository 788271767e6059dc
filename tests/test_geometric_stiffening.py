"""Centrifugal stiffening of a spinning link against the published rotating-beam values.

A slender link clamped at a hub of zero radius spins at a constant rate Omega (base fixed,
joint prescribed). In the rotating frame the flexible coordinates have a steady stretched
equilibrium; the in-plane bending frequency about it is omega_in^2 = omega_out^2 - Omega^2,
omega_out from the rotating-beam table of REFERENCES.md (Omega = gamma sqrt(EI/(rho A L^4))).
The test linearises the model's own equations about that equilibrium (finite-difference state
Jacobian of the flexible accelerations), so it checks the element-wise Green strain, the
kinematics and the inertia coupling together, and shows:

* convergence without membrane locking as elements are added (monotone, < 1 % at 8 elements);
* the linear floating-frame model (geometric stiffening off) goes wrong: at gamma = 5 it
  predicts a buckled (unstable) in-plane mode where the real beam vibrates at 4.07 units.
"""
from __future__ import annotations

import numpy as np
import pytest
from reference_solutions import rotating_beam_in_plane_first

from flexcapture_env import FlexibleSpaceRobot, load_config

LENGTH_M = 1.0
DIAMETER_M = 0.01  # slender steel rod: EA L^2 / EI = 1.6e5, close to inextensible
STEEL = {"youngs_modulus_Pa": 210e9, "density_kg_m3": 7850.0}


def spinning_link(n_elements: int, stiffening: bool = True) -> FlexibleSpaceRobot:
    area = np.pi * DIAMETER_M**2 / 4
    cfg = {
        "name": "spinning_link",
        "robot": {
            "base": {"mass_kg": 1000.0, "inertia_kgm2": 1000.0, "size_m": [1, 1, 1], "joint1_mount_m": [0.0, 0.0]},
            "links": [{
                "length_m": LENGTH_M, "mass_per_length_kg_m": STEEL["density_kg_m3"] * area,
                "youngs_modulus_Pa": STEEL["youngs_modulus_Pa"],
                "cross_section": {"shape": "solid_circle", "diameter_m": DIAMETER_M},
                "tip_mass_kg": 0.0, "tip_inertia_kgm2": 0.0, "n_elements": n_elements,
            }],
            "geometric_stiffening": stiffening,
            "stiffness_damping_s": 0.0,
            "initial_joint_angles_rad": [0.0],
        },
    }
    return FlexibleSpaceRobot(load_config(cfg))


def flex_accelerations(robot, qf, qdf, omega):
    """q_f_ddot with the base fixed and the joint spinning at omega (theta_ddot = 0)."""
    q = np.zeros(robot.n_dof)
    qd = np.zeros(robot.n_dof)
    f = robot.flex_slice
    q[f], qd[f] = qf, qdf
    qd[robot.joint_slice] = omega
    M = robot.mass_matrix(q)
    rhs = -(robot.velocity_forces(q, qd) + robot.elastic_forces(q))
    return np.linalg.solve(M[f, f], rhs[f])


def in_plane_first_frequency(robot, omega):
    """First in-plane bending frequency [rad/s] about the spinning equilibrium (nan if unstable)."""
    nf = robot.n_dof - 3 - robot.n_links
    qf = np.zeros(nf)
    for _ in range(30):  # steady equilibrium in the rotating frame: q_f_ddot(qf, 0) = 0
        a0 = flex_accelerations(robot, qf, np.zeros(nf), omega)
        J = np.column_stack([
            (flex_accelerations(robot, qf + e, np.zeros(nf), omega) - a0) / 1e-9 for e in 1e-9 * np.eye(nf)
        ])
        step = np.linalg.solve(J, -a0)
        qf += step
        if np.max(np.abs(step)) < 1e-15:
            break
    eps = 1e-8
    Aq = np.column_stack([(flex_accelerations(robot, qf + e, np.zeros(nf), omega)
                           - flex_accelerations(robot, qf - e, np.zeros(nf), omega)) / (2 * eps)
                          for e in eps * np.eye(nf)])
    Av = np.column_stack([(flex_accelerations(robot, qf, e, omega) - flex_accelerations(robot, qf, -e, omega))
                          / (2 * eps) for e in eps * np.eye(nf)])
    A = np.block([[np.zeros((nf, nf)), np.eye(nf)], [Aq, Av]])
    lam = np.linalg.eigvals(A)
    if np.max(lam.real) > 1e-6 * np.max(np.abs(lam)):
        return np.nan  # a real positive eigenvalue: buckled in the rotating frame
    freqs = np.sort(np.abs(lam.imag[lam.imag > 0]))
    return freqs[0]


def frequency_unit(robot):
    p = robot.link_properties(0)
    return np.sqrt(p["EI_Nm2"] / (p["mass_per_length_kg_m"] * LENGTH_M**4))


@pytest.mark.parametrize("gamma", [1.0, 2.0, 5.0, 10.0])
def test_spinning_link_in_plane_frequency_converges(gamma):
    """Relative error vs the table decreases with elements and is < 1 % at 8 elements.

    1 %: the table values carry 5 digits, and a finite axial stiffness (EA L^2/EI = 1.6e5)
    shifts the inextensible-beam values by ~1e-4; the FE error at 8 cubic elements is ~1e-4.
    """
    expected = rotating_beam_in_plane_first(gamma)
    errors = []
    for n_el in (1, 2, 4, 8):
        robot = spinning_link(n_el)
        unit = frequency_unit(robot)
        got = in_plane_first_frequency(robot, gamma * unit) / unit
        errors.append(abs(got - expected) / expected)
    assert errors[-1] < 1e-2, errors
    assert all(b <= a * 1.01 for a, b in zip(errors, errors[1:])), f"not converging: {errors}"


def test_linear_floating_frame_goes_wrong_when_spinning_fast():
    """Without geometric stiffening the gamma = 5 link buckles; with it, it vibrates at 4.07."""
    gamma = 5.0
    stiff = spinning_link(8, stiffening=True)
    unit = frequency_unit(stiff)
    assert in_plane_first_frequency(stiff, gamma * unit) / unit == pytest.approx(
        rotating_beam_in_plane_first(gamma), rel=1e-2)
    assert np.isnan(in_plane_first_frequency(spinning_link(8, stiffening=False), gamma * unit))
