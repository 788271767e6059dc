"""Trajectory planning for the capture approach (paper section II.E phases 2-3, section III.A).

Layers: ``trig_spline`` (cycloidal Cartesian path, C2 joint reference) -> ``inverse_kinematics``
(free-floating IK at the knots through the generalized Jacobian / reaction null space, from
``flexcapture_env.model.momentum``) -> ``capture_plan`` (the whole plan); beside them
``target_estimation`` (phase 1: a moving target's motion fitted to noisy pose samples) and
``handle_matching`` (phase 4 of a fast handle: the hand reference that matches its velocity).
"""
from flexcapture_env.planning.capture_plan import CapturePlan, joint_interpolated_plan, plan_capture_trajectory
from flexcapture_env.planning.inverse_kinematics import FreeFloatingIK, predict_base_motion, solve_ik_along_path
from flexcapture_env.planning.trig_spline import CartesianTrigSpline, JointSpline, cycloidal, cycloidal_inverse

__all__ = [
    "CapturePlan",
    "CartesianTrigSpline",
    "FreeFloatingIK",
    "JointSpline",
    "cycloidal",
    "cycloidal_inverse",
    "joint_interpolated_plan",
    "plan_capture_trajectory",
    "predict_base_motion",
    "solve_ik_along_path",
]
