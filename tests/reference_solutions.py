"""Independent reference solutions for the FlexCapture physics tests.

Pure numpy/scipy. This module deliberately does NOT import ``flexcapture_env``: everything here
is derived from first principles (or taken from the published values collected in
``shared/REFERENCES.md``) so that the model can be checked against something it did not
produce itself.

Contents
--------
1. Euler-Bernoulli cantilever (clamped-free) with tip mass and tip rotary inertia:
   :func:`cantilever_frequency_equation`, :func:`cantilever_bc_determinant`,
   :func:`cantilever_beta_L`, :func:`cantilever_frequencies_hz`.
2. Axial bar, clamped-free with a tip mass: :func:`axial_clamped_free_kL`,
   :func:`axial_clamped_free_frequencies_hz`.
3. Rotating cantilever (centrifugal stiffening): :func:`rotating_beam_out_of_plane_gamma_table`,
   :func:`rotating_beam_in_plane_first`, and an own Hermite finite-element computation
   :func:`rotating_beam_out_of_plane_fe` (plus the generic :func:`cantilever_fe_frequencies`).
4. Rigid planar chain on a free-floating base: :func:`rigid_chain_mass_matrix`,
   :func:`rigid_chain_momentum` (centre-of-mass Jacobians of rigid bodies).
5. The zero-momentum closed form of REFERENCES.md ("Free-floating robots", rigid check):
   :func:`zero_momentum_base_rate_ratio`.

Non-dimensionalisation used throughout (REFERENCES.md, "Euler-Bernoulli beam frequencies"):
``l = beta L``, ``omega = l^2 sqrt(EI / (rho A L^4))``, ``mu = M / (rho A L)``,
``j = J / (rho A L^3)``.
"""
from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import numpy as np
from scipy.linalg import eigh
from scipy.optimize import brentq

__all__ = [
    "axial_clamped_free_frequencies_hz",
    "axial_clamped_free_kL",
    "cantilever_bc_determinant",
    "cantilever_beta_L",
    "cantilever_fe_frequencies",
    "cantilever_frequencies_hz",
    "cantilever_frequency_equation",
    "rigid_chain_bodies",
    "rigid_chain_mass_matrix",
    "rigid_chain_momentum",
    "rotating_beam_in_plane_first",
    "rotating_beam_out_of_plane_fe",
    "rotating_beam_out_of_plane_gamma_table",
    "zero_momentum_base_rate_ratio",
]


# ============================================================================================
# 1. Clamped-free Euler-Bernoulli beam with tip mass and tip rotary inertia
# ============================================================================================
def cantilever_frequency_equation(l, mu: float = 0.0, j: float = 0.0):
    """Left-hand side of the clamped-free frequency equation with tip mass and tip inertia.

    ``(1 + cos l cosh l) + mu l (cos l sinh l - sin l cosh l) - j l^3 (sin l cosh l + cos l sinh l)
    + mu j l^4 (1 - cos l cosh l)``  (REFERENCES.md; j = 0 form: Karnovsky & Lebed, Formulas for
    Structural Dynamics, 7.5.3).

    Checked against the boundary conditions: this expression equals
    ``cantilever_bc_determinant(l, mu, j) / (2 l^6)`` identically (see that function and
    ``tests/test_reference_solutions.py``), so the REFERENCES.md form has the right signs.
    """
    l = np.asarray(l, dtype=float)
    s, c, sh, ch = np.sin(l), np.cos(l), np.sinh(l), np.cosh(l)
    return (
        (1.0 + c * ch)
        + mu * l * (c * sh - s * ch)
        - j * l**3 * (s * ch + c * sh)
        + mu * j * l**4 * (1.0 - c * ch)
    )


def cantilever_bc_determinant(l: float, mu: float = 0.0, j: float = 0.0) -> float:
    """Frequency determinant derived directly from the boundary conditions.

    With xi = x / L and W(xi) = a cos(l xi) + b sin(l xi) + c cosh(l xi) + d sinh(l xi) the
    4 x 4 boundary-condition matrix is built row by row:

    * clamped root:  W(0) = 0,  W'(0) = 0;
    * tip (from the variation of T - V with the tip terms 1/2 M w_t(L)^2 + 1/2 J w_xt(L)^2):
      bending moment balances the rotary inertia,  EI w''(L) = +omega^2 J w'(L)
      -> W''(1) - j l^4 W'(1) = 0;
      shear force balances the tip mass,           EI w'''(L) = -omega^2 M w(L)
      -> W'''(1) + mu l^4 W(1) = 0,
      using omega^2 = (l / L)^4 EI / (rho A) (so omega^2 J L / EI = j l^4, omega^2 M L^3 / EI = mu l^4).

    Returns det of that 4 x 4 matrix (columns a, b, c, d). Analytically it equals
    ``2 l^6 * cantilever_frequency_equation(l, mu, j)``.
    """
    s, c, sh, ch = math.sin(l), math.cos(l), math.sinh(l), math.cosh(l)
    # derivatives of (cos, sin, cosh, sinh)(l xi) at xi = 0 and 1, divided by l^k
    w0 = [1.0, 0.0, 1.0, 0.0]
    w0p = [0.0, l, 0.0, l]
    w1 = np.array([c, s, ch, sh])
    w1p = l * np.array([-s, c, sh, ch])
    w1pp = l**2 * np.array([-c, -s, ch, sh])
    w1ppp = l**3 * np.array([s, -c, sh, ch])
    bc = np.array(
        [
            w0,
            w0p,
            w1pp - j * l**4 * w1p,
            w1ppp + mu * l**4 * w1,
        ]
    )
    return float(np.linalg.det(bc))


def _scaled_equation(l: float, mu: float, j: float) -> float:
    """Frequency equation divided by a positive growth factor (same roots, O(1) values)."""
    return float(cantilever_frequency_equation(l, mu, j)) / (
        (1.0 + mu * l + j * l**3 + mu * j * l**4) * math.cosh(l)
    )


def cantilever_beta_L(n_modes: int, mu: float = 0.0, j: float = 0.0) -> np.ndarray:
    """First ``n_modes`` roots l = beta_n L of the clamped-free frequency equation.

    :param mu: tip mass ratio M / (rho A L) >= 0.
    :param j: tip rotary inertia ratio J / (rho A L^3) >= 0.

    Robust bracketing: the equation (divided by the positive factor
    (1 + mu l + j l^3 + mu j l^4) cosh l, which keeps it O(1) and does not move roots) is
    scanned on a fine grid from l = 1e-9 upward and every sign change is refined with
    ``brentq`` to full double precision. The eigenvalues of this self-adjoint problem are
    simple and spaced by about pi for large l (at least ~1 for the lowest ones even in the
    extreme mu, j -> infinity limit), so a grid step of 1e-3 cannot miss a root. l = 0 is not a
    root (f(0) = 2).
    """
    if n_modes < 1:
        raise ValueError("n_modes must be >= 1")
    if mu < 0 or j < 0:
        raise ValueError("mu and j must be >= 0")
    roots: list[float] = []
    step = 1e-3
    a = 1e-9
    fa = _scaled_equation(a, mu, j)
    while len(roots) < n_modes:
        b = a + step
        fb = _scaled_equation(b, mu, j)
        if fa == 0.0:
            roots.append(a)
        elif fa * fb < 0.0:
            roots.append(brentq(_scaled_equation, a, b, args=(mu, j), xtol=1e-15, rtol=1e-15, maxiter=200))
        a, fa = b, fb
        if a > 10.0 * (n_modes + 2) * math.pi:  # pragma: no cover - cannot happen
            raise RuntimeError("root scan ran away")
    return np.array(roots[:n_modes])


def cantilever_frequencies_hz(
    n_modes: int, EI: float, rhoA: float, L: float, tip_mass: float = 0.0, tip_inertia: float = 0.0
) -> np.ndarray:
    """First ``n_modes`` bending frequencies [Hz] of a clamped-free Euler-Bernoulli beam.

    omega_n = (beta_n L)^2 sqrt(EI / (rho A L^4)) (REFERENCES.md), with beta_n L from
    :func:`cantilever_beta_L` for mu = tip_mass / (rhoA L), j = tip_inertia / (rhoA L^3).
    No shear deformation, no cross-section rotary inertia (slender Euler-Bernoulli beam).
    """
    mu = tip_mass / (rhoA * L)
    j = tip_inertia / (rhoA * L**3)
    l = cantilever_beta_L(n_modes, mu, j)
    omega = l**2 * math.sqrt(EI / (rhoA * L**4))
    return omega / (2.0 * math.pi)


# ============================================================================================
# 2. Axial bar, clamped-free with tip mass
# ============================================================================================
def axial_clamped_free_kL(n_modes: int, mu_axial: float = 0.0) -> np.ndarray:
    """Roots z = k L of the clamped-free axial bar with a tip mass, mu_axial = M / (rho A L).

    Derivation: EA u'' = rho A u_tt, u(x, t) = U(x) e^{i omega t}, U = sin(k x) (clamped at x = 0),
    k = omega sqrt(rho A / EA). The bar's end force -EA u_x(L) accelerates the tip mass,
    M u_tt(L) = -EA u_x(L), i.e. EA U'(L) = omega^2 M U(L), with omega^2 = k^2 EA / (rho A):

        EA k cos(kL) = k^2 (EA / rho A) M sin(kL)   =>   (kL) tan(kL) = rho A L / M = 1 / mu_axial.

    Solved in the pole-free form f(z) = mu z sin z - cos z = 0: f((n-1) pi) = -(-1)^(n-1) and
    f((n-1) pi + pi/2) = mu z (-1)^(n-1), so mode n is bracketed in [(n-1) pi, (n-1) pi + pi/2].
    Without tip mass z_n = (2n - 1) pi / 2.
    """
    if mu_axial < 0:
        raise ValueError("mu_axial must be >= 0")
    n = np.arange(1, n_modes + 1)
    if mu_axial == 0.0:
        return (2 * n - 1) * math.pi / 2.0

    def f(z: float) -> float:
        return mu_axial * z * math.sin(z) - math.cos(z)

    roots = []
    for k in n:
        lo = (k - 1) * math.pi
        hi = lo + math.pi / 2.0
        roots.append(brentq(f, lo, hi, xtol=1e-15, rtol=1e-15, maxiter=200))
    return np.array(roots)


def axial_clamped_free_frequencies_hz(
    n_modes: int, EA: float, rhoA: float, L: float, tip_mass: float = 0.0
) -> np.ndarray:
    """First ``n_modes`` axial frequencies [Hz]: omega_n = z_n / L sqrt(EA / rho A).

    Without tip mass omega_n = (2n - 1) pi / 2 sqrt(EA / rho A) / L.
    """
    z = axial_clamped_free_kL(n_modes, tip_mass / (rhoA * L))
    return z / L * math.sqrt(EA / rhoA) / (2.0 * math.pi)


# ============================================================================================
# 3. Rotating cantilever
# ============================================================================================
#: REFERENCES.md, "Rotating beam check": first out-of-plane frequency of a cantilever spinning at
#: Omega about its root (hub radius 0, no tip mass), gamma = Omega sqrt(rho A L^4 / EI), both in
#: units of sqrt(EI / (rho A L^4)).
_GAMMA_TABLE = {0.0: 3.5160, 1.0: 3.6816, 2.0: 4.1373, 5.0: 6.4495, 10.0: 11.2023}


def rotating_beam_out_of_plane_gamma_table() -> dict[float, float]:
    """Published first out-of-plane frequency of a rotating cantilever (copy of the table).

    ``{gamma: omega_1 / sqrt(EI / (rho A L^4))}`` for gamma = 0, 1, 2, 5, 10 (REFERENCES.md).
    Independently reproduced by :func:`rotating_beam_out_of_plane_fe` (see the tests).
    """
    return dict(_GAMMA_TABLE)


def rotating_beam_in_plane_first(gamma: float, n_elements: int | None = None) -> float:
    """First in-plane (chordwise) frequency of the rotating cantilever, same units as the table.

    omega_in^2 = omega_out^2 - Omega^2 (REFERENCES.md), with Omega = gamma in these units: the
    in-plane bending equation has the extra centrifugal-softening term -rho A Omega^2 v on top of
    the out-of-plane one (hub radius 0, inextensible Euler-Bernoulli beam), with the same mode
    shape. omega_out is the published table value when gamma is one of its keys (and
    ``n_elements`` is None), otherwise the own FE value with ``n_elements`` (default 32) elements.
    """
    gamma = float(gamma)
    if n_elements is None and gamma in _GAMMA_TABLE:
        w_out = _GAMMA_TABLE[gamma]
    else:
        w_out = rotating_beam_out_of_plane_fe(gamma, 32 if n_elements is None else n_elements)
    return math.sqrt(w_out**2 - gamma**2)


def _hermite_element(l: float):
    """Hermite cubic element on [0, l]: shape-function derivative N'(x) and standard matrices.

    Returns (dN, K_b / EI, M / rhoA) for the dofs (v1, psi1, v2, psi2); K_b and M are the
    standard ones of REFERENCES.md ("2D beam element").
    """
    kb = (1.0 / l**3) * np.array(
        [
            [12.0, 6 * l, -12.0, 6 * l],
            [6 * l, 4 * l**2, -6 * l, 2 * l**2],
            [-12.0, -6 * l, 12.0, -6 * l],
            [6 * l, 2 * l**2, -6 * l, 4 * l**2],
        ]
    )
    me = (l / 420.0) * np.array(
        [
            [156.0, 22 * l, 54.0, -13 * l],
            [22 * l, 4 * l**2, 13 * l, -3 * l**2],
            [54.0, 13 * l, 156.0, -22 * l],
            [-13 * l, -3 * l**2, -22 * l, 4 * l**2],
        ]
    )

    def dN(x: float) -> np.ndarray:
        xi = x / l
        # d/dx of H1 = 1 - 3xi^2 + 2xi^3, l H2 = l(xi - 2xi^2 + xi^3), H3 = 3xi^2 - 2xi^3, l H4 = l(xi^3 - xi^2)
        return np.array(
            [
                (-6 * xi + 6 * xi**2) / l,
                1 - 4 * xi + 3 * xi**2,
                (6 * xi - 6 * xi**2) / l,
                3 * xi**2 - 2 * xi,
            ]
        )

    return dN, kb, me


def cantilever_fe_frequencies(
    n_elements: int,
    EI: float = 1.0,
    rhoA: float = 1.0,
    L: float = 1.0,
    tip_mass: float = 0.0,
    tip_inertia: float = 0.0,
    axial_load=None,
    softening: float = 0.0,
) -> np.ndarray:
    """Own Hermite-FE bending frequencies omega [rad/s] of a clamped-free beam, all modes.

    Standard Hermite bending stiffness and consistent mass (REFERENCES.md, "2D beam element"),
    point tip mass on the tip v and tip rotary inertia on the tip slope psi, optional geometric
    stiffness K_G = int P(x) N'^T N' dx of an axial load ``axial_load(x)`` (a callable, tension
    positive) integrated with 4-point Gauss-Legendre quadrature per element (exact for P up to
    degree 3), and an optional ``softening`` term - softening * M (the -rho A Omega^2 v of in-plane
    rotation). Solves (K_b + K_G - softening M) x = omega^2 M x with the root node clamped.
    """
    n = int(n_elements)
    le = L / n
    dN, kb, me = _hermite_element(le)
    gx, gw = np.polynomial.legendre.leggauss(4)
    ndof = 2 * (n + 1)
    K = np.zeros((ndof, ndof))
    M = np.zeros((ndof, ndof))
    for e in range(n):
        idx = slice(2 * e, 2 * e + 4)
        K[idx, idx] += EI * kb
        M[idx, idx] += rhoA * me
        if axial_load is not None:
            x0 = e * le
            kg = np.zeros((4, 4))
            for xg, wg in zip(gx, gw):
                xl = 0.5 * le * (xg + 1.0)
                d = dN(xl)
                kg += 0.5 * le * wg * axial_load(x0 + xl) * np.outer(d, d)
            K[idx, idx] += kg
    M[-2, -2] += tip_mass
    M[-1, -1] += tip_inertia
    K = K[2:, 2:]
    M = M[2:, 2:]
    w2 = eigh(K - softening * M, M, eigvals_only=True)
    return np.sqrt(np.clip(w2, 0.0, None))


def rotating_beam_out_of_plane_fe(
    gamma: float,
    n_elements: int,
    n_modes: int | None = None,
    hub_radius: float = 0.0,
    tip_mass_ratio: float = 0.0,
):
    """Own FE value of the out-of-plane frequency of a cantilever spinning about its root.

    Dimensionless: EI = rho A = L = 1, so Omega = gamma and the result is omega / sqrt(EI/(rho A L^4)).
    Centrifugal tension (REFERENCES.md) P(x) = rho A Omega^2 [r (L - x) + (L^2 - x^2)/2]
    + M_tip Omega^2 (r + L), here with r = ``hub_radius`` / L and M_tip = ``tip_mass_ratio`` rho A L.
    Eigenproblem (K_b + K_G) x = omega^2 M x, Hermite elements, consistent mass, K_G by Gauss
    quadrature (see :func:`cantilever_fe_frequencies`).

    Returns the first frequency (float), or the first ``n_modes`` as an array.
    """
    om2 = float(gamma) ** 2
    r = float(hub_radius)
    mt = float(tip_mass_ratio)

    def P(x: float) -> float:
        return om2 * (r * (1.0 - x) + 0.5 * (1.0 - x * x)) + mt * om2 * (r + 1.0)

    w = cantilever_fe_frequencies(n_elements, 1.0, 1.0, 1.0, tip_mass=mt, axial_load=P)
    return float(w[0]) if n_modes is None else w[:n_modes]


# ============================================================================================
# 4. Rigid planar chain on a free-floating base
# ============================================================================================
def _perp(a: np.ndarray) -> np.ndarray:
    """z x a for a planar vector a (the velocity of a point at a from a unit-rate spin)."""
    return np.array([-a[1], a[0]])


def _link_value(link, key: str) -> float:
    if isinstance(link, Mapping):
        return float(link.get(key, 0.0))
    return float(getattr(link, key, 0.0))


def rigid_chain_bodies(base_mass, base_inertia, mount_xy, links: Sequence, q):
    """The rigid bodies of the chain with their centre-of-mass Jacobians.

    Returns a list of ``(mass, inertia_about_com, position (2,), Jv (2, n), Jw (n,))`` with
    n = 3 + n_links, for q = [x0, y0, theta0, theta_1 .. theta_n].

    Conventions (they match the model's ``q`` at zero deformation):

    * base CoM at (x0, y0), angle theta0; joint 1 at (x0, y0) + R(theta0) mount_xy;
    * link i absolute angle phi_i = theta0 + sum_{j <= i} theta_j;
    * link i: uniform slender rod, mass rho A L, CoM at L/2 along its axis from joint i,
      inertia about its CoM rho A L^3 / 12 (no cross-section rotary inertia);
    * point tip mass at the tip of link i, tip rotary inertia turning with phi_i;
    * joint i+1 at the tip of link i.

    Jacobians from first principles for a point P rigidly attached to link i: a unit rate of
    x0 (y0) moves it by e_x (e_y); a unit rate of theta0 turns it about the base CoM r0, velocity
    z x (P - r0); a unit rate of theta_j (j <= i) turns it about joint j, velocity z x (P - o_j);
    joints beyond i do not move it. The angular-velocity Jacobian of link i has ones at theta0
    and theta_1..theta_i.
    """
    q = np.asarray(q, dtype=float)
    nl = len(links)
    n = 3 + nl
    if q.shape[0] < n:
        raise ValueError(f"q needs {n} entries, got {q.shape[0]}")
    x0, y0, th0 = q[0], q[1], q[2]
    r0 = np.array([x0, y0])
    c0, s0 = math.cos(th0), math.sin(th0)
    mount = np.asarray(mount_xy, dtype=float)
    origin = r0 + np.array([c0 * mount[0] - s0 * mount[1], s0 * mount[0] + c0 * mount[1]])

    def jac_point(p: np.ndarray, joints: list[np.ndarray]) -> np.ndarray:
        J = np.zeros((2, n))
        J[:, 0] = (1.0, 0.0)
        J[:, 1] = (0.0, 1.0)
        J[:, 2] = _perp(p - r0)
        for k, o in enumerate(joints):
            J[:, 3 + k] = _perp(p - o)
        return J

    bodies = []
    jw0 = np.zeros(n)
    jw0[2] = 1.0
    bodies.append((float(base_mass), float(base_inertia), r0.copy(), jac_point(r0, []), jw0))
    phi = th0
    joints: list[np.ndarray] = []
    for i, link in enumerate(links):
        L = _link_value(link, "length_m")
        rho = _link_value(link, "mass_per_length_kg_m")
        mt = _link_value(link, "tip_mass_kg")
        Jt = _link_value(link, "tip_inertia_kgm2")
        phi = phi + q[3 + i]
        e = np.array([math.cos(phi), math.sin(phi)])
        joints.append(origin.copy())
        jw = np.zeros(n)
        jw[2] = 1.0
        jw[3 : 4 + i] = 1.0
        com = origin + 0.5 * L * e
        tip = origin + L * e
        bodies.append((rho * L, rho * L**3 / 12.0, com, jac_point(com, joints), jw.copy()))
        bodies.append((mt, Jt, tip, jac_point(tip, joints), jw.copy()))
        origin = tip
    return bodies


def rigid_chain_mass_matrix(base_mass, base_inertia, mount_xy, links: Sequence, q) -> np.ndarray:
    """Mass matrix of the rigid planar chain: M = sum_b m_b Jv_b^T Jv_b + I_b Jw_b^T Jw_b.

    ``links``: sequence of dicts (or objects) with length_m, mass_per_length_kg_m, tip_mass_kg,
    tip_inertia_kgm2. ``q`` = [x0, y0, theta0, theta_1 .. theta_n] (extra trailing entries, e.g.
    flexible coordinates, are ignored). Conventions: see :func:`rigid_chain_bodies`.
    Returns the (3 + n) x (3 + n) matrix.
    """
    n = 3 + len(links)
    M = np.zeros((n, n))
    for m, inertia, _p, Jv, Jw in rigid_chain_bodies(base_mass, base_inertia, mount_xy, links, q):
        M += m * Jv.T @ Jv + inertia * np.outer(Jw, Jw)
    for i, link in enumerate(links):
        # joint armature (reflected rotor inertia B_i): kinetic energy 1/2 B_i theta_i_dot^2 of the
        # rotor's spin relative to its stator, MuJoCo's "armature"; it is not a body's absolute spin,
        # so it adds to the joint diagonal only and not to the momentum below
        M[3 + i, 3 + i] += _link_value(link, "joint_armature_kgm2")
    return M


def rigid_chain_momentum(base_mass, base_inertia, mount_xy, links: Sequence, q, qd):
    """(p_x, p_y, L_z) of the rigid chain; L_z about the inertial origin, incl. body spins I w.

    p = sum_b m_b v_b,  L_z = sum_b m_b (r_b x v_b)_z + I_b omega_b, v_b = Jv_b qd, omega_b = Jw_b qd.
    ``qd`` = [x0_dot, y0_dot, theta0_dot, theta_1_dot ..] (extra trailing entries ignored).
    """
    n = 3 + len(links)
    qd = np.asarray(qd, dtype=float)[:n]
    px = py = Lz = 0.0
    for m, inertia, p, Jv, Jw in rigid_chain_bodies(base_mass, base_inertia, mount_xy, links, q):
        v = Jv @ qd
        px += m * v[0]
        py += m * v[1]
        Lz += m * (p[0] * v[1] - p[1] * v[0]) + inertia * float(Jw @ qd)
    return px, py, Lz


# ============================================================================================
# 5. Zero-momentum closed form (REFERENCES.md, "Free-floating robots", rigid check)
# ============================================================================================
def zero_momentum_base_rate_ratio(m0: float, I0: float, m1: float, I1: float, l1: float) -> float:
    """theta0_dot / q_dot for a base plus one rigid link at zero linear and angular momentum.

    Base (mass m0, inertia I0), one rigid link (mass m1, inertia I1 about its own CoM, CoM at
    distance l1 from a joint located at the base CoM):

        theta0_dot = -(I1 + mu l1^2) / (I0 + I1 + mu l1^2) q_dot,   mu = m0 m1 / (m0 + m1)

    (REFERENCES.md). Derivation: with zero linear momentum the system CoM is fixed; the two CoMs
    are separated by l1 along the link, which turns at theta0_dot + q_dot, so the angular momentum
    about the system CoM is I0 theta0_dot + (I1 + mu l1^2)(theta0_dot + q_dot) = 0.
    """
    mu = m0 * m1 / (m0 + m1)
    return -(I1 + mu * l1**2) / (I0 + I1 + mu * l1**2)
