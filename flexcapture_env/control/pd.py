"""Joint PD without inverse dynamics: the baseline the computed torque is compared with.

    tau = K_p' (theta_d - theta_fb) + K_d' (theta_d_dot - rate_fb)

with joint-space stiffness K_p' [N m/rad] and damping K_d' [N m s/rad]. There is no gravity in
orbit, so a set point is reached without a gravity term or integral action; what PD lacks is the
feed-forward of theta_d_dd and the compensation of the coupling of the floating base and the
links, so it lags a moving reference.

Feedback (``feedback=``):

* ``"joint"`` (default) - the measured joint angles and rates, no model at all. A sampled rate
  feedback is stable only for K_d' < 2 M_red / dt, M_red the joint inertia seen at high
  frequency (:func:`~flexcapture_env.control.sampled_rate_gain_limit`): with the shipped joint
  armatures that is 20 N m s/rad (``paper_2link``) and 200-1000 N m s/rad (``three_link``),
  far above the matched gains; without armature it is 0.1-5 N m s/rad and matched gains diverge.
* ``"rigid_equivalent"`` - the rigid-equivalent joint angles and rates (y, w) of
  :mod:`~flexcapture_env.control.rigid_equivalent`, which need the mass matrix but no inverse
  dynamics, and which also damp the slow link modes.

:meth:`PDController.matched` takes computed-torque gains K_p [1/s^2], K_d [1/s] and scales them
by the diagonal of the base-eliminated rigid-arm inertia Mt_jj at a nominal configuration: each
joint alone then has the natural frequency and damping it has under computed torque.
"""
from __future__ import annotations

import numpy as np

from flexcapture_env.config import Config
from flexcapture_env.control._common import Reference, TorqueLimit, evaluate_reference, gain_vector
from flexcapture_env.control.computed_torque import control_section
from flexcapture_env.control.model_error import estimated_model
from flexcapture_env.control.reduced import as_vector
from flexcapture_env.control.rigid_equivalent import RigidEquivalent
from flexcapture_env.model.parameters import N_BASE
from flexcapture_env.model.robot import FlexibleSpaceRobot

#: Feedback signals of :class:`PDController`.
FEEDBACKS = ("joint", "rigid_equivalent")


class PDController:
    """tau = K_p' e + K_d' e_dot on the joints, clipped to the torque limit.

    :param n_joints: number of joints.
    :param reference: ``reference(t) -> (theta_d, theta_d_dot, theta_d_ddot)``.
    :param kp_Nm_rad: K_p' per joint (or a scalar) [N m/rad].
    :param kd_Nms_rad: K_d' per joint (or a scalar) [N m s/rad].
    :param torque_limit_Nm: actuator limit per joint [N m], None for none.
    :param model: needed for ``feedback="rigid_equivalent"`` (mass matrix only).
    :param feedback: ``"joint"`` (default) or ``"rigid_equivalent"``.
    """

    def __init__(self, n_joints: int, reference: Reference, kp_Nm_rad, kd_Nms_rad,  # noqa: N803
                 torque_limit_Nm=None, model: FlexibleSpaceRobot | None = None,  # noqa: N803
                 feedback: str | None = None) -> None:
        if int(n_joints) != n_joints or n_joints < 1:
            raise ValueError(f"n_joints must be a positive integer, got {n_joints!r}")
        feedback = feedback or "joint"
        if feedback not in FEEDBACKS:
            raise ValueError(f"feedback must be one of {FEEDBACKS}, got {feedback!r}")
        if feedback == "rigid_equivalent" and model is None:
            raise ValueError("feedback='rigid_equivalent' needs the model")
        if model is not None and model.n_joints != n_joints:
            raise ValueError(f"model has {model.n_joints} joints, n_joints is {n_joints}")
        self.n_joints = int(n_joints)
        self.reference = reference
        self.kp = gain_vector(kp_Nm_rad, self.n_joints, "kp_Nm_rad")
        self.kd = gain_vector(kd_Nms_rad, self.n_joints, "kd_Nms_rad")
        self.limit = TorqueLimit(torque_limit_Nm, self.n_joints)
        self.feedback = feedback
        self._rigid_equivalent = None if model is None else RigidEquivalent(model)
        #: theta_1..theta_n in q = [x0, y0, theta0, theta, q_f] (model.parameters).
        self.joint_slice = slice(N_BASE, N_BASE + self.n_joints)

    @classmethod
    def matched(cls, model: FlexibleSpaceRobot, reference: Reference, kp_1_s2, kd_1_s, q_nominal,
                torque_limit_Nm=None, feedback: str = "joint") -> PDController:  # noqa: N803
        """Gains K_p' = K_p diag(Mt_jj), K_d' = K_d diag(Mt_jj), Mt_jj the base-eliminated
        rigid-arm inertia of ``model`` at ``q_nominal`` (module docstring)."""
        n = model.n_joints
        inertia = np.diag(RigidEquivalent(model).rigid_inertia(q_nominal))
        kp = gain_vector(kp_1_s2, n, "kp_1_s2") * inertia
        kd = gain_vector(kd_1_s, n, "kd_1_s") * inertia
        return cls(n, reference, kp, kd, torque_limit_Nm, model=model, feedback=feedback)

    @classmethod
    def from_config(cls, config: Config, reference: Reference, q_nominal=None,
                    model: FlexibleSpaceRobot | None = None,
                    feedback: str = "joint") -> PDController:
        """Explicit ``pd_kp_Nm_rad``/``pd_kd_Nms_rad`` of ``config.control`` if given, else
        :meth:`matched` to ``joint_kp_1_s2``/``joint_kd_1_s`` at ``q_nominal`` (default: the
        config's zero state), using ``model`` (default: ``estimated_model(config)``)."""
        control = control_section(config)
        model = model if model is not None else estimated_model(config)
        if control.pd_kp_Nm_rad is not None:
            return cls(config.robot.n_links, reference, control.pd_kp_Nm_rad,
                       control.pd_kd_Nms_rad, control.torque_limit_Nm, model=model,
                       feedback=feedback)
        q_nominal = model.zero_state()[0] if q_nominal is None else q_nominal
        return cls.matched(model, reference, control.joint_kp_1_s2, control.joint_kd_1_s,
                           q_nominal, control.torque_limit_Nm, feedback)

    @property
    def saturated(self) -> bool:
        return self.limit.saturated

    def feedback_signals(self, q, qd) -> tuple[np.ndarray, np.ndarray]:
        """The fed-back joint angles and rates: (theta, theta_dot) or (y, w)."""
        q = np.asarray(q, dtype=float)
        if q.ndim != 1 or q.shape[0] < self.joint_slice.stop:
            raise ValueError(f"q must be a vector with at least {self.joint_slice.stop} "
                             f"entries, got shape {q.shape}")
        q = as_vector(q, q.shape[0], "q")
        qd = as_vector(qd, q.shape[0], "qd")
        if self.feedback == "rigid_equivalent":
            return self._rigid_equivalent.outputs(q, qd)
        return q[self.joint_slice].copy(), qd[self.joint_slice].copy()

    def torque(self, t: float, q, qd, f_ee=None) -> np.ndarray:
        """PD torque [N m]; ``f_ee`` is ignored (the baseline measures no force)."""
        position, rate = self.feedback_signals(q, qd)
        theta_d, theta_d_dot, _ = evaluate_reference(self.reference, t, self.n_joints, "joint")
        return self.limit(self.kp * (theta_d - position) + self.kd * (theta_d_dot - rate))
