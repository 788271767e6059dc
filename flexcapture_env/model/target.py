"""The target: a rigid free-floating body in the plane (or anchored, infinite mass, for tests).

State (x, y, theta) of its centre of mass and attitude, rates (vx, vy, omega). Its kinetic
energy 1/2 m v^2 + 1/2 I omega^2 has a constant mass matrix, so under a force held over a step
the update p1 = p0 + h F, q1 = q0 + h (v0 + v1)/2 is exact and has the structure of the
robot's AVF step (p1 - p0 = h * force, q1 - q0 = h * mean velocity), which is what keeps the
pair's total momentum across a contact.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from flexcapture_env.config import TargetConfig
from flexcapture_env.model.equations import rotation


def body_distance_m(size_m, pose, point):
    """Signed distance [m] from ``point`` (x, y) to a target's body, the rectangle of ``size_m``
    (width along the body's x axis, height along its y) about the centre of mass at ``pose`` =
    (x, y, theta), turned with theta: > 0 outside, < 0 inside (minus the depth). The handle is
    outside it, on its stem. Arrays broadcast (poses (..., 3), points (..., 2): a predicted path);
    the compiled twin is ``sim._contact_kernel.body_distance`` (``tests/test_contact.py``).
    """
    pose = np.asarray(pose, dtype=float)
    point = np.asarray(point, dtype=float)
    c, s = np.cos(pose[..., 2]), np.sin(pose[..., 2])
    dx, dy = point[..., 0] - pose[..., 0], point[..., 1] - pose[..., 1]
    qx = np.abs(c * dx + s * dy) - 0.5 * size_m[0]
    qy = np.abs(c * dy - s * dx) - 0.5 * size_m[1]
    return np.hypot(np.maximum(qx, 0.0), np.maximum(qy, 0.0)) + np.minimum(np.maximum(qx, qy), 0.0)


def segment_crosses_body(size_m, pose, a, b) -> bool:
    """Whether the straight segment from ``a`` to ``b`` (x, y each) [m] enters a target's body, the
    rectangle of :func:`body_distance_m` at ``pose`` (slab test in the body frame; scalar math, the
    order of the compiled twin ``sim._contact_kernel.segment_crosses_body``)."""
    x, y, theta = (float(v) for v in pose)
    c, s = math.cos(theta), math.sin(theta)
    ax, ay = float(a[0]) - x, float(a[1]) - y
    bx, by = float(b[0]) - x, float(b[1]) - y
    p = (c * ax + s * ay, c * ay - s * ax)
    d = (c * bx + s * by - p[0], c * by - s * bx - p[1])
    lo, hi = 0.0, 1.0
    for k in range(2):
        h = 0.5 * size_m[k]
        if d[k] == 0.0:
            if abs(p[k]) > h:
                return False
            continue
        t_a, t_b = (-h - p[k]) / d[k], (h - p[k]) / d[k]
        if t_a > t_b:
            t_a, t_b = t_b, t_a
        lo, hi = max(lo, t_a), min(hi, t_b)
        if lo > hi:
            return False
    return True


@dataclass
class TargetBody:
    """A rigid target and its state; ``pose`` = (x, y, theta), ``velocity`` = (vx, vy, omega)."""

    config: TargetConfig
    pose: np.ndarray = field(default_factory=lambda: np.zeros(3))
    velocity: np.ndarray = field(default_factory=lambda: np.zeros(3))

    @classmethod
    def at_rest(cls, config: TargetConfig, handle_position_m=None, angle_rad: float | None = None) -> TargetBody:
        """The target at rest with its handle at ``handle_position_m`` (default: the config's)."""
        angle = config.angle_rad if angle_rad is None else float(angle_rad)
        handle = np.asarray(config.handle_position_m if handle_position_m is None else handle_position_m, float)
        com = handle - rotation(angle) @ np.asarray(config.handle_offset_m, float)
        return cls(config, np.array([com[0], com[1], angle]), np.zeros(3))

    @property
    def anchored(self) -> bool:
        return bool(self.config.anchored)

    @property
    def com(self) -> np.ndarray:
        return self.pose[:2].copy()

    def handle_point(self) -> np.ndarray:
        """The handle's position (x, y) [m]: com + R(theta) handle_offset (scalar math: every step)."""
        x, y, theta = self.pose
        return self._handle_of(x, y, theta)

    def _arm(self, theta: float) -> tuple[float, float]:
        """R(theta) handle_offset: the handle from the centre of mass at attitude theta [m]."""
        ox, oy = self.config.handle_offset_m
        c, s = math.cos(theta), math.sin(theta)
        return c * ox - s * oy, s * ox + c * oy

    def _handle_of(self, x: float, y: float, theta: float) -> np.ndarray:
        rx, ry = self._arm(theta)
        return np.array([x + rx, y + ry])

    def body_distance_m(self, point) -> float:
        """Signed distance [m] from ``point`` (x, y) to the target's body now (:func:`body_distance_m`)."""
        return float(body_distance_m(self.config.size_m, self.pose, point))

    @property
    def moving(self) -> bool:
        """Whether the target has any velocity or spin."""
        return bool(np.any(self.velocity != 0.0))

    def handle_point_at(self, t: float) -> np.ndarray:
        """Where the handle will be after coasting for t [s] (no force: the centre of mass moves on
        a straight line, the body turns about it at its spin rate) [m]."""
        x, y, theta = self.pose + t * self.velocity
        return self._handle_of(x, y, theta)

    def handle_points_at(self, t) -> np.ndarray:
        """``handle_point_at`` for an array of times t (K,) [s]: (K, 2) [m] (numpy; a predicted
        path at once)."""
        t = np.asarray(t, dtype=float)
        pose = self.pose + t[:, None] * self.velocity
        ox, oy = self.config.handle_offset_m
        c, s = np.cos(pose[:, 2]), np.sin(pose[:, 2])
        return np.column_stack([pose[:, 0] + (c * ox - s * oy), pose[:, 1] + (s * ox + c * oy)])

    def handle_motion_at(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(position [m], velocity [m/s], acceleration [m/s^2]) of the handle after coasting for t [s]
        (``handle_point_at``'s position; r = R(theta) offset turning at omega: v + omega E r,
        -omega^2 r)."""
        x, y, theta = self.pose + t * self.velocity
        rx, ry = self._arm(theta)
        vx, vy, omega = self.velocity
        return (np.array([x + rx, y + ry]), np.array([vx - omega * ry, vy + omega * rx]),
                np.array([-omega * omega * rx, -omega * omega * ry]))

    def point_velocity(self, point: np.ndarray) -> np.ndarray:
        """Velocity (x, y) [m/s] of the body point at ``point``: v + omega E (point - com)."""
        vx, vy, omega = self.velocity
        return np.array([vx - omega * (point[1] - self.pose[1]), vy + omega * (point[0] - self.pose[0])])

    def momentum(self) -> np.ndarray:
        """(p_x, p_y, L_z about the inertial origin); zero when anchored."""
        if self.anchored:
            return np.zeros(3)
        m, I = self.config.mass_kg, self.config.inertia_kgm2
        p = m * self.velocity[:2]
        return np.array([p[0], p[1], self.pose[0] * p[1] - self.pose[1] * p[0] + I * self.velocity[2]])

    def kinetic_energy(self) -> float:
        if self.anchored:
            return 0.0
        m, I = self.config.mass_kg, self.config.inertia_kgm2
        return 0.5 * m * float(self.velocity[:2] @ self.velocity[:2]) + 0.5 * I * self.velocity[2] ** 2

    def coast(self, h: float) -> None:
        """Free flight for ``h`` seconds: ``advance`` with no force (the same update, exactly)."""
        if self.anchored:
            return
        self.pose = self.pose + h * self.velocity

    def advance(self, force: np.ndarray, point: np.ndarray, h: float, position_rule: str = "trapezoid") -> None:
        """Apply ``force`` [N] at ``point`` [m] for ``h`` seconds (held constant).

        ``position_rule``: ``"trapezoid"`` moves the centre of mass by h (v0 + v1)/2 (beside the
        AVF robot step); ``"new_velocity"`` by h v1, which changes the target's momentum about the
        origin by exactly (h force, h point x force), the negative of what the projected midpoint
        robot step receives from the opposite force (``sim._midpoint_kernel``)."""
        if self.anchored:
            return
        m, I = self.config.mass_kg, self.config.inertia_kgm2
        r = np.asarray(point) - self.pose[:2]
        torque = r[0] * force[1] - r[1] * force[0]
        v0 = self.velocity.copy()
        self.velocity = v0 + h * np.array([force[0] / m, force[1] / m, torque / I])
        pose = self.pose + 0.5 * h * (v0 + self.velocity)
        if position_rule == "new_velocity":
            pose[:2] = self.pose[:2] + h * self.velocity[:2]
        elif position_rule != "trapezoid":
            raise ValueError(f"position_rule must be 'trapezoid' or 'new_velocity', got {position_rule!r}")
        self.pose = pose
