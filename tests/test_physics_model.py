"""Physics acceptance tests of the FlexCapture model, written against its public API only.

    from flexcapture_env import load_config, FlexibleSpaceRobot, simulate

The truth these tests compare with is independent of the model: ``tests/reference_solutions.py``
(closed forms and published values of shared/REFERENCES.md, an own rigid multibody mass matrix)
and identities every Lagrangian model must satisfy (checked by finite differences).

Coordinates (contract): q = [x0, y0, theta0, theta_1..theta_n, q_f], q_f per link = n_elements
nodes (root clamped, excluded), each (u [m] axial, v [m] transverse, psi [rad]) in the link's
floating frame, link 1 node 1, node 2, ..., then link 2, ...

Sections:
  a. cantilever frequencies (bending and axial) against the Euler-Bernoulli frequency equation;
  b. rigid limit: mass matrix and momentum against an own rigid-chain model;
  c. property tests (hypothesis) of M, c, C, T, momentum, elastic forces, K, end-effector Jacobian;
  d. conservation of momentum and energy on both integrators;
  e. fast (avf) vs reference (DOP853) integrator;
  f. fixed and prescribed coordinates, divergence reporting.

Runtime: the "reference" integrator (solve_ivp DOP853 at rtol 1e-11) advances the stiff
finite-element model at ~9 s of wall time per simulated second for three_link and ~35 s/s for
paper_2link (its 0.2 m steel links carry ~10 kHz axial modes), so the reference runs are kept
short (durations below) and the one 5 s three_link reference run is shared by sections d and e.
The reference runs and the 20 s energy runs are marked ``slow`` (``pytest -m "not slow"`` skips them).
"""
from __future__ import annotations

import copy
import functools
import math
import re
from collections.abc import Mapping

import numpy as np
import pytest
import reference_solutions as ref
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from flexcapture_env import FlexibleSpaceRobot, load_config, simulate

CONFIGS = ("three_link", "paper_2link")
EPS = np.finfo(float).eps

#: Reference-path durations [s] (see the module docstring for the wall-time budget).
REF_T_MANOEUVRE = 5.0  # three_link, shared by the momentum (d) and fast-vs-reference (e) tests
REF_T_MOMENTUM_PAPER = 0.2
REF_T_ENERGY = {"three_link": 1.0, "paper_2link": 0.2}
#: Torque amplitudes [N m] of the smooth random joint torques (per brief).
TORQUE_AMPLITUDE = {"three_link": 3.0, "paper_2link": 0.5}


# ============================================================================================
# helpers
# ============================================================================================
def config_dict(name_or_dict) -> dict:
    """Plain-dict form of a config (a deep copy: safe to modify and pass to ``load_config``)."""
    if isinstance(name_or_dict, Mapping):
        return copy.deepcopy(dict(name_or_dict))
    cfg = load_config(name_or_dict)
    if isinstance(cfg, Mapping):
        return copy.deepcopy(dict(cfg))
    return copy.deepcopy(cfg.to_dict())


@functools.cache
def robot_for(name: str, n_elements: int | None = None, undamped: bool = False) -> FlexibleSpaceRobot:
    d = config_dict(name)
    if undamped:
        d["robot"]["stiffness_damping_s"] = 0.0
    return FlexibleSpaceRobot(load_config(d), n_elements=n_elements)


def nodes_per_link(name_or_dict, robot: FlexibleSpaceRobot, n_elements: int | None) -> list[int]:
    d = config_dict(name_or_dict)
    counts = [int(n_elements) if n_elements is not None else int(lk.get("n_elements", 1)) for lk in d["robot"]["links"]]
    n_flex = robot.flex_slice.stop - robot.flex_slice.start
    assert 3 * sum(counts) == n_flex, "flex_slice must hold 3 coordinates per node (contract)"
    return counts


def flex_index(robot, counts, link: int, node: int, k: int) -> int:
    """Index in q of coordinate k (0 = u, 1 = v, 2 = psi) of node ``node`` (1-based) of ``link``."""
    return robot.flex_slice.start + 3 * (sum(counts[:link]) + node - 1) + k


def coordinate_types(robot, counts) -> np.ndarray:
    """Type of every coordinate: 'r' (base/joint), 'u', 'v', 'psi' (for block-wise tolerances)."""
    types = ["r"] * (3 + robot.n_links) + ["u", "v", "psi"] * sum(counts)
    assert len(types) == robot.n_dof
    return np.array(types)


def assert_blockwise_close(actual, expected, row_types, col_types, rtol, atol, what):
    """|actual - expected| <= rtol * max|expected over the block| + atol, block by coordinate type.

    Block-wise scales matter: axial entries (EA/l ~ 1e7) dwarf bending ones (EI/l^3 ~ 1e3), so a
    single global scale would not see errors in the bending terms.
    """
    actual = np.atleast_2d(np.asarray(actual, dtype=float).T).T
    expected = np.atleast_2d(np.asarray(expected, dtype=float).T).T
    for rt in np.unique(row_types):
        for ct in np.unique(col_types):
            rows, cols = row_types == rt, col_types == ct
            a, e = actual[np.ix_(rows, cols)], expected[np.ix_(rows, cols)]
            if a.size == 0:
                continue
            tol = rtol * np.abs(e).max() + atol
            err = np.abs(a - e).max()
            assert err <= tol, f"{what}: block ({rt}, {ct}) error {err:.3e} > tol {tol:.3e}"


def smooth_torque(n_joints: int, amplitude: float, seed: int, n_terms: int = 3):
    """tau_i(t) = sum_k a_ik sin(2 pi f_ik t + phase_ik): smooth, seeded, O(amplitude) per joint."""
    rng = np.random.default_rng(seed)
    a = rng.uniform(-1.0, 1.0, (n_joints, n_terms)) * amplitude / n_terms * 1.5
    f = rng.uniform(0.1, 1.0, (n_joints, n_terms))
    ph = rng.uniform(0.0, 2.0 * math.pi, (n_joints, n_terms))

    def tau(t, *_):  # contract: torque(t, q, qd) -> (n_joints,)
        return np.sum(a * np.sin(2.0 * math.pi * f * t + ph), axis=1)

    return tau


def moving_initial_state(robot, seed: int = 0):
    """zero_state() plus nonzero base and joint rates (so momentum has a nonzero scale)."""
    q0, qd0 = robot.zero_state()
    rng = np.random.default_rng(seed)
    qd0 = np.array(qd0, dtype=float)
    qd0[0:2] = rng.uniform(-0.05, 0.05, 2)
    qd0[2] = rng.uniform(-0.02, 0.02)
    qd0[robot.joint_slice] = rng.uniform(-0.2, 0.2, robot.n_links)
    return np.array(q0, dtype=float), qd0


def deformed_initial_state(robot, counts, tip_deflection_per_length: float = 3e-3):
    """zero_state() with every link bent into the static tip-load shape, tip deflection 3e-3 L.

    3e-3 L is 3 mm on the 1 m three_link links and 0.6 mm on the 0.2 m paper_2link rods. (A fixed
    3 mm would bend the short 15.6 mm steel rod to ~370 MPa, i.e. to yield: not a realistic state.)

    v(x) = delta (3 xi^2 - xi^3) / 2, psi = v'(x) = 3 delta (2 xi - xi^2) / (2 L), xi = x / L,
    u = foreshortening -1/2 int_0^x v'^2 (so the axial strain starts near zero and the energy is
    bending energy, not a huge axial spring).
    """
    q0, qd0 = robot.zero_state()
    q0 = np.array(q0, dtype=float)
    for link in range(robot.n_links):
        L = robot.link_properties(link)["length_m"]
        tip_deflection_m = tip_deflection_per_length * L
        n = counts[link]
        for node in range(1, n + 1):
            xi = node / n
            v = tip_deflection_m * (3 * xi**2 - xi**3) / 2
            psi = 3 * tip_deflection_m * (2 * xi - xi**2) / (2 * L)
            # int_0^x (3 delta (2 s - s^2) / (2 L))^2 dx, s = x/L
            c = (3 * tip_deflection_m / (2 * L)) ** 2 * L
            u = -0.5 * c * (4 * xi**3 / 3 - xi**4 + xi**5 / 5)
            q0[flex_index(robot, counts, link, node, 0)] = u
            q0[flex_index(robot, counts, link, node, 1)] = v
            q0[flex_index(robot, counts, link, node, 2)] = psi
    return q0, np.array(qd0, dtype=float)


def momentum_scales(robot, q_rows, qd_rows, every: int = 10):
    """Scales for momentum errors: the largest sums of absolute momentum contributions.

    scale_p = max_t max_{x,y} sum_j |M_rj qd_j| (r = x, y rows: the generalized linear momentum is
    exactly M[0:2] qd, so this is the sum of the |m v| contributions of all bodies, projected);
    scale_L = max_t (sum_j |M_2j qd_j| + |x0| sum_j |M_1j qd_j| + |y0| sum_j |M_0j qd_j|), the same
    for L_z = (M qd)[2] + x0 p_y - y0 p_x about the inertial origin.
    """
    sp = sL = 0.0
    for q, qd in zip(q_rows[::every], qd_rows[::every]):
        A = np.abs(robot.mass_matrix(q)) @ np.abs(qd)
        sp = max(sp, A[0], A[1])
        sL = max(sL, A[2] + abs(q[0]) * A[1] + abs(q[1]) * A[0])
    return sp, sL


def momentum_history(robot, q_rows, qd_rows) -> np.ndarray:
    return np.array([np.asarray(robot.momentum(q, qd), dtype=float) for q, qd in zip(q_rows, qd_rows)])


def energy_history(robot, q_rows, qd_rows) -> np.ndarray:
    return np.array([robot.kinetic_energy(q, qd) + robot.strain_energy(q) for q, qd in zip(q_rows, qd_rows)])


def wrap(a):
    return (np.asarray(a) + math.pi) % (2 * math.pi) - math.pi


# ============================================================================================
# a. Cantilever frequencies
# ============================================================================================
ONE_LINK = {
    "name": "one_link",
    "robot": {
        "base": {"mass_kg": 100.0, "inertia_kgm2": 10.0, "size_m": [1.0, 1.0, 1.0], "joint1_mount_m": [0.5, 0.0]},
        "links": [
            {
                "length_m": 1.0,
                "mass_per_length_kg_m": 0.5,
                "youngs_modulus_Pa": 7.0e10,
                "cross_section": {"shape": "solid_circle", "diameter_m": 0.01},
                "tip_mass_kg": 0.0,
                "tip_inertia_kgm2": 0.0,
                "n_elements": 8,
            }
        ],
        "geometric_stiffening": True,
        "stiffness_damping_s": 0.0,
        "initial_joint_angles_rad": [0.0],
    },
    "simulation": {"dt_s": 0.001, "t_final_s": 5.0},
}


def one_link_robot(n_elements: int, tip_mass: float = 0.0, tip_inertia: float = 0.0, **link_overrides):
    d = copy.deepcopy(ONE_LINK)
    d["robot"]["links"][0].update(tip_mass_kg=tip_mass, tip_inertia_kgm2=tip_inertia, n_elements=n_elements,
                                  **link_overrides)
    return FlexibleSpaceRobot(load_config(d), n_elements=n_elements), d


def clamped_modes(robot, n_elements):
    """Bending and axial frequencies [Hz] of the link with base and joint locked, undeformed.

    A mode is axial when its u coordinates carry most of its displacement: fraction
    |u|^2 / (|u|^2 + |v|^2 + (L psi)^2) of the flexible part. In the undeformed, clamped state axial
    and bending motion decouple exactly, so the fractions must be ~0 or ~1 (checked).
    """
    q0, _ = robot.zero_state()
    fixed = list(range(3)) + [3]
    freqs, modes = robot.modal_analysis(q0, fixed=fixed)
    freqs = np.asarray(freqs)
    modes = np.asarray(modes)
    assert freqs.shape == (3 * n_elements,) and modes.shape == (robot.n_dof, 3 * n_elements)
    assert np.all(np.diff(freqs) >= 0), "frequencies must be ascending"
    np.testing.assert_allclose(robot.natural_frequencies(q0, fixed=fixed), freqs, rtol=1e-12)
    assert np.all(modes[fixed] == 0.0), "mode shapes must be zero at fixed coordinates"
    L = robot.link_properties(0)["length_m"]
    flex = modes[robot.flex_slice].reshape(n_elements, 3, -1)
    u2 = np.sum(flex[:, 0] ** 2, axis=0)
    b2 = np.sum(flex[:, 1] ** 2, axis=0) + np.sum((L * flex[:, 2]) ** 2, axis=0)
    frac = u2 / (u2 + b2)
    assert np.all((frac < 1e-6) | (frac > 1 - 1e-6)), f"axial/bending modes not decoupled: {frac}"
    return freqs[frac < 0.5], freqs[frac > 0.5]


# (mu, j): bare, mu = 1 (REFERENCES.md check case), mu = 1 with tip inertia, tip inertia alone
TIP_CASES = [(0.0, 0.0), (1.0, 0.0), (1.0, 0.1), (0.0, 0.05)]


@pytest.mark.parametrize("mu, j", TIP_CASES)
def test_cantilever_bending_frequencies_converge(mu, j):
    """Locked base and joint: bending frequencies -> Euler-Bernoulli cantilever with tip body.

    Tolerance: 0.5 % at 8 elements on the first two modes (the acceptance criterion; Hermite
    consistent-mass elements actually give ~1e-6 and ~4e-5 there) and a strictly decreasing error
    over 1, 2, 4, 8 elements (h^4 convergence: each halving cuts the error ~16x, far above
    round-off at these sizes).
    """
    errors = []
    for n in (1, 2, 4, 8):
        robot, d = one_link_robot(n, tip_mass=mu * 0.5 * 1.0, tip_inertia=j * 0.5 * 1.0**3)
        p = robot.link_properties(0)
        bending, _ = clamped_modes(robot, n)
        assert len(bending) == 2 * n
        exact = ref.cantilever_frequencies_hz(2, p["EI_Nm2"], p["mass_per_length_kg_m"], p["length_m"],
                                              p["tip_mass_kg"], p["tip_inertia_kgm2"])
        errors.append(np.abs(bending[:2] / exact - 1.0))
    errors = np.array(errors)  # (4 discretisations, 2 modes)
    assert np.all(errors[-1] < 5e-3), errors
    assert np.all(np.diff(errors, axis=0) < 0), f"error not decreasing with refinement: {errors}"


@pytest.mark.parametrize("mu", [0.0, 1.0])
def test_cantilever_axial_frequencies(mu):
    """Locked base and joint: axial modes vs the clamped-free bar with tip mass (kL tan kL = 1/mu).

    Linear consistent-mass bar elements over-estimate omega_n by ~(k_n h)^2 / 24: at 8 elements
    0.16 % for mode 1 and 1.4 % for mode 2 without tip mass. Tolerances: 1 % on mode 1 (the
    acceptance) and 2 % on mode 2 (the element's own error is 1.4 %); mode 1 must converge.
    """
    errs = []
    for n in (2, 4, 8):
        robot, _ = one_link_robot(n, tip_mass=mu * 0.5)
        p = robot.link_properties(0)
        _, axial = clamped_modes(robot, n)
        assert len(axial) == n
        exact = ref.axial_clamped_free_frequencies_hz(2, p["EA_N"], p["mass_per_length_kg_m"], p["length_m"],
                                                      p["tip_mass_kg"])
        errs.append(abs(axial[0] / exact[0] - 1.0))
    assert errs[-1] < 1e-2, errs
    assert abs(axial[1] / exact[1] - 1.0) < 2e-2
    assert errs[0] > errs[1] > errs[2], errs


def test_link_properties_match_config():
    """EI, EA from the cross-section (independent formulas) and the other link data as configured.

    solid circle A = pi d^2/4, I = pi d^4/64; tube A = pi (do^2 - di^2)/4, I = pi (do^4 - di^4)/64,
    di = do - 2 t; custom: as given. rtol 1e-12: same closed forms, round-off only.
    """
    for name in CONFIGS + (ONE_LINK,):
        d = config_dict(name)
        robot = FlexibleSpaceRobot(load_config(d))
        assert robot.n_links == len(d["robot"]["links"])
        for i, lk in enumerate(d["robot"]["links"]):
            cs = lk["cross_section"]
            if cs["shape"] == "solid_circle":
                A, I = math.pi * cs["diameter_m"] ** 2 / 4, math.pi * cs["diameter_m"] ** 4 / 64
            elif cs["shape"] == "tube":
                do, di = cs["outer_diameter_m"], cs["outer_diameter_m"] - 2 * cs["wall_thickness_m"]
                A, I = math.pi * (do**2 - di**2) / 4, math.pi * (do**4 - di**4) / 64
            else:
                A, I = cs["area_m2"], cs["second_moment_m4"]
            p = robot.link_properties(i)
            E = lk["youngs_modulus_Pa"]
            assert p["EI_Nm2"] == pytest.approx(E * I, rel=1e-12)
            assert p["EA_N"] == pytest.approx(E * A, rel=1e-12)
            for key in ("length_m", "mass_per_length_kg_m", "tip_mass_kg", "tip_inertia_kgm2", "joint_armature_kgm2"):
                assert p[key] == pytest.approx(float(lk.get(key, 0.0)), rel=1e-15, abs=0.0)


# ============================================================================================
# b. Rigid limit
# ============================================================================================
def rigid_args(name: str, robot: FlexibleSpaceRobot):
    base = config_dict(name)["robot"]["base"]
    links = [robot.link_properties(i) for i in range(robot.n_links)]
    return dict(base_mass=base["mass_kg"], base_inertia=base["inertia_kgm2"], mount_xy=base["joint1_mount_m"],
                links=links)


def random_rigid_state(robot, rng):
    q = np.zeros(robot.n_dof)
    qd = np.zeros(robot.n_dof)
    q[0:2] = rng.uniform(-3, 3, 2)
    q[2] = rng.uniform(-math.pi, math.pi)
    q[robot.joint_slice] = rng.uniform(-math.pi, math.pi, robot.n_links)
    nr = 3 + robot.n_links
    qd[:nr] = rng.uniform(-1, 1, nr)
    return q, qd


@pytest.mark.parametrize("n_elements", [None, 3])
@pytest.mark.parametrize("name", CONFIGS)
def test_rigid_limit_mass_matrix_and_momentum(name, n_elements):
    """Undeformed links: the base/joint block of M and the momentum equal the rigid chain's.

    Exact in exact arithmetic for any number of elements (the consistent mass integrates the
    uniform rod exactly), so 1e-10 relative to max|M| is round-off headroom only.
    """
    robot = robot_for(name, n_elements)
    args = rigid_args(name, robot)
    nr = 3 + robot.n_links
    rng = np.random.default_rng(7)
    for _ in range(10):
        q, qd = random_rigid_state(robot, rng)
        M = robot.mass_matrix(q)
        M_rigid = ref.rigid_chain_mass_matrix(q=q[:nr], **args)
        np.testing.assert_allclose(M[:nr, :nr], M_rigid, rtol=0, atol=1e-10 * np.abs(M_rigid).max())
        p_model = np.asarray(robot.momentum(q, qd), dtype=float)
        p_rigid = np.array(ref.rigid_chain_momentum(q=q[:nr], qd=qd[:nr], **args))
        scale = np.abs(M_rigid).max() * np.abs(qd).sum() * (1 + np.abs(q[:2]).sum())
        np.testing.assert_allclose(p_model, p_rigid, rtol=0, atol=1e-10 * scale)


def test_rigid_limit_zero_momentum_closed_form():
    """REFERENCES.md rigid check through the model: one link, joint at the base CoM, flex rates 0.

    theta0_dot / q_dot = -(I1 + mu l1^2) / (I0 + I1 + mu l1^2) from the momentum rows of the model's
    M restricted to (x0, y0, theta0, theta1) with the flexible coordinates at rest and undeformed.
    """
    d = copy.deepcopy(ONE_LINK)
    d["robot"]["base"]["joint1_mount_m"] = [0.0, 0.0]
    d["robot"]["links"][0].update(tip_mass_kg=0.7, tip_inertia_kgm2=0.02, n_elements=2)
    robot = FlexibleSpaceRobot(load_config(d))
    q = np.zeros(robot.n_dof)
    q[:4] = [0.3, -0.2, 0.4, 1.1]
    M = robot.mass_matrix(q)
    qdot = 0.5
    qb = np.linalg.solve(M[:3, :3], -M[:3, 3] * qdot)
    lk = d["robot"]["links"][0]
    mr = lk["mass_per_length_kg_m"] * lk["length_m"]
    L, mt = lk["length_m"], lk["tip_mass_kg"]
    m1 = mr + mt
    l1 = (mr * L / 2 + mt * L) / m1
    I1 = mr * L**2 / 12 + mr * (L / 2 - l1) ** 2 + mt * (L - l1) ** 2 + lk["tip_inertia_kgm2"]
    m0, I0 = d["robot"]["base"]["mass_kg"], d["robot"]["base"]["inertia_kgm2"]
    assert qb[2] / qdot == pytest.approx(ref.zero_momentum_base_rate_ratio(m0, I0, m1, I1, l1), rel=1e-10)


# ============================================================================================
# c. Property tests
# ============================================================================================
PROPERTY_CASES = [("three_link", None), ("paper_2link", None), ("three_link", 3), ("paper_2link", 2)]
PROPERTY_SETTINGS = settings(
    derandomize=True, max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow]
)


def draw_state(data, name, n_elements):
    """Random state: joint angles in [-pi, pi], base pose, flex u ~ 1e-4 L, v ~ 2e-2 L, psi ~ 2e-2,
    velocities O(1)."""
    robot = robot_for(name, n_elements)
    counts = nodes_per_link(name, robot, n_elements)
    n = robot.n_dof
    unit = st.floats(-1.0, 1.0, allow_nan=False, allow_infinity=False)
    q = np.zeros(n)
    q[0:2] = data.draw(st.lists(st.floats(-5.0, 5.0), min_size=2, max_size=2), label="base xy")
    q[2] = data.draw(st.floats(-math.pi, math.pi), label="base angle")
    q[robot.joint_slice] = data.draw(
        st.lists(st.floats(-math.pi, math.pi), min_size=robot.n_links, max_size=robot.n_links), label="joints"
    )
    flex_unit = np.array(data.draw(st.lists(unit, min_size=3 * sum(counts), max_size=3 * sum(counts)), label="flex"))
    scales = []
    for link, c in enumerate(counts):
        L = robot.link_properties(link)["length_m"]
        scales += [1e-4 * L, 2e-2 * L, 2e-2] * c
    q[robot.flex_slice] = flex_unit * np.array(scales)
    qd = np.array(data.draw(st.lists(unit, min_size=n, max_size=n), label="qd"))
    return robot, counts, q, qd


def _mass_fd(robot, q, qd, h):
    """dM/dt along qd and the vector (1/2 qd^T dM/dq_i qd)_i by central differences."""
    n = robot.n_dof
    Mdot = (robot.mass_matrix(q + h * qd) - robot.mass_matrix(q - h * qd)) / (2 * h)
    dT = np.empty(n)
    for i in range(n):
        e = np.zeros(n)
        e[i] = h
        dT[i] = 0.5 * qd @ (robot.mass_matrix(q + e) - robot.mass_matrix(q - e)) @ qd / (2 * h)
    return Mdot, dT


@pytest.mark.parametrize("name, n_elements", PROPERTY_CASES)
@PROPERTY_SETTINGS
@given(data=st.data())
def test_property_inertial_terms(name, n_elements, data):
    """M SPD; c = Lagrangian vector of M; C qd = c; dM/dt - 2C skew; T; momentum from M qd.

    Finite differences with h = 1e-6: truncation ~h^2 * (third derivatives ~ |M|) ~ 1e-12
    relative; round-off ~ eps |qd|^T |M| |qd| / h, which enters as the absolute term. The
    relative tolerance 1e-6 (of the largest term of the Lagrangian vector) is the brief's; it is far
    above the FD noise and far below any real modelling error (a missing or wrong term is O(1)).
    """
    robot, counts, q, qd = draw_state(data, name, n_elements)
    n = robot.n_dof
    M = np.asarray(robot.mass_matrix(q))
    assert M.shape == (n, n)
    assert np.abs(M - M.T).max() <= 1e-13 * np.abs(M).max()
    np.linalg.cholesky(M)  # raises unless positive definite
    assert np.linalg.eigvalsh(M).min() > 1e-12 * np.abs(M).max()

    h = 1e-6
    Mdot, dT = _mass_fd(robot, q, qd, h)
    c_fd = Mdot @ qd - dT  # c_i = sum_jk (dM_ij/dq_k - 1/2 dM_jk/dq_i) qd_j qd_k
    c = np.asarray(robot.velocity_forces(q, qd))
    noise = 10 * EPS * (np.abs(qd) @ np.abs(M) @ np.abs(qd)) / h
    scale = max(np.abs(Mdot @ qd).max(), np.abs(dT).max())
    assert np.abs(c - c_fd).max() <= 1e-6 * scale + noise, (np.abs(c - c_fd).max(), scale, noise)

    C = np.asarray(robot.coriolis_matrix(q, qd))
    assert C.shape == (n, n)
    assert np.abs(C @ qd - c).max() <= 1e-12 * (np.abs(C) @ np.abs(qd)).max() + 1e-300
    S = Mdot - 2 * C
    skew_noise = 10 * EPS * np.abs(M).max() * np.abs(qd).sum() / h
    skew_scale = max(np.abs(Mdot).max(), np.abs(C).max())
    assert np.abs(S + S.T).max() <= 1e-6 * skew_scale + skew_noise

    T = robot.kinetic_energy(q, qd)
    assert T == pytest.approx(0.5 * qd @ M @ qd, rel=1e-12, abs=1e-14 * (np.abs(qd) @ np.abs(M) @ np.abs(qd)))

    g = M @ qd
    px, py, Lz = np.asarray(robot.momentum(q, qd), dtype=float)
    A = np.abs(M) @ np.abs(qd)
    assert abs(px - g[0]) <= 1e-12 * A[0] and abs(py - g[1]) <= 1e-12 * A[1]
    L_scale = A[2] + abs(q[0]) * A[1] + abs(q[1]) * A[0]
    assert abs(Lz - (g[2] + q[0] * py - q[1] * px)) <= 1e-12 * L_scale


@pytest.mark.parametrize("name, n_elements", PROPERTY_CASES)
@PROPERTY_SETTINGS
@given(data=st.data())
def test_property_elastic_terms(name, n_elements, data):
    """elastic_forces = grad strain_energy; stiffness_matrix = Jacobian of elastic_forces, symmetric.

    Central differences with h = 1e-7 (m or rad): the strain energy is at most quartic in the nodal
    coordinates, so truncation is ~(h / 2e-2)^2 ~ 1e-11 relative; round-off eps |V| / h. Block-wise
    relative tolerance 1e-6 (axial and bending scales differ by 1e4, see assert_blockwise_close).
    """
    robot, counts, q, _ = draw_state(data, name, n_elements)
    n = robot.n_dof
    types = coordinate_types(robot, counts)
    h = 1e-7
    V = robot.strain_energy(q)
    assert V >= 0.0
    f = np.asarray(robot.elastic_forces(q))
    K = np.asarray(robot.stiffness_matrix(q))
    assert f.shape == (n,) and K.shape == (n, n)
    grad = np.empty(n)
    jac = np.empty((n, n))
    for i in range(n):
        e = np.zeros(n)
        e[i] = h
        grad[i] = (robot.strain_energy(q + e) - robot.strain_energy(q - e)) / (2 * h)
        jac[:, i] = (np.asarray(robot.elastic_forces(q + e)) - np.asarray(robot.elastic_forces(q - e))) / (2 * h)
    # rigid coordinates do not strain the links (floating-frame formulation)
    rigid = types == "r"
    assert np.all(f[rigid] == 0.0) and np.all(K[rigid] == 0.0) and np.all(K[:, rigid] == 0.0)
    one = np.array(["-"])
    assert_blockwise_close(f[:, None], grad[:, None], types, one, 1e-6, 10 * EPS * abs(V) / h, "elastic force vs dV/dq")
    assert_blockwise_close(K, jac, types, types, 1e-6, 10 * EPS * np.abs(f).max() / h, "K vs d(elastic)/dq")
    assert_blockwise_close(K, K.T, types, types, 1e-12, 0.0, "K symmetry")


@pytest.mark.parametrize("name, n_elements", PROPERTY_CASES)
@PROPERTY_SETTINGS
@given(data=st.data())
def test_property_end_effector_jacobian(name, n_elements, data):
    """end_effector_jacobian = d end_effector / dq (central FD, h = 1e-6: truncation ~1e-12,
    round-off ~eps |r| / h ~ 1e-9 m per unit; tolerance 1e-7 absolute on entries of O(1) [m/m,
    m/rad, rad/rad])."""
    robot, _, q, _ = draw_state(data, name, n_elements)
    n = robot.n_dof
    J = np.asarray(robot.end_effector_jacobian(q))
    assert J.shape == (3, n)
    h = 1e-6
    J_fd = np.empty((3, n))
    for i in range(n):
        e = np.zeros(n)
        e[i] = h
        a = np.asarray(robot.end_effector(q + e), dtype=float)
        b = np.asarray(robot.end_effector(q - e), dtype=float)
        d = a - b
        d[2] = wrap(d[2])
        J_fd[:, i] = d / (2 * h)
    assert np.abs(J - J_fd).max() < 1e-7, np.abs(J - J_fd).max()


def test_end_effector_at_rigid_configuration():
    """Undeformed: the end effector is the tip of the rigid chain, angle = theta0 + sum theta_i."""
    for name in CONFIGS:
        robot = robot_for(name)
        rng = np.random.default_rng(3)
        for _ in range(5):
            q, _ = random_rigid_state(robot, rng)
            x, y, ang = np.asarray(robot.end_effector(q), dtype=float)
            tip_body = ref.rigid_chain_bodies(q=q[: 3 + robot.n_links], **rigid_args(name, robot))[-1]
            assert np.hypot(x - tip_body[2][0], y - tip_body[2][1]) < 1e-12
            assert abs(wrap(ang - (q[2] + q[robot.joint_slice].sum()))) < 1e-12
            # point_on_link at the last link's tip is the end effector
            last = robot.n_links - 1
            pt = np.asarray(robot.point_on_link(q, last, robot.link_properties(last)["length_m"]), dtype=float)
            assert np.hypot(pt[0] - x, pt[1] - y) < 1e-12


def test_joint1_position_is_the_first_link_root_on_the_deformed_arm():
    """The shoulder by its closed form (base position + rotated mount) is ``point_on_link(q, 0, 0)``
    bit for bit, deformed links included: the clamped root does not move with the link's nodes."""
    for name in CONFIGS:
        robot = robot_for(name)
        rng = np.random.default_rng(5)
        for _ in range(5):
            q = rng.uniform(-0.05, 0.05, robot.n_dof)  # every flexible coordinate deflected
            q[0:2] = rng.uniform(-3, 3, 2)
            q[2] = rng.uniform(-math.pi, math.pi)
            q[robot.joint_slice] = rng.uniform(-math.pi, math.pi, robot.n_links)
            np.testing.assert_array_equal(robot.joint1_position(q), robot.point_on_link(q, 0, 0.0))


# ============================================================================================
# d. Conservation
# ============================================================================================
@pytest.fixture(scope="module")
def three_link_manoeuvre():
    """One 5 s smooth-torque run of three_link on both integrators (shared by d and e)."""
    robot = robot_for("three_link")
    q0, qd0 = moving_initial_state(robot, seed=1)
    tau = smooth_torque(robot.n_links, TORQUE_AMPLITUDE["three_link"], seed=11)
    dt = config_dict("three_link")["simulation"]["dt_s"]
    fast = simulate(robot, q0, qd0, REF_T_MANOEUVRE, dt, torque=tau)
    slow = simulate(robot, q0, qd0, REF_T_MANOEUVRE, dt, torque=tau, method="reference")
    return robot, fast, slow


def _check_result_shape(res, robot, t_final, dt):
    n_rows = int(round(t_final / dt)) + 1
    assert np.asarray(res.t).shape == (n_rows,)
    assert np.asarray(res.q).shape == (n_rows, robot.n_dof)
    assert np.asarray(res.qd).shape == (n_rows, robot.n_dof)
    np.testing.assert_allclose(res.t, dt * np.arange(n_rows), rtol=0, atol=1e-9 * t_final)


def _assert_momentum_conserved(robot, res, rel_tol):
    P = momentum_history(robot, res.q, res.qd)
    sp, sL = momentum_scales(robot, res.q, res.qd)
    assert sp > 1e-3 and sL > 1e-3, "the test needs a nonzero momentum scale"
    dp = np.abs(P[:, :2] - P[0, :2]).max()
    dL = np.abs(P[:, 2] - P[0, 2]).max()
    assert dp <= rel_tol * sp, f"linear momentum drift {dp:.3e} > {rel_tol:g} * {sp:.3e}"
    assert dL <= rel_tol * sL, f"angular momentum drift {dL:.3e} > {rel_tol:g} * {sL:.3e}"


@pytest.mark.parametrize("name", CONFIGS)
def test_momentum_conserved_default_integrator(name):
    """Free floating, internal joint torques only, 10 s at the config dt: p and L_z constant.

    Tolerance 1e-6 of the momentum scale (momentum_scales): the acceptance criterion. The exact
    equations conserve both; the implicit midpoint rule keeps these first integrals up to its
    Newton tolerance, so any drift above 1e-6 is a modelling or integration bug.
    """
    robot = robot_for(name)
    dt = config_dict(name)["simulation"]["dt_s"]
    q0, qd0 = moving_initial_state(robot, seed=2)
    tau = smooth_torque(robot.n_links, TORQUE_AMPLITUDE[name], seed=21)
    res = simulate(robot, q0, qd0, 10.0, dt, torque=tau)
    _check_result_shape(res, robot, 10.0, dt)
    assert np.all(np.isfinite(res.q)) and np.all(np.isfinite(res.qd))
    np.testing.assert_array_equal(res.q[0], q0)
    np.testing.assert_array_equal(res.qd[0], qd0)
    assert np.abs(res.q[-1][robot.joint_slice] - q0[robot.joint_slice]).max() > 1e-2, "torques must move the arm"
    _assert_momentum_conserved(robot, res, 1e-6)


@pytest.mark.slow
def test_momentum_conserved_reference_three_link(three_link_manoeuvre):
    """Reference path (DOP853, rtol 1e-11), 5 s: drift within 1e-9 of scale (the acceptance)."""
    robot, _, slow = three_link_manoeuvre
    _check_result_shape(slow, robot, REF_T_MANOEUVRE, config_dict("three_link")["simulation"]["dt_s"])
    _assert_momentum_conserved(robot, slow, 1e-9)


@pytest.mark.slow
def test_momentum_conserved_reference_paper_2link():
    """Reference path on the stiff paper_2link, kept to 0.2 s for wall time: drift within 1e-9."""
    robot = robot_for("paper_2link")
    dt = config_dict("paper_2link")["simulation"]["dt_s"]
    q0, qd0 = moving_initial_state(robot, seed=3)
    tau = smooth_torque(robot.n_links, TORQUE_AMPLITUDE["paper_2link"], seed=31)
    res = simulate(robot, q0, qd0, REF_T_MOMENTUM_PAPER, dt, torque=tau, method="reference")
    _assert_momentum_conserved(robot, res, 1e-9)


def _energy_run(name, t_final, method):
    robot = robot_for(name, undamped=True)
    counts = nodes_per_link(name, robot, None)
    q0, qd0 = deformed_initial_state(robot, counts)
    dt = config_dict(name)["simulation"]["dt_s"]
    res = simulate(robot, q0, qd0, t_final, dt, method=method)
    E = energy_history(robot, res.q, res.qd)
    return robot, res, E


@pytest.mark.slow
@pytest.mark.parametrize("name", CONFIGS)
def test_energy_conserved_default_integrator(name):
    """No torque, no damping, 20 s from a 3e-3 L tip deflection of every link: T + V constant.

    Tolerance 1e-4 of the initial energy (acceptance): the midpoint rule conserves the quadratic
    part of the energy exactly and keeps the error of the non-quadratic part bounded (O(dt^2)).
    The run must show real elastic motion (the strain energy is exchanged with kinetic energy).
    """
    robot, res, E = _energy_run(name, 20.0, None)
    V = np.array([robot.strain_energy(q) for q in res.q])
    assert E[0] > 0 and V[0] == pytest.approx(E[0])
    assert V.min() < 0.9 * V[0], "the elastic energy must oscillate"
    assert np.abs(E - E[0]).max() <= 1e-4 * E[0], np.abs(E - E[0]).max() / E[0]


@pytest.mark.slow
@pytest.mark.parametrize("name", CONFIGS)
def test_energy_conserved_reference(name):
    """Reference path, same start, short (wall time): T + V within 1e-8 of the initial energy."""
    _, _, E = _energy_run(name, REF_T_ENERGY[name], "reference")
    assert np.abs(E - E[0]).max() <= 1e-8 * E[0], np.abs(E - E[0]).max() / E[0]


# ============================================================================================
# e. Fast vs reference
# ============================================================================================
@pytest.mark.slow
def test_fast_matches_reference_end_effector(three_link_manoeuvre):
    """three_link, 5 s smooth manoeuvre: AVF end effector within 1 mm of the reference's.

    1 mm is the acceptance; a second-order method at dt = 1 ms on motions of ~1 Hz has a relative
    phase error ~ (omega dt)^2 / 12 ~ 1e-6, i.e. micrometres over metres of travel, while the
    elastic vibration it may not resolve (kHz axial modes) has sub-micrometre amplitude.
    """
    robot, fast, slow = three_link_manoeuvre
    ee_f = np.array([np.asarray(robot.end_effector(q), dtype=float) for q in fast.q])
    ee_s = np.array([np.asarray(robot.end_effector(q), dtype=float) for q in slow.q])
    travel = np.hypot(*(ee_s[:, :2] - ee_s[0, :2]).T).max()
    assert travel > 0.05, "the manoeuvre must move the end effector"
    err = np.hypot(*(ee_f[:, :2] - ee_s[:, :2]).T)
    assert err.max() < 1e-3, f"max end-effector difference {err.max():.3e} m"


# ============================================================================================
# f. Fixed and prescribed coordinates, divergence
# ============================================================================================
@pytest.mark.parametrize("method", ["avf", "reference"])
def test_prescribed_joint_with_fixed_base(method):
    """Base fixed, joint 1 prescribed theta(t) = theta_init + A sin(w t): the joint follows exactly
    (1e-12: it is imposed, not integrated), the base does not move at all, and the flexible tip of
    link 1 responds to the joint acceleration A w^2 ~ 1.8 rad/s^2 (static estimate of the tip
    deflection ~ (m_tip + ...) a L^3 / (3 EI) ~ mm; asserted > 0.1 mm)."""
    name = "three_link"
    robot = robot_for(name)
    counts = nodes_per_link(name, robot, None)
    q0, qd0 = robot.zero_state()
    q0, qd0 = np.array(q0, dtype=float), np.array(qd0, dtype=float)
    j1 = robot.joint_slice.start
    A, w = 0.2, 2 * math.pi * 0.5
    th0 = q0[j1]

    def theta(t):
        return th0 + A * math.sin(w * t), A * w * math.cos(w * t), -A * w * w * math.sin(w * t)

    qd0[j1] = theta(0.0)[1]
    T = 2.0 if method == "avf" else 0.2
    dt = 1e-3
    res = simulate(robot, q0, qd0, T, dt, fixed=[0, 1, 2], prescribed={j1: theta}, method=method)
    t = np.asarray(res.t)
    want = np.array([theta(tk) for tk in t])
    assert np.abs(res.q[:, j1] - want[:, 0]).max() <= 1e-12
    assert np.abs(res.qd[:, j1] - want[:, 1]).max() <= 1e-12
    assert np.all(res.q[:, :3] == q0[:3]) and np.all(res.qd[:, :3] == 0.0)
    v_tip = res.q[:, flex_index(robot, counts, 0, counts[0], 1)]
    assert np.all(np.isfinite(res.q))
    assert np.abs(v_tip).max() > (1e-4 if method == "avf" else 1e-6)


@pytest.mark.parametrize("method", ["avf", "reference"])
def test_divergence_is_reported_with_time(method):
    """A torque turning NaN at t = 0.05 s must raise, and the message must name that time."""
    robot = robot_for("paper_2link")
    q0, qd0 = robot.zero_state()

    def tau(t, *_):
        return np.full(robot.n_links, np.nan if t > 0.0495 else 0.1)

    with pytest.raises(Exception) as info:
        simulate(robot, q0, qd0, 0.2, 1e-3, torque=tau, method=method)
    assert re.search(r"0\.05\b|0\.050", str(info.value)), str(info.value)
