"""``FlexibleSpaceRobot``: the planar free-floating robot with flexible links (paper section II).

A rigid base satellite (x0, y0, theta0) carries a serial chain of Euler-Bernoulli links
joined by revolute joints whose axes are all parallel to the base z axis, so the motion
stays in the base's plane and the paper's six base coordinates reduce exactly to three.
Coordinates, kinematics and the Lagrange equations (eq. 2) are documented in
``parameters.py`` and ``equations.py``; this class is the public face. Every method
evaluates the compiled kernel; ``backend="numpy"`` evaluates the readable equations
instead (slow, for reading and cross-checking).
"""
from __future__ import annotations

import dataclasses
import functools
from typing import Iterable, Sequence

import numpy as np
import scipy.linalg

from flexcapture_env.config import Config, RobotConfig
from flexcapture_env.model import _kernel, equations
from flexcapture_env.model.parameters import N_BASE, NODE_DOF, RobotParameters
from flexcapture_env.model.validation import as_finite_vector

_WANT_M, _WANT_C, _WANT_DTDQ, _WANT_MOMENTUM, _WANT_CORIOLIS = 1, 2, 4, 8, 16


class FlexibleSpaceRobot:
    """Free-floating planar space robot with flexible links.

    :param config: a ``Config`` from ``load_config`` (or its ``RobotConfig``).
    :param n_elements: finite elements per link, overriding the config for every link.
    :param backend: ``"numba"`` (compiled kernel, default) or ``"numpy"`` (readable equations).
    """

    def __init__(self, config: Config | RobotConfig, n_elements: int | None = None, backend: str = "numba"):
        robot_cfg = config.robot if isinstance(config, Config) else config
        if not isinstance(robot_cfg, RobotConfig):
            raise TypeError(f"config must be a Config or RobotConfig, got {type(config).__name__}")
        if backend not in ("numba", "numpy"):
            raise ValueError(f"backend must be 'numba' or 'numpy', got {backend!r}")
        self.config = config
        self.robot_config = robot_cfg
        self.params = RobotParameters.from_config(robot_cfg, n_elements)
        self.backend = backend
        self.fpar, self.ipar = self.params.packed()
        self.damping = _kernel.damping_matrix(self.fpar, self.ipar)

    def with_payload(self, mass_kg: float, inertia_kgm2: float, offset_m) -> "FlexibleSpaceRobot":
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

    def _eval(self, q, qd, want):
        return _kernel.dynamics(self.fpar, self.ipar, q, qd, want)

    def mass_matrix(self, q) -> np.ndarray:
        """M(q), symmetric positive definite (n_dof, n_dof) [kg, kg m, kg m^2]."""
        q = self._q(q)
        if self.backend == "numpy":
            return equations.mass_matrix(self.params, q)
        return self._eval(q, np.zeros(self.n_dof), _WANT_M)[0]

    def velocity_forces(self, q, qd) -> np.ndarray:
        """Coriolis and centrifugal vector c(q, qd) = C(q, qd) qd of eq. 2."""
        q, qd = self._q(q), self._q(qd, "qd")
        if self.backend == "numpy":
            return equations.velocity_forces(self.params, q, qd)
        return self._eval(q, qd, _WANT_C)[1]

    def coriolis_matrix(self, q, qd) -> np.ndarray:
        """C(q, qd) with C qd = c and dM/dt - 2C skew-symmetric."""
        q, qd = self._q(q), self._q(qd, "qd")
        if self.backend == "numpy":
            return equations.coriolis_matrix(self.params, q, qd)
        return self._eval(q, qd, _WANT_CORIOLIS)[5]

    def kinetic_energy_gradient(self, q, qd) -> np.ndarray:
        """dT/dq at fixed qd."""
        q, qd = self._q(q), self._q(qd, "qd")
        if self.backend == "numpy":
            return equations.kinetic_energy_gradient(self.params, q, qd)
        return self._eval(q, qd, _WANT_DTDQ)[2]

    def elastic_forces(self, q) -> np.ndarray:
        """dV/dq: gradient of the strain energy (geometric stiffening included when on) [N, N m]."""
        q = self._q(q)
        if self.backend == "numpy":
            return equations.elastic_forces(self.params, q)
        f = np.zeros(self.n_dof)
        _kernel.elastic(self.fpar, self.ipar, q, f, np.zeros((1, 1)), False, self.params.geometric_stiffening)
        return f

    def stiffness_matrix(self, q) -> np.ndarray:
        """Tangent stiffness d^2 V/dq^2 (the Jacobian of ``elastic_forces``)."""
        q = self._q(q)
        if self.backend == "numpy":
            return equations.stiffness_matrix(self.params, q)
        K = np.zeros((self.n_dof, self.n_dof))
        _kernel.elastic(self.fpar, self.ipar, q, np.zeros(self.n_dof), K, True, self.params.geometric_stiffening)
        return K

    def damping_forces(self, qd) -> np.ndarray:
        """Structural damping D qd, D = beta K_0 on the flexible coordinates."""
        return self.damping @ self._q(qd, "qd")

    def strain_energy(self, q) -> float:
        """V(q) [J]."""
        q = self._q(q)
        if self.backend == "numpy":
            return float(equations.strain_energy(self.params, q))
        return float(
            _kernel.elastic(self.fpar, self.ipar, q, np.zeros(self.n_dof), np.zeros((1, 1)), False,
                            self.params.geometric_stiffening)
        )

    def kinetic_energy(self, q, qd) -> float:
        """T = 1/2 qd^T M qd [J]."""
        qd = self._q(qd, "qd")
        return float(0.5 * qd @ self.mass_matrix(q) @ qd)

    def momentum(self, q, qd) -> np.ndarray:
        """(p_x [kg m/s], p_y [kg m/s], L_z [kg m^2/s]) of the whole system about the inertial origin (eq. 3-4)."""
        q, qd = self._q(q), self._q(qd, "qd")
        if self.backend == "numpy":
            return equations.momentum(self.params, q, qd)
        return self._eval(q, qd, _WANT_MOMENTUM)[3]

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
        if self.backend == "numpy":
            M = equations.mass_matrix(self.params, q)
            c = equations.velocity_forces(self.params, q, qd)
        else:
            M, c = self._eval(q, qd, _WANT_M | _WANT_C)[:2]
        rhs = Q - c - self.elastic_forces(q) - self.damping @ qd
        return scipy.linalg.solve(M, rhs, assume_a="pos")

    # ----------------------------------------------------------- kinematics
    def end_effector(self, q) -> np.ndarray:
        """(x [m], y [m], angle [rad]) of the tip frame of the last link."""
        q = self._q(q)
        if self.backend == "numpy":
            return equations.end_effector(self.params, q)[0]
        return self._eval(q, np.zeros(self.n_dof), 0)[4][:3].copy()

    def end_effector_jacobian(self, q) -> np.ndarray:
        """d(x, y, angle)/dq, shape (3, n_dof)."""
        return self.end_effector_state(q, np.zeros(self.n_dof))[1]

    def end_effector_state(self, q, qd):
        """(pose (3,), J (3, n_dof), dJ/dt (3, n_dof)) of the end-effector."""
        q, qd = self._q(q), self._q(qd, "qd")
        if self.backend == "numpy":
            return equations.end_effector(self.params, q, qd)
        ee = self._eval(q, qd, 0)[4]
        n = self.n_dof
        J = np.zeros((3, n))
        J_dot = np.zeros((3, n))
        J[0], J[1] = ee[3 : 3 + n], ee[3 + n : 3 + 2 * n]
        J_dot[0], J_dot[1] = ee[3 + 2 * n : 3 + 3 * n], ee[3 + 3 * n : 3 + 4 * n]
        J[2] = self._hand_angle_row
        return ee[:3].copy(), J, J_dot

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

    def link_shape(self, q, link: int, n_points: int = 20) -> np.ndarray:
        """(n_points, 2) points along the deformed link, from its joint to its tip."""
        return np.array([self.point_on_link(q, link, s) for s in np.linspace(0, self.params.length_m[link], n_points)])

    # ------------------------------------------------- free-floating kinematics
    def generalized_jacobian(self, q, include_flex: bool = False, rows: int = 3):
        """Generalized Jacobian J* (rows, n_joints) of the end-effector under zero momentum
        (Umetani & Yoshida 1989); with ``include_flex`` also its flexible part J*_f.
        See ``flexcapture_env.model.momentum``."""
        from flexcapture_env.model import momentum

        return momentum.generalized_jacobian(self, self._q(q), include_flex=include_flex, rows=rows)

    def base_velocity(self, q, qd_joint, qd_flex=None):
        """Base velocity (x0_dot, y0_dot, theta0_dot) of eq. 6 at zero momentum."""
        from flexcapture_env.model import momentum

        return momentum.base_velocity(self, self._q(q), qd_joint, qd_flex)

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
