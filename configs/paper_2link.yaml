# Table 1 of the seed paper ("On Orbit Servicing Flexible Space Robots Dynamics and Control
# During Capturing Target"), AS PRINTED: a rigid base and two flexible links, planar model.
# Every key carries its SI unit in its name. Load with load_config("paper_2link").
#
# What is physically odd in Table 1 (kept anyway, this config reproduces the paper; see
# three_link.yaml for a consistent robot):
#   * Base inertia: a uniform 10 kg, 1 m x 1 m x 1 m cube has Jzz = m (a^2 + b^2) / 12
#     = 10 * 2 / 12 = 1.667 kg m^2, about 110 times the printed 0.015 kg m^2.
#   * Base "density 3.6 kg/m": a per-length density means nothing for a rigid base (and
#     10 kg / 1 m^3 would be 10 kg/m^3); it is not used.
#   * Link J = 0.015 kg m^2 for the 1 kg tip body: a compact 1 kg steel body is ~5 cm across
#     (1 kg / 7850 kg/m^3 = 127 cm^3) with J ~ m a^2 / 6 ~ 4e-4 kg m^2, ~35 times less.
#   * Mass budget: 1 kg lumped at the tip of a 0.2 m link against 1.5 kg/m * 0.2 m = 0.3 kg
#     of beam, so the tip bodies dominate the arm's inertia.
#   * Young's modulus is printed as "210" with no unit; read as 210 GPa (steel).
name: paper_2link
description: >-
  Seed paper Table 1 as printed: 10 kg base with 1 m cube size and J = 0.015 kg m^2, two
  0.2 m steel links of 1.5 kg/m (E = 210 GPa) with 1 kg / 0.015 kg m^2 lumped at each tip.
  Physically odd values kept on purpose (see the comments in the file).

robot:
  # joint_armature_kgm2 is not in Table 1: the reflected rotor inertia of each joint motor,
  # J_rotor * N^2 = 1e-6 kg m^2 * 100^2 = 0.01 kg m^2 (a small servo behind a 100:1 gear).
  # Without it a joint torque meets ~1e-4 kg m^2 at high frequency (the slope mode of the
  # stiff 0.2 m rod), and no digital joint servo at 1 kHz is stable with a useful gain.
  base:
    mass_kg: 10.0
    inertia_kgm2: 0.015            # Table 1 Jzz, as printed (uniform cube would be 1.667)
    size_m: [1.0, 1.0, 1.0]        # Table 1 "Length 1,1,1": rendering/documentation only
    joint1_mount_m: [0.5, 0.0]     # centre of the +x face of the 1 m cube

  # Table 1 "Mass 1" of a link is read through eq. (3): m_i is lumped at x_i = L_i (the
  # actuator of the next joint, or the hand for the last link), on top of the distributed
  # 1.5 kg/m. Table 1 "J 0.015" of a link is read as the rotary inertia of that tip body.
  #
  # The paper gives no cross-section. Solid steel rod whose area matches 1.5 kg/m at the steel
  # density rho = 7850 kg/m^3:
  #   A = 1.5 / 7850 = 1.9108280e-4 m^2,  d = sqrt(4 A / pi) = sqrt(4 * 1.5 / (pi * 7850))
  #     = 0.015597890258706226 m (15.6 mm),
  #   I = pi d^4 / 64 = 2.9055834e-9 m^4  ->  EI = 610.17 N m^2, EA = 4.0127e7 N.
  # n_elements 1: one beam element per link = the paper's three nodal coordinates per link.
  links:
    - length_m: 0.2
      mass_per_length_kg_m: 1.5
      youngs_modulus_Pa: 210.0e9
      cross_section: {shape: solid_circle, diameter_m: 0.015597890258706226}
      tip_mass_kg: 1.0             # joint-2 actuator
      tip_inertia_kgm2: 0.015
      n_elements: 1
      joint_armature_kgm2: 0.01
    - length_m: 0.2
      mass_per_length_kg_m: 1.5
      youngs_modulus_Pa: 210.0e9
      cross_section: {shape: solid_circle, diameter_m: 0.015597890258706226}
      tip_mass_kg: 1.0             # hand
      tip_inertia_kgm2: 0.015
      n_elements: 1
      joint_armature_kgm2: 0.01

  geometric_stiffening: true
  stiffness_damping_s: 0.0         # the paper models no structural damping
  # Non-singular elbow (q2 != 0, pi) so the arm Jacobian is full rank at the start.
  initial_joint_angles_rad: [0.5, -1.0]

simulation:
  dt_s: 0.001
  t_final_s: 5.0

# Controller gains (flexcapture_env.control; paper section III, which gives no numbers).
# SI units in the key names.
control:
  # Computed torque, eq. 12-13: critically damped, omega_n = 10 rad/s, well below the first
  # locked-joint mode (23.2 Hz = 146 rad/s).
  joint_kp_1_s2: [100.0, 100.0]
  joint_kd_1_s: [20.0, 20.0]
  torque_limit_Nm: [2.0, 1.0]
  # Capture impedance, eq. 17: omega = sqrt(K/D) = 5 rad/s, zeta = 1, compliance 4 cm per N.
  capture_inertia_kg: [1.0, 1.0]
  capture_damping_Ns_m: [10.0, 10.0]
  capture_stiffness_N_m: [25.0, 25.0]
  null_space_damping_1_s: 0.0      # two joints: no self-motion
  # Stabilisation: the links have no structural damping in this config, so the joint damping
  # of the strain rates is what removes the fast (147 Hz and up) joint-free vibration: 0.5
  # N m s/rad takes ~99 % of a first-mode vibration out in 1 s (more gains nothing), 2.5 % of
  # the sampled stability limit 2 M_red / dt = 20.1, 20.2 N m s/rad at dt = 1 ms.
  stabilization_kp_1_s2: [100.0, 100.0]
  stabilization_kd_1_s: [20.0, 20.0]
  vibration_damping_Nms_rad: [0.5, 0.5]
  model_error: {mass_scale: 1.0, stiffness_scale: 1.0}   # the controller's model is exact

# The static target (not in the paper's Table 1): a 5 kg, 0.3 m box (I = m (a^2 + b^2) / 12)
# with a grasp pin 0.2 m below its centre of mass (the body lies beyond the pin), 6 cm from the hand's start: the printed
# base inertia (0.015 kg m^2) leaves this arm a free-floating workspace of only centimetres
# before the generalized Jacobian turns singular.
target:
  mass_kg: 5.0
  inertia_kgm2: 0.075
  size_m: [0.3, 0.3]
  handle_position_m: [0.851, 0.06]
  handle_offset_m: [0.0, -0.2]
  handle_radius_m: 0.01
  angle_rad: 0.0

# The paper gives the target's mass and inertia, not its shape: the box above is drawn, not solid.
# At the start of some randomised episodes (handle box +-5 cm) the 2-link arm's last link already
# lies inside its outline, so only the handle is a contact surface here.
capture:
  solid_target_body: false

# Baseline mission: the 2-joint arm is not redundant, so the planner follows the hand line through
# the generalized Jacobian and the base turns (the paper's Fig. 2).
mission:
  plan_mode: generalized_jacobian
  approach_speed_m_s: 0.02
  # 500 Hz control: holding the 5 kg target on the stiff 0.2 m rods puts a 30 Hz mode near the
  # 50 Hz Nyquist rate of 10 ms control, and the stabilisation loop went unstable there.
  control_period_s: 0.002
