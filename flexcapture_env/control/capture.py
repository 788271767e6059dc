"""Capture control: hand impedance around contact (paper eq. 15-18, corrected), stabilisation.

Impedance target (eq. 17)
-------------------------
With the hand position x = (x, y) [m] and its desired motion x_d(t), the error e = x - x_d should
obey the mass-spring-damper

    D_pc e_dd + K_dc e_dot + K_pc e = F_h                                             (eq. 17)

with F_h the force *on the hand* (the F_h of eq. 2, ``f_ee`` of the model): the hand yields to
the impact like a mass D_pc on a spring K_pc and a damper K_dc and, under a steady force, comes
to rest displaced by K_pc^-1 F_h. (The paper writes ``= -F_h`` with its eq. 12 convention
e = x_d - x; with e = x - x_d the sign of F_h is +. ``-F_h`` with e = x - x_d would make the hand
accelerate *against* the applied force: an anti-compliant, energy-injecting law.) Hence

    x_dd_cmd = x_d_dd + D_pc^-1 (F_h - K_dc e_dot - K_pc e).

Realisation (eq. 15-16 through the reduced dynamics)
----------------------------------------------------
Eq. 15, x_dd = J qdd + Jdot qd, holds the base and flexible accelerations, which follow from the
joint acceleration and F_h through the passive rows of eq. 2
(:mod:`~flexcapture_env.control.reduced`): x_dd = J* a_j + b with J* = J_j + J_r A and the
drift b = J_r (a_r0 + M_rr^-1 J_r^T F_h) + Jdot qd - the paper's ``J_f q_f_dd`` of eq. 16 is not
known before a_j is chosen and is folded into J* and b. Eq. 16 with this Jacobian and the
reduced inertia as weight (the dynamically consistent inverse) reads

    a_j = W^-1 J*^T (J* W^-1 J*^T)^-1 (x_dd_cmd - b) + N a_0,
    N   = I - W^-1 J*^T (J* W^-1 J*^T)^-1 J*,      a_0 = -k_null (joint rate),

N a_0 damping the self-motion of a redundant arm (N = 0 for two joints) without moving the hand.
The paper's eq. 18 then drops a bracket: the torque is the *dynamics evaluated at* a_j, not
W^-1 J^T (...) itself,

    tau = W a_j + h - J*^T F_h                                                (eq. 18, corrected)

with -J*^T F_h compensating the hand reaction on the joints.

Which dynamics: the flexible links make the exact hand inversion a sampled-data problem of the
same kind as the joint one (:mod:`~flexcapture_env.control.rigid_equivalent`), so the hand task
is posed on the *rigid-equivalent arm*: joints y, rates w, links undeformed, base with the
actual momentum. Its hand x~ = FK(q_b, y, 0) is the hand position at rest; J*, b, W = Mt_jj
come from the reduced dynamics of that rigid arm (flexible coordinates frozen, base free;
J* is then Umetani and Yoshida's generalized Jacobian); and the joint acceleration a_j is
imposed as w_dot = a_j by the momentum law (*) of ``rigid_equivalent``, whose -J_b*^T F_h term is
the reaction compensation. On a rigid arm (links undeformed and at rest) every step is exact:
the hand acceleration equals x_dd_cmd to round-off. On the flexible arm the true hand differs
from x~ by the link deflection, which adds the structure's compliance in series with the
impedance; the law never feeds back the non-collocated hand vibration.

Singularities: on a free base J* loses rank at *dynamic* singularities that depend on the mass
distribution. ``paper_2link``'s light base (I0 = 0.015 kg m^2) puts one close to its start
configuration: holding the hand 1 cm outwards of its start drives J* singular within 0.5 s
(joint rates and torques grow without bound). :class:`SingularConfigurationError` is raised
only at a condition number of 1e10; the torque limit and the planner have to keep clear of it.

Reactionless chase (optional; eq. 6 with zero disturbance)
----------------------------------------------------------
The null-space damping spends the redundancy of a three-joint arm on the self-motion, and the
base turns while the hand follows a moving handle. With ``attitude_kp_1_s2`` and
``attitude_kd_1_s`` given (config ``control.chase_attitude_kp_1_s2``, ``chase_attitude_kd_1_s``;
None, the default, is the law above bit for bit) the redundancy holds the base attitude instead.
The base rows of the same rigid-arm reduced dynamics give the base angular acceleration as the
hand rows give x_dd,

    theta0_dd = A_theta a_j + b_theta,    b_theta = (a_r0 + M_bb^-1 J_b^T F_h)_theta0

(A_theta the theta0 row of A = -M_bb^-1 M_bj), and the third task row commands

    theta0_dd_cmd = -k_d,b theta0_dot - k_p,b (theta0 - theta0_ref)

with theta0, theta0_dot those of the rigid-equivalent arm and theta0_ref the hold attitude
(given at construction or by :meth:`CaptureController.hold_attitude`; otherwise the attitude
at the law's first evaluation, i.e. at the start of the chase). The law solves the square

    [J*; A_theta] a_j = [x_dd_cmd - b; theta0_dd_cmd - b_theta]

in the form a_j = a_h + n s: a_h = W^-1 J*^T (J* W^-1 J*^T)^-1 (x_dd_cmd - b) the hand part of
eq. 16, n the null vector of J* (J*_1 x J*_2, scaled to n^T W n = 1) and s = r / g with
g = A_theta n, r = theta0_dd_cmd - b_theta - A_theta a_h - the unique solution of the 3x3 when it
is regular. The square system degenerates where the base row lies in the span of the hand rows:
the hand-fixed self-motion n then turns the base no more than the hand motion itself does
(g -> 0; the reaction null space of the hand task is empty). Its conditioning, free of the
rows' units, is

    kappa = |A_theta|_W / |g|,    |A_theta|_W = (A_theta W^-1 A_theta^T)^1/2,   kappa >= 1,

the factor by which the self-motion needed for a base acceleration exceeds the least it could
be (kappa = 1: the base row W-orthogonal to the hand rows; 1/kappa the sine of the angle between
the base row and the hand rows' span in the W^-1 metric). Beyond ``REACTIONLESS_CONDITION``
(kappa_max = 20) the law falls back to the hand rows with null damping, continuously, by a
damped least-squares solve of the base row with a variable damping (Chiaverini's scheme)

    s = (g r + lambda^2 s_0) / (g^2 + lambda^2),   lambda^2 = |A_theta|_W^2 / kappa_max^2 - g^2,

s_0 = n^T W a_0 the null-damping motion N a_0 = n s_0 of the law above: at kappa = kappa_max it is
s = r / g (exact), at g = 0 it is s_0 (the law above to round-off), in between a linear blend
whose self-motion stays below kappa_max |r| / |A_theta|_W + |s_0|; the base row is then not
met (the base turns). On ``three_link`` the degeneracy lies across the workspace: the stretched
arm (joints 2 and 3 at 0; kappa ~ 2e15 there, while J* keeps its rank: condition number ~3e2),
and, with joints 1 and 2 at their start, joint 3 at -1.414 rad and ~ +1.7 rad from its start
(kappa = 1.24 at the start itself). Measured: 2.8 % of uniformly drawn joint angles lie beyond
kappa_max, none within 0.5 rad of the start.
The hand rows keep their priority: where J* itself is singular the law raises
:class:`SingularConfigurationError` as the one above does. :attr:`CaptureController.
reaction_conditioning` keeps the last kappa. The mode needs exactly one redundant joint
(three joints for the hand's two coordinates and the attitude) and a free base attitude.

Stabilisation (phase 5)
-----------------------
:class:`StabilizationController` holds the joints by the rigid-equivalent computed torque,
w_dot = K_p (theta_hold - y) - K_d w, and adds a joint damping of the links' vibration,

    tau = (rigid-equivalent computed torque) - c_v (theta_dot - w),   theta_dot - w = -G q_f_dot,

i.e. a joint-rate feedback of the strain rates (the part of the joint rate that the flexible
momentum, not the rigid-equivalent motion, causes). Two mechanisms, two time scales:

* w = theta_dot + G q_f_dot holds the flexible momentum, so with y held the slow locked-joint
  modes (1.4 Hz ``three_link``, 23 Hz ``paper_2link``) cannot persist - they are not zero
  dynamics of y - and the hold loop removes their energy;
* what remains are the fast joint-free modes (77 Hz and up, 147 Hz and up). The structure damps
  them in ``three_link`` (stiffness-proportional damping, zeta ~ 0.5 there) but not at all in
  ``paper_2link`` (beta = 0); c_v [N m s/rad] is a physical joint damper on them. Being a
  joint-rate feedback on the joint inertia M_red seen at high frequency (armature plus what the
  links cannot hold in place), it is stable under a hold of dt only for c_v < 2 M_red / dt
  (:func:`sampled_rate_gain_limit`: ~20 N m s/rad for ``paper_2link``, 200-1000 N m s/rad for
  ``three_link`` with the shipped armatures; 0.1-5 without armature); the shipped gains are a
  few per cent of it. In ``paper_2link`` c_v = 0.5 N m s/rad removes ~99 % of a first-mode
  vibration in 1 s, against none with the joints simply locked.

Choice for the base attitude: no reaction wheel and no base command. With zero momentum (a
static target captured) the base rate is the momentum image of the joint and link rates
(eq. 6), theta0_dot = a_j theta_dot + a_f q_f_dot, so holding the joints and damping the links
stops the base rotation: the attitude is held at its value after the impact, drifting only
while the vibration dies out. Re-orienting the base by joint motion alone is a non-holonomic
path problem for the planner, not a feedback law.
"""
from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from flexcapture_env.config import Config
from flexcapture_env.control._common import (
    Reference,
    TorqueLimit,
    constant_reference,
    evaluate_reference,
    gain_vector,
)
from flexcapture_env.control.computed_torque import ComputedTorqueController, control_section
from flexcapture_env.control.model_error import estimated_model
from flexcapture_env.control.reduced import (
    POSITION_ROWS,
    ReducedDynamics,
    as_vector,
    as_wrench,
    block,
)
from flexcapture_env.control.rigid_equivalent import RigidEquivalent, RigidEquivalentState
from flexcapture_env.model.robot import FlexibleSpaceRobot

#: Condition number of J* W^-1 J*^T beyond which the hand task is reported as singular.
SINGULAR_CONDITION = 1e10
#: Conditioning kappa of the reactionless chase's base row (module docstring) beyond which the
#: law falls back, continuously, to the hand rows with null damping (self-motion at most 20 times
#: the least that the base acceleration needs).
REACTIONLESS_CONDITION = 20.0
#: Index of the base attitude theta0 among the base coordinates (x0, y0, theta0).
BASE_ATTITUDE = 2


class SingularConfigurationError(ValueError):
    """The hand Jacobian has lost rank: the hand task cannot be realised."""


class CaptureController:
    """Hand impedance control (eq. 17) realised through the reduced dynamics (eq. 16, 18).

    :param model: the controller's model (exact or estimated).
    :param reference: ``reference(t) -> (x_d, x_d_dot, x_d_ddot)`` of the hand position, each (2,)
        [m, m/s, m/s^2]; :meth:`holding` makes a constant one.
    :param inertia_kg: D_pc per axis x, y (or a scalar) [kg].
    :param damping_Ns_m: K_dc per axis [N s/m].
    :param stiffness_N_m: K_pc per axis [N/m].
    :param null_space_damping_1_s: k_null, self-motion damping of redundant arms [1/s].
    :param torque_limit_Nm: actuator limit per joint [N m], None for none.
    :param frozen: model coordinates held fixed, matching a plant simulated with ``fixed=``.
    :param attitude_kp_1_s2: k_p,b of the reactionless chase [1/s^2] (module docstring); None
        (with ``attitude_kd_1_s`` None): the mode is off and the law is the one above.
    :param attitude_kd_1_s: k_d,b of the reactionless chase [1/s].
    :param attitude_hold_rad: theta0_ref [rad]; None: the base attitude at the first evaluation.
    """

    def __init__(
        self,
        model: FlexibleSpaceRobot,
        reference: Reference,
        inertia_kg,
        damping_Ns_m,  # noqa: N803 - unit suffix
        stiffness_N_m,  # noqa: N803
        null_space_damping_1_s: float = 0.0,
        torque_limit_Nm=None,  # noqa: N803
        frozen: Sequence[int] = (),
        attitude_kp_1_s2: float | None = None,
        attitude_kd_1_s: float | None = None,
        attitude_hold_rad: float | None = None,
    ) -> None:
        self.model = model
        self.reference = reference
        flex = range(model.n_dof)[model.flex_slice]
        self.rigid_arm = ReducedDynamics(model, sorted(set(frozen) | set(flex)))
        self.rigid_equivalent = RigidEquivalent(model, frozen)
        self.inertia = gain_vector(inertia_kg, POSITION_ROWS, "inertia_kg")
        self.damping = gain_vector(damping_Ns_m, POSITION_ROWS, "damping_Ns_m", allow_zero=True)
        self.stiffness = gain_vector(stiffness_N_m, POSITION_ROWS, "stiffness_N_m",
                                     allow_zero=True)
        self.null_damping = float(gain_vector(null_space_damping_1_s, 1,
                                              "null_space_damping_1_s", allow_zero=True)[0])
        self.limit = TorqueLimit(torque_limit_Nm, model.n_joints)
        self.attitude_gains = self._attitude_gains(attitude_kp_1_s2, attitude_kd_1_s)
        self.attitude_hold_rad = None if attitude_hold_rad is None else float(
            as_vector([attitude_hold_rad], 1, "attitude_hold_rad")[0])
        #: kappa of the reactionless chase's last evaluation (inf: base row degenerate; None: off)
        self.reaction_conditioning: float | None = None

    @property
    def reactionless(self) -> bool:
        """Whether the redundancy holds the base attitude (the reactionless chase) rather than
        damping the self-motion."""
        return self.attitude_gains is not None

    def _attitude_gains(self, kp, kd) -> tuple[float, float] | None:
        """(k_p,b, k_d,b) of the reactionless chase, None when both are None; ValueError when
        only one is given or the robot cannot hold its attitude through its redundancy."""
        if kp is None and kd is None:
            return None
        if kp is None or kd is None:
            raise ValueError("attitude_kp_1_s2 and attitude_kd_1_s are given together (both None: "
                             f"the reactionless chase is off), got {kp!r} and {kd!r}")
        model = self.model
        if model.n_joints != POSITION_ROWS + 1:
            raise ValueError(f"the reactionless chase needs exactly {POSITION_ROWS + 1} joints (the hand's "
                             f"{POSITION_ROWS} coordinates and the base attitude), the robot has "
                             f"{model.n_joints}; leave attitude_kp_1_s2 and attitude_kd_1_s None")
        theta0 = model.base_slice.start + BASE_ATTITUDE
        if theta0 not in set(self.rigid_arm.passive.tolist()):
            raise ValueError("the reactionless chase needs a free base attitude; theta0 (index "
                             f"{theta0}) is frozen")
        gains = [float(gain_vector(value, 1, name, allow_zero=True)[0])
                 for value, name in ((kp, "attitude_kp_1_s2"), (kd, "attitude_kd_1_s"))]
        return gains[0], gains[1]

    def hold_attitude(self, theta0_ref_rad: float) -> None:
        """Set theta0_ref [rad] of the reactionless chase, e.g. the base attitude at the start of
        the chase."""
        self.attitude_hold_rad = float(as_vector([theta0_ref_rad], 1, "theta0_ref_rad")[0])

    @classmethod
    def from_config(cls, config: Config, reference: Reference,
                    model: FlexibleSpaceRobot | None = None, **kwargs) -> CaptureController:
        """Impedance, limits, model error and the reactionless chase's gains (none: off) from
        ``config.control``."""
        control = control_section(config)
        kwargs.setdefault("attitude_kp_1_s2", control.chase_attitude_kp_1_s2)
        kwargs.setdefault("attitude_kd_1_s", control.chase_attitude_kd_1_s)
        return cls(
            model if model is not None else estimated_model(config),
            reference,
            control.capture_inertia_kg,
            control.capture_damping_Ns_m,
            control.capture_stiffness_N_m,
            control.null_space_damping_1_s,
            control.torque_limit_Nm,
            **kwargs,
        )

    @staticmethod
    def holding(x_hold) -> Reference:
        """A hand reference at rest at ``x_hold`` (2,) [m], e.g. the capture point."""
        return constant_reference(as_vector(x_hold, POSITION_ROWS, "x_hold"))

    @property
    def saturated(self) -> bool:
        return self.limit.saturated

    def rigid_arm_state(self, q, qd, state: RigidEquivalentState | None = None):
        """(q~, qd~): the rigid-equivalent arm - joints y, rates w, links undeformed, base
        velocity from the actual base momentum p_b = (M qd)_b (module docstring)."""
        if state is None:
            state = self.rigid_equivalent.evaluate(q, qd)
        q_rigid, qd_rigid, _ = self._rigid_arm(state)
        return q_rigid, qd_rigid

    def _rigid_arm(self, state: RigidEquivalentState
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        """(q~, qd~, M(q~)) of :meth:`rigid_arm_state`, the base velocity from
        M_bb qd~_b = p_b - M_bj w; M(q~) is None when no base coordinate is free (no solve)."""
        model = self.model
        q_rigid = state.q.copy()
        qd_rigid = state.qd.copy()
        q_rigid[model.joint_slice], qd_rigid[model.joint_slice] = state.y, state.w
        q_rigid[model.flex_slice], qd_rigid[model.flex_slice] = 0.0, 0.0
        base = self.rigid_equivalent.base
        M = None
        if len(base):
            p_b = state.p[base]
            M = model.mass_matrix(q_rigid)
            j = self.rigid_equivalent.joints
            qd_rigid[base] = np.linalg.solve(block(M, base, base), p_b - block(M, base, j) @ state.w)
        return q_rigid, qd_rigid, M

    def hand_error(self, t: float, q, qd) -> tuple[np.ndarray, np.ndarray]:
        """(e, e_dot) = (x~ - x_d, x~_dot - x_d_dot) of the rigid-equivalent hand at time t."""
        q_rigid, qd_rigid = self.rigid_arm_state(q, qd)
        pose, J, _ = self.model.end_effector_state(q_rigid, qd_rigid)
        x_d, x_d_dot, _ = evaluate_reference(self.reference, t, POSITION_ROWS, "hand")
        return pose[:POSITION_ROWS] - x_d, J[:POSITION_ROWS] @ qd_rigid - x_d_dot

    def impedance_acceleration(self, t: float, e: np.ndarray, e_dot: np.ndarray,
                               f_ee: np.ndarray | None) -> np.ndarray:
        """x_dd_cmd = x_d_dd + D_pc^-1 (F_h - K_dc e_dot - K_pc e) (eq. 17) [m/s^2]."""
        _, _, x_d_ddot = evaluate_reference(self.reference, t, POSITION_ROWS, "hand")
        return self._impedance(x_d_ddot, e, e_dot, f_ee)

    def _impedance(self, x_d_ddot: np.ndarray, e: np.ndarray, e_dot: np.ndarray,
                   f_ee: np.ndarray | None) -> np.ndarray:
        """Eq. 17 solved for the hand acceleration, given the reference acceleration x_d_dd."""
        force = np.zeros(POSITION_ROWS) if f_ee is None else f_ee[:POSITION_ROWS]
        return x_d_ddot + (force - self.damping * e_dot - self.stiffness * e) / self.inertia

    def commanded_acceleration(self, t: float, q, qd, f_ee=None) -> np.ndarray:
        """The hand acceleration (2,) [m/s^2] the law commands at this state and hand force."""
        e, e_dot = self.hand_error(t, q, qd)
        return self.impedance_acceleration(t, e, e_dot, as_wrench(f_ee))

    def _task_to_joints(self, rigid, J, J_dot, x_dd_cmd, f_ee, w) -> np.ndarray:
        """Eq. 16 with the rigid arm's J*, drift and inertia W (module docstring)."""
        J_star = rigid.generalized_jacobian(J[:POSITION_ROWS])
        drift = rigid.hand_drift(J, J_dot, f_ee, POSITION_ROWS)
        W_inv_Jt = np.linalg.solve(rigid.M_red, J_star.T)
        task = J_star @ W_inv_Jt
        cond = np.linalg.cond(task)
        if not np.isfinite(cond) or cond > SINGULAR_CONDITION:
            raise SingularConfigurationError(
                f"hand task singular at rigid-equivalent joints {rigid.q[self.model.joint_slice]} "
                f"(condition number {cond:.3g})")
        a_j = W_inv_Jt @ np.linalg.solve(task, x_dd_cmd - drift)
        if self.reactionless:
            return self._reactionless(rigid, J, J_star, a_j, f_ee, w)
        if self.null_damping > 0.0 and self.model.n_joints > POSITION_ROWS:
            a_0 = -self.null_damping * w
            a_j = a_j + a_0 - W_inv_Jt @ np.linalg.solve(task, J_star @ a_0)
        return a_j

    def attitude_command(self, theta0: float, theta0_dot: float) -> float:
        """theta0_dd_cmd = -k_d,b theta0_dot - k_p,b (theta0 - theta0_ref) [rad/s^2]; latches
        theta0_ref = theta0 when no hold attitude is set."""
        if self.attitude_hold_rad is None:
            self.hold_attitude(theta0)
        kp, kd = self.attitude_gains
        return -kd * theta0_dot - kp * (theta0 - self.attitude_hold_rad)

    def _reactionless(self, rigid, J, J_star, a_h, f_ee, w) -> np.ndarray:
        """a_j = a_h + n s meeting the base row theta0_dd = theta0_dd_cmd, damped least squares
        on that row beyond REACTIONLESS_CONDITION (module docstring)."""
        row = int(np.searchsorted(rigid.passive, self.model.base_slice.start + BASE_ATTITUDE))
        A_theta = rigid.A[row]
        b_theta = rigid.passive_acceleration(np.zeros(len(rigid.joints)), J, f_ee)[row]
        theta_index = rigid.passive[row]
        command = self.attitude_command(rigid.q[theta_index], rigid.qd[theta_index])
        W = rigid.M_red
        n = np.cross(J_star[0], J_star[1])
        n = n / np.sqrt(n @ W @ n)
        g = A_theta @ n
        size_sq = A_theta @ np.linalg.solve(W, A_theta)
        r = command - b_theta - A_theta @ a_h
        floor_sq = size_sq / REACTIONLESS_CONDITION**2
        self.reaction_conditioning = float(np.sqrt(size_sq) / abs(g)) if g != 0.0 else np.inf
        if g * g >= floor_sq:
            s = r / g
        else:
            s_0 = n @ W @ (-self.null_damping * w)
            s = (g * r + (floor_sq - g * g) * s_0) / floor_sq
        return a_h + n * s

    def _joint_acceleration(self, t: float, state: RigidEquivalentState,
                            f_ee: np.ndarray | None) -> np.ndarray:
        q_rigid, qd_rigid, M_rigid = self._rigid_arm(state)
        rigid = self.rigid_arm._evaluate(q_rigid, qd_rigid, M_rigid)
        pose, J, J_dot = self.model.end_effector_state(q_rigid, qd_rigid)
        x_d, x_d_dot, x_d_ddot = evaluate_reference(self.reference, t, POSITION_ROWS, "hand")
        e = pose[:POSITION_ROWS] - x_d
        e_dot = J[:POSITION_ROWS] @ qd_rigid - x_d_dot
        x_dd_cmd = self._impedance(x_d_ddot, e, e_dot, f_ee)
        return self._task_to_joints(rigid, J, J_dot, x_dd_cmd, f_ee, state.w)

    def joint_acceleration(self, t: float, q, qd, f_ee=None) -> np.ndarray:
        """a_j [rad/s^2]: the rate w_dot of the rigid-equivalent joint rates the law imposes
        (eq. 16 on the rigid-equivalent arm)."""
        return self._joint_acceleration(t, self.rigid_equivalent.evaluate(q, qd), as_wrench(f_ee))

    def torque(self, t: float, q, qd, f_ee=None) -> np.ndarray:
        """tau realising w_dot = a_j with the hand reaction compensated (eq. 18 corrected),
        clipped [N m]."""
        return self.limit(self.unclipped_torque(t, q, qd, f_ee))

    def unclipped_torque(self, t: float, q, qd, f_ee=None) -> np.ndarray:
        """:meth:`torque` before the actuator limit [N m] (for :func:`saturation_blend`)."""
        f_ee = as_wrench(f_ee)
        state = self.rigid_equivalent.evaluate(q, qd)
        a_j = self._joint_acceleration(t, state, f_ee)
        J_actual = None if f_ee is None else self.model.end_effector_jacobian(state.q)
        return state.torque(a_j, J_actual, f_ee)


def saturation_blend(tau_within, tau_wanted, limit_Nm) -> np.ndarray:
    """The torque nearest ``tau_wanted`` on the segment from ``tau_within`` that no joint's limit
    cuts, clipped [N m]: tau_within + alpha (tau_wanted - tau_within) with alpha in [0, 1] the
    largest for which every joint that ``tau_within`` keeps within its limit stays within it
    (a joint that ``tau_within`` already saturates is clipped, whatever alpha).

    Two laws with the same hand task and different null-space motions (the reactionless chase
    and v0's null damping, ``standoff_mission``) map their joint accelerations to torques by the
    same affine map, so the blend is the law with the null-space motion scaled back by alpha: the
    hand's command is met in full, the base row as far as the actuators allow.
    ``_laws_kernel.saturation_blend`` is its compiled twin.
    """
    tau_within = np.asarray(tau_within, dtype=float)
    tau_wanted = np.asarray(tau_wanted, dtype=float)
    limit = np.asarray(limit_Nm, dtype=float)
    alpha = 1.0
    for f, w, lim in zip(tau_within, tau_wanted, limit):
        if abs(f) <= lim < abs(w):
            alpha = min(alpha, (np.copysign(lim, w) - f) / (w - f))
    return np.minimum(np.maximum(tau_within + alpha * (tau_wanted - tau_within), -limit), limit)


def sampled_rate_gain_limit(model: FlexibleSpaceRobot, q, dt: float) -> np.ndarray:
    """2 diag(M_red) / dt [N m s/rad]: the joint-rate feedback gain per joint above which a
    zero-order hold of ``dt`` destabilises the joint inertia seen at high frequency, M_red of
    the reduced dynamics with the base and the links free (K_d dt / M_red > 2)."""
    if not dt > 0:
        raise ValueError(f"dt must be > 0, got {dt!r}")
    state = ReducedDynamics(model).evaluate(q, np.zeros(model.n_dof))
    return 2.0 * np.diag(state.M_red) / dt


class StabilizationController(ComputedTorqueController):
    """Phase 5: hold the joints at ``theta_hold`` with the rigid-equivalent computed torque and
    damp the link vibration through the joints (module docstring).

    :param model: the controller's model.
    :param theta_hold: joint angles to hold (n_joints,) [rad], e.g. those at capture.
    :param kp_1_s2: hold stiffness per joint [1/s^2].
    :param kd_1_s: hold damping per joint [1/s].
    :param vibration_damping_Nms_rad: c_v per joint (or a scalar) [N m s/rad]; None or 0: off.
    :param torque_limit_Nm: actuator limit per joint [N m], None for none.
    :param frozen: model coordinates held fixed, matching a plant simulated with ``fixed=``.
    """

    def __init__(self, model: FlexibleSpaceRobot, theta_hold, kp_1_s2, kd_1_s,
                 vibration_damping_Nms_rad=None, torque_limit_Nm=None,  # noqa: N803
                 frozen: Sequence[int] = ()) -> None:
        self.theta_hold = as_vector(theta_hold, model.n_joints, "theta_hold")
        super().__init__(model, constant_reference(self.theta_hold), kp_1_s2, kd_1_s,
                         torque_limit_Nm, output="rigid_equivalent", frozen=frozen)
        damping = 0.0 if vibration_damping_Nms_rad is None else vibration_damping_Nms_rad
        self.vibration_damping = gain_vector(damping, model.n_joints,
                                             "vibration_damping_Nms_rad", allow_zero=True)

    @classmethod
    def from_config(cls, config: Config, theta_hold, model: FlexibleSpaceRobot | None = None,
                    **kwargs) -> StabilizationController:
        """Stabilisation gains, limits and model error from ``config.control``."""
        control = control_section(config)
        return cls(
            model if model is not None else estimated_model(config),
            theta_hold,
            control.stabilization_kp_1_s2,
            control.stabilization_kd_1_s,
            control.vibration_damping_Nms_rad,
            control.torque_limit_Nm,
            **kwargs,
        )

    def torque(self, t: float, q, qd, f_ee=None) -> np.ndarray:
        """Hold torque plus vibration damping -c_v (theta_dot - w), clipped [N m]."""
        f_ee = as_wrench(f_ee)
        state = self.rigid_equivalent.evaluate(q, qd)
        J = None if f_ee is None else self.model.end_effector_jacobian(state.q)
        tau = state.torque(self._command(t, state.y, state.w), J, f_ee)
        strain_rate_part = state.qd[self.model.joint_slice] - state.w
        return self.limit(tau - self.vibration_damping * strain_rate_part)
