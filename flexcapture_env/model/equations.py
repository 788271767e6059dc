"""The equations of motion (paper eq. 2-4), written to be read; numpy, no speed tricks.

The compiled kernel ``_kernel.py`` evaluates the same quantities fast; tests check
the two agree to round-off.

Kinematics of the chain
-----------------------
Link i has a floating frame with origin o_i at joint i and angle

    phi_i = theta0 + sum_{j <= i} theta_j + sum_{j < i} psi_tip_j ,

i.e. joint i+1 sits on the deformed tip of link i and turns with its tip slope.
A material point at arc length s on link i is at

    r(s) = o_i + R(phi_i) [s + u(s), v(s)]^T ,   o_{i+1} = r_i(L_i),   o_0 = r_0 + R(theta0) a_mount.

Every coordinate moves a point in one of three ways, which gives each column of the
point Jacobian J = dr/dq and of its rate dJ/dt (E = [[0, -1], [1, 0]] is the planar cross
product z x):

* translation (x0, y0, and the tip u, v of every link upstream): column d, a world
  direction, d = R(phi_j) e_k for a tip coordinate of link j, rate phi_j_dot E d;
* rotation about a pivot p (theta0 about the base centre of mass, theta_j about o_j,
  psi_tip_j about o_{j+1}): column E (r - p), rate E (r_dot - p_dot);
* deformation of the point's own link: column R(phi_i) N(s)[:, k], rate phi_i_dot E R N.

Dynamics
--------
The kinetic energy is a sum over mass points: the base (m0 at r0, inertia I0 turning at
theta0_dot), each link's distributed mass rho A at the 4 Gauss points of every element
(exact: the integrand is a degree-6 polynomial), the lumped tip masses m_i at o_{i+1}, and
the tip rotary inertias J_i turning at phi_i_dot + psi_tip_i_dot, and a payload held by the
hand (a grasped target: a rigid point mass at an offset in the last tip body's frame, with its
inertia). With r_dot_k = J_k q_dot,

    M = sum_k m_k J_k^T J_k + sum_b I_b g_b g_b^T                        (mass matrix)
    c = sum_k m_k J_k^T (dJ_k/dt) q_dot = C q_dot,  C = sum_k m_k J_k^T dJ_k/dt
    dT/dq = sum_k m_k (dJ_k/dt)^T r_dot_k

(g_b is the constant 0/1 row that sums the angle coordinates turning body b, so rotary
inertias add nothing to c). Each joint motor adds its armature B_i (rotor inertia times gear
ratio squared) as T_i = 1/2 B_i theta_i_dot^2 (the usual reflected-inertia model, MuJoCo's
``armature``): the rotor's spin relative to its stator is kept, its tiny absolute spin with
the link is neglected, so it enters M on the joint diagonal only and, being invariant under
the base symmetries, leaves the momentum first integrals - the bodies' p and L_z - intact.
dM/dt - 2C = sum m (dJ^T J - J^T dJ) is skew-symmetric, and Lagrange's equations, paper
eq. 2, read

    M(q) q_ddot + c(q, q_dot) + dV/dq + D q_dot = Q = [F_base; tau; 0] + J_ee^T F_h,

where V is the strain energy (``beam.py``) and D = beta K_0 is stiffness-proportional
structural damping on the flexible coordinates.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from flexcapture_env.model import beam
from flexcapture_env.model.parameters import BASE_THETA, N_BASE, NODE_DOF, RobotParameters

#: Planar cross product with the z axis: E @ a = z x a.
E = np.array([[0.0, -1.0], [1.0, 0.0]])


def rotation(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s], [s, c]])


@dataclass
class FrameMotion:
    """How a link's floating frame moves: the coordinates that carry it rigidly."""

    origin: np.ndarray
    origin_rate: np.ndarray
    angle: float
    angle_rate: float
    translations: list = field(default_factory=list)  # (index, direction, direction_rate)
    rotations: list = field(default_factory=list)  # (index, pivot, pivot_rate)


def _element_nodal_indices(par: RobotParameters, link: int, element: int) -> list[int | None]:
    """Indices in q of the element's six nodal coordinates (None: clamped root)."""
    start = par.flex_offset[link]
    first = ([None, None, None] if element == 0
             else list(range(start + NODE_DOF * (element - 1), start + NODE_DOF * element)))
    second = list(range(start + NODE_DOF * element, start + NODE_DOF * (element + 1)))
    return first + second


def _rigid_columns(par, frame: FrameMotion, r: np.ndarray, r_dot: np.ndarray):
    """J and dJ/dt (2, n_dof) of a point at r moving at r_dot, from the coordinates that carry its
    frame: translations (column d, rate d_dot) and rotations (column E (r - p), rate E (r_dot - p_dot))."""
    J = np.zeros((2, par.n_dof))
    J_dot = np.zeros((2, par.n_dof))
    for index, direction, direction_rate in frame.translations:
        J[:, index] += direction
        J_dot[:, index] += direction_rate
    for index, pivot, pivot_rate in frame.rotations:
        J[:, index] += E @ (r - pivot)
        J_dot[:, index] += E @ (r_dot - pivot_rate)
    return J, J_dot


def _point(par, frame: FrameMotion, link: int, s: float, q: np.ndarray, qd: np.ndarray):
    """Position, velocity, Jacobian and Jacobian rate (2, n_dof) of the point at arc length s."""
    n_el = int(par.n_elements[link])
    l = par.length_m[link] / n_el
    element = min(int(s / l), n_el - 1)
    xi = s / l - element
    idx = _element_nodal_indices(par, link, element)
    N = beam.shape_functions(xi, l)
    d = np.array([q[i] if i is not None else 0.0 for i in idx])
    dd = np.array([qd[i] if i is not None else 0.0 for i in idx])
    R = rotation(frame.angle)
    local = np.array([s, 0.0]) + N @ d
    r = frame.origin + R @ local
    r_dot = frame.origin_rate + frame.angle_rate * (E @ R @ local) + R @ (N @ dd)
    J, J_dot = _rigid_columns(par, frame, r, r_dot)
    for k, index in enumerate(idx):
        if index is not None:
            J[:, index] += R @ N[:, k]
            J_dot[:, index] += frame.angle_rate * (E @ R @ N[:, k])
    return r, r_dot, J, J_dot


def link_frames(par: RobotParameters, q: np.ndarray, qd: np.ndarray) -> list[FrameMotion]:
    """Floating frames of all links, from the base outwards."""
    theta0, theta0_rate = q[BASE_THETA], qd[BASE_THETA]
    r0, r0_rate = q[:2].copy(), qd[:2].copy()
    mount = rotation(theta0) @ par.joint1_mount_m
    frame = FrameMotion(
        origin=r0 + mount,
        origin_rate=r0_rate + theta0_rate * (E @ mount),
        angle=theta0 + q[N_BASE],
        angle_rate=theta0_rate + qd[N_BASE],
        translations=[(0, np.array([1.0, 0.0]), np.zeros(2)), (1, np.array([0.0, 1.0]), np.zeros(2))],
        rotations=[(BASE_THETA, r0, r0_rate), (N_BASE, r0 + mount, r0_rate + theta0_rate * (E @ mount))],
    )
    frames = [frame]
    for link in range(par.n_links - 1):
        tip = par.tip_node_index(link)
        o_next, o_next_rate, _, _ = _point(par, frame, link, par.length_m[link], q, qd)
        R = rotation(frame.angle)
        tip_translations = [
            (tip + k, R[:, k].copy(), frame.angle_rate * (E @ R[:, k])) for k in (0, 1)
        ]
        joint = par.joint_index(link + 1)
        frame = FrameMotion(
            origin=o_next,
            origin_rate=o_next_rate,
            angle=frame.angle + q[tip + 2] + q[joint],
            angle_rate=frame.angle_rate + qd[tip + 2] + qd[joint],
            translations=frame.translations + tip_translations,
            rotations=frame.rotations + [(tip + 2, o_next, o_next_rate), (joint, o_next, o_next_rate)],
        )
        frames.append(frame)
    return frames


def _angle_row(par: RobotParameters, link: int) -> np.ndarray:
    """g with g @ q_dot = angular rate of the tip body of ``link`` (phi + psi_tip)."""
    g = np.zeros(par.n_dof)
    g[BASE_THETA] = 1.0
    for j in range(link + 1):
        g[par.joint_index(j)] = 1.0
        g[par.tip_node_index(j) + 2] = 1.0
    return g


def tip_body_frame(par: RobotParameters, frame: FrameMotion, link: int, q, qd) -> FrameMotion:
    """Frame of the body at the tip of ``link``: origin the deformed tip, angle phi + psi_tip."""
    tip = par.tip_node_index(link)
    o, o_rate, _, _ = _point(par, frame, link, par.length_m[link], q, qd)
    R = rotation(frame.angle)
    return FrameMotion(
        origin=o,
        origin_rate=o_rate,
        angle=frame.angle + q[tip + 2],
        angle_rate=frame.angle_rate + qd[tip + 2],
        translations=frame.translations
        + [(tip + k, R[:, k].copy(), frame.angle_rate * (E @ R[:, k])) for k in (0, 1)],
        rotations=frame.rotations + [(tip + 2, o, o_rate)],
    )


def _rigid_point(par, frame: FrameMotion, offset):
    """Position, velocity, J, J_dot of a point fixed at ``offset`` in a rigid frame."""
    w = rotation(frame.angle) @ np.asarray(offset, dtype=float)
    r = frame.origin + w
    r_dot = frame.origin_rate + frame.angle_rate * (E @ w)
    J, J_dot = _rigid_columns(par, frame, r, r_dot)
    return r, r_dot, J, J_dot


def mass_points(par: RobotParameters, q: np.ndarray, qd: np.ndarray):
    """Yield (mass [kg], r, r_dot, J, J_dot) for every translational mass point."""
    base_J = np.zeros((2, par.n_dof))
    base_J[0, 0] = base_J[1, 1] = 1.0
    yield par.base_mass_kg, q[:2], qd[:2], base_J, np.zeros_like(base_J)
    frames = link_frames(par, q, qd)
    for link, frame in enumerate(frames):
        n_el = int(par.n_elements[link])
        l = par.length_m[link] / n_el
        for element in range(n_el):
            for xi, w in zip(beam.GAUSS_XI, beam.GAUSS_W):
                yield (par.mass_per_length_kg_m[link] * l * w, *_point(par, frame, link, (element + xi) * l, q, qd))
        yield (par.tip_mass_kg[link], *_point(par, frame, link, par.length_m[link], q, qd))
    if par.payload_mass_kg:
        hand = tip_body_frame(par, frames[-1], par.n_links - 1, q, qd)
        yield (par.payload_mass_kg, *_rigid_point(par, hand, par.payload_offset_m))


def rotary_inertias(par: RobotParameters):
    """Yield (inertia [kg m^2], g) for the base and the tip bodies."""
    g0 = np.zeros(par.n_dof)
    g0[BASE_THETA] = 1.0
    yield par.base_inertia_kgm2, g0
    for link in range(par.n_links):
        yield par.tip_inertia_kgm2[link], _angle_row(par, link)
    if par.payload_inertia_kgm2:
        yield par.payload_inertia_kgm2, _angle_row(par, par.n_links - 1)


def mass_matrix(par, q):
    M = np.zeros((par.n_dof, par.n_dof))
    for m, _, _, J, _ in mass_points(par, q, np.zeros_like(q)):
        M += m * J.T @ J
    for inertia, g in rotary_inertias(par):
        M += inertia * np.outer(g, g)
    for link in range(par.n_links):
        M[par.joint_index(link), par.joint_index(link)] += par.joint_armature_kgm2[link]
    return M


def coriolis_matrix(par, q, qd):
    C = np.zeros((par.n_dof, par.n_dof))
    for m, _, _, J, J_dot in mass_points(par, q, qd):
        C += m * J.T @ J_dot
    return C


def velocity_forces(par, q, qd):
    """c(q, q_dot) = C q_dot: Coriolis and centrifugal generalized forces [N, N m]."""
    return coriolis_matrix(par, q, qd) @ qd


def kinetic_energy_gradient(par, q, qd):
    """dT/dq at fixed q_dot."""
    grad = np.zeros(par.n_dof)
    for m, _, r_dot, _, J_dot in mass_points(par, q, qd):
        grad += m * J_dot.T @ r_dot
    return grad


def momentum(par, q, qd):
    """(p_x [kg m/s], p_y, L_z [kg m^2/s] about the inertial origin), paper eq. 3-4."""
    p = np.zeros(2)
    L = 0.0
    for m, r, r_dot, _, _ in mass_points(par, q, qd):
        p += m * r_dot
        L += m * (r[0] * r_dot[1] - r[1] * r_dot[0])
    for inertia, g in rotary_inertias(par):
        L += inertia * g @ qd
    return np.array([p[0], p[1], L])


def _elements(par):
    """Yield (link, element, nodal indices, l, EA, EI)."""
    for link in range(par.n_links):
        n_el = int(par.n_elements[link])
        for element in range(n_el):
            yield (link, element, _element_nodal_indices(par, link, element), par.length_m[link] / n_el,
                   par.EA_N[link], par.EI_Nm2[link])


def _nodal(q, idx):
    return np.array([q[i] if i is not None else 0.0 for i in idx])


def strain_energy(par, q):
    return sum(
        beam.element_strain_energy(_nodal(q, idx), l, EA, EI, par.geometric_stiffening)
        for _, _, idx, l, EA, EI in _elements(par)
    )


def elastic_forces(par, q):
    f = np.zeros(par.n_dof)
    for _, _, idx, l, EA, EI in _elements(par):
        fe = beam.element_elastic_force(_nodal(q, idx), l, EA, EI, par.geometric_stiffening)
        for k, i in enumerate(idx):
            if i is not None:
                f[i] += fe[k]
    return f


def stiffness_matrix(par, q, geometric_stiffening=None):
    gs = par.geometric_stiffening if geometric_stiffening is None else geometric_stiffening
    K = np.zeros((par.n_dof, par.n_dof))
    for _, _, idx, l, EA, EI in _elements(par):
        Ke = beam.element_tangent_stiffness(_nodal(q, idx), l, EA, EI, gs)
        for a, i in enumerate(idx):
            for b, j in enumerate(idx):
                if i is not None and j is not None:
                    K[i, j] += Ke[a, b]
    return K


def damping_forces(par, qd):
    """D q_dot with D = beta K_0 (K_0: stiffness of the undeformed, unloaded links)."""
    if par.stiffness_damping_s == 0.0:
        return np.zeros(par.n_dof)
    return par.stiffness_damping_s * (stiffness_matrix(par, np.zeros(par.n_dof), geometric_stiffening=False) @ qd)


def end_effector(par, q, qd=None):
    """End-effector pose (x, y, angle), its Jacobian (3, n_dof) and, with qd, its rate dJ/dt."""
    qd = np.zeros_like(q) if qd is None else qd
    frame = link_frames(par, q, qd)[-1]
    last = par.n_links - 1
    r, _, J, J_dot = _point(par, frame, last, par.length_m[last], q, qd)
    g = _angle_row(par, last)
    pose = np.array([r[0], r[1], g @ q])
    return pose, np.vstack([J, g]), np.vstack([J_dot, np.zeros(par.n_dof)])


def joint1_position(par, q):
    """(x, y) [m] of joint 1 (the shoulder, the root of link 0): the base position plus the
    rotated mount - ``link_frames``' first origin, without walking the chain (the clamped root
    does not move with the deformation, so this is ``point_on_link(par, q, 0, 0.0)``)."""
    return q[:2].copy() + rotation(q[BASE_THETA]) @ par.joint1_mount_m


def point_on_link(par, q, link, s):
    frame = link_frames(par, q, np.zeros_like(q))[link]
    r, _, _, _ = _point(par, frame, link, s, q, np.zeros_like(q))
    return r
