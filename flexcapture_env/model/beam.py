"""Euler-Bernoulli beam finite element: shape functions and strain energy.

One planar element of length ``l`` [m] carries six nodal coordinates
``(u_a, v_a, psi_a, u_b, v_b, psi_b)``: axial displacement u [m], transverse
displacement v [m] and slope psi [rad] at its two nodes, measured in the floating
frame of its link. Inside the element, with xi = (s - s_a) / l in [0, 1]:

* axial, linear:     u(xi) = (1 - xi) u_a + xi u_b
* bending, cubic Hermite:
  v(xi) = H1 v_a + l H2 psi_a + H3 v_b + l H4 psi_b,
  H1 = 1 - 3 xi^2 + 2 xi^3, H2 = xi - 2 xi^2 + xi^3, H3 = 3 xi^2 - 2 xi^3, H4 = xi^3 - xi^2.

Strain energy. The axial position of a material point is s + u(s) (the axial coordinate
is the *total* axial displacement, so the kinematics stay linear in the nodal
coordinates and the mass matrix is the consistent one). The elastic energy is

    V_e = 1/2 EA l eps_e^2 + 1/2 w^T K_b w,        w = (v_a, psi_a, v_b, psi_b),

with K_b the Hermite bending stiffness (REFERENCES.md, "2D beam element") and, with
geometric stiffening on, the *element-wise constant* Green axial strain

    eps_e = (u_b - u_a) / l + 1/(2 l) int_e v'^2 ds = (u_b - u_a) / l + w^T G w / (2 l),
    G = int_e N_v'^T N_v' ds = 1/(30 l) [36 3l -36 3l; 3l 4l^2 -3l -l^2; ...].

Averaging the quadratic term over the element is what avoids membrane locking: the
pointwise Green strain u' + v'^2/2 with linear u and cubic v cannot represent a pure
bending state with zero stretch, and over-stiffens; its element mean can. The
gradient gives the axial force P = EA eps_e and the bending forces K_b w + P G w,
so the geometric stiffness P G of the axial load (centrifugal stiffening of a
spinning link, foreshortening of a bent one) comes out of the potential itself and
the equations stay Lagrangian (energy and momentum are first integrals).
With geometric stiffening off, eps_e = (u_b - u_a) / l: the linear floating-frame
model, known to soften spuriously for fast-rotating beams (Kane, Ryan & Banerjee 1987).
"""
from __future__ import annotations

import numpy as np

#: Gauss-Legendre points and weights on [0, 1]. Four points integrate polynomials
#: of degree 7 exactly; the kinetic energy density |r_dot|^2 of a Hermite element is
#: of degree 6 in xi, so the quadrature is exact and the mass matrix equals the
#: consistent one.
_GL_X, _GL_W = np.polynomial.legendre.leggauss(4)
GAUSS_XI = 0.5 * (_GL_X + 1.0)
GAUSS_W = 0.5 * _GL_W


def shape_functions(xi: float, l: float) -> np.ndarray:
    """Local displacement ``(u, v) = N @ d`` at ``xi``; ``N`` is (2, 6) for ``d`` as above."""
    h1 = 1.0 - 3.0 * xi**2 + 2.0 * xi**3
    h2 = xi - 2.0 * xi**2 + xi**3
    h3 = 3.0 * xi**2 - 2.0 * xi**3
    h4 = xi**3 - xi**2
    return np.array(
        [
            [1.0 - xi, 0.0, 0.0, xi, 0.0, 0.0],
            [0.0, h1, l * h2, 0.0, h3, l * h4],
        ]
    )


def bending_stiffness(EI: float, l: float) -> np.ndarray:
    """Hermite bending stiffness K_b [N/m, N, N m] for ``w = (v_a, psi_a, v_b, psi_b)``."""
    return (EI / l**3) * np.array(
        [
            [12.0, 6.0 * l, -12.0, 6.0 * l],
            [6.0 * l, 4.0 * l**2, -6.0 * l, 2.0 * l**2],
            [-12.0, -6.0 * l, 12.0, -6.0 * l],
            [6.0 * l, 2.0 * l**2, -6.0 * l, 4.0 * l**2],
        ]
    )


def slope_gram(l: float) -> np.ndarray:
    """G = int_e N_v'^T N_v' ds, the geometric stiffness per unit axial force [1/m, 1, m]."""
    return (1.0 / (30.0 * l)) * np.array(
        [
            [36.0, 3.0 * l, -36.0, 3.0 * l],
            [3.0 * l, 4.0 * l**2, -3.0 * l, -(l**2)],
            [-36.0, -3.0 * l, 36.0, -3.0 * l],
            [3.0 * l, -(l**2), -3.0 * l, 4.0 * l**2],
        ]
    )


_AXIAL = np.array([0, 3])
_BENDING = np.array([1, 2, 4, 5])


def axial_strain(d: np.ndarray, l: float, geometric_stiffening: bool) -> float:
    """Element-wise constant axial strain eps_e [-] of the nodal vector ``d`` (6,)."""
    eps = (d[3] - d[0]) / l
    if geometric_stiffening:
        w = d[_BENDING]
        eps += w @ slope_gram(l) @ w / (2.0 * l)
    return float(eps)


def element_strain_energy(d: np.ndarray, l: float, EA: float, EI: float, geometric_stiffening: bool) -> float:
    """V_e [J] of one element."""
    w = d[_BENDING]
    eps = axial_strain(d, l, geometric_stiffening)
    return 0.5 * EA * l * eps**2 + 0.5 * w @ bending_stiffness(EI, l) @ w


def element_elastic_force(d: np.ndarray, l: float, EA: float, EI: float, geometric_stiffening: bool) -> np.ndarray:
    """dV_e/dd (6,): axial force P = EA eps_e on the u's, K_b w + P G w on the bending coordinates."""
    w = d[_BENDING]
    P = EA * axial_strain(d, l, geometric_stiffening)
    f = np.zeros(6)
    f[_AXIAL] = (-P, P)
    f[_BENDING] = bending_stiffness(EI, l) @ w
    if geometric_stiffening:
        f[_BENDING] += P * (slope_gram(l) @ w)
    return f


def element_tangent_stiffness(d: np.ndarray, l: float, EA: float, EI: float, geometric_stiffening: bool) -> np.ndarray:
    """d^2 V_e / dd^2 (6, 6): material, geometric (P G) and initial-displacement parts."""
    K = np.zeros((6, 6))
    axial_dir = np.array([-1.0, 1.0]) / l  # d eps / d(u_a, u_b)
    K[np.ix_(_AXIAL, _AXIAL)] = EA * l * np.outer(axial_dir, axial_dir)
    K[np.ix_(_BENDING, _BENDING)] = bending_stiffness(EI, l)
    if geometric_stiffening:
        w = d[_BENDING]
        G = slope_gram(l)
        Gw_l = G @ w / l  # d eps / dw
        P = EA * axial_strain(d, l, True)
        K[np.ix_(_BENDING, _BENDING)] += P * G + EA * l * np.outer(Gw_l, Gw_l)
        cross = EA * l * np.outer(axial_dir, Gw_l)
        K[np.ix_(_AXIAL, _BENDING)] += cross
        K[np.ix_(_BENDING, _AXIAL)] += cross.T
    return K
