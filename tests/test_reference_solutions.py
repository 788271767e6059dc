"""Checks of the independent reference solutions (tests/reference_solutions.py).

Every number below is from shared/REFERENCES.md (which names its published sources) or is
derived in the test itself from first principles. These tests do not touch the model.
"""
from __future__ import annotations

import math

import numpy as np
import pytest
import reference_solutions as ref


# --------------------------------------------------------------------------------------------
# 1. Clamped-free Euler-Bernoulli beam
# --------------------------------------------------------------------------------------------
def test_clamped_free_beta_L_textbook():
    """Rao, Mechanical Vibrations, Table 8.1 (via REFERENCES.md), 1 + cos l cosh l = 0."""
    got = ref.cantilever_beta_L(5)
    # the first four are published with >= 9 decimals: 1e-8 covers their rounding
    np.testing.assert_allclose(got[:4], [1.8751040687, 4.6940911330, 7.8547574382, 10.995540735], rtol=0, atol=1e-8)
    assert abs(got[4] - 14.1372) < 1e-4  # published with 4 decimals
    # the plain equation really is zero there (relative to its cosh l growth)
    for l in got:
        assert abs(1.0 + math.cos(l) * math.cosh(l)) < 1e-12 * math.cosh(l)
    # asymptotics beta_n L -> (2n - 1) pi / 2, the gap closing like 2 (-1)^(n+1) e^{-beta L} ~ 1.5e-6
    assert abs(got[4] - 4.5 * math.pi) < 1e-5


def test_tip_mass_mu1_squared_roots():
    """Math. Probl. Eng. 2017, 1568019, Table 1 (via REFERENCES.md): mu = 1, j = 0."""
    got = ref.cantilever_beta_L(3, mu=1.0) ** 2
    # published with 7 significant digits -> 1e-5 relative leaves room for their rounding
    np.testing.assert_allclose(got, [1.557298, 16.25009, 50.89584], rtol=1e-5)


@pytest.mark.parametrize(
    "mu, expected",
    [(0.0, 1.87510), (0.1, 1.72274), (0.5, 1.41996), (1.0, 1.24792), (2.0, 1.07620), (5.0, 0.87002), (10.0, 0.73578)],
)
def test_first_root_against_tip_mass_table(mu, expected):
    """REFERENCES.md beta_1 L vs mu table (5 decimals -> 1e-4 absolute)."""
    assert abs(ref.cantilever_beta_L(1, mu=mu)[0] - expected) < 1e-4


@pytest.mark.parametrize("mu, j", [(0.0, 0.0), (1.0, 0.0), (0.0, 1.0), (1.0, 1.0), (0.3, 0.07), (7.0, 0.01)])
def test_frequency_equation_equals_bc_determinant(mu, j):
    """The REFERENCES.md equation is det(BC matrix) / (2 l^6): the published signs are right."""
    for l in np.linspace(0.2, 9.0, 37):
        det = ref.cantilever_bc_determinant(l, mu, j)
        f = float(ref.cantilever_frequency_equation(l, mu, j))
        scale = (1 + mu * l + j * l**3 + mu * j * l**4) * math.cosh(l) * 2 * l**6
        assert abs(det - 2 * l**6 * f) <= 1e-10 * scale
    # and every root found makes the boundary-condition matrix singular
    for l in ref.cantilever_beta_L(4, mu, j):
        scale = (1 + mu * l + j * l**3 + mu * j * l**4) * math.cosh(l) * 2 * l**6
        assert abs(ref.cantilever_bc_determinant(l, mu, j)) < 1e-10 * scale


@pytest.mark.parametrize("mu, j", [(0.0, 0.0), (1.0, 0.0), (0.0, 0.1), (1.0, 0.1), (5.0, 0.5)])
def test_roots_agree_with_own_fe(mu, j):
    """An independent Hermite FE (tip mass on v, tip inertia on psi) converges to the roots.

    Consistent-mass Hermite elements converge as h^4 in frequency: 64 elements leave ~1.6e-7
    relative error on the third mode (less on the first two), so 1e-6 is a safe bound that still
    resolves a wrong sign of any tip term (those move the roots by percents).
    """
    l = ref.cantilever_beta_L(3, mu, j)
    w_fe = ref.cantilever_fe_frequencies(64, 1.0, 1.0, 1.0, tip_mass=mu, tip_inertia=j)[:3]
    np.testing.assert_allclose(w_fe, l**2, rtol=1e-6)


def test_heavy_tip_mass_limit():
    """mu >> 1: first mode is the tip mass on the static cantilever spring 3 EI / L^3.

    Rayleigh with the static deflection shape gives omega^2 = 3 / (mu + 33/140) (units EI = rhoA
    = L = 1), an upper bound accurate to O(1/mu^2): at mu = 100 the difference is ~1e-6.
    """
    mu = 100.0
    l = ref.cantilever_beta_L(1, mu)[0]
    assert abs(l**4 / (3.0 / (mu + 33.0 / 140.0)) - 1.0) < 1e-4


def test_cantilever_frequencies_hz_units():
    EI, rhoA, L, M, J = 34.36, 0.5, 1.3, 0.65, 0.02
    f = ref.cantilever_frequencies_hz(3, EI, rhoA, L, tip_mass=M, tip_inertia=J)
    l = ref.cantilever_beta_L(3, M / (rhoA * L), J / (rhoA * L**3))
    np.testing.assert_allclose(f, l**2 * math.sqrt(EI / (rhoA * L**4)) / (2 * math.pi), rtol=1e-14)
    f0 = ref.cantilever_frequencies_hz(1, EI, rhoA, L)[0]
    assert abs(f0 - 1.8751040687**2 / (2 * math.pi) * math.sqrt(EI / (rhoA * L**4))) < 1e-9 * f0


# --------------------------------------------------------------------------------------------
# 2. Axial bar
# --------------------------------------------------------------------------------------------
def _own_axial_fe(n, mu):
    """Linear bar elements, consistent mass (REFERENCES.md), tip mass; EA = rhoA = L = 1."""
    le = 1.0 / n
    K = np.zeros((n + 1, n + 1))
    M = np.zeros((n + 1, n + 1))
    for e in range(n):
        K[e : e + 2, e : e + 2] += np.array([[1, -1], [-1, 1]]) / le
        M[e : e + 2, e : e + 2] += le / 6 * np.array([[2, 1], [1, 2]])
    M[-1, -1] += mu
    from scipy.linalg import eigh

    return np.sqrt(eigh(K[1:, 1:], M[1:, 1:], eigvals_only=True))


def test_axial_without_tip_mass_closed_form():
    EA, rhoA, L = 5.5e6, 0.5, 1.7
    f = ref.axial_clamped_free_frequencies_hz(4, EA, rhoA, L)
    n = np.arange(1, 5)
    np.testing.assert_allclose(f, (2 * n - 1) * math.pi / 2 * math.sqrt(EA / rhoA) / L / (2 * math.pi), rtol=1e-14)


@pytest.mark.parametrize("mu", [0.05, 1.0, 10.0])
def test_axial_tip_mass_roots(mu):
    z = ref.axial_clamped_free_kL(4, mu)
    # the derived form kL tan kL = 1/mu
    np.testing.assert_allclose(z * np.tan(z), 1.0 / mu, rtol=1e-9)
    assert np.all(np.diff(z) > 0)
    # an own FE of the bar: linear consistent elements converge as h^2 (error ~ (kh)^2/24), so the
    # Richardson extrapolation (4 w_400 - w_200) / 3 leaves O(h^4) ~ 1e-8 relative on mode 4
    w200, w400 = _own_axial_fe(200, mu)[:4], _own_axial_fe(400, mu)[:4]
    np.testing.assert_allclose(w400, z, rtol=3e-4)
    np.testing.assert_allclose((4 * w400 - w200) / 3, z, rtol=1e-6)


def test_axial_heavy_tip_limit():
    """mu >> 1: spring EA/L with mass M + rhoA L / 3 (Rayleigh, static shape), error O(1/mu^2)."""
    mu = 100.0
    z = ref.axial_clamped_free_kL(1, mu)[0]
    assert abs(z**2 / (1.0 / (mu + 1.0 / 3.0)) - 1.0) < 1e-5


# --------------------------------------------------------------------------------------------
# 3. Rotating cantilever
# --------------------------------------------------------------------------------------------
@pytest.mark.parametrize("n_elements", [16, 32])
def test_rotating_fe_reproduces_published_table(n_elements):
    """Own FE (Hermite + Gauss-integrated K_G of P(x) = rhoA Omega^2 (L^2 - x^2)/2) vs table.

    Table values carry 5 significant digits; 0.1 % is the acceptance (actual agreement ~1e-5).
    """
    for gamma, w_pub in ref.rotating_beam_out_of_plane_gamma_table().items():
        w = ref.rotating_beam_out_of_plane_fe(gamma, n_elements)
        assert abs(w / w_pub - 1.0) < 1e-3, (gamma, w, w_pub)
        assert abs(w / w_pub - 1.0) < 5e-5, (gamma, w, w_pub)  # what it really achieves


def test_rotating_fe_converges_from_above():
    """Consistent-mass FE frequencies are upper bounds that decrease with refinement."""
    for gamma in (0.0, 2.0, 10.0):
        w = [ref.rotating_beam_out_of_plane_fe(gamma, n) for n in (2, 4, 8, 16, 32)]
        assert all(a > b for a, b in zip(w, w[1:])), w
    # gamma = 0 is the plain cantilever
    assert abs(ref.rotating_beam_out_of_plane_fe(0.0, 64) - 1.8751040687**2) < 1e-7


def test_rotating_in_plane_relation():
    table = ref.rotating_beam_out_of_plane_gamma_table()
    for gamma, w_out in table.items():
        w_in = ref.rotating_beam_in_plane_first(gamma)
        assert abs(w_in**2 - (w_out**2 - gamma**2)) < 1e-12
        assert 0 < w_in <= w_out
        # the same from the own FE with the in-plane softening term -rhoA Omega^2 v in the operator
        P = lambda x, g=gamma: g**2 * 0.5 * (1 - x * x)  # noqa: E731
        w_fe = ref.cantilever_fe_frequencies(32, axial_load=P, softening=gamma**2)[0]
        assert abs(w_fe / w_in - 1.0) < 1e-4
        # same eigenvector, eigenvalue shifted by gamma^2: equal up to the eigensolver's round-off,
        # ~eps * |K| / |M| ~ 1e-9 relative with 32 elements
        assert abs(ref.rotating_beam_in_plane_first(gamma, n_elements=32) / w_fe - 1.0) < 1e-8


# --------------------------------------------------------------------------------------------
# 4. Rigid chain
# --------------------------------------------------------------------------------------------
LINKS3 = [
    {"length_m": 1.0, "mass_per_length_kg_m": 2.0, "tip_mass_kg": 0.5, "tip_inertia_kgm2": 0.01},
    {"length_m": 0.8, "mass_per_length_kg_m": 1.5, "tip_mass_kg": 0.3, "tip_inertia_kgm2": 0.02},
    {"length_m": 0.5, "mass_per_length_kg_m": 1.0, "tip_mass_kg": 1.0, "tip_inertia_kgm2": 0.005},
]
BASE = dict(base_mass=100.0, base_inertia=10.0, mount_xy=[0.5, 0.1])


def _bodies_by_positions(q, base_mass, base_inertia, mount_xy, links):
    """Independent forward kinematics: (mass, inertia, position(q), angle(q)) of every body."""
    x0, y0, th0 = q[:3]
    out = [(base_mass, base_inertia, np.array([x0, y0]), th0)]
    o = np.array([x0, y0]) + np.array(
        [math.cos(th0) * mount_xy[0] - math.sin(th0) * mount_xy[1],
         math.sin(th0) * mount_xy[0] + math.cos(th0) * mount_xy[1]]
    )
    phi = th0
    for i, lk in enumerate(links):
        phi += q[3 + i]
        e = np.array([math.cos(phi), math.sin(phi)])
        L, rho = lk["length_m"], lk["mass_per_length_kg_m"]
        out.append((rho * L, rho * L**3 / 12, o + 0.5 * L * e, phi))
        out.append((lk["tip_mass_kg"], lk["tip_inertia_kgm2"], o + L * e, phi))
        o = o + L * e
    return out


def _fd_mass_matrix(q, **kw):
    """M from numerically differentiated body positions and angles: sum m J^T J + I g g^T."""
    n = len(q)
    h = 1e-6
    plus = [_bodies_by_positions(q + h * np.eye(n)[k], **kw) for k in range(n)]
    minus = [_bodies_by_positions(q - h * np.eye(n)[k], **kw) for k in range(n)]
    M = np.zeros((n, n))
    for b in range(len(plus[0])):
        m, inertia = plus[0][b][0], plus[0][b][1]
        Jv = np.column_stack([(plus[k][b][2] - minus[k][b][2]) / (2 * h) for k in range(n)])
        Jw = np.array([(plus[k][b][3] - minus[k][b][3]) / (2 * h) for k in range(n)])
        M += m * Jv.T @ Jv + inertia * np.outer(Jw, Jw)
    return M


@pytest.mark.parametrize("seed", range(5))
def test_rigid_mass_matrix_against_numerical_kinematics(seed):
    rng = np.random.default_rng(seed)
    q = np.concatenate([rng.uniform(-2, 2, 2), rng.uniform(-math.pi, math.pi, 4)])
    M = ref.rigid_chain_mass_matrix(links=LINKS3, q=q, **BASE)
    assert np.allclose(M, M.T, rtol=0, atol=1e-14 * abs(M).max())
    assert np.linalg.eigvalsh(M).min() > 0
    total = BASE["base_mass"] + sum(l["length_m"] * l["mass_per_length_kg_m"] + l["tip_mass_kg"] for l in LINKS3)
    assert abs(M[0, 0] - total) < 1e-12 and abs(M[1, 1] - total) < 1e-12 and abs(M[0, 1]) < 1e-12
    # central FD of positions: truncation ~h^2 = 1e-12, round-off ~1e-16/1e-6 = 1e-10 relative
    M_fd = _fd_mass_matrix(q, base_mass=BASE["base_mass"], base_inertia=BASE["base_inertia"],
                           mount_xy=BASE["mount_xy"], links=LINKS3)
    np.testing.assert_allclose(M, M_fd, rtol=0, atol=1e-8 * abs(M).max())


@pytest.mark.parametrize("seed", range(5))
def test_rigid_momentum_relations(seed):
    """p = (M qd)[0:2] and L_z(origin) = (M qd)[2] + x0 p_y - y0 p_x, exactly (to round-off)."""
    rng = np.random.default_rng(100 + seed)
    q = np.concatenate([rng.uniform(-2, 2, 2), rng.uniform(-math.pi, math.pi, 4)])
    qd = rng.uniform(-1, 1, 6)
    M = ref.rigid_chain_mass_matrix(links=LINKS3, q=q, **BASE)
    px, py, Lz = ref.rigid_chain_momentum(links=LINKS3, q=q, qd=qd, **BASE)
    g = M @ qd
    scale = abs(M).max() * abs(qd).sum() * (1 + abs(q[:2]).sum())
    assert abs(px - g[0]) < 1e-13 * scale and abs(py - g[1]) < 1e-13 * scale
    assert abs(Lz - (g[2] + q[0] * py - q[1] * px)) < 1e-13 * scale
    # kinetic energy from the bodies equals 1/2 qd^T M qd
    T = 0.0
    for m, inertia, _p, Jv, Jw in ref.rigid_chain_bodies(links=LINKS3, q=q, **BASE):
        v = Jv @ qd
        T += 0.5 * m * v @ v + 0.5 * inertia * (Jw @ qd) ** 2
    assert abs(T - 0.5 * qd @ M @ qd) < 1e-13 * scale


# --------------------------------------------------------------------------------------------
# 5. Zero-momentum closed form
# --------------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "link",
    [
        {"length_m": 1.2, "mass_per_length_kg_m": 2.5, "tip_mass_kg": 0.0, "tip_inertia_kgm2": 0.0},
        {"length_m": 0.7, "mass_per_length_kg_m": 1.5, "tip_mass_kg": 2.0, "tip_inertia_kgm2": 0.03},
    ],
)
@pytest.mark.parametrize("seed", range(3))
def test_zero_momentum_closed_form(link, seed):
    """REFERENCES.md rigid check, reproduced by solving the momentum rows of the rigid M.

    Joint at the base CoM (mount 0). Link as one rigid body: m1 = rhoA L + M_t,
    l1 = (rhoA L L/2 + M_t L) / m1, I1 = rhoA L^3/12 + rhoA L (L/2 - l1)^2 + M_t (L - l1)^2 + J_t.
    """
    rng = np.random.default_rng(seed)
    m0, I0 = 37.0, 4.2
    q = np.array([rng.uniform(-3, 3), rng.uniform(-3, 3),
                  rng.uniform(-math.pi, math.pi), rng.uniform(-math.pi, math.pi)])
    M = ref.rigid_chain_mass_matrix(m0, I0, [0.0, 0.0], [link], q)
    qdot = 0.37
    qd_base = np.linalg.solve(M[:3, :3], -M[:3, 3] * qdot)
    L, rho, mt, Jt = link["length_m"], link["mass_per_length_kg_m"], link["tip_mass_kg"], link["tip_inertia_kgm2"]
    mr = rho * L
    m1 = mr + mt
    l1 = (mr * L / 2 + mt * L) / m1
    I1 = mr * L**2 / 12 + mr * (L / 2 - l1) ** 2 + mt * (L - l1) ** 2 + Jt
    ratio = ref.zero_momentum_base_rate_ratio(m0, I0, m1, I1, l1)
    assert abs(qd_base[2] / qdot - ratio) < 1e-12
    # and the resulting state indeed has zero momentum about any point
    px, py, Lz = ref.rigid_chain_momentum(m0, I0, [0.0, 0.0], [link], q, np.concatenate([qd_base, [qdot]]))
    assert max(abs(px), abs(py), abs(Lz)) < 1e-12
