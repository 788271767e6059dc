"""Computed-torque joint tracking for the free-floating flexible robot (paper eq. 7-14).

The paper's law, derived properly (``output="joint"``)
-----------------------------------------------------
With F_b = 0 the base and the flexible coordinates r = [b, f] are passive. Eliminating their
accelerations from eq. 2 (the Schur complement that eq. 10 writes for f alone;
:mod:`~flexcapture_env.control.reduced`) leaves the exact joint-space dynamics

    M_red(q) theta_dd + h_red(q, qd) = tau + J*^T F_h,
    M_red = M_jj - M_jr M_rr^-1 M_rj,   h_red = h_j - M_jr M_rr^-1 h_r,   h = c + dV/dq + D qd,

where dV/dq holds the paper's K_ff q_f (eq. 8) and J* = J_j - J_r M_rr^-1 M_rj maps a measured
hand force F_h to the joints. The computed-torque law (the corrected eq. 11/14) is

    tau = M_red u + h_red - J*^T F_h,    u = theta_d_dd + K_d e_dot + K_p e,   e = theta_d - theta (eq. 12)

and with the exact model theta_dd = u, i.e. e_dd + K_d e_dot + K_p e = 0 for every joint (eq. 13),
exactly in continuous time. The passive coordinates are then the zero dynamics: with theta
prescribed the links are beams clamped at the joints on a floating base - the locked-joint
vibration modes plus the momentum-conserving base drift, stable but only as damped as the
structure (undamped in ``paper_2link``). (Eq. 11 of the paper uses the hand coordinates x in a
joint-space law; eq. 14 drops the flexible and base couplings that M_red, h_red keep.)

The law is exact where the torque can follow the passive dynamics: with the shipped joint
armatures it reproduces eq. 13 under a 1 ms hold to ~1e-3 of the initial error. But it
compensates the link elastic forces with the model's stiffness - an over-estimate of 5 %
(``three_link``) or 20 % (``paper_2link``) makes the loop diverge - and it leaves the links
ringing in their locked-joint modes; without armature it cannot be realised at 1 ms at all
(:mod:`~flexcapture_env.control.rigid_equivalent` gives the numbers).

The rigid-equivalent law (``output="rigid_equivalent"``, the default)
--------------------------------------------------------------------
The same computed-torque idea applied to the rigid-equivalent joint coordinates (y, w) of
:mod:`~flexcapture_env.control.rigid_equivalent`: w is the joint-space momentum (base
eliminated) divided by the base-eliminated inertia Mt_jj, y = theta + Mt_jj^-1 Mt_jf q_f. With

    u = theta_d_dd + K_d (theta_d_dot - w) + K_p (theta_d - y),
    tau = Mt_jj u + Mt_jj_dot w - g_j + S g_b + S_dot p_b - J_b*^T F_h,

w_dot = u holds exactly (no elastic force in the law, all terms smooth in (q, qd)), so the
error e_y = theta_d - y obeys

    e_y_dd + K_d e_y_dot + K_p e_y = -(K_d + d/dt) (G_dot q_f),    G = Mt_jj^-1 Mt_jf,

eq. 13 up to a product of the flexible deflection and the rates (and the O(dt) hold error).
At rest the links are undeformed (no gravity) and y = theta. The zero dynamics of y are the
fast joint-free vibration modes; the slow locked-joint modes are part of y and are damped by
the loop.

Model error
-----------
With an estimated model the closed loop has a residual d = (true - commanded) acceleration of
the tracked coordinate, bounded for a bounded reference and small model error and zero at
rest. Uniform mass scaling leaves G, y and w unchanged and scales the commanded torque; the
rigid-equivalent law contains no stiffness term, so a stiffness error only acts through the
plant's own vibration.
"""
from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from flexcapture_env.config import Config
from flexcapture_env.control._common import Reference, TorqueLimit, evaluate_reference, gain_vector
from flexcapture_env.control.model_error import estimated_model
from flexcapture_env.control.reduced import ReducedDynamics, as_vector, as_wrench
from flexcapture_env.control.rigid_equivalent import RigidEquivalent
from flexcapture_env.model.robot import FlexibleSpaceRobot

#: Tracked joint coordinates of :class:`ComputedTorqueController`.
OUTPUTS = ("rigid_equivalent", "joint")


def control_section(config: Config):
    """``config.control``, checked against the robot; ValueError naming the config when it has
    none or when its per-joint gains are for another number of joints."""
    control = config.control
    if control is None:
        raise ValueError(f"{config.source}: the config has no 'control' section")
    if control.n_joints != config.robot.n_links:
        raise ValueError(
            f"{config.source}: control.joint_kp_1_s2 = {list(control.joint_kp_1_s2)}: expected "
            f"{config.robot.n_links} values (one per joint of the robot), got {control.n_joints}")
    return control


class ComputedTorqueController:
    """Joint tracking by computed torque on the free-floating flexible dynamics.

    :param model: the controller's model of the robot (exact or estimated, see
        :func:`~flexcapture_env.control.estimated_model`).
    :param reference: ``reference(t) -> (theta_d, theta_d_dot, theta_d_ddot)`` [rad, rad/s,
        rad/s^2], e.g. ``plan.joint_reference``.
    :param kp_1_s2: K_p per joint (or a scalar) [1/s^2].
    :param kd_1_s: K_d per joint (or a scalar) [1/s].
    :param torque_limit_Nm: actuator limit per joint [N m], None for none.
    :param output: ``"rigid_equivalent"`` (default: no stiffness in the law, damps the slow link
        modes) or ``"joint"`` (the paper's eq. 10 law on theta itself; module docstring).
    :param frozen: model coordinates held fixed (base and/or flexible indices), matching a
        plant simulated with ``fixed=``; empty for the free-floating flexible robot.
    """

    def __init__(
        self,
        model: FlexibleSpaceRobot,
        reference: Reference,
        kp_1_s2,
        kd_1_s,
        torque_limit_Nm=None,  # noqa: N803 - unit suffix
        output: str = "rigid_equivalent",
        frozen: Sequence[int] = (),
    ) -> None:
        if output not in OUTPUTS:
            raise ValueError(f"output must be one of {OUTPUTS}, got {output!r}")
        self.model = model
        self.reference = reference
        self.output = output
        self.reduced = ReducedDynamics(model, frozen)
        self.rigid_equivalent = RigidEquivalent(model, frozen)
        n = model.n_joints
        self.kp = gain_vector(kp_1_s2, n, "kp_1_s2")
        self.kd = gain_vector(kd_1_s, n, "kd_1_s")
        self.limit = TorqueLimit(torque_limit_Nm, n)

    @classmethod
    def from_config(cls, config: Config, reference: Reference,
                    model: FlexibleSpaceRobot | None = None, **kwargs) -> ComputedTorqueController:
        """Gains and limits from ``config.control``; ``model`` defaults to
        ``estimated_model(config)`` (the config's model error applied)."""
        control = control_section(config)
        return cls(
            model if model is not None else estimated_model(config),
            reference,
            control.joint_kp_1_s2,
            control.joint_kd_1_s,
            control.torque_limit_Nm,
            **kwargs,
        )

    @property
    def saturated(self) -> bool:
        """Whether the last torque command was clipped by the actuator limit."""
        return self.limit.saturated

    def tracked(self, q, qd) -> tuple[np.ndarray, np.ndarray]:
        """The tracked joint coordinates and rates: (y, w) or (theta, theta_dot); ValueError
        on wrong shapes (``outputs`` checks q, qd itself)."""
        if self.output == "rigid_equivalent":
            return self.rigid_equivalent.outputs(q, qd)
        model = self.model
        q = as_vector(q, model.n_dof, "q")
        qd = as_vector(qd, model.n_dof, "qd")
        return q[model.joint_slice].copy(), qd[model.joint_slice].copy()

    def joint_error(self, t: float, q, qd) -> tuple[np.ndarray, np.ndarray]:
        """(e, e_dot) of the tracked coordinates at time t (e = reference - tracked)."""
        theta_d, theta_d_dot, _ = evaluate_reference(self.reference, t, self.model.n_joints,
                                                     "joint")
        position, rate = self.tracked(q, qd)
        return theta_d - position, theta_d_dot - rate

    def _command(self, t: float, position: np.ndarray, rate: np.ndarray) -> np.ndarray:
        theta_d, theta_d_dot, theta_d_ddot = evaluate_reference(
            self.reference, t, self.model.n_joints, "joint")
        return theta_d_ddot + self.kd * (theta_d_dot - rate) + self.kp * (theta_d - position)

    def command(self, t: float, q, qd) -> np.ndarray:
        """u = theta_d_dd + K_d e_dot + K_p e (eq. 12) [rad/s^2]."""
        return self._command(t, *self.tracked(q, qd))

    def torque(self, t: float, q, qd, f_ee=None) -> np.ndarray:
        """The computed torque (module docstring), clipped to the torque limit [N m]."""
        f_ee = as_wrench(f_ee)
        J = None if f_ee is None else self.model.end_effector_jacobian(q)
        if self.output == "joint":
            state = self.reduced.evaluate(q, qd)
            u = self._command(t, state.q[self.model.joint_slice], state.qd[self.model.joint_slice])
            return self.limit(state.torque(u, J, f_ee))
        state = self.rigid_equivalent.evaluate(q, qd)
        return self.limit(state.torque(self._command(t, state.y, state.w), J, f_ee))
