"""Controllers of the capture mission (paper section III): joint tracking, capture, stabilisation.

Every controller has ``torque(t, q, qd, f_ee=None) -> tau`` (n_joints,) [N m], so
``simulate(robot, q0, qd0, t_final, dt, torque=controller.torque)`` runs it; ``f_ee`` is the
measured hand force (f_x, f_y) [N] or wrench (f_x, f_y, m_z), None when not measured.

* :class:`ComputedTorqueController` - computed torque on the reduced free-floating dynamics
  (eq. 7-14), joint reference ``reference(t) -> (theta_d, theta_d_dot, theta_d_ddot)``;
* :class:`PDController` - model-free joint PD baseline;
* :class:`CaptureController` - hand impedance around contact (eq. 15-18);
* :class:`StabilizationController` - hold the joints and damp the links after capture (phase 5);
* :class:`RigidEquivalent` - the rigid-equivalent joint coordinates (y, w) and the momentum law
  the sampled controllers use (why: its module docstring);
* :func:`estimated_model` - the controller's model with the config's model error.

The derivations are in the module docstrings of ``reduced``, ``rigid_equivalent``,
``computed_torque`` and ``capture``.
"""
from flexcapture_env.control._common import TorqueLimit, constant_reference
from flexcapture_env.control.capture import (
    CaptureController,
    SingularConfigurationError,
    StabilizationController,
    sampled_rate_gain_limit,
)
from flexcapture_env.control.computed_torque import ComputedTorqueController
from flexcapture_env.control.model_error import estimated_model, scaled_robot_config
from flexcapture_env.control.pd import PDController
from flexcapture_env.control.reduced import ReducedDynamics, ReducedState
from flexcapture_env.control.rigid_equivalent import RigidEquivalent, RigidEquivalentState

__all__ = [
    "CaptureController",
    "ComputedTorqueController",
    "PDController",
    "ReducedDynamics",
    "ReducedState",
    "RigidEquivalent",
    "RigidEquivalentState",
    "SingularConfigurationError",
    "StabilizationController",
    "TorqueLimit",
    "constant_reference",
    "estimated_model",
    "sampled_rate_gain_limit",
    "scaled_robot_config",
]
