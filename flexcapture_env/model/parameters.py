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
    def from_config(cls, robot: RobotConfig, n_elements: int | None = None) -> "RobotParameters":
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
        """(float array, int array) for the compiled kernel; see ``_kernel.unpack``."""
        link_par = np.column_stack(
            [
                self.length_m,
                self.mass_per_length_kg_m,
                self.EI_Nm2,
                self.EA_N,
                self.tip_mass_kg,
                self.tip_inertia_kgm2,
                self.joint_armature_kgm2,
            ]
        )
        fpar = np.concatenate(
            [
                [self.base_mass_kg, self.base_inertia_kgm2, self.joint1_mount_m[0], self.joint1_mount_m[1],
                 1.0 if self.geometric_stiffening else 0.0, self.stiffness_damping_s,
                 self.payload_mass_kg, self.payload_inertia_kgm2, *self.payload_offset_m],
                link_par.ravel(),
            ]
        )
        ipar = np.concatenate([[self.n_links, self.n_dof], self.n_elements, self.flex_offset]).astype(np.int64)
        return np.ascontiguousarray(fpar), np.ascontiguousarray(ipar)
