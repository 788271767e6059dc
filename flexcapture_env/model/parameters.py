"""Flat numerical description of a robot: what the equations and the compiled kernel read.

Generalized coordinates (planar; all joint axes parallel to the base z axis, so the
paper's six base coordinates reduce exactly to three):

    q = [x0, y0, theta0, theta_1 .. theta_n, q_f]

* x0, y0 [m]: base centre of mass in the inertial frame; theta0 [rad]: base attitude;
* theta_i [rad]: joint i angle, relative to the deformed tip of link i-1 (to the base for i = 1);
* q_f: per link, ``n_elements`` nodes (the clamped root node is not a coordinate), each
  node (u [m] axial, v [m] transverse, psi [rad] slope) in that link's floating frame.
  One element per link gives the paper's three coordinates per link (tip axial, tip
  transverse, tip slope).
"""
from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from flexcapture_env.config import RobotConfig

#: Index of x0, y0, theta0 in q.
BASE_X, BASE_Y, BASE_THETA = 0, 1, 2
N_BASE = 3
#: Coordinates per finite-element node: u, v, psi.
NODE_DOF = 3

# Layout of the packed parameters (``RobotParameters.packed``), the one definition the compiled
# kernels index by (numba reads these module-level integers as compile-time constants):
#
#     fpar = [head (N_FPAR_HEAD), then per link its N_LINK_PAR entries]
#     ipar = [n_links, n_dof, n_elements[0 .. n_links - 1], flex_offset[0 .. n_links - 1]]
#
#: fpar head: base mass [kg], base inertia [kg m^2], joint-1 mount x, y [m] (base frame),
#: geometric stiffening (1.0 on / 0.0 off), stiffness-proportional damping beta_s [s], payload
#: mass [kg], payload inertia [kg m^2], payload offset x, y [m] (frame of the last tip body).
(F_BASE_MASS, F_BASE_INERTIA, F_MOUNT_X, F_MOUNT_Y, F_GEOMETRIC, F_BETA_S,
 F_PAYLOAD_MASS, F_PAYLOAD_INERTIA, F_PAYLOAD_OFFSET_X, F_PAYLOAD_OFFSET_Y) = range(10)
N_FPAR_HEAD = 10
#: fpar per link (entry k of link i at N_FPAR_HEAD + N_LINK_PAR * i + k): length L [m], rhoA [kg/m],
#: EI [N m^2], EA [N], tip mass [kg], tip inertia [kg m^2], joint armature B [kg m^2].
FL_LENGTH, FL_RHOA, FL_EI, FL_EA, FL_TIP_MASS, FL_TIP_INERTIA, FL_ARMATURE = range(7)
N_LINK_PAR = 7
#: ipar: number of links, of generalized coordinates, and the start of the per-link blocks
#: (n_elements of link i at I_N_ELEMENTS + i, its flex_offset at I_N_ELEMENTS + n_links + i).
I_N_LINKS, I_N_DOF, I_N_ELEMENTS = range(3)


@dataclass(frozen=True)
class RobotParameters:
    """Arrays of link/base properties in SI units, indexed by link (0-based)."""

    length_m: np.ndarray
    mass_per_length_kg_m: np.ndarray
    EI_Nm2: np.ndarray
    EA_N: np.ndarray
    tip_mass_kg: np.ndarray
    tip_inertia_kgm2: np.ndarray
    n_elements: np.ndarray  # int
    joint_armature_kgm2: np.ndarray
    base_mass_kg: float
    base_inertia_kgm2: float
    joint1_mount_m: np.ndarray  # (2,) in the base frame
    geometric_stiffening: bool
    stiffness_damping_s: float
    #: rigid payload held by the hand (a grasped target): mass [kg], inertia about its centre of
    #: mass [kg m^2], centre-of-mass offset [m] in the frame of the last tip body
    payload_mass_kg: float = 0.0
    payload_inertia_kgm2: float = 0.0
    payload_offset_m: tuple[float, float] = (0.0, 0.0)

    @property
    def n_links(self) -> int:
        return int(self.length_m.shape[0])

    @functools.cached_property
    def n_dof(self) -> int:
        return N_BASE + self.n_links + NODE_DOF * int(self.n_elements.sum())

    @functools.cached_property
    def flex_offset(self) -> np.ndarray:
        """Index in q of the first flexible coordinate of each link."""
        counts = NODE_DOF * self.n_elements
        return N_BASE + self.n_links + np.concatenate(([0], np.cumsum(counts)[:-1])).astype(np.int64)

    def joint_index(self, link: int) -> int:
        return N_BASE + link

    def tip_node_index(self, link: int) -> int:
        """Index in q of the tip node's u of ``link`` (v, psi follow)."""
        return int(self.flex_offset[link] + NODE_DOF * (self.n_elements[link] - 1))

    @classmethod
    def from_config(cls, robot: RobotConfig, n_elements: int | None = None) -> RobotParameters:
        links = robot.links
        if n_elements is not None and (int(n_elements) != n_elements or n_elements < 1):
            raise ValueError(f"n_elements must be a positive integer, got {n_elements!r}")
        return cls(
            length_m=np.array([lk.length_m for lk in links], dtype=float),
            mass_per_length_kg_m=np.array([lk.mass_per_length_kg_m for lk in links], dtype=float),
            EI_Nm2=np.array([lk.EI_Nm2 for lk in links], dtype=float),
            EA_N=np.array([lk.EA_N for lk in links], dtype=float),
            tip_mass_kg=np.array([lk.tip_mass_kg for lk in links], dtype=float),
            tip_inertia_kgm2=np.array([lk.tip_inertia_kgm2 for lk in links], dtype=float),
            n_elements=np.array(
                [int(n_elements) if n_elements is not None else lk.n_elements for lk in links], dtype=np.int64
            ),
            joint_armature_kgm2=np.array([lk.joint_armature_kgm2 for lk in links], dtype=float),
            base_mass_kg=float(robot.base.mass_kg),
            base_inertia_kgm2=float(robot.base.inertia_kgm2),
            joint1_mount_m=np.array(robot.base.joint1_mount_m, dtype=float),
            geometric_stiffening=bool(robot.geometric_stiffening),
            stiffness_damping_s=float(robot.stiffness_damping_s),
        )

    def packed(self) -> tuple[np.ndarray, np.ndarray]:
        """(float array, int array) for the compiled kernels; layout: the ``F_*``, ``FL_*``, ``I_*``
        offsets at the top of this module."""
        head = np.empty(N_FPAR_HEAD)
        head[F_BASE_MASS] = self.base_mass_kg
        head[F_BASE_INERTIA] = self.base_inertia_kgm2
        head[F_MOUNT_X], head[F_MOUNT_Y] = self.joint1_mount_m[0], self.joint1_mount_m[1]
        head[F_GEOMETRIC] = 1.0 if self.geometric_stiffening else 0.0
        head[F_BETA_S] = self.stiffness_damping_s
        head[F_PAYLOAD_MASS] = self.payload_mass_kg
        head[F_PAYLOAD_INERTIA] = self.payload_inertia_kgm2
        head[F_PAYLOAD_OFFSET_X], head[F_PAYLOAD_OFFSET_Y] = self.payload_offset_m
        link_par = np.empty((self.n_links, N_LINK_PAR))
        link_par[:, FL_LENGTH] = self.length_m
        link_par[:, FL_RHOA] = self.mass_per_length_kg_m
        link_par[:, FL_EI] = self.EI_Nm2
        link_par[:, FL_EA] = self.EA_N
        link_par[:, FL_TIP_MASS] = self.tip_mass_kg
        link_par[:, FL_TIP_INERTIA] = self.tip_inertia_kgm2
        link_par[:, FL_ARMATURE] = self.joint_armature_kgm2
        fpar = np.concatenate([head, link_par.ravel()])
        n = self.n_links
        ipar = np.empty(I_N_ELEMENTS + 2 * n, dtype=np.int64)
        ipar[I_N_LINKS] = n
        ipar[I_N_DOF] = self.n_dof
        ipar[I_N_ELEMENTS : I_N_ELEMENTS + n] = self.n_elements
        ipar[I_N_ELEMENTS + n :] = self.flex_offset
        return np.ascontiguousarray(fpar), np.ascontiguousarray(ipar)
