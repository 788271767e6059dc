"""``FlexibleSpaceRobot``: the planar free-floating robot with flexible links (paper section II).

A rigid base satellite (x0, y0, theta0) carries a serial chain of Euler-Bernoulli links
joined by revolute joints whose axes are all parallel to the base z axis, so the motion
stays in the base's plane and the paper's six base coordinates reduce exactly to three.
Coordinates, kinematics and the Lagrange equations (eq. 2) are documented in
``parameters.py`` and ``equations.py``; this class is the public face. Every method
evaluates the compiled kernel; ``backend="numpy"`` evaluates the readable equations
instead (slow, for reading and cross-checking). The constructor picks the evaluator once
(``backends.py``); the methods validate their inputs and forward to it.

One entry point for both models: ``FlexibleSpaceRobot(config)`` with a ``SpatialConfig`` (a file
with ``model: spatial``, e.g. ``load_config("seven_dof")``) or its ``SpatialRobotConfig`` returns a
``spatial.robot.SpatialFlexibleSpaceRobot`` instead (``__new__``; the spatial class is no subclass,
so Python does not run this class's ``__init__`` on it). Nothing else here knows the spatial model.
"""
from __future__ import annotations

import dataclasses
import functools
from collections.abc import Iterable, Sequence

import numpy as np
import scipy.linalg

from flexcapture_env.config import Config, RobotConfig, SpatialConfig, SpatialRobotConfig
from flexcapture_env.model import _kernel, equations
from flexcapture_env.model.backends import NumbaBackend, NumpyBackend
from flexcapture_env.model.parameters import N_BASE, NODE_DOF, RobotParameters
from flexcapture_env.model.validation import as_finite_vector

#: names accepted by ``backend=``
BACKENDS = ("numba", "numpy")


class FlexibleSpaceRobot:
    """Free-floating planar space robot with flexible links.

    :param config: a ``Config`` from ``load_config`` (or its ``RobotConfig``).
    :param n_elements: finite elements per link, overriding the config for every link.
    :param backend: ``"numba"`` (compiled kernel, default) or ``"numpy"`` (readable equations).

    ``evaluator`` is the ``backends.NumbaBackend`` or ``backends.NumpyBackend`` chosen here; ``fpar``,
    ``ipar`` the packed parameters the compiled kernels take (``RobotParameters.packed``).
    """

    def __new__(cls, config=None, *args, **kwargs):
        """A ``SpatialFlexibleSpaceRobot(config, *args, **kwargs)`` for a spatial config (module
        docstring), else a new planar robot (``__init__`` builds it). ``config=None`` only for
        ``object.__new__``-style copies (pickle)."""
        if cls is FlexibleSpaceRobot and isinstance(config, (SpatialConfig, SpatialRobotConfig)):
            from flexcapture_env.spatial.robot import SpatialFlexibleSpaceRobot  # it imports the planar model

            return SpatialFlexibleSpaceRobot(config, *args, **kwargs)
        return super().__new__(cls)

    def __init__(self, config: Config | RobotConfig, n_elements: int | None = None, backend: str = "numba"):
        robot_cfg = config.robot if isinstance(config, Config) else config
        if not isinstance(robot_cfg, RobotConfig):
            raise TypeError(f"config must be a Config or RobotConfig, got {type(config).__name__}")
        if backend not in BACKENDS:
            raise ValueError(f"backend must be 'numba' or 'numpy', got {backend!r}")
        self.config = config
        self.robot_config = robot_cfg
        self.params = RobotParameters.from_config(robot_cfg, n_elements)
        self.backend = backend
        self.fpar, self.ipar = self.params.packed()
        self.damping = _kernel.damping_matrix(self.fpar, self.ipar)
        self.evaluator = self._make_evaluator()

    def _make_evaluator(self) -> NumbaBackend | NumpyBackend:
        """The object every evaluation goes to, for ``self.backend`` and the current parameters."""
        if self.backend == "numba":
            return NumbaBackend(self.params, self.fpar, self.ipar, self._hand_angle_row)
        return NumpyBackend(self.params)

    def with_payload(self, mass_kg: float, inertia_kgm2: float, offset_m) -> FlexibleSpaceRobot:
        """A copy of this robot whose hand rigidly holds a payload (a grasped target): mass [kg],
        inertia about its centre of mass [kg m^2], centre-of-mass offset (x, y) [m] in the frame of
        the last tip body (the hand frame of ``end_effector``)."""
        offset = tuple(float(x) for x in np.asarray(offset_m, dtype=float).reshape(2))
        if not (mass_kg >= 0 and inertia_kgm2 >= 0 and np.all(np.isfinite(offset))):
            raise ValueError(f"payload needs mass >= 0, inertia >= 0 and a finite offset, got "
                             f"{mass_kg}, {inertia_kgm2}, {offset}")
        other = object.__new__(FlexibleSpaceRobot)
        other.__dict__.update(self.__dict__)
        other.params = dataclasses.replace(self.params, payload_mass_kg=float(mass_kg),
                                           payload_inertia_kgm2=float(inertia_kgm2), payload_offset_m=offset)
        other.fpar, other.ipar = other.params.packed()
        other.evaluator = other._make_evaluator()
        return other

    # ----------------------------------------------------------------- layout
    @property
    def n_dof(self) -> int:
        return self.params.n_dof

    @property
    def n_links(self) -> int:
        return self.params.n_links

    @property
    def n_joints(self) -> int:
        return self.params.n_links

    @property
    def base_slice(self) -> slice:
        """x0 [m], y0 [m], theta0 [rad]."""
        return slice(0, N_BASE)

    @property
    def joint_slice(self) -> slice:
        """theta_1 .. theta_n [rad]."""
        return slice(N_BASE, N_BASE + self.n_links)

    @property
    def flex_slice(self) -> slice:
        """Nodal coordinates (u [m], v [m], psi [rad]) of all links."""
        return slice(N_BASE + self.n_links, self.n_dof)

    def link_flex_slice(self, link: int) -> slice:
        start = int(self.params.flex_offset[self._check_link(link)])
        return slice(start, start + NODE_DOF * int(self.params.n_elements[link]))

    def tip_indices(self, link: int) -> tuple[int, int, int]:
        """Indices in q of (u, v, psi) of the tip node of ``link``."""
        i = self.params.tip_node_index(self._check_link(link))
        return i, i + 1, i + 2

    def link_properties(self, i: int) -> dict:
        p = self.params
        i = self._check_link(i)
        return {
            "length_m": float(p.length_m[i]),
            "mass_per_length_kg_m": float(p.mass_per_length_kg_m[i]),
            "EI_Nm2": float(p.EI_Nm2[i]),
            "EA_N": float(p.EA_N[i]),
            "tip_mass_kg": float(p.tip_mass_kg[i]),
            "tip_inertia_kgm2": float(p.tip_inertia_kgm2[i]),
            "joint_armature_kgm2": float(p.joint_armature_kgm2[i]),
            "n_elements": int(p.n_elements[i]),
        }

    @property
    def total_mass_kg(self) -> float:
        p = self.params
        return float(p.base_mass_kg + np.sum(p.mass_per_length_kg_m * p.length_m) + np.sum(p.tip_mass_kg)
                     + p.payload_mass_kg)

    def zero_state(self) -> tuple[np.ndarray, np.ndarray]:
        """(q, qd): base at the origin, joints at the config's initial angles, links undeformed, at rest."""
        q = np.zeros(self.n_dof)
        q[self.joint_slice] = self.robot_config.initial_joint_angles_rad
        return q, np.zeros(self.n_dof)

    # ------------------------------------------------------------- dynamics
    def _q(self, q: Iterable[float], name: str = "q") -> np.ndarray:
        return as_finite_vector(q, self.n_dof, name)

    def _check_link(self, link: int) -> int:
        if not 0 <= int(link) < self.n_links:
            raise ValueError(f"link must be in 0..{self.n_links - 1}, got {link}")
        return int(link)

    def mass_matrix(self, q) -> np.ndarray:
        """M(q), symmetric positive definite (n_dof, n_dof) [kg, kg m, kg m^2]."""
        return self.evaluator.mass_matrix(self._q(q))

    def velocity_forces(self, q, qd) -> np.ndarray:
        """Coriolis and centrifugal vector c(q, qd) = C(q, qd) qd of eq. 2."""
        return self.evaluator.velocity_forces(self._q(q), self._q(qd, "qd"))

    def coriolis_matrix(self, q, qd) -> np.ndarray:
        """C(q, qd) with C qd = c and dM/dt - 2C skew-symmetric."""
        return self.evaluator.coriolis_matrix(self._q(q), self._q(qd, "qd"))

    def kinetic_energy_gradient(self, q, qd) -> np.ndarray:
        """dT/dq at fixed qd."""
        return self.evaluator.kinetic_energy_gradient(self._q(q), self._q(qd, "qd"))

    def elastic_forces(self, q) -> np.ndarray:
        """dV/dq: gradient of the strain energy (geometric stiffening included when on) [N, N m]."""
        return self.evaluator.elastic_forces(self._q(q))

    def stiffness_matrix(self, q) -> np.ndarray:
        """Tangent stiffness d^2 V/dq^2 (the Jacobian of ``elastic_forces``)."""
        return self.evaluator.stiffness_matrix(self._q(q))

    def damping_forces(self, qd) -> np.ndarray:
        """Structural damping D qd, D = beta K_0 on the flexible coordinates."""
        return self.damping @ self._q(qd, "qd")

    def strain_energy(self, q) -> float:
        """V(q) [J]."""
        return self.evaluator.strain_energy(self._q(q))

    def kinetic_energy(self, q, qd) -> float:
        """T = 1/2 qd^T M qd [J]."""
        qd = self._q(qd, "qd")
        return float(0.5 * qd @ self.mass_matrix(q) @ qd)

    def momentum(self, q, qd) -> np.ndarray:
        """(p_x [kg m/s], p_y [kg m/s], L_z [kg m^2/s]) of the whole system about the inertial origin (eq. 3-4)."""
        return self.evaluator.momentum(self._q(q), self._q(qd, "qd"))

    def generalized_forces(self, q, tau=None, f_ee=None, f_base=None) -> np.ndarray:
        """Q of eq. 2: [F_base; tau; 0] + J_ee^T F_h.

        :param tau: joint torques (n_joints,) [N m].
        :param f_ee: force on the end-effector (f_x, f_y) [N] or wrench (f_x, f_y, m_z) [N, N m].
        :param f_base: force/torque on the base centre of mass (F_x, F_y, M_z) [N, N m].
        """
        Q = np.zeros(self.n_dof)
        if tau is not None:
            tau = np.asarray(tau, dtype=float)
            if tau.shape != (self.n_joints,):
                raise ValueError(f"tau must have shape ({self.n_joints},), got {tau.shape}")
            Q[self.joint_slice] = tau
        if f_base is not None:
            f_base = np.asarray(f_base, dtype=float)
            if f_base.shape != (3,):
                raise ValueError(f"f_base must have shape (3,), got {f_base.shape}")
            Q[self.base_slice] += f_base
        if f_ee is not None:
            f_ee = np.asarray(f_ee, dtype=float)
            if f_ee.shape not in ((2,), (3,)):
                raise ValueError(f"f_ee must have shape (2,) or (3,), got {f_ee.shape}")
            J = self.end_effector_jacobian(q)
            Q += J[: f_ee.shape[0]].T @ f_ee
        return Q

    def forward_dynamics(self, q, qd, tau=None, f_ee=None, f_base=None) -> np.ndarray:
        """qdd from eq. 2: M qdd = Q - c - dV/dq - D qd."""
        q, qd = self._q(q), self._q(qd, "qd")
        Q = self.generalized_forces(q, tau, f_ee, f_base)
        M, c = self.evaluator.mass_matrix_and_velocity_forces(q, qd)
        rhs = Q - c - self.elastic_forces(q) - self.damping @ qd
        return scipy.linalg.solve(M, rhs, assume_a="pos")

    # ----------------------------------------------------------- kinematics
    def end_effector(self, q) -> np.ndarray:
        """(x [m], y [m], angle [rad]) of the tip frame of the last link."""
        return self.evaluator.end_effector(self._q(q))

    def end_effector_jacobian(self, q) -> np.ndarray:
        """d(x, y, angle)/dq, shape (3, n_dof)."""
        return self.end_effector_state(q, np.zeros(self.n_dof))[1]

    def end_effector_state(self, q, qd):
        """(pose (3,), J (3, n_dof), dJ/dt (3, n_dof)) of the end-effector."""
        return self.evaluator.end_effector_state(self._q(q), self._q(qd, "qd"))

    @functools.cached_property
    def _hand_angle_row(self) -> np.ndarray:
        """d(hand angle)/dq: constant (base attitude, joints, tip slopes)."""
        row = equations._angle_row(self.params, self.n_links - 1)
        row.flags.writeable = False
        return row

    def point_on_link(self, q, link: int, s: float) -> np.ndarray:
        """(x, y) [m] of the material point at arc length s in [0, L_link] on the deformed link."""
        link = self._check_link(link)
        L = self.params.length_m[link]
        if not 0.0 <= s <= L:
            raise ValueError(f"s must be in [0, {L}] m for link {link}, got {s}")
        return equations.point_on_link(self.params, self._q(q), link, float(s))

    def joint1_position(self, q) -> np.ndarray:
        """(x, y) [m] of joint 1, the shoulder: ``point_on_link(q, 0, 0.0)`` without the chain walk."""
        return equations.joint1_position(self.params, self._q(q))

    def link_shape(self, q, link: int, n_points: int = 20) -> np.ndarray:
        """(n_points, 2) points along the deformed link, from its joint to its tip."""
        return np.array([self.point_on_link(q, link, s) for s in np.linspace(0, self.params.length_m[link], n_points)])

    # ------------------------------------------------- free-floating kinematics
    def generalized_jacobian(self, q, include_flex: bool = False, rows: int = 3):
        """Generalized Jacobian J* (rows, n_joints) of the end-effector under zero momentum
        (Umetani & Yoshida 1989), rows x [m], y [m] (and the hand angle [rad] for rows=3) per rad of joint motion;
        with ``include_flex`` the tuple (J*, J*_f), J*_f (rows, n_flex) its flexible part, so that
        x_ee_dot = J* theta_dot + J*_f q_f_dot. ``rows``: 2 (position) or 3 (position and hand
        angle). Equations: ``flexcapture_env.model.momentum``."""
        if rows not in (2, 3):
            raise ValueError(f"rows must be 2 (x, y) or 3 (x, y, angle), got {rows!r}")
        _, _, J_star, J_star_f = self.evaluator.free_floating_maps(self._q(q))
        if not include_flex:
            return J_star[:rows]
        return J_star[:rows], J_star_f[:rows]

    def base_velocity(self, q, qd_joint, qd_flex=None, momentum=None) -> np.ndarray:
        """Base velocity (x0_dot [m/s], y0_dot [m/s], theta0_dot [rad/s]) of eq. 5-6.

        :param qd_joint: joint rates (n_joints,) [rad/s].
        :param qd_flex: flexible rates (n_flex,) [m/s, rad/s]; zero (rigid) if None.
        :param momentum: (p_x [kg m/s], p_y [kg m/s], L_z [kg m^2/s]) about the inertial origin;
            zero (the paper's case) if None. Non-zero momentum adds M_bb^-1 h_b (module docstring
            of ``flexcapture_env.model.momentum``).
        """
        q = self._q(q)
        n_flex = self.flex_slice.stop - self.flex_slice.start
        qd_joint = as_finite_vector(qd_joint, self.n_joints, "qd_joint")
        qd_flex = np.zeros(n_flex) if qd_flex is None else as_finite_vector(qd_flex, n_flex, "qd_flex")
        M = self.mass_matrix(q)
        b, j, f = self.base_slice, self.joint_slice, self.flex_slice
        h = -(M[b, j] @ qd_joint + M[b, f] @ qd_flex)
        if momentum is not None:
            p_x, p_y, L_z = as_finite_vector(momentum, 3, "momentum")
            h = h + np.array([p_x, p_y, L_z - q[0] * p_y + q[1] * p_x])
        return scipy.linalg.solve(M[b, b], h, assume_a="pos")

    # ------------------------------------------------------------ modal
    def _free_indices(self, fixed: Sequence[int] | None) -> np.ndarray:
        fixed = [] if fixed is None else [int(i) for i in fixed]
        for i in fixed:
            if not 0 <= i < self.n_dof:
                raise ValueError(f"fixed index {i} out of range 0..{self.n_dof - 1}")
        return np.array([i for i in range(self.n_dof) if i not in set(fixed)], dtype=int)

    def modal_analysis(self, q, fixed: Sequence[int] | None = None):
        """Natural frequencies [Hz] (ascending) and mode shapes (n_dof, k) of the arm linearised about
        the static configuration q (at rest), with the coordinates in ``fixed`` held at their values.

        Solves K_T v = omega^2 M v on the free coordinates; rigid-body modes appear as 0 Hz.
        Mode shapes are M-normalised and zero at the fixed coordinates.
        """
        q = self._q(q)
        free = self._free_indices(fixed)
        M = self.mass_matrix(q)[np.ix_(free, free)]
        K = self.stiffness_matrix(q)[np.ix_(free, free)]
        K = 0.5 * (K + K.T)
        lam, vec = scipy.linalg.eigh(K, M)
        omega = np.sqrt(np.clip(lam, 0.0, None))
        modes = np.zeros((self.n_dof, len(free)))
        modes[free] = vec
        return omega / (2 * np.pi), modes

    def natural_frequencies(self, q, fixed: Sequence[int] | None = None) -> np.ndarray:
        """Natural frequencies [Hz], ascending; see ``modal_analysis``."""
        return self.modal_analysis(q, fixed)[0]

    def locked_arm_indices(self) -> list[int]:
        """Base and joint coordinates: ``fixed=`` for the modes of the arm with base and joints locked."""
        return list(range(N_BASE + self.n_links))
