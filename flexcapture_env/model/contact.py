"""Gripper-handle contact: Hunt-Crossley normal force, regularised Coulomb friction.

Geometry (planar): the gripper's contact surface is a circle of radius r_g about the hand
point p_e (the tip of the last link); the handle is a pin of radius r_h about p_h. With
d = |p_e - p_h| the penetration is delta = r_g + r_h - d, the normal n = (p_e - p_h)/d points
from the handle to the hand, and the contact point is p* = p_h + (r_h - delta/2) n.

Normal force on the hand (Hunt & Crossley 1975), never adhesive:

    F_n = max(0, k delta^n (1 + chi delta_dot)),     delta_dot = -(v_e* - v_h*) . n,

with v_e*, v_h* the velocities of the hand's and the handle's material points at p*.
For a constant effective mass the coefficient of restitution this gives at impact speed v-
follows exactly from integrating m u du / (1 + chi u) = -k delta^n d delta over the contact
(the right side integrates to zero), whatever k and n:

    chi (v+ + v-) = ln((1 + chi v-) / (1 - chi v+)),        e = v+ / v-     (``restitution``)

Friction, regularised so that it is a smooth function the integrator can hold per substep:
F_t = -mu F_n tanh(|v_t| / v_reg) t_hat, v_t the tangential slip velocity at p*.
The force F = F_n n + F_t acts on the hand at p*, and -F on the target at the same point,
so the pair is internal: it changes neither total linear nor total angular momentum.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import brentq

from flexcapture_env.config import ContactConfig
from flexcapture_env.model.equations import E


@dataclass(frozen=True)
class ContactState:
    """One evaluation of the contact."""

    gap_m: float  # d - r_g - r_h (negative: penetration)
    normal: np.ndarray  # (2,) from handle to hand
    point: np.ndarray  # (2,) contact point p*
    force_on_hand_N: np.ndarray  # (2,)
    normal_force_N: float
    penetration_rate_m_s: float
    slip_speed_m_s: float

    @property
    def active(self) -> bool:
        return self.normal_force_N > 0.0


def hunt_crossley_normal_force(delta: float, delta_rate: float, cfg: ContactConfig) -> float:
    """F_n [N] >= 0 for penetration delta [m] and its rate [m/s]."""
    if delta <= 0.0:
        return 0.0
    return max(0.0, cfg.stiffness_N_m_exp * delta**cfg.exponent * (1.0 + cfg.damping_s_m * delta_rate))


def restitution(damping_s_m: float, impact_speed_m_s: float) -> float:
    """Coefficient of restitution of a Hunt-Crossley contact at the given impact speed (see module doc)."""
    chi, v = float(damping_s_m), float(impact_speed_m_s)
    if v <= 0:
        raise ValueError(f"impact speed must be positive, got {v}")
    if chi == 0.0:
        return 1.0
    upper = min(v, 1.0 / chi) * (1 - 1e-15)

    def residual(v_out):
        return np.log((1 + chi * v) / (1 - chi * v_out)) - chi * (v_out + v)

    return brentq(residual, 0.0, upper, xtol=1e-15, rtol=1e-14) / v


def evaluate_contact(
    cfg: ContactConfig,
    handle_radius_m: float,
    hand_pos: np.ndarray,
    hand_vel: np.ndarray,
    hand_rate: float,
    handle_pos: np.ndarray,
    target_com: np.ndarray,
    target_vel: np.ndarray,
    target_rate: float,
) -> ContactState:
    """Contact force on the hand for the given hand and target motion (module doc).

    Scalar math (it runs at least once per control step); E v = (-v_y, v_x)."""
    ex, ey = float(hand_pos[0]), float(hand_pos[1])
    hx, hy = float(handle_pos[0]), float(handle_pos[1])
    rel_x, rel_y = ex - hx, ey - hy
    dist = math.hypot(rel_x, rel_y)
    gap = dist - cfg.gripper_radius_m - handle_radius_m
    nx, ny = (rel_x / dist, rel_y / dist) if dist > 0 else (1.0, 0.0)
    reach = handle_radius_m + 0.5 * gap
    px, py = hx + reach * nx, hy + reach * ny
    w_e, w_t = float(hand_rate), float(target_rate)
    v_rel_x = (hand_vel[0] - w_e * (py - ey)) - (target_vel[0] - w_t * (py - target_com[1]))
    v_rel_y = (hand_vel[1] + w_e * (px - ex)) - (target_vel[1] + w_t * (px - target_com[0]))
    v_n = v_rel_x * nx + v_rel_y * ny
    delta_rate = -v_n
    Fn = hunt_crossley_normal_force(-gap, delta_rate, cfg)
    vt_x, vt_y = v_rel_x - v_n * nx, v_rel_y - v_n * ny
    slip = math.hypot(vt_x, vt_y)
    fx, fy = Fn * nx, Fn * ny
    if Fn > 0 and slip > 0 and cfg.friction_coefficient > 0:
        scale = cfg.friction_coefficient * Fn * math.tanh(slip / cfg.friction_regularisation_m_s) / slip
        fx, fy = fx - scale * vt_x, fy - scale * vt_y
    return ContactState(gap, np.array([nx, ny]), np.array([px, py]), np.array([fx, fy]), Fn, float(delta_rate),
                        slip)


def _evaluate_contact_vectors(cfg: ContactConfig, handle_radius_m: float, hand_pos, hand_vel, hand_rate: float,
                              handle_pos, target_com, target_vel, target_rate: float) -> ContactState:
    """The vector form of :func:`evaluate_contact` (the module doc's formulas with E), kept as
    the reference the scalar path is tested against."""
    rel = hand_pos - handle_pos
    dist = float(np.hypot(*rel))
    gap = dist - cfg.gripper_radius_m - handle_radius_m
    n = rel / dist if dist > 0 else np.array([1.0, 0.0])
    point = handle_pos + (handle_radius_m + 0.5 * gap) * n
    v_hand = hand_vel + hand_rate * (E @ (point - hand_pos))
    v_target = target_vel + target_rate * (E @ (point - target_com))
    v_rel = v_hand - v_target
    delta_rate = -float(v_rel @ n)
    Fn = hunt_crossley_normal_force(-gap, delta_rate, cfg)
    v_t = v_rel - (v_rel @ n) * n
    slip = float(np.hypot(*v_t))
    force = Fn * n
    if Fn > 0 and slip > 0 and cfg.friction_coefficient > 0:
        force = force - cfg.friction_coefficient * Fn * np.tanh(slip / cfg.friction_regularisation_m_s) * v_t / slip
    return ContactState(gap, n, point, force, Fn, delta_rate, slip)


def contact_frequency_rad_s(cfg: ContactConfig, penetration_m: float, penetration_rate_m_s: float,
                            effective_mass_kg: float) -> tuple[float, float]:
    """(sqrt(k_lin / m), c_lin / m) of the linearised contact: what the substep must resolve."""
    delta = max(penetration_m, 0.0)
    k_lin = cfg.exponent * cfg.stiffness_N_m_exp * delta ** (cfg.exponent - 1) * (
        1 + cfg.damping_s_m * penetration_rate_m_s)
    c_lin = cfg.stiffness_N_m_exp * delta**cfg.exponent * cfg.damping_s_m
    return float(np.sqrt(max(k_lin, 0.0) / effective_mass_kg)), float(c_lin / effective_mass_kg)
